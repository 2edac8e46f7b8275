"""Points per minute of what-if studies, this code beside a reference checkout, in one run.

Each study runs as ``dobguard study SPEC --out ...`` in a child process (wall time of the whole command:
the interpreter's start, the imports, the FMUs' loading, the calibrations and the points; the FMUs are
built before, into a dist folder per code), once per code and mode:

- this code in its default mode (serial or Dask, as it chooses for the study's size);
- this code with ``--serial``;
- the reference (``--baseline DIR``: a checkout of another commit, e.g. ``git worktree add /tmp/base
  36dff8f``) on Dask (its default) and with ``--serial``;

in ``--rounds`` interleaved rounds (the machine's speed drifts: compare within a round).

Then the rows of the two codes are compared, point by point (every output but ``wall_time``): the same
numbers, or the differences are listed.  ``dobguard report`` times of 2000 and 20 000 rows follow.

The studies: ``points`` (``benchmarks/studies/points.toml``: 1000 runs of the 0.55 s bench over five
configurations, what the target is about: at least 5,000 points per minute on 2 cores), and the shipped
examples ``small``, ``detectors``, ``tradeoff`` and (``--full``) ``full`` (2000 points, each its own
configuration: its calibration and orthant prediction dominate).

Usage: ``python benchmarks/bench_studies.py [--baseline DIR] [--studies points,small] [--full]``.
Prints figures; asserts nothing.
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _env(checkout: Path, dist: Path) -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(str(checkout / p) for p in ("", "fmu_src", "plant_models"))
    env["DOBGUARD_DIST"] = str(dist)
    env.pop("CI", None)
    return env


def _dobguard(checkout: Path, dist: Path, *args: str, cwd: Path) -> tuple[float, str]:
    """Wall seconds and output of ``dobguard ARGS`` run from ``checkout``'s sources."""
    code = "import sys; from dobguard.cli import main; sys.exit(main(sys.argv[1:]))"
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", code, *args], cwd=cwd, env=_env(checkout, dist),
                          capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(f"dobguard {' '.join(args)} ({checkout}) failed:\n{proc.stdout[-2000:]}{proc.stderr[-3000:]}")
    return wall, proc.stdout + proc.stderr


def _rows(path: Path) -> dict[str, dict]:
    with open(path, newline="") as fh:
        return {r["id"]: r for r in csv.DictReader(fh)}


def _compare(a: Path, b: Path) -> str:
    """The rows of two results files, point by point."""
    ra, rb = _rows(a), _rows(b)
    common = ra.keys() & rb.keys()
    diffs = []
    for i in sorted(common):
        for k, v in ra[i].items():
            if k in ("wall_time", "study") or k not in rb[i]:
                continue
            if v != rb[i][k]:
                try:
                    rel = abs(float(v) - float(rb[i][k])) / max(abs(float(v)), 1e-300)
                except ValueError:
                    rel = math.inf
                diffs.append((k, rel))
    if len(common) != len(ra) or len(common) != len(rb):
        return f"{len(common)} common points of {len(ra)} and {len(rb)}"
    if not diffs:
        return f"all {len(common)} points equal, every output"
    worst = {}
    for k, rel in diffs:
        worst[k] = max(worst.get(k, 0.0), rel)
    return f"{len(diffs)} values differ: " + ", ".join(f"{k} (rel. {r:.1e})" for k, r in worst.items())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline", type=Path, help="a checkout of the reference code (its own dist is built)")
    parser.add_argument("--studies", default="points,small,detectors,tradeoff",
                        help="comma-separated: points (the benchmark's), small, detectors, tradeoff, full")
    parser.add_argument("--full", action="store_true", help="add the full study (2000 points, minutes; one round)")
    parser.add_argument("--rounds", type=int, default=2, help="rounds of each study but full (default 2)")
    args = parser.parse_args()
    names = args.studies.split(",") + (["full"] if args.full else [])
    specs = {n: (ROOT / "benchmarks" / "studies" / f"{n}.toml" if n == "points" else
                 ROOT / "dobguard" / "data" / "studies" / f"{n}.toml") for n in names}
    codes = [("this code", ROOT, []), ("this code, --serial", ROOT, ["--serial"])]
    if args.baseline:
        codes += [("reference, Dask", args.baseline.resolve(), []),
                  ("reference, --serial", args.baseline.resolve(), ["--serial"])]
    print(f"{os.cpu_count()} cores; {', '.join(f'{label}: {path}' for label, path, _ in codes[:2])}")
    with tempfile.TemporaryDirectory(prefix="dobguard_bench_studies_") as tmp:
        tmp = Path(tmp)
        dists = {}
        for label, checkout, _ in codes:
            if checkout not in dists:
                dists[checkout] = tmp / f"dist{len(dists)}"
                _dobguard(checkout, dists[checkout], "build", cwd=tmp)  # not timed
        results: dict[tuple, Path] = {}
        for name in names:
            rounds = 1 if name == "full" else args.rounds  # the codes interleaved, round by round
            for r in range(rounds):
                for i, (label, checkout, extra) in enumerate(codes):
                    out = tmp / f"{name}_{i}_{r}.csv"  # a new file each run (an existing one would resume)
                    wall, text = _dobguard(checkout, dists[checkout], "study", str(specs[name]), "--out", str(out),
                                           *extra, cwd=tmp)
                    n_points = sum(1 for _ in open(out)) - 1
                    if checkout == ROOT:
                        mode = "serial" if extra or "of work: in this process" in text else "Dask"
                    else:
                        mode = "serial" if extra else "Dask"
                    results[(name, label)] = out
                    print(f"{name:10s} {n_points:5d} points  {label:22s} ({mode:6s}) round {r + 1}: {wall:7.1f} s "
                          f"wall, {n_points / wall * 60:8.0f} points/min", flush=True)
            if args.baseline:
                print(f"{'':10s} rows, this code vs the reference: "
                      f"{_compare(results[(name, 'this code')], results[(name, 'reference, --serial')])}", flush=True)
        sys.path[:0] = [str(ROOT), str(ROOT / "fmu_src"), str(ROOT / "plant_models")]
        from dobguard.studies.report import study_report

        source = results.get(("points", "this code")) or next(iter(results.values()))
        for n in (2000, 20000):
            big = tmp / f"report{n}.csv"
            rows = list(csv.DictReader(open(source, newline="")))
            with open(big, "w", newline="") as fh:
                w = csv.DictWriter(fh, fieldnames=list(rows[0]))
                w.writeheader()
                for i in range(n):
                    w.writerow({**rows[i % len(rows)], "id": f"{i:016x}"})
            t0 = time.perf_counter()
            study_report(big, tmp / f"report{n}")
            print(f"dobguard report of {n} rows: {time.perf_counter() - t0:.2f} s")


if __name__ == "__main__":
    main()
