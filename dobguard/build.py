"""Build the project's FMUs into ``dist/`` and validate them.

Run from a source checkout: ``python build_fmu.py`` or ``dobguard build``.
"""

from __future__ import annotations

import argparse
import os
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

#: Where the FMUs, the bench files and the results go: ``$DOBGUARD_DIST``, else ``dist/`` in the
#: folder the process started in (a checkout's root, or any folder a user works in).
DIST = Path(os.environ.get("DOBGUARD_DIST") or Path.cwd() / "dist").resolve()


def _package_dir(package: str) -> Path:
    """Folder of an importable package (the source tree's or the installed one)."""
    import importlib

    return Path(importlib.import_module(package).__file__).resolve().parent


@dataclass(frozen=True)
class FmuSpec:
    """What to build: the core package (its ``fmu_wrapper.py`` is the FMU's module), variable table.

    The wrapper lives beside its core (``fmu_src/collision_estimator/fmu_wrapper.py``), so
    a wheel carries it; inside the FMU it is the top-level module ``module``, a name
    unique to the FMU (pythonfmu FMUs share the host's ``sys.modules``).
    """

    name: str
    package: str
    module: str
    variables: Callable[[], tuple]
    options: dict

    @property
    def package_dir(self) -> Path:
        return _package_dir(self.package)

    @property
    def script(self) -> Path:
        return self.package_dir / "fmu_wrapper.py"

    @property
    def packages(self) -> tuple[Path, ...]:
        return (self.package_dir,)


def _estimator_variables():
    from collision_estimator.variables import VARIABLES
    return VARIABLES


def _plant_variables():
    from ballscrew_axis.variables import VARIABLES
    return VARIABLES


_OPTIONS = dict(canGetAndSetFMUstate=True, canSerializeFMUstate=True, canHandleVariableCommunicationStepSize=True)
SPECS: dict[str, FmuSpec] = {
    "CollisionEstimator": FmuSpec("CollisionEstimator", "collision_estimator", "collision_estimator_fmu",
                                  _estimator_variables, _OPTIONS),
    "BallScrewAxis": FmuSpec("BallScrewAxis", "ballscrew_axis", "ballscrew_axis_fmu", _plant_variables, _OPTIONS),
}


def source_digest(name: str) -> str:
    """SHA-256 over the sources an FMU is built from (wrapper, packages, shared base, build code)."""
    import hashlib

    spec = SPECS[name]
    here = Path(__file__).parent
    files = [(f"dobguard/{n}", here / n) for n in ("fmi_slave_base.py", "fmubuild.py")]
    for pkg in spec.packages:
        files += [(str(f.relative_to(pkg.parent)), f) for f in sorted(Path(pkg).rglob("*"))
                  if f.is_file() and "__pycache__" not in f.parts and f.suffix not in (".c", ".h", ".pyc")]
    digest = hashlib.sha256(spec.module.encode() + b"\0")
    for rel, f in files:
        digest.update(rel.encode() + b"\0" + f.read_bytes() + b"\0")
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
    variables = spec.variables()
    units = {v.name: v.unit for v in variables}
    ranges = {v.name: (getattr(v, "min", None), getattr(v, "max", None)) for v in variables}
    path = build_python_fmu(spec.script, spec.packages, Path(dest_dir) / f"{name}.fmu", units,
                            modules={"dobguard_fmi_slave.py": Path(__file__).parent / "fmi_slave_base.py"},
                            ranges=ranges, module_name=spec.module, **spec.options)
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


#: Builds of the two FMUs: C on the shared FMI layer (FMI 2.0 or 3.0), or pythonfmu.
BUILDS = ("native", "fmi3", "python")
_NATIVE_VERSION = {"native": 2, "fmi3": 3}


def default_build(dest_dir: Path | None = None) -> str:
    """The build used where none is asked for: the native one where it is built.

    ``"native"`` if ``dest_dir`` (default ``dist/``) holds both native FMI 2.0
    FMUs; else ``"python"`` if it holds both pythonfmu FMUs; else ``"native"``
    if a C compiler is found (so :func:`ensure_built` builds them), else ``"python"``.
    """
    from .nativebuild import NativeBuildError, compiler

    dest_dir = Path(dest_dir) if dest_dir is not None else DIST
    for name in ("native", "python"):
        if all(p.exists() for p in fmu_paths(name, dest_dir)):
            return name
    try:
        compiler()
    except NativeBuildError:
        return "python"
    return "native"


def fmu_paths(build: str, dest_dir: Path = DIST) -> tuple[Path, Path]:
    """(plant, estimator) FMU paths of ``build`` under ``dest_dir``.

    Raises
    ------
    ValueError
        An unknown build name.
    """
    from .nativebuild import fmu_path

    dest_dir = Path(dest_dir)
    if build == "python":
        return dest_dir / "BallScrewAxis.fmu", dest_dir / "CollisionEstimator.fmu"
    if build not in _NATIVE_VERSION:
        raise ValueError(f"unknown build {build!r}; known: {', '.join(BUILDS)}")
    v = _NATIVE_VERSION[build]
    return fmu_path("BallScrewAxis", v, dest_dir), fmu_path("CollisionEstimator", v, dest_dir)


def _ensure_components(build_name: str, dest_dir: Path) -> bool:
    """Build the stale or missing FMUs of one build; True if any was built."""
    from .nativebuild import build_native
    from .nativebuild import is_current as native_current

    if build_name == "python":
        stale = [name for name in SPECS if not is_current(name, dest_dir)]
        for name in stale:
            build(name, dest_dir)
        return bool(stale)
    v = _NATIVE_VERSION[build_name]
    stale = [name for name in ("BallScrewAxis", "CollisionEstimator") if not native_current(name, v, dest_dir)]
    for name in stale:
        build_native(name, v, dest_dir)
    return bool(stale)


def _bench_stamp(plant: Path, est: Path) -> str:
    import hashlib

    return hashlib.sha256(plant.read_bytes() + b"\0" + est.read_bytes()).hexdigest()


def build_bench(dest_dir: Path = DIST, build_name: str | None = None) -> tuple[Path, Path]:
    """Write ``CollisionTestBench.ssp`` and the container ``CollisionTestBench.fmu`` (validated).

    Parameters
    ----------
    dest_dir : Path
        The dist folder.
    build_name : str, optional
        Which build of the FMUs they pack (default :func:`default_build`: the
        native FMI 2.0 FMUs where a C compiler is found, so a tool without
        Python runs them); built here if missing.
    """
    from fmpy.validation import validate_fmu

    from .container import build_container
    from .ssp import write_ssp

    dest_dir = Path(dest_dir)
    build_name = build_name or default_build(dest_dir)
    if build_name == "fmi3":
        raise ValueError("the SSP and the container pack FMI 2.0 FMUs: use build 'native' or 'python'")
    _ensure_components(build_name, dest_dir)
    plant, est = fmu_paths(build_name, dest_dir)
    ssp = write_ssp(dest_dir / "CollisionTestBench.ssp", plant, est)
    container = build_container(dest_dir / "CollisionTestBench.fmu", plant, est)
    problems = validate_fmu(str(container))
    if problems:
        raise RuntimeError(f"{container} fails fmpy validation:\n" + "\n".join(problems))
    stamp = f"{build_name} {_bench_stamp(plant, est)}\n"
    for path in (ssp, container):
        path.with_suffix(path.suffix + ".sources").write_text(stamp)
    return ssp, container


def ensure_built(dest_dir: Path = DIST, build_name: str | None = None) -> bool:
    """Build what is missing or out of date in ``dest_dir``; True if it built anything.

    The FMUs of ``build_name`` (default :func:`default_build`), and the SSP and
    container from the default build.
    """
    from .nativebuild import NativeBuildError, compiler

    dest_dir = Path(dest_dir)
    try:  # the SSP and container carry the native FMUs wherever they can be built
        compiler()
        bench_build = "native"
    except NativeBuildError:
        bench_build = "python"
    built = _ensure_components(build_name or bench_build, dest_dir)
    if build_name and build_name != bench_build:
        built = _ensure_components(bench_build, dest_dir) or built
    plant, est = fmu_paths(bench_build, dest_dir)
    want = f"{bench_build} {_bench_stamp(plant, est)}"
    marks = [dest_dir / f"CollisionTestBench.{ext}.sources" for ext in ("ssp", "fmu")]
    if not all(m.exists() and m.read_text().strip() == want for m in marks):
        build_bench(dest_dir, bench_build)
        return True
    return built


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
        ssp, container = build_bench(args.dest, "native")
        print(f"written: {ssp}")
        print(f"built and validated: {container}")
    return 0
