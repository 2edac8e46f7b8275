"""The false-alarm budget counted: both detectors over many idle hours on seeds the calibration never used.

:func:`verify_budget` splits the hours into tasks of ``task_hours`` idle hours, each an independent
fast-path run (:func:`dobguard.detection.budget.idle_counts`: generator, estimator and counters in C
where a compiler is found) with its own seed from :data:`SEED_BASE` (the calibration's seeds are
1 to 4), and runs them on Dask (a LocalCluster by default, or a scheduler's address).  Each finished
task is one line of ``verify_<axis>.jsonl`` in the output folder: a run stopped (Ctrl-C, a lost
machine) resumes where it was, and a longer run adds tasks to a shorter one's.

Counted per axis, with the exact (Garwood) Poisson 95 % interval of each rate:

- detector 1 at its calibrated threshold: the estimator's own detections (the FMU's alarms), and the
  tail model's prediction for these hours beside them;
- the directional statistic's alarms at every level from 5 sigma up to the threshold, against the
  tail model (its extrapolation checked where it is extrapolated);
- the paper's rule at the budget (detector 0's thresholds ``mu +- k sigma``, 3 samples) on the same
  estimates, against the budget.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Iterable, Mapping

import numpy as np

from ..detection.budget import DEFAULT_BUDGET, BudgetCalibration, BudgetError, calibrate_budget, idle_counts

#: The first seed of the verification's tasks (the calibration's are 1..4; one seed per task).
SEED_BASE = 1000
#: Levels [innovation sigmas] counted below the threshold.
LEVEL_STEP, LOWEST_LEVEL = 0.25, 5.0


def poisson_interval(count: int, confidence: float = 0.95) -> tuple[float, float]:
    """The exact (Garwood) two-sided interval of a Poisson mean from one count: ``(lower, upper)``.

    lower = chi2.ppf(a/2, 2k) / 2 (0 for k = 0), upper = chi2.ppf(1 - a/2, 2k + 2) / 2.
    """
    from scipy.stats import chi2

    a = 1.0 - confidence
    lower = 0.0 if count == 0 else float(chi2.ppf(a / 2, 2 * count)) / 2
    return lower, float(chi2.ppf(1 - a / 2, 2 * count + 2)) / 2


def levels_for(cal: BudgetCalibration) -> list[float]:
    """5 sigma, 5.25, ... below the threshold, then the threshold itself."""
    top = cal.glr_threshold
    n = int(math.floor((top - LOWEST_LEVEL) / LEVEL_STEP + 1e-9)) + 1 if top > LOWEST_LEVEL else 0
    levels = [LOWEST_LEVEL + i * LEVEL_STEP for i in range(n)]
    return [u for u in levels if u < top - 1e-9] + [top]


def verify_task(axis: str, calibration: Mapping[str, Any], hours: float, seed: int) -> dict[str, Any]:
    """One task: ``hours`` of idle cruise on ``seed``, counted (a JSON-able row)."""
    cal = BudgetCalibration(**{**calibration, "tail": _tail(calibration["tail"])})
    pr = cal.paper_rule
    c = idle_counts(axis, cal.glr_parameters(), hours, levels_for(cal), seed,
                    rules={"paper_budget": (pr["threshold"], pr["threshold_lower"], int(pr["consecutive"]))})
    h = cal.sample_time
    return {"seed": seed, "hours": c.samples * h / 3600.0, "levels": list(c.levels), "counts": list(c.counts),
            "detections": int(c.detections), "paper_budget": int(c.rule_counts["paper_budget"])}


def _tail(t):
    from ..detection.budget import TailModel

    return t if isinstance(t, TailModel) else TailModel(**t)


def load_calibration(axis: str, folder: str | Path | None) -> BudgetCalibration | None:
    """``budget_<axis>.json`` in ``folder`` (``dobguard calibrate --budget --out`` or replicate's
    detectors folder), or None where there is none."""
    if folder is None:
        return None
    path = Path(folder) / f"budget_{axis}.json"
    return BudgetCalibration.load(path) if path.is_file() else None


def verify_budget(axes: Iterable[str] = ("x", "z"), hours: float = 3000.0, out_dir: str | Path = "verify",
                  calibrations: str | Path | None = None, task_hours: float = 10.0, scheduler: str | None = None,
                  workers: int | None = None, serial: bool = False, progress: bool = True,
                  budget: float = DEFAULT_BUDGET) -> dict[str, dict[str, Any]]:
    """Count both detectors' alarms over ``hours`` idle hours per axis (see the module's text).

    Parameters
    ----------
    axes : iterable of str
        ``"x"``, ``"z"``.
    hours : float
        Idle hours per axis (whole tasks: rounded up to ``task_hours``).
    out_dir : path
        Where ``verify_<axis>.jsonl`` (the tasks), ``budget_<axis>.json`` (a calibration made here)
        and ``verify_budget.json`` / ``.md`` (the summary) go.
    calibrations : path, optional
        A folder with ``budget_<axis>.json``; an axis without one is calibrated here first.
    task_hours : float
        Idle hours per task (one seed each).
    scheduler, workers, serial
        A Dask scheduler's address; the LocalCluster's worker processes; or no Dask at all.
    progress : bool
        A bar over the tasks.

    Returns
    -------
    dict
        Per axis, :func:`summary`'s result.
    """
    from .runner import map_on_dask

    if not hours > 0 or not task_hours > 0:
        raise BudgetError(f"hours and task hours must be positive, got {hours!r} and {task_hours!r}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    n_tasks = int(math.ceil(hours / task_hours - 1e-9))
    results: dict[str, dict[str, Any]] = {}
    cals: dict[str, BudgetCalibration] = {}
    for axis in axes:
        cal = load_calibration(axis, calibrations) or load_calibration(axis, out)
        if cal is None:
            if progress:
                print(f"{axis}: no budget_{axis}.json: calibrating to {budget:g} false alarms per hour ...")
            cal = calibrate_budget(axis, budget, progress=progress)
            cal.save(out / f"budget_{axis}.json")
        cals[axis] = cal
    done = {}
    for axis in cals:
        path = out / f"verify_{axis}.jsonl"
        rows = [json.loads(line) for line in path.read_text().splitlines() if line.strip()] if path.exists() else []
        done[axis] = {r["seed"]: r for r in rows}
    plain = {axis: _plain(cal) for axis, cal in cals.items()}
    # the axes' tasks interleaved, in seed order: a run stopped early has counted every axis as far
    todo = [(axis, plain[axis], task_hours, SEED_BASE + i) for i in range(n_tasks) for axis in cals
            if SEED_BASE + i not in done[axis]]
    files = {axis: open(out / f"verify_{axis}.jsonl", "a") for axis in cals}
    bar = None
    if progress:
        from tqdm import tqdm

        total = n_tasks * len(cals)
        bar = tqdm(total=total * task_hours, initial=(total - len(todo)) * task_hours, desc="verify-budget",
                   bar_format="{l_bar}{bar}| {n:.0f}/{total:.0f} idle h [{elapsed}<{remaining}]")

    def write(row):
        axis = row["axis"]
        files[axis].write(json.dumps(row) + "\n")
        files[axis].flush()
        done[axis][row["seed"]] = row
        if bar is not None:
            bar.update(task_hours)

    try:
        if serial or len(todo) <= 1:
            for args in todo:
                write(_task(*args))
        else:
            map_on_dask(_task, todo, write, scheduler, workers)
    finally:
        for fh in files.values():
            fh.close()
        if bar is not None:
            bar.close()
    for axis, cal in cals.items():
        rows = [done[axis][SEED_BASE + i] for i in range(n_tasks)]
        results[axis] = summary(cal, rows)
    # the summary of every axis counted here so far (a call for one axis keeps the other's)
    path = out / "verify_budget.json"
    every = {**(json.loads(path.read_text()) if path.exists() else {}), **results}
    path.write_text(json.dumps(every, indent=1))
    (out / "verify_budget.md").write_text(table(every) + "\n")
    return results


def _task(axis, calibration, hours, seed):
    return {"axis": axis, **verify_task(axis, calibration, hours, seed)}


def _plain(cal: BudgetCalibration) -> dict[str, Any]:
    from dataclasses import asdict

    return asdict(cal)


def summary(cal: BudgetCalibration, rows: list[dict[str, Any]]) -> dict[str, Any]:
    """The counts of ``rows`` (tasks) summed, each with its rate, exact 95 % interval and prediction."""
    hours = float(sum(r["hours"] for r in rows))
    levels = rows[0]["levels"] if rows else levels_for(cal)

    def entry(count: int, predicted_per_hour: float) -> dict[str, Any]:
        lo, hi = poisson_interval(count)
        return {"counted": int(count), "per_hour": count / hours, "per_hour_95": [lo / hours, hi / hours],
                "predicted_per_hour": predicted_per_hour, "predicted": predicted_per_hour * hours}

    counts = np.sum([r["counts"] for r in rows], axis=0) if rows else np.zeros(len(levels), int)
    seeds = [r["seed"] for r in rows]
    return {"axis": cal.axis, "hours": hours, "tasks": len(rows), "seeds": [min(seeds), max(seeds)] if seeds else [],
            "budget": cal.budget, "glr_threshold": cal.glr_threshold,
            "detector_1": entry(sum(r["detections"] for r in rows), cal.tail.rate(cal.glr_threshold)),
            "paper_budget": {**entry(sum(r["paper_budget"] for r in rows), cal.budget),
                             "k": cal.paper_rule["k"]},
            "levels": [{"level": float(u), **entry(int(c), cal.tail.rate(float(u)))}
                       for u, c in zip(levels, counts)]}


def table(results: Mapping[str, Mapping[str, Any]]) -> str:
    """A Markdown table of :func:`verify_budget`'s result."""
    lines = ["| axis | what | idle hours | counted | per hour (exact 95 %) | predicted per hour |",
             "|---|---|---|---|---|---|"]

    def row(axis, what, hours, e):
        lo, hi = e["per_hour_95"]
        return (f"| {axis} | {what} | {hours:.4g} | {e['counted']} | {e['per_hour']:.3g} ({lo:.3g}-{hi:.3g}) "
                f"| {e['predicted_per_hour']:.3g} |")

    for axis, r in results.items():
        lines.append(row(axis, f"detector 1 at {r['glr_threshold']:.3f} sigma (its alarms)", r["hours"],
                         r["detector_1"]))
        lines.append(row(axis, f"paper rule at the budget (k = {r['paper_budget']['k']:.3f})", r["hours"],
                         r["paper_budget"]))
        for e in r["levels"]:
            lines.append(row(axis, f"statistic beyond {e['level']:.3f} sigma", r["hours"], e))
    return "\n".join(lines)
