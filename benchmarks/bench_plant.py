"""Plant speed: core steps/s and steps/s through an FMPy FMU2Slave loop.

Prints figures; asserts nothing.  Target on the 2-core reference machine: core
>= 150 k steps/s with the default substeps.

Usage: ``python benchmarks/bench_plant.py``
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
for folder in (ROOT, ROOT / "plant_models", ROOT / "fmu_src"):
    sys.path.insert(0, str(folder))

from ballscrew_axis import IMPACTS, BallScrewAxis  # noqa: E402


def core_rate(n: int, **params) -> float:
    best = float("inf")
    for _ in range(3):
        ax = BallScrewAxis(**params)
        step = ax.step
        t0 = time.perf_counter()
        for _ in range(n):
            step(False)
        best = min(best, time.perf_counter() - t0)
    return n / best


def fmu_rate(n: int) -> float:
    from dobguard.fmi.builds import build
    from dobguard.fmi.fmurun import FmuInstance, run_plant_fmu

    fmu = FmuInstance(build("BallScrewAxis", ROOT / "dist"), "bench")
    try:
        best = float("inf")
        for _ in range(2):
            t0 = time.perf_counter()
            run_plant_fmu(fmu, n)
            best = min(best, time.perf_counter() - t0)
    finally:
        fmu.close()
    return n / best


def main() -> None:
    n = 40_000
    substeps = BallScrewAxis().p["substeps"]
    print(f"plant core, x idle feed, {substeps} substeps      : {core_rate(n) / 1e3:6.1f} k steps/s (target >= 150)")
    print(f"plant core, tool-contact model on, {substeps} substeps:{core_rate(n, **IMPACTS['drill_7mm_x']) / 1e3:6.1f} k steps/s")
    print(f"plant core, two-mass mode, {substeps} substeps     : {core_rate(n, two_mass=True) / 1e3:6.1f} k steps/s")
    print(f"plant FMU via FMPy (doStep + 8 reals + 3 booleans a step): {fmu_rate(n) / 1e3:6.1f} k steps/s")


if __name__ == "__main__":
    main()
