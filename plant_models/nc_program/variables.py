"""The one table of the NC's variables (see ``collision_estimator.variables.Variable``).

The NC plays a planned part program (``path_table``) and gives each drive its position,
velocity and acceleration references at the drives' sample rate, with the program's cutting
signal and line.  Standard library only (loaded inside the FMU).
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


def _out(name, unit, description, type_="Real"):
    return Variable(name, type_, "output", False if type_ == "Boolean" else 0 if type_ == "Integer" else 0.0,
                    unit, description)


_AXES = tuple(
    _out(f"{q}_{a}", unit, f"{what} of axis {a} for the drive's next sample (BallScrewAxis {cmd})")
    for q, unit, what, cmd in (("position", "m", "Position reference", "position_command"),
                               ("velocity", "m/s", "Velocity feed-forward", "velocity_command"),
                               ("acceleration", "m/s2", "Acceleration feed-forward", "acceleration_command"))
    for a in "xyz")

#: The shipped programs (files of ``programs/``, in the FMU's resources) by number, from 1: the ``program``
#: parameter's values.  A new program is appended, so that a number keeps its program.
PROGRAMS = ("crash_diagonal.path", "crash_x_minus.path", "crash_x_plus.path", "crash_y_minus.path",
            "crash_y_plus.path", "crash_z_minus.path", "pocket_drill.path",
            # the CAM posts' programs (issue 41)
            "cam_block_delete.path", "cam_circle_pocket.path", "cam_fusion_drill.path", "cam_fusion_pocket.path",
            "cam_g53_toolchange.path", "cam_helix_slot.path", "cam_inch_drill.path", "cam_linuxcnc_face.path",
            "cam_mastercam_contour.path", "cam_mastercam_drill.path", "cam_peck_g73.path", "cam_rounded_arcs.path")

VARIABLES: tuple[Variable, ...] = (
    # --- inputs: the axes' collision monitors -------------------------------------------
    *(Variable(f"alarm_{a}", "Boolean", "input", False, None,
               f"Axis {a}'s collision monitor alarms (CollisionEstimator collision)") for a in "xyz"),
    # --- outputs: the interpolator's point for the drives' next sample ------------------
    *_AXES,
    _out("spindle_speed", "1/min", "The spindle's speed S while it turns (M3), 0 while it stands (M5)"),
    _out("cutting", None, "The program's cutting signal: a feed move (G1, G2, G3) or a dwell with the spindle on",
         "Boolean"),
    _out("line", None, "The program line of the block being played (0 before the program and after its end)",
         "Integer"),
    _out("tool", None, "The tool in the spindle: its number in the set-up's magazine (T of the last M6), the "
         "block's (before the program its first block's, after it its last's; 0 with no block)", "Integer"),
    _out("program_done", None, "The program has ended (M30 or its last line): the axes rest at its end point",
         "Boolean"),
    _out("stop", None, "Stop to every drive: an alarm of any axis's monitor in the step before (the OR)", "Boolean"),
    _out("held", None, "Feed hold: an alarm stopped the program, which does not go on (a new start resets it)",
         "Boolean"),
    # --- parameters ---------------------------------------------------------------------
    Variable("path_table", "String", "parameter", "pocket_drill.path", None,
             "The planned program (dobguard machine --plan): a path, or a file name in the FMU's programs "
             "(the shipped examples)"),
    Variable("start_delay", "Real", "parameter", 0.01, "s", "Time the program starts after the start time",
             min=0.0, max=1e9),
    Variable("feed_hold", "Boolean", "parameter", True, None,
             "On an alarm the program stops where it is (the references hold, at rest) and does not go on"),
    Variable("sample_time", "Real", "parameter", 0.000125, "s",
             "The drives' sample time h: a communication step runs every sample t0 + n*h inside it", min=1e-7,
             max=0.1),
    Variable("program", "Integer", "parameter", 0, None,
             "A shipped program by its number, for a tool without String parameters (OMSimulator): "
             + ", ".join(f"{k} {name[:-5]}" for k, name in enumerate(PROGRAMS, start=1))
             + "; 0 plays path_table", min=0, max=len(PROGRAMS)),
)

BY_NAME: dict[str, Variable] = {v.name: v for v in VARIABLES}
PARAMETERS: tuple[Variable, ...] = tuple(v for v in VARIABLES if v.causality == "parameter")
DEFAULTS: dict[str, Value] = {v.name: v.start for v in PARAMETERS}
