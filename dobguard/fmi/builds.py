"""Single FMUs: where they go (the dist folder, one sub-folder per build), building the pythonfmu
ones, and keeping every build of the two components current.

The whole bench (these FMUs with the SSP and the container) is built by :mod:`dobguard.build`,
which sits above this layer and the bench's.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

#: Where the FMUs, the bench files and the results go: ``$DOBGUARD_DIST``, else ``dist/`` in the
#: folder the process started in (a checkout's root, or any folder a user works in).
DIST = Path(os.environ.get("DOBGUARD_DIST") or Path.cwd() / "dist").resolve()


#: The native FMUs a wheel ships, for every platform (``dobguard build --platforms all --prebuilt``
#: writes them; a checkout has none): ``native/`` and ``fmi3/`` as under the dist folder.
PREBUILT = Path(__file__).resolve().parent.parent / "data" / "fmus"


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


def _nc_variables():
    from nc_program.variables import VARIABLES
    return VARIABLES


def _workspace_variables():
    from machine_workspace.variables import VARIABLES
    return VARIABLES


_OPTIONS = dict(canGetAndSetFMUstate=True, canSerializeFMUstate=True, canHandleVariableCommunicationStepSize=True)
SPECS: dict[str, FmuSpec] = {
    "CollisionEstimator": FmuSpec("CollisionEstimator", "collision_estimator", "collision_estimator_fmu",
                                  _estimator_variables, _OPTIONS),
    "BallScrewAxis": FmuSpec("BallScrewAxis", "ballscrew_axis", "ballscrew_axis_fmu", _plant_variables, _OPTIONS),
    "NcProgram": FmuSpec("NcProgram", "nc_program", "nc_program_fmu", _nc_variables, _OPTIONS),
    "Workspace": FmuSpec("Workspace", "machine_workspace", "machine_workspace_fmu", _workspace_variables, _OPTIONS),
}


def source_digest(name: str) -> str:
    """SHA-256 over the sources an FMU is built from (wrapper, packages, shared base, build code)."""
    import hashlib

    spec = SPECS[name]
    here = Path(__file__).parent
    files = [(f"dobguard/fmi/{n}", here / n) for n in ("fmi_slave_base.py", "fmubuild.py")]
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


def prebuilt_current(name: str, fmi_version: int, platforms: tuple = ()) -> bool:
    """The package ships a native FMU of ``name`` built from the present sources (with ``platforms``)."""
    from .nativebuild import is_current

    return is_current(name, fmi_version, PREBUILT, platforms)


def install_prebuilt(name: str, fmi_version: int, dest_dir: Path, platforms: tuple = ()) -> Path | None:
    """Copy the shipped native FMU (and its stamp) into ``dest_dir`` where it matches the present sources.

    Returns
    -------
    Path or None
        The copy, or None where the package ships none that is current.
    """
    import shutil

    from .nativebuild import fmu_path

    if not prebuilt_current(name, fmi_version, platforms):
        return None
    src, dest = fmu_path(name, fmi_version, PREBUILT), fmu_path(name, fmi_version, dest_dir)
    dest.parent.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(src, dest)
    shutil.copyfile(src.with_suffix(".fmu.sources"), dest.with_suffix(".fmu.sources"))
    return dest


def natives_available() -> bool:
    """Native FMUs can be had here: a C compiler, or current prebuilt ones in the package."""
    from .nativebuild import MODELS, NativeBuildError, compiler

    try:
        compiler()
        return True
    except NativeBuildError:
        return all(prebuilt_current(name, 2) for name in MODELS)


def default_build(dest_dir: Path | None = None) -> str:
    """The build used where none is asked for: the native one where it is built.

    ``"native"`` if ``dest_dir`` (default ``dist/``) holds both native FMI 2.0
    FMUs; else ``"python"`` if it holds both pythonfmu FMUs; else ``"native"``
    if a C compiler is found or the package ships current native FMUs (so
    :func:`ensure_built` builds or copies them), else ``"python"``.
    """
    dest_dir = Path(dest_dir) if dest_dir is not None else DIST
    for name in ("native", "python"):
        if all(p.exists() for p in fmu_paths(name, dest_dir)):
            return name
    return "native" if natives_available() else "python"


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


def ensure_components(build_name: str, dest_dir: Path) -> bool:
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
        if install_prebuilt(name, v, dest_dir) is None:
            build_native(name, v, dest_dir)
    return bool(stale)


def build_natives(dest_dir: Path = DIST, names=None, platforms: tuple = (), prebuilt: bool = True) -> list[Path]:
    """The native FMI 2.0 and 3.0 FMUs (``dest_dir/native/``, ``dest_dir/fmi3/``): the package's
    prebuilt ones where they match the present sources and carry ``platforms``, else built here.

    Parameters
    ----------
    dest_dir : Path
        The dist folder.
    names : iterable of str, optional
        Native models to build (default: all of :data:`dobguard.fmi.nativebuild.MODELS`).
    platforms : tuple of Target, optional
        The binaries each carries (default: the host's; see
        :func:`dobguard.fmi.nativebuild.parse_platforms`).
    prebuilt : bool
        Take the shipped FMUs where they are current (False: always compile).

    Raises
    ------
    dobguard.fmi.nativebuild.NativeBuildError
        No C compiler for a platform (naming what installs it), or it failed.
    """
    from .nativebuild import MODELS, build_native

    out = []
    for name in (names if names is not None else MODELS):
        for version in (2, 3):
            copied = install_prebuilt(name, version, dest_dir, platforms) if prebuilt else None
            out.append(copied or build_native(name, version, dest_dir, platforms=platforms))
    return out
