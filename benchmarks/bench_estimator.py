"""Estimator speed: per-sample core, vectorized core, and the FMU through FMPy.

Prints figures; asserts nothing (the machines are shared and noisy).  Targets on
the 2-core reference machine: per-sample >= 1.5 M steps/s, vectorized >= 20 M
samples/s (one hour at 8 kHz = 28.8 M samples in < 1.5 s), FMU loop >= 80 k
steps/s.

Usage: ``python benchmarks/bench_estimator.py [--quick]``
"""

from __future__ import annotations

import argparse
import ctypes
import resource
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
for folder in (ROOT, ROOT / "fmu_src"):
    sys.path.insert(0, str(folder))

from collision_estimator import DEFAULTS, CollisionEstimator  # noqa: E402

H = DEFAULTS["sample_time"]


def idle_chunk(n: int, k0: int, rng: np.random.Generator):
    """Idle feed at 50 m/min back and forth over 0.5 m: noisy current, quantized position."""
    t = (k0 + np.arange(n)) * H
    period = 2 * 0.5 / (50 / 60)
    phase = (t % period) / period
    pos = 0.5 * np.where(phase < 0.5, 2 * phase, 2 - 2 * phase)
    vel = np.where(phase < 0.5, 1.0, -1.0) * 50 / 60
    cur = (667 * vel + 104 * np.sign(vel)) * 0.016 / (2 * np.pi * 0.8) + rng.normal(0, 0.7, n)
    step = 0.016 / 2 ** 20
    return cur, np.round(pos / step) * step


def best_of(fn, repeat=3):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def bench_step(n: int) -> float:
    cur, pos = idle_chunk(n, 0, np.random.default_rng(0))
    cur_l, pos_l = cur.tolist(), pos.tolist()

    def loop():
        step = CollisionEstimator().step
        for c, p in zip(cur_l, pos_l):
            step(c, p)
    return n / best_of(loop)


def bench_run(n: int) -> float:
    cur, pos = idle_chunk(n, 0, np.random.default_rng(0))
    return n / best_of(lambda: CollisionEstimator().run(cur, pos))


def bench_hour(total: int, chunk: int = 1 << 20) -> tuple[float, float, float]:
    """Stream ``total`` samples through run() in chunks; time the estimator only."""
    rng = np.random.default_rng(1)
    est = CollisionEstimator()
    busy = 0.0
    k = 0
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    while k < total:
        n = min(chunk, total - k)
        cur, pos = idle_chunk(n, k, rng)
        t0 = time.perf_counter()
        est.run(cur, pos)
        busy += time.perf_counter() - t0
        k += n
    rss1 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return total / busy, busy, (rss1 - rss0) / 1024.0


def bench_fmu(n: int) -> tuple[float, float]:
    from dobguard.fmi.builds import build
    from dobguard.fmi.fmurun import FmuInstance, run_estimator_fmu

    path = build("CollisionEstimator", ROOT / "dist")
    cur, pos = idle_chunk(n, 0, np.random.default_rng(2))
    fmu = FmuInstance(path, "bench")
    try:
        full = n / best_of(lambda: run_estimator_fmu(fmu, cur, pos), repeat=2)

        # Minimal loop: set 2 inputs, doStep, get force_collision + velocity + collision.
        def minimal():
            fmu.initialize()
            vr_in, vr_out = fmu.vr_array(["current_ref", "position"]), fmu.vr_array(["force_collision", "velocity"])
            vr_b = fmu.vr_array(["collision"])
            bi, bo, bb = (ctypes.c_double * 2)(), (ctypes.c_double * 2)(), (ctypes.c_int * 1)()
            c, do_step, set_real, get_real, get_bool = (fmu.c, fmu.raw_do_step, fmu.raw_set_real,
                                                       fmu.raw_get_real, fmu.raw_get_boolean)
            cur_l, pos_l = cur.tolist(), pos.tolist()
            for k in range(n):
                bi[0] = cur_l[k]
                bi[1] = pos_l[k]
                set_real(c, vr_in, 2, bi)
                if do_step(c, k * H, H, 1):
                    raise RuntimeError(fmu.messages)
                get_real(c, vr_out, 2, bo)
                get_bool(c, vr_b, 1, bb)
        mini = n / best_of(minimal, repeat=2)
    finally:
        fmu.close()
    return full, mini


def glr_parameters() -> dict:
    """Detector 1 with a whitening fitted to one idle minute of the fast path (x axis)."""
    from dobguard.detection.budget import fit_whitening, idle_estimates

    mean, a, sigma = fit_whitening([idle_estimates("x", {}, 1.0, seed=3)], order=12)
    return dict(detector=1, glr_mean=mean, glr_sigma=sigma, glr_threshold=6.9, velocity_deadband=0.02,
                **{f"whiten_{i}": v for i, v in enumerate(a, start=1)})


def bench_glr(n_step: int, n_run: int) -> tuple[float, float, float, float, float]:
    """Detector 1 against detector 0 in one run: per-sample and vectorized cores, native FMU."""
    from dobguard.fmi.fmurun import FmuInstance, run_estimator_fmu
    from dobguard.fmi.nativebuild import build_native

    params = glr_parameters()
    cur, pos = idle_chunk(max(n_step, n_run), 0, np.random.default_rng(4))
    cur_s, pos_s = cur[:n_step].tolist(), pos[:n_step].tolist()

    def loop(p):
        step = CollisionEstimator(**p).step
        for c, q in zip(cur_s, pos_s):
            step(c, q)
    step0, step1 = n_step / best_of(lambda: loop({})), n_step / best_of(lambda: loop(params))
    run1 = n_run / best_of(lambda: CollisionEstimator(**params).run(cur[:n_run], pos[:n_run]))
    path = build_native("CollisionEstimator", 2, ROOT / "dist" / "bench_native")
    fmu = FmuInstance(path, "bench")
    try:
        m = min(n_run, 200_000)
        fmu0 = m / best_of(lambda: run_estimator_fmu(fmu, cur[:m], pos[:m]), repeat=2)
        fmu1 = m / best_of(lambda: run_estimator_fmu(fmu, cur[:m], pos[:m], parameters=params), repeat=2)
    finally:
        fmu.close()
    return step0, step1, run1, fmu0, fmu1


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="smaller sizes (smoke run)")
    args = parser.parse_args()
    n_step = 200_000 if args.quick else 1_000_000
    n_hour = 2_000_000 if args.quick else 30_000_000
    n_fmu = 20_000 if args.quick else 100_000

    print(f"per-sample core step          : {bench_step(n_step) / 1e6:6.2f} M steps/s   (target >= 1.5)")
    print(f"vectorized core, 1e6 samples  : {bench_run(1_000_000) / 1e6:6.1f} M samples/s (target >= 20)")
    rate, busy, rss = bench_hour(n_hour)
    print(f"vectorized core, {n_hour:.0e} samples streamed in 2^20 chunks: {rate / 1e6:6.1f} M samples/s, "
          f"{busy:.2f} s in the estimator; peak RSS growth {rss:.0f} MiB")
    print(f"  -> one hour at 8 kHz (2.88e7 samples): {2.88e7 / rate:.2f} s   (target < 1.5 s)")
    full, mini = bench_fmu(n_fmu)
    print(f"FMU through FMPy FMU2Slave, minimal loop (set 2, doStep, get 3): {mini / 1e3:6.1f} k steps/s (target >= 80)")
    print(f"FMU through run_estimator_fmu (all 7 outputs, 5 calls/step)   : {full / 1e3:6.1f} k steps/s")
    step0, step1, run1, fmu0, fmu1 = bench_glr(20_000 if args.quick else 100_000,
                                               200_000 if args.quick else 2_000_000)
    print(f"detector 1 (GLR bank), per-sample core: {step1 / 1e3:6.1f} k steps/s ({step0 / step1:.0f}x slower than "
          f"detector 0's {step0 / 1e3:.0f} k/s in this run; 8 kHz real time needs 8 k/s)")
    print(f"detector 1, vectorized core           : {run1 / 1e6:6.2f} M samples/s "
          f"(one idle hour in {2.88e7 / run1:.0f} s)")
    print(f"detector 1, native FMU (run_estimator_fmu): {fmu1 / 1e3:6.1f} k steps/s against detector 0's "
          f"{fmu0 / 1e3:.1f} k steps/s ({fmu0 / fmu1:.2f}x)")


if __name__ == "__main__":
    main()
