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
             canHandleVariableCommunicationStepSize=True)),
    "BallScrewAxis": FmuSpec(
        "BallScrewAxis", ROOT / "plant_models" / "ballscrew_axis_fmu.py",
        (ROOT / "plant_models" / "ballscrew_axis",), _plant_variables,
        dict(canGetAndSetFMUstate=True, canSerializeFMUstate=True,
             canHandleVariableCommunicationStepSize=True)),
}


def source_digest(name: str) -> str:
    """SHA-256 over the sources an FMU is built from (wrapper, packages, shared base, build code)."""
    import hashlib

    spec = SPECS[name]
    files = [spec.script, Path(__file__).parent / "fmi_slave_base.py", Path(__file__).parent / "fmubuild.py"]
    for pkg in spec.packages:
        files += sorted(f for f in Path(pkg).rglob("*") if f.is_file() and "__pycache__" not in f.parts
                        and f.suffix not in (".c", ".h"))
    digest = hashlib.sha256()
    for f in files:
        digest.update(str(f.relative_to(ROOT)).encode() + b"\0" + f.read_bytes() + b"\0")
    return digest.hexdigest()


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
    ranges = {v.name: (getattr(v, "min", None), getattr(v, "max", None)) for v in variables}
    path = build_python_fmu(spec.script, spec.packages, Path(dest_dir) / f"{name}.fmu", units,
                            modules={"dobguard_fmi_slave.py": Path(__file__).parent / "fmi_slave_base.py"},
                            ranges=ranges, **spec.options)
    if validate:
        from fmpy.validation import validate_fmu
        problems = validate_fmu(str(path))
        if problems:
            raise RuntimeError(f"{path} fails fmpy validation:\n" + "\n".join(problems))
    path.with_suffix(".fmu.sources").write_text(source_digest(name) + "\n")
    return path


def is_current(name: str, dest_dir: Path = DIST) -> bool:
    """The FMU exists and was built from the present sources."""
    path = Path(dest_dir) / f"{name}.fmu"
    stamp = path.with_suffix(".fmu.sources")
    return path.exists() and stamp.exists() and stamp.read_text().strip() == source_digest(name)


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


def ensure_built(dest_dir: Path = DIST) -> bool:
    """Build what is missing or out of date in ``dest_dir`` (FMUs, SSP, container); True if it built."""
    dest_dir = Path(dest_dir)
    stale = [name for name in SPECS if not is_current(name, dest_dir)]
    for name in stale:
        build(name, dest_dir)
    if stale or not ((dest_dir / "CollisionTestBench.ssp").exists()
                     and (dest_dir / "CollisionTestBench.fmu").exists()):
        build_bench(dest_dir)
        return True
    return False


def build_natives(dest_dir: Path = DIST, names=None) -> list[Path]:
    """Build the native FMI 2.0 and 3.0 FMUs (``dest_dir/native/``, ``dest_dir/fmi3/``).

    Parameters
    ----------
    dest_dir : Path
        The dist folder.
    names : iterable of str, optional
        Native models to build (default: all of :data:`dobguard.nativebuild.MODELS`).

    Raises
    ------
    dobguard.nativebuild.NativeBuildError
        No C compiler, or it failed.
    """
    from .nativebuild import MODELS, build_native

    return [build_native(name, version, dest_dir)
            for name in (names if names is not None else MODELS) for version in (2, 3)]


def main(argv: list[str] | None = None) -> int:
    """Command line: build the named FMUs (default all, and the bench SSP and container)."""
    from .nativebuild import MODELS, NativeBuildError

    parser = argparse.ArgumentParser(description="Build and validate the dobguard FMUs and the bench.")
    parser.add_argument("names", nargs="*", help=f"FMUs to build (default all: {', '.join(SPECS)}, "
                                                 "then CollisionTestBench.ssp and .fmu)")
    parser.add_argument("--dest", type=Path, default=DIST, help="output folder (default: dist/)")
    args = parser.parse_args(argv)
    for name in args.names or list(SPECS):
        path = build(name, args.dest)
        print(f"built and validated: {path}")
    natives = [n for n in (args.names or list(MODELS)) if n in MODELS]
    try:
        for path in build_natives(args.dest, natives):
            print(f"built and validated: {path} (native)")
    except NativeBuildError as exc:
        print(f"native FMUs not built: {exc}", file=sys.stderr)
        return 1
    if not args.names:
        ssp, container = build_bench(args.dest)
        print(f"written: {ssp}")
        print(f"built and validated: {container}")
    return 0
