"""Initialization Mode: every FMU returns the initial values its parameters and inputs give so far.

The outputs of the plant, the NC and the workspace are ``initial="calculated"``: a get in Initialization
Mode must return what the initialization computes from the values set until then (FMI 2.0 sec. 3.2.3,
FMI 3.0 sec. 3.2.1), computed again after any later set.  A master that passes its connections there
(OMSimulator does, before it leaves the mode) hands the next FMU these values: the workspace its
gauge point's true start, the NC's first point to the drives.  Checked against the cores, in every build;
a parameter the initialization refuses is an error there that names it, as at exitInitializationMode.
"""

import pytest

from dobguard.fmi.fmurun import FmuError, FmuInstance

BUILDS = ("native2", "native3", "python")


@pytest.fixture(scope="module")
def workspace_fmus(tmp_path_factory):
    from conftest import native_or_skip

    from dobguard.fmi.builds import build
    from dobguard.fmi.nativebuild import build_native

    dest = tmp_path_factory.mktemp("ws_init")
    out = {"python": build("Workspace", dest)}
    out.update(native_or_skip(lambda: {f"native{v}": build_native("Workspace", v, dest) for v in (2, 3)}))
    return out


def _fmu(request, which, build):
    if build == "python":
        return request.getfixturevalue({"plant": "plant_fmu", "nc": "nc_fmu", "estimator": "estimator_fmu"}[which])
    return request.getfixturevalue(f"native_{which}")[int(build[-1])]


@pytest.mark.parametrize("build", BUILDS)
def test_the_drive_gives_its_start_position_before_it_leaves_initialization(request, build):
    with FmuInstance(_fmu(request, "plant", build), "plant") as f:
        f.enter_initialization({"start_position": 0.2345})
        got = f.get(["position_true", "position_reference", "velocity_true"])
        assert got == {"position_true": 0.2345, "position_reference": 0.2345, "velocity_true": 0.0}
        f.set({"start_position": 0.1})  # a later set: computed again
        assert f.get(["position_true"])["position_true"] == 0.1
        f.exit_initialization()
        assert f.get(["position_true"])["position_true"] == 0.1


@pytest.mark.parametrize("build", BUILDS)
def test_the_nc_gives_the_first_point_of_its_program(request, build):
    from nc_program.core import NcProgram
    from nc_program.variables import PROGRAMS

    names = ["position_x", "position_y", "position_z", "line", "cutting"]
    for k in (PROGRAMS.index("crash_z_minus.path") + 1, PROGRAMS.index("pocket_drill.path") + 1):
        core = NcProgram(program=k)
        with FmuInstance(_fmu(request, "nc", build), "nc") as f:
            f.enter_initialization({"program": k})
            assert f.get(names) == {n: getattr(core, n) for n in names}
            assert f.get(["position_z"])["position_z"] == core.table.start[2]


@pytest.mark.parametrize("build", BUILDS)
def test_the_workspace_gives_the_force_of_the_inputs_set_in_initialization(workspace_fmus, build):
    from machine_workspace.core import Workspace

    # the tip 10 um into the workpiece's top, the spindle standing: an end-on touch, pushing the tool up
    inputs = {"position_x": 0.15, "position_y": 0.10, "position_z": 0.05 + 0.100 - 0.00001}
    core = Workspace()
    for name, value in inputs.items():
        setattr(core, name, value)
    core.reset()
    names = list(Workspace.OUTPUTS)
    with FmuInstance(workspace_fmus[build], "workspace") as f:
        f.enter_initialization({})
        assert f.get(["contact"]) == {"contact": False}  # the default inputs: in the air
        f.set(inputs)
        got = f.get(names)
        assert got["contact"] and got["force_z"] < 0.0 and not got["tool_broken"]
        assert got == {n: getattr(core, n) for n in names}
        f.exit_initialization()
        assert f.get(names) == got


@pytest.mark.parametrize("build", ("native2", "native3"))
def test_a_refused_parameter_is_an_error_at_the_get_naming_it(request, build):
    from nc_program.variables import PROGRAMS

    with FmuInstance(_fmu(request, "nc", build), "nc") as f:
        f.enter_initialization({"program": len(PROGRAMS) + 1})
        with pytest.raises(Exception):
            f.get(["position_x"])
        assert any(f"parameter 'program' must be <= {len(PROGRAMS)}, got {len(PROGRAMS) + 1}" in m
                   and "NcProgram has no initial values" in m for m in f.messages), f.messages


def test_a_refused_parameter_is_logged_at_the_get_by_the_python_build(nc_fmu):
    """pythonfmu 0.7.0 cannot return an error from a get: the error is logged, and the initialization
    is refused at exitInitializationMode as before."""
    from nc_program.variables import PROGRAMS

    with FmuInstance(nc_fmu, "nc") as f:
        f.enter_initialization({"program": len(PROGRAMS) + 1})
        f.get(["position_x"])
        n = len(PROGRAMS)
        assert any(f"NcProgram has no initial values: parameter 'program' must be <= {n}, got {n + 1}" in m
                   for m in f.messages), f.messages
        with pytest.raises(FmuError, match=f"NcProgram not initialized: parameter 'program' must be <= {n}, got {n + 1}"):
            f.exit_initialization()


@pytest.mark.parametrize("build", BUILDS)
def test_the_estimators_outputs_are_its_start_values_in_initialization(request, build):
    """Its outputs are ``exact``: what a get returns there is what the first step starts from."""
    names = ["force_collision", "detection_time", "collision", "detection_count"]
    with FmuInstance(_fmu(request, "estimator", build), "estimator") as f:
        f.enter_initialization({"threshold": 500.0})
        before = f.get(names)
        f.exit_initialization()
        assert f.get(names) == before == {"force_collision": 0.0, "detection_time": -1.0, "collision": False,
                                          "detection_count": 0}
