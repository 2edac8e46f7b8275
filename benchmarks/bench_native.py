"""Native estimator speed: the FMU through FMPy against the pythonfmu build and a trivial C FMU,
and the C core alone against the vectorized Python path.

Prints figures of one run; asserts nothing (shared, noisy machines: read the ratios).  Targets:
native FMU / trivial C FMU >= 0.8 in the same FMPy raw loop.

Usage: ``python benchmarks/bench_native.py [--quick]``
"""

from __future__ import annotations

import argparse
import ctypes
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
for folder in (ROOT, ROOT / "fmu_src", ROOT / "plant_models", ROOT / "benchmarks"):
    sys.path.insert(0, str(folder))

from bench_estimator import idle_chunk  # noqa: E402
from collision_estimator import CollisionEstimator  # noqa: E402

from dobguard.fmi.builds import build  # noqa: E402
from dobguard.fmi.fmurun import FmuInstance  # noqa: E402
from dobguard.fmi.nativebuild import CFLAGS, build_native, compiler, estimator_model, sources  # noqa: E402
from dobguard.fmi.nativegen import NativeModel  # noqa: E402

H = 1.25e-4


def feedthrough_model() -> NativeModel:
    """The trivial C FMU: the estimator's interface, outputs copied from inputs."""
    from feedthrough.variables import VARIABLES

    return NativeModel("Feedthrough", VARIABLES, ROOT / "benchmarks" / "feedthrough",
                       "Benchmark reference: inputs copied to outputs. Runtime: none.", (0.0, 0.1, H))


def fmu_loop(path: Path, cur: list, pos: list) -> float:
    """Steps per second of the bench's raw loop: set 2 inputs, doStep, get 4 Reals, 2 Booleans, 1 Integer."""
    inst = FmuInstance(path, "bench")
    try:
        inst.initialize()
        c, do_step = inst.c, inst.raw_do_step
        set_real, get_real, get_bool, get_int = inst.raw_set_real, inst.raw_get_real, inst.raw_get_boolean, \
            inst.raw_get_integer
        vr_in = inst.vr_array(["current_ref", "position"])
        vr_r = inst.vr_array(["force_disturbance", "force_collision", "velocity", "detection_time"])
        vr_b, vr_i = inst.vr_array(["collision", "exceeding"]), inst.vr_array(["detection_count"])
        bi, br, bb, bn = (ctypes.c_double * 2)(), (ctypes.c_double * 4)(), inst.bool_array(2), (ctypes.c_int * 1)()
        t0 = time.perf_counter()
        for k in range(len(cur)):
            bi[0] = cur[k]
            bi[1] = pos[k]
            set_real(c, vr_in, 2, bi)
            do_step(c, k * H, H, 1)
            get_real(c, vr_r, 4, br)
            get_bool(c, vr_b, 2, bb)
            get_int(c, vr_i, 1, bn)
        return len(cur) / (time.perf_counter() - t0)
    finally:
        inst.close()


def core_loop(tmp: Path, cur: np.ndarray, pos: np.ndarray, repeats: int) -> float:
    """Samples per second of the C core in a C loop (the native build's flags)."""
    src = tmp / "core_src"
    sources(estimator_model(), 2).write(src)
    exe = tmp / "core_loop"
    subprocess.run([compiler(), *CFLAGS, f"-I{src}", str(ROOT / "benchmarks" / "native" / "core_loop.c"),
                    "-o", str(exe), "-lm"], check=True)
    (tmp / "trace.bin").write_bytes(np.c_[cur, pos].tobytes())
    out = subprocess.run([str(exe), str(tmp / "trace.bin"), str(repeats)], check=True, capture_output=True, text=True)
    return float(out.stdout.split()[0])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer steps")
    args = parser.parse_args()
    n = 20_000 if args.quick else 80_000
    cur, pos = idle_chunk(n, 0, np.random.default_rng(0))
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        native = build_native("CollisionEstimator", 2, tmp, validate=False)
        native3 = build_native("CollisionEstimator", 3, tmp, validate=False)
        trivial = build_native(feedthrough_model(), 2, tmp / "ft", validate=False)
        python = build("CollisionEstimator", tmp / "py", validate=False)
        rates = {}
        for _ in range(2):  # interleaved rounds, best of each: the machine is shared
            for label, path in (("trivial C FMU (FMI 2)", trivial), ("native FMI 2", native),
                                ("native FMI 3", native3), ("pythonfmu", python)):
                rates[label] = max(rates.get(label, 0.0), fmu_loop(path, cur.tolist(), pos.tolist()))
        print(f"FMPy raw loop, {n} steps (set 2, doStep, get 4+2+1), best of 2 interleaved rounds:")
        for label, rate in rates.items():
            print(f"  {label:24s} {rate / 1e3:8.1f} k steps/s  ({rate * H:5.1f}x real time)")
        print(f"  ratio native FMI 2 / trivial C FMU: {rates['native FMI 2'] / rates['trivial C FMU (FMI 2)']:.2f}"
              f"  (target >= 0.8)")
        print(f"  ratio native FMI 2 / pythonfmu:     {rates['native FMI 2'] / rates['pythonfmu']:.1f}")
        big = 2_000_000 if args.quick else 4_000_000
        cur_b, pos_b = idle_chunk(big, 0, np.random.default_rng(1))
        c_rate = core_loop(tmp, cur_b, pos_b, 5)
        core = CollisionEstimator()
        t0 = time.perf_counter()
        core.run(cur_b, pos_b)
        py_rate = big / (time.perf_counter() - t0)
        print(f"C core loop: {c_rate / 1e6:.1f} M samples/s; vectorized Python path: {py_rate / 1e6:.1f} M samples/s "
              f"(ratio {c_rate / py_rate:.2f}); one hour at 8 kHz in {28.8e6 / c_rate:.2f} s")


if __name__ == "__main__":
    main()
