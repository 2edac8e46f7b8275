"""The false-alarm budget when the machine drifts from its calibration, with and without adaptation.

The plant is changed as a real axis changes between a cold morning and a warm afternoon, or between
two lubrication intervals (:data:`MISMATCHES`: viscous and Coulomb friction, random force, moving
mass), while the estimator keeps the nominal model and the calibration made on the nominal plant.
Both detectors (detector 1 at its budget calibration, the paper's rule at the budget) run with the
fixed model (``adapt = 0``) and with the adaptation (``adapt = 1``), each with its own calibration of
the nominal plant (``calibrate --budget`` and ``calibrate --budget --adapt``: the adapted estimate has
no idle mean, so the fixed model's ``glr_mean`` and paper thresholds, centred on -14 N on x, would
bias it).  Per mismatch:

- **idle hours** on the fast path (:func:`dobguard.detection.budget.idle_counts`, the C core):
  tasks of ``task_hours`` on seeds from :data:`SEED_BASE` (never a calibration's, 1-4, nor
  verify-budget's, 1000-1299), on Dask, resumable (``robustness_<axis>.jsonl``).  Each task starts
  the adaptation from nothing; its first ``warmup`` seconds are not counted, and every alarm is
  acknowledged once its exceedance ends (an operator's acknowledgement: the adaptation learns nothing
  while an alarm is latched).  Rates with their exact 95 % intervals.
- **strokes and reversals** on the bench (:class:`dobguard.bench.master.Bench`, the plant FMU):
  a reciprocating run of ``warmup_motion`` seconds teaches the adaptation (its alarms are reported,
  each acknowledged as above), then a second run on another seed with the learnt model carried over
  (:meth:`collision_estimator.CollisionEstimator.load_learnt`) is counted: half-strokes (start,
  cruise, stop) and reversals (the dwell between two strokes, 50 ms either side) with an alarm.
- **the drill**: the axis's drill (7 mm side-on on x, the 3 mm long drill on z) on ``drill_seeds``,
  with the learnt model carried over: detected or not, and the latency from the contact.

:func:`drift` is the drift scenario: the viscous friction ramping by +30 % over 10 minutes of
reciprocating moves (the plant's ``damping_rate``), the adaptation learning as it goes, then the drill
with the plant at its final friction.
"""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path
from typing import Any, Iterable, Mapping

import numpy as np

from ..bench.scenarios import MOTION_SCENARIOS, PAPER_SCENARIOS, SAMPLE_TIME, Scenario
from ..detection.budget import DEFAULT_BUDGET, BudgetCalibration, BudgetError, calibrate_budget, idle_counts
from .verify import load_calibration, poisson_interval

#: Seeds of the idle tasks start here (calibrations use 1-4, verify-budget 1000 on).
SEED_BASE = 2000
#: The plant's changes, as factors on the axis preset's values (``mass``: stage and screw inertia; the
#: breakaway friction rises with the Coulomb friction: z's stiction, 280 N, is below 1.3 x 229 N).
MISMATCHES: dict[str, dict[str, float]] = {
    "nominal": {},
    "viscous +30 %": {"damping": 1.3},
    "noise +20 %": {"noise_force_std": 1.2},
    "Coulomb +30 %": {"coulomb": 1.3, "stiction": 1.3},
    "mass -10 %": {"mass": 0.9},
    "mass +10 %": {"mass": 1.1},
}
#: The drill of each axis (a paper scenario).
DRILLS = {"x": "drill_7mm_x", "z": "long_drill_3mm_z"}
#: The reciprocating moves of each axis.
MOVES = {"x": "reversals_x", "z": "reversals_z"}
#: A reversal's window: this long either side of the dwell between two strokes [s].
REVERSAL_MARGIN = 0.05
#: The adaptation's settings of the study (the variable table's defaults otherwise).
ADAPT = {"adapt": 1}


def plant_overrides(axis: str, mismatch: str) -> dict[str, float]:
    """The plant parameters of ``mismatch`` on ``axis`` (the preset's values times the factors).

    Raises
    ------
    KeyError
        An unknown mismatch (the message lists the known ones).
    """
    from ballscrew_axis.presets import preset_parameters
    from ballscrew_axis.variables import DEFAULTS

    if mismatch not in MISMATCHES:
        raise KeyError(f"unknown mismatch '{mismatch}'; known: {', '.join(MISMATCHES)}")
    base = {**DEFAULTS, **preset_parameters(axis)}
    out: dict[str, float] = {}
    for name, factor in MISMATCHES[mismatch].items():
        for key in (("mass_stage", "screw_inertia") if name == "mass" else (name,)):
            out[key] = float(base[key]) * factor
    return out


def detector_settings(cal: BudgetCalibration, adapt: bool) -> dict[str, dict[str, Any]]:
    """Estimator start values of both detectors at the budget, with or without the adaptation."""
    extra = ADAPT if adapt else {}
    return {"detector 1": {**cal.glr_parameters(), **extra}, "paper rule": {**cal.paper_parameters(), **extra}}


# ------------------------------------------------------------------------------------- idle hours
def idle_task(axis: str, calibration: Mapping[str, Any], mismatch: str, adapt: bool, hours: float, seed: int,
              warmup: float = 300.0) -> dict[str, Any]:
    """One idle task: ``hours`` of cruise after ``warmup`` seconds (not counted) on ``seed``, detector 1's
    alarms and the paper rule's at the budget on the same estimates (a JSON-able row).  With the adaptation
    and a calibration whose paper rule tracks F_col's sigma (``force_collision_sigma``), the paper rule
    also runs as its own estimator (detector 0) on the same idle run: its alarms are ``paper_rule``."""
    cal = _calibration(calibration)
    pr = cal.paper_rule
    settings = detector_settings(cal, adapt)
    c = idle_counts(axis, settings["detector 1"], hours + warmup / 3600.0, [cal.glr_threshold], seed,
                    plant=plant_overrides(axis, mismatch), settle=max(warmup, 0.05),
                    rules={"paper_budget": (pr["threshold"], pr["threshold_lower"], int(pr["consecutive"]))},
                    acknowledge=adapt)
    row = {"axis": axis, "mismatch": mismatch, "adapt": bool(adapt), "seed": seed, "hours_asked": hours,
           "hours": c.samples * cal.sample_time / 3600.0, "detector_1": int(c.detections),
           "statistic": int(c.counts[0]), "paper_budget": int(c.rule_counts["paper_budget"])}
    if adapt and "force_collision_sigma" in settings["paper rule"]:
        # the rule's own adaptation (its guard and its freezes are its own) and its tracked thresholds
        p = idle_counts(axis, settings["paper rule"], hours + warmup / 3600.0, [], seed,
                        plant=plant_overrides(axis, mismatch), settle=max(warmup, 0.05), acknowledge=True)
        row["paper_rule"] = int(p.detections)
    return row


def _calibration(c) -> BudgetCalibration:
    from .verify import _tail

    return c if isinstance(c, BudgetCalibration) else BudgetCalibration(**{**c, "tail": _tail(c["tail"])})


def idle_hours(axes: Iterable[str], cals: Mapping[tuple, BudgetCalibration], out: Path, hours: float,
               hours_fixed: float, task_hours: float, mismatches: Iterable[str], scheduler: str | None,
               workers: int | None, serial: bool, progress: bool) -> dict[tuple, list[dict]]:
    """Run (or resume) the idle tasks: ``hours`` per mismatch with the adaptation, ``hours_fixed`` without
    (the fixed model's rates are thousands per hour where it fails: a few hours say so); ``cals`` by
    (axis, adapt): each model's own calibration; rows by (axis, mismatch, adapt)."""
    from dataclasses import asdict

    from .runner import map_on_dask

    done: dict[tuple, dict] = {}
    for axis in axes:
        path = out / f"robustness_{axis}.jsonl"
        if path.exists():
            for line in path.read_text().splitlines():
                if line.strip():
                    r = json.loads(line)
                    done[r["axis"], r["mismatch"], r["adapt"], r["seed"]] = r
    plain = {key: asdict(cal) for key, cal in cals.items()}
    todo, wanted = [], {}
    for axis in axes:
        for mismatch in mismatches:
            for adapt, total in ((True, hours), (False, hours_fixed)):
                size = min(task_hours, total)  # a few fixed-model hours: one task of them
                n = int(math.ceil(total / size - 1e-9)) if total > 0 else 0
                seeds = [SEED_BASE + i for i in range(n)]
                wanted[axis, mismatch, adapt] = seeds
                todo += [(axis, plain[axis, adapt], mismatch, adapt, size, s) for s in seeds
                         if (axis, mismatch, adapt, s) not in done]
    files = {axis: open(out / f"robustness_{axis}.jsonl", "a") for axis in axes}
    bar = None
    if progress and todo:
        from tqdm import tqdm

        bar = tqdm(total=sum(t[4] for t in todo), desc="robustness: idle hours",
                   bar_format="{l_bar}{bar}| {n:.1f}/{total:.1f} idle h [{elapsed}<{remaining}]")

    def write(row):
        files[row["axis"]].write(json.dumps(row) + "\n")
        files[row["axis"]].flush()
        done[row["axis"], row["mismatch"], row["adapt"], row["seed"]] = row
        if bar is not None:
            bar.update(row["hours_asked"])

    try:
        if serial or len(todo) <= 1:
            for args in todo:
                write(idle_task(*args))
        else:
            map_on_dask(idle_task, todo, write, scheduler, workers)
    finally:
        for fh in files.values():
            fh.close()
        if bar is not None:
            bar.close()
    return {key: [done[(*key, s)] for s in seeds] for key, seeds in wanted.items()}


def rate(count: int, hours: float) -> dict[str, Any]:
    """A count over ``hours`` as a rate with its exact 95 % interval."""
    lo, hi = poisson_interval(int(count))
    return {"counted": int(count), "hours": hours, "per_hour": count / hours if hours else math.nan,
            "per_hour_95": [lo / hours, hi / hours] if hours else [math.nan, math.nan]}


# ------------------------------------------------------------------------------ motion on the bench
def plant_columns(scenario: Scenario, bench=None) -> np.ndarray:
    """The plant's columns of a bench run of ``scenario`` (the estimator is rerun offline)."""
    from ..bench.master import Bench

    cols = ("plant.current_ref", "plant.position", "plant.position_reference", "plant.contact", "plant.cutting")
    if bench is not None:
        return bench.run(scenario, columns=cols)
    with Bench() as b:
        return b.run(scenario, columns=cols)


def strokes(position_reference: np.ndarray) -> list[tuple[int, int]]:
    """The half-strokes of a reciprocating run: (first, last) sample of each stretch the reference moves."""
    moving = np.r_[False, position_reference[1:] != position_reference[:-1]]
    edges = np.flatnonzero(np.diff(moving.astype(np.int8)))
    starts = [int(i) + 1 for i in edges if moving[i + 1]]
    ends = [int(i) for i in edges if not moving[i + 1]]
    if moving[-1]:
        ends.append(moving.size - 1)
    return list(zip(starts, ends))


def motion_alarms(detections: np.ndarray, position_reference: np.ndarray, h: float) -> dict[str, int]:
    """Half-strokes and reversals of a reciprocating run with at least one detection (sample indices)."""
    segs = strokes(position_reference)
    margin = int(round(REVERSAL_MARGIN / h))
    det = np.asarray(detections)

    def any_in(lo, hi):
        return bool(np.any((det >= lo) & (det <= hi)))

    full = [(a, b) for a, b in segs if b < position_reference.size - 1]  # a stroke cut by the run's end is none
    reversals = [(b1 - margin, a2 + margin) for (_, b1), (a2, _) in zip(full, full[1:])]
    return {"strokes": len(full), "strokes_alarmed": sum(any_in(a, b) for a, b in full),
            "reversals": len(reversals), "reversals_alarmed": sum(any_in(a, b) for a, b in reversals)}


def _run(settings: Mapping[str, Any], run: np.ndarray, learnt: dict | None = None, acknowledge: bool = False):
    from ..fmi.corelib import offline_estimator

    est = offline_estimator(None, **settings)
    if learnt is not None:
        est.load_learnt(learnt)
    res = est.run(run["plant.current_ref"], run["plant.position"], cutting=run["plant.cutting"],
                  auto_acknowledge=acknowledge)
    return est, res


def drill_latency(res, run: np.ndarray, h: float) -> tuple[bool, float]:
    """(detected after the contact, latency [s]) of an estimator run on a drill's plant columns."""
    k0 = int(np.flatnonzero(run["plant.contact"])[0])
    after = res.detections[res.detections >= k0]
    early = res.detections[res.detections < k0]
    if early.size or not after.size:
        return False, math.nan
    return True, float(after[0] - k0) * h


def motion_row(axis: str, cal: BudgetCalibration, mismatch: str, warmup_motion: float = 60.0,
               counted_motion: float = 20.0, drill_seeds: Iterable[int] = range(1, 21), bench=None,
               plant: Mapping[str, Any] | None = None, cal_adapt: BudgetCalibration | None = None) -> dict[str, Any]:
    """Strokes, reversals and drills of ``mismatch`` on the bench for both detectors, each with the fixed
    model (``cal``) and with the adaptation (``cal_adapt``: ``calibrate_budget(..., estimator={"adapt": 1})``;
    default ``cal`` with ``adapt = 1``); see the module's text; ``plant``: further plant overrides."""
    move = MOVES[axis]
    plant = {**plant_overrides(axis, mismatch), **dict(plant or {})}
    base = MOTION_SCENARIOS[move]
    warm = replace(base, name=f"warmup_{axis}", duration=warmup_motion, seed=101, plant={**base.plant, **plant})
    counted = replace(base, name=f"moves_{axis}", duration=counted_motion, seed=102, plant={**base.plant, **plant})
    drill = PAPER_SCENARIOS[DRILLS[axis]]
    runs_warm = plant_columns(warm, bench)
    runs_counted = plant_columns(counted, bench)
    drills = [plant_columns(replace(drill, seed=s, plant={**drill.plant, **plant}), bench) for s in drill_seeds]
    h = SAMPLE_TIME
    out: dict[str, Any] = {"axis": axis, "mismatch": mismatch, "plant": plant, "warmup_seconds": warmup_motion,
                           "counted_seconds": counted_motion, "drill": DRILLS[axis], "drill_seeds": list(drill_seeds)}
    for adapt in (False, True):
        for name, settings in detector_settings(cal_adapt or cal if adapt else cal, adapt).items():
            est_settings = warm.estimator_parameters(settings)
            learnt = None
            entry: dict[str, Any] = {}
            if adapt:
                est, res = _run(est_settings, runs_warm, acknowledge=True)
                learnt = est.learnt()
                entry["warmup"] = {**motion_alarms(res.detections, runs_warm["plant.position_reference"], h),
                                   "alarms": int(res.detections.size), "learnt": list(est.adaptation)}
            est, res = _run(est_settings, runs_counted, learnt, acknowledge=adapt)
            entry.update(motion_alarms(res.detections, runs_counted["plant.position_reference"], h))
            if adapt:
                entry["learnt"] = list(est.adaptation)
            lat = []
            for run in drills:
                lat.append(drill_latency(_run(est_settings, run, learnt)[1], run, h))
            found = [x for ok, x in lat if ok]
            entry["drill_detected"] = len(found)
            entry["drill_latency_median_ms"] = float(np.median(found)) * 1e3 if found else math.nan
            out[f"{name}, {'adapt' if adapt else 'fixed'}"] = entry
    return out


# ------------------------------------------------------------------------------------------- drift
def drift(axis: str, cal: BudgetCalibration, minutes: float = 10.0, change: float = 0.3,
          drill_seeds: Iterable[int] = range(1, 21), bench=None,
          cal_adapt: BudgetCalibration | None = None) -> dict[str, Any]:
    """The viscous friction ramping by ``change`` (a fraction) over ``minutes`` of reciprocating moves, then
    the drill at the final friction: both detectors, fixed and adaptive (alarms over the ramp, in its
    last minute, and the drill's detections and latency with what the ramp taught)."""
    from ballscrew_axis.presets import preset_parameters
    from ballscrew_axis.variables import DEFAULTS

    damping = float({**DEFAULTS, **preset_parameters(axis)}["damping"])
    seconds = minutes * 60.0
    base = MOTION_SCENARIOS[MOVES[axis]]
    ramp = replace(base, name=f"drift_{axis}", duration=seconds, seed=103,
                   plant={**base.plant, "damping_rate": damping * change / seconds})
    run = plant_columns(ramp, bench)
    drill = PAPER_SCENARIOS[DRILLS[axis]]
    final = {"damping": damping * (1.0 + change)}
    drills = [plant_columns(replace(drill, seed=s, plant={**drill.plant, **final}), bench) for s in drill_seeds]
    h = SAMPLE_TIME
    last = int(round((seconds - 60.0) / h))
    out: dict[str, Any] = {"axis": axis, "minutes": minutes, "change": change, "drill": DRILLS[axis],
                           "drill_seeds": list(drill_seeds)}
    for adapt in (False, True):
        for name, settings in detector_settings(cal_adapt or cal if adapt else cal, adapt).items():
            est_settings = ramp.estimator_parameters(settings)
            est, res = _run(est_settings, run, acknowledge=True)
            learnt = est.learnt() if adapt else None
            entry = {**motion_alarms(res.detections, run["plant.position_reference"], h),
                     "alarms": int(res.detections.size), "alarms_last_minute": int(np.sum(res.detections >= last))}
            if adapt:
                entry["learnt"] = list(est.adaptation)
            lat = [drill_latency(_run(est_settings, d, learnt)[1], d, h) for d in drills]
            found = [x for ok, x in lat if ok]
            entry["drill_detected"] = len(found)
            entry["drill_latency_median_ms"] = float(np.median(found)) * 1e3 if found else math.nan
            out[f"{name}, {'adapt' if adapt else 'fixed'}"] = entry
    return out


# ------------------------------------------------------------------------------------------ the study
def robustness(axes: Iterable[str] = ("x", "z"), hours: float = 300.0, hours_fixed: float = 2.0,
               out_dir: str | Path = "robustness", calibrations: str | Path | None = None,
               task_hours: float = 10.0, mismatches: Iterable[str] | None = None, motion: bool = True,
               drift_minutes: float = 10.0, scheduler: str | None = None, workers: int | None = None,
               serial: bool = False, progress: bool = True, budget: float = DEFAULT_BUDGET,
               build: str | None = None) -> dict[str, Any]:
    """The mismatch table for both detectors with and without the adaptation (see the module's text).

    Parameters
    ----------
    axes : iterable of str
        ``"x"``, ``"z"``.
    hours, hours_fixed : float
        Idle hours per mismatch with the adaptation, and with the fixed model.
    out_dir : path
        Where ``robustness_<axis>.jsonl`` (the idle tasks), ``budget_<axis>.json`` (a calibration made
        here) and ``robustness.json`` / ``.md`` go.
    calibrations : path, optional
        A folder with ``budget_<axis>.json`` and ``budget_adapt_<axis>.json`` (the nominal plant, the
        fixed and the adaptive detector); what is missing is calibrated here.
    task_hours : float
        Idle hours per task (one seed each).
    mismatches : iterable of str, optional
        Rows of :data:`MISMATCHES` (default: all).
    motion : bool
        Run the bench parts (strokes, reversals, drills) and the drift scenario.
    drift_minutes : float
        Length of the drift's ramp (0: no drift scenario).
    scheduler, workers, serial, progress, budget
        As for :func:`dobguard.studies.verify.verify_budget`.
    build : str, optional
        The FMUs' build for the bench parts (:class:`dobguard.bench.master.Bench`).

    Returns
    -------
    dict
        ``{"idle": ..., "motion": ..., "drift": ...}`` per axis (also written to ``robustness.json``).
    """
    if not hours >= 0 or not hours_fixed >= 0 or not task_hours > 0:
        raise BudgetError(f"hours must be >= 0 and task hours > 0, got {hours!r}, {hours_fixed!r}, {task_hours!r}")
    axes = list(axes)
    rows = list(mismatches or MISMATCHES)
    for m in rows:
        if m not in MISMATCHES:
            raise BudgetError(f"unknown mismatch '{m}'; known: {', '.join(MISMATCHES)}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    cals: dict[tuple, BudgetCalibration] = {}
    for axis in axes:
        for adapt, name in ((False, axis), (True, f"adapt_{axis}")):
            # each model its own calibration on the nominal plant (the adaptive one: calibrate --budget --adapt,
            # whose idle mean and paper thresholds are those of the adapted estimate)
            cal = load_calibration(name, calibrations) or load_calibration(name, out)
            if cal is None:
                if progress:
                    print(f"{axis}: no budget_{name}.json: calibrating {'the adaptive detector ' if adapt else ''}"
                          f"to {budget:g} false alarms per hour ...")
                cal = calibrate_budget(axis, budget, progress=progress, estimator=ADAPT if adapt else None)
                cal.save(out / f"budget_{name}.json")
            cals[axis, adapt] = cal
    path = out / "robustness.json"
    before = json.loads(path.read_text()) if path.exists() else {}
    result: dict[str, Any] = {axis: {"idle": {}, "motion": {}, "drift": None, **before.get(axis, {})}
                              for axis in axes}

    def save():
        every = {**before, **result}
        path.write_text(json.dumps(every, indent=1))
        (out / "robustness.md").write_text(table(every) + "\n")

    if motion:  # minutes on the bench first; the idle hours after (resumable)
        from ..bench.master import Bench

        with Bench(build=build) as bench:
            for axis in axes:
                for mismatch in rows:
                    if progress:
                        print(f"robustness: {axis}, {mismatch}: strokes, reversals and drills on the bench ...")
                    result[axis]["motion"][mismatch] = motion_row(axis, cals[axis, False], mismatch, bench=bench,
                                                                  cal_adapt=cals[axis, True])
                if drift_minutes > 0:
                    if progress:
                        print(f"robustness: {axis}: viscous friction +30 % over {drift_minutes:g} min ...")
                    result[axis]["drift"] = drift(axis, cals[axis, False], drift_minutes, bench=bench,
                                                  cal_adapt=cals[axis, True])
                save()
    tasks = idle_hours(axes, cals, out, hours, hours_fixed, task_hours, rows, scheduler, workers, serial, progress)
    for (axis, mismatch, adapt), done in tasks.items():
        h = float(sum(r["hours"] for r in done))
        # the paper rule as its own estimator where the tasks ran it (its tracked thresholds), else counted
        # on detector 1's estimates
        own = [r for r in done if "paper_rule" in r]
        paper = (rate(sum(r["paper_rule"] for r in own), float(sum(r["hours"] for r in own))) if own
                 else rate(sum(r["paper_budget"] for r in done), h))
        result[axis]["idle"][f"{mismatch}, {'adapt' if adapt else 'fixed'}"] = {
            "tasks": len(done), "detector 1": rate(sum(r["detector_1"] for r in done), h),
            "paper rule": {**paper, "tracked": bool(own)}}
    save()
    return result


def table(results: Mapping[str, Any]) -> str:
    """Markdown tables of :func:`robustness`'s result."""
    lines = []
    for axis, r in results.items():
        idle = {k: e for k, e in r["idle"].items() if e["detector 1"]["hours"] > 0}
        if idle:
            lines += [f"### {axis} axis: idle feeding", "",
                      "| plant vs model | model | detector 1 alarms (per hour, exact 95 %) | idle hours "
                      "| paper rule at the budget (per hour) |", "|---|---|---|---|---|"]
        for key, e in idle.items():
            mismatch, model = key.rsplit(", ", 1)
            d, p = e["detector 1"], e["paper rule"]
            # the tracked paper rule ran on part of the hours: say how many
            own = f", {p['hours']:.4g} h, tracked" if p.get("tracked") else ""
            lines.append(f"| {mismatch} | {model} | {d['counted']} ({d['per_hour']:.3g}, "
                         f"{d['per_hour_95'][0]:.3g}-{d['per_hour_95'][1]:.3g}) | {d['hours']:.4g} "
                         f"| {p['counted']} ({p['per_hour']:.3g}{own}) |")
        if r.get("motion"):
            lines += ["", f"### {axis} axis: moves and the drill on the bench", "",
                      "| plant vs model | detector, model | half-strokes with an alarm | reversals with an alarm "
                      "| drill detected | drill latency median [ms] | learning run's alarms |",
                      "|---|---|---|---|---|---|---|"]
            for mismatch, row in r["motion"].items():
                for key, e in row.items():
                    if not isinstance(e, dict) or "strokes" not in e:
                        continue
                    warm = e.get("warmup", {}).get("alarms", "-")
                    lines.append(f"| {mismatch} | {key} | {e['strokes_alarmed']}/{e['strokes']} "
                                 f"| {e['reversals_alarmed']}/{e['reversals']} "
                                 f"| {e['drill_detected']}/{len(row['drill_seeds'])} "
                                 f"| {e['drill_latency_median_ms']:.3f} | {warm} |")
        if r.get("drift"):
            d = r["drift"]
            lines += ["", f"### {axis} axis: viscous friction +{d['change'] * 100:g} % over {d['minutes']:g} min, "
                          "then the drill", "",
                      "| detector, model | alarms over the ramp | in its last minute | half-strokes with an alarm "
                      "| drill detected | drill latency median [ms] |", "|---|---|---|---|---|---|"]
            for key, e in d.items():
                if isinstance(e, dict) and "alarms" in e:
                    lines.append(f"| {key} | {e['alarms']} | {e['alarms_last_minute']} "
                                 f"| {e['strokes_alarmed']}/{e['strokes']} "
                                 f"| {e['drill_detected']}/{len(d.get('drill_seeds', range(20)))} "
                                 f"| {e['drill_latency_median_ms']:.3f} |")
        lines.append("")
    return "\n".join(lines)
