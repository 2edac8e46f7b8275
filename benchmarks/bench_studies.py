"""Points per minute of the small study with 1 and 2 Dask workers, in one run.

Target on the 2-core reference machine: 2 workers >= 1.7x of 1.  Each run starts
its own LocalCluster (worker start-up and FMU loading included, as a user sees it).

Usage: ``python benchmarks/bench_studies.py``
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
for folder in (ROOT, ROOT / "fmu_src", ROOT / "plant_models"):
    sys.path.insert(0, str(folder))

from dobguard.build import DIST, ensure_built  # noqa: E402
from dobguard.studies import StudySpec, run_study  # noqa: E402


def rate(spec: StudySpec, workers: int, tmp: Path) -> float:
    out = tmp / f"w{workers}_{time.monotonic_ns()}.csv"
    t0 = time.perf_counter()
    run_study(spec, out, workers=workers, progress=False)
    return len(spec.points()) / (time.perf_counter() - t0) * 60.0


def main() -> None:
    ensure_built(DIST)
    spec = StudySpec.from_toml(ROOT / "dobguard" / "data" / "studies" / "small.toml")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        r1, r2 = rate(spec, 1, tmp), rate(spec, 2, tmp)
        r1b = rate(spec, 1, tmp)  # interleaved, against drift on a shared machine
    one = max(r1, r1b)
    print(f"small study ({len(spec.points())} points): 1 worker {one:6.1f} points/min, 2 workers {r2:6.1f} "
          f"points/min, ratio {r2 / one:.2f} (target >= 1.7)")


if __name__ == "__main__":
    main()
