"""What a host's communication step costs: the estimator stepped at 0.125 to 2 ms, calibrated at each.

A toolchain steps the estimator FMU at the rate of the rest of its model (1 ms is common).  With
``input_interpolation = 1`` (the default) each sample inside a step sees its inputs on the line
through the last two communication points, one host step late
(:meth:`collision_estimator.CollisionEstimator.host_step`).  For each step H this module
calibrates detector 1 to a false-alarm budget for an estimator stepped at H (the fast path's
idle cruise reconstructed as the FMU does, :func:`dobguard.detection.budget.calibrate_budget`),
then runs the collision tests and the moves without collision on the bench with the
estimator stepped at H (the plant at every sample).

Latency here is what the host sees: from the first contact to the first communication point
at which the FMU's ``collision`` output is true (``detection_time`` is the detecting sample's
own time, earlier by up to a host step and by the reconstruction's H - h delay).
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import replace
from pathlib import Path
from typing import Iterable

import numpy as np

#: The host steps of the study [s]: the paper's 8 kHz and the rates toolchains run at.
HOST_STEPS = (0.000125, 0.00025, 0.0005, 0.001, 0.002)
#: The moves without a collision: full strokes with start and stop, and reversals.
MOVES = ("idle_x", "idle_z", "reversals_x", "reversals_z")
#: Both detectors at the budget: detector 1, and the paper's rule at its k for the budget.
DETECTORS = ("glr", "paper")


def _seen_latency(result: np.ndarray) -> tuple[bool, float]:
    """(alarmed, ms from the first contact to the first row the host reads the alarm in; < 0: before it)."""
    contact = np.flatnonzero(result["plant.contact"])
    alarm = np.flatnonzero(result["estimator.collision"])
    if contact.size == 0:
        raise ValueError("the run has no contact")
    if alarm.size == 0:
        return False, math.nan
    return True, float(result["time"][alarm[0]] - result["time"][contact[0]]) * 1e3


#: How the estimator meets a slower host: ``"foh"`` keeps its 8 kHz filters and reconstructs the
#: samples inside a step (``input_interpolation = 1``); ``"rate"`` runs the DOB at the host's rate
#: (``sample_time = H``, ``cutoff = min(1500, RATE_CUTOFF_TIMES_STEP / H)`` rad/s).
MODES = ("foh", "rate")
RATE_CUTOFF_TIMES_STEP = 0.9


#: The largest host step at which detector 1 held its budget (the DOB at the host's rate; measured
#: by :func:`host_step_study`: at 0.5 ms 10 of 40 moves alarmed).  Above it the budget calibration
#: writes the paper's rule at the budget.
GLR_MAX_HOST_STEP = 0.00025


def default_mode(step: float, detector_1: bool) -> str:
    """How to meet a host at ``step`` by default (measured by :func:`host_step_study`): detector 1
    needs the DOB at the host's rate (its whitening does not survive the first-order hold); the
    paper's rule keeps the 8 kHz filters with the first-order hold up to 1 ms, and runs at the
    host's rate above."""
    if detector_1 and step <= GLR_MAX_HOST_STEP + 1e-12:
        return "rate"
    return "rate" if step > 0.001 + 1e-12 else "foh"


def mode_parameters(mode: str, step: float) -> dict:
    """Estimator start values of ``mode`` at host step ``step`` (none at the drive's own rate)."""
    if mode == "foh" or abs(step - 0.000125) < 1e-12:
        return {}
    if mode == "rate":
        return {"sample_time": step, "cutoff": min(1500.0, RATE_CUTOFF_TIMES_STEP / step)}
    raise ValueError(f"unknown mode {mode!r}; known: {', '.join(MODES)}")


def score(latencies_ms) -> dict:
    """Detections, alarms before the contact, median and worst latency [ms] of one test's alarmed runs
    (an alarm before the contact is a false alarm that latched, not a detection)."""
    lat = np.asarray(latencies_ms, dtype=float)
    hits = lat[lat >= 0.0]
    return {"detected": int(hits.size), "alarmed_before_contact": int((lat < 0.0).sum()),
            "median_ms": float(np.median(hits)) if hits.size else math.nan,
            "worst_ms": float(hits.max()) if hits.size else math.nan}


def host_step_study(steps: Iterable[float] = HOST_STEPS, seeds: Iterable[int] = range(1, 21),
                    motion_seeds: Iterable[int] = range(1, 11), budget: float = 1e-3, hours: float = 0.25,
                    build: str | None = None, out: str | Path | None = None, progress: bool = True,
                    modes: Iterable[str] = MODES) -> list[dict]:
    """Run the study; one row per host step (and write them as JSON to ``out``).

    Parameters
    ----------
    steps : iterable of float
        Host steps [s], whole multiples of the sample time.
    seeds : iterable of int
        Noise seeds of each collision test (the 7 mm drill on x, the long 3 mm drill on z).
    motion_seeds : iterable of int
        Seeds of each move without collision (:data:`MOVES`).
    budget : float
        False alarms per idle hour detector 1 is calibrated to.
    hours : float
        Idle hours of the budget's tail fit (its independent check runs twice as long); with the
        DOB at the host's rate ``H/h`` times as many (as many estimator samples).
    build : str, optional
        FMU build of the bench (default: native where a C compiler is found).
    out : path, optional
        JSON file for the rows.
    progress : bool
        A tqdm bar over the bench runs, and a line per calibration.
    modes : iterable of str
        :data:`MODES` to run at each step above the sample time.

    Returns
    -------
    list of dict
        Per step: ``step_ms``, per axis the idle sigma of F_col^ [N], ``glr_threshold``
        [sigma], the check's idle hours and alarms, and for each test the detections,
        the host-seen latencies [ms] and the alarms in the moves.
    """
    from tqdm import tqdm

    from ..bench.master import Bench
    from ..bench.scenarios import MOTION_SCENARIOS, PAPER_SCENARIOS
    from ..build import ensure_built
    from ..fmi.builds import DIST
    from .budget import calibrate_budget

    steps, seeds, motion_seeds = [float(s) for s in steps], list(seeds), list(motion_seeds)
    ensure_built(DIST, build)
    say = print if progress else (lambda *a, **k: None)
    scenarios = {**PAPER_SCENARIOS, **MOTION_SCENARIOS}
    rows = []
    t_start = time.process_time()
    with Bench(None, None, build) as bench:
        cases = [(step, mode) for step in steps for mode in (list(modes) if abs(step - 0.000125) > 1e-12
                                                             else ["foh"])]
        for step, mode in cases:
            row: dict = {"step_ms": step * 1e3, "mode": mode, "axes": {}, "tests": {}, "moves": {}}
            params = {}
            for axis in ("x", "z"):
                say(f"H = {step * 1e3:g} ms ({mode}), {axis}: detector 1 calibrated to {budget:g} per hour "
                    f"at this step ...")
                # the DOB at the host's rate has step/h times fewer samples an hour: as many hours more
                scale = step / 0.000125 if mode == "rate" else 1.0
                bc = calibrate_budget(axis, budget, fit_hours=hours * scale, check_hours=2 * hours * scale,
                                      estimator=mode_parameters(mode, step),
                                      host_step=None if abs(step - 0.000125) < 1e-12 else step)
                params[("glr", axis)] = bc.glr_parameters()
                params[("paper", axis)] = bc.paper_parameters()
                chk = bc.runs["check"]
                row["axes"][axis] = {"idle_sigma": bc.paper_rule["std"], "glr_sigma": bc.glr_sigma,
                                     "glr_threshold": bc.glr_threshold, "paper_k": bc.paper_rule["k"],
                                     "check_hours": chk["hours"],
                                     "check_alarms": {"glr": chk["glr_count"],
                                                      "paper": chk["paper_counts"]["paper_budget"]}}
            jobs = [(det, name, seed) for det in DETECTORS for name in ("drill_7mm_x", "long_drill_3mm_z")
                    for seed in seeds]
            jobs += [(det, name, seed) for det in DETECTORS for name in MOVES for seed in motion_seeds]
            bar = tqdm(jobs, desc=f"H = {step * 1e3:g} ms ({mode})", unit="run", disable=not progress, leave=False)
            for det, name, seed in bar:
                sc = replace(scenarios[name].with_seed(seed), estimator_step=step)
                r = bench.run(sc, params[(det, sc.axis)])
                if name in MOVES:
                    row["moves"].setdefault(det, {}).setdefault(name, []).append(int(np.count_nonzero(
                        np.diff(r["estimator.collision"].astype(np.int8)) == 1) + int(r["estimator.collision"][0])))
                else:
                    alarmed, latency = _seen_latency(r)
                    t = row["tests"].setdefault(det, {}).setdefault(name, {"runs": 0, "latencies_ms": []})
                    t["runs"] += 1
                    if alarmed:
                        t["latencies_ms"].append(latency)
            for per in row["tests"].values():
                for t in per.values():
                    t.update(score(t["latencies_ms"]))
            rows.append(row)
            if out is not None:  # after every row: a long study keeps what it measured
                out = Path(out)
                out.parent.mkdir(parents=True, exist_ok=True)
                out.write_text(json.dumps({"budget": budget, "hours": hours, "seeds": len(seeds),
                                           "motion_seeds": len(motion_seeds),
                                           "cpu_seconds": time.process_time() - t_start, "rows": rows}, indent=1))
            say("\n".join(table([row]).splitlines()[2:]))
    return rows


def table(rows: list[dict]) -> str:
    """The study as a Markdown table: a line per host step, estimator configuration and detector."""
    lines = ["| host step | estimator | detector at the budget | idle sigma x / z [N] | threshold x / z | "
             "7 mm drill, x: detected, median [worst] ms | z drill: detected, median [worst] ms | "
             "moves with an alarm | idle check: alarms in hours |", "|---|---|---|---|---|---|---|---|---|"]
    how = {"foh": "8 kHz, first-order hold", "rate": "DOB at the host's rate"}
    for r in rows:
        ax = r["axes"]
        for det in DETECTORS:
            if det not in r["tests"]:
                continue
            te = r["tests"][det]
            moves = sum(sum(1 for a in v if a) for v in r["moves"][det].values())
            runs = sum(len(v) for v in r["moves"][det].values())

            def cell(name):
                t = te[name]
                text = (f"{t['detected']}/{t['runs']}, {t['median_ms']:.2f} [{t['worst_ms']:.2f}]" if t["detected"]
                        else f"0/{t['runs']}")
                early = t["alarmed_before_contact"]
                return text + (f"; {early} alarmed before contact" if early else "")
            thr = (f"{ax['x']['glr_threshold']:.2f} / {ax['z']['glr_threshold']:.2f} sigma" if det == "glr"
                   else f"k = {ax['x']['paper_k']:.2f} / {ax['z']['paper_k']:.2f}")
            alarms = ax["x"]["check_alarms"][det] + ax["z"]["check_alarms"][det]
            lines.append(f"| {r['step_ms']:g} ms | {how[r['mode']]} | {'detector 1' if det == 'glr' else 'paper rule'} "
                         f"| {ax['x']['idle_sigma']:.1f} / {ax['z']['idle_sigma']:.1f} | {thr} | "
                         f"{cell('drill_7mm_x')} | {cell('long_drill_3mm_z')} | {moves}/{runs} | {alarms} in "
                         f"{ax['x']['check_hours'] + ax['z']['check_hours']:.2f} h |")
    return "\n".join(lines)
