"""Every paper scenario through both native FMI 2.0 FMUs on each platform that runs here (win64
under wine, aarch64 Linux under qemu-user), against linux64: the largest difference per column's
range and the detection sample.  Prints one line per scenario.

    python benchmarks/platforms.py            # the shipped FMUs (dobguard build --platforms all --prebuilt)
    python benchmarks/platforms.py DIST       # or those under DIST/native/
"""
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests" / "native"))
import cosim_host  # noqa: E402
from cross import runner, runner_env  # noqa: E402

from dobguard.bench.scenarios import PAPER_SCENARIOS, get_scenario  # noqa: E402
from dobguard.fmi.builds import PREBUILT  # noqa: E402
from dobguard.fmi.nativebuild import TARGETS  # noqa: E402


def main(folder: Path) -> None:
    plant, est = folder / "native" / "BallScrewAxis.fmu", folder / "native" / "CollisionEstimator.fmu"
    names = [n for n in ("linux64", "win64", "aarch64-linux") if runner(TARGETS[n]) is not None]
    with tempfile.TemporaryDirectory() as tmp:
        hosts = {n: cosim_host.build(plant, est, Path(tmp) / n, target=TARGETS[n]) for n in names}
        for scenario in [*PAPER_SCENARIOS, "cutting_400N_x_drill_7mm_x"]:
            sc, rows = get_scenario(scenario), {}
            for n, host in hosts.items():
                d = Path(tmp) / n / scenario
                d.mkdir()
                rows[n], _ = cosim_host.run(host, sc, d, env=runner_env(TARGETS[n]), wrapper=runner(TARGETS[n]),
                                            timeout=900)
            ref = rows["linux64"]
            scale = np.maximum(np.abs(ref).max(axis=0), 1e-300)
            alarm = np.flatnonzero(ref[:, -1])[:1]
            out = [f"{scenario} ({sc.duration} s, alarm at row {alarm[0] if alarm.size else '-'})"]
            for n in names[1:]:
                got = rows[n]
                same = np.array_equal(np.flatnonzero(got[:, -1]), np.flatnonzero(ref[:, -1]))
                diff = "bit-equal" if got.tobytes() == ref.tobytes() else \
                    f"max {np.max(np.abs(got - ref) / scale):.2g} of a column's range"
                out.append(f"{n}: {diff}, alarms {'the same' if same else 'DIFFER'}")
            print(" | ".join(out))


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else PREBUILT)
