"""The one table of the estimator's variables.

Every parameter, input and output of the collision estimator is declared here
once: name, type, causality, default, unit and description.  The core takes its
defaults from it, the FMU wrapper registers its variables from it, the build
writes units and descriptions into the model description from it, and the
README's variable table is generated from it (``dobguard docs estimator``).

This module imports nothing but the standard library: it is loaded inside the
FMU.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Union

Value = Union[float, int, bool]


@dataclass(frozen=True)
class Variable:
    """One FMU variable.

    Parameters
    ----------
    name : str
        Variable name, used verbatim in the FMU and the core.
    type : str
        ``"Real"``, ``"Integer"`` or ``"Boolean"``.
    causality : str
        ``"parameter"``, ``"input"`` or ``"output"``.
    start : float, int or bool
        Default (parameters) or start value (inputs, outputs).
    unit : str or None
        Unit string as written into the model description (None for
        Integer and Boolean, which FMI 2.0 gives no unit).
    description : str
        One line for the model description and the docs.
    piecewise_constant : bool
        A Real that changes only at discrete instants (FMI variability discrete).
    min, max : float or None
        Declared range (FMI ``min``/``max``, inclusive).  Every build refuses
        a parameter outside it at initialization and an input outside it at
        the step, naming the variable.  The bounds are far beyond any machine
        and keep every intermediate of the estimate finite.
    """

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


#: Torque constant assumed for the paper's machine; the paper does not give it.
#: 0.8 N.m/A is typical of the 1-2 kW, 3000 1/min AC servo motors that drive
#: 16 mm-lead ball screws at 50 m/min (3125 1/min).  The estimated forces scale
#: with it, so set ``torque_constant`` from the motor's data sheet.
TORQUE_CONSTANT_ASSUMED = 0.8

#: Order of the whitening filter's slots (``whiten_1`` .. ``whiten_16``); a fit may use fewer.
WHITEN_ORDER = 16

VARIABLES: tuple[Variable, ...] = (
    # --- inputs -----------------------------------------------------------
    Variable("current_ref", "Real", "input", 0.0, "A",
             "Drive current reference (q-axis, torque-producing) at the communication point (see input_interpolation)",
             min=-1e6, max=1e6),
    Variable("position", "Real", "input", 0.0, "m",
             "Stage position from the encoder at the communication point (see input_interpolation)",
             min=-1000.0, max=1000.0),
    Variable("acknowledge", "Boolean", "input", False, None,
             "While true: clears the latched collision alarm and the exceedance counters"),
    Variable("cutting", "Boolean", "input", False, None,
             "The NC's cutting signal: while true both detectors apply the paper's rule (threshold, threshold_lower, "
             "consecutive) to the change from the tracked cutting level; detection pauses for cutting_settle "
             "after each change"),
    # --- outputs ----------------------------------------------------------
    Variable("force_disturbance", "Real", "output", 0.0, "N",
             "Estimated load force F_l^ (eq. 9) of the last sample of the communication step"),
    Variable("force_collision", "Real", "output", 0.0, "N",
             "Estimated collision force F_col^ = F_l^ - Mzn*g - (Dan*v^ + Can*sgn(v^))"),
    Variable("velocity", "Real", "output", 0.0, "m/s",
             "Estimated stage velocity v^ (pseudo-derivative g*s/(s+g) of position)"),
    Variable("collision", "Boolean", "output", False, None,
             "Latched alarm: set by a detection (see `detector`); held until acknowledged"),
    Variable("exceeding", "Boolean", "output", False, None,
             "The current sample is beyond a threshold: force_collision (detector 0; while cutting, its change from "
             "the cutting level) or glr_statistic on the side of the motion (detector 1)"),
    Variable("detection_time", "Real", "output", -1.0, "s",
             "Sample time of the detection that set the current alarm; -1 while no alarm is latched",
             piecewise_constant=True),
    Variable("detection_count", "Integer", "output", 0, None,
             "Number of detections (runs of exceedances that declare a collision) since the start"),
    Variable("glr_statistic", "Real", "output", 0.0, "1",
             "Detector 1: the bank's matched-filter output of largest magnitude, signed, in innovation sigmas; 0 with detector 0"),
    Variable("adapt_force_offset", "Real", "output", 0.0, "N",
             "adapt = 1: the learnt static force added to the nominal Mzn*g (0 without adaptation)"),
    Variable("adapt_damping_ratio", "Real", "output", 1.0, "1",
             "adapt = 1: the learnt viscous friction over the nominal damping (1 without adaptation)"),
    Variable("adapt_coulomb_ratio", "Real", "output", 1.0, "1",
             "adapt = 1: the learnt Coulomb friction over the nominal coulomb (1 without adaptation)"),
    Variable("adapt_mass_ratio", "Real", "output", 1.0, "1",
             "adapt = 1: the learnt moving mass over the nominal mass_total (1 without adaptation)"),
    Variable("adapt_sigma_ratio", "Real", "output", 1.0, "1",
             "adapt = 1: with detector 1 the tracked innovation sigma over glr_sigma, with detector 0 and "
             "force_collision_sigma > 0 the tracked sigma of force_collision over it (1 otherwise)"),
    Variable("model_health", "Integer", "output", 0, None,
             "adapt = 1: 0 while every learnt term is within adapt_band of nominal; else the sum of 1 static force, "
             "2 damping, 4 Coulomb, 8 mass, 16 noise sigma beyond it (a maintenance warning, not a collision)"),
    # --- parameters (defaults: the paper's x axis, Tables 1-3) ------------
    Variable("torque_constant", "Real", "parameter", TORQUE_CONSTANT_ASSUMED, "N.m/A",
             "Nominal motor torque constant Ktzn (ASSUMED 0.8: not given in the paper; set it from the motor data sheet)",
             max=1000.0),
    Variable("lead", "Real", "parameter", 0.016, "m",
             "Ball-screw lead l per revolution (paper: 16 mm)",
             min=0.0001, max=1.0),
    Variable("mass_total", "Real", "parameter", 227.0, "kg",
             "Nominal total mass of the moving parts Man, screw inertia reflected (paper x: 227, z: 380)",
             max=1e6),
    Variable("mass_stage", "Real", "parameter", 55.0, "kg",
             "Nominal stage mass Mzn, used for the gravity force (paper x: 55, z: 175)",
             max=1e6),
    Variable("damping", "Real", "parameter", 667.0, "N/(m/s)",
             "Nominal viscous friction Dan (paper x: 667, z: 1968)",
             max=1e9),
    Variable("coulomb", "Real", "parameter", 104.0, "N",
             "Nominal Coulomb friction Can (paper x: 104, z: 240)",
             max=1e7),
    Variable("gravity", "Real", "parameter", 0.0, "m/s2",
             "Gravitational acceleration acting towards -position (0 horizontal; 9.80665 vertical with +position up)",
             min=-100.0, max=100.0),
    Variable("cutoff", "Real", "parameter", 1500.0, "rad/s",
             "Cutoff g of the pseudo-derivative and of both low-pass filters (paper: 1500)",
             max=1e6),
    Variable("threshold", "Real", "parameter", 391.8, "N",
             "Upper collision threshold, mu + 5 sigma of an idle run (paper x: 391.8, z: 653.8)",
             min=-1e9, max=1e9),
    Variable("threshold_lower", "Real", "parameter", -421.2, "N",
             "Lower threshold, mu - 5 sigma (paper x: -421.2), for collisions while feeding in -position",
             min=-1e9, max=1e9),
    Variable("consecutive", "Integer", "parameter", 3, None,
             "Successive samples beyond a threshold that declare a collision (paper: 3)",
             max=1_000_000),
    Variable("sample_time", "Real", "parameter", 0.000125, "s",
             "Sample time h of the filters; a communication step runs every sample t0 + n*h inside it (paper: 0.125 ms)",
             min=1e-09, max=1.0),
    Variable("settle_time", "Real", "parameter", 0.005, "s",
             "Detection is off for this long after the start: the filters settle from the first sample",
             max=1e6),
    Variable("velocity_deadband", "Real", "parameter", 0.0, "m/s",
             "Half-width of a linear zone replacing sgn(v^) in the Coulomb term; 0 gives the paper's sign function "
             "(detector 1 needs it > 0: a sign step alarms the whitened detector at every start)",
             max=1000.0),
    # --- detector 1: whitened GLR bank (start values from `dobguard calibrate --budget`) --
    Variable("detector", "Integer", "parameter", 0, None,
             "0: the paper's rule (threshold, threshold_lower, consecutive); 1: whitened matched-filter GLR bank (glr_*, whiten_*)",
             min=0, max=1),
    Variable("glr_mean", "Real", "parameter", 0.0, "N",
             "Detector 1: idle mean of force_collision, removed before whitening",
             min=-1e9, max=1e9),
    Variable("glr_sigma", "Real", "parameter", 1.0, "N",
             "Detector 1: standard deviation of the whitening innovation of idle force_collision",
             max=1e9),
    Variable("glr_threshold", "Real", "parameter", 7.0, "1",
             "Detector 1: alarm when |glr_statistic| exceeds this (innovation sigmas; set for a false-alarm budget)",
             max=1000.0),
    Variable("cutting_time_constant", "Real", "parameter", 0.005, "s",
             "While cutting: time constant of the tracked cutting level subtracted before the test",
             min=1e-06, max=1e6),
    Variable("cutting_settle", "Real", "parameter", 0.015, "s",
             "Detection pauses for this long after each change of `cutting` (cut entry and exit)",
             max=1e6),
    Variable("input_interpolation", "Integer", "parameter", 1, None,
             "Inputs inside a communication step [t, t+H) longer than sample_time h: 1 = first-order hold, sample s "
             "sees current_ref and position on the line through the last two communication points at s - (H - h), "
             "one host step late; 0 = held at the values of t. The same at H = h",
             min=0, max=1),
    # --- adaptation (docs/detectors.md, "Adaptation") ---------------------
    Variable("adapt", "Integer", "parameter", 0, None,
             "1: during non-cutting motion with nothing suspected, the nominal model (static force, viscous and "
             "Coulomb friction, mass) follows the machine by exponentially weighted least squares, and detector 1's "
             "innovation sigma and each of its filters' scales are tracked (detector 0: force_collision's sigma, with "
             "force_collision_sigma > 0); 0: the fixed nominal model (the paper's)",
             min=0, max=1),
    Variable("adapt_time", "Real", "parameter", 60.0, "s",
             "adapt = 1: memory (forgetting time constant) of the learnt model, sigma and filter scales, counted in "
             "learning samples",
             min=1e-06, max=1e9),
    Variable("adapt_guard", "Real", "parameter", 0.5, "1",
             "adapt = 1: learning pauses after a sample whose force_collision is this fraction of the paper "
             "thresholds' half band (threshold - threshold_lower)/2 from their midpoint (both detectors); it also "
             "pauses while cutting, in the cutting pause and while an alarm is latched",
             min=0.0, max=1.0),
    Variable("adapt_band", "Real", "parameter", 0.5, "1",
             "adapt = 1: the range each learnt term is expected in, as a fraction of its nominal (static force: of "
             "coulomb + |Mzn*g|): the scale of the least-squares prior and model_health's band",
             min=0.0, max=100.0),
    Variable("adapt_acceleration", "Real", "parameter", 2.5, "m/s2",
             "adapt = 1: the mass is learnt only from samples whose estimated acceleration exceeds this: commanded "
             "accelerations, not those the random force drives (which would teach the model to cancel noise)",
             min=0.0, max=1e6),
    Variable("adapt_prior", "Real", "parameter", 5.0, "N",
             "adapt = 1: weight of the nominal model as the steady residual force one band's change of a term is "
             "worth; keeps what motion does not excite (mass at constant feed) at nominal",
             min=1e-06, max=1e9),
    Variable("force_collision_sigma", "Real", "parameter", 0.0, "N",
             "adapt = 1 with detector 0: the idle standard deviation of force_collision that threshold and "
             "threshold_lower were set from (mu +- k sigma; dobguard calibrate --budget --adapt writes it); the "
             "force's sigma is then tracked on the samples that learn, and the test's distance from the thresholds' "
             "midpoint is divided by its ratio to this, so the thresholds follow a change of the noise. 0: fixed "
             "thresholds",
             min=0.0, max=1e9),
    Variable("calibration_step", "Real", "parameter", 0.0, "s",
             "The host's communication step the thresholds were calibrated for (dobguard calibrate --host-step); "
             "a step of another size is said once as a warning. 0: not stated",
             max=1.0),
) + tuple(
    Variable(f"whiten_{i}", "Real", "parameter", 0.0, "1",
             f"Detector 1: AR coefficient a_{i} of the whitening filter e[k] = x[k] - sum_i a_i x[k-i], x = force_collision - glr_mean",
             min=-1000.0, max=1000.0)
    for i in range(1, WHITEN_ORDER + 1)
)

BY_NAME: dict[str, Variable] = {v.name: v for v in VARIABLES}
PARAMETERS: tuple[Variable, ...] = tuple(v for v in VARIABLES if v.causality == "parameter")
DEFAULTS: dict[str, Value] = {v.name: v.start for v in PARAMETERS}

#: Nominal parameter sets of the paper's two axes (Table 2; thresholds from Table 3).
#: The z thresholds use the mean +10.8 N, the one for which mu + 5 sigma = 653.8 N.
PRESETS: dict[str, dict[str, Value]] = {
    "x": dict(DEFAULTS),
    "z": dict(DEFAULTS, mass_total=380.0, mass_stage=175.0, damping=1968.0, coulomb=240.0,
              gravity=9.80665, threshold=653.8, threshold_lower=-632.2),
}
