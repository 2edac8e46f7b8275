"""Replay throughput from CSV and Parquet, and peak memory for a one-hour trace.

Prints figures; asserts nothing.  Target on the 2-core reference machine:
>= 2 M rows/s from Parquet (the estimator itself runs at ~25 M samples/s).

Usage: ``python benchmarks/bench_replay.py [--hours H]``
"""

from __future__ import annotations

import argparse
import resource
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
for folder in (ROOT, ROOT / "fmu_src", ROOT / "plant_models"):
    sys.path.insert(0, str(folder))

from dobguard.traces.replay import replay  # noqa: E402
from dobguard.traces.reader import TraceSpec  # noqa: E402

H = 0.000125


def synthetic(k: np.ndarray, rng) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Idle reciprocation at 0.8 m/s with noisy current (a plausible servo trace)."""
    return k * H, 2.0 + rng.normal(0, 0.3, k.size), np.abs(k % 16000 - 8000) * 1e-4


def write_parquet(path: Path, n: int, block: int = 1 << 20) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq
    rng = np.random.default_rng(0)
    with pq.ParquetWriter(path, pa.schema([("time", pa.float64()), ("current_ref", pa.float64()),
                                           ("position", pa.float64())])) as w:
        for k0 in range(0, n, block):
            t, c, p = synthetic(np.arange(k0, min(n, k0 + block)), rng)
            w.write_table(pa.table({"time": t, "current_ref": c, "position": p}))


def write_csv(path: Path, n: int, block: int = 500_000) -> None:
    rng = np.random.default_rng(0)
    with open(path, "w") as fh:
        fh.write("time,current_ref,position\n")
        for k0 in range(0, n, block):
            t, c, p = synthetic(np.arange(k0, min(n, k0 + block)), rng)
            np.savetxt(fh, np.column_stack([t, c, p]), delimiter=",", fmt=["%.6f", "%.5f", "%.6f"])


def timed(spec: TraceSpec, out: Path) -> tuple[float, int, float]:
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    t0 = time.perf_counter()
    res = replay(spec, out)
    dt = time.perf_counter() - t0
    return res.rows / dt, res.rows, (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - rss0) / 1024


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--hours", type=float, default=1.0)
    args = parser.parse_args()
    n_hour = int(args.hours * 3600 / H)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        from collision_estimator import CollisionEstimator
        CollisionEstimator().run([0.0, 0.0], [0.0, 0.0])  # imports before the memory baseline
        import pyarrow.parquet  # noqa: F401
        rss_base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        write_csv(tmp / "t.csv", 1_000_000)
        rate, rows, _ = timed(TraceSpec(tmp / "t.csv", rate_tolerance=0.05), tmp / "o.parquet")
        print(f"CSV -> Parquet, {rows / 1e6:.0f} M rows     : {rate / 1e6:5.2f} M rows/s")
        rate, rows, _ = timed(TraceSpec(tmp / "t.csv", rate_tolerance=0.05), tmp / "o.csv")
        print(f"CSV -> CSV, {rows / 1e6:.0f} M rows         : {rate / 1e6:5.2f} M rows/s")
        # The CSV readers alone, in one run: pyarrow's streaming reader (used where installed) vs numpy's.
        from dobguard.traces import reader as traces
        spec = TraceSpec(tmp / "t.csv", rate_tolerance=0.05)
        best = {}
        for _ in range(3):
            for label, chunks in (("pyarrow", lambda: traces._csv_chunks(spec)),
                                  ("numpy.loadtxt", lambda: traces._csv_chunks_numpy(spec, 0))):
                t0 = time.perf_counter()
                n = sum(next(iter(c.values())).size for _, c, _ in chunks())
                best[label] = max(best.get(label, 0.0), n / (time.perf_counter() - t0))
        print(f"CSV reading alone, 1 M rows: pyarrow {best['pyarrow'] / 1e6:.2f} M rows/s, numpy.loadtxt "
              f"{best['numpy.loadtxt'] / 1e6:.2f} M rows/s (ratio {best['pyarrow'] / best['numpy.loadtxt']:.1f})")
        # Generated in a child process: ru_maxrss is a lifetime peak.
        import subprocess
        subprocess.run([sys.executable, "-c", f"import sys; sys.path[:0] = {[str(ROOT / 'benchmarks'), str(ROOT)]!r}; "
                        f"from bench_replay import write_parquet; from pathlib import Path; "
                        f"write_parquet(Path({str(tmp / 'h.parquet')!r}), {n_hour})"], check=True)
        rate, rows, _ = timed(TraceSpec(tmp / "h.parquet", rate_tolerance=0.05), tmp / "h_out.parquet")
        rss = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - rss_base) / 1024
        print(f"Parquet -> Parquet, {rows / 1e6:.1f} M rows ({args.hours:g} h at 8 kHz): {rate / 1e6:5.2f} M rows/s "
              f"(target >= 2), {rows / rate:.1f} s; peak RSS of the whole benchmark above its baseline {rss:.0f} MiB")


if __name__ == "__main__":
    main()
