"""Build and run ``cosim.c`` (the C co-simulation master) on two native FMI 2.0 FMUs.

Used by the tests and by ``benchmarks/bench_native_bench.py``; the program itself
runs without Python.  Value references and GUIDs come from the model descriptions.
"""

from __future__ import annotations

import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
from fmpy import read_model_description

from dobguard.bench.wiring import EST_REAL, PLANT_BOOL, PLANT_REAL
from dobguard.fmi.nativebuild import fmi_headers

SOURCE = Path(__file__).with_name("cosim.c")
sys.path.insert(0, str(Path(__file__).parent))  # cross.py beside it
COLUMNS = 1 + len(PLANT_REAL) + len(PLANT_BOOL) + len(EST_REAL) + 1


def _vrs(md, names):
    by_name = {v.name: v.valueReference for v in md.modelVariables}
    return ",".join(str(by_name[n]) for n in names)


def build(plant_fmu: Path, estimator_fmu: Path, dest: Path, extra_flags: tuple = (), target=None) -> dict:
    """Extract both binaries of ``target`` (default: the host's) and compile the master for it against
    their value references."""
    from cross import compile_host, exe_name

    from dobguard.fmi.nativebuild import host_target

    target = target or host_target()
    dest.mkdir(parents=True, exist_ok=True)
    out = {"target": target}
    for key, fmu in (("plant", plant_fmu), ("estimator", estimator_fmu)):
        md = read_model_description(str(fmu))
        folder = f"binaries/{target.folder(2)}/"
        with zipfile.ZipFile(fmu) as z:
            lib = next(n for n in z.namelist() if n.startswith(folder) and n.endswith(target.suffix))
            z.extract(lib, dest / key)
        out[key] = {"md": md, "lib": dest / key / lib, "guid": md.guid}
    pmd, emd = out["plant"]["md"], out["estimator"]["md"]
    defines = (f"P_REAL={_vrs(pmd, PLANT_REAL)}", f"P_BOOL={_vrs(pmd, PLANT_BOOL)}", f"P_STOP={_vrs(pmd, ['stop'])}",
               f"E_IN={_vrs(emd, ['current_ref', 'position'])}", f"E_REAL={_vrs(emd, EST_REAL)}",
               f"E_CUT={_vrs(emd, ['cutting'])}", f"I_CUT={PLANT_BOOL.index('cutting')}")
    out["exe"] = compile_host(SOURCE, dest / exe_name(target, "cosim"), target, includes=(fmi_headers(),),
                              defines=defines, flags=("-O2", *extra_flags))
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
