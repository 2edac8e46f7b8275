"""Real-time factor of the two-FMU bench through the master, beside two trivial FMUs, in one run.

The trivial FMUs have the same variables, the same wrapper base and the same
FMI calls, but their doStep does nothing: the ratio separates the plumbing
(FMPy + pythonfmu's bridge) from the models.  Prints figures; asserts nothing.
Target on the 2-core reference machine: >= 10x real time for the bench.

Usage: ``python benchmarks/bench_cosim.py``
"""

from __future__ import annotations

import sys
import tempfile
import textwrap
import time
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
for folder in (ROOT, ROOT / "fmu_src", ROOT / "plant_models"):
    sys.path.insert(0, str(folder))

from dobguard.fmi.builds import DIST
from dobguard.build import ensure_built  # noqa: E402
from dobguard.fmi.fmubuild import build_python_fmu  # noqa: E402
from dobguard.bench.master import Bench  # noqa: E402
from dobguard.bench.scenarios import get_scenario  # noqa: E402

TRIVIAL = {
    "TrivialPlant": ("ballscrew_axis", "ballscrew_axis.variables"),
    "TrivialEstimator": ("collision_estimator", "collision_estimator.variables"),
}


def build_trivial(dest: Path) -> dict[str, Path]:
    """Two FMUs with the real interfaces and an empty doStep."""
    out = {}
    for cls, (pkg, table) in TRIVIAL.items():
        script = dest / f"{cls.lower()}_fmu.py"
        script.write_text(textwrap.dedent(f"""
            from {table} import VARIABLES
            from dobguard_fmi_slave import TableSlave

            class _Null:
                def get_state(self):
                    return {{}}

                def set_state(self, state):
                    pass

            class {cls}(TableSlave):
                VARIABLES = VARIABLES
                OUTPUT_INITIAL = "exact"

                def make_core(self, parameters):
                    return _Null()

                def core_timing(self, core):
                    return 0.000125, 0.0

                def exit_initialization_mode(self):
                    self.init_core()

                def do_step(self, current_time, step_size):
                    return True
            """))
        pkg_dir = ROOT / ("plant_models" if pkg == "ballscrew_axis" else "fmu_src") / pkg
        variables = __import__(table, fromlist=["VARIABLES"]).VARIABLES
        out[cls] = build_python_fmu(script, [pkg_dir], dest / f"{cls}.fmu", {v.name: v.unit for v in variables},
                                    modules={"dobguard_fmi_slave.py": ROOT / "dobguard" / "fmi_slave_base.py"})
    return out


def rate(bench: Bench, scenario, repeat: int = 3) -> float:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        r = bench.run(scenario)
        best = min(best, time.perf_counter() - t0)
    return (len(r) - 1) / best


def main() -> None:
    ensure_built(DIST)
    scenario = replace(get_scenario("drill_7mm_x"), duration=1.0)
    with tempfile.TemporaryDirectory() as tmp:
        trivial = build_trivial(Path(tmp))
        with Bench() as real, Bench(trivial["TrivialPlant"], trivial["TrivialEstimator"]) as null:
            r_real, r_null = rate(real, scenario), rate(null, scenario)
            r_real2 = rate(real, scenario)  # interleaved, against drift on a shared machine
    steps = max(r_real, r_real2)
    h = 0.000125
    print(f"bench, BallScrewAxis + CollisionEstimator: {steps / 1e3:6.1f} k steps/s = {steps * h:5.2f}x real time "
          f"(target >= 10x)")
    print(f"same master, two trivial FMUs            : {r_null / 1e3:6.1f} k steps/s = {r_null * h:5.2f}x real time")
    print(f"ratio bench / trivial                    : {steps / r_null:5.2f}  "
          f"(plumbing {1e6 / r_null:.1f} us of {1e6 / steps:.1f} us a step)")


if __name__ == "__main__":
    main()
