"""The bench as one FMU: ``CollisionTestBench.fmu`` built with ``fmpy.container_fmu``.

``fmpy simulate dist/CollisionTestBench.fmu`` then runs a whole collision
scenario from the shell.  The container exposes every non-String parameter of
both FMUs as ``plant.<name>`` / ``estimator.<name>`` (start values: the 7 mm
drill scenario), and the bench's result columns as outputs.  Three fixes that
fmpy 0.3.32 needs (see the FMI notes): connector variables typed "Float64"
(the loader rejects "Real"; "Int32" for an Integer), an independent ``time`` variable with value
reference 0, and outputs/initial unknowns set so the container validates.
``parallelDoStep`` stays off (it aborts the process).
"""

from __future__ import annotations

import hashlib
import tempfile
import uuid
import zipfile
from pathlib import Path
from typing import Any

from .scenarios import SAMPLE_TIME, Scenario, get_scenario
from .wiring import CONNECTIONS, DEFAULT_SCENARIO, EST_BOOL, EST_REAL, PLANT_BOOL, PLANT_REAL


def _start_literal(var, value: Any) -> str:
    """Start value as the text both the model description and container.json want."""
    if var.type == "Real":
        return repr(float(value))
    if var.type == "Integer":
        return str(int(value))
    return "true" if value else "false"


def build_container(path: str | Path, plant_fmu: str | Path, estimator_fmu: str | Path,
                    scenario: Scenario | None = None) -> Path:
    """Build the container FMU (reproducible archive) and return its path.

    Parameters
    ----------
    path : path
        Output ``.fmu``.
    plant_fmu, estimator_fmu : path
        The component FMUs.
    scenario : Scenario, optional
        Whose start values and duration the container carries (default: 7 mm drill); its
        ``estimator_step`` (if any) is the container's fixed step.
    """
    scenario = scenario or get_scenario(DEFAULT_SCENARIO)
    # one fixed step for both: the estimator's communication step (the plant runs its samples inside it)
    scenario.estimator_every()
    step = SAMPLE_TIME if scenario.estimator_step is None else float(scenario.estimator_step)
    fmus = {"plant": Path(plant_fmu).resolve(), "estimator": Path(estimator_fmu).resolve()}
    platforms = common_platforms(*fmus.values())
    return pack_container(
        path, "CollisionTestBench", fmus,
        {"plant": scenario.plant_parameters(), "estimator": scenario.estimator_parameters()},
        [("plant", n) for n in PLANT_REAL + PLANT_BOOL] + [("estimator", n) for n in EST_REAL + EST_BOOL],
        CONNECTIONS, step, scenario.duration,
        "Container of BallScrewAxis.fmu and CollisionEstimator.fmu (fmpy.container_fmu), fixed step "
        f"{step} s; start values: scenario {scenario.name}. Platforms: {', '.join(platforms)}.")


def pack_container(path: str | Path, name: str, fmus: dict, starts: dict, outputs: list, connections,
                   step: float, duration: float, description: str) -> Path:
    """A container FMU of FMI 2.0 FMUs with ``fmpy.container_fmu`` (reproducible archive).

    Parameters
    ----------
    path : path
        Output ``.fmu``.
    name : str
        Its model name.
    fmus : dict
        Component name -> FMU path.
    starts : dict
        Component name -> start values over the FMU's defaults: every non-String parameter of each
        component becomes a parameter ``<component>.<name>`` of the container with this start.
    outputs : list of (str, str)
        (component, variable) exposed as outputs ``<component>.<variable>``.
    connections : iterable of tuple
        (start component, connector, end component, connector).
    step : float
        The fixed internal step [s].
    duration : float
        The default experiment's stop time [s].
    description : str
        Its description (the runtime the components need is added).
    """
    from fmpy import read_model_description
    from fmpy.container_fmu.cli import create_container_fmu
    from fmpy.container_fmu.config import Component, Configuration, Connection
    from fmpy.model_description import (BaseUnit, CoSimulation, DefaultExperiment, ModelDescription,
                                        ModelVariable, Unit, Unknown)

    from ..fmi.builds import SPECS
    from ..fmi.fmubuild import BASE_UNITS

    path = Path(path).resolve()
    fmus = {comp: Path(fmu).resolve() for comp, fmu in fmus.items()}
    components, tables = {}, {}
    for comp, fmu in fmus.items():
        md = read_model_description(str(fmu))
        components[comp] = (Component(name=comp, filename=fmu, modelDescription=md),
                            {v.name: v for v in md.modelVariables})
        tables[comp] = SPECS[md.modelName].variables()

    variables: list[ModelVariable] = [ModelVariable(name="time", valueReference=0, type="Real",
                                                    causality="independent", variability="continuous",
                                                    description="Simulation time")]
    variables[0].unit = "s"
    mappings: dict = {}
    units: set[str] = {"s"}
    for comp in fmus:
        component, inner = components[comp]
        for var in tables[comp]:
            if var.causality != "parameter" or var.type == "String":
                continue
            mv = ModelVariable(name=f"{comp}.{var.name}", valueReference=len(variables), type=var.type,
                               causality="parameter", variability="fixed", initial="exact",
                               description=var.description)
            mv.start = _start_literal(var, starts.get(comp, {}).get(var.name, var.start))
            if var.type == "Real":
                mv.unit = var.unit
                units.add(var.unit)
            variables.append(mv)
            mappings[mv] = [(component, inner[var.name])]
    exposed = []
    for comp, vname in outputs:
        component, inner = components[comp]
        var = {v.name: v for v in tables[comp]}[vname]
        mv = ModelVariable(name=f"{comp}.{vname}", valueReference=len(variables), type=var.type,
                           causality="output", variability=var.variability, initial="calculated",
                           description=var.description)
        if var.type == "Real":
            mv.unit = var.unit
            units.add(var.unit)
        variables.append(mv)
        mappings[mv] = [(component, inner[vname])]
        exposed.append(mv)

    def connector(comp: str, vname: str) -> ModelVariable:
        v = components[comp][1][vname]
        # fmpy 0.3.32's loader knows the FMI 3 names for connection variables: "Float64", "Int32" (not "Real",
        # "Integer")
        return ModelVariable(name=v.name, valueReference=v.valueReference,
                             type={"Real": "Float64", "Integer": "Int32"}.get(v.type, v.type))

    conns = [Connection(startElement=components[a][0], startConnectors=[connector(a, ac)],
                        endElement=components[b][0], endConnectors=[connector(b, bc)])
             for a, ac, b, bc in connections]
    native = all(not _is_pythonfmu(f) for f in fmus.values())
    runtime = ("Native components: no Python needed." if native
               else "pythonfmu components: the host process must already run CPython 3.11 or later.")
    platforms = common_platforms(*fmus.values())
    md = ModelDescription(fmiVersion="2.0", modelName=name, description=f"{description} {runtime}",
                          generationTool="dobguard", variableNamingConvention="structured")
    md.coSimulation = CoSimulation(modelIdentifier="container_fmu", fixedInternalStepSize=step)
    md.defaultExperiment = DefaultExperiment(startTime="0.0", stopTime=repr(duration), stepSize=repr(step))
    md.modelVariables = variables
    md.outputs = [Unknown(variable=v, dependencies=[]) for v in exposed]
    md.initialUnknowns = [Unknown(variable=v) for v in exposed]
    for unit in sorted(units):
        exps = dict(BASE_UNITS[unit])
        md.unitDefinitions.append(Unit(name=unit, baseUnit=BaseUnit(**exps)))
    digest = hashlib.sha256()
    for comp in sorted(fmus):
        digest.update(fmus[comp].read_bytes())
    digest.update(repr(sorted((v.name, v.start) for v in variables)).encode())
    token = "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, f"dobguard-container:{name}:" + digest.hexdigest())) + "}"
    md.guid = token
    md.instantiationToken = token
    config = Configuration(parallelDoStep=False, modelDescription=md,
                           components=[components[c][0] for c in fmus],
                           connections=conns, variableMappings=mappings)
    with tempfile.TemporaryDirectory(prefix="dobguard_container_") as tmp:
        work = Path(tmp) / "work"  # create_container_fmu deletes and recreates it
        work.mkdir()
        raw = Path(tmp) / "raw.fmu"
        create_container_fmu(config, work, raw)
        _repack(raw, path, platforms)
    return path


def _is_pythonfmu(fmu: Path) -> bool:
    with zipfile.ZipFile(fmu) as z:
        return any(n.startswith("resources/pythonfmu") or n.endswith("slavemodule.py") for n in z.namelist()) \
            or b"pythonfmu" in z.read("modelDescription.xml")


def common_platforms(*fmus: Path) -> list[str]:
    """Binary platforms every one of ``fmus`` has (sources do not count: the container ships no compiler).

    Raises
    ------
    ValueError
        The FMUs share no binary platform.
    """
    from fmpy import supported_platforms

    sets = [set(supported_platforms(str(f))) - {"c-code"} for f in fmus]
    common = sorted(set.intersection(*sets))
    if not common:
        raise ValueError("the component FMUs share no binary platform: "
                         + "; ".join(f"{Path(f).name}: {sorted(s)}" for f, s in zip(fmus, sets)))
    return common


def _repack(raw: Path, dest: Path, platforms: list[str]) -> None:
    """Only the platforms all components have; sorted entries, fixed timestamps (same inputs, same bytes)."""
    from ..fmi.fmubuild import write_zip

    def wanted(name: str) -> bool:
        parts = name.split("/")
        return not (parts[0] == "binaries" and len(parts) > 2 and parts[1] not in platforms)

    with zipfile.ZipFile(raw) as zin:
        # fmpy archives its work folder from inside it: drop the half-written self-copy.
        entries = {i.filename: zin.read(i) for i in zin.infolist()
                   if not i.is_dir() and i.filename != "Container.zip" and wanted(i.filename)}
    write_zip(dest, entries, executable=("binaries/",))
