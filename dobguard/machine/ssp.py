"""The machine as an SSP 1.0 package (``Machine.ssp``), and a run of one through FMPy.

The package holds ``SystemStructure.ssd``: the eight components of :mod:`dobguard.machine.wiring` with
every connector of their variable tables, all its connections (the stop's included: without the stop the
drives ignore it, ``stop_enabled`` false), the units, OMSimulator's fixed-step master at the sample time
and a default experiment; and in ``resources/`` the four FMUs and one parameter set (SSV) per shipped
program, with the stop (``crash_z_minus``) and without it (``crash_z_minus_nostop``), each with every
start value of the eight components (:func:`dobguard.machine.bench.start_values`) and, in its
``org.dobguard.machine`` annotation, the run's duration, seed and crash line.  The NC's program is named by
its number (``program``: the NC FMU carries every shipped program), not by the String ``path_table``: the
package has no String connector or parameter, which OMSimulator 3.0 refuses.

:func:`run_machine_ssp` runs a package with a plain co-simulation master over FMPy that knows nothing of
the machine: it reads the components, connections and parameter set from the SSD and SSV (``fmpy.ssp``),
sets the parameters in Initialization Mode, passes the connections there until nothing changes (each FMU's
outputs are its initial values), leaves it, and then at every step passes every connection and steps every
FMU (Jacobi at the fixed step), recording every output: what OMSimulator's fixed-step master does.  Its
rows equal :class:`dobguard.machine.bench.MachineBench`'s bit for bit (tested), and so do OMSimulator's
(measured: docs/machine.md).
"""

from __future__ import annotations

import ctypes
import tempfile
import xml.etree.ElementTree as ET
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ..bench.ssp import NS, _parse_value, _q, _value_element, _xml_bytes, ssd_tree
from .wiring import COMPONENTS, CONNECTIONS

SYSTEM = "Machine"
#: Type of dobguard's annotations (the SSD's fixed step, each parameter set's run)
ANNOTATION = "org.dobguard.machine"
#: The parameter set the system binds
DEFAULT_SCENARIO = "crash_z_minus"


@dataclass(frozen=True)
class MachineScenario:
    """One run of a shipped program: a parameter set of the machine's SSP.

    Attributes
    ----------
    name : str
        The parameter set's name (``crash_z_minus``, ``crash_z_minus_nostop``).
    program : str
        A shipped program's file name (``crash_z_minus.path``; the NC's ``program`` is its number).
    stop : bool
        The stop reaction (the drives brake on the NC's stop, the NC holds its program).
    duration : float
        The run's length [s]: the program and 0.3 s after it.
    seed : int
        Noise seed of axis x (y and z: +1000, +2000).
    crash_line : int or None
        The program line of the crash (the program's mark), or None.
    """

    name: str
    program: str
    stop: bool
    duration: float
    seed: int = 1
    crash_line: int | None = None

    def values(self) -> dict[str, dict[str, Any]]:
        """Component -> its start values (over the FMU's defaults): the NC's program by its number
        (``program``), so that a tool without String parameters plays it."""
        from nc_program.variables import PROGRAMS

        from .bench import start_values

        values = start_values(self.program, seed=self.seed, stop=self.stop)
        del values["nc"]["path_table"]
        values["nc"]["program"] = PROGRAMS.index(self.program) + 1
        return values


def machine_scenarios(seed: int = 1) -> dict[str, MachineScenario]:
    """Every shipped program (``dobguard/data/machine``) with the stop and without (``<name>_nostop``)."""
    from nc_program.core import PathTable

    from ..bench.scenarios import SAMPLE_TIME
    from .crashes import AFTER
    from .programs import EXAMPLES_DIR, crash_line

    out = {}
    for program in sorted(EXAMPLES_DIR.glob("*.nc")):
        table = PathTable.load(f"{program.stem}.path")
        duration = round((table.end_time + AFTER) / SAMPLE_TIME) * SAMPLE_TIME
        for stop in (True, False):
            name = program.stem + ("" if stop else "_nostop")
            out[name] = MachineScenario(name, f"{program.stem}.path", stop, duration, seed, crash_line(program))
    return out


def _tables() -> dict[str, tuple]:
    from ..fmi.builds import SPECS

    return {comp: SPECS[model].variables() for comp, model in COMPONENTS.items()}


def parameter_set(scenario: MachineScenario, strings: bool = False) -> ET.Element:
    """SSV ParameterSet with every parameter's start value of the eight components for ``scenario`` (the
    String ones only with ``strings``) and the run in its ``org.dobguard.machine`` annotation."""
    values = scenario.values()
    root = ET.Element(_q("ssv", "ParameterSet"), {"version": "1.0", "name": scenario.name})
    params = ET.SubElement(root, _q("ssv", "Parameters"))
    for comp, table in _tables().items():
        given = values.get(comp, {})
        for var in table:
            if var.causality != "parameter" or (var.type == "String" and not strings):
                continue
            p = ET.SubElement(params, _q("ssv", "Parameter"), {"name": f"{comp}.{var.name}"})
            _value_element(p, var, given.get(var.name, var.start))
    ann = ET.SubElement(ET.SubElement(root, _q("ssv", "Annotations")), _q("ssc", "Annotation"), {"type": ANNOTATION})
    ET.SubElement(ann, "Run", {"duration": repr(scenario.duration), "seed": str(scenario.seed),
                               "stop": "true" if scenario.stop else "false",
                               **({"crashLine": str(scenario.crash_line)} if scenario.crash_line is not None else {})})
    return root


def write_machine_ssp(path: str | Path, fmus: Mapping[str, str | Path] | None = None,
                      scenarios: Mapping[str, MachineScenario] | None = None,
                      default: str = DEFAULT_SCENARIO, strings: bool = False) -> Path:
    """Write the machine's SSP (reproducible: sorted entries, fixed timestamps).

    Parameters
    ----------
    path : path
        Output ``.ssp``.
    fmus : mapping, optional
        Model name -> FMU (default: the native FMI 2.0 builds, :func:`dobguard.machine.bench.machine_fmus`).
    scenarios : mapping, optional
        Parameter sets (default: :func:`machine_scenarios`).
    default : str
        The set the system binds; its duration is the default experiment's.
    strings : bool
        Carry the String connectors and parameters (``path_table``, the drives' ``impact_table``); none is
        needed (each set names its program by number), and OMSimulator 3.0 refuses every one.
    """
    from ..bench.scenarios import SAMPLE_TIME
    from ..fmi.fmubuild import write_zip
    from .bench import machine_fmus

    fmus = dict(fmus) if fmus is not None else machine_fmus("native")
    scenarios = dict(scenarios) if scenarios is not None else machine_scenarios()
    if default not in scenarios:
        raise ValueError(f"the default parameter set {default!r} is not among {', '.join(scenarios)}")
    entries = {f"resources/{model}.fmu": Path(fmus[model]).read_bytes() for model in sorted(set(COMPONENTS.values()))}
    entries["SystemStructure.ssd"] = _xml_bytes(ssd_tree(
        SYSTEM, "Three-axis machine: an NC playing a part program, x, y and z ball-screw drives with a collision "
                f"estimator each, the workspace (workpiece, clamp, table, tool, holder), one stop; fixed step "
                f"{SAMPLE_TIME * 1e3:g} ms", COMPONENTS, CONNECTIONS, scenarios[default].duration,
        f"resources/{default}.ssv", SAMPLE_TIME, strings, ANNOTATION))
    for name, sc in scenarios.items():
        entries[f"resources/{name}.ssv"] = _xml_bytes(parameter_set(sc, strings))
    return write_zip(Path(path), entries)


# ------------------------------------------------------------------ running a package
def _run_annotation(ssv_bytes: bytes) -> dict[str, str]:
    root = ET.fromstring(ssv_bytes)
    for ann in root.iter(_q("ssc", "Annotation")):
        if ann.get("type") == ANNOTATION and ann.find("Run") is not None:
            return dict(ann.find("Run").attrib)
    return {}


def _default_stop_time(root: ET.Element) -> float:
    exp = root.find("ssd:DefaultExperiment", NS)
    if exp is None or exp.get("stopTime") is None:
        raise ValueError("SystemStructure.ssd has no DefaultExperiment stopTime")
    return float(exp.get("stopTime"))


def _fixed_step(root: ET.Element) -> float:
    for ann in root.iter(_q("ssc", "Annotation")):
        if ann.get("type") == ANNOTATION and ann.find("FixedStep") is not None:
            return float(ann.find("FixedStep").get("stepSize"))
    raise ValueError(f"SystemStructure.ssd has no {ANNOTATION} FixedStep annotation")


def run_machine_ssp(path: str | Path, scenario: str | None = None, duration: float | None = None,
                    progress: bool = False):
    """Run a machine SSP with the plain master of this module's docstring and score it.

    Parameters
    ----------
    path : path
        The ``.ssp``.
    scenario : str, optional
        A parameter set in ``resources/`` (default: the one the system binds).
    duration : float, optional
        Simulated time [s] (default: the set's, else the default experiment's).
    progress : bool
        A progress bar (tqdm).

    Returns
    -------
    dobguard.machine.bench.MachineRun
        The rows (:data:`dobguard.machine.bench.COLUMNS`) and the crash's events.

    Raises
    ------
    ValueError
        A parameter set that is not in the package, a parameter naming no component, a duration that
        is not a whole number of steps.
    dobguard.fmi.fmurun.FmuError
        An FMU refused its parameters or a step (``exc.partial`` holds the rows before).
    """
    from fmpy.ssp.ssd import read_ssd, read_ssv

    from ..fmi.fmurun import FmuInstance
    from .bench import _score

    ssd = read_ssd(str(path))  # validated against the SSP schema
    with zipfile.ZipFile(path) as z:
        root = ET.fromstring(z.read("SystemStructure.ssd"))
        names = z.namelist()
        if scenario is None:
            bound = [b.source for b in ssd.system.parameterBindings if b.source]
            resource = bound[0] if bound else None
        else:
            resource = f"resources/{scenario}.ssv"
            if resource not in names:
                sets = sorted(n[len("resources/"):-4] for n in names if n.endswith(".ssv"))
                raise ValueError(f"{path}: no parameter set '{scenario}' (the package has: {', '.join(sets)})")
        run = _run_annotation(z.read(resource)) if resource else {}
    parameters: dict[str, dict[str, Any]] = {e.name: {} for e in ssd.system.elements}
    if resource:
        for p in read_ssv(str(path), resource=resource).parameters:
            comp, _, var = p.name.partition(".")
            if comp not in parameters:
                raise ValueError(f"{path}: parameter '{p.name}' names no component")
            parameters[comp][var] = _parse_value(p)
    h = _fixed_step(root)
    duration = float(duration if duration is not None else run.get("duration", _default_stop_time(root)))
    n = int(round(duration / h))
    if n < 1 or abs(n * h - duration) > 1e-9 * max(1.0, duration):
        raise ValueError(f"duration {duration!r} s is not a positive whole number of steps of {h} s")
    crash_line = int(run["crashLine"]) if "crashLine" in run else None
    connections = [(c.startElement, c.startConnector, c.endElement, c.endConnector) for c in ssd.system.connections]
    with tempfile.TemporaryDirectory(prefix="dobguard_machine_ssp_") as tmp:
        with zipfile.ZipFile(path) as z:
            z.extractall(tmp, [e.source for e in ssd.system.elements])
        instances = {}
        try:
            for e in ssd.system.elements:
                instances[e.name] = FmuInstance(Path(tmp) / e.source, e.name)
            outputs = _master(instances, parameters, connections, n, h, progress)
        finally:
            for inst in instances.values():
                inst.close()
    return _score(_machine_rows(outputs), h, crash_line)


class _Ports:
    """One FMU's outputs (read every step into typed buffers) and inputs (set from the buffers they connect)."""

    def __init__(self, inst) -> None:
        self.inst = inst
        outs = [v for v in inst.variables.values() if v.causality == "output"]
        self.names = {t: [v.name for v in outs if v.type == t] for t in ("Real", "Integer", "Boolean")}
        self.vr = {t: inst.vr_array(ns) for t, ns in self.names.items()}
        self.buf = {"Real": (ctypes.c_double * len(self.names["Real"]))(),
                    "Integer": (ctypes.c_int32 * len(self.names["Integer"]))(),
                    "Boolean": inst.bool_array(len(self.names["Boolean"]))}
        self.index = {(t, name): i for t, ns in self.names.items() for i, name in enumerate(ns)}
        self.inputs: dict[str, list] = {"Real": [], "Integer": [], "Boolean": []}

    def read(self) -> None:
        i = self.inst
        for t, get in (("Real", i.raw_get_real), ("Integer", i.raw_get_integer), ("Boolean", i.raw_get_boolean)):
            k = len(self.names[t])
            if k:
                i.check(get(i.c, self.vr[t], k, self.buf[t]), f"get{t} ({i.path.stem})")

    def wire(self) -> None:
        """Buffers for the inputs, once every connection is known."""
        self.in_vr = {t: self.inst.vr_array([name for name, _, _ in conns]) for t, conns in self.inputs.items()}
        self.in_buf = {"Real": (ctypes.c_double * len(self.inputs["Real"]))(),
                       "Integer": (ctypes.c_int32 * len(self.inputs["Integer"]))(),
                       "Boolean": self.inst.bool_array(len(self.inputs["Boolean"]))}

    def write(self) -> None:
        i = self.inst
        # the host loop's order: Booleans, Integers, Reals
        for t, put in (("Boolean", i.raw_set_boolean), ("Integer", i.raw_set_integer), ("Real", i.raw_set_real)):
            conns = self.inputs[t]
            if conns:
                buf = self.in_buf[t]
                for k, (_, src, at) in enumerate(conns):
                    buf[k] = src[at]
                i.check(put(i.c, self.in_vr[t], len(conns), buf), f"set{t} ({i.path.stem})")


def _master(instances, parameters, connections, n: int, h: float, progress: bool) -> dict[str, np.ndarray]:
    """Initialize, then n Jacobi steps of h; every output of every component at t0 + k h, k = 0..n."""
    from ..fmi.fmurun import FmuError

    ports = {name: _Ports(inst) for name, inst in instances.items()}
    for a, ac, b, bc in connections:
        src, dst = ports[a], ports[b]
        typ = instances[a].variables[ac].type
        if typ not in ("Real", "Integer", "Boolean") or instances[b].variables[bc].type != typ:
            raise ValueError(f"connection {a}.{ac} -> {b}.{bc}: only connections of one type (Real, Integer, "
                             "Boolean)")
        dst.inputs[typ].append((bc, src.buf[typ], src.index[(typ, ac)]))
    for p in ports.values():
        p.wire()
    t0, t_end = 0.0, n * h
    for name, inst in instances.items():
        inst.enter_initialization(parameters.get(name, {}), t0, t_end)
    # the connections in Initialization Mode, until the initial values stand still (each pass settles at
    # least one more link of any chain: as many passes as components at most)
    previous = None
    for _ in range(len(ports) + 1):
        for p in ports.values():
            p.read()
        now = [bytes(b) for p in ports.values() for b in p.buf.values()]
        if now == previous:
            break
        previous = now
        for p in ports.values():
            p.write()
    else:
        raise FmuError("initialization", 3, ["the connections' initial values do not settle"])
    for inst in instances.values():
        inst.exit_initialization()
    from ..fmi.hostloop import HostLoop, usable

    if usable(list(instances.values())):
        # the same steps in the C loop (native FMUs): the same calls, the same bits (tested)
        names = list(instances)
        loop = HostLoop([instances[c] for c in names], [ports[c].names for c in names],
                        [(names.index(a), ac, names.index(b), bc) for a, ac, b, bc in connections])
        parts: list = []
        try:
            parts.extend(loop.chunks(n, t0, h))
        except FmuError as err:
            done = np.concatenate(parts + [err.partial])
            err.partial = {f"{names[i]}.{v}": done[:, 1 + j] for j, (i, v) in enumerate(loop.columns)}
            raise
        done = np.concatenate(parts)
        out = {f"{names[i]}.{v}": done[:, 1 + j] for j, (i, v) in enumerate(loop.columns)}
        out["time"] = t0 + np.arange(n + 1) * h
        return out
    columns = {f"{name}.{v}": [] for name, p in ports.items() for t in p.names for v in p.names[t]}
    record = [(columns[f"{name}.{v}"], p.buf[t], i) for name, p in ports.items() for t in p.names
              for i, v in enumerate(p.names[t])]
    steps = [(inst.raw_do_step, inst.c, inst) for inst in instances.values()]
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=n, unit="step", unit_scale=True, leave=False)
    try:
        for k in range(n + 1):
            t = t0 + k * h
            for p in ports.values():
                p.read()
            for col, buf, i in record:
                col.append(buf[i])
            if k == n:
                break
            for p in ports.values():
                p.write()
            for do_step, c, inst in steps:
                status = do_step(c, t, h, 1)
                if status > 1:
                    raise FmuError(f"fmi{inst.fmi_version}DoStep ({inst.path.stem})", status, inst.messages, t)
            if bar is not None and k % 8192 == 0:
                bar.update(8192)
    except FmuError as err:
        err.partial = {name: np.asarray(col) for name, col in columns.items()}
        raise
    finally:
        if bar is not None:
            bar.close()
    out = {name: np.asarray(col) for name, col in columns.items()}
    out["time"] = t0 + np.arange(n + 1) * h
    return out


def _column_source(column: str) -> str:
    """A machine run's column (``x.position``, ``x.estimator.force_collision``) -> its SSP signal."""
    from .bench import _source

    return column if column == "time" else ".".join(_source(column))


def _machine_rows(outputs: Mapping[str, np.ndarray]) -> np.ndarray:
    """Every output of a run -> the machine bench's rows (:data:`dobguard.machine.bench.COLUMNS`)."""
    from .bench import DTYPE

    rows = np.zeros(len(outputs["time"]), dtype=DTYPE)
    for name in DTYPE.names:
        rows[name] = outputs[_column_source(name)]
    return rows


# ------------------------------------------------------------------ another tool's result
@dataclass(frozen=True)
class Comparison:
    """Another tool's result against a machine run, column by column.

    Attributes
    ----------
    path : Path
        The result file.
    exact : bool
        Compared bit for bit (a ``.mat`` file's doubles); else at a relative 1e-11 (a text file's digits).
    rows : int
        Communication points compared.
    differing : dict
        Column -> (samples that differ, largest difference) where any does.
    missing : tuple of str
        Columns the file does not have.
    """

    path: Path
    exact: bool
    rows: int
    differing: dict
    missing: tuple

    @property
    def equal(self) -> bool:
        """Every column there and equal."""
        return not self.differing and not self.missing

    def text(self) -> str:
        """A report to print."""
        how = "bit for bit" if self.exact else "to a relative 1e-11 (its text digits)"
        lines = [f"{self.path}: {self.rows} communication points compared {how}: "
                 + ("every column equal" if self.equal else f"{len(self.differing)} columns differ, "
                                                            f"{len(self.missing)} missing")]
        lines += [f"  {name}: {n} samples differ, largest by {d:.3g}" for name, (n, d) in self.differing.items()]
        lines += [f"  {name}: not in the file" for name in self.missing]
        return "\n".join(lines)


def _read_mat(path: Path) -> dict[str, np.ndarray]:
    """A Dymola-layout result (``Aclass``, ``name``, ``dataInfo``, ``data_1``, ``data_2``: OMSimulator's
    ``.mat``) -> signal -> values over time (constants repeated)."""
    import scipy.io

    m = scipy.io.loadmat(str(path), chars_as_strings=False)
    aclass = ["".join(row).strip() for row in np.atleast_2d(m["Aclass"])]
    transposed = len(aclass) > 3 and aclass[3].startswith("binTrans")
    names_matrix = np.atleast_2d(m["name"])
    names = ["".join(c).rstrip("\x00 ").strip() for c in (names_matrix.T if transposed else names_matrix)]
    info = m["dataInfo"] if transposed else m["dataInfo"].T
    data = {k: (m[k] if transposed else m[k].T) for k in ("data_1", "data_2") if k in m}
    n = data["data_2"].shape[1]
    out = {}
    for i, name in enumerate(names):
        which, col = int(info[0, i]), int(info[1, i])
        block = data["data_2"] if which in (0, 2) else data["data_1"]
        values = np.sign(col) * block[abs(col) - 1] if col else block[0]
        out[name] = values if values.shape[0] == n else np.full(n, values[0])
    return out


def _read_csv(path: Path) -> dict[str, np.ndarray]:
    import csv

    with open(path, newline="") as fh:
        reader = csv.reader(fh, skipinitialspace=True)
        header = [h.strip() for h in next(reader)]
        values = np.array([[float(x) for x in row] for row in reader if row], dtype=float)
    return {name: values[:, i] for i, name in enumerate(header)}


def compare_result(path: str | Path, rows: np.ndarray, h: float | None = None) -> Comparison:
    """Compare another tool's result of a machine SSP run (OMSimulator's ``.mat`` or ``.csv``) with ``rows``.

    Signals are matched by their ending ``<component>.<variable>`` (a tool's prefix, as OMSimulator's
    ``Machine.Machine.``, is ignored); where a tool records a communication point more than once (before
    and after it passes the connections), its last record is the one compared.

    Parameters
    ----------
    path : path
        The result file: ``.mat`` (compared bit for bit) or ``.csv`` (at a relative 1e-11).
    rows : numpy.ndarray
        A machine run's rows (:func:`run_machine_ssp`, :meth:`dobguard.machine.bench.MachineBench.run`).
    h : float, optional
        The communication step [s] (default: the rows' own).
    """
    path = Path(path)
    signals = _read_mat(path) if path.suffix == ".mat" else _read_csv(path)
    exact = path.suffix == ".mat"
    h = h if h is not None else float(rows["time"][1] - rows["time"][0])
    time = signals.get("time")
    if time is None:
        raise ValueError(f"{path}: no 'time' signal")
    last = np.r_[np.nonzero(np.diff(time) > 1e-6 * h)[0], len(time) - 1]
    if len(last) != len(rows) or not np.allclose(time[last], rows["time"], rtol=0.0, atol=1e-6 * h):
        raise ValueError(f"{path}: {len(last)} communication points from {time[0]!r} to {time[-1]!r} s, the run "
                         f"has {len(rows)} from {rows['time'][0]!r} to {rows['time'][-1]!r} s")
    by_suffix = {}
    for name in signals:
        parts = name.split(".")
        if len(parts) >= 2:
            by_suffix[".".join(parts[-2:])] = name
    differing, missing = {}, []
    for column in rows.dtype.names:
        if column == "time":
            continue
        source = _column_source(column)
        if source not in by_suffix:
            missing.append(column)
            continue
        theirs = signals[by_suffix[source]][last]
        ours = rows[column].astype(float)
        same = theirs == ours if exact else np.isclose(theirs, ours, rtol=1e-11, atol=0.0)
        if not same.all():
            bad = ~same
            differing[column] = (int(bad.sum()), float(np.max(np.abs(theirs[bad] - ours[bad]))))
    return Comparison(path, exact, len(rows), differing, tuple(missing))
