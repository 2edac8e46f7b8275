"""Native FMUs for every platform toolchain users run: each build carries linux64, win64,
aarch64-linux, darwin64 and aarch64-darwin binaries (FMI 3.0: x86_64-linux, x86_64-windows,
aarch64-linux, x86_64-darwin, aarch64-darwin), cross-compiled here with the project's flags.

What can run here runs through the project's own C hosts cross-compiled for the target: win64
under wine, aarch64 Linux under qemu-user; the estimator bit-equal to the Python core, the
co-simulation of both FMUs against the linux64 one, the fuzz driver clean.  The macOS binaries
are inspected (Mach-O type and architecture, exactly the FMI functions exported, libSystem
alone imported).  A platform whose cross compiler is not installed is skipped, naming what
installs it (`.ci/run` installs them all); one that is installed and fails fails."""
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from dobguard.bench.scenarios import get_scenario
from dobguard.fmi.nativebuild import TARGETS, NativeBuildError, build_native, target_compiler

sys.path.insert(0, str(Path(__file__).parent / "native"))
import cosim_host  # noqa: E402
from cross import build_driver, extract, runner, runner_env  # noqa: E402
from test_native_estimator import core_outputs, plant_trace  # noqa: E402

lief = pytest.importorskip("lief")
lief.logging.disable()  # its notes on Mach-O stubs are not findings

MODELS = ("CollisionEstimator", "BallScrewAxis")
#: Every native model (the NC has no trace driver here: its binaries are checked, not run on the targets)
BUILT = MODELS + ("NcProgram", "Workspace")
#: The libraries a binary may import, by format: the C library and its math, nothing else.
IMPORTS = {"ELF": {"libc.so.6", "libm.so.6"}, "PE": {"KERNEL32.dll", "msvcrt.dll"},
           "MACHO": {"/usr/lib/libSystem.B.dylib"}}
ARCH = {"linux64": "X86_64", "win64": "AMD64", "aarch64-linux": "AARCH64", "darwin64": "X86_64",
        "aarch64-darwin": "ARM64"}


def _available():
    out, missing = [], {}
    for target in TARGETS.values():
        try:
            target_compiler(target)
            out.append(target)
        except NativeBuildError as exc:
            missing[target.name] = str(exc)
    return tuple(out), missing


AVAILABLE, MISSING = _available()


def need(name):
    if name in MISSING:
        pytest.skip(MISSING[name])
    return TARGETS[name]


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    """Both models, both FMI versions, with every platform whose compiler is installed."""
    dest = tmp_path_factory.mktemp("platforms")
    return {(m, v): build_native(m, v, dest, platforms=AVAILABLE) for m in BUILT for v in (2, 3)}


def _exports(binary):
    """Names of the exported functions (Mach-O's leading underscore dropped), and the imported libraries."""
    if isinstance(binary, lief.PE.Binary):
        return {e.name for e in binary.get_export().entries}, {lib.name for lib in binary.imports}
    names = {s.name for s in binary.exported_symbols if s.name}
    if isinstance(binary, lief.MachO.Binary):
        names = {n[1:] for n in names if n.startswith("_")} - {"_mh_dylib_header", "__dso_handle"}
        return names, {lib.name for lib in binary.libraries if lib.command.name == "LOAD_DYLIB"}
    return {n for n in names if n.startswith("fmi")}, set(binary.libraries)


@pytest.mark.parametrize("version", (2, 3), ids=("fmi2", "fmi3"))
@pytest.mark.parametrize("model", BUILT)
def test_every_binary_is_its_platform_s_exports_the_fmi_functions_and_imports_only_libc(fmus, model, version):
    fmu = fmus[model, version]
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(fmu)) == []
    with zipfile.ZipFile(fmu) as z:
        names = z.namelist()
        host = lief.parse(z.read(f"binaries/{TARGETS['linux64'].folder(version)}/{model}.so"))
        expected, _ = _exports(host)
        assert len(expected) == (44 if version == 2 else 75) and all(n.startswith(f"fmi{version}") for n in expected)
        for target in AVAILABLE:
            entry = f"binaries/{target.folder(version)}/{model}{target.suffix}"
            assert entry in names
            binary = lief.parse(z.read(entry))
            exports, imports = _exports(binary)
            kind = binary.format.name
            assert exports == expected, target.name
            assert imports <= IMPORTS[kind] and imports, (target.name, imports)
            machine = (binary.header.machine.name if kind == "PE" else binary.header.cpu_type.name
                       if kind == "MACHO" else binary.header.machine_type.name)
            assert machine == ARCH[target.name], target.name
            if kind == "MACHO":
                assert binary.header.file_type.name == "DYLIB"
                own = [lib.name for lib in binary.libraries if lib.command.name == "ID_DYLIB"]
                assert own == [f"@rpath/{model}.dylib"]  # no build path inside
        md = z.read("modelDescription.xml").decode()
        assert "Binaries: " in md and "not run" in md and "tested under wine" in md
    if os.environ.get("CI") == "true":  # .ci/run installs every cross toolchain: none may be missing there
        assert MISSING == {}, f"platforms not built in CI: {MISSING}"


def test_aarch64_code_has_no_fused_multiply_add(fmus, tmp_path):
    """aarch64 compilers contract a*b+c into fmadd by default: -ffp-contract=off keeps IEEE's two roundings."""
    target = need("aarch64-linux")
    objdump = "aarch64-linux-gnu-objdump"
    for model in BUILT:
        lib = extract(fmus[model, 2], tmp_path / model, 2, target)
        text = subprocess.run([objdump, "-d", str(lib)], capture_output=True, text=True, check=True).stdout
        assert "fmul" in text and "fadd" in text
        assert not any(op in text for op in ("\tfmadd", "\tfmsub", "\tfnmadd", "\tfnmsub")), model


def test_the_all_platform_build_is_reproducible(fmus, tmp_path):
    again = build_native("CollisionEstimator", 3, tmp_path, validate=False, platforms=AVAILABLE)
    assert again.read_bytes() == fmus["CollisionEstimator", 3].read_bytes()


# ------------------------------------------------------------------ where they run
RUNNABLE = ["win64", "aarch64-linux"]


def _can_run(name):
    target = need(name)
    wrap = runner(target)
    if wrap is None:
        pytest.skip(f"{name} binaries cannot run on this machine (wine for win64, qemu-user and "
                    f"libc6-dev-arm64-cross for aarch64-linux)")
    return target, wrap


@pytest.fixture(scope="module")
def drivers(fmus, tmp_path_factory):
    """driver.c for each runnable target and model (FMI 2 and 3), and where it finds the binaries."""
    out = {}
    for name in RUNNABLE:
        if name in MISSING or runner(TARGETS[name]) is None:
            continue
        target = TARGETS[name]
        for model in MODELS:
            for version in (2, 3):
                dest = tmp_path_factory.mktemp(f"{name}-{model}{version}")
                out[name, model, version] = build_driver(fmus[model, version], dest, target)
    return out


@pytest.mark.parametrize("version", (2, 3), ids=("fmi2", "fmi3"))
@pytest.mark.parametrize("name", RUNNABLE)
def test_the_estimator_on_the_target_equals_the_python_core(drivers, name, version, tmp_path):
    target, wrap = _can_run(name)
    exe, lib, _ = drivers[name, "CollisionEstimator", version]
    sc, cur, pos = plant_trace("drill_7mm_x", 1)
    (tmp_path / "in.bin").write_bytes(np.c_[cur, pos].tobytes())
    run = subprocess.run([*wrap, str(exe), "trace", str(lib), str(version), str(tmp_path / "in.bin"),
                          str(tmp_path / "out.bin")], capture_output=True, text=True, env=runner_env(target),
                         timeout=300)
    assert run.returncode == 0, run.stderr[-3000:]
    got = np.frombuffer((tmp_path / "out.bin").read_bytes()).reshape(-1, 7)
    ref = np.ascontiguousarray(core_outputs(cur, pos)[:, :7])
    assert got.tobytes() == ref.tobytes()  # arithmetic and sqrt only: IEEE-exact everywhere
    assert got[:, 3].any()


@pytest.mark.parametrize("version", (2, 3), ids=("fmi2", "fmi3"))
@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("name", RUNNABLE)
def test_the_fuzz_driver_is_clean_on_the_target(drivers, name, model, version):
    target, wrap = _can_run(name)
    exe, lib, resources = drivers[name, model, version]
    env = runner_env(target)
    env["DRIVER_RESOURCES"] = str(resources)
    run = subprocess.run([*wrap, str(exe), "fuzz", str(lib), str(version), "7", "100", "200"],
                         capture_output=True, text=True, env=env, timeout=600)
    assert run.returncode == 0, run.stderr[-3000:]
    assert "all as the oracle expected" in run.stdout


@pytest.fixture(scope="module")
def masters(fmus, tmp_path_factory):
    """cosim.c with both FMI 2.0 FMUs, for the host and each runnable target."""
    out = {}
    for name in ["linux64"] + RUNNABLE:
        if name in MISSING or runner(TARGETS[name]) is None:
            continue
        out[name] = cosim_host.build(fmus["BallScrewAxis", 2], fmus["CollisionEstimator", 2],
                                     tmp_path_factory.mktemp(f"cosim-{name}"), target=TARGETS[name])
    return out


#: Where a target's C library rounds otherwise than glibc: MinGW-w64's pow (the move profile's
#: cubic term j*s^3/6) differs in the last bit (measured: at most 3.5e-16 of a column's range over
#: the paper scenarios); everything else is IEEE arithmetic or rounds alike.
TOLERANCE = {"aarch64-linux": 0.0, "win64": 1e-9}


@pytest.mark.parametrize("scenario", ["drill_7mm_x", "obstacle_x_stop", "long_drill_3mm_z", "cutting_400N_x_drill_7mm_x"])
@pytest.mark.parametrize("name", RUNNABLE)
def test_the_co_simulation_on_the_target_matches_linux64(masters, name, scenario, tmp_path):
    """Paper scenarios of both axes, the stop reaction and a drill while cutting, whole, through both
    FMUs on the target (every paper scenario: the command in docs/native.md)."""
    target, wrap = _can_run(name)
    sc = get_scenario(scenario)
    (tmp_path / "ref").mkdir()
    ref, _ = cosim_host.run(masters["linux64"], sc, tmp_path / "ref")
    got, _ = cosim_host.run(masters[name], sc, tmp_path, env=runner_env(target), wrapper=wrap, timeout=600)
    assert got.shape == ref.shape
    if TOLERANCE[name] == 0.0:
        assert got.tobytes() == ref.tobytes()
    else:
        scale = np.maximum(np.abs(ref).max(axis=0), 1e-300)
        assert np.max(np.abs(got - ref) / scale) <= TOLERANCE[name]
    alarm = np.flatnonzero(ref[:, -1])
    assert alarm.size > 0 or scenario not in ("drill_7mm_x", "obstacle_x_stop")  # (3 mm in x: not detected)
    assert np.array_equal(np.flatnonzero(got[:, -1]), alarm)  # the same detection sample
