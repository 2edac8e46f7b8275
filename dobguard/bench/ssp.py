"""The bench as an SSP 1.0 package: write ``CollisionTestBench.ssp``, and run one.

The package holds ``SystemStructure.ssd`` (the two FMUs with all their
connectors, the four connections, the units and a default experiment) and,
in ``resources/``, both FMUs and one parameter set (SSV) per paper scenario with
every plant and estimator start value.  The system binds the 7 mm drill
scenario by default.  ``fmpy.ssp.ssd.read_ssd`` reads and schema-validates it;
:func:`run_ssp` runs it through dobguard's own master (fmpy's ``simulate_ssp``
accumulates time by addition and starts connectors at 0.0 -- see the FMI
notes -- so it is not used).
"""

from __future__ import annotations

import io
import tempfile
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from .scenarios import PAPER_SCENARIOS, SAMPLE_TIME, Scenario, ScenarioError
from .wiring import COMPONENTS, CONNECTIONS, DEFAULT_SCENARIO

NS = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
      "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
      "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues"}
#: OMSimulator's namespace: its annotations carry the fixed step it runs the system with.
OMS_NS = "https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd"
for _prefix, _uri in {**NS, "oms": OMS_NS}.items():
    ET.register_namespace(_prefix, _uri)



def _q(prefix: str, tag: str) -> str:
    return f"{{{NS[prefix]}}}{tag}"


def _tables():
    from ballscrew_axis.variables import VARIABLES as PLANT
    from collision_estimator.variables import VARIABLES as EST
    return {"plant": PLANT, "estimator": EST}


def _type_element(parent: ET.Element, var, ns: str) -> None:
    attrib = {"unit": var.unit} if var.type == "Real" and var.unit else {}
    ET.SubElement(parent, _q(ns, var.type), attrib)


def _value_element(parent: ET.Element, var, value: Any) -> None:
    if var.type == "Real":
        text = repr(float(value))
    elif var.type == "Integer":
        text = str(int(value))
    elif var.type == "Boolean":
        text = "true" if value else "false"
    else:
        text = str(value)
    attrib = {"value": text}
    if var.type == "Real" and var.unit:
        attrib["unit"] = var.unit
    ET.SubElement(parent, _q("ssv", var.type), attrib)


def _sets_strings(scenarios: Mapping[str, Scenario]) -> bool:
    """Some scenario sets a String parameter (the plant's impact_table) away from its default."""
    tables = _tables()
    for sc in scenarios.values():
        for comp, values in (("plant", sc.plant_parameters()), ("estimator", sc.estimator_parameters())):
            for var in tables[comp]:
                if var.type == "String" and values.get(var.name, var.start) not in (None, var.start):
                    return True
    return False


def parameter_set(scenario: Scenario, calibration: Mapping[str, Any] | None = None,
                  strings: bool = True) -> ET.Element:
    """SSV ParameterSet with every start value of both FMUs for ``scenario`` (the String ones only
    with ``strings``: OMSimulator 3.0.0 has no String parameters)."""
    tables = _tables()
    values = {"plant": scenario.plant_parameters(), "estimator": scenario.estimator_parameters(calibration)}
    root = ET.Element(_q("ssv", "ParameterSet"), {"version": "1.0", "name": scenario.name})
    params = ET.SubElement(root, _q("ssv", "Parameters"))
    for comp in ("plant", "estimator"):
        from_table = {v.name: v.start for v in tables[comp] if v.causality == "parameter"}
        from_table.update(values[comp])
        for var in tables[comp]:
            if var.causality != "parameter" or (var.type == "String" and not strings):
                continue
            p = ET.SubElement(params, _q("ssv", "Parameter"), {"name": f"{comp}.{var.name}"})
            _value_element(p, var, from_table[var.name])
    return root


def system_structure(duration: float, default_ssv: str, step: float = SAMPLE_TIME, strings: bool = True) -> ET.Element:
    """The SystemStructure.ssd tree (String connectors only with ``strings``: OMSimulator 3.0.0 refuses
    them, and no paper scenario sets one)."""
    return ssd_tree("CollisionTestBench",
                    f"Ball-screw axis plant and DOB collision estimator at 8 kHz, fixed step {step * 1e3:g} ms"
                    + ("" if step == SAMPLE_TIME else " (the estimator as a slower host steps it)"),
                    COMPONENTS, CONNECTIONS, duration, default_ssv, step, strings, "org.dobguard.bench")


def ssd_tree(name: str, description: str, components: Mapping[str, str], connections, duration: float,
             default_ssv: str, step: float, strings: bool, annotation: str) -> ET.Element:
    """A SystemStructure.ssd tree of FMU components (component name -> model name, each packed as
    ``resources/<model>.fmu``) with every connector of their variable tables (String ones only with
    ``strings``), the connections (start component, connector, end component, connector), the units,
    OMSimulator's fixed-step master and a default experiment; ``annotation`` names dobguard's own
    annotation of the step.

    Parameters
    ----------
    name, description : str
        The system's name and description.
    components : mapping
        Component name -> model (a key of :data:`dobguard.fmi.builds.SPECS`).
    connections : iterable of tuple
        (start component, connector, end component, connector).
    duration : float
        The default experiment's stop time [s] (start 0).
    default_ssv : str
        The parameter set the system binds (``resources/<name>.ssv``).
    step : float
        The fixed communication step [s].
    strings : bool
        Carry String connectors.
    annotation : str
        The type of dobguard's annotation of the step (``org.dobguard.bench``, ``org.dobguard.machine``).
    """
    from ..fmi.builds import SPECS
    from ..fmi.fmubuild import BASE_UNITS

    root = ET.Element(_q("ssd", "SystemStructureDescription"),
                      {"version": "1.0", "name": name, "generationTool": "dobguard"})
    system = ET.SubElement(root, _q("ssd", "System"), {"name": name, "description": description})
    bindings = ET.SubElement(system, _q("ssd", "ParameterBindings"))
    ET.SubElement(bindings, _q("ssd", "ParameterBinding"), {"source": default_ssv})
    elements = ET.SubElement(system, _q("ssd", "Elements"))
    units: set[str] = set()
    for comp, model in components.items():
        c = ET.SubElement(elements, _q("ssd", "Component"), {
            "name": comp, "type": "application/x-fmu-sharedlibrary", "source": f"resources/{model}.fmu"})
        connectors = ET.SubElement(c, _q("ssd", "Connectors"))
        for var in SPECS[model].variables():
            if var.type == "String" and not strings:
                continue
            conn = ET.SubElement(connectors, _q("ssd", "Connector"), {"name": var.name, "kind": var.causality})
            _type_element(conn, var, "ssc")
            if var.type == "Real" and var.unit:
                units.add(var.unit)
    connections_el = ET.SubElement(system, _q("ssd", "Connections"))
    for a, ac, b, bc in connections:
        ET.SubElement(connections_el, _q("ssd", "Connection"),
                      {"startElement": a, "startConnector": ac, "endElement": b, "endConnector": bc})
    # The step where OMSimulator reads it (the system's "org.openmodelica" annotation, after
    # its connections): without it OMSimulator runs at its default 1 ms.
    sys_ann = ET.SubElement(ET.SubElement(system, _q("ssd", "Annotations")), _q("ssc", "Annotation"),
                            {"type": "org.openmodelica"})
    info = ET.SubElement(ET.SubElement(sys_ann, f"{{{OMS_NS}}}Annotations"), f"{{{OMS_NS}}}SimulationInformation")
    ET.SubElement(info, f"{{{OMS_NS}}}FixedStepMaster", {"description": "oms-ma", "stepSize": repr(step),
                                                         "absoluteTolerance": "0.0001", "relativeTolerance": "0.0001"})
    unit_el = ET.SubElement(root, _q("ssd", "Units"))
    for unit in sorted(units):
        u = ET.SubElement(unit_el, _q("ssc", "Unit"), {"name": unit})
        ET.SubElement(u, _q("ssc", "BaseUnit"), {k: (repr(v) if k == "factor" else str(v))
                                                 for k, v in BASE_UNITS[unit].items()})
    exp = ET.SubElement(root, _q("ssd", "DefaultExperiment"), {"startTime": "0.0", "stopTime": repr(duration)})
    ann = ET.SubElement(exp, _q("ssd", "Annotations"))
    # OMSimulator 3.0.0 reads the first annotation only: its own first
    a = ET.SubElement(ann, _q("ssc", "Annotation"), {"type": "org.openmodelica"})
    ET.SubElement(ET.SubElement(a, f"{{{OMS_NS}}}Annotations"), f"{{{OMS_NS}}}SimulationInformation",
                  {"resultFile": f"{name}_res.csv", "loggingInterval": "0.0", "bufferSize": "10"})
    a = ET.SubElement(ann, _q("ssc", "Annotation"), {"type": annotation})
    ET.SubElement(a, "FixedStep", {"stepSize": repr(step)})
    return root


def _system_step(scenario: Scenario) -> float:
    """The SSP's one fixed step: the estimator's communication step (the plant then runs its samples
    inside each step with ``stop`` held, which is what the master's estimator_step run does too)."""
    scenario.estimator_every()  # a whole multiple of the sample time, or ScenarioError
    return SAMPLE_TIME if scenario.estimator_step is None else float(scenario.estimator_step)


def ssd_fixed_step(path: str | Path) -> float:
    """The step of the SSD's ``org.dobguard.bench`` annotation (the sample time where it has none)."""
    with zipfile.ZipFile(path) as z:
        root = ET.fromstring(z.read("SystemStructure.ssd"))
    for ann in root.iter(_q("ssc", "Annotation")):
        if ann.get("type") == "org.dobguard.bench":
            step = ann.find("FixedStep")
            if step is not None and step.get("stepSize"):
                return float(step.get("stepSize"))
    return SAMPLE_TIME


def _xml_bytes(root: ET.Element) -> bytes:
    ET.indent(root)
    buf = io.BytesIO()
    ET.ElementTree(root).write(buf, encoding="UTF-8", xml_declaration=True)
    return buf.getvalue() + b"\n"


def write_ssp(path: str | Path, plant_fmu: str | Path, estimator_fmu: str | Path,
              scenarios: Mapping[str, Scenario] | None = None,
              calibration: Mapping[str, Any] | None = None) -> Path:
    """Write the bench SSP (reproducible: sorted entries, fixed timestamps).

    Parameters
    ----------
    path : path
        Output ``.ssp``.
    plant_fmu, estimator_fmu : path
        The FMUs to pack.
    scenarios : mapping, optional
        Parameter sets to include (default: the paper's scenarios).  The default scenario's
        ``estimator_step`` (if any) is the system's fixed step.
    calibration : mapping, optional
        Estimator start values from a calibration, for every parameter set.
    """
    scenarios = dict(scenarios or PAPER_SCENARIOS)
    if DEFAULT_SCENARIO not in scenarios:
        raise ScenarioError(f"the SSP needs the default scenario '{DEFAULT_SCENARIO}'")
    strings = _sets_strings(scenarios)
    entries = {
        "resources/BallScrewAxis.fmu": Path(plant_fmu).read_bytes(),
        "resources/CollisionEstimator.fmu": Path(estimator_fmu).read_bytes(),
        "SystemStructure.ssd": _xml_bytes(system_structure(
            scenarios[DEFAULT_SCENARIO].duration, f"resources/{DEFAULT_SCENARIO}.ssv",
            _system_step(scenarios[DEFAULT_SCENARIO]), strings)),
    }
    for name, sc in scenarios.items():
        entries[f"resources/{name}.ssv"] = _xml_bytes(parameter_set(sc, calibration, strings))
    from ..fmi.fmubuild import write_zip
    return write_zip(Path(path), entries)


def _parse_value(p) -> Any:
    if p.type == "Real":
        return float(p.value)
    if p.type == "Integer":
        return int(p.value)
    if p.type == "Boolean":
        return p.value in ("true", "1")
    return p.value


def scenario_from_ssp(path: str | Path, scenario: str | None = None) -> Scenario:
    """Read the SSP with ``fmpy.ssp.ssd.read_ssd`` and rebuild the scenario it describes.

    Parameters
    ----------
    path : path
        The ``.ssp``.
    scenario : str, optional
        Name of a parameter set in ``resources/`` (default: the system's binding).

    Raises
    ------
    ScenarioError
        Unexpected structure (components, connections), an unknown parameter
        set, or parameters that name no component.
    """
    from fmpy.ssp.ssd import read_ssd, read_ssv

    ssd = read_ssd(str(path))
    system = ssd.system
    names = {e.name for e in system.elements}
    if names != {"plant", "estimator"}:
        raise ScenarioError(f"{path}: expected components plant and estimator, found {sorted(names)}")
    found = {(c.startElement, c.startConnector, c.endElement, c.endConnector) for c in system.connections}
    if not set(CONNECTIONS) <= found:
        raise ScenarioError(f"{path}: missing connections {sorted(set(CONNECTIONS) - found)}")
    if scenario is None:
        sets = [ps for b in system.parameterBindings for ps in b.parameterValues]
        name = sets[0].name if sets else DEFAULT_SCENARIO
    else:
        with zipfile.ZipFile(path) as z:
            if f"resources/{scenario}.ssv" not in z.namelist():
                raise ScenarioError(f"{path}: no parameter set '{scenario}' (resources/{scenario}.ssv)")
        sets = [read_ssv(str(path), resource=f"resources/{scenario}.ssv")]
        name = scenario
    values: dict[str, dict[str, Any]] = {"plant": {}, "estimator": {}}
    for ps in sets:
        for p in ps.parameters:
            comp, _, var = p.name.partition(".")
            if comp not in values:
                raise ScenarioError(f"{path}: parameter '{p.name}' names no component")
            values[comp][var] = _parse_value(p)
    duration = ssd_default_stop_time(path)
    step = ssd_fixed_step(path)
    plant = values["plant"]
    return Scenario(name=name, duration=duration, seed=int(plant.get("seed", 1)),
                    stop_reaction=bool(plant.get("stop_enabled", False)), plant=plant,
                    estimator=values["estimator"], estimator_step=None if step == SAMPLE_TIME else step)


def ssd_default_stop_time(path: str | Path) -> float:
    """The SSD's DefaultExperiment stopTime (fmpy's reader does not keep it)."""
    with zipfile.ZipFile(path) as z:
        root = ET.fromstring(z.read("SystemStructure.ssd"))
    exp = root.find("ssd:DefaultExperiment", NS)
    if exp is None or exp.get("stopTime") is None:
        raise ScenarioError(f"{path}: SystemStructure.ssd has no DefaultExperiment stopTime")
    return float(exp.get("stopTime"))


def run_ssp(path: str | Path, scenario: str | None = None, duration: float | None = None) -> np.ndarray:
    """Run the SSP's bench through :class:`dobguard.bench.master.Bench` with its packed FMUs."""
    from dataclasses import replace

    from .master import Bench

    sc = scenario_from_ssp(path, scenario)
    if duration is not None:
        sc = replace(sc, duration=duration)
    with tempfile.TemporaryDirectory(prefix="dobguard_ssp_") as tmp:
        with zipfile.ZipFile(path) as z:
            z.extract("resources/BallScrewAxis.fmu", tmp)
            z.extract("resources/CollisionEstimator.fmu", tmp)
        with Bench(Path(tmp) / "resources/BallScrewAxis.fmu", Path(tmp) / "resources/CollisionEstimator.fmu") as b:
            return b.run(sc)
