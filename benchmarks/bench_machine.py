"""Machine bench speed: steps per second and real-time factor of the eight-FMU machine (NC, three drives,
three estimators, workspace): the native FMI 2.0 builds in the C loop and in the Python loop, and the
pythonfmu builds, in one run.

Usage: ``python benchmarks/bench_machine.py [--seconds 0.9]`` (simulated seconds of the crash_z_minus
scenario per build, with the stop).  CPU time of this process (``time.process_time``).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
for folder in (ROOT, ROOT / "fmu_src", ROOT / "plant_models"):
    sys.path.insert(0, str(folder))

from dobguard.detection.monitor import Monitor  # noqa: E402
from dobguard.machine.bench import MachineBench, machine_fmus  # noqa: E402
from nc_program.core import PROGRAMS_DIR  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=0.9)
    args = parser.parse_args()
    path = Path(PROGRAMS_DIR) / "crash_z_minus.path"
    watch = {d: Monitor(d).estimators() for d in ("glr", "preset")}  # calibrations read before the clock
    with tempfile.TemporaryDirectory() as tmp:
        rates = {}
        for label, build, python_loop, det in (("native, C loop", "native", False, "glr"),
                                               ("native, C loop, preset (5 sigma)", "native", False, "preset"),
                                               ("native, Python loop", "native", True, "glr"),
                                               ("pythonfmu", "python", True, "glr")):
            with MachineBench(fmus=machine_fmus(build, Path(tmp))) as bench:
                if python_loop:
                    bench._loop_c = bench._loop_python
                t0 = time.process_time()
                run = bench.run(path, args.seconds, seed=1, stop=True, estimators=watch[det])
                cpu = time.process_time() - t0
            steps = len(run.rows) - 1
            rates[label] = steps / cpu
            print(f"{label}: {steps} machine steps (8 FMUs each) in {cpu:.3f} s CPU: {steps / cpu:,.0f} steps/s, "
                  f"{args.seconds / cpu:.2f}x real time")
        print(f"detector 1 / preset (C loop): {rates['native, C loop'] / rates['native, C loop, preset (5 sigma)']:.2f}x; "
              f"C loop / Python loop (native): {rates['native, C loop'] / rates['native, Python loop']:.1f}x; "
              f"native / pythonfmu: {rates['native, C loop'] / rates['pythonfmu']:.1f}x")


if __name__ == "__main__":
    main()
