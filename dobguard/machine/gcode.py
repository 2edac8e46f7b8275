"""A part program's G-code, read into motion blocks in machine coordinates.

The subset a machine's NC accepts for the bench's programs (RS274/NGC and Fanuc agree on it):

========================  =====================================================================
``G0`` / ``G1``           rapid / feed move to the named axes (``X Y Z``), modal
``G2`` / ``G3``           clockwise / counter-clockwise arc in the XY plane, the centre by ``I J``
                          (incremental from the start) or the radius by ``R`` (negative: the
                          arc of more than 180 degrees); a ``Z`` word makes it a helix; modal
``G4 P``                  dwell of ``P`` seconds (non-modal)
``G17``                   the XY plane (the only one: ``G18``, ``G19`` are refused)
``G20`` / ``G21``         inches / millimetres (default: millimetres)
``G90`` / ``G91``         absolute / incremental coordinates (default: absolute)
``G43 H`` / ``G49``       tool length offset ``H`` from the offset table / cancel it
``G54``                   work offset 1 from the work offset table
``F``                     feed rate in units per minute (``G94``), modal
``S``                     spindle speed [1/min]
``M3`` / ``M5``           spindle on (clockwise) / off
``M30``                   end of program (what follows is not read)
``N``                     a line number; comments ``( ... )`` and ``; ...``; ``%`` lines
========================  =====================================================================

Anything else (a letter or code outside the subset, two codes of one modal group on a line, a feed
move with no feed rate, an arc whose end is not on its circle, ...) is a
:class:`ProgramError` naming the line.  Words of a line take effect in the standard order: feed,
spindle speed, spindle on/off, dwell, plane, units, distance mode, tool length offset, work offset,
motion, end.

Coordinates: a programmed point is the tool tip in the work coordinate system; the machine
position of the axes is that point plus the work offset plus, on z, the active tool length
offset (a tool of length L held in the spindle puts its tip L below the spindle's gauge point, so
the spindle stands L higher).  An axis a block does not name keeps its machine position.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Mapping

#: metres per program unit: G21 millimetres, G20 inches
UNITS = {21: 0.001, 20: 0.0254}
#: the modal groups of the G codes accepted (a line holds at most one code of each)
G_GROUPS = {0: "motion", 1: "motion", 2: "motion", 3: "motion", 4: "dwell", 17: "plane", 20: "units",
            21: "units", 90: "distance", 91: "distance", 43: "tool length offset", 49: "tool length offset",
            54: "work offset"}
M_CODES = (3, 5, 30)
#: the letters of the subset (T, D, K, ... are refused as unsupported)
LETTERS = set("GMXYZIJRFSHPN")
#: an arc's end and start must lie on one circle within this [m] (or 1e-4 of the radius if larger)
ARC_TOLERANCE = 2e-6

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

    @property
    def radius(self) -> float:
        """An arc's radius [m] (from the centre to the start)."""
        if self.center is None:
            return 0.0
        return math.hypot(self.start[0] - self.center[0], self.start[1] - self.center[1])

    @property
    def sweep(self) -> float:
        """An arc's swept angle [rad], positive counter-clockwise (a full circle: +-2 pi)."""
        if self.center is None:
            return 0.0
        cx, cy = self.center
        a0 = math.atan2(self.start[1] - cy, self.start[0] - cx)
        a1 = math.atan2(self.end[1] - cy, self.end[0] - cx)
        d = a1 - a0
        if self.kind == "arc_ccw":
            while d <= 0.0:
                d += 2.0 * math.pi
        else:
            while d >= 0.0:
                d -= 2.0 * math.pi
        return d

    @property
    def length(self) -> float:
        """Path length [m] (a helix: the arc and its z travel together)."""
        dz = self.end[2] - self.start[2]
        if self.center is not None:
            return math.hypot(self.radius * self.sweep, dz)
        return math.sqrt(sum((b - a) ** 2 for a, b in zip(self.start, self.end)))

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
    #: the line of M30, or None (the program ran to its last line)
    end_line: int | None = None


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
        words.append((m.group(1).upper(), float(m.group(2)), m.group(0).replace(" ", "")))
        pos = m.end()
    rest = text[pos:]
    if rest.strip():
        raise ProgramError(f"{where}: cannot read {rest.strip()!r}: {source!r}")
    return words


def read_program(source: str | Path, tool_offsets: Mapping[int, float] | None = None,
                 work_offset: tuple[float, float, float] = (0.0, 0.0, 0.0),
                 start: tuple[float, float, float] = (0.0, 0.0, 0.0), name: str | None = None,
                 rapid_lines: Iterable[int] = ()) -> Program:
    """Read a part program into blocks in machine coordinates.

    Parameters
    ----------
    source : str or pathlib.Path
        The program's text, or a path to a file holding it.
    tool_offsets : mapping of int to float, optional
        The NC's tool length offset table: ``H`` number -> length [m].
    work_offset : tuple of float
        ``G54``'s work offset (x, y, z) [m], machine position of the work coordinate system's origin.
    start : tuple of float
        Machine position of the axes when the program starts [m].
    name : str, optional
        How messages name the program (default: the file's name, or ``program``).
    rapid_lines : iterable of int, optional
        Program lines whose ``G1`` move runs as a rapid ``G0``: the classic program error (a
        ``G0`` typed for a ``G1``), for crash studies.  A line without a ``G1`` move is an error.

    Returns
    -------
    Program

    Raises
    ------
    ProgramError
        Naming the line (``name:line: cause: 'the line'``).
    """
    if isinstance(source, Path) or (isinstance(source, str) and "\n" not in source and source.endswith(".nc")
                                    and Path(source).is_file()):
        path = Path(source)
        text = path.read_text()
        name = name or path.name
    else:
        text = str(source)
        name = name or "program"
    offsets = {int(k): float(v) for k, v in (tool_offsets or {}).items()}
    wrong = {int(k) for k in rapid_lines}
    made_rapid: set[int] = set()
    work = tuple(float(x) for x in work_offset)
    prog = Program(name=name)
    pos = [float(x) for x in start]
    scale, absolute, motion, feed = UNITS[21], True, None, None
    spindle, speed, tool_length, work_active = False, 0.0, 0.0, (0.0, 0.0, 0.0)
    for line_no, raw in enumerate(text.splitlines(), start=1):
        src = raw.strip()
        where = f"{name}:{line_no}"
        body = _strip_comments(src, where)
        if not body.strip() or body.strip() == "%":
            continue
        words = _words(body, where, src)
        seen: dict[str, float] = {}
        groups: dict[str, int] = {}
        m_code = None
        number = None

        def fail(what: str) -> ProgramError:
            return ProgramError(f"{where}: {what}: {src!r}")

        for letter, value, text_word in words:
            if letter not in LETTERS:
                raise fail(f"word {text_word!r} is not supported (the subset: {''.join(sorted(LETTERS))})")
            if letter == "G":
                if not value.is_integer() or int(value) not in G_GROUPS:
                    raise fail(f"{text_word} is not supported")
                group = G_GROUPS[int(value)]
                if group in groups:
                    raise fail(f"two codes of the {group} group (G{groups[group]}, {text_word})")
                groups[group] = int(value)
            elif letter == "M":
                if not value.is_integer() or int(value) not in M_CODES:
                    raise fail(f"{text_word} is not supported")
                if m_code is not None:
                    raise fail(f"two M codes (M{m_code}, {text_word})")
                m_code = int(value)
            elif letter == "N":
                if not value.is_integer() or value < 0:
                    raise fail(f"line number {text_word} is not a whole number")
                number = int(value)
            else:
                if letter in seen:
                    raise fail(f"{letter} given twice")
                seen[letter] = value
        # feed, spindle speed, spindle on/off
        if "F" in seen:
            if not seen["F"] > 0.0:
                raise fail("the feed rate F must be > 0")
            feed_units = seen["F"]
        if "S" in seen:
            if seen["S"] < 0.0:
                raise fail("the spindle speed S must be >= 0")
            speed = seen["S"]
        if m_code == 3:
            spindle = True
        elif m_code == 5:
            spindle = False
        # units first among the modal settings a line's coordinates depend on (the feed's too)
        if "units" in groups:
            scale = UNITS[groups["units"]]
        if "F" in seen:
            feed = feed_units * scale / 60.0
        if "distance" in groups:
            absolute = groups["distance"] == 90
        if groups.get("tool length offset") == 43:
            if "H" not in seen:
                raise fail("G43 needs an H word (the tool length offset's number)")
            h = seen["H"]
            if not h.is_integer() or int(h) not in offsets:
                raise fail(f"H{h:g} is not in the tool offset table ({sorted(offsets) or 'empty'})")
            tool_length = offsets[int(h)]
        elif groups.get("tool length offset") == 49:
            tool_length = 0.0
        if "H" in seen and groups.get("tool length offset") != 43:
            raise fail("H without G43")
        if "work offset" in groups:
            work_active = work
        if "dwell" in groups:
            if any(a in seen for a in "XYZIJR") or "motion" in groups:
                raise fail("G4 with a motion on the same line")
            if "P" not in seen or seen["P"] < 0.0:
                raise fail("G4 needs P, the dwell in seconds (>= 0)")
            if seen["P"] > 0.0:
                prog.blocks.append(Block(line_no, number, "dwell", tuple(pos), tuple(pos), dwell=seen["P"],
                                         spindle=spindle, spindle_speed=speed, source=src))
        elif "P" in seen:
            raise fail("P without G4")
        if "motion" in groups:
            motion = groups["motion"]
        axes = [a for a in "XYZ" if a in seen]
        arc_words = [a for a in "IJR" if a in seen]
        if arc_words and motion not in (2, 3):
            raise fail(f"{', '.join(arc_words)} without an arc (G2, G3)")
        if axes or ("motion" in groups and groups["motion"] in (2, 3) and arc_words):
            if motion is None:
                raise fail("a move with no motion mode (G0, G1, G2, G3) in effect")
            origin = (work_active[0], work_active[1], work_active[2] + tool_length)
            end = list(pos)
            for i, a in enumerate("XYZ"):
                if a in seen:
                    end[i] = pos[i] + seen[a] * scale if not absolute else origin[i] + seen[a] * scale
            kind = {0: "rapid", 1: "feed", 2: "arc_cw", 3: "arc_ccw"}[motion]
            if motion != 0 and feed is None:
                raise fail("a feed move with no feed rate F set")
            if line_no in wrong and motion == 1:
                kind = "rapid"  # the program error studied: this feed move runs at the rapid rate
                made_rapid.add(line_no)
            center = None
            if motion in (2, 3):
                center = _arc_center(pos, end, seen, scale, motion, fail)
            block = Block(line_no, number, kind, tuple(pos), tuple(end), feed=0.0 if kind == "rapid" else feed,
                          center=center, spindle=spindle, spindle_speed=speed, source=src)
            if block.length > 0.0:
                prog.blocks.append(block)
            pos = end
        if m_code == 30:
            prog.end_line = line_no
            break
    missed = sorted(wrong - made_rapid)
    if missed:
        raise ProgramError(f"{name}:{missed[0]}: rapid_lines: the line has no G1 move to run as a rapid")
    prog.final = tuple(pos)
    return prog


def _arc_center(start, end, seen, scale, motion, fail) -> tuple[float, float]:
    """The centre (x, y) of an arc from I J (incremental from the start) or R, checked."""
    x0, y0, x1, y1 = start[0], start[1], end[0], end[1]
    if "R" in seen:
        if "I" in seen or "J" in seen:
            raise fail("an arc with both R and I/J")
        r = seen["R"] * scale
        d = math.hypot(x1 - x0, y1 - y0)
        if d == 0.0:
            raise fail("a full circle cannot be given by R (use I, J)")
        if abs(r) < d / 2.0 * (1.0 - 1e-12):
            raise fail(f"the radius R {abs(seen['R']):g} is less than half the chord")
        mx, my = (x0 + x1) / 2.0, (y0 + y1) / 2.0
        h = math.sqrt(max(r * r - d * d / 4.0, 0.0))
        # the centre left of the chord for a counter-clockwise arc of at most 180 degrees
        ux, uy = -(y1 - y0) / d, (x1 - x0) / d
        side = (1.0 if motion == 3 else -1.0) * (1.0 if r > 0.0 else -1.0)
        return mx + side * h * ux, my + side * h * uy
    if "I" not in seen and "J" not in seen:
        raise fail("an arc needs its centre (I, J) or its radius (R)")
    cx, cy = x0 + seen.get("I", 0.0) * scale, y0 + seen.get("J", 0.0) * scale
    r0, r1 = math.hypot(x0 - cx, y0 - cy), math.hypot(x1 - cx, y1 - cy)
    if r0 == 0.0:
        raise fail("an arc of radius 0")
    if abs(r1 - r0) > max(ARC_TOLERANCE, 1e-4 * r0):
        raise fail(f"the end is not on the arc (radius {r0 / scale:.6g} at the start, {r1 / scale:.6g} at the end)")
    return cx, cy
