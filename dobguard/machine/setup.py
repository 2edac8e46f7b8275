"""What the NC and the machine know of a set-up when a part program runs: the tools in the magazine, the
NC's offset tables, the home position and each axis's travel (all in machine coordinates [m])."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Mapping

#: Tool numbers the machine's magazine (and the workspace's tool table) holds: 1 to this.
MAX_TOOLS = 8


@dataclass(frozen=True)
class Tool:
    """A tool in the magazine: its true length (gauge point to tip) and diameter [m]."""

    length: float
    diameter: float


def _default_tools() -> dict[int, Tool]:
    # 1: the shipped programs' tool (a 7 mm tool, 100 mm out of the gauge line); 2-4: a CAM job's
    # end mill, drill and spot drill
    return {1: Tool(0.100, 0.007), 2: Tool(0.085, 0.010), 3: Tool(0.090, 0.006), 4: Tool(0.075, 0.008)}


@dataclass(frozen=True)
class Setup:
    """The machine's set-up for a program.

    Attributes
    ----------
    tools : dict of int to Tool
        The magazine: tool number ``T`` -> the tool's true geometry (what the workspace's tool is).
    tool_offsets : dict of int to float, optional
        The NC's tool length offset table, ``H`` number -> length [m]: what the operator entered (default:
        each tool's true length under its own number).
    work_offsets : dict of int to tuple
        The NC's work offset table: ``54`` (``G54``) ... ``59`` -> the machine position of that work
        coordinate system's origin [m].  ``G54`` is in effect when a program starts.
    start : tuple of float
        Machine position of x, y, z when the program starts [m] (the spindle above the table).
    home : tuple of float
        The machine's home (reference) position [m], where ``G28`` goes (RS274/NGC's parameters
        5161-5163): the top of z's travel above the table's corner.
    travel : tuple of (float, float)
        Each axis's travel (min, max) [m]: a move beyond it is a soft-limit error.
    spindle_tool : int
        The tool in the spindle when the program starts (its ``T M6`` changes it).
    block_delete : bool
        The block delete switch: lines starting with ``/`` are left out (off: they run).
    peck_clearance : float
        How far above the last peck's depth a ``G73``/``G83`` peck rapids back down [m] (LinuxCNC's
        ``[RS274NGC]G73_PECK_CLEARANCE``/``G83_PECK_CLEARANCE``: 1 mm on a metric machine), whatever
        the program's units.
    """

    tools: dict = field(default_factory=_default_tools)
    tool_offsets: dict | None = None
    work_offsets: dict = field(default_factory=lambda: {54: (0.100, 0.050, 0.050)})
    start: tuple = (0.0, 0.0, 0.300)
    home: tuple = (0.0, 0.0, 0.300)
    travel: tuple = ((-0.050, 0.500), (-0.050, 0.350), (0.0, 0.350))
    spindle_tool: int = 1
    block_delete: bool = False
    peck_clearance: float = 0.001

    def __post_init__(self) -> None:
        tools = {int(k): (v if isinstance(v, Tool) else Tool(*v)) for k, v in dict(self.tools).items()}
        for k, tool in tools.items():
            if not 1 <= k <= MAX_TOOLS:
                raise ValueError(f"tool {k}: the magazine holds tools 1 to {MAX_TOOLS}")
            if not (0.0 < tool.length <= 1.0 and 0.0 < tool.diameter <= 1.0):
                raise ValueError(f"tool {k}: length {tool.length!r} m and diameter {tool.diameter!r} m must be in "
                                 f"(0, 1]")
        object.__setattr__(self, "tools", tools)
        offsets = self.tool_offsets if self.tool_offsets is not None else {k: t.length for k, t in tools.items()}
        object.__setattr__(self, "tool_offsets", {int(k): float(v) for k, v in offsets.items()})
        object.__setattr__(self, "work_offsets", {int(k): tuple(float(x) for x in v)
                                                  for k, v in dict(self.work_offsets).items()})
        if self.spindle_tool not in tools:
            raise ValueError(f"spindle_tool {self.spindle_tool}: not in the magazine ({sorted(tools)})")
        if not 0.0 < self.peck_clearance <= 0.1:
            raise ValueError(f"peck_clearance {self.peck_clearance!r} m: must be in (0, 0.1] m")
        for (lo, hi), a in zip(self.travel, "xyz"):
            if not lo < hi:
                raise ValueError(f"travel of {a}: min {lo!r} must be below max {hi!r}")

    @property
    def work_offset(self) -> tuple:
        """``G54``'s origin (the program's work coordinate system unless it selects another)."""
        return self.work_offsets[54]

    def with_offset_error(self, error: float, number: int = 1) -> "Setup":
        """The same set-up with tool offset ``number`` entered ``error`` [m] off (negative: too short).

        Raises
        ------
        ValueError
            No such offset, or an entry at or below zero or beyond the z travel (``-5`` for ``-5 mm``, say).
        """
        offsets = dict(self.tool_offsets)
        if number not in offsets:
            raise ValueError(f"tool offset H{number} is not in the offset table ({sorted(offsets)})")
        entered = offsets[number] + error
        z_travel = self.travel[2][1] - self.travel[2][0]
        if not 0.0 < entered <= z_travel:
            raise ValueError(f"an offset error of {error!r} m makes H{number} {entered!r} m: a tool length must be in "
                             f"(0, {z_travel:g}] m (the z travel); the error is in metres (-0.005 is 5 mm short; "
                             f"--tool-offset-error=-5mm says it in millimetres)")
        offsets[number] = entered
        return replace(self, tool_offsets=offsets)

    def workspace_tools(self) -> dict[str, float]:
        """The workspace's tool table start values (``tool_N_length``, ``tool_N_diameter``) of the magazine."""
        out = {}
        for k, tool in self.tools.items():
            out[f"tool_{k}_length"] = tool.length
            out[f"tool_{k}_diameter"] = tool.diameter
        return out


def parse_length(text: str) -> float:
    """A length with an optional unit: ``-0.005`` (metres), ``-5mm``, ``-0.2in``, ``-5 mm`` -> metres.

    Raises
    ------
    ValueError
        Not a finite number, or an unknown unit.
    """
    import math
    import re

    m = re.fullmatch(r"\s*([+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)\s*(m|mm|in|um)?\s*", str(text))
    if not m:
        raise ValueError(f"{text!r} is not a length (a number of metres, or with a unit: -5mm, -0.2in)")
    value = float(m.group(1)) * {None: 1.0, "m": 1.0, "mm": 1e-3, "in": 0.0254, "um": 1e-6}[m.group(2)]
    if not math.isfinite(value):
        raise ValueError(f"{text!r} is not a finite length")
    return value


def tools_from(mapping: Mapping[int, tuple]) -> dict[int, Tool]:
    """``{T: (length, diameter)}`` as tools."""
    return {int(k): Tool(float(v[0]), float(v[1])) for k, v in mapping.items()}
