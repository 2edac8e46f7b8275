"""The masters' C step loop (dobguard.fmi.hostloop): the same rows as the Python loops it replaces.

Each master keeps its Python loop for pythonfmu FMUs and machines without a C compiler; with native
FMUs it steps them in C.  The Python loops are the oracle: every column of every row bit for bit, on
the bench (with the stop reaction, at a host's step, streamed to a file, FMI 2.0 and 3.0), on the
machine and on the machine's SSP; an FMU's refusal comes back as the same error with the rows before.
"""

from dataclasses import replace

import numpy as np
import pytest

from dobguard.bench.master import Bench
from dobguard.bench.scenarios import PAPER_SCENARIOS
from dobguard.fmi.fmurun import FmuError
from dobguard.fmi.hostloop import HostLoop, usable

H = 0.000125


def _python_loop(obj):
    """The object with its C loop swapped for its Python one (for the oracle run)."""
    obj._loop_c = obj._loop_python
    return obj


def _equal(a, b):
    assert a.dtype == b.dtype and len(a) == len(b)
    for name in a.dtype.names:
        assert np.array_equal(a[name], b[name]), name


@pytest.fixture(scope="module", params=[2, 3], ids=["fmi2", "fmi3"])
def benches(request, native_plant, native_estimator):
    v = request.param
    with Bench(native_plant[v], native_estimator[v]) as c, Bench(native_plant[v], native_estimator[v]) as p:
        assert usable([c.plant, c.estimator])
        yield c, _python_loop(p)


CASES = {
    "7 mm drill": PAPER_SCENARIOS["drill_7mm_x"],
    "7 mm drill, the stop": replace(PAPER_SCENARIOS["drill_7mm_x"], stop_reaction=True),
    "z drill at a 1 ms host step, the stop": replace(PAPER_SCENARIOS["long_drill_3mm_z"], estimator_step=0.001,
                                                      stop_reaction=True),
    "idle z, 3 s": replace(PAPER_SCENARIOS["idle_z"], duration=3.0),  # more than one chunk of rows
}


@pytest.mark.parametrize("case", CASES)
def test_the_benchs_c_loop_gives_the_python_loops_rows(benches, case):
    c, p = benches
    _equal(c.run(CASES[case]), p.run(CASES[case]))


def test_a_streamed_run_writes_the_same_file(benches, tmp_path):
    from dobguard.bench.master import read_result

    c, p = benches
    sc = CASES["7 mm drill, the stop"]
    c.run(sc, out=tmp_path / "c.parquet")
    p.run(sc, out=tmp_path / "p.parquet")
    _equal(read_result(tmp_path / "c.parquet"), read_result(tmp_path / "p.parquet"))


def test_a_refused_step_is_the_fmus_error_with_the_rows_before(native_plant, native_estimator):
    """A loop started at a point the FMUs are not at: the plant refuses its step there, naming the
    time; the row of that point was read and is the partial result."""
    with Bench(native_plant[2], native_estimator[2]) as b:
        b.plant.initialize({}, 0.0, 1.0)
        b.estimator.initialize({}, 0.0, 1.0)
        loop = HostLoop([b.plant, b.estimator], [{"Real": ("current_ref", "position")}, {"Real": ("force_collision",)}],
                        [(0, "current_ref", 1, "current_ref"), (0, "position", 1, "position")])
        with pytest.raises(FmuError, match="fmi2DoStep \\(BallScrewAxis\\).*is not the FMU's time") as exc:
            loop.run(5, 10, 100, 0.0, H)
        assert exc.value.partial.shape == (1, 4) and exc.value.partial[0, 0] == 5 * H
        assert "at t=0.000625 s" in str(exc.value)
        # from the FMUs' own time (after a reset): rows of t0 + k h
        b.plant.initialize({}, 0.0, 1.0)
        b.estimator.initialize({}, 0.0, 1.0)
        rows = loop.run(0, 3, 100, 0.0, H)
        assert rows.shape == (3, 4) and list(rows[:, 0]) == [0.0, H, 2 * H]
        assert rows[0, 2] == float(b.plant.variables["start_position"].start)  # the encoder at rest


def test_the_loop_refuses_tables_beyond_its_buffers(native_plant, native_estimator):
    with Bench(native_plant[2], native_estimator[2]) as b:
        with pytest.raises(ValueError, match="more than 256 Real outputs"):
            HostLoop([b.plant], [{"Real": ("position",) * 257}], [])
        with pytest.raises(ValueError, match="is not among instance 0's outputs read"):
            HostLoop([b.plant, b.estimator], [{"Real": ("position",)}, {}], [(0, "current_ref", 1, "current_ref")])


def test_without_a_compiler_the_python_loop_runs(native_plant, native_estimator, monkeypatch):
    from dobguard.fmi import hostloop, nativebuild

    def no_compiler():
        raise nativebuild.NativeBuildError("no C compiler found")

    sc = CASES["7 mm drill, the stop"]
    with Bench(native_plant[2], native_estimator[2]) as b:
        ref = b.run(sc)
    monkeypatch.setattr(nativebuild, "compiler", no_compiler)  # a machine without one: a bench made there
    with Bench(native_plant[2], native_estimator[2]) as b:
        assert not usable([b.plant, b.estimator])
        b._loop_python = _counted(b._loop_python, calls := [])
        _equal(b.run(sc), ref)
        assert calls == [1]
    assert hostloop.load_library() is None


def _counted(f, calls):
    def wrapper(*args, **kwargs):
        calls.append(1)
        return f(*args, **kwargs)
    return wrapper


def test_a_pythonfmu_component_keeps_the_python_loop(plant_fmu, native_estimator):
    with Bench(plant_fmu, native_estimator[2]) as b:
        assert not usable([b.plant, b.estimator])


@pytest.fixture(scope="module")
def machine_fmus_native(tmp_path_factory):
    from conftest import native_or_skip

    from dobguard.machine.bench import machine_fmus

    dest = tmp_path_factory.mktemp("hl_machine")
    return {v: native_or_skip(lambda v=v: machine_fmus("native" if v == 2 else "fmi3", dest)) for v in (2, 3)}


@pytest.mark.parametrize("version", [2, 3], ids=["fmi2", "fmi3"])
@pytest.mark.parametrize("name", ["crash_z_minus", "crash_x_minus_nostop"])
def test_the_machines_c_loop_gives_the_python_loops_rows(machine_fmus_native, version, name):
    from dobguard.machine.bench import MachineBench
    from dobguard.machine.ssp import machine_scenarios

    sc = machine_scenarios()[name]
    with MachineBench(fmus=machine_fmus_native[version]) as c, MachineBench(fmus=machine_fmus_native[version]) as p:
        assert usable(list(c.fmu.values()))
        _python_loop(p)
        got = c.run(sc.program, sc.duration, seed=3, stop=sc.stop, crash_line=sc.crash_line)
        ref = p.run(sc.program, sc.duration, seed=3, stop=sc.stop, crash_line=sc.crash_line)
    _equal(got.rows, ref.rows)
    assert got.summary() == ref.summary()


def test_the_ssp_masters_c_loop_gives_its_python_loops_rows(machine_fmus_native, tmp_path, monkeypatch):
    from dobguard.fmi import hostloop
    from dobguard.machine.ssp import run_machine_ssp, write_machine_ssp

    ssp = write_machine_ssp(tmp_path / "M.ssp", machine_fmus_native[2])
    got = run_machine_ssp(ssp, "crash_y_plus")
    monkeypatch.setattr(hostloop, "usable", lambda instances: False)
    ref = run_machine_ssp(ssp, "crash_y_plus")
    _equal(got.rows, ref.rows)


ASAN_SCRIPT = r"""
import sys
from dataclasses import replace
from dobguard.bench.master import Bench
from dobguard.bench.scenarios import PAPER_SCENARIOS
from dobguard.fmi import hostloop
from dobguard.fmi.fmurun import FmuError
lib = hostloop.open_library(sys.argv[3])
hostloop.load_library = lambda dest_dir=None: lib
with Bench(sys.argv[1], sys.argv[2]) as b:
    for sc in (replace(PAPER_SCENARIOS["drill_7mm_x"], stop_reaction=True),
               replace(PAPER_SCENARIOS["long_drill_3mm_z"], estimator_step=0.001, stop_reaction=True),
               replace(PAPER_SCENARIOS["idle_x"], duration=2.5)):
        assert len(b.run(sc)) == sc.steps() + 1
    b.plant.initialize({}, 0.0, 1.0)
    b.estimator.initialize({}, 0.0, 1.0)
    loop = hostloop.HostLoop([b.plant, b.estimator], [{"Real": ("current_ref", "position")}, {"Boolean": ("collision",)}],
                             [(0, "current_ref", 1, "current_ref"), (1, "collision", 0, "stop")])
    try:
        loop.run(3, 9, 10, 0.0, 0.000125)
    except FmuError:
        pass
    else:
        raise SystemExit("no error")
print("asan run done")
"""


def test_the_c_loop_under_address_sanitizer(tmp_path):
    """The loop library and both FMUs instrumented (AddressSanitizer, UndefinedBehaviorSanitizer) in a
    Python host: runs with the stop reaction, at a host step, over more than one chunk, and a refused step."""
    import os
    import subprocess
    import sys
    import zipfile

    from conftest import native_or_skip

    from dobguard.fmi.hostloop import build_library
    from dobguard.fmi.nativebuild import SANITIZE, build_native

    libasan = subprocess.run(["gcc", "-print-file-name=libasan.so"], capture_output=True, text=True).stdout.strip()
    if not os.path.isfile(libasan):
        pytest.skip("libasan is not installed")
    fmus = native_or_skip(lambda: [build_native(name, 2, tmp_path, validate=False, extra_flags=SANITIZE,
                                                dest=tmp_path / f"{name}.fmu")
                                   for name in ("BallScrewAxis", "CollisionEstimator")])
    lib = build_library(tmp_path / "lib", extra_flags=SANITIZE)
    for path in (lib, *fmus):
        if path.suffix == ".fmu":
            with zipfile.ZipFile(path) as z:
                so = next(n for n in z.namelist() if n.endswith(".so"))
                z.extract(so, tmp_path / path.stem)
                path = tmp_path / path.stem / so
        assert "__asan" in subprocess.run(["nm", "-D", str(path)], capture_output=True, text=True).stdout, path
    env = {**os.environ, "LD_PRELOAD": libasan, "ASAN_OPTIONS": "detect_leaks=0:abort_on_error=1",
           "UBSAN_OPTIONS": "halt_on_error=1"}
    run = subprocess.run([sys.executable, "-c", ASAN_SCRIPT, str(fmus[0]), str(fmus[1]), str(lib)],
                         capture_output=True, text=True, env=env, timeout=600)
    assert run.returncode == 0, run.stderr[-3000:]
    assert "asan run done" in run.stdout and "runtime error" not in run.stderr
