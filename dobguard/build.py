"""Build the project's FMUs into ``dist/`` and validate them.

Run from a source checkout: ``python build_fmu.py`` or ``dobguard build``.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

ROOT = Path(__file__).resolve().parent.parent
DIST = ROOT / "dist"


@dataclass(frozen=True)
class FmuSpec:
    """What to build: wrapper script, bundled packages, variable table."""

    name: str
    script: Path
    packages: tuple[Path, ...]
    variables: Callable[[], tuple]
    options: dict


def _estimator_variables():
    from collision_estimator.variables import VARIABLES
    return VARIABLES


def _plant_variables():
    from ballscrew_axis.variables import VARIABLES
    return VARIABLES


SPECS: dict[str, FmuSpec] = {
    "CollisionEstimator": FmuSpec(
        "CollisionEstimator", ROOT / "fmu_src" / "collision_estimator_fmu.py",
        (ROOT / "fmu_src" / "collision_estimator",), _estimator_variables,
        dict(canGetAndSetFMUstate=True, canSerializeFMUstate=True,
             canHandleVariableCommunicationStepSize=False)),
    "BallScrewAxis": FmuSpec(
        "BallScrewAxis", ROOT / "plant_models" / "ballscrew_axis_fmu.py",
        (ROOT / "plant_models" / "ballscrew_axis",), _plant_variables,
        dict(canGetAndSetFMUstate=True, canSerializeFMUstate=True,
             canHandleVariableCommunicationStepSize=False)),
}


def build(name: str, dest_dir: Path = DIST, validate: bool = True) -> Path:
    """Build one FMU by name into ``dest_dir`` and (by default) validate it.

    Parameters
    ----------
    name : str
        A key of :data:`SPECS`.
    dest_dir : Path
        Output folder.
    validate : bool
        Run ``fmpy.validation.validate_fmu`` and raise if it finds problems.

    Returns
    -------
    Path
        The built ``.fmu``.
    """
    from .fmubuild import build_python_fmu

    if name not in SPECS:
        raise KeyError(f"unknown FMU '{name}'; known: {', '.join(SPECS)}")
    spec = SPECS[name]
    for folder in {p.parent for p in spec.packages}:
        if str(folder) not in sys.path:
            sys.path.insert(0, str(folder))
    variables = spec.variables()
    units = {v.name: v.unit for v in variables}
    path = build_python_fmu(spec.script, spec.packages, Path(dest_dir) / f"{name}.fmu", units,
                            modules={"dobguard_fmi_slave.py": Path(__file__).parent / "fmi_slave_base.py"},
                            **spec.options)
    if validate:
        from fmpy.validation import validate_fmu
        problems = validate_fmu(str(path))
        if problems:
            raise RuntimeError(f"{path} fails fmpy validation:\n" + "\n".join(problems))
    return path


def build_bench(dest_dir: Path = DIST) -> tuple[Path, Path]:
    """Write ``CollisionTestBench.ssp`` and the container ``CollisionTestBench.fmu`` (validated).

    Uses (and builds if missing) the two component FMUs in ``dest_dir``.
    """
    from fmpy.validation import validate_fmu

    from .container import build_container
    from .ssp import write_ssp

    dest_dir = Path(dest_dir)
    plant, est = dest_dir / "BallScrewAxis.fmu", dest_dir / "CollisionEstimator.fmu"
    for name, path in (("BallScrewAxis", plant), ("CollisionEstimator", est)):
        if not path.exists():
            build(name, dest_dir)
    ssp = write_ssp(dest_dir / "CollisionTestBench.ssp", plant, est)
    container = build_container(dest_dir / "CollisionTestBench.fmu", plant, est)
    problems = validate_fmu(str(container))
    if problems:
        raise RuntimeError(f"{container} fails fmpy validation:\n" + "\n".join(problems))
    return ssp, container


def ensure_built(dest_dir: Path = DIST) -> None:
    """Build what is missing in ``dest_dir`` (component FMUs, SSP, container)."""
    dest_dir = Path(dest_dir)
    for name in SPECS:
        if not (dest_dir / f"{name}.fmu").exists():
            build(name, dest_dir)
    if not ((dest_dir / "CollisionTestBench.ssp").exists() and (dest_dir / "CollisionTestBench.fmu").exists()):
        build_bench(dest_dir)


def main(argv: list[str] | None = None) -> int:
    """Command line: build the named FMUs (default all, and the bench SSP and container)."""
    parser = argparse.ArgumentParser(description="Build and validate the dobguard FMUs and the bench.")
    parser.add_argument("names", nargs="*", help=f"FMUs to build (default all: {', '.join(SPECS)}, "
                                                 "then CollisionTestBench.ssp and .fmu)")
    parser.add_argument("--dest", type=Path, default=DIST, help="output folder (default: dist/)")
    args = parser.parse_args(argv)
    for name in args.names or list(SPECS):
        path = build(name, args.dest)
        print(f"built and validated: {path}")
    if not args.names:
        ssp, container = build_bench(args.dest)
        print(f"written: {ssp}")
        print(f"built and validated: {container}")
    return 0
