"""Build and run ``cosim.c`` (the C co-simulation master) on two native FMI 2.0 FMUs.

Used by the tests and by ``benchmarks/bench_native_bench.py``; the program itself
runs without Python.  Value references and GUIDs come from the model descriptions.
"""

from __future__ import annotations

import subprocess
import zipfile
from pathlib import Path

import numpy as np
from fmpy import read_model_description

from dobguard.bench.wiring import EST_REAL, PLANT_BOOL, PLANT_REAL
from dobguard.fmi.nativebuild import compiler, fmi_headers

SOURCE = Path(__file__).with_name("cosim.c")
COLUMNS = 1 + len(PLANT_REAL) + len(PLANT_BOOL) + len(EST_REAL) + 1


def _vrs(md, names):
    by_name = {v.name: v.valueReference for v in md.modelVariables}
    return ",".join(str(by_name[n]) for n in names)


def build(plant_fmu: Path, estimator_fmu: Path, dest: Path, extra_flags: tuple = ()) -> dict:
    """Extract both binaries and compile the master against their value references."""
    dest.mkdir(parents=True, exist_ok=True)
    out = {}
    for key, fmu in (("plant", plant_fmu), ("estimator", estimator_fmu)):
        md = read_model_description(str(fmu))
        with zipfile.ZipFile(fmu) as z:
            lib = next(n for n in z.namelist() if n.startswith("binaries/linux64/") and n.endswith(".so"))
            z.extract(lib, dest / key)
        out[key] = {"md": md, "lib": dest / key / lib, "guid": md.guid}
    pmd, emd = out["plant"]["md"], out["estimator"]["md"]
    exe = dest / "cosim"
    cmd = [compiler(), "-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", *extra_flags, f"-I{fmi_headers()}",
           f"-DP_REAL={_vrs(pmd, PLANT_REAL)}", f"-DP_BOOL={_vrs(pmd, PLANT_BOOL)}", f"-DP_STOP={_vrs(pmd, ['stop'])}",
           f"-DE_IN={_vrs(emd, ['current_ref', 'position'])}", f"-DE_REAL={_vrs(emd, EST_REAL)}",
           f"-DE_CUT={_vrs(emd, ['cutting'])}", f"-DI_CUT={PLANT_BOOL.index('cutting')}",
           str(SOURCE), "-o", str(exe), "-ldl"]
    subprocess.run(cmd, check=True, capture_output=True, text=True)
    out["exe"] = exe
    return out


def write_parameters(path: Path, host: dict, plant: dict, estimator: dict) -> Path:
    """The start values as cosim.c reads them (Reals in repr(), which strtod reads back exactly)."""
    lines = []
    for key, tag, values in (("plant", "p", plant), ("estimator", "e", estimator)):
        by_name = {v.name: v for v in host[key]["md"].modelVariables}
        for name, value in values.items():
            var = by_name[name]
            code = {"Real": "R", "Integer": "I", "Boolean": "B", "String": "S"}[var.type]
            text = repr(float(value)) if code == "R" else str(int(value)) if code in "IB" else str(value)
            lines.append(f"{tag} {code} {var.valueReference} {text}")
    path.write_text("\n".join(lines) + "\n")
    return path


def run(host: dict, scenario, dest: Path, env: dict | None = None, wrapper: tuple = (),
        timeout: float = 300) -> tuple[np.ndarray, float]:
    """Run ``scenario`` (a :class:`dobguard.bench.scenarios.Scenario`); returns (rows, loop wall time [s])."""
    params = write_parameters(dest / "params.txt", host, scenario.plant_parameters(),
                              scenario.estimator_parameters())
    out = dest / "trace.bin"
    proc = subprocess.run([*wrapper, str(host["exe"]), str(host["plant"]["lib"]), host["plant"]["guid"],
                           str(host["estimator"]["lib"]), host["estimator"]["guid"], str(params),
                           str(scenario.steps()), repr(scenario.sample_time()), str(int(scenario.stop_reaction)),
                           str(out)], capture_output=True, text=True, env=env, timeout=timeout)
    if proc.returncode != 0:
        raise RuntimeError(f"cosim failed ({proc.returncode}): {proc.stderr[-3000:]}")
    rows = np.frombuffer(out.read_bytes()).reshape(-1, COLUMNS)
    return rows, float(proc.stdout.split(" steps in ")[1].split()[0])
