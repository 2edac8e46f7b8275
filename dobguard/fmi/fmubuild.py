"""Build pythonfmu FMUs that pass ``fmpy.validation.validate_fmu`` and build reproducibly.

pythonfmu 0.7.0 writes a model description without units, without
``dependencies`` on the outputs, with a time-based GUID and date, and zips files
with their modification times.  :func:`build_python_fmu` builds with pythonfmu,
then rewrites ``modelDescription.xml`` from the component's variable table
(units, UnitDefinitions in schema order, ``dependencies=""`` for outputs
without direct feedthrough, a content-derived GUID, no date) and repacks the
archive in sorted order with fixed timestamps: same sources, same bytes.
"""

from __future__ import annotations

import hashlib
import io
import os
import shutil
import sys
import tempfile
import threading
import uuid
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path
from typing import Iterable, Mapping

#: SI base-unit exponents (and a ``factor`` where not 1) of every unit the components use.
BASE_UNITS: dict[str, dict[str, float]] = {
    "1": {},
    "1/min": {"s": -1, "factor": 1.0 / 60.0},
    "A": {"A": 1},
    "m": {"m": 1},
    "s": {"s": 1},
    "kg": {"kg": 1},
    "N": {"kg": 1, "m": 1, "s": -2},
    "m/s": {"m": 1, "s": -1},
    "m/s2": {"m": 1, "s": -2},
    "rad": {"rad": 1},
    "rad/s": {"rad": 1, "s": -1},
    "N.m/A": {"kg": 1, "m": 2, "s": -2, "A": -1},
    "N/(m/s)": {"kg": 1, "s": -1},
    "N/(m/s)/s": {"kg": 1, "s": -2},
    "N/m": {"kg": 1, "s": -2},
    "N.m": {"kg": 1, "m": 2, "s": -2},
    "kg.m2": {"kg": 1, "m": 2},
    "Pa": {"kg": 1, "m": -1, "s": -2},
    "Hz": {"s": -1},
    "1/s": {"s": -1},
    "m/s3": {"m": 1, "s": -3},
}

# Schema order of the children of fmiModelDescription (FMI 2.0).
_ORDER = ("ModelExchange", "CoSimulation", "UnitDefinitions", "TypeDefinitions", "LogCategories",
          "DefaultExperiment", "VendorAnnotations", "ModelVariables", "ModelStructure")
_FIXED_DATE = (1980, 1, 1, 0, 0, 0)
_GUID_NAMESPACE = uuid.UUID("6f1c1d1e-9a57-4c39-9f43-64d0b7c5a2e1")


def patch_model_description(xml_bytes: bytes, units: Mapping[str, str | None],
                            ranges: Mapping[str, tuple] | None = None) -> ET.Element:
    """Return the patched model description tree (GUID still to be set).

    Parameters
    ----------
    xml_bytes : bytes
        pythonfmu's modelDescription.xml.
    units : mapping
        Variable name to unit string (None for Integer/Boolean).
    ranges : mapping, optional
        Variable name to (min, max), either None: written as FMI ``min``/``max``.

    Every output gets ``dependencies=""``: no output of dobguard's FMUs depends
    directly on an input (their estimates and samples are published one step later).
    """
    root = ET.fromstring(xml_bytes)
    root.attrib.pop("generationDateAndTime", None)
    variables = root.find("ModelVariables")
    used_units: set[str] = set()
    for sv in variables.findall("ScalarVariable"):
        name = sv.get("name")
        unit = units.get(name)
        real = sv.find("Real")
        if unit is not None:
            if real is None:
                raise ValueError(f"variable '{name}' has unit '{unit}' but is not a Real")
            if unit not in BASE_UNITS:
                raise ValueError(f"unit '{unit}' of '{name}' has no entry in BASE_UNITS")
            real.set("unit", unit)
            used_units.add(unit)
        elif real is not None:
            raise ValueError(f"Real variable '{name}' has no unit in its variable table")
        typed = real if real is not None else sv.find("Integer")
        for attr, value in zip(("min", "max"), (ranges or {}).get(name, (None, None))):
            if value is not None:
                typed.set(attr, format_number(value))

    for old in root.findall("UnitDefinitions"):
        root.remove(old)
    root.append(unit_definitions(used_units))

    structure = root.find("ModelStructure")
    outputs = structure.find("Outputs")
    if outputs is not None:
        for unknown in outputs.findall("Unknown"):
            unknown.set("dependencies", "")
    # Outputs computed during initialization (initial="calculated") are initial
    # unknowns; no dependencies attribute = they may depend on every start value.
    for old in structure.findall("InitialUnknowns"):
        structure.remove(old)
    calculated = [i for i, sv in enumerate(variables.findall("ScalarVariable"), start=1)
                  if sv.get("causality") == "output" and sv.get("initial") == "calculated"]
    if calculated:
        init = ET.SubElement(structure, "InitialUnknowns")
        for i in calculated:
            ET.SubElement(init, "Unknown", index=str(i))
    # Children in schema order.
    children = sorted(list(root), key=lambda e: _ORDER.index(e.tag))
    for child in list(root):
        root.remove(child)
    root.extend(children)
    return root


def unit_definitions(units) -> ET.Element:
    """``UnitDefinitions`` for the given unit names (sorted), from :data:`BASE_UNITS` (FMI 2 and 3 alike)."""
    unit_defs = ET.Element("UnitDefinitions")
    for unit in sorted(units):
        if unit not in BASE_UNITS:
            raise ValueError(f"unit '{unit}' has no entry in BASE_UNITS")
        u = ET.SubElement(unit_defs, "Unit", name=unit)
        ET.SubElement(u, "BaseUnit", {k: (repr(v) if k == "factor" else str(v))
                                      for k, v in BASE_UNITS[unit].items()})
    return unit_defs


def format_number(value) -> str:
    """A number as written into a model description: shortest round-trip, integers without '.0'."""
    if isinstance(value, int) and not isinstance(value, bool):
        return str(value)
    return repr(float(value))


def build_python_fmu(script: Path, packages: Iterable[Path], dest: Path,
                     units: Mapping[str, str | None],
                     modules: Mapping[str, Path] | None = None,
                     ranges: Mapping[str, tuple] | None = None,
                     module_name: str | None = None,
                     **options) -> Path:
    """Build a pythonfmu FMU, patch its model description and repack it reproducibly.

    Parameters
    ----------
    script : Path
        The wrapper script (its stem is the bundled module name: keep it unique).
    packages : iterable of Path
        Package folders bundled into ``resources/``.
    dest : Path
        Output ``.fmu`` path.
    units, ranges : mapping
        See :func:`patch_model_description`.
    modules : mapping, optional
        Extra top-level modules bundled into ``resources/``: name in the FMU to source file.
    module_name : str, optional
        The wrapper's module name inside the FMU (default: the script's stem); a
        package's own ``fmu_wrapper.py`` is left out of the bundled package.
    **options
        CoSimulation capability flags passed to pythonfmu (e.g.
        ``canGetAndSetFMUstate=True``).

    Returns
    -------
    Path
        ``dest``.
    """
    from pythonfmu.builder import FmuBuilder

    script = Path(script).resolve()
    dest = Path(dest).resolve()
    dest.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="dobguard_build_") as tmp:
        # Copy sources so no __pycache__ or editor files from the tree get in.
        src = Path(tmp) / "src"
        src.mkdir()
        main = src / f"{module_name or script.stem}.py"
        shutil.copy2(script, main)
        bundled = []
        for pkg in packages:
            target = src / Path(pkg).name
            # The C twin beside the core belongs to the native build only; the wrapper is `main`.
            shutil.copytree(pkg, target, ignore=shutil.ignore_patterns("__pycache__", "*.pyc", "*.c", "*.h",
                                                                       "fmu_wrapper.py"))
            bundled.append(target)
        for mod_name, source in (modules or {}).items():
            shutil.copy2(source, src / mod_name)
            bundled.append(src / mod_name)
        raw = Path(tmp) / "raw.fmu"
        sys.path.insert(0, str(src))
        try:
            FmuBuilder.build_FMU(main, dest=raw, project_files=bundled, **options)
        finally:
            sys.path.remove(str(src))
        _repack(raw, dest, units, ranges)
    return dest


def _repack(raw: Path, dest: Path, units, ranges=None) -> None:
    with zipfile.ZipFile(raw) as zin:
        entries = {info.filename: zin.read(info) for info in zin.infolist()
                   if not info.is_dir() and "__pycache__" not in info.filename}
    root = patch_model_description(entries.pop("modelDescription.xml"), units, ranges)
    # Content-derived GUID: hash of every other entry and the description without GUID.
    root.set("guid", "")
    digest = hashlib.sha256()
    for name in sorted(entries):
        digest.update(name.encode() + b"\0" + entries[name] + b"\0")
    digest.update(ET.tostring(root))
    root.set("guid", "{" + str(uuid.uuid5(_GUID_NAMESPACE, digest.hexdigest())) + "}")
    ET.indent(root)
    buf = io.BytesIO()
    ET.ElementTree(root).write(buf, encoding="UTF-8", xml_declaration=True)
    entries["modelDescription.xml"] = buf.getvalue() + b"\n"
    write_zip(dest, entries)


def write_zip(dest: Path, entries: Mapping[str, bytes], executable: tuple[str, ...] = ()) -> Path:
    """Write a reproducible archive: sorted entries, fixed timestamps and modes, atomic rename.

    Parameters
    ----------
    dest : Path
        Output file.
    entries : mapping
        Archive name to content.
    executable : tuple of str
        Name prefixes that get mode 0755 (shared libraries), the rest 0644.
    """
    dest = Path(dest)
    dest.parent.mkdir(parents=True, exist_ok=True)
    # a name of this writer's own (process and thread): two builds into one folder at once each write a
    # whole archive and rename it into place, instead of one renaming the other's file away
    part = dest.with_name(f"{dest.name}.{os.getpid()}-{threading.get_ident()}.part")
    with zipfile.ZipFile(part, "w", compression=zipfile.ZIP_DEFLATED) as zout:
        for name in sorted(entries):
            info = zipfile.ZipInfo(name, date_time=_FIXED_DATE)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = (0o755 if name.startswith(executable) and executable else 0o644) << 16
            zout.writestr(info, entries[name])
    part.replace(dest)
    return dest
