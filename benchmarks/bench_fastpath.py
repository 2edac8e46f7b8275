"""Simulated idle hours per wall minute on the fast path (target >= 10 on the 2-core machine).

Usage: ``python benchmarks/bench_fastpath.py [--hours H]``
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
for folder in (ROOT, ROOT / "fmu_src", ROOT / "plant_models"):
    sys.path.insert(0, str(folder))

from dobguard.detection.fastpath import FastIdle  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--hours", type=float, default=1.0)
    args = parser.parse_args()
    fast = FastIdle(seed=0)
    t0 = time.perf_counter()
    st = fast.run(args.hours)
    dt = time.perf_counter() - t0
    print(f"fast path: {st.hours():.2f} idle hours ({st.samples / 1e6:.1f} M samples) in {dt:.1f} s = "
          f"{st.hours() * 60 / dt:.1f} idle hours per wall minute (target >= 10); "
          f"{st.samples / dt / 1e6:.1f} M samples/s")


if __name__ == "__main__":
    main()
