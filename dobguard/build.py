"""Build the whole bench into ``dist/``: every FMU of every build, the SSPs and the containers, validated.

Run from a source checkout: ``python build_fmu.py`` or ``dobguard build``.  This module sits above
the FMI layer (:mod:`dobguard.fmi`: single FMUs) and the bench (:mod:`dobguard.bench`: the SSP and
the container it writes); nothing below it imports it.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .fmi.builds import DIST, SPECS, build, build_natives, default_build, ensure_components, fmu_paths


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
    from .bench.container import build_container
    from .bench.ssp import write_ssp

    dest_dir = Path(dest_dir)
    build_name = build_name or default_build(dest_dir)
    if build_name == "fmi3":
        raise ValueError("the SSP and the container pack FMI 2.0 FMUs: use build 'native' or 'python'")
    ensure_components(build_name, dest_dir)
    plant, est = fmu_paths(build_name, dest_dir)
    ssp = write_ssp(dest_dir / "CollisionTestBench.ssp", plant, est)
    container = build_container(dest_dir / "CollisionTestBench.fmu", plant, est)
    _validated_and_stamped(ssp, container, f"{build_name} {_bench_stamp(plant, est)}")
    return ssp, container


def _validated_and_stamped(ssp: Path, container: Path, stamp: str) -> None:
    """Validate the container with fmpy; the record of what both were written from beside each."""
    from fmpy.validation import validate_fmu

    problems = validate_fmu(str(container))
    if problems:
        raise RuntimeError(f"{container} fails fmpy validation:\n" + "\n".join(problems))
    for path in (ssp, container):
        path.with_suffix(path.suffix + ".sources").write_text(stamp + "\n")


def build_machine(dest_dir: Path = DIST, build_name: str | None = None) -> tuple[Path, Path]:
    """Write the machine's SSP ``Machine.ssp`` (:mod:`dobguard.machine.ssp`) and its container ``Machine.fmu``
    (:mod:`dobguard.machine.container`, validated) from the FMI 2.0 FMUs of ``build_name`` (default
    :func:`default_build`), built here if missing."""
    from .machine.bench import machine_fmus
    from .machine.container import build_machine_container
    from .machine.ssp import write_machine_ssp

    dest_dir = Path(dest_dir)
    build_name = build_name or default_build(dest_dir)
    if build_name == "fmi3":
        raise ValueError("the machine's SSP and container pack FMI 2.0 FMUs: use build 'native' or 'python'")
    fmus = machine_fmus(build_name, dest_dir)
    ssp = write_machine_ssp(dest_dir / "Machine.ssp", fmus)
    container = build_machine_container(dest_dir / "Machine.fmu", fmus)
    _validated_and_stamped(ssp, container, f"{build_name} {_machine_stamp(fmus)}")
    return ssp, container


def _machine_stamp(fmus) -> str:
    import hashlib

    h = hashlib.sha256()
    for model in sorted(fmus):
        h.update(model.encode() + b"\0" + Path(fmus[model]).read_bytes() + b"\0")
    # the parameter sets come from the shipped programs and the start values' code
    from .machine import bench, container, ssp
    for module in (bench, container, ssp):
        h.update(Path(module.__file__).read_bytes())
    return h.hexdigest()


def ensure_built(dest_dir: Path = DIST, build_name: str | None = None) -> bool:
    """Build what is missing or out of date in ``dest_dir``; True if it built anything.

    The FMUs of ``build_name`` (default :func:`default_build`), and the SSP and
    container from the default build.
    """
    from .fmi.builds import natives_available

    dest_dir = Path(dest_dir)
    # the SSP and container carry the native FMUs wherever they can be built or are shipped
    bench_build = "native" if natives_available() else "python"
    built = ensure_components(build_name or bench_build, dest_dir)
    if build_name and build_name != bench_build:
        built = ensure_components(bench_build, dest_dir) or built
    plant, est = fmu_paths(bench_build, dest_dir)
    want = f"{bench_build} {_bench_stamp(plant, est)}"
    marks = [dest_dir / f"CollisionTestBench.{ext}.sources" for ext in ("ssp", "fmu")]
    if not all(m.exists() and m.read_text().strip() == want for m in marks):
        build_bench(dest_dir, bench_build)
        return True
    return built


def machine_ssp_current(dest_dir: Path = DIST, build_name: str = "native") -> bool:
    """``dest_dir/Machine.ssp`` was written from the present FMUs of ``build_name`` and the present code."""
    from .machine.bench import machine_fmus

    mark = Path(dest_dir) / "Machine.ssp.sources"
    return mark.exists() and mark.read_text().strip() == \
        f"{build_name} {_machine_stamp(machine_fmus(build_name, dest_dir))}"


def main(argv: list[str] | None = None) -> int:
    """Command line: build the named FMUs (default all, and the bench SSP and container)."""
    from .fmi.builds import PREBUILT, prebuilt_current
    from .fmi.nativebuild import MODELS, TARGETS, NativeBuildError, parse_platforms, stamp_platforms

    parser = argparse.ArgumentParser(description="Build and validate the dobguard FMUs and the bench.")
    parser.add_argument("names", nargs="*", help=f"FMUs to build (default all: {', '.join(SPECS)}, "
                                                 "then CollisionTestBench.ssp and .fmu, Machine.ssp and .fmu)")
    parser.add_argument("--dest", type=Path, default=DIST, help="output folder (default: dist/)")
    parser.add_argument("--platforms", default=None,
                        help="binaries of the native FMUs: 'all' or a comma list of "
                             f"{', '.join(TARGETS)} (default: this machine's)")
    parser.add_argument("--prebuilt", action="store_true",
                        help="write the native FMUs (for --platforms) into the package, where a wheel built "
                             "after it ships them; nothing else is built")
    args = parser.parse_args(argv)
    unknown = [n for n in args.names if n not in SPECS]
    if unknown:  # before any work: a typo builds nothing
        raise ValueError(f"unknown FMU {', '.join(repr(n) for n in unknown)}; known: {', '.join(SPECS)}")
    platforms = parse_platforms(args.platforms) if args.platforms else ()
    natives = [n for n in (args.names or list(MODELS)) if n in MODELS]
    if args.prebuilt:
        try:
            for path in build_natives(PREBUILT, natives, platforms, prebuilt=False):
                print(f"built and validated: {path} (native, {', '.join(stamp_platforms(path))}; shipped in a wheel)")
        except NativeBuildError as exc:
            print(f"native FMUs not built: {exc}", file=sys.stderr)
            return 1
        return 0
    for name in args.names or list(SPECS):
        path = build(name, args.dest)
        print(f"built and validated: {path}")
    try:
        for name in natives:
            shipped = [prebuilt_current(name, v, platforms) for v in (2, 3)]
            for path, copied in zip(build_natives(args.dest, [name], platforms), shipped):
                how = "copied, as shipped in the package" if copied else "built and validated"
                print(f"{how}: {path} (native, {', '.join(stamp_platforms(path))})")
    except NativeBuildError as exc:
        print(f"native FMUs not built: {exc}", file=sys.stderr)
        return 1
    if not args.names:
        ssp, container = build_bench(args.dest, "native")
        print(f"written: {ssp}")
        print(f"built and validated: {container}")
        ssp, container = build_machine(args.dest, "native")
        print(f"written: {ssp}")
        print(f"built and validated: {container}")
    print("(each FMU's .fmu.sources beside it records what it was built from: the digest of its sources and "
          "the compiler flags; a later build or run rebuilds an FMU whose record no longer matches)")
    return 0
