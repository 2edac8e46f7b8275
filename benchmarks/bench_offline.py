"""Idle hours per CPU-minute of the offline paths, side by side in one run: the fast-path plant
alone, and with the estimator's Python core (numpy) or its C core (dobguard.fmi.corelib), for
the paper's rule (detector 0) and detector 1 (the budget calibration's configuration).

Usage: ``python benchmarks/bench_offline.py [--minutes M]`` (idle minutes per path, default 10).
CPU time of this process (``time.process_time``), BLAS limited to one thread: the figure is per core.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
for folder in (ROOT, ROOT / "fmu_src", ROOT / "plant_models"):
    sys.path.insert(0, str(folder))

from threadpoolctl import threadpool_limits  # noqa: E402

from dobguard.detection.fastpath import FastIdle  # noqa: E402

GLR = {"detector": 1, "velocity_deadband": 0.02, "glr_sigma": 30.0, "glr_threshold": 7.0, "whiten_1": 0.9}


def rate(minutes: float, estimator: dict, native: bool | None, plant_only: bool = False) -> float:
    fast = FastIdle(axis="x", seed=1, estimator=estimator, native=native)
    n_total, chunk = int(minutes * 60 / 0.000125), 1 << 18
    t0 = time.process_time()
    done = 0
    while done < n_total:
        n = min(chunk, n_total - done)
        cur, pos = fast.chunk(n)
        if not plant_only:
            fast.est.run(cur, pos)
        done += n
    cpu = time.process_time() - t0
    return (n_total * 0.000125 / 3600.0) / (cpu / 60.0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=10.0)
    args = parser.parse_args()
    with threadpool_limits(limits=1, user_api="blas"):
        plant = rate(args.minutes, {}, False, plant_only=True)
        print(f"fast-path plant alone: {plant:.1f} idle h per CPU-minute")
        for label, est in (("detector 0 (paper rule)", {}), ("detector 1 (GLR bank)", GLR)):
            py = rate(args.minutes, est, False)
            c = rate(args.minutes, est, True)
            print(f"{label}: Python core {py:.1f}, C core {c:.1f} idle h per CPU-minute ({c / py:.1f}x)")


if __name__ == "__main__":
    main()
