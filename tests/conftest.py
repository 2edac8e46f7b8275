import os
import sys

import pytest


@pytest.fixture(scope="session")
def estimator_fmu(tmp_path_factory):
    """CollisionEstimator.fmu built from the working tree into a temporary folder."""
    from dobguard.fmi.builds import build

    return build("CollisionEstimator", tmp_path_factory.mktemp("fmu"))


@pytest.fixture(scope="session")
def plant_fmu(tmp_path_factory):
    """BallScrewAxis.fmu built from the working tree into a temporary folder."""
    from dobguard.fmi.builds import build

    return build("BallScrewAxis", tmp_path_factory.mktemp("fmu_plant"))


@pytest.fixture(scope="session")
def nc_fmu(tmp_path_factory):
    """NcProgram.fmu (pythonfmu) built from the working tree into a temporary folder."""
    from dobguard.fmi.builds import build

    return build("NcProgram", tmp_path_factory.mktemp("fmu_nc"))


@pytest.fixture(scope="session")
def lib(tmp_path_factory):
    """The estimator's offline C library (dobguard.fmi.corelib) built into a temporary folder (a compile
    error fails the tests that use it: native_or_skip)."""
    from dobguard.fmi import corelib

    dest = tmp_path_factory.mktemp("corelib")
    return native_or_skip(lambda: corelib.build_library(dest))


def refuse_points(monkeypatch, axis, value, log):
    """Study points whose ``axis`` is ``value`` fail at run time, as an FMU's refusal of a step would
    (every value is checked before a study runs, so a run-time failure has to be planted)."""
    from dobguard.fmi.fmurun import FmuError
    from dobguard.studies import runner

    real = runner._evaluate

    def failing(point, *args):
        if point[axis] == value:
            raise FmuError("fmi2DoStep (plant)", 3, [log], 0.1)
        return real(point, *args)

    monkeypatch.setattr(runner, "_evaluate", failing)


def native_or_skip(build):
    """``build()``, where a native build failing is a test failure on a machine with a C compiler
    (a compile error in a C twin must fail the suite, not skip its tests) and one skip reason,
    said the same way for every test, where no compiler exists."""
    from dobguard.fmi.nativebuild import NativeBuildError, compiler

    try:
        return build()
    except NativeBuildError as exc:
        try:
            cc = compiler()
        except NativeBuildError:
            pytest.skip("no C compiler on this machine: the native FMUs are not built or tested")
        pytest.fail(f"the native build failed with the C compiler {cc}:\n{exc}", pytrace=False)


def _native_builds(tmp_path_factory, name):
    """Both native builds of ``name`` from the working tree: {2: FMI 2.0 path, 3: FMI 3.0 path}."""
    from dobguard.fmi.nativebuild import build_native

    dest = tmp_path_factory.mktemp(f"native_{name}")
    return native_or_skip(lambda: {v: build_native(name, v, dest) for v in (2, 3)})


@pytest.fixture(scope="session")
def native_estimator(tmp_path_factory):
    """The native CollisionEstimator FMUs, {2: FMI 2.0 path, 3: FMI 3.0 path}, built from the working tree."""
    return _native_builds(tmp_path_factory, "CollisionEstimator")


@pytest.fixture(scope="session")
def native_plant(tmp_path_factory):
    """The native BallScrewAxis FMUs, {2: FMI 2.0 path, 3: FMI 3.0 path}, built from the working tree."""
    return _native_builds(tmp_path_factory, "BallScrewAxis")


@pytest.fixture(scope="session")
def native_nc(tmp_path_factory):
    """The native NcProgram FMUs, {2: FMI 2.0 path, 3: FMI 3.0 path}, built from the working tree."""
    return _native_builds(tmp_path_factory, "NcProgram")


_exit_status = {}


def pytest_sessionfinish(session, exitstatus):
    _exit_status["code"] = int(exitstatus)


def pytest_unconfigure(config):
    """End the process with pytest's exit status once everything is reported.

    A test session loads dozens of copies of pythonfmu 0.7.0's shared library
    (one per extracted FMU instance) into this interpreter.  Twice in about 60
    runs the process then aborted *after* pytest's summary, while the C++
    statics of those libraries were torn down after Python's finalization
    ("corrupted double-linked list"); it was not reproduced in 40 scripted
    runs.  os._exit skips that teardown; every test has run and reported, and
    the exit status (failures, no tests collected) is pytest's own.
    """
    if "code" in _exit_status:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(_exit_status["code"])
