"""Compile, package and validate the native (C) FMUs: FMI 2.0 and FMI 3.0, binary and source.

``dist/native/<Model>.fmu`` is the FMI 2.0 build, ``dist/fmi3/<Model>.fmu`` the
FMI 3.0 one; both carry the linux64 binary and ``sources/`` (a Windows or macOS
user compiles them with ``fmpy.build.build_platform_binary``).  The FMI headers
come from the installed ``fmpy`` package (``fmpy/c-code``), never from this
repository.  The flags keep IEEE semantics: the C core is bit-equal to the
Python core only without contraction into FMA and without fast-math.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path

from .fmubuild import write_zip
from .nativegen import NativeModel, build_description, model_description, unity_source, variables_header

#: Output folder of each FMI version's native build, under the dist folder.
FOLDER = {2: "native", 3: "fmi3"}
PLATFORM = {2: "linux64", 3: "x86_64-linux"}
#: Flags of every native build: C99, warnings as errors, no FMA contraction, no fast-math.
CFLAGS = ("-std=c99", "-O2", "-ffp-contract=off", "-fno-fast-math", "-fPIC", "-fvisibility=hidden",
          "-Wall", "-Wextra", "-Wpedantic", "-Werror")
SANITIZE = ("-fsanitize=address,undefined", "-fno-omit-frame-pointer", "-fno-sanitize-recover=all", "-g")


class NativeBuildError(RuntimeError):
    """The C compiler is missing or failed; the message carries its output."""


def fmi_headers() -> Path:
    """Folder of the FMI 2.0 and 3.0 headers shipped with the installed fmpy."""
    import fmpy

    return Path(fmpy.__file__).resolve().parent / "c-code"


def compiler() -> str:
    """The C compiler: ``$CC``, else ``cc``, else ``gcc``; NativeBuildError if none."""
    for name in filter(None, (os.environ.get("CC"), "cc", "gcc")):
        path = shutil.which(name)
        if path:
            return path
    raise NativeBuildError("no C compiler found (set CC, or install gcc): the native FMUs cannot be built")


def estimator_model() -> NativeModel:
    """The CollisionEstimator as a native FMU."""
    import collision_estimator
    from collision_estimator.variables import VARIABLES

    return NativeModel(
        "CollisionEstimator", VARIABLES, Path(collision_estimator.__file__).resolve().parent,
        "Disturbance-observer tool-collision estimator for a ball-screw feed axis (Koike et al., Procedia "
        "CIRP 14, 2014). Native C build, bit-equal to the Python core. Runtime: none (C99, libc and libm "
        "only). Any communication step works: a step [t, t+H) runs every sample t0 + n*sample_time inside "
        "it with the inputs held; DefaultExperiment stepSize is the default sample_time.",
        (0.0, 0.1, 0.000125), output_initial="exact")


def plant_model() -> NativeModel:
    """The BallScrewAxis plant as a native FMU (its impact profiles under ``resources/profiles``)."""
    import ballscrew_axis
    from ballscrew_axis.core import PROFILES_DIR
    from ballscrew_axis.variables import VARIABLES

    return NativeModel(
        "BallScrewAxis", VARIABLES, Path(ballscrew_axis.__file__).resolve().parent,
        "Servo-driven ball-screw feed axis (cascade P/PI drive, current lag, Karnopp friction, 20-bit "
        "encoder, seeded noise, impact and cutting-force profiles) after Koike et al., Procedia CIRP 14, "
        "2014. Native C build, bit-equal to the Python core (its noise generator included). Runtime: none "
        "(C99, libc and libm only). A communication step [t, t+H) runs every sample t0 + n*sample_time "
        "inside it with the stop input held; a bare impact_table file name is looked up in the FMU's "
        "resources/ and resources/profiles/.",
        (0.0, 0.7, 0.000125), output_initial="calculated",
        resource_dirs=(("profiles", Path(PROFILES_DIR)),))


#: Native models by name.
MODELS = {"CollisionEstimator": estimator_model, "BallScrewAxis": plant_model}


@dataclass(frozen=True)
class Sources:
    """Every file of an FMU's sources/ folder: name to bytes."""

    files: dict

    def write(self, folder: Path) -> None:
        folder.mkdir(parents=True, exist_ok=True)
        for name, data in self.files.items():
            (folder / name).write_bytes(data)


def sources(model: NativeModel, fmi_version: int) -> Sources:
    """The generated and hand-written C sources of one FMU (what ships in ``sources/``)."""
    files = {name: path.read_bytes() for name, path in model.source_files(fmi_version).items()}
    files["variables.h"] = variables_header(model).encode()
    files["all.c"] = unity_source(model, fmi_version).encode()
    if fmi_version == 3:
        files["buildDescription.xml"] = build_description(model)
    return Sources(files)


def compile_shared(src_dir: Path, out: Path, fmi_version: int, extra_flags: tuple = ()) -> Path:
    """Compile ``src_dir/all.c`` into the shared library ``out``.

    Relative paths and no debug information make the library byte-identical
    across build folders.
    """
    cmd = [compiler(), *CFLAGS, *extra_flags, f"-DFMI_VERSION={fmi_version}", f"-I{fmi_headers()}", "-I.",
           "-shared", "-o", str(out.resolve()), "all.c", "-lm", "-Wl,-z,defs"]
    proc = subprocess.run(cmd, cwd=src_dir, capture_output=True, text=True)
    if proc.returncode != 0:
        raise NativeBuildError(f"compiling {out.name} failed:\n{' '.join(cmd)}\n{proc.stdout}{proc.stderr}")
    return out


def fmu_path(name: str, fmi_version: int, dest_dir: Path) -> Path:
    """Where the native FMU of ``name`` and ``fmi_version`` goes under ``dest_dir``."""
    return Path(dest_dir) / FOLDER[fmi_version] / f"{name}.fmu"


def build_native(name: str | NativeModel, fmi_version: int, dest_dir: Path, validate: bool = True,
                 extra_flags: tuple = (), dest: Path | None = None) -> Path:
    """Build one native FMU (binary + sources), validate it and stamp its source digest.

    Parameters
    ----------
    name : str or NativeModel
        A key of :data:`MODELS`, or a model description of another component.
    fmi_version : int
        2 or 3.
    dest_dir : Path
        The dist folder; the FMU goes to ``dest_dir/native/`` (FMI 2) or ``dest_dir/fmi3/``.
    validate : bool
        Run ``fmpy.validation.validate_fmu`` and raise if it finds problems.
    extra_flags : tuple of str
        More compiler flags (e.g. :data:`SANITIZE` for the tests' instrumented build).
    dest : Path, optional
        Explicit output path (default: :func:`fmu_path`).

    Returns
    -------
    Path
        The ``.fmu``.
    """
    model = name if isinstance(name, NativeModel) else MODELS[name]()
    name = model.name
    src = sources(model, fmi_version)
    dest = Path(dest) if dest is not None else fmu_path(name, fmi_version, dest_dir)
    with tempfile.TemporaryDirectory(prefix="dobguard_native_") as tmp:
        src_dir = Path(tmp) / "sources"
        src.write(src_dir)
        lib = compile_shared(src_dir, Path(tmp) / f"{name}.so", fmi_version, extra_flags)
        entries = {"modelDescription.xml": model_description(model, fmi_version),
                   f"binaries/{PLATFORM[fmi_version]}/{name}.so": lib.read_bytes()}
        entries.update({f"sources/{n}": data for n, data in src.files.items()})
        entries.update({f"resources/{n}": path.read_bytes() for n, path in model.resource_files().items()})
        write_zip(dest, entries, executable=("binaries/",))
    if validate:
        from fmpy.validation import validate_fmu

        problems = validate_fmu(str(dest))
        if problems:
            raise RuntimeError(f"{dest} fails fmpy validation:\n" + "\n".join(problems))
    dest.with_suffix(".fmu.sources").write_text(stamp(model, extra_flags) + "\n")
    return dest


def stamp(model: NativeModel, extra_flags: tuple = ()) -> str:
    """What a native FMU was built from: source digest, flags and compiler."""
    return f"{model.digest()} {' '.join(CFLAGS + tuple(extra_flags))}"


def is_current(name: str, fmi_version: int, dest_dir: Path) -> bool:
    """The native FMU exists and was built from the present sources with the present flags."""
    path = fmu_path(name, fmi_version, dest_dir)
    mark = path.with_suffix(".fmu.sources")
    return path.exists() and mark.exists() and mark.read_text().strip() == stamp(MODELS[name]())
