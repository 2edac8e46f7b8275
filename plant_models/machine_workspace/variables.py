"""The one table of the workspace's variables (see ``collision_estimator.variables.Variable``).

The workspace holds the machine's bodies (workpiece, fixture, table: axis-aligned boxes in
machine coordinates) and the spindle's (the tool, a cantilever below the gauge point, and the
holder above it), and gives each axis's drive the contact force.  Standard library only (loaded
inside the FMU).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Union

Value = Union[float, int, bool, str]


@dataclass(frozen=True)
class Variable:
    """One FMU variable (see ``collision_estimator.variables.Variable``)."""

    name: str
    type: str
    causality: str
    start: Value
    unit: str | None
    description: str
    piecewise_constant: bool = False
    min: float | None = None
    max: float | None = None

    @property
    def variability(self) -> str:
        """FMI variability: parameters fixed; Reals continuous unless piecewise constant."""
        if self.causality == "parameter":
            return "fixed"
        if self.type == "Real" and not self.piecewise_constant:
            return "continuous"
        return "discrete"


def _p(name, start, unit, description, min=None, max=None):
    return Variable(name, "Real", "parameter", start, unit, description, min=min, max=max)


#: The bodies, in the order a contact looks for them: (name, body number, cuttable)
BODIES = (("workpiece", 1, True), ("fixture", 2, False), ("table", 3, False))
#: Their boxes' defaults [m]: x_min, x_max, y_min, y_max, z_min, z_max (machine coordinates)
BOXES = {"workpiece": (0.10, 0.25, 0.05, 0.15, 0.0, 0.05), "fixture": (0.26, 0.30, 0.05, 0.15, 0.0, 0.065),
         "table": (-1.0, 1.0, -1.0, 1.0, -0.10, 0.0)}
_WHAT = {"workpiece": "Workpiece (stock, cut where the spindle turns)", "fixture": "Fixture (clamp; never cut)",
         "table": "Machine table (never cut)"}

_BOX_VARIABLES = tuple(
    _p(f"{body}_{axis}_{end}", BOXES[body][2 * i + j], "m", f"{_WHAT[body]}: box {end} {axis} in machine coordinates",
       min=-1000.0, max=1000.0)
    for body, _, _ in BODIES for i, axis in enumerate("xyz") for j, end in enumerate(("min", "max")))

#: The magazine's tools 1 to this (the input ``tool`` selects; 0 is ``tool_length``, ``tool_diameter``)
MAX_TOOLS = 8

_TOOL_VARIABLES = tuple(
    v for k in range(1, MAX_TOOLS + 1) for v in (
        _p(f"tool_{k}_length", 0.100, "m", f"True length of tool {k} of the magazine, gauge point to tip", min=1e-4,
           max=10.0),
        _p(f"tool_{k}_diameter", 0.007, "m", f"Diameter of tool {k} of the magazine", min=1e-5, max=1.0)))

VARIABLES: tuple[Variable, ...] = (
    # --- inputs: the spindle's gauge point (the three axes' true positions) and its motion ----------
    Variable("position_x", "Real", "input", 0.0, "m", "Gauge point x: axis x's true position (position_true)",
             min=-1000.0, max=1000.0),
    Variable("position_y", "Real", "input", 0.0, "m", "Gauge point y: axis y's true position (position_true)",
             min=-1000.0, max=1000.0),
    Variable("position_z", "Real", "input", 0.3, "m",
             "Gauge point z (the tool's top, the holder's bottom): axis z's true position (position_true)",
             min=-1000.0, max=1000.0),
    Variable("velocity_x", "Real", "input", 0.0, "m/s", "Axis x's true velocity (velocity_true)", min=-100.0, max=100.0),
    Variable("velocity_y", "Real", "input", 0.0, "m/s", "Axis y's true velocity (velocity_true)", min=-100.0, max=100.0),
    Variable("velocity_z", "Real", "input", 0.0, "m/s", "Axis z's true velocity (velocity_true)", min=-100.0, max=100.0),
    Variable("spindle_speed", "Real", "input", 0.0, "1/min", "Spindle speed (0: stopped; the NC's spindle_speed)",
             min=0.0, max=1e6),
    Variable("tool", "Integer", "input", 0, None, "The tool in the spindle (the NC's tool): 0 the one of "
             f"tool_length and tool_diameter, 1 to {MAX_TOOLS} the magazine's tool_N_length and tool_N_diameter",
             min=0, max=MAX_TOOLS),
    # --- outputs ----------------------------------------------------------------------------------
    Variable("force_x", "Real", "output", 0.0, "N",
             "Contact force on axis x, positive against +position motion (BallScrewAxis force_external)"),
    Variable("force_y", "Real", "output", 0.0, "N", "Contact force on axis y, as force_x"),
    Variable("force_z", "Real", "output", 0.0, "N", "Contact force on axis z, as force_x"),
    Variable("force_peak", "Real", "output", 0.0, "N", "Largest magnitude of the contact force so far"),
    Variable("tool_tip_z", "Real", "output", 0.0, "m", "Tool tip z: position_z - the length of the tool in the spindle"),
    Variable("contact", "Boolean", "output", False, None, "The tool or the holder touches a body"),
    Variable("cutting", "Boolean", "output", False, None,
             "The turning tool is in the workpiece, cutting it (a contact the program means; every other is not)"),
    Variable("holder_contact", "Boolean", "output", False, None, "The holder (spindle nose) touches a body"),
    Variable("tool_broken", "Boolean", "output", False, None, "The tool in the spindle has broken"),
    Variable("body", "Integer", "output", 0, None, "The body touched: 0 none, 1 workpiece, 2 fixture, 3 table "
             "(the holder's where both touch)"),
    # --- the spindle side -----------------------------------------------------------------------------
    _p("tool_length", 0.100, "m", "True length of tool 0, gauge point to tip (the offset table says what the NC "
       "believes)", min=1e-4, max=10.0),
    _p("tool_diameter", 0.007, "m", "Diameter d of tool 0; effective diameter 0.8 d as the plant's drill", min=1e-5,
       max=1.0),
    *_TOOL_VARIABLES,
    _p("tool_overhang", 0.045, "m", "Free length of the tool out of its holder (bending and buckling)",
       min=1e-4, max=10.0),
    _p("tool_modulus", 210e9, "Pa", "Young's modulus of the tool", min=1e6, max=1e13),
    _p("tool_strength", 3.0e9, "Pa", "Bending strength of the tool", min=1e3, max=1e11),
    _p("tool_yield_travel", 0.002, "m", "End-on: travel at the buckling load before the buckled tool breaks",
       min=0.0, max=10.0),
    _p("cutting_coefficient", 7.0e8, "Pa",
       "Specific cutting force k_c of the workpiece (aluminium alloy: 700 N/mm2; steel about 2000): a turning "
       "tool moving into it feels k_c h f, h the engaged depth (d/2 plunging), f the feed per revolution",
       min=0.0, max=1e12),
    _p("holder_radius", 0.025, "m", "Half-width of the holder (spindle nose) box around the spindle axis",
       min=1e-4, max=10.0),
    _p("holder_height", 0.080, "m", "Height of the holder box above the gauge point", min=1e-4, max=10.0),
    _p("holder_stiffness", 5e7, "N/m", "Contact stiffness of the holder against a body", min=0.0, max=1e12),
    _p("holder_damping", 2000.0, "N/(m/s)", "Contact damping of the holder against a body", min=0.0, max=1e9),
    # --- the bodies -------------------------------------------------------------------------------------
    *_BOX_VARIABLES,
    _p("sample_time", 0.000125, "s", "The drives' sample time h: a communication step runs every sample "
       "t0 + n*h inside it", min=1e-7, max=0.1),
)

BY_NAME: dict[str, Variable] = {v.name: v for v in VARIABLES}
PARAMETERS: tuple[Variable, ...] = tuple(v for v in VARIABLES if v.causality == "parameter")
DEFAULTS: dict[str, Value] = {v.name: v.start for v in PARAMETERS}
