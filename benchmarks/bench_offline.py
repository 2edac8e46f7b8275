"""Idle hours per CPU-minute of the offline paths, side by side in one run, for the paper's rule
(detector 0) and detector 1 (the budget calibration's configuration):

- Python: the fast-path plant in numpy/scipy and the estimator's Python core (vectorized);
- C estimator: the same plant, the estimator's C core over the arrays (``NativeEstimator.run``);
- C: generator, estimator and counters in C (``NativeIdle.count``: what ``idle_counts`` runs).

Both detectors with the settings of a budget calibration of x (``--calibration budget_x.json``, as
``dobguard calibrate --budget`` writes it; default: one made here first, 10 s) and the counters of
``dobguard verify-budget``: upcrossings of detector 1's directional statistic at 5, 5.25, ... sigma
and its threshold, the paper rule at the budget.

Usage: ``python benchmarks/bench_offline.py [--minutes M] [--commands] [--calibration FILE] [--paths c]``
(idle minutes per path and detector, default 10; ``--paths``: the paths to run, default all three).
CPU time of this process (``time.process_time``), BLAS limited to one thread: the figure is per core.
The counts of the paths are printed too: they are equal (the same bits).  ``--commands`` also times
``dobguard calibrate --budget`` (x) and ``dobguard replicate`` in child processes of this one: wall,
CPU (user + system of the child) and peak RSS.
"""

from __future__ import annotations

import argparse
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
for folder in (ROOT, ROOT / "fmu_src", ROOT / "plant_models"):
    sys.path.insert(0, str(folder))

from threadpoolctl import threadpool_limits  # noqa: E402

from dobguard.detection.budget import (BudgetCalibration, RuleCounter, UpcrossingCounter,  # noqa: E402
                                       calibrate_budget, directional)
from dobguard.detection.fastpath import FastIdle  # noqa: E402
from dobguard.studies.verify import levels_for  # noqa: E402

CHUNK = 1 << 18
#: samples left out at the start, as idle_counts does (the estimator's first 50 ms settle)
SKIP = 400


def rate(minutes: float, estimator: dict, path: str, levels: tuple, rules: tuple,
         deadband: float) -> tuple[float, list[int]]:
    """Idle hours per CPU-minute of one path, and its counts (levels, then rules)."""
    fast = FastIdle(axis="x", seed=1000, estimator=estimator, native=path != "python")
    n_total = int(minutes * 60 / 0.000125)
    t0 = time.process_time()
    if path == "c":
        c = fast._native.count(n_total, levels, rules, SKIP, deadband)
        counts = list(c.counts[:len(levels)]) + list(c.rule_counts[:len(rules)])
    else:
        if path == "c-estimator":
            fast._native = None  # the numpy generator, the C estimator
        up, counters = UpcrossingCounter(levels), [RuleCounter(*r) for r in rules]
        done = 0
        while done < n_total:
            n = min(CHUNK, n_total - done)
            res = fast.est.run(*fast.chunk(n))
            first = SKIP if done == 0 else 0
            up.add(directional(res.statistic[first:], res.velocity[first:], deadband))
            for r in counters:
                r.add(res.force_collision[first:])
            done += n
        counts = up.counts + [r.count for r in counters]
    cpu = time.process_time() - t0
    return (n_total * 0.000125 / 3600.0) / (cpu / 60.0), counts


def command(args: list[str]) -> tuple[float, float, float]:
    """Wall [s], CPU [s] and peak RSS [MB] of ``dobguard ARGS`` run as a child process."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "dobguard.cli", *args], check=True, stdout=subprocess.DEVNULL,
                   stderr=subprocess.DEVNULL)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu, after.ru_maxrss / 1024.0  # the largest child so far (kB on Linux)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=10.0)
    parser.add_argument("--commands", action="store_true", help="also time calibrate --budget and replicate")
    parser.add_argument("--calibration", type=Path, help="budget_x.json of calibrate --budget (default: made here)")
    parser.add_argument("--paths", default="python,c-estimator,c",
                        help="the paths to run, comma-separated (default: python,c-estimator,c)")
    args = parser.parse_args()
    paths = [p for p in args.paths.split(",") if p]
    if not paths or set(paths) - {"python", "c-estimator", "c"}:
        parser.error(f"--paths: python, c-estimator and c, got {args.paths!r}")
    if args.calibration is not None:
        cal = BudgetCalibration.load(args.calibration)
    else:
        print("calibrating x to one false alarm per 1000 h (dobguard calibrate --budget) ...")
        cal = calibrate_budget("x")
    pr = cal.paper_rule
    rules = ((pr["threshold"], pr["threshold_lower"], int(pr["consecutive"])),)
    levels = tuple(levels_for(cal))
    if args.commands:
        with tempfile.TemporaryDirectory() as tmp:
            for label, cmd in (("calibrate --budget (x)", ["calibrate", "--budget", "0.001", "--axis", "x",
                                                           "--out", f"{tmp}/budget_x.json"]),
                               ("replicate", ["replicate", "--out", f"{tmp}/replication"])):
                wall, cpu, peak = command(cmd)
                print(f"dobguard {label}: {wall:.1f} s wall, {cpu:.1f} s CPU, peak RSS {peak:.0f} MB (largest child so far)")
    with threadpool_limits(limits=1, user_api="blas"):
        for label, est in (("detector 0 (paper rule at the budget)", cal.paper_parameters()),
                           ("detector 1 (GLR bank at the budget)", cal.glr_parameters())):
            rates = {path: rate(args.minutes, est, path, levels, rules, cal.velocity_deadband)
                     for path in paths}
            same = len({tuple(c) for _, c in rates.values()}) == 1
            ratio = (f"; C/Python {rates['c'][0] / rates['python'][0]:.1f}x" if {"c", "python"} <= rates.keys()
                     else "")
            print(f"{label}: " + ", ".join(f"{p} {r:.1f}" for p, (r, _) in rates.items())
                  + f" idle h per CPU-minute{ratio}; "
                  + f"counts {'equal' if same else 'DIFFER'}: {next(iter(rates.values()))[1]}")


if __name__ == "__main__":
    main()
