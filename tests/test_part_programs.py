"""Real part programs on the machine (issue 41): the G-code CAM posts write, read with RS274/NGC's
semantics (G54 from the start, modal arcs, the closing %, spirals to an arc's programmed end, canned
cycles, G28/G53, tool changes), soft limits, and every program compared with two peer interpreters:
LinuxCNC's own (its interpreter's Python module, Debian's linuxcnc-uspace: every move, arc centre and
turns, feed, dwell and tool change at 1e-9 m) and pygcode (every end point and move kind at 1e-9 m)."""

import json
import math
import os
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from dobguard.machine.gcode import ProgramError, read_program
from dobguard.machine.planner import plan
from dobguard.machine.programs import EXAMPLES_DIR, plan_program
from dobguard.machine.setup import Setup, Tool
from nc_program import NcProgram, PathTable

H = 0.000125
SETUP = Setup()
#: The set-up as Debian 12's LinuxCNC (2.9.0~pre1) runs it: its G73/G83 rapid back to 0.010 in above the
#: last peck (later versions take the INI's G83_PECK_CLEARANCE, 1 mm on a metric machine: the default here)
PEER_SETUP = Setup(peck_clearance=0.254e-3)


def read(text, **kw):
    return read_program(text, **kw)


def ends(prog):
    return [tuple(round(x, 12) for x in b.end) for b in prog.blocks]


# ------------------------------------------------------------------ the four wrong results
def test_g54_is_in_effect_from_the_start():
    """RS274/NGC (and every control) starts in G54: the first move of a program that never writes G54
    goes where LinuxCNC puts it, (110, 60, 60) mm with the set-up's work offset (it went to (10, 10, 10))."""
    prog = read("G0 X10 Y10 Z10\n")
    assert prog.blocks[0].end == pytest.approx((0.110, 0.060, 0.060), abs=1e-15)
    assert read("G54 G0 X10 Y10 Z10\n").blocks[0].end == prog.blocks[0].end


def test_a_modal_arc_line_with_only_i_and_j_is_a_full_circle():
    """Under modal G2, a line ``I5 J0`` is a full circle (LinuxCNC's enhance_block takes it); it was dropped."""
    prog = read("G0 X20 Y20 Z5\nG2 X20 Y20 I5 J0 F300\nI5 J0\nG3 I-5 J0\nJ5\n")
    arcs = [b for b in prog.blocks if b.center is not None]
    assert len(arcs) == 4 and [b.kind for b in arcs] == ["arc_cw", "arc_cw", "arc_ccw", "arc_ccw"]
    assert all(abs(abs(b.sweep) - 2 * math.pi) < 1e-12 and b.end == b.start for b in arcs)
    assert arcs[1].center == pytest.approx((0.125, 0.070), abs=1e-15)  # I5 from X20 (machine 0.120)


def test_the_closing_percent_ends_the_program():
    """A line after the closing % is not read (the machine drove 720 mm through the workpiece)."""
    prog = read("%\nG0 X10 Y10 Z20\n%\nG0 X500 Y500 Z-200\n")
    assert len(prog.blocks) == 1 and prog.end_line == 3
    with pytest.raises(ProgramError, match="opens with % and neither closes with % nor ends with M2 or M30"):
        read("%\nG0 X10 Y10 Z20\n")
    assert read("%\nG0 X10 Y10 Z20\nM30\n").end_line == 3  # M30 ends it before a closing %


def test_an_arc_ending_off_its_circle_is_a_spiral_to_its_programmed_end():
    """An end a few microns off the start's circle (a post's rounding) is accepted within LinuxCNC's
    tolerances and the NC moves on a spiral to it: the reference is continuous at the block change (it
    jumped by the radius error in one sample, 72 mm/s) and ends where programmed; beyond the tolerance the
    line is refused."""
    text = "G0 X40 Y40 Z10\nG1 Z-1 F600\nG1 X50 F1200\nG3 X58.66 Y55. I0 J10\nG1 X70\n"
    prog = read(text)
    arc = prog.blocks[3]
    assert arc.end_radius != arc.radius and abs(arc.end_radius - arc.radius) < 0.0283e-3
    table = plan(prog)
    nc = NcProgram(table=table, start_delay=0.0)
    r = nc.simulate(int(table.end_time / H) + 400)
    pos = np.column_stack([r[f"position_{a}"] for a in "xyz"])
    near = np.isin(r["line"][1:], (3, 4, 5)) & np.isin(r["line"][:-1], (3, 4, 5))
    step = np.linalg.norm(np.diff(pos, axis=0), axis=1)[near]
    assert step.max() <= 0.020 * H * (1 + 1e-6)  # never beyond the 1200 mm/min, nor a jump at a block change
    on_arc = r["line"] == 4
    last = np.flatnonzero(on_arc)[-1]
    assert pos[last] == pytest.approx(arc.end, abs=1e-9)  # its programmed end
    # the velocity reference is the position's derivative on the spiral too
    v = np.column_stack([r[f"velocity_{a}"] for a in "xyz"])
    k = np.flatnonzero(on_arc)[10:-10]
    assert np.max(np.abs((pos[k + 1] - pos[k - 1]) / (2 * H) - v[k])) < 5e-6  # O(jerk h^2)
    # LinuxCNC's tolerances: 0.0283 mm absolute or 0.1 % (mm programs), 0.00283 in (inch programs)
    read("G0 X0 Y0 Z10\nG1 X10 F100\nG3 X0 Y10.02 I-10 J0\n")  # 0.02 mm off: a spiral
    with pytest.raises(ProgramError, match="the end is not on the arc"):
        read("G0 X0 Y0 Z10\nG1 X10 F100\nG3 X0 Y10.04 I-10 J0\n")  # 0.04 mm on a 10 mm radius: 0.4 %
    read("G0 X0 Y0 Z10\nG1 X100 F100\nG3 X0 Y100.09 I-100 J0\n")  # 0.09 mm on 100 mm: 0.09 %
    with pytest.raises(ProgramError, match="an arc of radius 0"):
        read("G0 X0 Y0 Z10\nG1 X10 F100\nG3 X10.001 Y0 I-0.001 J0\n")


# ------------------------------------------------------------------ what CAM posts write
def test_the_shipped_cam_programs_plan_and_their_words_are_read():
    """Every shipped program plans; between them they write every word of the dialect CAM posts use."""
    words = set()
    for path in sorted(EXAMPLES_DIR.glob("*.nc")):
        table = plan_program(path)
        assert table.blocks and table.end_time > 0, path.name
        for letter, number in re.findall(r"([GMT])\s*(\d+(?:\.\d)?)", re.sub(r"\(.*?\)", "", path.read_text())):
            words.add(f"{letter}{float(number):g}")  # G00 as G0
    expected = {"G0", "G1", "G2", "G3", "G4", "G17", "G20", "G21", "G28", "G40", "G43", "G49", "G53", "G54", "G61",
                "G64", "G73", "G80", "G81", "G82", "G83", "G90", "G91", "G91.1", "G90.1", "G94", "G98", "G99", "M1",
                "M2", "M3", "M5", "M6", "M7", "M8", "M9", "M30", "T2", "T3", "T4"}
    assert expected <= words, expected - words
    assert len(list(EXAMPLES_DIR.glob("cam_*.nc"))) >= 10


def test_canned_cycles_expand_as_rs274ngc_defines_them():
    """G81 at an initial level above R with G98: the XY move at that level, a rapid to R, the feed to
    Z, the rapid back to the initial level; G99 to R; G83 pecks by Q, out to R, back to 1 mm above the
    last depth; G73 out by the clearance alone; G82 dwells P at the bottom; G91 with L repeats."""
    prog = read("G0 X10 Y10 Z10\nG98 G81 X20 Y20 Z-5 R2 F100\n")
    kinds = [(b.kind, tuple(round(x * 1e3, 6) for x in b.end)) for b in prog.blocks[1:]]
    o = (100.0, 50.0, 50.0)
    at = lambda x, y, z: tuple(round(v, 6) for v in (o[0] + x, o[1] + y, o[2] + z))  # noqa: E731
    assert kinds == [("rapid", at(20, 20, 10)), ("rapid", at(20, 20, 2)), ("feed", at(20, 20, -5)),
                     ("rapid", at(20, 20, 10))]
    g99 = read("G0 X10 Y10 Z10\nG99 G81 X20 Y20 Z-5 R2 F100\n").blocks[-1]
    assert g99.end[2] == pytest.approx(0.052)
    peck = read("G0 X0 Y0 Z5\nG99 G83 Z-7 R2 Q3 F100\n").blocks[1:]
    zs = [round(b.end[2] * 1e3 - 50.0, 9) for b in peck]
    assert zs == [2.0, -1.0, 2.0, 0.0, -4.0, 2.0, -3.0, -7.0, 2.0]
    assert [b.kind for b in peck] == ["rapid", "feed", "rapid", "rapid", "feed", "rapid", "rapid", "feed", "rapid"]
    chip = read("G0 X0 Y0 Z5\nG99 G73 Z-7 R2 Q3 F100\n").blocks[1:]
    assert [round(b.end[2] * 1e3 - 50.0, 9) for b in chip] == [2.0, -1.0, 0.0, -4.0, -3.0, -7.0, 2.0]
    dwell = read("G0 X0 Y0 Z5\nG82 Z-3 R1 P0.4 F100\n").blocks
    assert [b.kind for b in dwell][-2:] == ["dwell", "rapid"] and dwell[-2].dwell == 0.4
    repeats = read("G0 X0 Y0 Z5\nG91 G81 X10 Z-4 R-3 L3 F100\n").blocks[1:]
    bottoms = [b.end for b in repeats if b.kind == "feed"]
    assert [round(p[0] * 1e3 - 100.0, 9) for p in bottoms] == [10.0, 20.0, 30.0]
    assert {round(p[2] * 1e3 - 50.0, 9) for p in bottoms} == {-2.0}  # R 3 below 5, Z 4 below R


def test_home_machine_coordinates_and_tool_changes():
    """G28 through its intermediate point to the home position (only the named axes), G28 alone straight
    home; G53 in machine coordinates whatever the offsets; T M6 changes the tool in the spindle (its
    number on every block after), G43 without H takes the offset of the tool in the spindle."""
    prog = read("G0 X10 Y10 Z20\nG28 G91 Z0\nG90\nG28\nT2 M6\nG43 G0 X0 Y0 Z10\nG53 G0 Z250\nT3 M6\nG49 G0 Z30\n")
    b = prog.blocks
    assert b[1].end == pytest.approx((0.110, 0.060, 0.300))  # z home, x y where they were
    assert b[2].end == pytest.approx(SETUP.home)
    assert b[3].end == pytest.approx((0.100, 0.050, 0.050 + 0.085 + 0.010)) and b[3].tool == 2
    assert b[4].end == pytest.approx((0.100, 0.050, 0.250)) and b[4].tool == 2
    assert b[5].end == pytest.approx((0.100, 0.050, 0.080)) and b[5].tool == 3
    assert [blk.spindle for blk in read("S5000 M3\nG0 X1\nT2 M6\nG0 X2\nM4\nG0 X3\n").blocks] == [True, False, True]


def test_operator_words_program_numbers_and_block_delete():
    prog = read("%\nO1234 (NAME)\nG0 X10 Y10 Z10\n/G0 X20\nM1\nM7\nM8\nM9\nG61\nG64 P0.01 Q0.01\nG40 G80 G94 G17\nM2\n"
                "G0 X99\n")
    assert [round(b.end[0] * 1e3 - 100, 9) for b in prog.blocks] == [10.0, 20.0] and prog.end_line == 12
    skipped = read("G0 X10 Y10 Z10\n/G0 X20\n", setup=Setup(block_delete=True))
    assert len(skipped.blocks) == 1
    assert read("G0 G17 G40 G49 G80 G90 X10 Y10 Z10\n").blocks[0].kind == "rapid"  # Fanuc posts' safety line


@pytest.mark.parametrize("text, words", [
    ("#1 = 5\nG0 X#1\n", "program:1: parameters (#) and expressions ([ ]) are not supported"),
    ("G0 X[1+2]\n", "program:1: parameters (#) and expressions ([ ]) are not supported"),
    ("o100 sub\nG0 X1\no100 endsub\n", "program:1: O words (subroutines, loops, conditions) are not supported"),
    ("G0 X1\nG41 D1\n", "program:2: cutter compensation (G41) is not supported"),
    ("G42 D1\n", "program:1: cutter compensation (G42) is not supported"),
    ("G18 G0 X1\n", "program:1: the XZ plane (G18) is not supported"),
    ("G19\n", "program:1: the YZ plane (G19) is not supported"),
    ("G0 X5000.\n", "program:1: soft limit: the move takes axis x to 5.1 m, beyond its travel [-0.05, 0.5] m"),
    ("G0 X10 Y10 Z10\nG1 Z-400 F100\n", "program:2: soft limit: the move takes axis z to -0.35 m"),
    ("G0 X0 Y300 Z10\nG2 X0 Y300 I0 J-260 F100\n", "program:2: soft limit: the move takes axis y to -0.17 m"),
    ("G0 X1" + "1" * 400 + "\n", "program:1: the number of X is out of range (401 characters)"),
    ("", "program: an empty program"),
    ("(only a comment)\n", "program: an empty program"),
    ("T9 M6\n", "program:1: T9 is not in the tool table (tools 1, 2, 3, 4)"),
    ("M6\n", "program:1: M6 with no tool selected (T)"),
    ("G55 G0 X1\n", "program:1: G55: its work offset is not in the set-up (it has G54)"),
    ("G0 X0 Y0 Z5\nG81 Z-1 F100\n", "program:2: G81 needs R, the retract plane"),
    ("G0 X0 Y0 Z5\nG83 Z-5 R1 F100\n", "program:2: G83 needs Q, the peck depth, > 0"),
    ("G0 X0 Y0 Z5\nG81 X1 Z3 R1 F100\n", "program:2: the R plane (1) is below the hole's bottom Z (3)"),
    ("G0 X0 Y0 Z5\nG80 X2\n", "program:2: axis words with G80"),
    ("G53 G2 X1 Y1 R1 F100\n", "program:1: G53 needs G0 or G1"),
    ("M0\n", "program:1: M0 (program stop) needs an operator"),
    ("G0 X1 Q2\n", "program:1: Q without a canned cycle"),
])
def test_what_the_dialect_refuses_names_the_line(text, words):
    with pytest.raises(ProgramError) as exc:
        read(text)
    assert words in str(exc.value), str(exc.value)


def test_a_tool_offset_error_takes_a_unit_and_a_length_beyond_the_tool_is_refused(tmp_path, capsys):
    """``--tool-offset-error -5`` (a user typing mm) ran a 5 m offset and reported 243 kN: metres or a unit,
    and an offset that leaves no tool or more than the z travel is refused with the hint."""
    from dobguard.cli import main
    from dobguard.machine.setup import parse_length

    assert parse_length("-5mm") == pytest.approx(-0.005) and parse_length("-0.2in") == pytest.approx(-0.00508)
    assert parse_length("-0.005") == -0.005
    prog = str(EXAMPLES_DIR / "pocket_drill.nc")
    assert main(["plan", prog, "--tool-offset-error=-5mm", "--out", str(tmp_path / "a.path")]) == 0
    assert main(["plan", prog, "--tool-offset-error", "-0.005", "--out", str(tmp_path / "b.path")]) == 0
    assert (tmp_path / "a.path").read_text() == (tmp_path / "b.path").read_text()
    capsys.readouterr()
    assert main(["plan", prog, "--tool-offset-error", "-5", "--out", str(tmp_path / "c.path")]) == 2
    err = capsys.readouterr().err
    assert "makes H1 -4.9 m: a tool length must be in (0, 0.35] m" in err and "--tool-offset-error=-5mm" in err
    assert not (tmp_path / "c.path").exists()
    # by default the error is in the offset of the tool that cuts first (H2 of this Mastercam job, not H1)
    job = str(EXAMPLES_DIR / "cam_mastercam_contour.nc")
    for args, name in (([], "right"), (["--tool-offset-error=-5mm"], "short"), (["--tool-offset-error=-5mm", "--tool",
                                                                                   "1"], "h1")):
        assert main(["plan", job, *args, "--out", str(tmp_path / f"{name}.path")]) == 0
    deepest = {n: min(b.p0[2] for b in PathTable.load(str(tmp_path / f"{n}.path")).blocks) for n in ("right", "short", "h1")}
    assert deepest["short"] - deepest["right"] == pytest.approx(-0.005, abs=1e-12)
    assert deepest["h1"] == deepest["right"]


def test_a_version_1_table_still_plays(tmp_path):
    """A path table written before the tool and spiral fields (version 1) plays with both as 0, in the
    core and in the C reader, the same bits as its version 2."""
    from conftest import native_or_skip
    from dobguard.fmi.fmurun import FmuInstance
    from dobguard.fmi.nativebuild import build_native

    table = plan_program(EXAMPLES_DIR / "pocket_drill.nc")
    for b in table.blocks:
        b.tool = 0
    v2 = tmp_path / "v2.path"
    table.write(v2)
    rows = v2.read_text().split("\n")
    v1_rows = ["dobguard-nc-path 1"] + [" ".join(r.split()[:4] + r.split()[5:-1]) if r.startswith("B ") else r
                                          for r in rows[1:]]
    v1 = tmp_path / "v1.path"
    v1.write_text("\n".join(v1_rows))
    a, b = PathTable.load(str(v1)), PathTable.load(str(v2))
    assert a.text() == b.text()
    fmu = native_or_skip(lambda: build_native("NcProgram", 2, tmp_path / "fmu"))
    outs = []
    for path in (v1, v2):
        with FmuInstance(fmu, "nc") as inst:
            inst.initialize({"path_table": str(path)})
            for k in range(2000):
                inst.fmu.doStep(k * H, H)
            outs.append(inst.get(["position_x", "position_y", "position_z", "tool"]))
    assert outs[0] == outs[1]


def test_the_tool_in_the_spindle_reaches_the_workspace(tmp_path, monkeypatch):
    """A program changing tools on the machine: the NC's tool output goes to the workspace, whose tool
    tip is each tool's true length below the gauge point (from the magazine), block by block."""
    from conftest import native_or_skip

    import dobguard.fmi.builds as builds
    from dobguard.machine.bench import MachineBench, machine_fmus

    dest = tmp_path / "dist"
    native_or_skip(lambda: machine_fmus("native", dest))
    monkeypatch.setattr(builds, "DIST", dest)
    table = plan_program(EXAMPLES_DIR / "cam_g53_toolchange.nc")
    path = tmp_path / "t.path"
    table.write(path)
    with MachineBench(build="native") as bench:
        run = bench.run(path, round((table.end_time + 0.1) / H) * H, seed=2)
    rows = run.rows
    tools = rows["nc.tool"]
    assert set(tools) == {2, 3} and not run.tool_broken and run.crash is None
    gauge = rows["z.position_true"]
    for tool in (2, 3):
        # the workspace holds the tool of the step before (one sample of coupling)
        k = np.flatnonzero((tools == tool) & (np.roll(tools, 1) == tool))[1:]
        assert np.array_equal(rows["workspace.tool_tip_z"][k], gauge[k - 1] - SETUP.tools[tool].length)


# ------------------------------------------------------------------ the peers
#: Test programs beside the shipped ones: each feature in both unit systems and distance modes
PROGRAMS = {
    "arcs_mm": "G21 G90 G17\nG0 X20 Y20 Z5\nG1 Z-1 F200\nG2 X30 Y30 R10\nG3 X40 Y20 R-10\nG2 X40 Y20 I5 J0\n"
               "I5 J0\nG3 X50 Y30 I0 J10 Z-2\nG1 X60 Y25\nG2 X60 Y25 I-5 J0 P2\nG0 Z10\nM30\n",
    "inch_incremental": "G20 G90 G17\nG0 X1 Y1 Z.5\nG91 G1 X.5 Y.25 F10\nG2 X.25 Y-.25 I0 J-.25\nG3 X-.5 Y.5 R.5\n"
                        "G90 G0 Z1\nM30\n",
    "cycles_mm": "G21 G90 G17\nG0 X10 Y10 Z20\nG98 G81 X20 Y20 Z-5 R2 F100\nX30\nG99 Y40\nG83 X40 Z-9 R3 Q2.5\n"
                 "G73 X50 Z-6 R2 Q2\nG82 X60 Z-3 R1 P0.5\nG80\nG0 X5 Y5 Z-1\nG81 X15 Z-4 R2\nG80\n"
                 "G91 G98 G81 X10 Z-5 R-4 L3\nG90 G80 G0 Z20\nM30\n",
    # F on a line that changes units is in the units before it (RS274/NGC sets the feed first)
    "units_and_feed": "G21 G90\nG0 X10 Y10 Z10\nG1 X20 F300\nG20 F10 G1 X1\nG21 G1 X30\nG20 G1 X.5 F2\nM30\n",
    "cycles_default_retract": "G21 G90\nG0 X10 Y10 Z30\nG81 X20 Y20 Z-5 R2 F100\nX30\nG80\nG0 Z30\nM30\n",
    "cycles_inch": "G20 G90\nG0 X1 Y1 Z1\nG98 G83 X1.5 Y1.5 Z-.3 R.1 Q.1 F5\nX2\nG80\nM30\n",
    "home_and_machine": "G21 G90\nG0 X10 Y10 Z20\nG28 G91 Z0\nG90\nG28 X20 Y20\nG53 G0 X200 Y100\nG53 G1 Z200 F500\n"
                        "G0 X30 Y30\nG28\nM30\n",
    "tools": "G21 G90 G17\nT2 M6\nS6000 M3\nG0 X10 Y10\nG43 Z10 H2\nG1 Z-1 F300\nG0 Z10\nT3 M6\nG43 Z10\n"
             "S3000 M3\nG1 Z-2\nG49 G0 Z60\nG4 P0.25\nM5\nM30\n",
}


def _programs():
    out = {name: text for name, text in PROGRAMS.items()}
    for path in sorted(EXAMPLES_DIR.glob("*.nc")):
        out[path.stem] = path.read_text()
    return out


def _peer_text(text: str) -> tuple[str, list[str]]:
    """The program as RS274/NGC takes it, and why a line was changed: a Fanuc program number line
    (``O1234``) is no RS274/NGC word (LinuxCNC reads O as a subroutine's); ``G80`` beside ``G0`` on one
    line is two codes of one modal group there (Fanuc posts' safety line, which dobguard reads as Fanuc
    does: the cycle cancelled, then the rapid mode); ``G43`` without ``H`` is given the ``H`` of the tool
    in the spindle (RS274/NGC's meaning, which LinuxCNC's standalone rs274 follows; its Python module keeps
    no tool data for the spindle and applies none); comments become plain (LinuxCNC reads (AXIS,...))."""
    lines, why = [], []
    selected = spindle = SETUP.spindle_tool
    for line in text.splitlines():
        body = re.sub(r"\(.*?\)", "", line).strip()
        if m := re.search(r"\b[tT]\s*(\d+)", body):
            selected = int(m.group(1))
        if re.search(r"\b[mM]0?6\b", body):
            spindle = selected
        if re.search(r"\b[gG]43(?!\.)", body) and not re.search(r"[hH]\s*\d", body):
            why.append("G43 without H")
            line = f"{line} H{spindle}"
        if re.fullmatch(r"[oO]\d+", body):
            why.append("program number line")
            lines.append("")
            continue
        if re.search(r"\bG80\b", body) and re.search(r"\bG0?[01]\b", body):
            why.append("G80 beside G0")
            line = re.sub(r"\bG80\b", "", line)
        lines.append(re.sub(r"\(.*?\)", "", line))
    return "\n".join(lines) + "\n", why


#: LinuxCNC's interpreter as its own Python module runs it (tests/peers/linuxcnc_canon.py)
CANON = Path(__file__).resolve().parent / "peers" / "linuxcnc_canon.py"
INCH = 0.0254


def _linuxcnc_python() -> str | None:
    """A Python that imports LinuxCNC's ``gcode`` module (Debian's linuxcnc-uspace: the system's python3)."""
    for exe in ("/usr/bin/python3", shutil.which("python3")):
        if exe and subprocess.run([exe, "-c", "import gcode"], capture_output=True).returncode == 0:
            return exe
    return None


def _need_linuxcnc() -> str:
    """The Python of LinuxCNC's interpreter, or a skip saying so; in CI (which installs it) its absence fails."""
    exe = _linuxcnc_python()
    if exe is not None and shutil.which("rs274") is not None:
        return exe
    why = ("LinuxCNC's interpreter is not installed (its rs274 and the gcode module of Debian's linuxcnc-uspace; "
           ".ci/run installs it)")
    if os.environ.get("CI") == "true":
        pytest.fail(why + ": CI runs this peer")
    pytest.skip(why)


def _linuxcnc(text: str, tmp_path: Path, block_delete: bool = False) -> list[tuple]:
    """LinuxCNC's canonical moves of a program as (kind, end, centre, turns, value) in machine metres, value
    a move's feed [m/s] or a dwell's seconds or a tool change's tool: its offsets (G5X, G92, the tool
    length) added to the work coordinates it gives, every double as it computed it."""
    home = tmp_path / "home"
    home.mkdir(exist_ok=True)
    env = {**os.environ, "HOME": str(home)}  # the tool mmap (and rs274's files) stay in the test's folder
    tools = {str(k): [t.length * 1e3, t.diameter * 1e3] for k, t in SETUP.tools.items()}
    # the tool numbers' index: the mmap LinuxCNC's standalone interpreter writes from a tool table
    (tmp_path / "tools.tbl").write_text("".join(f"T{k} P{k} Z{v[0]!r} D{v[1]!r}\n" for k, v in tools.items()))
    (tmp_path / "empty.ngc").write_text("M2\n")
    subprocess.run(["rs274", "-t", str(tmp_path / "tools.tbl"), "-g", str(tmp_path / "empty.ngc")], env=env,
                   capture_output=True, timeout=60, cwd=tmp_path, check=False)
    g54 = SETUP.work_offset
    params = {5161: SETUP.home[0], 5162: SETUP.home[1], 5163: SETUP.home[2], 5220: None, 5221: g54[0],
              5222: g54[1], 5223: g54[2]}
    (tmp_path / "rs.var").write_text("".join(f"{k}\t{1.0 if v is None else v * 1e3!r}\n" for k, v in params.items()))
    prog = tmp_path / "p.ngc"
    prog.write_text(text)
    proc = subprocess.run([_need_linuxcnc(), str(CANON), str(prog), str(tmp_path / "rs.var"), json.dumps(tools),
                           *(["--block-delete"] if block_delete else [])],
                          capture_output=True, text=True, timeout=60, cwd=tmp_path, env=env)
    assert proc.returncode == 0, proc.stderr[-3000:]
    calls = [json.loads(line) for line in proc.stdout.splitlines() if line.startswith("[")]
    assert calls and calls[-1][0] == "result" and calls[-1][1] <= 1, calls[-1:]  # INTERP_OK or _EXIT
    g5x, g92, tool, feed = [0.0] * 3, [0.0] * 3, [0.0] * 3, 0.0
    moves = []
    for call, *v in calls:
        if call == "set_g5x_offset":
            g5x = [x * INCH for x in v[1:4]]
        elif call == "set_g92_offset":
            g92 = [x * INCH for x in v[0:3]]
        elif call == "tool_offset":
            tool = [x * INCH for x in v[0:3]]
        elif call == "set_feed_rate":
            feed = v[0] * INCH / 60.0
        elif call in ("straight_traverse", "straight_feed"):
            end = tuple(v[i] * INCH + g5x[i] + g92[i] + tool[i] for i in range(3))
            moves.append(("rapid" if call == "straight_traverse" else "feed", end, None, 0,
                          0.0 if call == "straight_traverse" else feed))
        elif call == "arc_feed":
            end = (v[0] * INCH + g5x[0] + g92[0] + tool[0], v[1] * INCH + g5x[1] + g92[1] + tool[1],
                   v[5] * INCH + g5x[2] + g92[2] + tool[2])
            centre = (v[2] * INCH + g5x[0] + g92[0] + tool[0], v[3] * INCH + g5x[1] + g92[1] + tool[1])
            turns = int(v[4])
            moves.append(("arc_cw" if turns < 0 else "arc_ccw", end, centre, abs(turns), feed))
        elif call == "dwell":
            moves.append(("dwell", None, None, 0, v[0]))
        elif call == "change_tool":
            moves.append(("tool", None, None, 0, int(v[0])))
    return moves


#: How far apart a peer's point may be [m]: both compute in doubles, LinuxCNC in the program's units
#: and through inches (its Python module's), dobguard in metres
TOL = 1e-9


@pytest.mark.parametrize("name", sorted(_programs()))
def test_every_program_moves_as_linuxcnc_reads_it(name, tmp_path):
    """Every shipped program and every test program, read by dobguard and by LinuxCNC's own interpreter
    (its Python module, as AXIS's preview runs it): the same moves in order (kind, end point, arc centre
    and turns, feed, dwells, tool changes), in machine coordinates, within 1e-9 m.  A zero-length move
    (LinuxCNC makes it; dobguard leaves it out) is not compared."""
    _need_linuxcnc()
    _same_moves_as_linuxcnc(_programs()[name], name, tmp_path, PEER_SETUP)


def test_block_delete_on_skips_the_lines_linuxcnc_skips(tmp_path):
    """The block delete switch on (``Setup.block_delete``; LinuxCNC's): the ``/`` lines are left out, as
    LinuxCNC leaves them out, and fewer moves remain than with it off."""
    import dataclasses

    _need_linuxcnc()
    text = (EXAMPLES_DIR / "cam_block_delete.nc").read_text()
    on = dataclasses.replace(PEER_SETUP, block_delete=True)
    _same_moves_as_linuxcnc(text, "cam_block_delete", tmp_path, on)
    assert len(read_program(text, setup=on).blocks) < len(read_program(text, setup=PEER_SETUP).blocks)


def _same_moves_as_linuxcnc(text: str, name: str, tmp_path: Path, setup: Setup) -> None:
    """dobguard's blocks of ``text`` read with ``setup`` against LinuxCNC's canonical calls."""
    peer_text, why = _peer_text(text)
    start = SETUP.start
    # both start at the machine's start: LinuxCNC from its own origin after a G53 rapid there
    lead = f"G21 G53 G0 X{start[0] * 1e3!r} Y{start[1] * 1e3!r} Z{start[2] * 1e3!r}\n"
    # after the opening % (a % after another line would end the program there)
    head, sep, rest = peer_text.partition("\n")
    peer_text = head + sep + lead + rest if head.strip() == "%" else lead + peer_text
    peer = _linuxcnc(peer_text, tmp_path, setup.block_delete)
    ours = read_program(text, name=name, setup=setup)
    pos = list(start)
    theirs = []
    spindle = SETUP.spindle_tool
    for kind, end, centre, turns, value in peer[1:]:  # after the lead-in move
        if kind == "tool":
            if value != spindle:  # loading the tool already in the spindle changes nothing
                theirs.append((kind, value))
            spindle = value
        elif kind == "dwell":
            theirs.append((kind, value))
        elif kind in ("rapid", "feed") and max(abs(a - b) for a, b in zip(end, pos)) < TOL:
            pos = list(end)  # a zero-length move
        else:
            theirs.append((kind, end, centre, turns, value))
            pos = list(end)
    mine = []
    tool = SETUP.spindle_tool
    for b in ours.blocks:
        if b.tool != tool:
            mine.append(("tool", b.tool))
            tool = b.tool
        if b.kind == "dwell":
            mine.append(("dwell", b.dwell))
            continue
        mine.append((b.kind, b.end, b.center, b.turns if b.center is not None else 0, b.feed))
    # a tool change with no move after it is not in our blocks (their tool is a block's): drop trailing ones
    while theirs and theirs[-1][0] == "tool":
        theirs.pop()
    if len(mine) != len(theirs):
        import difflib
        brief = lambda rows: [f"{r[0]} {tuple(round(x * 1e3, 4) for x in r[1]) if len(r) > 2 else r[1]}"  # noqa: E731
                              for r in rows]
        pytest.fail(f"{name} ({why}): {len(mine)} moves, LinuxCNC {len(theirs)}:\n"
                    + "\n".join(difflib.unified_diff(brief(mine), brief(theirs), "dobguard", "linuxcnc", lineterm="")))
    for i, (a, b) in enumerate(zip(mine, theirs)):
        assert a[0] == b[0], (name, i, a, b)
        if a[0] == "tool":
            assert a[1] == b[1], (name, i, a, b)
        elif a[0] == "dwell":
            assert a[1] == pytest.approx(b[1], rel=1e-12), (name, i, a, b)
        else:
            assert max(abs(x - y) for x, y in zip(a[1], b[1])) < TOL, (name, i, a, b)
            assert a[4] == pytest.approx(b[4], rel=1e-12), ("feed", name, i, a, b)
            if a[2] is not None:
                assert max(abs(x - y) for x, y in zip(a[2], b[2])) < TOL, (name, i, a, b)
                assert a[3] == b[3], (name, i, a, b)


PYGCODE_SKIPS = {
    # pygcode's Machine knows no tool length offsets (G43), canned cycles, G28, G53 or tool changes: those
    # programs are LinuxCNC's peer's above
    "reason": "G43, canned cycles, G28, G53 or tool changes: not modelled by pygcode's Machine",
}


def _pygcode_programs():
    out = {}
    for name, text in _programs().items():
        if re.search(r"\b(G43|G8[0-3]|G73|G28|G53|M6|G90\.1|G20[\s\S]*G21|G21[\s\S]*G20)\b", text):
            continue
        out[name] = text
    return out


@pytest.mark.parametrize("name", sorted(_pygcode_programs()))
def test_every_end_point_and_move_kind_is_pygcodes(name):
    """The programs pygcode's Machine can follow (no tool length offsets, cycles, G28, G53, tool changes,
    unit changes mid-program: :data:`PYGCODE_SKIPS`), G54 and G20/G91 included: each block's end point in
    machine coordinates and its kind equal pygcode's within 1e-9 m.  pygcode's arcs are its end points
    only (its centre of an R arc loses its digits on an exact half circle), so centres are LinuxCNC's
    peer's."""
    if os.environ.get("CI") == "true":
        import pygcode  # a test extra: CI has it
    else:
        pygcode = pytest.importorskip("pygcode")
    text = _programs()[name]
    units = 0.0254 if re.search(r"\bG20\b", text) else 0.001
    m = pygcode.Machine()
    if units == 0.0254:
        m.process_str("G20")
    g54 = SETUP.work_offset
    m.state.coord_systems[1].offset = m.Position(X=g54[0] / units, Y=g54[1] / units, Z=g54[2] / units)
    m.abs_pos = m.Position(X=SETUP.start[0] / units, Y=SETUP.start[1] / units, Z=SETUP.start[2] / units)
    kinds = {pygcode.GCodeRapidMove: "rapid", pygcode.GCodeLinearMove: "feed", pygcode.GCodeArcMoveCW: "arc_cw",
             pygcode.GCodeArcMoveCCW: "arc_ccw"}
    peer = []
    for raw in text.splitlines():
        body = re.sub(r"\(.*?\)|;.*", "", raw).strip()
        if not body or body == "%" or re.fullmatch(r"[oO]\d+", body):
            continue
        if re.search(r"\bM(2|30)\b", body):
            break
        line = pygcode.Line(body)
        before = m.abs_pos.vector
        gcodes = m.block_modal_gcodes(line.block)
        moves = [g for g in gcodes if type(g) in kinds]
        m.process_block(line.block)
        after = m.abs_pos.vector
        if moves:
            end = tuple(float(getattr(after, a)) * units for a in "xyz")
            moved = any(abs(float(getattr(after, a)) - float(getattr(before, a))) > 0 for a in "xyz")
            if moved or type(moves[0]) in (pygcode.GCodeArcMoveCW, pygcode.GCodeArcMoveCCW):
                peer.append((kinds[type(moves[0])], end))
    ours = [(b.kind, b.end) for b in read_program(text, name=name).blocks if b.kind != "dwell"]
    assert len(ours) == len(peer), (name, ours[-2:], peer[-2:])
    for i, ((k1, e1), (k2, e2)) in enumerate(zip(ours, peer)):
        assert k1 == k2, (name, i, k1, k2)
        assert max(abs(a - b) for a, b in zip(e1, e2)) < 1e-9, (name, i, e1, e2)


def test_the_machine_study_of_the_cam_programs_puts_the_error_on_the_tool_that_cuts(tmp_path, monkeypatch):
    """dobguard/data/studies/machine_programs.toml runs the CAM programs; its offset error goes to the
    offset of the tool that cuts first (``offset_tool = 0``): on the Mastercam drilling job (tool 3, H3)
    20 mm short, the drill meets the part (kN), where an error on H1, a tool the job never loads,
    changes nothing at all."""
    import dataclasses

    from conftest import native_or_skip

    import dobguard.fmi.builds as builds
    from dobguard.machine.bench import machine_fmus
    from dobguard.machine.programs import first_tool
    from dobguard.studies.machine import MachineStudy, program_path, run_machine_study

    study = MachineStudy.from_toml(EXAMPLES_DIR.parent / "studies" / "machine_programs.toml")
    study.validate()
    programs = study.axes["program"]
    assert len(programs) >= 10 and all(p.startswith("cam_") for p in programs)
    assert sorted(programs) == sorted(p.stem for p in EXAMPLES_DIR.glob("cam_*.nc"))
    assert first_tool(program_path("cam_mastercam_drill")) == 3
    dest = tmp_path / "dist"
    native_or_skip(lambda: machine_fmus("native", dest))
    monkeypatch.setattr(builds, "DIST", dest)
    study = dataclasses.replace(study, axes={"program": ["cam_mastercam_drill"], "offset_error": [0.0, -0.020],
                                             "offset_tool": [0, 1], "stop": [False], "seed": [1]},
                                build="native", duration=6.0)
    out = run_machine_study(study, tmp_path / "mp.csv", serial=True, progress=False)
    import csv

    rows = {(float(r["offset_error"]), int(r["offset_tool"])): r for r in csv.DictReader(out.open())}
    assert all(r["error"] == "" for r in rows.values())
    force = {k: float(r["peak_force"]) for k, r in rows.items()}
    assert force[(-0.020, 0)] > 1000.0 > force[(0.0, 0)]
    assert force[(-0.020, 1)] == force[(0.0, 1)] == force[(0.0, 0)]
