"""The one table of the ball-screw axis plant's variables.

Every parameter, input and output is declared here once (name, type, causality,
default, unit, description); the core, the FMU wrapper, the model description
and the docs take them from it.  Defaults: the paper's x axis (Tables 1-2) with
the noise calibrated to its idle statistics.  Standard library only (loaded
inside the FMU).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Union

Value = Union[float, int, bool, str]

# Screw inertia reflected through the lead: Ma - Mz = J (2 pi / l)^2.
_REFLECT = (0.016 / (2 * 3.141592653589793)) ** 2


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


def _p(name, start, unit, description, type_=None, min=None, max=None):
    if type_ is None:
        type_ = "Real" if isinstance(start, float) else "Integer" if isinstance(start, int) and not \
            isinstance(start, bool) else "Boolean" if isinstance(start, bool) else "String"
    return Variable(name, type_, "parameter", start, unit if type_ == "Real" else None, description,
                    min=min, max=max)


#: Impact profile codes of the ``impact_type`` parameter.
IMPACT_TYPES = {"none": 0, "half_sine": 1, "triangle": 2, "trapezoid": 3, "step": 4,
                "table": 5, "tool": 6, "obstacle": 7}

VARIABLES: tuple[Variable, ...] = (
    # --- input --------------------------------------------------------------
    Variable("stop", "Boolean", "input", False, None,
             "Stop reaction: from the rising edge the drive brakes (torque) to standstill, then holds"),
    # --- outputs (sampled at the end of each step) ----------------------------
    Variable("current_ref", "Real", "output", 0.0, "A",
             "Drive current reference after saturation, computed from this sample's encoder position"),
    Variable("position", "Real", "output", 0.0, "m",
             "Encoder position: screw angle quantized to encoder_bits per revolution, times lead/(2 pi)"),
    Variable("position_true", "Real", "output", 0.0, "m", "True stage position (truth, for scoring)"),
    Variable("velocity_true", "Real", "output", 0.0, "m/s", "True stage velocity (truth)"),
    Variable("force_collision_true", "Real", "output", 0.0, "N",
             "True impact force on the stage, positive against +position motion (truth)"),
    Variable("force_cutting_true", "Real", "output", 0.0, "N", "True cutting force on the stage (truth)"),
    Variable("current_actual", "Real", "output", 0.0, "A", "Motor current after the current-loop lag"),
    Variable("position_reference", "Real", "output", 0.0, "m", "Trajectory generator's position reference"),
    Variable("contact", "Boolean", "output", False, None, "An impact force is acting on the stage"),
    Variable("tool_broken", "Boolean", "output", False, None, "The tool has broken (tool contact)"),
    Variable("stopped", "Boolean", "output", False, None, "Stop reaction finished: braked to rest, holding"),
    Variable("cutting", "Boolean", "output", False, None,
             "The NC's cutting signal: a cutting load is set and cutting_start <= t < cutting_end"),
    # --- mechanics (true plant, eq. 8) ----------------------------------------
    _p("mass_stage", 55.0, "kg", "Stage mass Mz incl. workpiece (paper x: 55, z: 175)", min=0.001, max=1000000.0),
    _p("screw_inertia", 172.0 * _REFLECT, "kg.m2",
       "Screw + motor inertia Jz; Ma = Mz + Jz (2 pi/l)^2 (paper x: Ma = 227 kg)", min=1e-09, max=1000.0),
    _p("lead", 0.016, "m", "Ball-screw lead per revolution (paper: 16 mm)", min=0.0001, max=1.0),
    _p("torque_constant", 0.8, "N.m/A", "Motor torque constant Kt (assumed, as in the estimator)", min=0.0001, max=1000.0),
    _p("damping", 667.0, "N/(m/s)", "Viscous friction Da at the stage coordinate", min=0.0, max=10000000.0),
    _p("damping_rate", 0.0, "N/(m/s)/s",
       "Drift of the viscous friction: Da(t) = damping + damping_rate * (t - start), held at 0 from below "
       "(a ball screw's grease warming or cooling; 0: constant)", min=-1e6, max=1e6),
    _p("coulomb", 89.3, "N",
       "Coulomb friction Ca; x preset 104 - 14.7 so the nominal model leaves the paper's idle mean", min=0.0, max=1000000.0),
    _p("stiction", 125.0, "N", "Break-away (static) friction, >= coulomb (Karnopp stick model)", min=0.0, max=1000000.0),
    _p("stick_velocity", 1e-5, "m/s", "Karnopp zero-velocity band: inside it the axis sticks unless forced past stiction", min=0.0, max=1.0),
    _p("gravity", 0.0, "m/s2", "Gravitational acceleration towards -position (0 horizontal, 9.80665 vertical)", min=-100.0, max=100.0),
    _p("two_mass", False, None, "Two-mass mode: finite screw/coupling stiffness between motor side and stage"),
    _p("coupling_stiffness", 1.5e8, "N/m", "Axial stiffness of screw, nut and bearings at the stage (two-mass mode)", min=1.0, max=1000000000000.0),
    _p("coupling_damping", 8000.0, "N/(m/s)", "Damping of the coupling (two-mass mode)", min=0.0, max=1000000000.0),
    _p("ripple_amplitude", 15.0, "N", "Position-periodic friction ripple amplitude (ball recirculation, screw run-out)", min=0.0, max=1000000.0),
    _p("ripple_period", 0.016, "m", "Period of the friction ripple in position (default: one screw revolution)", min=1e-06, max=10.0),
    # --- drive ----------------------------------------------------------------
    _p("start_position", 0.0, "m", "Start (and rest) position of the move", min=-1000.0, max=1000.0),
    _p("end_position", 0.5, "m", "End position of the move", min=-1000.0, max=1000.0),
    _p("feed_rate", 50.0 / 60.0, "m/s", "Commanded feed rate, at most 50 m/min (paper: 50 m/min)", min=1e-06),
    _p("acceleration", 5.0, "m/s2", "Acceleration limit of the trajectory", min=0.001, max=10000.0),
    _p("jerk", 500.0, "m/s3", "Jerk limit of the trajectory", min=0.01, max=10000000.0),
    _p("move_start", 0.01, "s", "Time the move starts (the axis holds at start_position before)", min=0.0, max=1000000000.0),
    _p("reciprocate", False, None, "Move back and forth between start and end position forever"),
    _p("dwell_time", 0.05, "s", "Dwell at each end when reciprocating", min=0.0, max=1000000.0),
    _p("return_feed_rate", 0.0, "m/s", "Feed rate of the return move when reciprocating (0: feed_rate)", min=0.0),
    _p("position_gain", 60.0, "1/s", "Position-loop gain Kv (P controller)", min=0.0, max=100000.0),
    _p("velocity_bandwidth", 700.0, "rad/s", "Velocity-loop crossover: proportional gain Ma * bandwidth", min=0.0, max=1000000.0),
    _p("velocity_integral_time", 0.005, "s", "Velocity-loop integral time Ti", min=1e-06, max=1000000.0),
    _p("feedforward", 1.0, "1", "Velocity and acceleration feed-forward gain (0..1)"),
    _p("current_bandwidth", 6000.0, "rad/s", "Current loop as a first-order lag with this bandwidth", min=1.0, max=100000000.0),
    _p("current_limit", 30.0, "A", "Current (reference) saturation", min=0.0, max=100000.0),
    _p("stop_deceleration", 0.0, "m/s2", "Braking after stop with force Ma * this (plus friction); 0 = at the current limit", min=0.0, max=10000.0),
    _p("stop_enabled", True, None, "React to the stop input (false: a connected stop is ignored)"),
    _p("stop_category", 1, None,
       "After braking to rest: 1 torque off but gravity holding (IEC 60204-1 cat. 1); 2 hold position (cat. 2)"),
    # --- encoder, noise -------------------------------------------------------
    _p("encoder_bits", 20, None, "Encoder resolution in bits per screw revolution (paper: 20)", min=8, max=32),
    _p("seed", 1, None, "Seed of the noise generator (runs are reproducible)"),
    _p("noise_force_std", 130.0, "N",
       "Std of the band-limited random force on the stage (friction/load fluctuation)", min=0.0, max=1000000.0),
    _p("noise_bandwidth", 300.0, "Hz", "Corner of the first-order band limit of the random force", min=0.0, max=1000000.0),
    _p("noise_velocity", 0.05, "m/s", "Below this speed the random force (sliding friction fluctuation) fades linearly", min=0.0, max=10.0),
    # --- impact ---------------------------------------------------------------
    _p("impact_type", 0, None,
       "Impact profile: 0 none, 1 half-sine, 2 triangle, 3 trapezoid, 4 step, 5 table, 6 tool, 7 obstacle"),
    _p("impact_onset", 0.3, "s", "Onset time of a time-based pulse or table (types 1-5)", min=-1000000000.0, max=1000000000.0),
    _p("impact_peak", 1000.0, "N", "Peak force of a pulse, positive against +position motion (types 1-4)", min=-10000000.0, max=10000000.0),
    _p("impact_duration", 0.003, "s", "Duration of a pulse (types 1-3)", min=0.0, max=1000000.0),
    _p("impact_rise", 0.001, "s", "Rise and fall time of the trapezoid (type 3)", min=0.0, max=1000000.0),
    _p("impact_table", "", None,
       "CSV file with columns time [s], force [N] (type 5): a path, or a file name in the FMU's profiles"),
    _p("contact_position", 0.3, "m", "Stage position where tool or obstacle contact starts (types 6, 7)", min=-1000.0, max=1000.0),
    _p("contact_side", 1, None, "+1: contact when moving towards +position past contact_position; -1: towards -position"),
    _p("tool_diameter", 0.007, "m", "Drill diameter d; effective diameter 0.8 d (type 6)", min=1e-05, max=1.0),
    _p("tool_overhang", 0.045, "m", "Drill overhang (free length) L (type 6)", min=0.0001, max=10.0),
    _p("tool_modulus", 210e9, "Pa", "Young's modulus of the tool (HSS: 210 GPa)", min=1000000.0, max=10000000000000.0),
    _p("tool_strength", 3.0e9, "Pa", "Bending strength of the tool (HSS: 2.5-3.5 GPa)", min=1000.0, max=100000000000.0),
    _p("tool_loading", 0, None, "0: bending (tool side-on, cantilever); 1: axial (buckling)"),
    _p("tool_yield_travel", 0.002, "m",
       "Axial loading: travel at the buckling load before the buckled tool breaks (calibrated, see docs/fmus.md)", min=0.0, max=10.0),
    _p("second_hit_gap", 0.0, "m", "Travel after the break until the broken tool hits again (0: no second hit)", min=0.0, max=10.0),
    _p("obstacle_stiffness", 5e7, "N/m", "Contact stiffness of a rigid obstacle (holder against fixture, type 7)", min=0.0, max=1000000000000.0),
    _p("obstacle_damping", 2000.0, "N/(m/s)", "Contact damping of the rigid obstacle (type 7)", min=0.0, max=1000000000.0),
    # --- cutting load ---------------------------------------------------------
    _p("cutting_mean", 0.0, "N", "Mean cutting force on the stage, against +position motion", min=-10000000.0, max=10000000.0),
    _p("cutting_amplitude", 0.0, "N", "Tooth-passing amplitude: harmonics k = 1..3 with amplitude A/k", min=-10000000.0, max=10000000.0),
    _p("spindle_speed", 6000.0, "1/min", "Spindle speed for the tooth-passing frequency", min=0.0, max=1000000.0),
    _p("teeth", 2, None, "Number of teeth of the cutter", min=1, max=1000),
    _p("cutting_start", 0.2, "s", "Start time of the cutting load", min=-1000000000.0, max=1000000000.0),
    _p("cutting_end", 0.4, "s", "End time of the cutting load", min=-1000000000.0, max=1000000000.0),
    # --- integration ----------------------------------------------------------
    _p("sample_time", 0.000125, "s", "Drive sample time h; a communication step runs every sample t0 + n*h inside it (paper: 0.125 ms)", min=1e-07, max=0.1),
    _p("substeps", 4, None, "Integration substeps per sample (semi-implicit Euler; see the convergence test)", min=1, max=1000),
    # --- an outside NC and workspace (appended: the earlier value references stay) -------------
    _p("reference_source", 0, None,
       "Where the drive's reference comes from: 0 the built-in jerk-limited move (start_position to end_position); "
       "1 the inputs position_command, velocity_command, acceleration_command (an NC's interpolator)",
       min=0, max=1),
    Variable("position_command", "Real", "input", 0.0, "m",
             "Position reference from an NC (reference_source = 1): the value held over a step is the drive's "
             "reference at the step's end sample (sample 0's is start_position)", min=-1000.0, max=1000.0),
    Variable("velocity_command", "Real", "input", 0.0, "m/s",
             "Feed-forward velocity from an NC (reference_source = 1), times feedforward; timing as position_command",
             min=-100.0, max=100.0),
    Variable("acceleration_command", "Real", "input", 0.0, "m/s2",
             "Feed-forward acceleration from an NC (reference_source = 1), times feedforward Ma; timing as "
             "position_command", min=-100000.0, max=100000.0),
    Variable("force_external", "Real", "input", 0.0, "N",
             "Contact force computed outside (a workspace model) on the stage, positive against +position motion; "
             "held over the step, added to the impact force (force_collision_true, contact)", min=-1e8, max=1e8),
)

BY_NAME: dict[str, Variable] = {v.name: v for v in VARIABLES}
PARAMETERS: tuple[Variable, ...] = tuple(v for v in VARIABLES if v.causality == "parameter")
DEFAULTS: dict[str, Value] = {v.name: v.start for v in PARAMETERS}
