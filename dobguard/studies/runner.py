"""What-if studies: parameter sweeps of the two-FMU bench, serially or on Dask.

A study is a TOML file (or a :class:`StudySpec`): axes to sweep, as a grid or a
random sample, and which outputs to keep.  Each point is one co-simulation of
the two FMUs; its thresholds are mu +- k sigma from a short calibration of the
same configuration on the fast path (:mod:`dobguard.detection.fastpath`).  Points run in
worker *processes* (pythonfmu FMUs share the interpreter lock and module
cache), each loading the FMUs once.  Results are appended row by row to a tidy
CSV; a rerun skips the points already there; a point that raises is recorded
with its error and the study goes on.

Axes (``[axes]``; a list of values, ``{start, stop, num}`` for a linear range, or
for random studies ``{min, max}``):

========================  ==========================================================
``axis``                  ``"x"`` or ``"z"`` (plant and estimator presets)
``feed_rate``             [m/s], at most 50 m/min
``impact``                a plant impact preset name, or ``"none"`` (idle)
``drill_diameter``        [m] a side-on HSS drill (tool contact, as ``drill_*mm_x``)
``peak_force``            [N] a 3 ms half-sine pulse instead
``k``                     threshold factor: mu +- k sigma
``consecutive``           successive samples that declare a collision
``cutoff``                [rad/s] estimator cutoff g
``mass_mismatch``         relative error of the nominal Man (0.15: 15 % too high)
``damping_mismatch``      relative error of the nominal Dan
``coulomb_mismatch``      relative error of the nominal Can
``noise_level``           factor on the plant's random force
``stop_reaction``         wire the alarm to the plant's stop
``seed``                  plant noise seed
``detector``              ``"paper"`` (mu +- k sigma, consecutive) or ``"glr"`` (detector 1)
``budget``                false alarms per hour: sets the thresholds instead of k (0: use k;
                          ``"glr"`` always uses a budget, 0.001 unless given), from a short
                          budget calibration of the configuration (fast path, cached)
``cutting_level``         [N] mean cutting load from 0.25 s on (tooth amplitude half of it),
                          with the NC's cutting signal
``estimator_step``        [s] the host's communication step of the estimator, a multiple of
                          0.125 ms (its calibration runs stepped the same way)
``adapt``                 the estimator's adaptation (``adapt = 1``, its calibrations too)
``drift_damping``         relative change of the plant's viscous friction *after* the calibrations
                          (0.3: 30 % more than the machine they were made on)
``drift_coulomb``         the same for the Coulomb friction
``drift_mass``            the same for the moving mass (stage and screw)
``drift_noise``           the same for the random force's std
``damping_rate``          [N/(m/s)/s] the plant's viscous friction ramping during the run
========================  ==========================================================

The ``*_mismatch`` axes change the estimator's nominal model on the machine it is calibrated on (the
calibration absorbs what it can); the ``drift_*`` axes and ``damping_rate`` change the machine after
the calibration, as a warming axis or a worn one does: what the false-alarm budget meets in service.
"""

from __future__ import annotations

import csv
import hashlib
import itertools
import json
import math
import os
import signal
import time
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Mapping

import numpy as np

AXES: dict[str, type] = {
    "axis": str, "feed_rate": float, "impact": str, "drill_diameter": float, "peak_force": float, "k": float,
    "consecutive": int, "cutoff": float, "mass_mismatch": float, "damping_mismatch": float,
    "coulomb_mismatch": float, "noise_level": float, "stop_reaction": bool, "seed": int,
    "detector": str, "budget": float, "cutting_level": float, "estimator_step": float, "adapt": bool,
    "drift_damping": float, "drift_coulomb": float, "drift_mass": float, "drift_noise": float, "damping_rate": float,
}
DEFAULTS: dict[str, Any] = {"axis": "x", "feed_rate": 50.0 / 60.0, "impact": "none", "k": 5.0, "consecutive": 3,
                            "cutoff": 1500.0, "mass_mismatch": 0.0, "damping_mismatch": 0.0,
                            "coulomb_mismatch": 0.0, "noise_level": 1.0, "stop_reaction": False, "seed": 1,
                            "detector": "paper", "budget": 0.0, "cutting_level": 0.0, "estimator_step": 0.000125,
                            "adapt": False, "drift_damping": 0.0, "drift_coulomb": 0.0, "drift_mass": 0.0,
                            "drift_noise": 0.0, "damping_rate": 0.0}
#: Budget of detector 1 when a point gives none [alarms per hour].
GLR_DEFAULT_BUDGET = 1e-3
#: Designs of a study: the full grid of listed levels, or ``samples`` points drawn at random,
#: by Latin hypercube or scrambled Sobol' sequence (ranges ``{min, max}`` or lists of levels), or a
#: Saltelli design for Sobol' indices (``samples`` base points, ``samples * (d + 2)`` runs).
MODES = ("grid", "random", "lhs", "sobol", "saltelli")
OUTPUTS = ("detected", "latency", "false_alarm", "detections", "peak_estimated", "peak_true", "travel_after_contact",
           "idle_mean", "idle_std", "threshold", "threshold_lower", "false_alarms_per_hour", "wall_time")


class StudyError(ValueError):
    """A study specification is wrong; raised before any point runs."""


@dataclass
class StudySpec:
    """A parameter sweep: axes with their values, grid or random, outputs kept."""

    name: str
    axes: dict[str, Any]
    mode: str = "grid"
    samples: int = 0
    sample_seed: int = 0
    duration: float = 0.55
    outputs: tuple[str, ...] = OUTPUTS
    fmu_dir: str | None = None
    build: str | None = None

    @classmethod
    def from_toml(cls, path: str | Path) -> "StudySpec":
        """Read and validate a study file.

        Raises
        ------
        StudyError
            Naming the file and the offending key.
        """
        path = Path(path)
        try:
            data = tomllib.loads(path.read_text())
        except (OSError, tomllib.TOMLDecodeError) as exc:
            raise StudyError(f"{path}: {exc}") from None
        study = dict(data.get("study", {}))
        unknown = set(data) - {"study", "axes"}
        if unknown:
            raise StudyError(f"{path}: unknown section(s) {', '.join(sorted(unknown))}; expected [study] and [axes]")
        allowed = {"name", "mode", "samples", "seed", "duration", "outputs", "fmu_dir", "build"}
        bad = set(study) - allowed
        if bad:
            raise StudyError(f"{path}: unknown [study] key(s) {', '.join(sorted(bad))}; known: {', '.join(sorted(allowed))}")
        def number(key, default, integer=False):
            value = study.get(key, default)
            ok = isinstance(value, int) if integer else isinstance(value, (int, float))
            if isinstance(value, bool) or not ok:
                what = "an integer" if integer else "a number"
                raise StudyError(f"{path}: [study] {key} must be {what}, got {value!r}")
            return value

        spec = cls(name=str(study.get("name", path.stem)), axes=dict(data.get("axes", {})),
                   mode=study.get("mode", "grid"), samples=number("samples", 0, True),
                   sample_seed=number("seed", 0, True), duration=float(number("duration", 0.55)),
                   outputs=tuple(study.get("outputs", OUTPUTS)), fmu_dir=study.get("fmu_dir"),
                   build=study.get("build"))
        try:
            spec.validate()
        except StudyError as exc:
            raise StudyError(f"{path}: {exc}") from None
        return spec

    def validate(self) -> None:
        """Check names, types, ranges and combinations; raise :class:`StudyError`."""
        if self.mode not in MODES:
            raise StudyError(f"mode must be one of {', '.join(map(repr, MODES))}, got {self.mode!r}")
        if self.mode != "grid" and self.samples < 1:
            raise StudyError(f"a {self.mode} study needs samples >= 1")
        if self.duration <= 0:
            raise StudyError(f"duration must be > 0, got {self.duration}")
        bad_out = [o for o in self.outputs if o not in OUTPUTS]
        if bad_out:
            raise StudyError(f"unknown output(s) {', '.join(bad_out)}; known: {', '.join(OUTPUTS)}")
        for name, values in self.axes.items():
            if name not in AXES:
                raise StudyError(f"unknown axis '{name}'; known: {', '.join(AXES)}")
            if isinstance(values, dict):
                keys = set(values)
                if keys == {"min", "max"}:
                    if self.mode == "grid":
                        raise StudyError(f"axis '{name}': {{min, max}} needs a sampled mode "
                                         f"(random, lhs or sobol), not grid")
                    if not (values["min"] < values["max"]):
                        raise StudyError(f"axis '{name}': empty range min {values['min']} >= max {values['max']}")
                    continue
                if keys != {"start", "stop", "num"}:
                    raise StudyError(f"axis '{name}': a range is {{start, stop, num}} or {{min, max}}, got {sorted(keys)}")
                if int(values["num"]) < 1:
                    raise StudyError(f"axis '{name}': empty range (num = {values['num']})")
                values = list(np.linspace(values["start"], values["stop"], int(values["num"])))
            if not isinstance(values, list):
                raise StudyError(f"axis '{name}': give a list of values ([{values!r}] for one) or a range "
                                 f"{{start, stop, num}}, got {values!r}")
            if not values:
                raise StudyError(f"axis '{name}': empty list of values")
            for v in values:
                _coerce(name, v)
        if "drill_diameter" in self.axes and "peak_force" in self.axes:
            raise StudyError("sweep either drill_diameter or peak_force, not both")
        if ("drill_diameter" in self.axes or "peak_force" in self.axes) and "impact" in self.axes:
            raise StudyError("impact is set by drill_diameter/peak_force: do not sweep both")

    def _space_filling(self) -> list[dict[str, Any]]:
        """A Latin hypercube or scrambled Sobol' design (``scipy.stats.qmc``) over the axes.

        Each axis is one dimension of the unit cube: a ``{min, max}`` range is scaled
        linearly, a list of levels is cut into equal parts (so every level gets its
        share).  Latin hypercube: every one of ``samples`` equal bins of each axis holds
        exactly one point.  Sobol': balanced in every dimension for a power-of-2 sample
        count (others are allowed, with scipy's warning about the balance).
        """
        import warnings

        from scipy.stats import qmc

        names = list(self.axes)
        if self.mode == "lhs":
            u = qmc.LatinHypercube(d=len(names), seed=self.sample_seed).random(self.samples)
        else:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", UserWarning)  # balance needs a power of 2; said in the docs
                u = qmc.Sobol(d=len(names), scramble=True, seed=self.sample_seed).random(self.samples)
        return [{n: _from_unit(n, self.axes[n], float(row[i])) for i, n in enumerate(names)} for row in u]

    def _saltelli(self) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
        """Saltelli's design (2010): matrices A and B of ``samples`` rows from one scrambled Sobol'
        sequence in 2d dimensions, and for each factor i the matrix AB_i = A with column i of B;
        the runs of A, B and every AB_i, row by row.  :func:`dobguard.studies.analysis.sobol_indices`
        estimates first-order (Saltelli 2010) and total (Jansen 1999) indices from them."""
        import warnings

        from scipy.stats import qmc

        names = list(self.axes)
        d = len(names)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            u = qmc.Sobol(d=2 * d, scramble=True, seed=self.sample_seed).random(self.samples)
        a, b = u[:, :d], u[:, d:]
        raw, design = [], []
        for j in range(self.samples):
            blocks = [("A", a[j]), ("B", b[j])]
            for i in range(d):
                ab = a[j].copy()
                ab[i] = b[j, i]
                blocks.append((f"AB{i}", ab))
            for block, row in blocks:
                raw.append({n: _from_unit(n, self.axes[n], float(row[k])) for k, n in enumerate(names)})
                design.append({"saltelli_block": block, "saltelli_index": j})
        return raw, design

    def points(self) -> list[dict[str, Any]]:
        """All points of the study (each a full set of axis values, with an ``id``)."""
        self.validate()
        if self.mode == "grid":
            names = list(self.axes)
            lists = [_values(self.axes[n]) for n in names]
            raw = [dict(zip(names, combo)) for combo in itertools.product(*lists)]
        elif self.mode in ("lhs", "sobol"):
            raw = self._space_filling()
        elif self.mode == "saltelli":
            raw, design = self._saltelli()
        else:
            rng = np.random.default_rng(self.sample_seed)
            raw = []
            for _ in range(self.samples):
                p = {}
                for n, v in self.axes.items():
                    if isinstance(v, dict) and set(v) == {"min", "max"}:
                        x = rng.uniform(v["min"], v["max"])
                        p[n] = int(round(x)) if AXES[n] is int else x
                    else:
                        vals = _values(v)
                        p[n] = vals[int(rng.integers(len(vals)))]
                raw.append(p)
        out = []
        for i, p in enumerate(raw):
            full = {**DEFAULTS, **{k: _coerce(k, v) for k, v in p.items()}}
            if self.mode == "saltelli":
                full.update(design[i])  # which matrix row it is: the estimators need it
            full["id"] = point_id(full, self.duration)
            out.append(full)
        return out


def _from_unit(name: str, spec: Any, u: float) -> Any:
    """The value of axis ``name`` at the unit coordinate ``u`` in [0, 1): a range scaled, a list indexed."""
    if isinstance(spec, dict) and set(spec) == {"min", "max"}:
        x = spec["min"] + u * (spec["max"] - spec["min"])
        return int(round(x)) if AXES[name] is int else x
    vals = _values(spec)
    return vals[min(int(u * len(vals)), len(vals) - 1)]


def _values(v) -> list:
    if isinstance(v, dict):
        return list(np.linspace(v["start"], v["stop"], int(v["num"])))
    return v if isinstance(v, list) else [v]


def _coerce(name: str, value: Any) -> Any:
    typ = AXES[name]
    if typ is bool:
        if not isinstance(value, bool):
            raise StudyError(f"axis '{name}': {value!r} is not true/false")
        return value
    if typ is str:
        if not isinstance(value, str):
            raise StudyError(f"axis '{name}': {value!r} is not a string")
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise StudyError(f"axis '{name}': {value!r} is not a number")
    if typ is int:
        if float(value) != int(value):
            raise StudyError(f"axis '{name}': {value!r} is not an integer")
        return int(value)
    if not math.isfinite(float(value)):
        raise StudyError(f"axis '{name}': {value!r} is not finite")
    return float(value)


def point_id(point: Mapping[str, Any], duration: float) -> str:
    """Stable id of a point (its axis values and duration): what resume compares."""
    key = json.dumps({k: point[k] for k in sorted(point) if k != "id"} | {"_duration": duration}, sort_keys=True)
    return hashlib.sha1(key.encode()).hexdigest()[:16]


# ------------------------------------------------------------------ one point
_WORKER_BENCH: dict[str, Any] = {}


def _bench(fmu_dir: str | None, build: str | None = None):
    """The worker's bench: FMUs of ``build`` in ``fmu_dir`` loaded once per process and reused."""
    from ..fmi.builds import default_build, fmu_paths
    from ..fmi.builds import DIST
    from ..bench.master import Bench

    folder = Path(fmu_dir) if fmu_dir else DIST
    build = build or default_build(folder)
    key = f"{folder}|{build}"
    if key not in _WORKER_BENCH:
        _WORKER_BENCH[key] = Bench(*fmu_paths(build, folder), build=build)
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


def evaluate_point(point: Mapping[str, Any], duration: float, fmu_dir: str | None = None,
                   build: str | None = None) -> dict[str, Any]:
    """Run one point; never raises: an exception becomes the row's ``error``."""
    t0 = time.perf_counter()
    row: dict[str, Any] = dict(point)
    row["impact"] = impact_label(point)
    try:
        row.update(_evaluate(point, duration, fmu_dir, build))
        row["error"] = ""
    except Exception as exc:  # recorded, the study goes on
        row["error"] = f"{type(exc).__name__}: {exc}"
    row["wall_time"] = time.perf_counter() - t0
    return row


_CALIBRATION_CACHE: dict[str, tuple] = {}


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
_FALSE_ALARM_CACHE: dict[tuple, float] = {}


def _calibration(point, plant, est):
    """mu, sigma, autocorrelation of the idle estimate for this configuration (fast path, 2 s)."""
    from ..detection.fastpath import FastIdle

    idle_plant = _idle_plant(plant)
    every = _host_every(point)
    key = json.dumps([idle_plant, est, every], sort_keys=True, default=float)
    if key not in _CALIBRATION_CACHE:
        idle_plant = _idle_plant(plant, cruise=True)
        st = FastIdle(plant=idle_plant, estimator=est, axis=point["axis"], seed=int(point["seed"]),
                      host_every=every).run(2.0 / 3600.0, chunk=1 << 14)
        _CALIBRATION_CACHE[key] = (st.mean, st.std, st.autocorrelation(), key)
    return _CALIBRATION_CACHE[key]


def _host_every(point) -> int:
    """Samples per host step of the point's ``estimator_step`` (ValueError if not a whole multiple)."""
    from ..bench.scenarios import samples_per_step

    return samples_per_step(point.get("estimator_step", 0.000125))


def _false_alarms(cal_key: str, rho: np.ndarray, k: float, n: int) -> float:
    """Predicted false alarms per hour, cached: points of one configuration share it."""
    from ..detection.calibration import false_alarms_per_hour

    key = (cal_key, k, n)
    if key not in _FALSE_ALARM_CACHE:
        _FALSE_ALARM_CACHE[key] = false_alarms_per_hour(k, k, rho, n, 0.000125)
    return _FALSE_ALARM_CACHE[key]


_BUDGET_CACHE: dict[str, dict] = {}


def _glr_calibration(point, plant, est, budget):
    """Detector 1's start values for a budget: whitening and tail fit of this configuration, cached."""
    from ..detection.budget import calibrate_budget

    every = _host_every(point)
    key = json.dumps([_idle_plant(plant), est, budget, every], sort_keys=True, default=float)
    if key not in _BUDGET_CACHE:
        idle_plant = _idle_plant(plant, cruise=True)
        bc = calibrate_budget(point["axis"], budget, fit_hours=0.1, check_hours=0.01, whiten_minutes=1.0,
                              seed=int(point["seed"]), plant=idle_plant, estimator=est, check_levels=(4.75,),
                              host_step=every * 0.000125 if every > 1 else None)
        _BUDGET_CACHE[key] = {k: v for k, v in bc.parameters().items() if k not in est}
    return _BUDGET_CACHE[key]


def _evaluate(point, duration, fmu_dir, build=None):
    from ..detection.budget import paper_k
    from ..bench.scenarios import Scenario

    plant, est = configuration(point)
    mu, sigma, rho, cal_key = _calibration(point, plant, est)
    if point["detector"] not in ("paper", "glr"):
        raise ValueError(f"detector must be 'paper' or 'glr', got {point['detector']!r}")
    budget = float(point["budget"])
    k = paper_k(rho, point["consecutive"], budget) if budget > 0 else point["k"]
    est.update(threshold=mu + k * sigma, threshold_lower=mu - k * sigma)
    glr = point["detector"] == "glr"
    if glr:
        budget = budget or GLR_DEFAULT_BUDGET
        est.update(_glr_calibration(point, plant, {kk: v for kk, v in est.items() if not kk.startswith("thresh")},
                                    budget))
    if "contact_position" in plant and plant.get("impact_type") in (6, 7):
        # Run until 0.1 s after the stage reaches the contact (slower feeds take longer).
        v, a = point["feed_rate"], 5.0
        t_contact = 0.01 + v / a + (abs(plant["contact_position"]) - v * v / (2 * a)) / v
        duration = max(duration, round((t_contact + 0.1) / 0.000125) * 0.000125)
    every = _host_every(point)
    plant = drifted_plant(point, plant)  # the machine changed since the calibrations above
    sc = Scenario(name=point["id"], axis=point["axis"], duration=duration, seed=point["seed"],
                  stop_reaction=point["stop_reaction"], plant=plant, estimator=est,
                  estimator_step=every * 0.000125 if every > 1 else None)
    r = _bench(fmu_dir, build).run(sc)
    out = {"idle_mean": mu, "idle_std": sigma,
           "threshold": est["glr_threshold"] if glr else est["threshold"],
           "threshold_lower": -est["glr_threshold"] if glr else est["threshold_lower"],
           "false_alarms_per_hour": budget if glr else _false_alarms(cal_key, rho, k, point["consecutive"])}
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


# ------------------------------------------------------------------ running
def _columns(spec: StudySpec) -> list[str]:
    """Every axis value of a point (swept or default), the kept outputs, the error."""
    extra = [a for a in spec.axes if a not in DEFAULTS]
    design = ["saltelli_block", "saltelli_index"] if spec.mode == "saltelli" else []
    return ["id"] + list(DEFAULTS) + extra + design + list(spec.outputs) + ["error"]


def finished_ids(results: Path) -> set[str]:
    """Point ids already in a results file (for resume)."""
    if not results.exists():
        return set()
    with open(results, newline="") as fh:
        return {row["id"] for row in csv.DictReader(fh)}


def run_study(spec: StudySpec, results: str | Path, scheduler: str | None = None, workers: int | None = None,
              serial: bool = False, limit: int | None = None, progress: bool = True) -> Path:
    """Run (or resume) a study; rows are appended to ``results`` as points finish.

    Parameters
    ----------
    spec : StudySpec
        The study (validated before anything runs).
    results : path
        Tidy CSV, one row per point; points already in it are skipped.
    scheduler : str, optional
        Address of an existing Dask scheduler; default: an embedded
        ``distributed.LocalCluster`` of worker processes sized to the machine.
    workers : int, optional
        Worker processes of the embedded cluster (default: the cores).
    serial : bool
        Run in this process, no Dask (same results).
    limit : int, optional
        Run at most this many new points (then stop: a later call resumes).
    progress : bool
        tqdm progress bar (points done, rate, time left).

    Raises
    ------
    StudyError
        A bad spec, or another study writing the same results file (its ``.lock``).
    """
    from ..fmi.builds import BUILDS, DIST
    from ..build import ensure_built

    spec.validate()
    check_points(spec)
    results = Path(results)
    fmu_dir = spec.fmu_dir
    build = spec.build
    if build is not None and build not in BUILDS:
        raise StudyError(f"build {build!r} is not one of {', '.join(BUILDS)}")
    if fmu_dir is not None and not Path(fmu_dir).is_dir():
        raise StudyError(f"fmu_dir {str(fmu_dir)!r} is not a folder: every point would fail")
    if fmu_dir is None:
        ensure_built(DIST, build)
        fmu_dir = str(DIST)
    results.parent.mkdir(parents=True, exist_ok=True)
    with _results_lock(results):  # two studies writing one file would interleave their rows
        return _run_locked(spec, results, scheduler, workers, serial, limit, progress, fmu_dir, build)


def check_points(spec: "StudySpec") -> None:
    """Every point's plant and estimator start values, against what the FMUs accept, before any run:
    a value outside a variable's declared range, or one the cores refuse (a feed above 50 m/min), is
    a StudyError naming the point's axis values, instead of a study whose points all fail.

    Raises
    ------
    StudyError
        The first point that cannot run, and why.
    """
    from ballscrew_axis.core import validate as validate_plant
    from ballscrew_axis.variables import VARIABLES as PLANT
    from collision_estimator.variables import VARIABLES as ESTIMATOR

    tables = {"plant": {v.name: v for v in PLANT}, "estimator": {v.name: v for v in ESTIMATOR}}
    seen = set()
    for point in spec.points():
        plant, est = configuration(point)
        key = json.dumps([plant, est], sort_keys=True, default=str)
        if key in seen:
            continue
        seen.add(key)
        where = ", ".join(f"{k} = {point[k]!r}" for k in spec.axes)
        for comp, values in (("plant", plant), ("estimator", est)):
            for name, value in values.items():
                var = tables[comp].get(name)
                if var is None or var.type == "String" or isinstance(value, str):
                    continue
                lo, hi = var.min, var.max
                if (lo is not None and value < lo) or (hi is not None and value > hi) or value != value:
                    raise StudyError(f"the point with {where}: {comp} parameter '{name}' = {value!r} is outside "
                                     f"its declared range [{lo}, {hi}]: no point of it could run")
        try:
            validate_plant(plant)
        except ValueError as exc:
            raise StudyError(f"the point with {where}: the plant refuses it: {exc}") from None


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


def _run_locked(spec, results, scheduler, workers, serial, limit, progress, fmu_dir, build) -> Path:
    points = spec.points()
    done = finished_ids(results)
    todo = [p for p in points if p["id"] not in done]
    if limit is not None:
        todo = todo[:limit]
    columns = _columns(spec)
    new_file = not results.exists()
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=len(points), initial=len(points) - len([p for p in points if p["id"] not in done]),
                   unit="point", desc=spec.name)
    with open(results, "a", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=columns, extrasaction="ignore")
        if new_file:
            writer.writeheader()

        def write(row):
            writer.writerow({c: _cell(row.get(c)) for c in columns})
            fh.flush()
            if bar is not None:
                bar.update(1)

        if serial or not todo:
            for p in todo:
                write(evaluate_point(p, spec.duration, fmu_dir, build))
        else:
            map_on_dask(evaluate_point, [(p, spec.duration, fmu_dir, build) for p in todo], write, scheduler, workers)
    if bar is not None:
        bar.close()
    return results


def map_on_dask(fn, calls: list[tuple], on_result, scheduler: str | None = None, workers: int | None = None) -> None:
    """``on_result(fn(*args))`` for every ``args`` of ``calls``, on Dask, in the order they finish.

    ``scheduler``: a running scheduler's address, else a ``distributed.LocalCluster`` of ``workers``
    worker processes (default: one per CPU) started and stopped here.  Ctrl-C cancels what is left
    and stops the cluster quietly (KeyboardInterrupt is raised here); what ``on_result`` wrote stays.
    """
    from distributed import Client, LocalCluster, as_completed

    cluster = None
    if scheduler:
        client = Client(scheduler)
    else:
        n = workers or os.cpu_count() or 1
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None)
        client = Client(cluster)
        # a Ctrl-C reaches every process of the terminal's group: the workers leave it to this
        # one, which stops them (else each prints its own traceback)
        client.run(_ignore_interrupts)
    futures = []
    # Ctrl-C: our own handler sets a flag the loop polls, so it is seen wherever the main
    # thread waits (Dask's threads and handlers never see it)
    interrupted: list[int] = []
    previous = signal.signal(signal.SIGINT, lambda *_: interrupted.append(1)) if _main_thread() else None
    try:
        futures = [client.submit(fn, *args, pure=False) for args in calls]
        finished = as_completed(futures)
        while not finished.is_empty():
            if interrupted:
                raise KeyboardInterrupt
            batch = finished.next_batch(block=False)
            if not batch:
                time.sleep(0.05)
            for fut in batch:
                on_result(fut.result())
        if interrupted:
            raise KeyboardInterrupt
    except KeyboardInterrupt:
        client.cancel(futures)
        # the cluster's shutdown after a cancel logs heartbeat errors with tracebacks in the
        # workers and here: not the user's business after a Ctrl-C
        try:
            client.run(_quiet_logs)
        except Exception:  # a worker already gone: nothing to quiet
            pass
        _quiet_logs()
        raise
    finally:
        if previous is not None:
            signal.signal(signal.SIGINT, previous)
        client.close()
        if cluster is not None:
            cluster.close()


def _main_thread() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread()


def _quiet_logs() -> None:
    """Dask's loggers at CRITICAL (in a worker, or in this process)."""
    import logging

    for name in ("distributed", "tornado"):
        logging.getLogger(name).setLevel(logging.CRITICAL)


def _ignore_interrupts() -> None:
    """In a Dask worker: SIGINT ignored (the client's process handles Ctrl-C and stops the cluster)."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)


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
                if k in ("id", "error", "axis", "impact"):
                    parsed[k] = v
                else:
                    try:
                        parsed[k] = float(v) if v != "" else math.nan
                    except ValueError:
                        parsed[k] = v
            rows.append(parsed)
    return rows
