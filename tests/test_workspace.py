"""The machine's workspace: the tool cutting, touching, buckling and breaking, and the holder, against
analytic forces (k_c h f, E A / L, 3 E I / L^3, the buckling and bending limits, k p + c p'); the
C twin (FMI 2 and 3) and the pythonfmu FMU bit for bit along a path through every branch; bad
parameters and states refused naming them."""

import math

import numpy as np
import pytest
from fmpy.validation import validate_fmu

from dobguard.fmi.fmurun import FmuError, FmuInstance
from machine_workspace import ParameterError, StateError, Workspace

H = 0.000125
INPUTS = tuple(n for n in Workspace.INPUTS if n != "tool")  # the Reals; a path's eighth column is the tool
OUTPUTS = ("force_x", "force_y", "force_z", "force_peak", "tool_tip_z", "contact", "cutting", "holder_contact",
           "tool_broken", "body")
D, LO, E, SIGMA = 0.007, 0.045, 210e9, 3.0e9
DE = 0.8 * D
I_AREA = math.pi * DE ** 4 / 64


def drive(ws, path):
    """The core along ``path`` (rows of the seven Real inputs and, where it has it, the tool; each row held
    over one step): the outputs after each."""
    rows = []
    for values in path:
        for name, x in zip(INPUTS, values):
            setattr(ws, name, float(x))
        if len(values) > len(INPUTS):
            ws.tool = int(values[len(INPUTS)])
        ws.step()
        rows.append([float(getattr(ws, k)) for k in OUTPUTS])
    return np.array(rows)


def straight(start, velocity, n, speed=0.0):
    """n samples from ``start`` at constant ``velocity`` (x, y, z), the spindle at ``speed``."""
    k = np.arange(n)[:, None]
    pos = np.asarray(start) + k * H * np.asarray(velocity)
    return np.column_stack([pos, np.tile(velocity, (n, 1)), np.full(n, speed)])


# ------------------------------------------------------------------ against the analytic forces
def test_end_on_the_tool_is_e_a_over_l_up_to_buckling_then_carries_it_and_breaks():
    """Spindle stopped, the tip pressing the fixture's top (z 65 mm) at 5 mm/s (the stubby 7 mm tool of
    45 mm buckles at 101 kN, 0.88 mm in, and breaks 2 mm later)."""
    ws = Workspace()
    top = 0.065 + 0.100  # the gauge point where the tip touches
    path = straight((0.28, 0.10, top + 0.0002), (0.0, 0.0, -0.005), 5000)
    out = drive(ws, path)
    pen = top - path[:, 2]
    k_end, f_end = E * (math.pi * DE ** 2 / 4) / LO, math.pi ** 2 * E * I_AREA / (0.7 * LO) ** 2
    elastic = (pen > 0) & (k_end * pen < f_end)
    assert np.allclose(out[elastic, 2], -k_end * pen[elastic], rtol=1e-12)  # -: against the axis's - motion
    buckled = (k_end * pen >= f_end) & (pen < f_end / k_end + 0.002 - 2e-7)
    assert np.all(out[buckled, 2] == pytest.approx(-f_end, rel=1e-12))
    assert out[-1, OUTPUTS.index("tool_broken")] == 1.0 and out[-1, 2] == 0.0
    assert out[-1, OUTPUTS.index("force_peak")] == pytest.approx(f_end, rel=1e-12)
    intact = out[:, OUTPUTS.index("tool_broken")] == 0.0
    assert set(out[(pen > 1e-6) & intact, OUTPUTS.index("body")]) == {2.0}
    assert set(out[~intact, OUTPUTS.index("body")][1:]) == {0.0}  # after the breaking sample nothing touches


def test_side_on_the_tool_is_3_e_i_over_l3_up_to_its_bending_strength():
    """The tip 5 mm below the fixture's top moving +x into its x_min face (260 mm) at 20 mm/s (it bends
    at 334 N/mm and breaks at 1149 N, 3.4 mm in)."""
    ws = Workspace()
    path = straight((0.2599, 0.10, 0.060 + 0.100), (0.02, 0.0, 0.0), 3000)
    out = drive(ws, path)
    pen = path[:, 0] - 0.26
    k_side, f_side = 3 * E * I_AREA / LO ** 3, SIGMA * math.pi * DE ** 3 / (32 * LO)
    elastic = (pen > 0) & (k_side * pen < f_side)
    assert elastic.sum() > 100
    assert np.allclose(out[elastic, 0], k_side * pen[elastic], rtol=1e-12)  # against the + motion: positive
    assert out[-1, OUTPUTS.index("tool_broken")] == 1.0
    broken = np.argmax(out[:, OUTPUTS.index("tool_broken")] > 0)
    assert out[broken, 0] == pytest.approx(f_side, rel=1e-12) and np.all(out[broken + 1:, 0] == 0.0)


def test_a_touch_keeps_the_face_it_came_in_by():
    """The stopped tool entering the workpiece's side 1 mm below its top at 20 mm/s: side-on (bending) all
    the way to its break 3.4 mm in, though the top is the nearer face after 1 mm."""
    ws = Workspace()
    path = straight((0.0999, 0.10, 0.049 + 0.100), (0.02, 0.0, 0.0), 3000)
    out = drive(ws, path)
    pen = path[:, 0] - 0.10
    k_side, f_side = 3 * E * I_AREA / LO ** 3, SIGMA * math.pi * DE ** 3 / (32 * LO)
    elastic = (pen > 0) & (k_side * pen < f_side)
    assert (pen[elastic] > 0.001).any()
    assert np.allclose(out[elastic, 0], k_side * pen[elastic], rtol=1e-12) and not out[:, 2].any()
    assert out[-1, OUTPUTS.index("tool_broken")] == 1.0


def test_cutting_is_k_c_h_f_and_costs_nothing_dwelling_or_retracting():
    """Spindle at 8000/min: plunging 10 mm/s, k_c (d/2) f with f = v 60 / S; across at 25 mm/s 2 mm deep,
    k_c a_p f; dwelling and going up inside the hole, nothing."""
    ws = Workspace()
    top = 0.05 + 0.100
    plunge = straight((0.15, 0.10, top + 0.0001), (0.0, 0.0, -0.01), 2100, 8000.0)  # to 2 mm deep
    out = drive(ws, plunge)
    inside = plunge[:, 2] < top
    f_plunge = 7.0e8 * (D / 2) * (60 / 8000) * 0.01
    assert np.all(out[inside, 2] == pytest.approx(-f_plunge, rel=1e-12)) and f_plunge == pytest.approx(183.75)
    depth = top - plunge[-1, 2]
    across = straight(plunge[-1, :3], (0.025, 0.0, 0.0), 400, 8000.0)
    out = drive(ws, across)
    assert np.all(out[:, 0] == pytest.approx(7.0e8 * depth * (60 / 8000) * 0.025, rel=1e-12))
    assert np.all(out[:, 2] == 0.0)
    dwell = drive(ws, straight(across[-1, :3], (0.0, 0.0, 0.0), 100, 8000.0))
    up = drive(ws, straight(across[-1, :3], (0.0, 0.0, 0.01), 100, 8000.0))
    assert not dwell[:, :3].any() and not up[:, :3].any()
    assert dwell[:, OUTPUTS.index("contact")].all() and dwell[:, OUTPUTS.index("cutting")].all()
    assert not ws.tool_broken


def test_a_rapid_into_steel_breaks_the_turning_tool():
    """k_c of steel, 2000 N/mm2: 43.75 kN asked of a tool whose torque breaks it at 17.1 kN (aluminium's
    15.3 kN it carries)."""
    ws = Workspace(cutting_coefficient=2.0e9)
    out = drive(ws, straight((0.15, 0.10, 0.150 + 0.0001), (0.0, 0.0, -50 / 60), 40, 8000.0))
    f_torque = SIGMA / math.sqrt(3) * math.pi * DE ** 3 / 16 / (D / 2)  # 17.1 kN: 59.7 N m of torque
    first = np.argmax(out[:, 2] != 0.0)
    assert out[first, 2] == pytest.approx(-f_torque, rel=1e-12)  # the torque's limit, and broken
    assert f_torque == pytest.approx(17064, rel=1e-4)
    assert out[first, OUTPUTS.index("tool_broken")] == 1.0 and not out[first + 1:, 2].any()


def test_the_holder_is_k_p_plus_c_dp_away_from_the_body():
    """The holder (z from the gauge point up, 25 mm around the spindle) lowered at 0.1 m/s onto the
    workpiece's top edge, the tool (a 1 mm stub) just outside the workpiece."""
    ws = Workspace(tool_length=0.001)
    path = straight((0.09, 0.10, 0.05 + 0.0005), (0.0, 0.0, -0.1), 60)
    out = drive(ws, path)
    pen = 0.05 - path[:, 2]
    touching = pen > 0
    want = 5e7 * pen + 2000.0 * 0.1
    assert np.allclose(out[touching, 2], -want[touching], rtol=1e-12)
    assert out[touching, OUTPUTS.index("holder_contact")].all() and set(out[touching, OUTPUTS.index("body")]) == {1.0}


def test_the_workpiece_remembers_its_cut_floor():
    """Cut 2 mm deep, the spindle stopped: the tip in its own hole touches nothing; below the floor it
    presses end-on from the floor (E A / L), not from the workpiece's top."""
    ws = Workspace()
    top = 0.05 + 0.100
    plunge = straight((0.15, 0.10, top + 0.0001), (0.0, 0.0, -0.01), 2100, 8000.0)
    drive(ws, plunge)
    floor = ws.cut_floor
    assert floor == plunge[-1, 2] - 0.100 and floor < 0.05 - 0.0025
    up = drive(ws, straight((0.15, 0.10, floor + 0.100 + 0.0005), (0.0, 0.0, -0.001), 400, 0.0))
    assert not up[:, 2].any() and not up[:, OUTPUTS.index("contact")].any()  # 0.5 mm above down to 0.45
    down = drive(ws, straight((0.15, 0.10, floor + 0.100 - 0.0001), (0.0, 0.0, -0.001), 10, 0.0))
    pen = floor - (floor + 0.100 - 0.0001 - np.arange(10) * H * 0.001 - 0.100)
    assert np.allclose(down[:, 2], -E * (math.pi * DE ** 2 / 4) / LO * pen, rtol=1e-9)


def test_away_from_every_body_nothing():
    ws = Workspace()
    out = drive(ws, straight((0.0, 0.0, 0.3), (0.5, 0.3, -0.2), 500, 8000.0))
    assert not out[:, :4].any() and not out[:, 5:8].any()
    assert np.allclose(out[:, 4], straight((0.0, 0.0, 0.3), (0.5, 0.3, -0.2), 500)[:, 2] - 0.1, rtol=0, atol=0)


def test_bad_parameters_and_states_are_refused_naming_them():
    with pytest.raises(ParameterError, match="'fixture_z_max' must be > fixture_z_min"):
        Workspace(fixture_z_max=-1.0)
    with pytest.raises(ParameterError, match="'tool_length' must be >= 0.0001"):
        Workspace(tool_length=0.0)
    ws = Workspace()
    drive(ws, straight((0.15, 0.10, 0.1505), (0.0, 0.0, -0.01), 300, 8000.0))
    saved = ws.get_state()
    ahead = drive(ws, straight((0.15, 0.10, 0.1502), (0.01, 0.0, -0.01), 200, 8000.0))
    ws.set_state(saved)
    again = drive(ws, straight((0.15, 0.10, 0.1502), (0.01, 0.0, -0.01), 200, 8000.0))
    assert np.array_equal(ahead, again)
    for key, value, words in (("phase", 3, "phase = 3 is outside [0, 2]"), ("n", -1, "n = -1 is outside"),
                              ("force_peak", math.nan, "force_peak = nan is not finite"),
                              ("force_peak", -1.0, "force_peak = -1.0 is negative")):
        with pytest.raises(StateError, match=f"workspace state: {words.replace('[', '.').replace(']', '.')}"):
            ws.set_state({**saved, key: value})


# ------------------------------------------------------------------ the FMUs
#: The magazine of the every-branch path: tool 3 shorter and thicker than tool 0
MAGAZINE = {"tool_3_length": 0.080, "tool_3_diameter": 0.010}


def every_branch():
    """A path through every branch: free air, cutting (down, across, dwell, up), the tool touching the
    fixture side-on until it breaks, the broken tool's holder on the fixture and the table, the spindle
    switching; then tool 3 (of :data:`MAGAZINE`) in the spindle cutting, and the broken tool 0 back."""
    parts = [straight((0.15, 0.10, 0.16), (0.0, 0.0, -0.01), 1300, 8000.0),
             straight((0.15, 0.10, 0.1475), (0.02, 0.005, 0.0), 800, 8000.0),
             straight((0.166, 0.104, 0.1475), (0.0, 0.0, 0.0), 50, 8000.0),
             straight((0.166, 0.104, 0.1475), (0.0, 0.0, 0.004), 200, 0.0),  # spindle off, up in its own cut
             straight((0.166, 0.104, 0.1476), (0.0, 0.0, -0.004), 200, 0.0),  # and down below its floor
             straight((0.2595, 0.10, 0.160), (0.02, 0.0, 0.0), 3000, 8000.0),  # the fixture is never cut
             straight((0.28, 0.10, 0.0655), (0.0, 0.0, -0.05), 100, 0.0),  # the holder on the fixture
             straight((0.5, 0.5, 0.0002), (0.0, 0.0, -0.05), 60, 0.0)]  # and on the table
    tools = [np.zeros(len(p)) for p in parts]
    # tool 3: cutting down into the workpiece beside the first cut (its tip 80 mm below the gauge point)
    parts.append(straight((0.20, 0.12, 0.1305), (0.0, 0.0, -0.01), 600, 8000.0))
    tools.append(np.full(600, 3.0))
    parts.append(straight((0.20, 0.12, 0.1505), (0.0, 0.0, -0.01), 100, 8000.0))  # tool 0 again: broken
    tools.append(np.zeros(100))
    return np.column_stack([np.vstack(parts), np.concatenate(tools)])


def fmu_run(path, inputs, parameters=None):
    rows = []
    with FmuInstance(path, "ws") as inst:
        inst.initialize(dict(parameters or {}))
        vr_in = inst.vr_array(list(INPUTS))
        vr_tool = inst.vr_array(["tool"])
        import ctypes

        buf_in = (ctypes.c_double * len(INPUTS))()
        buf_tool = (ctypes.c_int32 * 1)()
        bools = ["contact", "cutting", "holder_contact", "tool_broken"]
        reals = [k for k in OUTPUTS if k not in bools + ["body"]]
        vr_r, vr_b, vr_i = inst.vr_array(reals), inst.vr_array(bools), inst.vr_array(["body"])
        buf_r, buf_b, buf_i = (ctypes.c_double * len(reals))(), inst.bool_array(4), (ctypes.c_int32 * 1)()
        for k, values in enumerate(inputs):
            buf_in[:] = [float(x) for x in values[:len(INPUTS)]]
            assert inst.raw_set_real(inst.c, vr_in, len(INPUTS), buf_in) == 0
            if len(values) > len(INPUTS):
                buf_tool[0] = int(values[len(INPUTS)])
                assert inst.raw_set_integer(inst.c, vr_tool, 1, buf_tool) == 0
            assert inst.raw_do_step(inst.c, k * H, H, 1) == 0
            inst.raw_get_real(inst.c, vr_r, len(reals), buf_r)
            inst.raw_get_boolean(inst.c, vr_b, 4, buf_b)
            inst.raw_get_integer(inst.c, vr_i, 1, buf_i)
            rows.append([*buf_r, *[float(bool(b)) for b in buf_b], float(buf_i[0])])
    return np.array(rows)


@pytest.fixture(scope="module")
def workspace_fmus(tmp_path_factory):
    from conftest import native_or_skip
    from dobguard.fmi.builds import build
    from dobguard.fmi.nativebuild import build_native

    dest = tmp_path_factory.mktemp("workspace")
    out = native_or_skip(lambda: {v: build_native("Workspace", v, dest) for v in (2, 3)})
    out["python"] = build("Workspace", dest)
    return out


@pytest.mark.parametrize("build", (2, 3, "python"), ids=("fmi2", "fmi3", "pythonfmu"))
def test_the_fmus_are_the_core_bit_for_bit_along_every_branch(workspace_fmus, build):
    assert validate_fmu(str(workspace_fmus[build])) == []
    path = every_branch()
    ref = drive(Workspace(**MAGAZINE), path)
    got = fmu_run(workspace_fmus[build], path, MAGAZINE)
    assert got.tobytes() == ref.tobytes(), np.argwhere(got != ref)[:3]
    # tool 3 came intact and cut with its own length and diameter; tool 0 came back broken
    three = path[:, len(INPUTS)] == 3.0
    assert not ref[three, OUTPUTS.index("tool_broken")].any() and ref[three, OUTPUTS.index("cutting")].any()
    assert np.array_equal(ref[three, OUTPUTS.index("tool_tip_z")], path[three, 2] - 0.080)
    assert ref[-100:, OUTPUTS.index("tool_broken")].all() and not ref[-100:, OUTPUTS.index("contact")].any()
    # the path did go through every branch
    assert ref[:, OUTPUTS.index("tool_broken")].any() and ref[:, OUTPUTS.index("holder_contact")].any()
    assert ref[:, OUTPUTS.index("cutting")].any() and (ref[:, OUTPUTS.index("contact")] > ref[:, OUTPUTS.index("cutting")]).any()
    assert {1.0, 2.0, 3.0} <= set(ref[:, OUTPUTS.index("body")])


def test_a_bad_box_refuses_initialization_naming_it(workspace_fmus):
    for build in (2, 3, "python"):
        with FmuInstance(workspace_fmus[build], "bad") as inst:
            with pytest.raises(FmuError, match="'workpiece_x_max' must be > workpiece_x_min"):
                inst.initialize({"workpiece_x_max": 0.0})
