"""What-if studies: parameter sweeps of the two-FMU bench, serially or on Dask.

A study is a TOML file (or a :class:`StudySpec`): axes to sweep, a design (:mod:`dobguard.studies.design`:
a grid, a random or space-filling sample, Saltelli's design for Sobol' indices or Morris screening) and
which outputs to keep.  Each point is one co-simulation of the two FMUs; its thresholds are mu +- k
sigma from a short calibration of the same configuration on the fast path
(:mod:`dobguard.detection.fastpath`).  The whole study is checked before anything runs: every axis
value against what the axis accepts (:data:`AXIS_TABLE`), every point against what the FMUs accept.

How it runs: the points that share a configuration (plant, nominal model, seed, host step) share its
calibrations -- the idle statistics, the paper rule's k at a budget, its predicted false-alarm rate,
detector 1's budget calibration -- and each is computed once in the whole study, as its own Dask task
where the study runs on Dask, before the points that need it; the points then run in batches on
worker *processes* (pythonfmu FMUs share the interpreter lock and module cache), each keeping its
FMUs loaded and resetting them between runs, its BLAS on one thread while they run.  A study small enough that Dask's start would cost more
than it saves runs in this process (:func:`choose_serial`).  Results are appended row by row to a
tidy CSV (every row names the study it belongs to: a results file of another study is refused); a
rerun skips the points already there; a point that raises is recorded with its error and the study
goes on.

The axes (``[axes]``; a list of values, ``{start, stop, num}`` for a linear range, or for sampled
designs ``{min, max}``) are those of :data:`AXIS_TABLE` (``dobguard.studies.design.table_markdown``
prints them; docs/bench.md carries the table).  The ``*_mismatch`` axes change the estimator's nominal
model on the machine it is calibrated on (the calibration absorbs what it can); the ``drift_*`` axes and
``damping_rate`` change the machine after the calibration, as a warming axis or a worn one does: what
the false-alarm budget meets in service.
"""

from __future__ import annotations

import csv
import json
import math
import os
import time
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping

import numpy as np

from .design import (MODES, SAMPLED, Axis, StudyError, above, axis_values, check_name, described, design, digest,
                     is_factor, point_id, within)

#: The bench's sample time h [s]: a point's duration and host step are whole multiples of it.
SAMPLE_TIME = 0.000125


def _impact_names() -> tuple[str, ...]:
    from ballscrew_axis.presets import IMPACTS

    return ("none", *IMPACTS)


def _seed_check(v: int) -> str | None:
    return None if 0 <= v <= 2**31 - 1 else "is not in [0, 2147483647]"


def _step_check(v: float) -> str | None:
    from ..bench.scenarios import ScenarioError, samples_per_step

    try:
        samples_per_step(v)
    except ScenarioError:
        return f"is not a positive whole multiple of the sample time {SAMPLE_TIME} s"
    return None


described(_seed_check, "0 to 2147483647")
described(_step_check, "n x 0.000125, n >= 1")


#: Every axis a bench study may sweep: name, type, default (None: not set unless swept), unit, what it
#: is, and the values it accepts.
AXIS_TABLE: tuple[Axis, ...] = (
    Axis("axis", str, "x", "", "the plant's and the estimator's axis preset", choices=("x", "z")),
    Axis("feed_rate", float, 50.0 / 60.0, "m/s", "commanded feed rate, at most 50 m/min",
         check=within(0.0, 50.0 / 60.0, " m/s (at most 50 m/min)"), report_unit="m/min", report_scale=60.0),
    Axis("impact", str, "none", "", "what hits the axis: a plant impact preset, or `none` (idle)",
         choices=_impact_names),
    Axis("drill_diameter", float, None, "m", "a side-on HSS drill of this diameter hits axis x at 0.3 m "
         "(as `drill_7mm_x`)", check=within(0.0, 1.0), report_unit="mm", report_scale=1e3),
    Axis("peak_force", float, None, "N", "a 3 ms half-sine pulse of this peak at 0.4 s instead",
         check=above(0.0)),
    Axis("k", float, 5.0, "sigma", "threshold factor: mu +- k sigma (a `budget` sets it instead)",
         check=above(0.0)),
    Axis("consecutive", int, 3, "samples", "successive samples beyond a threshold that declare a collision",
         check=above(1, inclusive=True)),
    Axis("cutoff", float, 1500.0, "rad/s", "the estimator's cutoff g, at most 1/h = 8000 rad/s",
         check=within(0.0, 1.0 / SAMPLE_TIME)),
    Axis("mass_mismatch", float, 0.0, "", "relative error of the nominal Man (0.15: 15 % too high)",
         check=above(-1.0), report_unit="relative error"),
    Axis("damping_mismatch", float, 0.0, "", "relative error of the nominal Dan", check=above(-1.0, True),
         report_unit="relative error"),
    Axis("coulomb_mismatch", float, 0.0, "", "relative error of the nominal Can", check=above(-1.0, True),
         report_unit="relative error"),
    Axis("noise_level", float, 1.0, "", "factor on the plant's random force", check=above(0.0, True),
         report_unit="x nominal"),
    Axis("stop_reaction", bool, False, "", "the alarm wired to the plant's stop", report_unit="0/1"),
    Axis("seed", int, 1, "", "the plant's noise seed (its calibration runs on it too)", check=_seed_check),
    Axis("detector", str, "paper", "", "`paper`: mu +- k sigma, consecutive samples; `glr`: detector 1",
         choices=("paper", "glr")),
    Axis("budget", float, 0.0, "per h", "false alarms per hour of idle feeding: sets the thresholds "
         "instead of k, from a budget calibration of the configuration (0: k; `glr` needs one > 0, "
         "0.001 where the axis is left out)", check=above(0.0, True)),
    Axis("cutting_level", float, 0.0, "N", "mean cutting load from 0.25 s on (tooth amplitude half of it), "
         "with the NC's cutting signal", check=above(0.0, True)),
    Axis("estimator_step", float, SAMPLE_TIME, "s", "the host's communication step of the estimator, a "
         "whole multiple of 0.125 ms (its calibration runs stepped the same way)", check=_step_check,
         report_unit="ms", report_scale=1e3),
    Axis("adapt", bool, False, "", "the estimator's adaptation (`adapt = 1`, its calibrations too)",
         report_unit="0/1"),
    Axis("drift_damping", float, 0.0, "", "relative change of the plant's viscous friction *after* the "
         "calibrations (0.3: 30 % more than on the machine they were made on)", check=above(-1.0, True),
         report_unit="relative change"),
    Axis("drift_coulomb", float, 0.0, "", "the same for the Coulomb friction", check=above(-1.0, True),
         report_unit="relative change"),
    Axis("drift_mass", float, 0.0, "", "the same for the moving mass (stage and screw)", check=above(-1.0),
         report_unit="relative change"),
    Axis("drift_noise", float, 0.0, "", "the same for the random force's std", check=above(-1.0, True),
         report_unit="relative change"),
    Axis("damping_rate", float, 0.0, "N/(m/s)/s", "the plant's viscous friction ramping during the run"),
)
TABLE: dict[str, Axis] = {a.name: a for a in AXIS_TABLE}
AXES: dict[str, type] = {a.name: a.type for a in AXIS_TABLE}
DEFAULTS: dict[str, Any] = {a.name: a.default for a in AXIS_TABLE if a.default is not None}
#: Budget of detector 1 when a study gives none [alarms per hour].
GLR_DEFAULT_BUDGET = 1e-3
OUTPUTS = ("detected", "latency", "false_alarm", "detections", "peak_estimated", "peak_true", "travel_after_contact",
           "idle_mean", "idle_std", "threshold", "threshold_lower", "false_alarms_per_hour", "wall_time")
#: The design's record of a run (Saltelli and Morris designs).
DESIGN_COLUMNS = ("design_index", "design_block")
#: Which axis sets an FMU parameter (named in a refusal): estimator and plant parameters.
PARAMETER_AXIS = {"cutoff": "cutoff", "consecutive": "consecutive", "mass_total": "mass_mismatch",
                  "damping": "damping_mismatch", "coulomb": "coulomb_mismatch", "feed_rate": "feed_rate",
                  "tool_diameter": "drill_diameter", "impact_peak": "peak_force", "noise_force_std": "noise_level",
                  "seed": "seed", "cutting_mean": "cutting_level", "threshold": "k", "threshold_lower": "k"}


@dataclass
class StudySpec:
    """A parameter sweep: axes with their values, a design, the outputs kept.

    Attributes
    ----------
    name : str
        A plain file name: the results go to ``dist/studies/NAME.csv`` by default.
    axes : dict
        Axis name -> a list of values, ``{start, stop, num}`` or (sampled designs) ``{min, max}``.
    mode : str
        One of :data:`dobguard.studies.design.MODES`.
    samples : int
        Sampled designs: points (random, lhs, sobol), base rows (saltelli), trajectories (morris).
    sample_seed : int
        The design's seed (``[study] seed``).
    duration : float
        [s] of each bench run, a whole multiple of 0.125 ms.
    outputs : tuple of str
        The outputs kept (:data:`OUTPUTS`).
    fmu_dir, build : str, optional
        Where the FMUs are, which build (default: ``dist/``, the default build).
    source : str, optional
        The file the spec was read from (named in its errors).
    """

    name: str
    axes: dict[str, Any]
    mode: str = "grid"
    samples: int = 0
    sample_seed: int = 0
    duration: float = 0.55
    outputs: tuple[str, ...] = OUTPUTS
    fmu_dir: str | None = None
    build: str | None = None
    source: str | None = None

    @classmethod
    def from_toml(cls, path: str | Path) -> "StudySpec":
        """Read and validate a study file.

        Raises
        ------
        StudyError
            Naming the file and the offending key, axis or value.
        """
        path = Path(path)
        try:
            data = tomllib.loads(path.read_text())
        except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
            raise StudyError(f"{path}: {exc}") from None
        unknown = set(data) - {"study", "axes"}
        if unknown:
            raise StudyError(f"{path}: unknown section(s) {', '.join(sorted(unknown))}; expected [study] and [axes]")
        study = dict(data.get("study", {}))
        kind = study.pop("kind", "bench")
        if kind != "bench":
            raise StudyError(f"{path}: [study] kind {kind!r} is not 'bench' (the default) or 'machine'")
        allowed = {"name", "mode", "samples", "seed", "duration", "outputs", "fmu_dir", "build"}
        bad = set(study) - allowed
        if bad:
            raise StudyError(f"{path}: unknown [study] key(s) {', '.join(sorted(bad))}; known: kind, "
                             f"{', '.join(sorted(allowed))}")

        def number(key, default, integer=False):
            value = study.get(key, default)
            ok = isinstance(value, int) if integer else isinstance(value, (int, float))
            if isinstance(value, bool) or not ok:
                what = "an integer" if integer else "a number"
                raise StudyError(f"{path}: [study] {key} must be {what}, got {value!r}")
            return value

        outputs = study.get("outputs", OUTPUTS)
        if not isinstance(outputs, list | tuple) or not all(isinstance(o, str) for o in outputs):
            raise StudyError(f"{path}: [study] outputs must be a list of output names, got {outputs!r}")
        spec = cls(name=study.get("name", path.stem), axes=dict(data.get("axes", {})),
                   mode=study.get("mode", "grid"), samples=number("samples", 0, True),
                   sample_seed=number("seed", 0, True), duration=float(number("duration", 0.55)),
                   outputs=tuple(outputs), fmu_dir=study.get("fmu_dir"), build=study.get("build"),
                   source=str(path))
        spec.validate()
        return spec

    # ------------------------------------------------------------------ checks
    def validate(self) -> None:
        """Check names, types, ranges and combinations; raise :class:`StudyError` (naming the file)."""
        try:
            self._checked()
        except StudyError as exc:
            raise StudyError(f"{self.source}: {exc}" if self.source else str(exc)) from None

    def _checked(self) -> dict[str, list | dict]:
        """The axes checked, as :func:`dobguard.studies.design.axis_values` gives them."""
        from ..bench.scenarios import ScenarioError, samples_per_step

        check_name(self.name)
        if self.mode not in MODES:
            raise StudyError(f"[study] mode must be one of {', '.join(map(repr, MODES))}, got {self.mode!r}")
        if self.mode in SAMPLED and self.samples < 1:
            raise StudyError(f"a {self.mode} study needs [study] samples >= 1")
        if not isinstance(self.duration, (int, float)) or not self.duration > 0:
            raise StudyError(f"[study] duration must be > 0, got {self.duration!r}")
        try:
            samples_per_step(self.duration, name="[study] duration")
        except ScenarioError as exc:
            raise StudyError(f"{exc}: a run is a whole number of samples") from None
        bad_out = [o for o in self.outputs if o not in OUTPUTS]
        if bad_out:
            raise StudyError(f"unknown output(s) {', '.join(bad_out)}; known: {', '.join(OUTPUTS)}")
        checked = {}
        for name, values in self.axes.items():
            if name not in TABLE:
                raise StudyError(f"unknown axis '{name}'; known: {', '.join(TABLE)}")
            checked[name] = axis_values(name, values, TABLE[name], self.mode)
        if "drill_diameter" in checked and "peak_force" in checked:
            raise StudyError("sweep either drill_diameter or peak_force, not both")
        if ("drill_diameter" in checked or "peak_force" in checked) and "impact" in checked:
            raise StudyError("impact is set by drill_diameter/peak_force: do not sweep both")
        axes = _levels(checked.get("axis", [DEFAULTS["axis"]]))
        if "drill_diameter" in checked and axes != ["x"]:
            raise StudyError(f"axis 'drill_diameter': the drill hits axis x; the study's axis is {axes!r}")
        for impact in _levels(checked.get("impact", [])):
            side = impact.rsplit("_", 1)[-1]
            if impact != "none" and any(a != side for a in axes):
                raise StudyError(f"axis 'impact': {impact!r} is a preset of axis {side}; the study's axis is "
                                 f"{axes!r}")
        detectors = _levels(checked.get("detector", [DEFAULTS["detector"]]))
        if "glr" in detectors and "budget" in checked:
            zero = [b for b in _levels(checked["budget"]) if b <= 0.0]
            if zero or (isinstance(checked["budget"], dict) and checked["budget"]["min"] <= 0.0):
                raise StudyError(f"axis 'budget': {(zero or [checked['budget']['min']])[0]!r} with detector 'glr': "
                                 f"detector 1 needs a budget > 0 [false alarms per hour] (leave the axis out for "
                                 f"{GLR_DEFAULT_BUDGET})")
        if self.mode in SAMPLED and not any(is_factor(v) for v in checked.values()):
            raise StudyError(f"a {self.mode} study needs at least one axis with more than one value")
        return checked

    def data(self) -> dict[str, Any]:
        """What the study's results depend on (its digest's content): name, design, duration, the axes
        checked (in the file's order: it sets the design), the outputs."""
        checked = self._checked()
        sampled = self.mode in SAMPLED
        return {"kind": "bench", "name": self.name, "mode": self.mode, "samples": self.samples if sampled else 0,
                "seed": self.sample_seed if sampled else 0, "duration": float(self.duration),
                "axes": [[n, v] for n, v in checked.items()], "outputs": list(self.outputs)}

    def digest(self) -> str:
        """16 hex digits naming this study's content: a results file records it."""
        return digest(self.data())

    @property
    def tag(self) -> str:
        """``NAME:DIGEST``, the ``study`` column of every row."""
        return f"{self.name}:{self.digest()}"

    def factors(self) -> list[str]:
        """The axes the design varies (more than one value), in the file's order."""
        return [n for n, v in self._checked().items() if is_factor(v)]

    def points(self) -> list[dict[str, Any]]:
        """All points of the study (each a full set of axis values, its design record, an ``id``)."""
        self.validate()
        checked = self._checked()
        out = []
        for values, record in design(checked, TABLE, self.mode, self.samples, self.sample_seed):
            full = {**DEFAULTS, **values, **record}
            full["id"] = point_id(full, self.duration)
            out.append(full)
        return out


def _levels(values: list | dict) -> list:
    return values if isinstance(values, list) else []


# ------------------------------------------------------------------ one point
_WORKER_BENCH: dict[str, Any] = {}


def _bench(fmu_dir: str | None, build: str | None = None):
    """The worker's bench: FMUs of ``build`` in ``fmu_dir`` loaded once per process and reused."""
    from ..fmi.builds import default_build, fmu_paths
    from ..fmi.builds import DIST
    from ..bench.master import Bench

    folder = Path(fmu_dir) if fmu_dir else DIST
    key = f"{folder}|{build}"
    if key not in _WORKER_BENCH:
        built = build or default_build(folder)
        _WORKER_BENCH[key] = Bench(*fmu_paths(built, folder), build=built)
    return _WORKER_BENCH[key]


def configuration(point: Mapping[str, Any]) -> tuple[dict, dict]:
    """Plant and estimator start values of a point (before the thresholds)."""
    from ballscrew_axis.presets import AXES as PLANT_AXES, IMPACTS
    from collision_estimator.variables import PRESETS

    axis = point["axis"]
    plant = dict(PLANT_AXES[axis])
    plant.update(feed_rate=point["feed_rate"], seed=point["seed"], stop_enabled=point["stop_reaction"])
    if "drill_diameter" in point:
        plant.update(IMPACTS["drill_7mm_x"], tool_diameter=point["drill_diameter"])
    elif "peak_force" in point:
        plant.update(impact_type=1, impact_duration=0.003, impact_peak=point["peak_force"] * (
            1 if axis == "x" else -1), impact_onset=0.4)
    elif point["impact"] != "none":
        plant.update(IMPACTS[point["impact"]])
    from ballscrew_axis.variables import DEFAULTS as PLANT_DEFAULTS
    plant["noise_force_std"] = point["noise_level"] * plant.get("noise_force_std", PLANT_DEFAULTS["noise_force_std"])
    if point["cutting_level"]:
        plant.update(cutting_mean=point["cutting_level"], cutting_amplitude=0.5 * point["cutting_level"],
                     cutting_start=0.25, cutting_end=1e9)
    nominal = PRESETS[axis]
    est = {"cutoff": point["cutoff"], "consecutive": point["consecutive"],
           "mass_total": nominal["mass_total"] * (1 + point["mass_mismatch"]),
           "damping": nominal["damping"] * (1 + point["damping_mismatch"]),
           "coulomb": nominal["coulomb"] * (1 + point["coulomb_mismatch"])}
    if point.get("adapt"):
        est["adapt"] = 1
    return plant, est


def drifted_plant(point: Mapping[str, Any], plant: Mapping[str, Any]) -> dict[str, Any]:
    """The point's plant as it is after its calibrations: the ``drift_*`` changes and the damping ramp."""
    from ballscrew_axis.variables import DEFAULTS as PLANT_DEFAULTS

    out = dict(plant)
    base = {**PLANT_DEFAULTS, **plant}
    for axis, names in (("drift_damping", ("damping",)), ("drift_coulomb", ("coulomb",)),
                        ("drift_mass", ("mass_stage", "screw_inertia")), ("drift_noise", ("noise_force_std",))):
        change = float(point.get(axis, 0.0))
        if change:
            for name in names:
                out[name] = float(base[name]) * (1.0 + change)
    if point.get("damping_rate", 0.0):
        out["damping_rate"] = float(point["damping_rate"])
    return out

def impact_label(point: Mapping[str, Any]) -> str:
    """What hits the axis at a point: ``drill`` or ``half_sine`` where ``drill_diameter`` or ``peak_force``
    sets it, else the ``impact`` preset (``none``: idle)."""
    if "drill_diameter" in point:
        return "drill"
    if "peak_force" in point:
        return "half_sine"
    return str(point["impact"])


def _idle_plant(plant: Mapping[str, Any], cruise: bool = False) -> dict[str, Any]:
    """The point's plant without impact, cutting and stop wiring; ``cruise``: a 1000 m stroke the
    same way (hours of constant feed on the fast path)."""
    idle = {k: v for k, v in plant.items()
            if not k.startswith(("impact", "tool", "contact", "second", "obstacle", "cutting"))}
    idle.pop("stop_enabled", None)
    if cruise:
        idle.update(end_position=idle.get("start_position", 0.0) + (
            1000.0 if plant.get("end_position", 0.5) >= plant.get("start_position", 0.0) else -1000.0))
    return idle


def _host_every(point) -> int:
    """Samples per host step of the point's ``estimator_step`` (ValueError if not a whole multiple)."""
    from ..bench.scenarios import samples_per_step

    return samples_per_step(point.get("estimator_step", SAMPLE_TIME))


def calibration_key(point: Mapping[str, Any]) -> str:
    """What a point's calibrations depend on: its idle plant, its estimator's nominal model and settings,
    its host step.  Points with one key share every calibration."""
    plant, est = configuration(point)
    return json.dumps([_idle_plant(plant), est, _host_every(point)], sort_keys=True, default=float)


def _budget(point: Mapping[str, Any]) -> float:
    """The point's budget [per hour]: its own, or detector 1's default where it has none."""
    budget = float(point["budget"])
    if point["detector"] == "glr" and budget <= 0.0:
        return GLR_DEFAULT_BUDGET
    return budget


#: What this process prepared (a worker's count, read by the tests through Dask).
STATS = {"prepared": 0}


def prepare(points: list[Mapping[str, Any]]) -> dict[str, Any]:
    """The calibrations of a set of points that share one :func:`calibration_key`, each computed once:
    the idle statistics (mu, sigma, autocorrelation; 2 s on the fast path), the paper rule's k per
    budget (the orthant prediction's root), the predicted false alarms per hour per (k, consecutive),
    detector 1's budget calibration per budget.  What :func:`evaluate_point` reads instead of computing."""
    from ..detection.budget import calibrate_budget, paper_k
    from ..detection.calibration import false_alarms_per_hour

    STATS["prepared"] += 1
    first = points[0]
    plant, est = configuration(first)
    every = _host_every(first)
    idle = _idle_plant(plant, cruise=True)
    from ..detection.fastpath import FastIdle

    st = FastIdle(plant=idle, estimator=est, axis=first["axis"], seed=int(first["seed"]),
                  host_every=every).run(2.0 / 3600.0, chunk=1 << 14)
    mu, sigma, rho = st.mean, st.std, st.autocorrelation()
    n = int(first["consecutive"])
    out: dict[str, Any] = {"mu": mu, "sigma": sigma, "rho": rho, "k": {}, "rate": {}, "glr": {}}
    for p in points:
        budget = float(p["budget"])
        k = float(p["k"])
        if budget > 0:
            if budget not in out["k"]:
                out["k"][budget] = paper_k(rho, n, budget)
            k = out["k"][budget]
        if p["detector"] == "glr":
            b = _budget(p)
            if b not in out["glr"]:
                bc = calibrate_budget(p["axis"], b, fit_hours=0.1, check_hours=0.01, whiten_minutes=1.0,
                                      seed=int(p["seed"]), plant=idle, estimator=est, check_levels=(4.75,),
                                      host_step=every * SAMPLE_TIME if every > 1 else None)
                out["glr"][b] = {kk: v for kk, v in bc.parameters().items() if kk not in est}
        elif k not in out["rate"]:
            out["rate"][k] = false_alarms_per_hour(k, k, rho, n, SAMPLE_TIME)
    return out


def evaluate_point(point: Mapping[str, Any], duration: float, fmu_dir: str | None = None,
                   build: str | None = None, prepared: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """Run one point; never raises: an exception becomes the row's ``error``.

    ``prepared``: the calibrations of its configuration (:func:`prepare`; made here where not given)."""
    t0 = time.perf_counter()
    row: dict[str, Any] = dict(point)
    row["impact"] = impact_label(point)
    try:
        row.update(_evaluate(point, duration, fmu_dir, build, prepared if prepared is not None else prepare([point])))
        row["error"] = ""
    except Exception as exc:  # recorded, the study goes on
        row["error"] = f"{type(exc).__name__}: {exc}"
    row["wall_time"] = time.perf_counter() - t0
    return row


def evaluate_batch(prepared: Mapping[str, Any] | Exception, points: list[Mapping[str, Any]], duration: float,
                   fmu_dir: str | None, build: str | None) -> list[dict[str, Any]]:
    """The rows of points that share one configuration (a study's task on a worker), with BLAS on one
    thread: the runs' arrays are small, and idle BLAS threads spinning beside them cost a quarter of a
    run's time (the preparations' orthant integrals, whose inner products are long, keep them)."""
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1):
        return [evaluate_point(p, duration, fmu_dir, build, prepared) for p in points]


def _evaluate(point, duration, fmu_dir, build, prepared):
    from ..bench.scenarios import Scenario

    if isinstance(prepared, Exception):
        raise prepared
    plant, est = configuration(point)
    mu, sigma = prepared["mu"], prepared["sigma"]
    budget = float(point["budget"])
    k = prepared["k"][budget] if budget > 0 else float(point["k"])
    est.update(threshold=mu + k * sigma, threshold_lower=mu - k * sigma)
    glr = point["detector"] == "glr"
    if glr:
        budget = budget or GLR_DEFAULT_BUDGET
        est.update(prepared["glr"][budget])
    if "contact_position" in plant and plant.get("impact_type") in (6, 7):
        # Run until 0.1 s after the stage reaches the contact (slower feeds take longer).
        v, a = point["feed_rate"], 5.0
        t_contact = 0.01 + v / a + (abs(plant["contact_position"]) - v * v / (2 * a)) / v
        duration = max(duration, round((t_contact + 0.1) / SAMPLE_TIME) * SAMPLE_TIME)
    every = _host_every(point)
    plant = drifted_plant(point, plant)  # the machine changed since the calibrations above
    sc = Scenario(name=point["id"], axis=point["axis"], duration=duration, seed=point["seed"],
                  stop_reaction=point["stop_reaction"], plant=plant, estimator=est,
                  estimator_step=every * SAMPLE_TIME if every > 1 else None)
    r = _bench(fmu_dir, build).run(sc, columns=_SCORED)
    out = {"idle_mean": mu, "idle_std": sigma,
           "threshold": est["glr_threshold"] if glr else est["threshold"],
           "threshold_lower": -est["glr_threshold"] if glr else est["threshold_lower"],
           "false_alarms_per_hour": budget if glr else prepared["rate"][k]}
    contact = np.flatnonzero(r["plant.contact"])
    alarm = np.flatnonzero(r["estimator.collision"])
    t_alarm = float(r["estimator.detection_time"][alarm[0]]) if alarm.size else math.inf
    if contact.size:
        k0 = int(contact[0])
        t_c = float(r["time"][k0])
        f = r["estimator.force_collision"]
        hit = alarm.size and t_alarm >= t_c
        out.update(detected=bool(hit), false_alarm=bool(alarm.size and not hit),
                   latency=t_alarm - t_c if hit else math.nan,
                   peak_estimated=float(np.max(np.abs(f[k0:k0 + 240]))),
                   peak_true=float(np.max(np.abs(r["plant.force_collision_true"]))),
                   travel_after_contact=float(np.max(np.abs(r["plant.position_true"][k0:] - r["plant.position_true"][k0]))))
    else:  # no contact: idle, or an early false alarm stopped the axis before it
        out.update(detected=False, false_alarm=bool(alarm.size), latency=math.nan, peak_estimated=math.nan,
                   peak_true=0.0, travel_after_contact=math.nan)
    from ..detection.calibration import count_detections
    if glr:
        from ..detection.budget import UpcrossingCounter, directional

        counter = UpcrossingCounter([est["glr_threshold"]])
        counter.add(directional(r["estimator.glr_statistic"][41:], r["estimator.velocity"][41:],
                                est["velocity_deadband"]))
        out["detections"] = counter.counts[0]
    else:
        out["detections"] = count_detections(r["estimator.force_collision"][40:], est["threshold"],
                                             est["threshold_lower"], point["consecutive"])
    return out


#: The bench columns a point is scored from.
_SCORED = ("plant.contact", "plant.force_collision_true", "plant.position_true", "estimator.collision",
           "estimator.detection_time", "estimator.force_collision", "estimator.glr_statistic", "estimator.velocity")


# ------------------------------------------------------------------ cost and the plan
#: Seconds of one process's work, measured on the 2-core reference machine (docs/benchmarks.md): a
#: configuration's idle calibration, one orthant prediction per consecutive sample (x (n + 1)), the
#: paper rule's k at a budget (13 predictions), detector 1's budget calibration, a bench second.
COST = {"calibration": 0.03, "prediction": 0.02, "paper_k": 13 * 0.02, "glr": 1.0, "bench_second": 0.007}
#: Serial work [s] above which a study runs on Dask's embedded cluster by default (its start and the
#: workers' first imports and FMU loads cost about 4 s; two workers then halve the rest).
DASK_ABOVE_SECONDS = 15.0
#: A batch of points (one Dask task) holds about this much bench work [s].
BATCH_SECONDS = 0.5


def estimate_seconds(points: list[Mapping[str, Any]], duration: float) -> float:
    """The study's serial work [s], estimated from what its points share (:data:`COST`)."""
    groups: dict[str, list] = {}
    for p in points:
        groups.setdefault(calibration_key(p), []).append(p)
    total = 0.0
    for ps in groups.values():
        n = int(ps[0]["consecutive"]) + 1
        total += COST["calibration"]
        total += len({float(p["budget"]) for p in ps if float(p["budget"]) > 0}) * COST["paper_k"] * n
        total += len({_budget(p) for p in ps if p["detector"] == "glr"}) * COST["glr"]
        total += len({float(p["k"]) for p in ps if p["detector"] != "glr" and not float(p["budget"]) > 0}) \
            * COST["prediction"] * n
    return total + len(points) * COST["bench_second"] * max(duration, 0.55)


def choose_serial(points: list[Mapping[str, Any]], duration: float) -> tuple[bool, float]:
    """(run in this process?, estimated serial seconds): Dask where the work exceeds
    :data:`DASK_ABOVE_SECONDS` and the machine has more than one core."""
    seconds = estimate_seconds(points, duration)
    return (seconds <= DASK_ABOVE_SECONDS or (os.cpu_count() or 1) < 2), seconds


def plan_points(points: list[Mapping[str, Any]], duration: float, fmu_dir: str | None, build: str | None,
                batch_points: int | None = None):
    """The study's plan (:class:`dobguard.studies.execution.Plan`): one preparation per configuration,
    its points in batches of about :data:`BATCH_SECONDS` of bench work."""
    from .execution import Plan, batches

    groups: dict[str, list] = {}
    for p in points:
        groups.setdefault(calibration_key(p), []).append(p)
    size = batch_points or max(1, int(BATCH_SECONDS / (COST["bench_second"] * max(duration, 0.55))))
    plan = Plan(prepare=_prepare_safely, run=evaluate_batch)
    for i, ps in enumerate(groups.values()):
        plan.preparations.append((ps,))
        plan.tasks += [(i, (batch, duration, fmu_dir, build)) for batch in batches(ps, size)]
    return plan


def _prepare_safely(points):
    """:func:`prepare`, its exception returned (each of its points then records it as its error)."""
    try:
        return prepare(points)
    except Exception as exc:  # noqa: BLE001 - the points' rows say it; the study goes on
        return exc


def _custom_batch(_prepared, evaluate, points, duration):
    rows = []
    for p in points:
        t0 = time.perf_counter()
        row = dict(p)
        try:
            row.update(evaluate(p))
            row["error"] = ""
        except Exception as exc:  # noqa: BLE001
            row["error"] = f"{type(exc).__name__}: {exc}"
        row["wall_time"] = time.perf_counter() - t0
        rows.append(row)
    return rows


def _no_preparation(*_):
    return None


# ------------------------------------------------------------------ running
def _columns(spec: StudySpec) -> list[str]:
    """The study, every axis value of a point (swept or default), the design record, the kept outputs,
    the error."""
    extra = [a for a in spec.axes if a not in DEFAULTS]
    design_cols = list(DESIGN_COLUMNS) if spec.mode in ("saltelli", "morris") else []
    return ["id", "study"] + list(DEFAULTS) + extra + design_cols + list(spec.outputs) + ["error"]


def finished_ids(results: Path) -> set[str]:
    """Point ids already in a results file (for resume)."""
    results = Path(results)
    if not results.exists():
        return set()
    with open(results, newline="") as fh:
        return {row["id"] for row in csv.DictReader(fh) if row.get("id")}


def check_results_file(results: str | Path, tag: str, columns: list[str]) -> int:
    """How many rows a results file already holds of the study ``tag`` (``NAME:DIGEST``); 0 where there
    is no file yet.

    Raises
    ------
    StudyError
        The file holds another study's rows, or rows written without a study's record, or other columns:
        naming the file and both studies (a resume would mix two studies' points in one file).
    """
    results = Path(results)
    if not results.exists() or results.stat().st_size == 0:
        return 0
    try:
        with open(results, newline="") as fh:
            reader = csv.DictReader(fh)
            header = reader.fieldnames or []
            tags: dict[str, int] = {}
            for row in reader:
                tags[row.get("study") or ""] = tags.get(row.get("study") or "", 0) + 1
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise StudyError(f"{results}: cannot be read as a study's results ({exc}): give another --out") from None
    name = tag.split(":")[0]
    if "study" not in header:
        raise StudyError(f"{results} holds rows that name no study (written by another program or an older "
                         f"dobguard): study {name!r} ({tag}) will not add to it; give another --out, or remove it")
    others = {t: n for t, n in tags.items() if t != tag}
    if others:
        t, n = max(others.items(), key=lambda kv: kv[1])
        theirs = f"study {t.split(':')[0]!r} ({t}, {n} row{'s' if n != 1 else ''})" if t else f"{n} rows of no study"
        hint = ("the same name with other axes or settings: the spec changed since" if t.split(":")[0] == name
                else "another study")
        raise StudyError(f"{results} holds the results of {theirs}, {hint}; this is study {name!r} ({tag}): "
                         f"give another --out, or remove the file to start over")
    if header != columns:
        raise StudyError(f"{results}: its columns are not this study's ({', '.join(sorted(set(header) ^ set(columns)))}"
                         f" differ): give another --out, or remove it")
    return tags.get(tag, 0)


def spec_record_path(results: str | Path) -> Path:
    """Where the study's record lies beside its results: ``NAME.study.json`` for ``NAME.csv``."""
    results = Path(results)
    return results.with_name(results.stem + ".study.json")


def write_spec_record(results: Path, data: Mapping[str, Any], tag: str) -> Path:
    """The study's content beside its results (what the report reads to know its design)."""
    path = spec_record_path(results)
    part = path.with_name(f".{path.name}.part")
    part.write_text(json.dumps({"study": tag, **data}, indent=1) + "\n")
    part.replace(path)
    return path


def read_spec_record(results: str | Path) -> dict[str, Any] | None:
    """The record :func:`write_spec_record` left beside ``results``, or None."""
    path = spec_record_path(results)
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def run_study(spec: StudySpec, results: str | Path, scheduler: str | None = None, workers: int | None = None,
              serial: bool | None = None, limit: int | None = None, progress: bool = True,
              evaluate: Callable[[Mapping[str, Any]], Mapping[str, Any]] | None = None) -> Path:
    """Run (or resume) a study; rows are appended to ``results`` as points finish.

    Parameters
    ----------
    spec : StudySpec
        The study (validated, and every point checked against the FMUs, before anything runs).
    results : path
        Tidy CSV, one row per point; points already in it are skipped (a file of another study is
        refused).  ``NAME.study.json`` beside it records the study.
    scheduler : str, optional
        Address of an existing Dask scheduler (runs there); default: an embedded
        ``distributed.LocalCluster`` of worker processes sized to the machine, where the study is large
        enough (see ``serial``).
    workers : int, optional
        Worker processes of the embedded cluster (default: the cores); giving it runs on Dask.
    serial : bool, optional
        True: in this process, no Dask (the same rows); False: on Dask; None (default): serial where
        :func:`choose_serial` says Dask's start would cost more than it saves, unless ``scheduler`` or
        ``workers`` is given.
    limit : int, optional
        Run at most this many new points (then stop: a later call resumes).
    progress : bool
        tqdm progress bar (points done, rate, time left).
    evaluate : callable, optional
        ``evaluate(point) -> outputs`` instead of the bench (a known function through the same design,
        results file and report: the tests' Ishigami function); run in this process.

    Raises
    ------
    StudyError
        A bad spec or point, another study's results file, or another study writing the same results
        file (its ``.lock``).
    """
    from ..fmi.builds import BUILDS, DIST
    from ..build import ensure_built

    spec.validate()
    results = Path(results)
    fmu_dir = spec.fmu_dir
    build = spec.build
    if evaluate is None:
        check_points(spec)
        if build is not None and build not in BUILDS:
            raise StudyError(f"build {build!r} is not one of {', '.join(BUILDS)}")
        if fmu_dir is not None and not Path(fmu_dir).is_dir():
            raise StudyError(f"fmu_dir {str(fmu_dir)!r} is not a folder: every point would fail")
    check_results_file(results, spec.tag, _columns(spec))
    if evaluate is None and fmu_dir is None:
        ensure_built(DIST, build)
        fmu_dir = str(DIST)
    results.parent.mkdir(parents=True, exist_ok=True)
    with _results_lock(results):  # two studies writing one file would interleave their rows
        check_results_file(results, spec.tag, _columns(spec))  # and now that no other writes it
        return _run_locked(spec, results, scheduler, workers, serial, limit, progress, fmu_dir, build, evaluate)


def check_points(spec: "StudySpec") -> None:
    """Every point's plant and estimator start values, against what the FMUs accept, before any run:
    a value outside a variable's declared range, or one the cores refuse (a feed above 50 m/min, a
    cutoff too high for the sample time), is a StudyError naming the axis that set it and the point,
    instead of a study whose points all fail.

    Raises
    ------
    StudyError
        The first point that cannot run, and why.
    """
    from ballscrew_axis.core import validate as validate_plant
    from ballscrew_axis.variables import VARIABLES as PLANT
    from collision_estimator.core import EstimatorParameters
    from collision_estimator.variables import VARIABLES as ESTIMATOR

    tables = {"plant": {v.name: v for v in PLANT}, "estimator": {v.name: v for v in ESTIMATOR}}
    seen = set()
    prefix = f"{spec.source}: " if spec.source else ""
    for point in spec.points():
        plant, est = configuration(point)
        key = json.dumps([plant, est], sort_keys=True, default=str)
        if key in seen:
            continue
        seen.add(key)
        where = ", ".join(f"{k} = {point[k]!r}" for k in spec.axes)

        def refuse(comp, name, why):
            axis = PARAMETER_AXIS.get(name)
            by = f" (set by axis '{axis}')" if axis and axis in spec.axes else ""
            raise StudyError(f"{prefix}the point with {where}: {comp} parameter '{name}'{by} {why}: no point of "
                             f"it could run")

        for comp, values in (("plant", plant), ("estimator", est)):
            for name, value in values.items():
                var = tables[comp].get(name)
                if var is None or var.type == "String" or isinstance(value, str):
                    continue
                lo, hi = var.min, var.max
                if (lo is not None and value < lo) or (hi is not None and value > hi) or value != value:
                    refuse(comp, name, f"= {value!r} is outside its declared range [{lo}, {hi}]")
        try:
            validate_plant(plant)
        except ValueError as exc:
            raise StudyError(f"{prefix}the point with {where}: the plant refuses it: {exc}") from None
        try:
            EstimatorParameters.from_values(**est)
        except ValueError as exc:
            raise StudyError(f"{prefix}the point with {where}: the estimator refuses it: {exc}") from None


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


class _results_lock:
    """``RESULTS.lock`` beside the results, holding the writer's pid: a second study refuses (naming
    it) while the first runs; a lock whose process is gone (killed) is taken over."""

    def __init__(self, results: Path) -> None:
        self.path = results.with_name(results.name + ".lock")

    def __enter__(self):
        for _ in range(2):
            try:
                fd = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                try:
                    pid = int(self.path.read_text().split()[0])
                except (OSError, ValueError, IndexError):
                    pid = -1
                if pid > 0 and _pid_alive(pid):
                    raise StudyError(f"{self.path.with_suffix('')} is being written by another study (process "
                                     f"{pid}, lock {self.path}): wait for it, or give another --out") from None
                self.path.unlink(missing_ok=True)  # its writer is gone: a stale lock
                continue
            with os.fdopen(fd, "w") as fh:
                fh.write(f"{os.getpid()}\n")
            return self
        raise StudyError(f"{self.path}: could not take the results lock")

    def __exit__(self, *exc) -> None:
        self.path.unlink(missing_ok=True)



def _run_locked(spec, results, scheduler, workers, serial, limit, progress, fmu_dir, build, evaluate) -> Path:
    from .execution import Plan, batches, run_plan

    points = spec.points()
    done = finished_ids(results)
    todo = [p for p in points if p["id"] not in done]
    if limit is not None:
        todo = todo[:limit]
    columns = _columns(spec)
    tag = spec.tag
    new_file = not results.exists() or results.stat().st_size == 0
    write_spec_record(results, spec.data(), tag)
    if evaluate is not None:
        serial = True
    elif serial is None:
        serial = choose_serial(todo, spec.duration)[0] if scheduler is None and workers is None else False
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=len(points), initial=len(points) - len(todo), unit="point", desc=spec.name)
    with open(results, "a" if not new_file else "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=columns, extrasaction="ignore")
        if new_file:
            writer.writeheader()

        def write(rows):
            for row in rows:
                writer.writerow({c: _cell(tag if c == "study" else row.get(c)) for c in columns})
            fh.flush()
            if bar is not None:
                bar.update(len(rows))

        try:
            if not todo:
                pass
            elif evaluate is not None:
                plan = Plan(prepare=_no_preparation, preparations=[()], run=_custom_batch,
                            tasks=[(0, (evaluate, [p], spec.duration)) for p in todo])
                run_plan(plan, write, serial=True)
            else:
                plan = plan_points(todo, spec.duration, fmu_dir, build)
                run_plan(plan, write, serial, scheduler, workers)
        finally:
            if bar is not None:
                bar.close()
    return results


def map_on_dask(fn, calls: list[tuple], on_result, scheduler: str | None = None, workers: int | None = None) -> None:
    """:func:`dobguard.studies.execution.map_on_dask` (kept here for its callers)."""
    from .execution import map_on_dask as run

    run(fn, calls, on_result, scheduler, workers)


def _cell(v):
    if isinstance(v, bool):
        return int(v)
    if isinstance(v, float):
        return repr(v)
    return "" if v is None else v



def read_results(path: str | Path) -> list[dict[str, Any]]:
    """Rows of a results file with numbers parsed.

    Raises
    ------
    StudyError
        A CSV that is not a study's results (no ``id`` and ``error`` columns), naming what it has.
    """
    rows = []
    text_columns = {"id", "error", "study", "design_block"} | {a.name for a in AXIS_TABLE if a.type is str}
    with open(path, newline="") as fh:
        reader = csv.DictReader(fh)
        columns = reader.fieldnames or []
        if not {"id", "error"} <= set(columns):
            shown = ", ".join(columns[:6]) + (", ..." if len(columns) > 6 else "")
            raise StudyError(f"{path}: not a study's results file (its columns: {shown or 'none'}; a study's "
                             f"has id, the axes, the outputs and error, as dobguard study writes it)")
        for row in reader:
            parsed = {}
            for k, v in row.items():
                if k in text_columns:
                    parsed[k] = v
                else:
                    try:
                        parsed[k] = float(v) if v != "" else math.nan
                    except ValueError:
                        parsed[k] = v
            rows.append(parsed)
    return rows
