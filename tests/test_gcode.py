"""Part programs: the G-code subset read into machine-coordinate blocks (modal state, units,
offsets, arcs, errors naming the line), and their plan into the NC's path table against the
S-curve's analytic times, the machine's limits and the geometry (radius, endpoints, helix)."""

import math
from pathlib import Path

import numpy as np
import pytest

from ballscrew_axis.core import s_curve
from dobguard.machine.gcode import ProgramError, read_program
from dobguard.machine.planner import MachineLimits, plan
from dobguard.machine.programs import EXAMPLES_DIR, Setup, example_tables, plan_program
from nc_program import NcProgram, PathTable
from nc_program.core import PROGRAMS_DIR

H = 0.000125
#: The frame these tests' numbers are written in: G54 at the machine's origin, a travel they stay inside
#: (the machine's own set-up and soft limits: tests/test_part_programs.py)
FRAME = Setup(work_offsets={54: (0.0, 0.0, 0.0)}, travel=((-1.0, 1.0), (-1.0, 1.0), (-1.0, 1.0)), start=(0.0, 0.0, 0.0))


def read(text, **kw):
    """:func:`read_program` in :data:`FRAME` (its arguments over it)."""
    return read_program(text, setup=kw.pop("setup", FRAME), **kw)


def run(table, extra=0.05):
    nc = NcProgram(table=table, start_delay=0.0)
    return nc.simulate(int(table.end_time / H) + int(extra / H))


# ------------------------------------------------------------------ reading
def test_modal_state_units_and_distance_modes():
    prog = read("G21 G90\nG0 X10 Y20\nZ5\nG91 X1 Y-2\nG20 G90 G1 X1 F10\nG91 Y0.5 F10\n", start=(0.0, 0.0, 0.0))
    ends = [b.end for b in prog.blocks]
    assert ends[0] == pytest.approx((0.010, 0.020, 0.0), abs=1e-15)
    assert ends[1] == pytest.approx((0.010, 0.020, 0.005), abs=1e-15)  # G0 stays in effect
    assert ends[2] == pytest.approx((0.011, 0.018, 0.005), abs=1e-15)  # incremental from there
    assert ends[3] == pytest.approx((0.0254, 0.018, 0.005), abs=1e-15)  # one inch
    assert ends[4] == pytest.approx((0.0254, 0.018 + 0.0127, 0.005), abs=1e-15)
    assert [b.kind for b in prog.blocks] == ["rapid", "rapid", "rapid", "feed", "feed"]
    # F on the line of a G20 is in the units before it (RS274/NGC sets the feed first: LinuxCNC's 10 mm/min)
    assert prog.blocks[3].feed == pytest.approx(10 * 0.001 / 60)
    assert prog.blocks[4].feed == pytest.approx(10 * 0.0254 / 60)  # F in inches per minute
    assert prog.final == ends[-1]


def test_work_and_tool_length_offsets_place_the_spindle():
    """The programmed point is the tool tip in G54's coordinates: the machine z is that point plus the
    work offset plus the tool's length; axes a block does not name keep their machine position."""
    prog = read("G54 G0 X10 Y20\nG43 H2 Z5\nG49 Z5\n", tool_offsets={2: 0.120},
                        work_offset=(0.1, 0.2, 0.05), start=(0.0, 0.0, 0.4))
    a, b, c = (blk.end for blk in prog.blocks)
    assert a == pytest.approx((0.11, 0.22, 0.4), abs=1e-15)
    assert b == pytest.approx((0.11, 0.22, 0.05 + 0.120 + 0.005), abs=1e-15)
    assert c == pytest.approx((0.11, 0.22, 0.055), abs=1e-15)
    short = read("G54 G43 H2 G0 Z5\n", tool_offsets={2: 0.115}, work_offset=(0.1, 0.2, 0.05),
                         start=(0.0, 0.0, 0.4))
    assert short.blocks[0].end[2] - b[2] == pytest.approx(-0.005, abs=1e-15)  # 5 mm short: 5 mm lower


def test_arcs_by_centre_and_by_radius_both_ways():
    # a quarter circle of 10 mm counter-clockwise from (10, 0) about the origin
    ij = read("G1 X10 Y0 F100\nG3 X0 Y10 I-10 J0\n").blocks[1]
    r = read("G1 X10 Y0 F100\nG3 X0 Y10 R10\n").blocks[1]
    r_long = read("G1 X10 Y0 F100\nG3 X0 Y10 R-10\n").blocks[1]
    cw = read("G1 X10 Y0 F100\nG2 X0 Y10 R10\n").blocks[1]
    assert ij.center == pytest.approx((0.0, 0.0), abs=1e-15) and r.center == pytest.approx((0.0, 0.0), abs=1e-15)
    assert ij.sweep == pytest.approx(math.pi / 2) and r_long.sweep == pytest.approx(3 * math.pi / 2)
    assert r_long.center == pytest.approx((0.01, 0.01), abs=1e-15)
    assert cw.center == pytest.approx((0.01, 0.01), abs=1e-15) and cw.sweep == pytest.approx(-math.pi / 2)
    assert ij.length == pytest.approx(0.010 * math.pi / 2)
    full = read("G1 X10 Y0 F100\nG2 I-10 J0\n").blocks[1]  # no end given: a full circle
    assert full.sweep == pytest.approx(-2 * math.pi) and full.end == full.start
    helix = read("G1 X10 Y0 Z0 F100\nG3 X0 Y10 Z-3 I-10 J0\n").blocks[1]
    assert helix.length == pytest.approx(math.hypot(0.010 * math.pi / 2, 0.003))


def test_comments_line_numbers_and_program_end():
    prog = read("%\n(setup) N10 G0 X1 ; to x\nN20 G0 (inline) Y2\nN30 M30\nG0 X99 (not read)\n%\n")
    assert [b.number for b in prog.blocks] == [10, 20] and [b.line for b in prog.blocks] == [2, 3]
    assert prog.end_line == 4 and prog.final[0] == pytest.approx(0.001)
    spindle = read("S8000 M3\nG1 X5 F100\nM5\nG1 X6\n").blocks
    assert [b.cutting for b in spindle] == [True, False]
    assert spindle[0].spindle_speed == 8000.0


@pytest.mark.parametrize("text, words", [
    ("G0 X1\nG41 D1\n", "program:2: cutter compensation (G41) is not supported"),
    ("G18 G0 X1\n", "program:1: the XZ plane (G18) is not supported"),
    ("G0 G1 X1\n", "program:1: two codes of the motion group (G0, G1)"),
    ("G1 X1\n", "program:1: a feed move with no feed rate F set"),
    ("X1\n", "program:1: a move with no motion mode"),
    ("G1 X10 Y0 F100\nG3 X0 Y11 I-10 J0\n", "program:2: the end is not on the arc"),
    ("G1 X10 Y0 F100\nG3 X0 Y10 R4\n", "program:2: the radius R 4 is less than half the chord"),
    ("G1 X10 Y0 F100\nG3 X0 Y10 R10 I-10\n", "program:2: an arc with both R and I/J"),
    ("G1 X10 Y0 F100\nG3 X0 Y10\n", "program:2: an arc needs its centre"),
    ("G1 X10 F100 (open comment\n", "program:1: a comment '(' is not closed"),
    ("G43 Z5\n", "program:1: a move with no motion mode"),
    ("G43 H3 Z5\n", "program:1: H3 is not in the tool offset table"),
    ("G4 X1 P1\n", "program:1: G4 with a motion on the same line"),
    ("G4\n", "program:1: G4 needs P"),
    ("G1 X1 F0\n", "program:1: the feed rate F must be > 0"),
    ("G0 X1 X2\n", "program:1: X given twice"),
    ("G0 X1 $\n", "program:1: cannot read '$'"),
    ("M0\n", "program:1: M0 (program stop) needs an operator"),
    ("M4.5\n", "program:1: M4.5 is not supported"),
    ("G1 X1 F100 I2\n", "program:1: I without an arc"),
    ("G54.1 X1\n", "program:1: G54.1 is not supported"),
])
def test_what_the_subset_refuses_names_the_line(text, words):
    with pytest.raises(ProgramError) as exc:
        read(text, tool_offsets={1: 0.1})
    assert words in str(exc.value)
    line = int(words.split(":")[1])
    assert repr(text.splitlines()[line - 1].strip()) in str(exc.value)  # the line as written


# ------------------------------------------------------------------ planning
def test_a_line_takes_the_s_curve_time_and_ends_where_programmed():
    limits = MachineLimits()
    prog = read("G1 X30 Y40 F1500\n")  # 50 mm at 25 mm/s
    table = plan(prog, limits)
    segments = s_curve(0.05, 0.025, limits.acceleration, limits.jerk)
    assert table.end_time == pytest.approx(sum(d for d, _ in segments), rel=1e-15)
    r = run(table)
    end = np.array([r[f"position_{a}"][-1] for a in "xyz"])
    assert end == pytest.approx([0.03, 0.04, 0.0], abs=1e-15)
    speed = np.hypot(r["velocity_x"], r["velocity_y"])
    assert speed.max() == pytest.approx(0.025, rel=1e-9)
    # the direction is the line's throughout
    moving = speed > 1e-6
    assert np.allclose(r["velocity_y"][moving] / r["velocity_x"][moving], 4 / 3, rtol=1e-9)


def test_each_axis_within_the_machines_limits_and_the_references_consistent():
    """Velocities are the positions' derivative, accelerations the velocities' (central differences
    within their O(h^2) and O(j h) errors); every axis within feed, acceleration and jerk."""
    limits = MachineLimits()
    table = example_tables()["pocket_drill.path"]
    r = run(table)
    for a in "xyz":
        p, v, acc = r[f"position_{a}"], r[f"velocity_{a}"], r[f"acceleration_{a}"]
        assert np.max(np.abs(v)) <= limits.rapid * (1 + 1e-9)
        assert np.max(np.abs(acc)) <= limits.acceleration * (1 + 1e-9) + 0.0  # centripetal within it too
        assert np.max(np.abs(np.diff(p) / H - (v[1:] + v[:-1]) / 2)) < limits.jerk * H * H
        assert np.max(np.abs(np.diff(v) / H - (acc[1:] + acc[:-1]) / 2)) < limits.jerk * H
        assert np.max(np.abs(np.diff(acc))) <= 2 * limits.jerk * H * (1 + 1e-6)


def test_an_arc_keeps_its_radius_and_its_speed_limit():
    limits = MachineLimits(acceleration=0.5)
    prog = read("G1 X10 Y0 F100\nG3 X-10 Y0 Z-4 I-10 J0 F6000\n")  # 100 mm/s asked on R 10 mm
    table = plan(prog, limits)
    r = run(table)
    on_arc = r["line"] == 2
    radius = np.hypot(r["position_x"][on_arc], r["position_y"][on_arc])
    assert np.max(np.abs(radius - 0.010)) < 1e-15
    speed = np.sqrt(r["velocity_x"] ** 2 + r["velocity_y"] ** 2 + r["velocity_z"] ** 2)[on_arc]
    assert speed.max() == pytest.approx(math.sqrt(0.5 * 0.010), rel=1e-6)  # sqrt(a R), not the 0.1 m/s
    # the helix: z linear in the arc angle
    angle = np.unwrap(np.arctan2(r["position_y"][on_arc], r["position_x"][on_arc]))
    z = r["position_z"][on_arc]
    assert np.allclose(z, 0.0 - 0.004 * angle / math.pi, atol=1e-12)


def test_exact_stop_between_blocks_and_dwell():
    table = plan(read("G1 X10 F600\nG4 P0.25\nG1 Y10\n"))
    r = run(table)
    t = np.arange(r["line"].size) * H + H  # each row is the point for the next sample
    dwell = r["line"] == 2
    assert dwell.sum() == pytest.approx(0.25 / H, abs=1)
    assert np.all(r["velocity_x"][dwell] == 0) and np.all(r["position_x"][dwell] == pytest.approx(0.01, abs=1e-15))
    assert np.ptp(t[dwell]) == pytest.approx(0.25, abs=2 * H)


def test_feed_override_scales_the_feeds_and_leaves_the_rapids():
    prog = read("G0 X100\nG1 X200 F3000\n")
    slow = plan(prog, MachineLimits(feed_override=0.5))
    fast = plan(prog)
    rapid_end = [p[0] for p in fast.phases if p[1] == 1][0]
    assert [p[0] for p in slow.phases if p[1] == 1][0] == rapid_end
    assert slow.end_time - rapid_end > 1.9 * (fast.end_time - rapid_end)


def test_the_table_file_round_trips_exactly():
    table = example_tables()["pocket_drill.path"]
    again = PathTable.parse(table.text())
    assert again.text() == table.text()
    assert again.phases == table.phases and again.blocks == table.blocks


def test_the_shipped_table_is_the_shipped_programs_plan():
    """programs/pocket_drill.path (which the FMUs carry) is pocket_drill.nc planned with the default set-up
    (regenerate with dobguard.machine.programs.write_example_tables())."""
    names = sorted(p.stem for p in EXAMPLES_DIR.glob("*.nc"))
    assert names and sorted(p.stem for p in Path(PROGRAMS_DIR).glob("*.path")) == names
    for name, table in example_tables().items():
        assert (Path(PROGRAMS_DIR) / name).read_text() == table.text(), name


def test_an_offset_entered_short_lowers_every_z_under_it():
    base = plan_program(EXAMPLES_DIR / "pocket_drill.nc")
    short = plan_program(EXAMPLES_DIR / "pocket_drill.nc", Setup().with_offset_error(-0.005))
    assert base.start == short.start
    deepest = min(b.p0[2] for b in base.blocks[2:]), min(b.p0[2] for b in short.blocks[2:])
    assert deepest[1] - deepest[0] == pytest.approx(-0.005, abs=1e-12)


def test_the_plan_command_writes_the_table_and_names_a_bad_line(tmp_path, capsys):
    from dobguard.cli import main

    out = tmp_path / "short.path"
    assert main(["plan", "dobguard/data/machine/pocket_drill.nc", "--out", str(out), "--tool-offset-error",
                 "-0.005"]) == 0
    want = plan_program(EXAMPLES_DIR / "pocket_drill.nc", Setup().with_offset_error(-0.005))
    assert out.read_text() == want.text()
    assert "20 blocks" in capsys.readouterr().out
    bad = tmp_path / "bad.nc"
    bad.write_text("G21 G90\nG0 X10\nG41 D1\n")
    assert main(["plan", str(bad), "--out", str(tmp_path / "bad.path")]) == 2
    assert "bad.nc:3: cutter compensation (G41) is not supported" in capsys.readouterr().err
    assert not (tmp_path / "bad.path").exists()


def test_a_wrong_program_line_runs_its_g1_as_a_rapid():
    text = "G21 G90\nG0 X10\nG1 X20 F600\nG1 X30\n"
    right, wrong = read(text), read(text, rapid_lines=[3])
    assert [b.kind for b in right.blocks] == ["rapid", "feed", "feed"]
    assert [b.kind for b in wrong.blocks] == ["rapid", "rapid", "feed"] and wrong.blocks[1].feed == 0.0
    assert [b.end for b in wrong.blocks] == [b.end for b in right.blocks]
    assert wrong.blocks[2].feed == right.blocks[2].feed  # the modal feed stays the program's
    with pytest.raises(ProgramError, match="program:2: rapid_lines: the line has no G1 move"):
        read(text, rapid_lines=[2])
