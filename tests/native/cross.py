"""The tests' C hosts (driver.c, cosim.c) for another platform: compiled with that target's cross
compiler and run where this machine can run it (win64 under wine, aarch64 Linux under qemu-user).

macOS binaries are built but cannot run here: :func:`runner` says so with None.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
import zipfile
from pathlib import Path

from dobguard.fmi.nativebuild import NativeBuildError, Target, fmi_headers, host_target, target_compiler

#: The project's fuzz and trace host (either model, either FMI version).
DRIVER = Path(__file__).resolve().parent / "driver.c"
SANITIZE_HOST = ("-fsanitize=address,undefined", "-fno-sanitize-recover=all", "-g")

#: Where the aarch64 C library lives for qemu-user (Debian's libc6-dev-arm64-cross).
AARCH64_SYSROOT = Path("/usr/aarch64-linux-gnu")


def exe_name(target: Target, stem: str) -> str:
    return stem + (".exe" if target.suffix == ".dll" else "")


def runner(target: Target) -> tuple | None:
    """The command prefix that runs a program of ``target`` here ((), wine, qemu), or None."""
    if target == host_target():
        return ()
    if target.name == "win64" and shutil.which("wine"):
        return ("wine",)
    if target.name == "aarch64-linux" and shutil.which("qemu-aarch64") and AARCH64_SYSROOT.is_dir():
        return ("qemu-aarch64", "-L", str(AARCH64_SYSROOT))
    return None


def runner_env(target: Target) -> dict:
    """The environment of a run: no Python or preload variables; wine quiet, in its own prefix."""
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PYTHON", "LD_PRELOAD"))}
    env.pop("ASAN_OPTIONS", None)
    if target.name == "win64":
        env["WINEDEBUG"] = "-all"
        env.setdefault("WINEPREFIX", str(Path(tempfile.gettempdir()) / "dobguard-wine"))
    return env


def compile_host(source: Path, out: Path, target: Target, includes=(), defines=(), flags=()) -> Path:
    """Compile one host program for ``target`` (-Werror, as the FMUs)."""
    libs = [] if target.suffix == ".dll" else ["-ldl", "-lm"]
    cmd = [*target_compiler(target), "-std=c99", "-O1", "-Wall", "-Wextra", "-Werror", *flags,
           *(f"-I{i}" for i in includes), *(f"-D{d}" for d in defines), str(source), "-o", str(out), *libs]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise NativeBuildError(f"compiling {source.name} for {target.name} failed:\n{' '.join(cmd)}\n{proc.stderr}")
    return out


def extract(fmu: Path, dest: Path, fmi_version: int, target: Target) -> Path:
    """Unpack ``fmu`` into ``dest``; the path of ``target``'s binary in it."""
    with zipfile.ZipFile(fmu) as z:
        z.extractall(dest)
    binary = dest / "binaries" / target.folder(fmi_version) / (fmu.stem + target.suffix)
    if not binary.exists():
        raise FileNotFoundError(f"{fmu} has no {target.folder(fmi_version)} binary")
    return binary


def build_driver(fmu: Path, dest: Path, target: Target | None = None, sanitize: bool = False) -> tuple[Path, Path, Path]:
    """``driver.c`` compiled for ``target`` (default: the host) against ``fmu``'s own sources:
    (the program, the FMU's binary for that target, its resources folder)."""
    target = target or host_target()
    with zipfile.ZipFile(fmu) as z:
        z.extractall(dest / "fmu")
    binaries = dest / "fmu" / "binaries"
    binary = next(p for v in (2, 3) for p in [binaries / target.folder(v) / (fmu.stem + target.suffix)] if p.exists())
    exe = compile_host(DRIVER, dest / exe_name(target, "driver"), target,
                       includes=(dest / "fmu" / "sources", fmi_headers()), flags=SANITIZE_HOST if sanitize else ("-g",))
    return exe, binary, dest / "fmu" / "resources"
