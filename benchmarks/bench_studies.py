"""Points per minute of the small study with 1 and 2 Dask workers, in one run.

Target on the 2-core reference machine: 2 workers >= 1.7x of 1.  Reported twice:
with a fresh LocalCluster per run (start-up and FMU loading included, as a user
running one study sees it), and on an already running, warmed-up cluster (the
``--scheduler`` path: steady-state throughput).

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


def rate(spec: StudySpec, workers: int, tmp: Path) -> tuple[float, float]:
    """(points/min including the cluster's start-up, points/min on the running cluster)."""
    from distributed import LocalCluster

    n = len(spec.points())
    t0 = time.perf_counter()
    run_study(spec, tmp / f"a{workers}_{time.monotonic_ns()}.csv", workers=workers, progress=False)
    total = n / (time.perf_counter() - t0) * 60.0
    with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        # Warm the workers (imports, FMUs) with one study, then time a second one.
        run_study(spec, tmp / f"w{workers}_{time.monotonic_ns()}.csv", scheduler=cluster.scheduler_address,
                  progress=False)
        t0 = time.perf_counter()
        run_study(spec, tmp / f"b{workers}_{time.monotonic_ns()}.csv", scheduler=cluster.scheduler_address,
                  progress=False)
        steady = n / (time.perf_counter() - t0) * 60.0
    return total, steady


def main() -> None:
    ensure_built(DIST)
    spec = StudySpec.from_toml(ROOT / "dobguard" / "data" / "studies" / "small.toml")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        (t1, s1), (t2, s2) = rate(spec, 1, tmp), rate(spec, 2, tmp)
    n = len(spec.points())
    print(f"small study ({n} points), with a fresh LocalCluster each: 1 worker {t1:6.1f} points/min, "
          f"2 workers {t2:6.1f} points/min, ratio {t2 / t1:.2f} (target >= 1.7)")
    print(f"same, on a running, warmed-up cluster            : 1 worker {s1:6.1f} points/min, "
          f"2 workers {s2:6.1f} points/min, ratio {s2 / s1:.2f}")


if __name__ == "__main__":
    main()
