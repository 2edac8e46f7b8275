"""Compile, package and validate the native (C) FMUs: FMI 2.0 and FMI 3.0, binary and source.

``dist/native/<Model>.fmu`` is the FMI 2.0 build, ``dist/fmi3/<Model>.fmu`` the
FMI 3.0 one; both carry ``sources/`` and a binary for the host platform, or for
every platform of :data:`TARGETS` asked for (``dobguard build --platforms all``:
Linux x86_64 and aarch64, Windows x86_64, macOS x86_64 and arm64, cross-compiled
with Debian's MinGW-w64 and aarch64 GCC and the ``ziglang`` package's clang).
The FMI headers come from the installed ``fmpy`` package (``fmpy/c-code``), never
from this repository.  The flags keep IEEE semantics on every target: the C core
is bit-equal to the Python core only without contraction into FMA (aarch64 and
clang contract by default) and without fast-math.
"""

from __future__ import annotations

import os
import platform
import shutil
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

from .fmubuild import write_zip
from .nativegen import NativeModel, build_description, model_description, unity_source, variables_header

#: Output folder of each FMI version's native build, under the dist folder.
FOLDER = {2: "native", 3: "fmi3"}
#: Flags of every native build on every target: C99, warnings as errors, no FMA contraction, no fast-math.
CFLAGS = ("-std=c99", "-O2", "-ffp-contract=off", "-fno-fast-math", "-fPIC", "-fvisibility=hidden",
          "-Wall", "-Wextra", "-Wpedantic", "-Werror")


@dataclass(frozen=True)
class Target:
    """A platform a native FMU carries a binary for.

    Parameters
    ----------
    name : str
        The FMI 2.0 ``binaries/`` folder (as FMPy names the aarch64 ones), and the name
        ``--platforms`` takes.
    fmi3 : str
        The FMI 3.0 platform tuple.
    suffix : str
        Of the shared library.
    cc : tuple of str
        The cross compiler's command; empty: the host's (:func:`compiler`).
    flags : tuple of str
        Linker flags of the target (after :data:`CFLAGS`); ``{library}`` stands for the library's file name.
    provider : str
        What installs the compiler (said when it is missing).
    """

    name: str
    fmi3: str
    suffix: str
    cc: tuple
    flags: tuple
    provider: str

    def folder(self, fmi_version: int) -> str:
        """The ``binaries/`` folder of this target in an FMU of ``fmi_version``."""
        return self.name if fmi_version == 2 else self.fmi3


def _zig(triple: str) -> tuple:
    return (sys.executable, "-m", "ziglang", "cc", "-target", triple)


_ELF = ("-Wl,-z,defs",)
#: Mach-O: the install name is the file's own, no debug map (it would carry the build folder).
_MACHO = ("-Wl,-install_name,@rpath/{library}", "-Wl,-S")
#: Every platform a build can carry; each links to a library that depends on nothing of its build
#: folder (PE: no time stamp, a fixed image base; ELF, Mach-O: no debug information).
TARGETS = {
    "linux64": Target("linux64", "x86_64-linux", ".so", (), _ELF, "gcc (the host's compiler)"),
    "win64": Target("win64", "x86_64-windows", ".dll", ("x86_64-w64-mingw32-gcc",),
                    ("-static-libgcc", "-s", "-Wl,--no-insert-timestamp", "-Wl,--disable-auto-image-base"),
                    "Debian's gcc-mingw-w64-x86-64 (apt-get install gcc-mingw-w64-x86-64)"),
    "aarch64-linux": Target("aarch64-linux", "aarch64-linux", ".so", ("aarch64-linux-gnu-gcc",), _ELF,
                            "Debian's gcc-aarch64-linux-gnu (apt-get install gcc-aarch64-linux-gnu)"),
    "darwin64": Target("darwin64", "x86_64-darwin", ".dylib", _zig("x86_64-macos"), _MACHO,
                       "the ziglang package (pip install ziglang)"),
    "aarch64-darwin": Target("aarch64-darwin", "aarch64-darwin", ".dylib", _zig("aarch64-macos"), _MACHO,
                             "the ziglang package (pip install ziglang)"),
}


#: How each platform's binary is checked here (said in the model description of a build that carries it).
CHECKED = {"linux64": "run and tested", "win64": "tested under wine", "aarch64-linux": "tested under qemu-user",
           "darwin64": "built and inspected, not run", "aarch64-darwin": "built and inspected, not run"}


def platforms_note(targets: tuple, fmi_version: int) -> str:
    """The sentence a multi-platform build's model description ends with: each binary and how it was checked."""
    if len(targets) < 2:
        return ""
    return "Binaries: " + ", ".join(f"{t.folder(fmi_version)} ({CHECKED[t.name]})" for t in targets) + "."


def host_target() -> Target:
    """The target of the machine this runs on (its compiler builds it)."""
    system, machine = platform.system(), platform.machine().lower()
    arm = machine in ("arm64", "aarch64")
    if system == "Darwin":
        return TARGETS["aarch64-darwin" if arm else "darwin64"]
    if system == "Windows":
        return TARGETS["win64"]
    return TARGETS["aarch64-linux" if arm else "linux64"]


def parse_platforms(text: str) -> tuple[Target, ...]:
    """``"all"`` or a comma list of :data:`TARGETS` names (the host's first where it is among them).

    Raises
    ------
    ValueError
        An unknown name, naming the known ones.
    """
    names = list(TARGETS) if text.strip() == "all" else [t.strip() for t in text.split(",") if t.strip()]
    unknown = [n for n in names if n not in TARGETS]
    if unknown or not names:
        raise ValueError(f"unknown platform {', '.join(unknown) or repr(text)}; known: all, {', '.join(TARGETS)}")
    host = host_target().name
    return tuple(TARGETS[n] for n in sorted(dict.fromkeys(names), key=lambda n: (n != host, list(TARGETS).index(n))))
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


def nc_model() -> NativeModel:
    """The NC as a native FMU (the shipped programs' path tables under ``resources/programs``)."""
    import nc_program
    from nc_program.core import PROGRAMS_DIR
    from nc_program.variables import PROGRAMS, VARIABLES

    return NativeModel(
        "NcProgram", VARIABLES, Path(nc_program.__file__).resolve().parent,
        "A machine's NC playing a planned part program (dobguard machine --plan): position, velocity and "
        "acceleration references of x, y and z at the drives' sample rate, one sample ahead, the cutting signal "
        "and the program line. Native C build, bit-equal to the Python core. Runtime: none (C99, libc and libm "
        "only). A bare path_table file name is looked up in the FMU's resources/ and resources/programs/.",
        (0.0, 12.0, 0.000125), output_initial="calculated",
        resource_dirs=(("programs", Path(PROGRAMS_DIR)),), string_lists=(("NC_PROGRAMS", PROGRAMS),))


def workspace_model() -> NativeModel:
    """The machine's workspace as a native FMU."""
    import machine_workspace
    from machine_workspace.variables import VARIABLES

    return NativeModel(
        "Workspace", VARIABLES, Path(machine_workspace.__file__).resolve().parent,
        "The machine's workspace: the tool (cutting the workpiece where the spindle turns, else touching, "
        "bending or buckling until it breaks) and the holder against workpiece, fixture and table as "
        "axis-aligned boxes; contact force on each axis for the drives. Native C build, bit-equal to the Python "
        "core. Runtime: none (C99, libc and libm only). A communication step [t, t+H) runs every sample t0 + "
        "n*sample_time inside it with the inputs held.",
        (0.0, 0.1, 0.000125), output_initial="calculated")


#: Native models by name.
MODELS = {"CollisionEstimator": estimator_model, "BallScrewAxis": plant_model, "NcProgram": nc_model,
          "Workspace": workspace_model}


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


def target_compiler(target: Target) -> list[str]:
    """The command that compiles for ``target``; NativeBuildError naming what installs it if missing."""
    if target == host_target():
        return [compiler()]
    if not target.cc:
        raise NativeBuildError(f"no compiler for {target.name} on this machine (it is the host's target of another "
                               f"system): build it there, or leave it out of --platforms")
    if target.cc[0] == sys.executable:
        import importlib.util

        if importlib.util.find_spec("ziglang") is None:
            raise NativeBuildError(f"no compiler for {target.name}: install {target.provider}")
    elif shutil.which(target.cc[0]) is None:
        raise NativeBuildError(f"no compiler for {target.name} ({target.cc[0]} not found): install {target.provider}")
    return list(target.cc)


def compile_shared(src_dir: Path, out: Path, fmi_version: int, extra_flags: tuple = (),
                   target: Target | None = None) -> Path:
    """Compile ``src_dir/all.c`` into the shared library ``out`` for ``target`` (default: the host).

    Relative paths and no debug information make the library byte-identical
    across build folders.
    """
    target = target or host_target()
    flags = [f.format(library=out.name) for f in target.flags]  # {library}: the file's own name
    cmd = [*target_compiler(target), *CFLAGS, *extra_flags, f"-DFMI_VERSION={fmi_version}", f"-I{fmi_headers()}",
           "-I.", "-shared", "-o", str(out.resolve()), "all.c", "-lm", *flags]
    env = dict(os.environ)
    if target.cc[:1] == (sys.executable,):
        # zig's cache: one per user, not the build folder (so the output does not depend on it)
        env.setdefault("ZIG_GLOBAL_CACHE_DIR", str(Path(tempfile.gettempdir()) / "dobguard-zig-cache"))
    proc = subprocess.run(cmd, cwd=src_dir, capture_output=True, text=True, env=env)
    if proc.returncode != 0:
        raise NativeBuildError(f"compiling {out.name} for {target.name} failed:\n{' '.join(cmd)}\n"
                               f"{proc.stdout}{proc.stderr}")
    return out


def fmu_path(name: str, fmi_version: int, dest_dir: Path) -> Path:
    """Where the native FMU of ``name`` and ``fmi_version`` goes under ``dest_dir``."""
    return Path(dest_dir) / FOLDER[fmi_version] / f"{name}.fmu"


def build_native(name: str | NativeModel, fmi_version: int, dest_dir: Path, validate: bool = True,
                 extra_flags: tuple = (), dest: Path | None = None, platforms: tuple = ()) -> Path:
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
    platforms : tuple of Target, optional
        The binaries it carries (default: the host's alone); see :func:`parse_platforms`.

    Returns
    -------
    Path
        The ``.fmu``.
    """
    model = name if isinstance(name, NativeModel) else MODELS[name]()
    name = model.name
    src = sources(model, fmi_version)
    dest = Path(dest) if dest is not None else fmu_path(name, fmi_version, dest_dir)
    targets = tuple(platforms) or (host_target(),)
    with tempfile.TemporaryDirectory(prefix="dobguard_native_") as tmp:
        src_dir = Path(tmp) / "sources"
        src.write(src_dir)
        entries = {"modelDescription.xml": model_description(model, fmi_version, platforms_note(targets, fmi_version))}
        for target in targets:
            out = Path(tmp) / target.name / f"{name}{target.suffix}"
            out.parent.mkdir()
            lib = compile_shared(src_dir, out, fmi_version, extra_flags, target)
            entries[f"binaries/{target.folder(fmi_version)}/{name}{target.suffix}"] = lib.read_bytes()
        entries.update({f"sources/{n}": data for n, data in src.files.items()})
        entries.update({f"resources/{n}": path.read_bytes() for n, path in model.resource_files().items()})
        write_zip(dest, entries, executable=("binaries/",))
    if validate:
        from fmpy.validation import validate_fmu

        problems = validate_fmu(str(dest))
        if problems:
            raise RuntimeError(f"{dest} fails fmpy validation:\n" + "\n".join(problems))
    dest.with_suffix(".fmu.sources").write_text(
        stamp(model, extra_flags) + "\n" + "platforms: " + " ".join(t.name for t in targets) + "\n")
    return dest


def stamp(model: NativeModel, extra_flags: tuple = ()) -> str:
    """What a native FMU was built from: source digest and flags (the first line of its ``.fmu.sources``;
    the second names the platforms it carries)."""
    return f"{model.digest()} {' '.join(CFLAGS + tuple(extra_flags))}"


def stamp_platforms(path: Path) -> tuple[str, ...]:
    """The platforms a native FMU's stamp says it carries (older stamps: the host's)."""
    lines = Path(path).with_suffix(".fmu.sources").read_text().splitlines()
    for line in lines[1:]:
        if line.startswith("platforms:"):
            return tuple(line.split(":", 1)[1].split())
    return (host_target().name,)


def is_current(name: str, fmi_version: int, dest_dir: Path, platforms: tuple = ()) -> bool:
    """The native FMU exists, was built from the present sources with the present flags, and carries
    the host's binary (and those of ``platforms``)."""
    path = fmu_path(name, fmi_version, dest_dir)
    mark = path.with_suffix(".fmu.sources")
    if not (path.exists() and mark.exists()):
        return False
    lines = mark.read_text().splitlines()
    want = {t.name for t in platforms} | {host_target().name}
    return bool(lines) and lines[0].strip() == stamp(MODELS[name]()) and want <= set(stamp_platforms(path))
