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

from dobguard.fmi.builds import DIST
from dobguard.build import ensure_built  # noqa: E402
from dobguard.studies.runner import StudySpec, run_study  # noqa: E402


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


def report_time(results: Path, n: int, tmp: Path) -> float:
    """Seconds of ``dobguard report`` on ``n`` rows made by repeating a results file's rows."""
    import csv

    from dobguard.studies.report import study_report

    rows = list(csv.DictReader(open(results, newline="")))
    big = tmp / f"rows{n}.csv"
    with open(big, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        for i in range(n):
            w.writerow({**rows[i % len(rows)], "id": f"{i:016x}"})
    t0 = time.perf_counter()
    study_report(big, tmp / f"report{n}")
    return time.perf_counter() - t0


def main() -> None:
    import argparse

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--study", default="small", help="a study of dobguard/data/studies (default small; "
                                                         "full: 2000 points, several minutes)")
    args = parser.parse_args()
    ensure_built(DIST)
    spec = StudySpec.from_toml(ROOT / "dobguard" / "data" / "studies" / f"{args.study}.toml")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        (t1, s1), (t2, s2) = rate(spec, 1, tmp), rate(spec, 2, tmp)
        results = next(tmp.glob("b2_*.csv"))
        reports = {n: report_time(results, n, tmp) for n in (2000, 20000)}
    n = len(spec.points())
    print(f"{spec.name} study ({n} points), with a fresh LocalCluster each: 1 worker {t1:6.1f} points/min, "
          f"2 workers {t2:6.1f} points/min, ratio {t2 / t1:.2f} (target >= 1.7)")
    print(f"same, on a running, warmed-up cluster            : 1 worker {s1:6.1f} points/min, "
          f"2 workers {s2:6.1f} points/min, ratio {s2 / s1:.2f}")
    print(f"dobguard report of 2000 rows: {reports[2000]:.2f} s, of 20000 rows: {reports[20000]:.2f} s (target < 5 s)")


if __name__ == "__main__":
    main()
