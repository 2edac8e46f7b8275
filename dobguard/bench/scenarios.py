"""Scenario descriptions: one place that gives the start values of both FMUs.

A :class:`Scenario` names an axis preset and an impact preset of the plant,
overrides for either FMU, the simulated time, the noise seed and whether the
estimator's alarm is wired to the plant's stop input.  The paper's tests are in
:data:`PAPER_SCENARIOS`.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

#: Sample time of the bench [s] (the paper's 8 kHz).
SAMPLE_TIME = 0.000125


class ScenarioError(ValueError):
    """A scenario cannot be built; the message names what is wrong."""


def samples_per_step(step: float, h: float = SAMPLE_TIME, name: str = "estimator_step") -> int:
    """Samples of sample time ``h`` in a host step ``step``: a whole number >= 1.

    Raises
    ------
    ScenarioError
        ``step`` is not a positive whole multiple of ``h`` (to 1e-9 relative), naming it as ``name``.
    """
    step = float(step)
    m = int(round(step / h)) if step == step and abs(step) < 1e6 else 0
    if m < 1 or abs(m * h - step) > 1e-9 * step:
        raise ScenarioError(f"{name} {step!r} s is not a positive whole multiple of the sample time {h} s")
    return m


@dataclass(frozen=True)
class Scenario:
    """Start values for the plant and the estimator, and how to run them.

    Parameters
    ----------
    name : str
        Scenario name (used in file names and tables).
    axis : str
        ``"x"`` or ``"z"``: the plant's axis preset and the estimator's nominal model.
    impact : str or None
        Plant impact preset (``ballscrew_axis.presets.IMPACTS``), or None for idle.
    duration : float
        Simulated time [s].
    seed : int
        Plant noise seed.
    stop_reaction : bool
        Wire the estimator's ``collision`` to the plant's ``stop``.
    plant, estimator : dict
        Start-value overrides by variable name.
    estimator_step : float or None
        The communication step at which the master steps the estimator [s], a whole multiple
        of the sample time (a host running the estimator at its own rate, e.g. 1 ms); None:
        every sample.  The plant is stepped every sample either way.
    """

    name: str
    axis: str = "x"
    impact: str | None = None
    duration: float = 0.7
    seed: int = 1
    stop_reaction: bool = False
    plant: dict = field(default_factory=dict)
    estimator: dict = field(default_factory=dict)
    estimator_step: float | None = None

    def plant_parameters(self) -> dict[str, Any]:
        """Plant start values: axis preset, impact preset, seed, stop wiring, overrides."""
        from ballscrew_axis.core import ParameterError
        from ballscrew_axis.presets import preset_parameters
        from ballscrew_axis.variables import DEFAULTS

        try:
            values = preset_parameters(self.axis, self.impact)
        except ParameterError as exc:
            raise ScenarioError(f"scenario '{self.name}': {exc}") from None
        unknown = set(self.plant) - set(DEFAULTS)
        if unknown:
            raise ScenarioError(f"scenario '{self.name}': unknown plant parameter(s) {', '.join(sorted(unknown))}")
        values.update(seed=self.seed, stop_enabled=self.stop_reaction)
        values.update(self.plant)
        return values

    def estimator_parameters(self, calibration: dict[str, Any] | None = None) -> dict[str, Any]:
        """Estimator start values: the axis's nominal model, a calibration, overrides."""
        from collision_estimator.variables import DEFAULTS, PRESETS

        if self.axis not in PRESETS:
            raise ScenarioError(f"scenario '{self.name}': unknown axis '{self.axis}'; known: {', '.join(PRESETS)}")
        unknown = set(self.estimator) - set(DEFAULTS)
        if unknown:
            raise ScenarioError(f"scenario '{self.name}': unknown estimator parameter(s) "
                                f"{', '.join(sorted(unknown))}")
        values = dict(PRESETS[self.axis])
        values.update(calibration or {})
        values.update(self.estimator)
        return values

    def steps(self) -> int:
        """Number of communication steps: ``round(duration / h)``."""
        h = self.sample_time()
        n = int(round(self.duration / h))
        if n < 1 or abs(n * h - self.duration) > 1e-9 * max(1.0, self.duration):
            raise ScenarioError(f"scenario '{self.name}': duration {self.duration} s is not a positive "
                                f"multiple of the sample time {h} s")
        return n

    def sample_time(self) -> float:
        """The plant's sample time; the estimator's must agree, or be the ``estimator_step`` (the
        DOB run at the host's rate)."""
        h_plant = float(self.plant.get("sample_time", SAMPLE_TIME))
        h_est = float(self.estimator.get("sample_time", SAMPLE_TIME))
        at_host_rate = self.estimator_step is not None and abs(h_est - float(self.estimator_step)) <= 1e-12 * h_est
        if abs(h_plant - h_est) > 1e-12 * h_plant and not at_host_rate:
            raise ScenarioError(f"scenario '{self.name}': inconsistent step sizes: plant sample_time "
                                f"{h_plant} s, estimator sample_time {h_est} s")
        return h_plant

    def estimator_every(self) -> int:
        """Plant samples per estimator step: ``estimator_step / h``, a whole number >= 1.

        Raises
        ------
        ScenarioError
            A step that is not a positive whole multiple of the sample time.
        """
        if self.estimator_step is None:
            return 1
        try:
            return samples_per_step(self.estimator_step, self.sample_time())
        except ScenarioError as exc:
            raise ScenarioError(f"scenario '{self.name}': {exc} (the bench steps the plant every sample)") from None

    def with_seed(self, seed: int) -> "Scenario":
        """The same scenario with another noise seed."""
        return replace(self, seed=seed)


PAPER_SCENARIOS: dict[str, Scenario] = {s.name: s for s in (
    Scenario("idle_x", "x", None, duration=0.7),
    Scenario("idle_z", "z", None, duration=0.7),
    Scenario("drill_7mm_x", "x", "drill_7mm_x", duration=0.55),
    Scenario("drill_5mm_x", "x", "drill_5mm_x", duration=0.55),
    Scenario("drill_3mm_x", "x", "drill_3mm_x", duration=0.55),
    Scenario("long_drill_3mm_z", "z", "long_drill_3mm_z", duration=0.45),
    Scenario("obstacle_x", "x", "obstacle_x", duration=0.55),
    Scenario("obstacle_x_stop", "x", "obstacle_x", duration=0.55, stop_reaction=True),
)}


#: Moves without a collision that a detector must pass silently: full strokes with start and
#: stop (``idle_x``, ``idle_z`` above) and back-and-forth strokes with reversals.
MOTION_SCENARIOS: dict[str, Scenario] = {s.name: s for s in (
    Scenario("reversals_x", "x", None, duration=1.0,
             plant=dict(end_position=0.1, reciprocate=True, dwell_time=0.02)),
    Scenario("reversals_z", "z", None, duration=1.0,
             plant=dict(end_position=-0.1, reciprocate=True, dwell_time=0.02)),
)}


#: Mean cutting loads [N] of the cutting scenarios; tooth-passing amplitude half the mean
#: (harmonics A, A/2, A/3 at 200, 400, 600 Hz: 6000 1/min, 2 teeth), cutting from 0.25 to 0.5 s.
CUTTING_LEVELS = (100.0, 200.0, 400.0, 800.0)


def cutting_scenario(mean: float, impact: str | None = None, axis: str = "x") -> Scenario:
    """A move with a cutting load (the NC's cutting signal on from 0.25 to 0.5 s), with or without a collision.

    Parameters
    ----------
    mean : float
        Mean cutting force [N]; the tooth-passing amplitude is half of it.
    impact : str, optional
        An impact preset during the cut (e.g. ``"drill_7mm_x"``: contact at about 0.46 s).
    axis : str
        Axis preset.
    """
    name = f"cutting_{mean:g}N_{axis}" + (f"_{impact}" if impact else "")
    return Scenario(name, axis, impact, duration=0.55,
                    plant=dict(cutting_mean=mean, cutting_amplitude=0.5 * mean, cutting_start=0.25, cutting_end=0.5))


#: The cutting scenarios by name, alone and with the 7 mm drill inside the cut.
CUTTING_SCENARIOS: dict[str, Scenario] = {s.name: s for s in (
    [cutting_scenario(m) for m in CUTTING_LEVELS] + [cutting_scenario(m, "drill_7mm_x") for m in CUTTING_LEVELS])}


#: Every named scenario, by group (what ``dobguard run`` takes, its help and its error list them).
SCENARIO_GROUPS = {"the paper's": PAPER_SCENARIOS, "full strokes and reversals": MOTION_SCENARIOS,
                   "cutting, and drills while cutting": CUTTING_SCENARIOS}


def scenario_names() -> str:
    """Every scenario name, grouped: ``the paper's: idle_x, ...; full strokes and reversals: ...``."""
    return "; ".join(f"{group}: {', '.join(names)}" for group, names in SCENARIO_GROUPS.items())


def get_scenario(name: str) -> Scenario:
    """A named scenario (paper, motion or cutting).

    Raises
    ------
    ScenarioError
        Unknown name (the message lists the known ones, grouped).
    """
    known = {k: v for group in SCENARIO_GROUPS.values() for k, v in group.items()}
    if name not in known:
        raise ScenarioError(f"unknown scenario '{name}'; known: {scenario_names()}")
    return known[name]
