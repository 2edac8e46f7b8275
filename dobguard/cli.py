"""``dobguard`` command line."""

from __future__ import annotations

import argparse
import sys


def _cmd_build(args) -> int:
    from .build import main
    return main(args.names + (["--dest", str(args.dest)] if args.dest else []))


def _cmd_docs(args) -> int:
    from .docs import estimator_table, plant_table
    print(plant_table() if args.component == "plant" else estimator_table())
    return 0


def _cmd_demo(args) -> int:
    from .examples import estimator_demo

    r = estimator_demo(seed=args.seed, peak_force=args.peak_force)
    print("CollisionEstimator.fmu through FMPy: x axis, 50 m/min, half-sine 3 ms impact "
          f"of {r.peak_force_true:.0f} N at t = {r.contact_time * 1e3:.1f} ms (synthetic signals)")
    print(f"  idle sigma of force_collision     {r.idle_std:8.1f} N   (paper x: 81.3 N)")
    print(f"  peak estimated collision force    {r.peak_force_estimated:8.1f} N")
    if r.detection_time == r.detection_time:
        print(f"  detected at t = {r.detection_time * 1e3:.3f} ms, latency {r.latency * 1e3:.3f} ms "
              f"(threshold 391.8 N, 3 samples)")
    else:
        print("  not detected")
    print(f"  FMU vs core vectorized path: max |difference| {r.max_abs_core_difference:.3g} N")
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``dobguard`` console script."""
    parser = argparse.ArgumentParser(prog="dobguard", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("build", help="build and validate the FMUs into dist/")
    p.add_argument("names", nargs="*", default=[])
    p.add_argument("--dest", default=None)
    p.set_defaults(func=_cmd_build)
    p = sub.add_parser("docs", help="print a component's variable table (Markdown)")
    p.add_argument("component", nargs="?", choices=["estimator", "plant"], default="estimator")
    p.set_defaults(func=_cmd_docs)
    p = sub.add_parser("demo", help="build if needed, run the estimator FMU on a synthetic collision")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--peak-force", type=float, default=1500.0)
    p.set_defaults(func=_cmd_demo)
    args = parser.parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
