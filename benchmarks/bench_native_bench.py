"""The bench on native FMUs: the master's loop against two trivial C FMUs and the pythonfmu bench,
``fmpy simulate`` of the container, the C co-simulation loop, and the peak memory of a long run.

Prints figures of one run; asserts nothing (shared, noisy machines: read the ratios).  Targets:
bench with native FMUs / two trivial C FMUs >= 0.8 in the same master loop; ``fmpy simulate`` of
the native container >= 50x real time; the C loop (tests/native/cosim.c) >= 500x real time; a
one-hour bench run streamed to Parquet under 200 MB peak memory.

Usage: ``python benchmarks/bench_native_bench.py [--hours H] [--quick]``
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
for folder in (ROOT, ROOT / "fmu_src", ROOT / "plant_models", ROOT / "benchmarks", ROOT / "tests" / "native"):
    sys.path.insert(0, str(folder))

import cosim_host  # noqa: E402
from bench_native import feedthrough_model  # noqa: E402

from dobguard.fmi.builds import build  # noqa: E402
from dobguard.bench.container import build_container  # noqa: E402
from dobguard.bench.master import Bench  # noqa: E402
from dobguard.fmi.nativebuild import build_native  # noqa: E402
from dobguard.fmi.nativegen import NativeModel  # noqa: E402
from dobguard.bench.scenarios import get_scenario  # noqa: E402

H = 1.25e-4

MEMORY = r"""
import sys, time
from dataclasses import replace
from dobguard.bench.master import Bench
from dobguard.bench.scenarios import get_scenario
plant, est, hours, out = sys.argv[1], sys.argv[2], float(sys.argv[3]), sys.argv[4]
t0 = time.perf_counter()
with Bench(plant, est) as bench:
    s = bench.run(replace(get_scenario("idle_x"), duration=round(hours * 3600 / 0.000125) * 0.000125), out=out)
wall = time.perf_counter() - t0
peak = next(int(l.split()[1]) for l in open("/proc/self/status") if l.startswith("VmHWM:"))
print(s.rows, wall, peak)
"""


def trivial_plant_model() -> NativeModel:
    """The trivial C plant: the plant's interface, outputs from a counter."""
    from trivial_plant.variables import VARIABLES

    return NativeModel("TrivialPlant", VARIABLES, ROOT / "benchmarks" / "trivial_plant",
                       "Benchmark reference: the plant interface, no physics. Runtime: none.", (0.0, 0.1, H),
                       output_initial="calculated")


def rate(bench: Bench, scenario) -> float:
    t0 = time.perf_counter()
    r = bench.run(scenario)
    return (r.size - 1) / (time.perf_counter() - t0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--hours", type=float, default=1.0, help="length of the memory run (default 1 h)")
    parser.add_argument("--quick", action="store_true", help="shorter loops, a 0.05 h memory run")
    args = parser.parse_args()
    hours = 0.05 if args.quick else args.hours
    scenario = replace(get_scenario("drill_7mm_x"), duration=0.55 if args.quick else 2.0)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        nat = {name: build_native(name, 2, tmp / "n", validate=False) for name in ("BallScrewAxis", "CollisionEstimator")}
        triv = (build_native(trivial_plant_model(), 2, tmp / "tp", validate=False),
                build_native(feedthrough_model(), 2, tmp / "te", validate=False))
        py = (build("BallScrewAxis", tmp / "py", validate=False), build("CollisionEstimator", tmp / "py", validate=False))
        rates: dict[str, float] = {}
        with Bench(nat["BallScrewAxis"], nat["CollisionEstimator"]) as native, Bench(*triv) as trivial, \
                Bench(*py) as python, Bench(nat["BallScrewAxis"], nat["CollisionEstimator"]) as native_py, \
                Bench(*triv) as trivial_py:
            for b in (native_py, trivial_py):
                b._loop_c = b._loop_python  # the same FMUs through the master's Python loop
            for _ in range(3):  # interleaved rounds, best of each: the machine is shared
                for label, bench in (("two trivial C FMUs", trivial), ("native FMUs", native),
                                     ("trivial, Python loop", trivial_py), ("native, Python loop", native_py),
                                     ("pythonfmu FMUs", python)):
                    rates[label] = max(rates.get(label, 0.0), rate(bench, scenario))
        print(f"master loop (dobguard.bench.master.Bench: the C loop for native FMUs, the Python loop for "
              f"pythonfmu), {scenario.steps()} steps of {scenario.name}, best of 3:")
        for label, r in rates.items():
            print(f"  {label:20s} {r / 1e3:7.1f} k steps/s  ({r * H:6.1f}x real time)")
        print(f"  ratio native / trivial C : {rates['native FMUs'] / rates['two trivial C FMUs']:.2f}  (target >= 0.8)")
        print(f"  ratio C loop / Python loop (native FMUs): {rates['native FMUs'] / rates['native, Python loop']:.1f}")
        print(f"  ratio native / pythonfmu : {rates['native FMUs'] / rates['pythonfmu FMUs']:.2f}")

        container = build_container(tmp / "CollisionTestBench.fmu", nat["BallScrewAxis"], nat["CollisionEstimator"])
        from fmpy import simulate_fmu
        best = {}
        cases = (("0.55 s, defaults (fmpy: 1 ms output)", 0.55, {}), ("5.5 s, defaults", 5.5, {}),
                 ("5.5 s, 1 ms output", 5.5, {"output_interval": 1e-3}),
                 ("0.55 s, every sample recorded", 0.55, {"output_interval": H}))
        for label, stop, opts in cases:
            for _ in range(3):
                t0 = time.perf_counter()
                simulate_fmu(str(container), stop_time=stop, **opts)
                best[label] = (stop, min(best.get(label, (0, 1e9))[1], time.perf_counter() - t0))
        print("fmpy simulate_fmu of the container (native FMUs, drill_7mm_x; stepped inside at 0.125 ms), best of 3, "
              "loading included (target >= 50x):")
        for label, (stop, wall) in best.items():
            print(f"  {label:38s} {wall * 1e3:7.1f} ms = {stop / wall:6.1f}x real time")

        host = cosim_host.build(nat["BallScrewAxis"], nat["CollisionEstimator"], tmp / "cosim")
        long = replace(get_scenario("idle_x"), duration=2.0 if args.quick else 20.0)
        loops = [cosim_host.run(host, long, tmp / "cosim")[1] for _ in range(3)]
        print(f"C co-simulation loop (tests/native/cosim.c, FMI 2.0, {long.steps()} steps of idle_x, best of 3): "
              f"{long.duration / min(loops):7.0f}x real time  (target >= 500x)")

        proc = subprocess.run([sys.executable, "-c", MEMORY, str(nat["BallScrewAxis"]), str(nat["CollisionEstimator"]),
                               repr(hours), str(tmp / "long.parquet")], capture_output=True, text=True, check=True)
        rows, wall, peak = proc.stdout.split()
        size = (tmp / "long.parquet").stat().st_size
        print(f"{hours:g} h bench run streamed to Parquet: {int(rows)} rows in {float(wall):.0f} s "
              f"({hours * 3600 / float(wall):.0f}x real time); peak memory (VmHWM) {int(peak) / 1024:.0f} MiB "
              f"(target < 200 MB); file {size / 2 ** 20:.0f} MiB")


if __name__ == "__main__":
    main()
