"""Generate a native FMU's C header and model descriptions from its component's variable table.

The variable table (``variables.py`` beside each Python core) stays the one
source: from it this module writes

- ``variables.h``: value references (the table's order, as in the pythonfmu
  build), the ``ModelVars`` struct, the ``VAR_INFO`` table the FMI layer checks
  calls against (type, causality, declared range), the defaults as hex-float
  literals (C holds exactly the value Python computed) and the tokens;
- the FMI 2.0 and FMI 3.0 model descriptions (units from
  :data:`dobguard.fmi.fmubuild.BASE_UNITS`, ranges, no direct feedthrough) and FMI 3's
  ``buildDescription.xml``;
- ``all.c``, the unity file that makes the whole FMU one translation unit.

Nothing here compiles; :mod:`dobguard.fmi.nativebuild` does.
"""

from __future__ import annotations

import hashlib
import uuid
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

from .fmubuild import format_number, unit_definitions

NATIVE_DIR = Path(__file__).resolve().parent / "native"
#: The shared FMI layer (model.h is the contract a model's core.c implements).
LAYER_FILES = ("model.h", "fmu_state.h", "fmu_core.h", "fmu_core.c")
API_FILE = {2: "fmi2_api.c", 3: "fmi3_api.c"}
#: Value reference of FMI 3's independent variable ``time``, outside the table's.
VR_TIME = 1000000
#: Bytes of a String variable in the C layer, its NUL included (model.h DOB_STRING_LENGTH).
DOB_STRING_LENGTH = 1024
_TOKEN_NAMESPACE = uuid.UUID("0b7f4c53-61f4-4d0e-9f2a-5d7e9e1c2a90")
_C_TYPE = {"Real": "double", "Integer": "int32_t", "Boolean": "int32_t", "String": "char"}
_VT = {"Real": "VT_REAL", "Integer": "VT_INTEGER", "Boolean": "VT_BOOLEAN", "String": "VT_STRING"}
_CA = {"parameter": "CA_PARAMETER", "input": "CA_INPUT", "output": "CA_OUTPUT"}
_FMI3_TYPE = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean", "String": "String"}
LOG_CATEGORIES = (("logEvents", "Instantiation, initialization and other lifecycle events"),
                  ("logStatusWarning", "Warnings: a communication step that is not a multiple of sample_time"),
                  ("logStatusError", "Errors: refused calls, parameters and inputs, naming the variable"))


@dataclass(frozen=True)
class NativeModel:
    """A component as a native FMU: its table, its C core and what the model description says.

    Parameters
    ----------
    name : str
        ``modelName`` and ``modelIdentifier`` (the same as the pythonfmu build's).
    variables : tuple
        The component's variable table.
    core_dir : Path
        Folder of the model's ``core.c`` and ``core.h``.
    description : str
        Model description text.
    default_experiment : tuple of float
        (startTime, stopTime, stepSize).
    output_initial : str
        ``"exact"`` (outputs hold their start values until the first step) or
        ``"calculated"`` (initialization computes them).
    core_files : tuple of str
        The model's C files in ``core_dir``.
    resource_dirs : tuple of (str, Path)
        Folders packed under ``resources/``: (name there, folder), e.g. the
        plant's impact profiles.
    string_lists : tuple of (str, tuple of str)
        Lists of names the C core reads from ``variables.h``: (C name, names), each a
        ``const char *const NAME[]`` with ``NAME_COUNT`` (the NC's shipped programs).
    """

    name: str
    variables: tuple
    core_dir: Path
    description: str
    default_experiment: tuple
    output_initial: str = "exact"
    core_files: tuple = field(default=("core.h", "core.c"))
    resource_dirs: tuple = ()
    string_lists: tuple = ()

    def resource_files(self) -> dict[str, Path]:
        """Files under the FMU's ``resources/``: path there to file."""
        files = {}
        for name, folder in self.resource_dirs:
            for path in sorted(Path(folder).iterdir()):
                if path.is_file() and not path.name.startswith("."):
                    files[f"{name}/{path.name}"] = path
        return files

    def source_files(self, fmi_version: int) -> dict[str, Path]:
        """Hand-written C files of this FMU: sources/ name to path."""
        files = {name: NATIVE_DIR / name for name in LAYER_FILES + (API_FILE[fmi_version],)}
        files.update({name: Path(self.core_dir) / name for name in self.core_files})
        return files

    def digest(self) -> str:
        """SHA-256 over the table, the C sources of both versions and this generator."""
        h = hashlib.sha256(self.name.encode() + b"\0" + repr(self.variables).encode() + b"\0"
                           + repr((self.description, self.default_experiment, self.output_initial, self.string_lists)).encode())
        paths = {**self.source_files(2), **self.source_files(3)}
        paths.update({f"resources/{name}": path for name, path in self.resource_files().items()})
        for name in sorted(paths):
            h.update(name.encode() + b"\0" + paths[name].read_bytes() + b"\0")
        h.update(Path(__file__).read_bytes())
        return h.hexdigest()

    def token(self, fmi_version: int) -> str:
        """Content-derived GUID / instantiation token: a state blob cannot cross builds."""
        return "{" + str(uuid.uuid5(_TOKEN_NAMESPACE, f"{self.name}:{fmi_version}:{self.digest()}")) + "}"


def _bound(var, which):
    return getattr(var, which, None)


def _c_double(x: float) -> str:
    """A double as a C hex-float literal: exactly the value Python holds."""
    return float(x).hex()


def _c_string(text: str) -> str:
    """A C string literal of ``text`` (UTF-8 bytes, escaped as octal where not plain ASCII)."""
    out = []
    for byte in text.encode("utf-8"):
        ch = chr(byte)
        out.append("\\" + ch if ch in '"\\' else ch if 32 <= byte < 127 and ch != "?" else f"\\{byte:03o}")
    return '"' + "".join(out) + '"'


def variables_header(model: NativeModel) -> str:
    """Text of ``variables.h``."""
    lines = [f"/* Generated by dobguard.fmi.nativegen from the {model.name} variable table: do not edit. */",
             "#ifndef DOBGUARD_VARIABLES_H", "#define DOBGUARD_VARIABLES_H", "", '#include "model.h"', "",
             f'#define MODEL_NAME "{model.name}"',
             f'#define MODEL_TOKEN_FMI2 "{model.token(2)}"',
             f'#define MODEL_TOKEN_FMI3 "{model.token(3)}"', "",
             "/* value references: the table's order, as in the pythonfmu build */"]
    for vr, var in enumerate(model.variables):
        lines.append(f"#define VR_{var.name} {vr}u")
    lines += ["", "typedef struct {"]
    for var in model.variables:
        unit = f" [{var.unit}]" if var.unit else ""
        size = "[DOB_STRING_LENGTH]" if var.type == "String" else ""
        lines.append(f"    {_C_TYPE[var.type]} {var.name}{size}; /* {var.causality}{unit} */")
    lines += ["} ModelVars;", "", "static DOB_UNUSED const VarInfo VAR_INFO[] = {"]
    for var in model.variables:
        lo, hi = _bound(var, "min"), _bound(var, "max")
        lines.append(f'    {{"{var.name}", "{var.unit or ""}", {_VT[var.type]}, {_CA[var.causality]}, '
                     f"offsetof(ModelVars, {var.name}), {int(lo is not None)}, {int(hi is not None)}, "
                     f"{_c_double(lo or 0.0)}, {_c_double(hi or 0.0)}}},")
    inputs = [str(vr) for vr, var in enumerate(model.variables)
              if var.causality == "input" and var.type in ("Real", "Integer")]
    lines += ["};", "", "/* the Real and Integer inputs, which initialization and every step check (finite, in range);",
              "   END_OF_LIST ends it */",
              f"static DOB_UNUSED const unsigned CHECKED_INPUTS[] = {{{', '.join(inputs + ['END_OF_LIST'])}}};", "",
              "static DOB_UNUSED void model_vars_defaults(ModelVars *v)", "{"]
    for var in model.variables:
        if var.type == "String":
            if len(var.start.encode("utf-8")) >= DOB_STRING_LENGTH:
                raise ValueError(f"default of {var.name} is longer than {DOB_STRING_LENGTH - 1} bytes")
            lines.append(f"    memcpy(v->{var.name}, {_c_string(var.start)}, {len(var.start.encode('utf-8')) + 1});")
            continue
        value = _c_double(var.start) if var.type == "Real" else str(int(var.start))
        lines.append(f"    v->{var.name} = {value}; /* {var.start!r} */")
    lines += ["}", ""]
    for cname, names in model.string_lists:
        lines += [f"#define {cname}_COUNT {len(names)}",
                  f"static DOB_UNUSED const char *const {cname}[] = {{{', '.join(_c_string(x) for x in names)}}};", ""]
    lines += ["#endif", ""]
    return "\n".join(lines)


def unity_source(model: NativeModel, fmi_version: int) -> str:
    """Text of ``all.c``: the whole FMU as one translation unit (internals stay static)."""
    return "\n".join([
        f"/* {model.name}, native FMI {fmi_version}.0 co-simulation FMU: the one file to compile. */",
        "#ifndef FMI_VERSION", f"#define FMI_VERSION {fmi_version}", "#endif",
        f"#if FMI_VERSION != {fmi_version}", f'#error "this source set is the FMI {fmi_version}.0 build"', "#endif",
        '#include "core.c"', '#include "fmu_core.c"', f'#include "{API_FILE[fmi_version]}"', ""])


def _start_text(var) -> str:
    if var.type == "String":
        return var.start
    if var.type == "Boolean":
        return "true" if var.start else "false"
    return format_number(int(var.start) if var.type == "Integer" else float(var.start))


def _common_root(model: NativeModel, fmi_version: int, note: str = "") -> ET.Element:
    from .. import __version__

    attrib = {"fmiVersion": f"{fmi_version}.0", "modelName": model.name}
    attrib["guid" if fmi_version == 2 else "instantiationToken"] = model.token(fmi_version)
    attrib.update(description=model.description + (" " + note if note else ""), author="dobguard", version=__version__,
                  generationTool="dobguard.fmi.nativegen", variableNamingConvention="structured")
    return ET.Element("fmiModelDescription", attrib)


def _log_categories(root: ET.Element) -> None:
    cats = ET.SubElement(root, "LogCategories")
    for name, text in LOG_CATEGORIES:
        ET.SubElement(cats, "Category", name=name, description=text)


def _default_experiment(model: NativeModel, root: ET.Element) -> None:
    start, stop, step = model.default_experiment
    ET.SubElement(root, "DefaultExperiment", startTime=format_number(start), stopTime=format_number(stop),
                  stepSize=format_number(step))


def _typed_attributes(var, output_initial: str) -> dict[str, str]:
    attrib = {}
    # A calculated output has no start value; everything else has one.
    if var.causality != "output" or output_initial == "exact":
        attrib["start"] = _start_text(var)
    if var.unit:
        attrib["unit"] = var.unit
    for which in ("min", "max"):
        value = _bound(var, which)
        if value is not None:
            attrib[which] = format_number(int(value) if var.type == "Integer" else float(value))
    return attrib


def model_description(model: NativeModel, fmi_version: int, note: str = "") -> bytes:
    """The FMI 2.0 or 3.0 model description of the native build (``note`` ends its description)."""
    root = _common_root(model, fmi_version, note)
    cs = {"modelIdentifier": model.name, "needsExecutionTool": "false",
          "canHandleVariableCommunicationStepSize": "true", "canBeInstantiatedOnlyOncePerProcess": "false"}
    if fmi_version == 2:
        cs.update(canInterpolateInputs="false", maxOutputDerivativeOrder="0", canRunAsynchronuously="false",
                  canNotUseMemoryManagementFunctions="true", canGetAndSetFMUstate="true",
                  canSerializeFMUstate="true", providesDirectionalDerivative="false")
        el = ET.SubElement(root, "CoSimulation", cs)
        ET.SubElement(ET.SubElement(el, "SourceFiles"), "File", name="all.c")
    else:
        cs.update(canGetAndSetFMUState="true", canSerializeFMUState="true",
                  providesDirectionalDerivatives="false", providesAdjointDerivatives="false",
                  providesPerElementDependencies="false", maxOutputDerivativeOrder="0",
                  providesIntermediateUpdate="false", mightReturnEarlyFromDoStep="false",
                  canReturnEarlyAfterIntermediateUpdate="false", hasEventMode="false",
                  providesEvaluateDiscreteStates="false",
                  fixedInternalStepSize=format_number(model.default_experiment[2]))
        ET.SubElement(root, "CoSimulation", cs)
    units = {v.unit for v in model.variables if v.unit} | ({"s"} if fmi_version == 3 else set())
    root.append(unit_definitions(units))
    _log_categories(root)
    _default_experiment(model, root)
    variables = ET.SubElement(root, "ModelVariables")
    if fmi_version == 3:
        ET.SubElement(variables, "Float64", name="time", valueReference=str(VR_TIME), causality="independent",
                      variability="continuous", description="Simulation time", unit="s")
    for vr, var in enumerate(model.variables):
        attrib = {"name": var.name, "valueReference": str(vr), "description": var.description,
                  "causality": var.causality, "variability": var.variability}
        if var.causality == "output":
            attrib["initial"] = model.output_initial
        elif var.causality == "parameter":
            attrib["initial"] = "exact"
        if fmi_version == 2:
            sv = ET.SubElement(variables, "ScalarVariable", attrib)
            ET.SubElement(sv, var.type, _typed_attributes(var, model.output_initial))
        else:
            typed = _typed_attributes(var, model.output_initial)
            if var.type == "String":  # FMI 3 writes a String's start as a child element
                el = ET.SubElement(variables, "String", attrib)
                if "start" in typed:
                    ET.SubElement(el, "Start", value=typed["start"])
            else:
                ET.SubElement(variables, _FMI3_TYPE[var.type], {**attrib, **typed})
    structure = ET.SubElement(root, "ModelStructure")
    outputs = [(i, vr, v) for i, (vr, v) in enumerate(enumerate(model.variables), start=1)
               if v.causality == "output"]
    # No output depends directly on an input: estimates and samples are published a sample later.
    if fmi_version == 2:
        out_el = ET.SubElement(structure, "Outputs")
        for index, _, _ in outputs:
            ET.SubElement(out_el, "Unknown", index=str(index), dependencies="")
        if model.output_initial == "calculated":
            init = ET.SubElement(structure, "InitialUnknowns")
            for index, _, _ in outputs:
                ET.SubElement(init, "Unknown", index=str(index))
    else:
        for _, vr, _ in outputs:
            ET.SubElement(structure, "Output", valueReference=str(vr), dependencies="")
        if model.output_initial == "calculated":
            for _, vr, _ in outputs:
                ET.SubElement(structure, "InitialUnknown", valueReference=str(vr))
    return _xml_bytes(root)


def build_description(model: NativeModel) -> bytes:
    """FMI 3's ``sources/buildDescription.xml``: the unity file, C99, FMI_VERSION=3."""
    root = ET.Element("fmiBuildDescription", fmiVersion="3.0")
    config = ET.SubElement(root, "BuildConfiguration", modelIdentifier=model.name)
    files = ET.SubElement(config, "SourceFileSet", language="C99")
    ET.SubElement(files, "SourceFile", name="all.c")
    ET.SubElement(files, "PreprocessorDefinition", name="FMI_VERSION", value="3")
    return _xml_bytes(root)


def _xml_bytes(root: ET.Element) -> bytes:
    ET.indent(root)
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="utf-8") + b"\n"
