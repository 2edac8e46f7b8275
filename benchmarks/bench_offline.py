"""Idle hours per CPU-minute of the offline paths, side by side in one run, for the paper's rule
(detector 0) and detector 1 (the budget calibration's configuration):

- Python: the fast-path plant in numpy/scipy and the estimator's Python core (vectorized);
- C estimator: the same plant, the estimator's C core over the arrays (``NativeEstimator.run``);
- C: generator, estimator and counters in C (``NativeIdle.count``: what ``idle_counts`` runs).

Usage: ``python benchmarks/bench_offline.py [--minutes M] [--commands]`` (idle minutes per path and
detector, default 10). CPU time of this process (``time.process_time``), BLAS limited to one
thread: the figure is per core.  The counts of the paths are printed too: they are equal (the
same bits).  ``--commands`` also times ``dobguard calibrate --budget`` (x) and ``dobguard
replicate`` in child processes of this one: wall, CPU (user + system of the child) and peak RSS.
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

from dobguard.detection.budget import RuleCounter, UpcrossingCounter, directional  # noqa: E402
from dobguard.detection.fastpath import FastIdle  # noqa: E402

#: detector 1 as calibrate --budget writes it for x (whitening AR(12), threshold at 1/1000 h)
GLR = {"detector": 1, "velocity_deadband": 0.02, "glr_mean": -14.7, "glr_sigma": 35.0, "glr_threshold": 6.9,
       "whiten_1": 0.9, "whiten_2": -0.2, "whiten_3": 0.05}
LEVELS = (3.5, 4.0, 4.5, 5.0, 5.5)
RULES = ((320.0, -350.0, 3),)
CHUNK = 1 << 18


def rate(minutes: float, estimator: dict, path: str) -> tuple[float, list[int]]:
    """Idle hours per CPU-minute of one path, and its counts (levels, then rules)."""
    fast = FastIdle(axis="x", seed=1, estimator=estimator, native=path != "python")
    n_total = int(minutes * 60 / 0.000125)
    t0 = time.process_time()
    if path == "c":
        c = fast._native.count(n_total, LEVELS, RULES, 0, GLR["velocity_deadband"])
        counts = list(c.counts[:len(LEVELS)]) + list(c.rule_counts[:len(RULES)])
    else:
        if path == "c-estimator":
            fast._native = None  # the numpy generator, the C estimator
        up, rules = UpcrossingCounter(LEVELS), [RuleCounter(*r) for r in RULES]
        done = 0
        while done < n_total:
            n = min(CHUNK, n_total - done)
            res = fast.est.run(*fast.chunk(n))
            up.add(directional(res.statistic, res.velocity, GLR["velocity_deadband"]))
            for r in rules:
                r.add(res.force_collision)
            done += n
        counts = up.counts + [r.count for r in rules]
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
    args = parser.parse_args()
    if args.commands:
        with tempfile.TemporaryDirectory() as tmp:
            for label, cmd in (("calibrate --budget (x)", ["calibrate", "--budget", "0.001", "--axis", "x",
                                                           "--out", f"{tmp}/budget_x.json"]),
                               ("replicate", ["replicate", "--out", f"{tmp}/replication"])):
                wall, cpu, peak = command(cmd)
                print(f"dobguard {label}: {wall:.1f} s wall, {cpu:.1f} s CPU, peak RSS {peak:.0f} MB (largest child so far)")
    with threadpool_limits(limits=1, user_api="blas"):
        for label, est in (("detector 0 (paper rule)", {}), ("detector 1 (GLR bank)", GLR)):
            rates = {path: rate(args.minutes, est, path) for path in ("python", "c-estimator", "c")}
            same = len({tuple(c) for _, c in rates.values()}) == 1
            print(f"{label}: " + ", ".join(f"{p} {r:.1f}" for p, (r, _) in rates.items())
                  + f" idle h per CPU-minute; C/Python {rates['c'][0] / rates['python'][0]:.1f}x; "
                  + f"counts {'equal' if same else 'DIFFER'}: {rates['c'][1]}")


if __name__ == "__main__":
    main()
