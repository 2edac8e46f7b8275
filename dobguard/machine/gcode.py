"""A part program's G-code, read into motion blocks in machine coordinates, as RS274/NGC reads it.

The dialect is what CAM posts write for a three-axis mill (docs/machine.md has it as a table): rapid,
feed and arc moves (``G0 G1 G2 G3``, arcs in the XY plane by their centre ``I J``, incremental or
absolute with ``G91.1``/``G90.1``, or their radius ``R``, with ``P`` turns; a helix with ``Z``); the
drilling cycles ``G81 G82 G83 G73`` with ``G98``/``G99`` and ``R Q P L``, expanded into rapid, feed and
dwell moves as RS274/NGC defines them; ``G4 P`` (seconds); ``G17``; ``G20 G21``; ``G90 G91``; ``G94``;
``G40``; ``G43 [H]`` / ``G49``; ``G54``-``G59`` (``G54`` in effect from the start); ``G61 G61.1 G64
[P Q]`` (planned as exact stop); ``G28`` (home, through an intermediate point); ``G53`` (machine
coordinates, this line); ``G80``; ``T n M6`` with the set-up's tool table; ``S``, ``M3 M4 M5``;
``M7 M8 M9``; ``M1`` (optional stop, off); ``M2 M30`` (end); ``N``; an ``O`` program number line; ``/``
block delete; ``%`` at the start and the end (nothing after the closing one is read); comments.
``G80`` beside ``G0`` or ``G1`` on one line (Fanuc posts' safety line) cancels the cycle, then sets that
mode; RS274/NGC would refuse the line (one modal group).

Everything else is a :class:`ProgramError` naming the line: parameters ``#`` and expressions ``[ ]``,
``O`` subroutines and loops, cutter compensation ``G41 G42``, the planes ``G18 G19``, ``G92``, ``G10``,
inverse-time and per-revolution feeds, two codes of one modal group, a feed move without ``F``, an arc
whose end is off its circle beyond RS274/NGC's tolerance, a move beyond an axis's travel, a number
that is not finite, an empty program.

Words of a line take effect in RS274/NGC's order: feed rate mode, feed, spindle speed, tool select,
tool change, spindle on/off, coolant, dwell, plane, units, cutter compensation, tool length offset,
coordinate system, path control, distance mode, retract mode, home, motion (as ``G53`` modifies it),
stop.

Coordinates: a programmed point is the tool tip in the work coordinate system; the machine position
of the axes (the spindle's gauge point) is that point plus the work offset plus, on z, the active tool
length offset (a tool of length L held in the spindle puts its tip L below the gauge point, so the
spindle stands L higher).  An axis a block does not name keeps its machine position.

Arcs as LinuxCNC takes them: an end whose radius differs from the start's by at most 0.0283 mm
(0.00283 in) or 0.1 % (and 2.83 mm) is accepted, and the arc runs on a spiral to the programmed end
(its radius changing in proportion to the angle swept); a radius under 0.00127 mm (0.00005 in) is an
error; an ``R`` arc whose chord exceeds ``2 |R|`` by at most that is a half circle.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Mapping

#: metres per program unit: G21 millimetres, G20 inches
UNITS = {21: 0.001, 20: 0.0254}
MM_PER_INCH = 25.4
#: RS274/NGC's (LinuxCNC's) arc tolerances, in program units: (radius, spiral absolute) per unit
RADIUS_TOLERANCE = {21: 0.00005 * MM_PER_INCH, 20: 0.00005}
SPIRAL_TOLERANCE = {21: 2 * 0.01 * math.sqrt(2.0), 20: 2 * 0.001 * math.sqrt(2.0)}
SPIRAL_RELATIVE_TOLERANCE = 0.001

#: G codes (tenths: 901 is G90.1) -> their modal group; "non-modal" codes act on their line only
G_GROUPS = {0: "motion", 10: "motion", 20: "motion", 30: "motion", 730: "motion", 800: "motion", 810: "motion",
            820: "motion", 830: "motion", 40: "non-modal", 280: "non-modal", 530: "non-modal", 170: "plane",
            200: "units", 210: "units", 400: "cutter compensation", 430: "tool length offset",
            490: "tool length offset", 540: "coordinate system", 550: "coordinate system", 560: "coordinate system",
            570: "coordinate system", 580: "coordinate system", 590: "coordinate system", 610: "path control",
            611: "path control", 640: "path control", 900: "distance", 910: "distance", 901: "arc distance",
            911: "arc distance", 940: "feed rate mode", 980: "retract", 990: "retract"}
#: G codes refused with the reason (what the bench does not model)
G_REFUSED = {180: "the XZ plane (G18) is not supported: arcs and cycles in XY (G17) only",
             190: "the YZ plane (G19) is not supported: arcs and cycles in XY (G17) only",
             410: "cutter compensation (G41) is not supported: program the tool centre's path",
             420: "cutter compensation (G42) is not supported: program the tool centre's path",
             411: "cutter compensation (G41.1) is not supported", 421: "cutter compensation (G42.1) is not supported",
             431: "a dynamic tool length offset (G43.1) is not supported: G43 H from the offset table",
             920: "coordinate system offsets (G92) are not supported: G54-G59 from the set-up",
             100: "G10 (writing the offset tables) is not supported: the set-up holds them",
             930: "inverse-time feed (G93) is not supported: units per minute (G94)",
             950: "feed per revolution (G95) is not supported: units per minute (G94)",
             300: "G30 (the second reference position) is not supported: G28 goes home"}
#: M codes -> their modal group
M_GROUPS = {1: "stop", 2: "stop", 30: "stop", 6: "tool change", 3: "spindle", 4: "spindle", 5: "spindle",
            7: "coolant", 8: "coolant", 9: "coolant"}
M_REFUSED = {0: "M0 (program stop) needs an operator to go on: the bench has none (M1, the optional stop, is off)",
             60: "M60 (pallet change) is not supported"}
#: the letters read (the others: refused as unsupported)
LETTERS = set("GMXYZIJRFSHPNTQLO")
#: the canned cycles: G73 chip breaking, G81 drilling, G82 with a dwell, G83 peck drilling
CYCLES = (730, 810, 820, 830)
#: an arc whose end radius differs from its start's by this share or less is a circle (the difference
#: is the coordinates' rounding), more a spiral
SPIRAL_ROUNDING = 1e-9
#: an arc's end and start must lie on one circle within this [m] (kept for its callers; the check is
#: RS274/NGC's, in the program's units)
ARC_TOLERANCE = SPIRAL_TOLERANCE[21] * 1e-3

_WORD = re.compile(r"([A-Za-z])\s*([+-]?(?:\d+\.?\d*|\.\d+))")


class ProgramError(ValueError):
    """A part program the NC does not accept; the message names the file, the line and the cause."""


@dataclass(frozen=True)
class Block:
    """One motion or dwell of a part program, in machine coordinates.

    Attributes
    ----------
    line : int
        The program line (1-based) it comes from; ``number`` its ``N`` word, if any.
    kind : str
        ``"rapid"``, ``"feed"``, ``"arc_cw"``, ``"arc_ccw"`` or ``"dwell"``.
    start, end : tuple of float
        Machine position of x, y, z at the block's start and end [m].
    feed : float
        Programmed path speed [m/s]; 0 for rapid moves (the machine's rapid rate) and dwells.
    center : tuple of float or None
        An arc's centre (x, y) [m].
    dwell : float
        A dwell's duration [s].
    spindle : bool
        The spindle turns during the block.
    spindle_speed : float
        Its speed ``S`` [1/min].
    tool : int
        The tool in the spindle (the set-up's number).
    turns : int
        An arc's ``P``: how many times it goes round (1: once at most; a full circle is 1).
    source : str
        The line as written.
    """

    line: int
    number: int | None
    kind: str
    start: tuple[float, float, float]
    end: tuple[float, float, float]
    feed: float = 0.0
    center: tuple[float, float] | None = None
    dwell: float = 0.0
    spindle: bool = False
    spindle_speed: float = 0.0
    source: str = ""
    tool: int = 0
    turns: int = 1

    @property
    def radius(self) -> float:
        """An arc's radius at its start [m] (from the centre)."""
        if self.center is None:
            return 0.0
        return math.hypot(self.start[0] - self.center[0], self.start[1] - self.center[1])

    @property
    def end_radius(self) -> float:
        """An arc's radius at its end [m]: the start's (also where the end's differs by rounding alone,
        within 1e-9 of it), or a spiral's other."""
        if self.center is None:
            return 0.0
        r0 = self.radius
        r1 = math.hypot(self.end[0] - self.center[0], self.end[1] - self.center[1])
        return r0 if abs(r1 - r0) <= SPIRAL_ROUNDING * r0 else r1

    @property
    def sweep(self) -> float:
        """An arc's swept angle [rad], positive counter-clockwise (a full circle: +-2 pi; ``turns`` more
        than 1 adds a full circle each)."""
        if self.center is None:
            return 0.0
        cx, cy = self.center
        a0 = math.atan2(self.start[1] - cy, self.start[0] - cx)
        a1 = math.atan2(self.end[1] - cy, self.end[0] - cx)
        d = a1 - a0
        if self.kind == "arc_ccw":
            while d <= 0.0:
                d += 2.0 * math.pi
            return d + 2.0 * math.pi * (self.turns - 1)
        while d >= 0.0:
            d -= 2.0 * math.pi
        return d - 2.0 * math.pi * (self.turns - 1)

    @property
    def length(self) -> float:
        """Path length [m] (a helix: the arc and its z travel together; a spiral: at its larger radius, so
        that the speed along it never exceeds the programmed feed)."""
        dz = self.end[2] - self.start[2]
        if self.center is not None:
            r = max(self.radius, self.end_radius)
            return math.hypot(r * self.sweep, dz)
        dx, dy = self.end[0] - self.start[0], self.end[1] - self.start[1]
        # added left to right, not by sum(): Python 3.12's sum of floats is compensated (other bits)
        return math.sqrt((dx ** 2 + dy ** 2) + dz ** 2)

    @property
    def cutting(self) -> bool:
        """A feed move (line or arc) with the spindle on: where the tool may be in material."""
        return self.spindle and self.kind in ("feed", "arc_cw", "arc_ccw")


@dataclass
class Program:
    """A part program read by :func:`read_program`: its blocks and where it ends."""

    name: str
    blocks: list[Block] = field(default_factory=list)
    #: the machine position after the last block [m]
    final: tuple[float, float, float] = (0.0, 0.0, 0.0)
    #: the line of M2 or M30 (or of the closing %), or None (the program ran to its last line)
    end_line: int | None = None
    #: the tool in the spindle at the end
    tool: int = 0


def _strip_comments(text: str, where: str) -> str:
    out, i = [], 0
    while i < len(text):
        c = text[i]
        if c == "(":
            j = text.find(")", i)
            if j < 0:
                raise ProgramError(f"{where}: a comment '(' is not closed: {text!r}")
            i = j + 1
            out.append(" ")
            continue
        if c == ")":
            raise ProgramError(f"{where}: ')' closes no comment: {text!r}")
        if c == ";":
            break
        out.append(c)
        i += 1
    return "".join(out)


def _words(text: str, where: str, source: str) -> list[tuple[str, float, str]]:
    """(letter, value, as written) of each word of a line without comments."""
    words, pos = [], 0
    for m in _WORD.finditer(text):
        gap = text[pos:m.start()]
        if gap.strip():
            raise ProgramError(f"{where}: cannot read {gap.strip()!r}: {source!r}")
        value = float(m.group(2))
        if not math.isfinite(value) or abs(value) > 1e15:
            raise ProgramError(f"{where}: the number of {m.group(1).upper()} is out of range "
                               f"({len(m.group(2))} characters): {source[:80]!r}")
        words.append((m.group(1).upper(), value, m.group(0).replace(" ", "")))
        pos = m.end()
    rest = text[pos:]
    if rest.strip():
        raise ProgramError(f"{where}: cannot read {rest.strip()!r}: {source!r}")
    return words


def _code(value: float) -> int | None:
    """A G or M number in tenths (90.1 -> 901), or None where it has more than one decimal."""
    tenths = round(value * 10.0)
    return tenths if abs(value * 10.0 - tenths) < 1e-6 else None


def _g_text(code: int) -> str:
    return f"G{code // 10}" + (f".{code % 10}" if code % 10 else "")


@dataclass
class _Modal:
    """The reader's modal state (RS274/NGC's, in program units where it says so)."""

    units: int = 21
    absolute: bool = True
    arc_absolute: bool = False
    motion: int | None = None
    feed: float | None = None          # [m/s]
    spindle: bool = False
    speed: float = 0.0
    tool_length: float = 0.0           # the active tool length offset [m]
    work: tuple = (0.0, 0.0, 0.0)      # the active work offset [m]
    retract_r: bool = True             # G99 (LinuxCNC's default): to the R plane; G98: the initial level
    selected: int | None = None        # T
    tool: int = 0                      # in the spindle
    cycle_il: float | None = None      # a cycle's initial level (program z, units)
    cycle_r: float | None = None
    cycle_z: float | None = None
    cycle_q: float | None = None
    cycle_p: float | None = None


def _above(a: float, b: float) -> bool:
    """``a > b`` in program units, a position's rounding to and from metres (1e-15) aside: LinuxCNC keeps
    program units, and a tool back at R is at R for it, not above it (no extra move)."""
    return a - b > 1e-9


def read_program(source: str | Path, tool_offsets: Mapping[int, float] | None = None,
                 work_offset: tuple[float, float, float] | None = None,
                 start: tuple[float, float, float] | None = None, name: str | None = None,
                 rapid_lines: Iterable[int] = (), setup=None) -> Program:
    """Read a part program into blocks in machine coordinates.

    Parameters
    ----------
    source : str or pathlib.Path
        The program's text, or a path to a file holding it.
    tool_offsets : mapping of int to float, optional
        The NC's tool length offset table: ``H`` number -> length [m] (default: the set-up's).
    work_offset : tuple of float, optional
        ``G54``'s work offset (x, y, z) [m], machine position of the work coordinate system's origin
        (default: the set-up's).
    start : tuple of float, optional
        Machine position of the axes when the program starts [m] (default: the set-up's).
    name : str, optional
        How messages name the program (default: the file's name, or ``program``).
    rapid_lines : iterable of int, optional
        Program lines whose ``G1`` move runs as a rapid ``G0``: the classic program error (a
        ``G0`` typed for a ``G1``), for crash studies.  A line without a ``G1`` move is an error.
    setup : dobguard.machine.setup.Setup, optional
        The tools, the offset tables, the home position and the travel (default: ``Setup()``); the
        arguments above override its parts.

    Returns
    -------
    Program

    Raises
    ------
    ProgramError
        Naming the line (``name:line: cause: 'the line'``).
    """
    from dataclasses import replace

    from .setup import Setup

    setup = setup if setup is not None else Setup()
    if tool_offsets is not None or work_offset is not None or start is not None:
        works = dict(setup.work_offsets)
        if work_offset is not None:
            works[54] = tuple(work_offset)
        setup = replace(setup, tool_offsets=dict(tool_offsets) if tool_offsets is not None else setup.tool_offsets,
                        work_offsets=works, start=tuple(start) if start is not None else setup.start)
    if isinstance(source, Path) or (isinstance(source, str) and "\n" not in source and source.endswith(".nc")
                                    and Path(source).is_file()):
        path = Path(source)
        try:
            text = path.read_text()
        except UnicodeDecodeError:
            raise ProgramError(f"{path.name}: not a text file (G-code is text)") from None
        name = name or path.name
    else:
        text = str(source)
        name = name or "program"
    return _Reader(text, name, setup, rapid_lines).read()


class _Reader:
    """One reading of a program (its modal state, position and blocks)."""

    def __init__(self, text: str, name: str, setup, rapid_lines) -> None:
        self.text, self.name, self.setup = text, name, setup
        self.offsets = dict(setup.tool_offsets)
        self.wrong = {int(k) for k in rapid_lines}
        self.made_rapid: set[int] = set()
        self.prog = Program(name=name)
        self.pos = [float(x) for x in setup.start]
        self.m = _Modal(work=setup.work_offsets[54], tool=setup.spindle_tool)

    # ------------------------------------------------------------------ lines
    def read(self) -> Program:
        opened = False
        content = False
        for line_no, raw in enumerate(self.text.splitlines(), start=1):
            src = raw.strip()
            self.where = f"{self.name}:{line_no}"
            self.src = src
            self.line_no = line_no
            if src.startswith("/"):
                if self.setup.block_delete:
                    continue
                src = src[1:].strip()
            body = _strip_comments(src, self.where).strip()
            if body == "%":
                if not content and not opened:
                    opened = True  # the program's opening %
                    continue
                self.prog.end_line = line_no  # the closing %: what follows is not read
                break
            if not body:
                continue
            content = True
            if self._line(body):
                break
        else:
            if opened:
                raise ProgramError(f"{self.name}: the program opens with % and neither closes with % nor ends "
                                   f"with M2 or M30")
        if not self.prog.blocks and not content:
            raise ProgramError(f"{self.name}: an empty program (no G-code in it)")
        missed = sorted(self.wrong - self.made_rapid)
        if missed:
            raise ProgramError(f"{self.name}:{missed[0]}: rapid_lines: the line has no G1 move to run as a rapid")
        self.prog.final = tuple(self.pos)
        self.prog.tool = self.m.tool
        return self.prog

    def fail(self, what: str) -> ProgramError:
        return ProgramError(f"{self.where}: {what}: {self.src!r}")

    def _line(self, body: str) -> bool:
        """Read one line; True where the program ends on it."""
        if "#" in body or "[" in body:
            raise self.fail("parameters (#) and expressions ([ ]) are not supported")
        if re.match(r"[oO]\s*(\d+|<)", body):
            if re.fullmatch(r"[oO]\s*\d+\s*", body):
                return False  # a program number (O1234): no action
            raise self.fail("O words (subroutines, loops, conditions) are not supported")
        words = _words(body, self.where, self.src)
        seen: dict[str, float] = {}
        groups: dict[str, int] = {}
        mgroups: dict[str, int] = {}
        self.number = None
        for letter, value, text_word in words:
            if letter not in LETTERS:
                raise self.fail(f"word {text_word!r} is not supported (the dialect: docs/machine.md)")
            if letter == "G":
                code = _code(value)
                if code is not None and code in G_REFUSED:
                    raise self.fail(G_REFUSED[code])
                if code is None or code not in G_GROUPS:
                    raise self.fail(f"{text_word.upper()} is not supported")
                group = G_GROUPS[code]
                if group == "motion" and "motion" in groups and 800 in (code, groups["motion"]) \
                        and not {code, groups["motion"]} & set(CYCLES):
                    # G80 beside G0 or G1 (Fanuc posts' safety line, G0 G17 G40 G49 G80 G90): the cycle
                    # cancelled, then the other's mode; RS274/NGC keeps them in one group and refuses
                    groups["motion"] = code if code != 800 else groups["motion"]
                    continue
                if group in groups and group != "non-modal":
                    raise self.fail(f"two codes of the {group} group ({_g_text(groups[group])}, {text_word})")
                if group == "non-modal":
                    # G4, G28, G53: one of them a line, with G53 the only one beside a motion code
                    key = "non-modal"
                    if key in groups:
                        raise self.fail(f"two non-modal codes ({_g_text(groups[key])}, {text_word})")
                groups[group] = code
            elif letter == "M":
                code = _code(value)
                if code is not None and code % 10 == 0 and code // 10 in M_REFUSED:
                    raise self.fail(M_REFUSED[code // 10])
                if code is None or code % 10 or code // 10 not in M_GROUPS:
                    raise self.fail(f"{text_word.upper()} is not supported")
                group = M_GROUPS[code // 10]
                if group in mgroups:
                    raise self.fail(f"two M codes of the {group} group (M{mgroups[group]}, {text_word})")
                mgroups[group] = code // 10
            elif letter == "N":
                if not value.is_integer() or value < 0:
                    raise self.fail(f"line number {text_word} is not a whole number")
                self.number = int(value)
            elif letter == "O":
                raise self.fail("O words (subroutines, loops, conditions) are not supported")
            else:
                if letter in seen:
                    raise self.fail(f"{letter} given twice")
                seen[letter] = value
        return self._execute(seen, groups, mgroups)

    # ------------------------------------------------------------------ RS274/NGC's order
    def _execute(self, seen, groups, mgroups) -> bool:
        m = self.m
        nonmodal = groups.get("non-modal")
        motion_code = groups.get("motion")
        if "F" in seen and not seen["F"] > 0.0:
            raise self.fail("the feed rate F must be > 0")
        if "S" in seen:
            if seen["S"] < 0.0:
                raise self.fail("the spindle speed S must be >= 0")
            m.speed = seen["S"]
        if "T" in seen:
            t = seen["T"]
            if t == 0.0:
                raise self.fail("T0 (an empty spindle) is not supported: the bench's spindle holds a tool (tools "
                                f"{', '.join(str(k) for k in sorted(self.setup.tools))})")
            if not t.is_integer() or int(t) not in self.setup.tools:
                raise self.fail(f"T{t:g} is not in the tool table (tools "
                                f"{', '.join(str(k) for k in sorted(self.setup.tools))})")
            m.selected = int(t)
        if mgroups.get("tool change") == 6:
            if m.selected is None:
                raise self.fail("M6 with no tool selected (T)")
            m.tool = m.selected
            m.spindle = False  # the spindle stops for the change (RS274/NGC's STOP_SPINDLE_TURNING)
        spindle = mgroups.get("spindle")
        if spindle in (3, 4):
            m.spindle = True
        elif spindle == 5:
            m.spindle = False
        # coolant (M7, M8, M9): no motion; the bench has none
        if nonmodal == 40:  # dwell
            if any(a in seen for a in "XYZIJRQL") or motion_code is not None:
                raise self.fail("G4 with a motion on the same line")
            if "P" not in seen or seen["P"] < 0.0:
                raise self.fail("G4 needs P, the dwell in seconds (>= 0)")
            if seen["P"] > 0.0:
                self._block("dwell", tuple(self.pos), dwell=seen["P"])
        # plane: G17 only (the others are refused as read)
        if "F" in seen:
            # in the units before this line's G20/G21 (RS274/NGC sets the feed first; a feed is kept
            # as a speed, the same one after a change of units)
            m.feed = seen["F"] * UNITS[m.units] / 60.0
        if "units" in groups:
            m.units = groups["units"] // 10
        if groups.get("tool length offset") == 430:
            if "H" in seen:
                h = seen["H"]
                if not h.is_integer() or int(h) not in self.offsets:
                    raise self.fail(f"H{h:g} is not in the tool offset table ({sorted(self.offsets) or 'empty'})")
                m.tool_length = self.offsets[int(h)]
            elif m.tool in self.offsets:
                m.tool_length = self.offsets[m.tool]  # G43 alone: the offset of the tool in the spindle
            else:
                raise self.fail(f"G43 without H: tool {m.tool} in the spindle has no offset in the table")
        elif groups.get("tool length offset") == 490:
            m.tool_length = 0.0
        if "H" in seen and groups.get("tool length offset") != 430:
            raise self.fail("H without G43")
        if "coordinate system" in groups:
            index = groups["coordinate system"] // 10
            if index not in self.setup.work_offsets:
                raise self.fail(f"G{index}: its work offset is not in the set-up (it has "
                                f"{', '.join(f'G{k}' for k in sorted(self.setup.work_offsets))})")
            m.work = self.setup.work_offsets[index]
        if "distance" in groups:
            m.absolute = groups["distance"] == 900
        if "arc distance" in groups:
            m.arc_absolute = groups["arc distance"] == 901
        if "retract" in groups:
            m.retract_r = groups["retract"] == 990
        axes = [a for a in "XYZ" if a in seen]
        if nonmodal == 280:  # home
            if motion_code is not None:
                raise self.fail("G28 with a motion code on the same line (both use the axis words)")
            self._home(seen, axes)
        elif nonmodal != 40:
            if "P" in seen and not (motion_code in (20, 30, 820) or (m.motion in (20, 30, 820) and motion_code is None)
                                    or groups.get("path control") == 640):
                raise self.fail("P without G4, G64, G82 or an arc")
            self._motion(seen, groups, axes, motion_code, nonmodal == 530)
        stop = mgroups.get("stop")
        if stop in (2, 30):
            self.prog.end_line = self.line_no
            return True
        return False

    # ------------------------------------------------------------------ geometry
    def origin(self) -> tuple[float, float, float]:
        """The machine position of the program's zero (the work offset, z the tool's length above it)."""
        w = self.m.work
        return (w[0], w[1], w[2] + self.m.tool_length)

    def program_point(self) -> list[float]:
        """The current position in program units."""
        scale, o = UNITS[self.m.units], self.origin()
        return [(p - oi) / scale for p, oi in zip(self.pos, o)]

    def machine_point(self, point) -> tuple[float, float, float]:
        scale, o = UNITS[self.m.units], self.origin()
        return tuple(oi + v * scale for oi, v in zip(o, point))

    def _block(self, kind: str, end: tuple, center=None, dwell: float = 0.0, turns: int = 1) -> None:
        """A block from the current position to ``end`` (machine coordinates), checked against the travel."""
        m = self.m
        if kind != "dwell":
            self._check_travel(end, center, kind, turns)
        feed = 0.0 if kind in ("rapid", "dwell") else m.feed
        block = Block(self.line_no, self.number, kind, tuple(self.pos), tuple(end), feed=feed, center=center,
                      dwell=dwell, spindle=m.spindle, spindle_speed=m.speed, source=self.src, tool=m.tool, turns=turns)
        if kind == "dwell" or block.length > 0.0:
            self.prog.blocks.append(block)
        self.pos = list(end)

    def _check_travel(self, end, center, kind, turns) -> None:
        """A move beyond an axis's travel is an error (a control's soft limits), naming the axis."""
        pts = [(1.0, end)]
        if center is not None:
            # the arc's extreme points: where it crosses the axes through its centre
            b = Block(0, None, kind, tuple(self.pos), tuple(end), center=center, turns=turns)
            a0 = math.atan2(self.pos[1] - center[1], self.pos[0] - center[0])
            sweep = b.sweep
            r = max(b.radius, b.end_radius)
            for k in range(-8, 9):
                ang = k * math.pi / 2.0
                frac = (ang - a0) / sweep if sweep else -1.0
                if 0.0 < frac < 1.0:
                    pts.append((frac, (center[0] + r * math.cos(ang), center[1] + r * math.sin(ang), end[2])))
        # the first point along the path beyond a limit is the one named
        for _, p in sorted(pts, key=lambda fp: fp[0]):
            for i, a in enumerate("xyz"):
                lo, hi = self.setup.travel[i]
                if not lo - 1e-12 <= p[i] <= hi + 1e-12:
                    raise self.fail(f"soft limit: the move takes axis {a} to {p[i]:.6g} m, beyond its travel "
                                    f"[{lo:g}, {hi:g}] m")

    # ------------------------------------------------------------------ motion
    def _home(self, seen, axes) -> None:
        """G28: with axis words, a rapid to the intermediate point they give (in the current coordinate
        system), then those axes to the home position; without, every axis to home."""
        home = self.setup.home
        if axes:
            target = self._target(seen, axes)
            self._block("rapid", target)
            end = list(self.pos)
            for a in axes:
                i = "XYZ".index(a)
                end[i] = home[i]
            self._block("rapid", tuple(end))
        else:
            self._block("rapid", tuple(home))

    def _target(self, seen, axes) -> tuple:
        """The machine position the axis words name (G90 / G91)."""
        scale, o = UNITS[self.m.units], self.origin()
        end = list(self.pos)
        for i, a in enumerate("XYZ"):
            if a in seen:
                end[i] = self.pos[i] + seen[a] * scale if not self.m.absolute else o[i] + seen[a] * scale
        return tuple(end)

    def _motion(self, seen, groups, axes, motion_code, machine) -> None:
        m = self.m
        if motion_code is not None:
            if motion_code not in CYCLES:
                m.cycle_il = None  # a cycle's initial level lasts while cycles follow one another
            if motion_code == 800:  # G80: no motion mode
                if axes:
                    raise self.fail("axis words with G80 (the cycle's cancel)")
                m.motion = None
                return
            new_cycle = motion_code in CYCLES and motion_code != m.motion
            m.motion = motion_code
        else:
            new_cycle = False
        arc_words = [a for a in "IJR" if a in seen]
        if m.motion in CYCLES:
            if arc_words and "R" not in seen:
                raise self.fail(f"{', '.join(arc_words)} in a canned cycle")
            if axes or motion_code is not None:
                self._cycle(seen, axes, new_cycle, motion_code is not None)
            elif any(k in seen for k in "RQPL"):
                raise self.fail("cycle words without axis words (X, Y, Z)")
            return
        if "L" in seen or ("Q" in seen and groups.get("path control") != 640):
            raise self.fail(f"{'L' if 'L' in seen else 'Q'} without a canned cycle (G73, G81, G82, G83)")
        if arc_words and m.motion not in (20, 30):
            raise self.fail(f"{', '.join(arc_words)} without an arc (G2, G3)")
        if machine:
            if m.motion not in (0, 10):
                raise self.fail("G53 needs G0 or G1 (machine coordinates for a straight move)")
            if not axes:
                raise self.fail("G53 without axis words")
        if not axes and not (m.motion in (20, 30) and arc_words):
            return  # a mode set, or nothing to move
        if m.motion is None:
            raise self.fail("a move with no motion mode (G0, G1, G2, G3) in effect")
        if machine:  # G53: the named axes to machine positions, offsets and distance mode aside
            scale = UNITS[m.units]
            end = list(self.pos)
            for i, a in enumerate("XYZ"):
                if a in seen:
                    end[i] = seen[a] * scale
            end = tuple(end)
        else:
            end = self._target(seen, axes)
        if m.motion != 0 and m.feed is None:
            raise self.fail("a feed move with no feed rate F set")
        kind = {0: "rapid", 10: "feed", 20: "arc_cw", 30: "arc_ccw"}[m.motion]
        if self.line_no in self.wrong and m.motion == 10:
            kind = "rapid"  # the program error studied: this feed move runs at the rapid rate
            self.made_rapid.add(self.line_no)
        center, turns = None, 1
        if m.motion in (20, 30):
            center, turns = self._arc(seen, end)
        self._block(kind, end, center, turns=turns)

    def _arc(self, seen, end) -> tuple[tuple[float, float], int]:
        """An arc's centre (x, y) [m] from I J or R, checked as RS274/NGC checks it, and its turns."""
        m = self.m
        scale = UNITS[m.units]
        turns = 1
        if "P" in seen:
            p = seen["P"]
            if not p.is_integer() or p < 1:
                raise self.fail(f"an arc's P (its turns) must be a whole number >= 1, got {p:g}")
            turns = int(p)
        x0, y0, x1, y1 = self.pos[0], self.pos[1], end[0], end[1]
        rtol = RADIUS_TOLERANCE[m.units] * scale
        if "R" in seen:
            if "I" in seen or "J" in seen:
                raise self.fail("an arc with both R and I/J")
            if x0 == x1 and y0 == y1:
                raise self.fail("a full circle cannot be given by R (use I, J)")
            r = seen["R"] * scale
            if r == 0.0:
                raise self.fail("an arc of radius R 0")
            half = math.hypot(x1 - x0, y1 - y0) / 2.0
            if half - abs(r) > rtol:
                raise self.fail(f"the radius R {abs(seen['R']):g} is less than half the chord")
            half = min(half, abs(r)) if half / abs(r) > 1.0 - 1e-12 else half
            cw = m.motion == 20
            # LinuxCNC's arc_data_r: the centre off the chord's midpoint, left of it for G3 (R > 0)
            theta = math.atan2(y1 - y0, x1 - x0) + (-math.pi / 2.0 if cw == (r > 0.0) else math.pi / 2.0)
            offset = abs(r) * math.cos(math.asin(min(half / abs(r), 1.0)))
            return ((x0 + x1) / 2.0 + offset * math.cos(theta), (y0 + y1) / 2.0 + offset * math.sin(theta)), turns
        if "I" not in seen and "J" not in seen:
            raise self.fail("an arc needs its centre (I, J) or its radius (R)")
        if m.arc_absolute:
            o = self.origin()
            cx = o[0] + seen["I"] * scale if "I" in seen else x0
            cy = o[1] + seen["J"] * scale if "J" in seen else y0
        else:
            cx, cy = x0 + seen.get("I", 0.0) * scale, y0 + seen.get("J", 0.0) * scale
        r0, r1 = math.hypot(x0 - cx, y0 - cy), math.hypot(x1 - cx, y1 - cy)
        if r0 < rtol or r1 < rtol:
            raise self.fail(f"an arc of radius 0 (start {r0 / scale:.6g}, end {r1 / scale:.6g})")
        abs_err = abs(r0 - r1)
        spiral = SPIRAL_TOLERANCE[m.units] * scale
        if abs_err > 100.0 * spiral or (abs_err / max(r0, r1) > SPIRAL_RELATIVE_TOLERANCE and abs_err > spiral):
            raise self.fail(f"the end is not on the arc (radius {r0 / scale:.6g} at the start, {r1 / scale:.6g} at "
                            f"the end)")
        return (cx, cy), turns

    # ------------------------------------------------------------------ canned cycles
    def _cycle(self, seen, axes, new_cycle: bool, code_on_line: bool) -> None:
        """A drilling cycle (G73, G81, G82, G83) at the named point, expanded into moves as RS274/NGC
        (LinuxCNC's ``convert_cycle_xy``) makes them: in program units, then to machine positions."""
        m = self.m
        code = m.motion
        if m.feed is None:
            raise self.fail("a canned cycle with no feed rate F set")
        if "Z" in seen:
            m.cycle_z = seen["Z"]
        elif new_cycle or m.cycle_z is None:
            raise self.fail(f"{_g_text(code)} needs Z, the hole's bottom")
        if "R" in seen:
            m.cycle_r = seen["R"]
        elif new_cycle or m.cycle_r is None:
            raise self.fail(f"{_g_text(code)} needs R, the retract plane")
        if code in (730, 830):
            if "Q" in seen:
                m.cycle_q = seen["Q"]
            if m.cycle_q is None or not m.cycle_q > 0.0:
                raise self.fail(f"{_g_text(code)} needs Q, the peck depth, > 0")
        if code == 820:
            if "P" in seen:
                m.cycle_p = seen["P"]
            if m.cycle_p is None or m.cycle_p < 0.0:
                raise self.fail("G82 needs P, the dwell at the bottom in seconds (>= 0)")
        repeats = 1
        if "L" in seen:
            if not seen["L"].is_integer() or seen["L"] < 1:
                raise self.fail(f"L, the cycle's repeats, must be a whole number >= 1, got {seen['L']:g}")
            repeats = int(seen["L"])
        here = self.program_point()
        if m.cycle_il is None:
            m.cycle_il = here[2]
        old = m.cycle_il
        if m.absolute:
            r, bottom = m.cycle_r, m.cycle_z
            x, y = seen.get("X", here[0]), seen.get("Y", here[1])
            dx = dy = 0.0
        else:
            r = m.cycle_r + old
            bottom = r + m.cycle_z
            x, y = here[0], here[1]
            dx, dy = seen.get("X", 0.0), seen.get("Y", 0.0)
        if r < bottom:
            raise self.fail(f"the R plane ({r:g}) is below the hole's bottom Z ({bottom:g})")
        clearance = self.setup.peck_clearance / UNITS[m.units]  # the machine's, in program units
        current = here[2]
        if _above(r, old):
            self._move("rapid", (here[0], here[1], r))
            old = r
            current = r
        clear = r if m.retract_r else old
        for repeat in range(repeats):
            x, y = x + dx, y + dy
            if repeat == 0 and _above(current, r):
                self._move("rapid", (x, y, current))
                self._move("rapid", (x, y, r))
            else:
                self._move("rapid", (x, y, clear))
                if _above(clear, r):
                    self._move("rapid", (x, y, r))
            if code in (810, 820):
                self._move("feed", (x, y, bottom))
                if code == 820 and m.cycle_p > 0.0:
                    self._block("dwell", tuple(self.pos), dwell=m.cycle_p)
            else:
                depth = r - m.cycle_q
                while depth > bottom:
                    self._move("feed", (x, y, depth))
                    if code == 830:
                        self._move("rapid", (x, y, r))
                    self._move("rapid", (x, y, depth + clearance))
                    depth -= m.cycle_q
                self._move("feed", (x, y, bottom))
            self._move("rapid", (x, y, clear))

    def _move(self, kind: str, point) -> None:
        """A straight move to a point in program units (a cycle's)."""
        self._block(kind, self.machine_point(point))
