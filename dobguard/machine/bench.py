"""The machine bench: the NC, three axes with an estimator each, the workspace, one stop.

Eight FMUs through FMPy (the native FMI 2.0 builds by default; every build gives the same bits),
stepped together every sample h (Jacobi, like :mod:`dobguard.bench.master`).  At each
communication point t_k the master reads every FMU's outputs of t_k, then sets

- each drive's ``position_command``, ``velocity_command``, ``acceleration_command`` to the NC's
  point for it (the NC's outputs at t_k are its point for t_k+1, which the drive takes as the
  reference of the sample at the step's end), and its ``force_external`` to the workspace's force
  on that axis;
- each estimator's ``current_ref`` and ``position`` to its drive's, and ``cutting`` to the NC's;
- the workspace's gauge point and velocity to the drives' true positions and velocities, its
  spindle speed to the NC's;
- the NC's ``alarm_x``, ``alarm_y``, ``alarm_z`` to the estimators' ``collision`` and every drive's
  ``stop`` to the NC's ``stop`` (their OR, one NC cycle later); with the stop reaction the drives brake on
  it (``stop_enabled``) and the NC holds its program (``feed_hold``), without it both ignore it;

then steps all eight from t_k to t_k+1 (the connections of :mod:`dobguard.machine.wiring`).  The
contact force a drive feels over [t_k, t_k+1] is the workspace's of the positions of t_k-1 (one
sample of explicit coupling); an alarm of sample k reaches the NC at t_k+1 (the estimator
publishes sample k's estimate there), its stop the drives at t_k+2, which brake from that sample.
"""

from __future__ import annotations

import ctypes
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ..fmi.fmurun import FmuError, FmuInstance
from .wiring import AXES, COMPONENTS
#: Each axis's presets (plant and estimator): y is built as x, z carries gravity (the paper's x and z)
AXIS_PRESET = {"x": "x", "y": "x", "z": "z"}
#: Seed offsets of the three drives' noise (independent axes)
SEED_OFFSET = {"x": 0, "y": 1000, "z": 2000}

NC_REAL = tuple(f"{q}_{a}" for q in ("position", "velocity", "acceleration") for a in AXES) + ("spindle_speed",)
NC_BOOL = ("cutting", "program_done", "stop", "held")
PLANT_REAL = ("current_ref", "position", "position_true", "velocity_true", "position_reference")
PLANT_BOOL = ("stopped",)
EST_REAL = ("force_collision", "detection_time")
WS_REAL = ("force_x", "force_y", "force_z", "force_peak", "tool_tip_z")
WS_BOOL = ("contact", "cutting", "holder_contact", "tool_broken")

#: Columns of a machine run (component prefix + the FMUs' variable names)
COLUMNS = (("time",) + tuple(f"nc.{n}" for n in NC_REAL + NC_BOOL)
           + tuple(f"{a}.{n}" for a in AXES for n in PLANT_REAL + PLANT_BOOL)
           + tuple(f"{a}.estimator.{n}" for a in AXES for n in EST_REAL)
           + tuple(f"workspace.{n}" for n in WS_REAL + WS_BOOL) + ("nc.line", "nc.tool"))
#: The NC's Integer outputs a run reads (the program line, the tool in the spindle)
NC_INT = ("line", "tool")


@dataclass(frozen=True)
class MachineRun:
    """What a machine run gives: its rows and the events a crash study scores.

    Attributes
    ----------
    rows : numpy.ndarray
        Structured array, one row per sample (:data:`COLUMNS`).
    first_contact : float or None
        Time of the first sample with a contact, cutting included [s].
    crash : float or None
        Time of the first contact the program does not mean [s]: the tool touching (not cutting),
        the holder, or the tool broken.
    detections : dict
        Axis -> the estimator's detection time [s], or None.
    first_detector : str or None
        The axis whose estimator alarmed first (ties: x, y, z order).
    latency : float or None
        First detection minus the crash [s]; negative where the alarm came first (an overload seen
        in the cut before the tool broke, say).
    false_alarm : bool
        An estimator alarmed before any contact: with the tool in the air.
    peak_force : float
        Largest contact force magnitude [N].
    holder_contact : bool
        The holder (spindle nose) touched a body.
    tool_broken : bool
    travel_after_crash : float
        Distance of the gauge point from the crash to the run's end [m] (0 without a crash).
    """

    rows: np.ndarray = field(repr=False)
    first_contact: float | None
    crash: float | None
    detections: dict
    first_detector: str | None
    latency: float | None
    false_alarm: bool
    peak_force: float
    holder_contact: bool
    tool_broken: bool
    travel_after_crash: float

    def summary(self) -> dict[str, Any]:
        """The events as plain values (no rows)."""
        out = asdict(self)
        out.pop("rows")
        return out


def machine_fmus(build: str | None = None, dest_dir: Path | None = None) -> dict[str, Path]:
    """Model -> FMU path of one build (``native``, ``fmi3`` or ``python``), built where stale or missing (the
    natives copied from the package where it ships current ones)."""
    from ..fmi.builds import BUILDS, DIST, build as build_python, default_build, install_prebuilt, is_current
    from ..fmi.nativebuild import build_native, fmu_path
    from ..fmi.nativebuild import is_current as native_current

    dest_dir = Path(dest_dir) if dest_dir is not None else DIST
    build = build or default_build(dest_dir)
    if build not in BUILDS:
        raise ValueError(f"unknown build {build!r}; known: {', '.join(BUILDS)}")
    out = {}
    for model in sorted(set(COMPONENTS.values())):
        if build == "python":
            path = dest_dir / f"{model}.fmu"
            if not is_current(model, dest_dir):
                build_python(model, dest_dir)
        else:
            version = 2 if build == "native" else 3
            path = fmu_path(model, version, dest_dir)
            # the package's shipped build where it is current (a machine without a compiler), else built here
            if not native_current(model, version, dest_dir) and install_prebuilt(model, version, dest_dir) is None:
                build_native(model, version, dest_dir)
        out[model] = path
    return out


def start_values(path_table: str, seed: int = 1, stop: bool = False, tool_length: float = 0.100,
                 estimators: Mapping[str, Mapping[str, Any]] | None = None,
                 workspace: Mapping[str, Any] | None = None, start: tuple | None = None,
                 stop_category: int = 2, tools: Mapping[int, Any] | None = None) -> dict[str, dict[str, Any]]:
    """Component -> the start values a machine run sets (over each FMU's defaults); the arguments are
    :meth:`MachineBench.run`'s.  The bench and the machine's SSP (:mod:`dobguard.machine.ssp`) both set these.

    ``path_table`` is what the NC is given: a path, or a file name among the NC's shipped programs.  Without
    the stop, the drives ignore the NC's stop (``stop_enabled`` false) and the NC plays on (``feed_hold``
    false): the wiring stays the same, so the NC's ``stop`` still shows the alarms' OR.  ``tools``: the
    magazine (tool number -> :class:`dobguard.machine.setup.Tool`; default the set-up's), the workspace's
    tool table; ``tool_length`` is the workspace's tool 0 (a run whose NC holds no tool).
    """
    from .setup import Setup
    from ballscrew_axis.presets import preset_parameters
    from collision_estimator.variables import PRESETS
    from nc_program.core import PathTable

    if start is None:
        start = PathTable.load(str(path_table)).start
    values: dict[str, dict[str, Any]] = {"nc": {"path_table": str(path_table), "feed_hold": bool(stop)}}
    for i, a in enumerate(AXES):
        # sample 0 holds start_position: the commands are read from the first step on
        values[f"plant_{a}"] = {**preset_parameters(AXIS_PRESET[a], None), "reference_source": 1,
                                "start_position": float(start[i]), "end_position": float(start[i]) + 0.1,
                                "seed": int(seed) + SEED_OFFSET[a], "stop_enabled": bool(stop),
                                "stop_category": int(stop_category)}
        values[f"estimator_{a}"] = {**PRESETS[AXIS_PRESET[a]], **dict((estimators or {}).get(a, {}))}
    magazine = Setup(tools=dict(tools)) if tools is not None else Setup()
    values["workspace"] = {**magazine.workspace_tools(), **dict(workspace or {}), "tool_length": float(tool_length)}
    return values


class MachineBench:
    """The machine on the bench (the module docstring has the scheme).

    Parameters
    ----------
    build : str, optional
        ``"native"`` (default where a C compiler is), ``"fmi3"`` or ``"python"``.
    fmus : mapping, optional
        Model name -> FMU path (overrides ``build``).
    """

    def __init__(self, build: str | None = None, fmus: Mapping[str, Path] | None = None) -> None:
        paths = dict(fmus) if fmus is not None else machine_fmus(build)
        self.build = build
        self.fmu: dict[str, FmuInstance] = {}
        try:
            for name, model in COMPONENTS.items():
                self.fmu[name] = FmuInstance(paths[model], name)
        except Exception:
            self.close()
            raise

    def close(self) -> None:
        """Free every instance."""
        for inst in self.fmu.values():
            inst.close()
        self.fmu = {}

    def __enter__(self) -> "MachineBench":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def run(self, path_table: str | Path, duration: float, seed: int = 1, stop: bool = False,
            tool_length: float = 0.100, estimators: Mapping[str, Mapping[str, Any]] | None = None,
            workspace: Mapping[str, Any] | None = None, start: tuple | None = None,
            crash_line: int | None = None, stop_category: int = 2, progress: bool = False,
            tools: Mapping[int, Any] | None = None) -> MachineRun:
        """Run the program of ``path_table`` for ``duration`` seconds.

        Parameters
        ----------
        path_table : path or str
            The NC's planned program (``dobguard plan``, :func:`dobguard.machine.programs.plan_program`), or the
            file name of a shipped one (``crash_z_minus.path``: the NC's programs).
        duration : float
            Simulated time [s] (a whole number of samples).
        seed : int
            Noise seed of axis x (y and z get ``seed + 1000`` and ``seed + 2000``).
        stop : bool
            The stop reaction: every drive brakes on the OR of the estimators' alarms (the NC's ``stop``)
            and the NC holds its program.  Off, the same wiring with both ignoring it.
        stop_category : int
            The drives' stop reaction after braking: 1 torque off, 2 hold position.
        tool_length : float
            The true length [m] of the workspace's tool 0 (the tool of a program whose NC holds none).
        tools : mapping, optional
            The magazine, tool number -> :class:`dobguard.machine.setup.Tool` (default: the set-up's): the
            true length and diameter of each tool the NC's ``T M6`` may put into the spindle (its offset
            table says what it believes).
        estimators : mapping, optional
            Axis -> estimator start values over the axis's preset (default: the preset, the paper's rule at 5
            sigma).  The machine's own choice, each axis calibrated for itself at the budget, is
            :meth:`dobguard.detection.monitor.Monitor.estimators`: what the commands, the crash table and
            the machine studies give.
        workspace : mapping, optional
            Workspace start values (geometry, tool, holder).
        start : tuple, optional
            The axes' start positions [m] (default: the table's start point).
        crash_line : int, optional
            The program line of the crash (a scenario's mark): the crash is the first contact from
            that line's block on, cutting included; without it, the first contact the program does
            not mean (see :class:`MachineRun`).
        progress : bool
            A progress bar (tqdm).

        Raises
        ------
        FmuError
            An FMU refused initialization or a step; ``exc.partial`` holds the rows before.
        """
        from ..bench.scenarios import SAMPLE_TIME

        h = SAMPLE_TIME
        n = int(round(duration / h))
        if n < 1 or abs(n * h - duration) > 1e-9 * max(1.0, duration):
            raise ValueError(f"duration {duration!r} s is not a positive whole number of samples of {h} s")
        # a file here by its absolute path (the NC resolves its own way), else a shipped program's name
        table = Path(path_table).resolve() if Path(path_table).exists() else path_table
        values = start_values(str(table), seed, stop, tool_length, estimators, workspace, start, stop_category,
                              tools)
        t0, t_end = 0.0, n * h
        f = self.fmu
        f["nc"].initialize(values["nc"], t0, t_end)
        for a in AXES:
            f[f"plant_{a}"].initialize(values[f"plant_{a}"], t0, t_end)
            f[f"estimator_{a}"].initialize(values[f"estimator_{a}"], t0, t_end)
        # the workspace's inputs at initialization: the drives' initial positions (what a master passing the
        # connections in Initialization Mode gives it; the drives' commands are not read before the first step)
        pos0 = {a: f[f"plant_{a}"].get(["position_true"])["position_true"] for a in AXES}
        tool0 = int(f["nc"].get(["tool"])["tool"])
        f["workspace"].initialize({**values["workspace"], **{f"position_{a}": pos0[a] for a in AXES},
                                   "tool": tool0}, t0, t_end)
        rows = self._loop(n, h, t0, progress)
        return _score(rows, h, crash_line)

    def _loop(self, n: int, h: float, t0: float, progress: bool) -> np.ndarray:
        from ..fmi.hostloop import usable

        if usable(list(self.fmu.values())):
            return self._loop_c(n, h, t0, progress)
        return self._loop_python(n, h, t0, progress)

    def _loop_c(self, n: int, h: float, t0: float, progress: bool) -> np.ndarray:
        """The steps of :meth:`_loop_python` in :mod:`dobguard.fmi.hostloop`'s C loop (native FMUs): the
        connections of the wiring table, the same calls, the same bits (tested)."""
        from ..fmi.hostloop import HostLoop
        from .wiring import CONNECTIONS

        names = list(self.fmu)
        outputs = {"nc": {"Real": NC_REAL, "Boolean": NC_BOOL, "Integer": NC_INT},
                   "workspace": {"Real": WS_REAL, "Boolean": WS_BOOL},
                   **{f"plant_{a}": {"Real": PLANT_REAL, "Boolean": PLANT_BOOL} for a in AXES},
                   **{f"estimator_{a}": {"Real": EST_REAL, "Boolean": ("collision",)} for a in AXES}}
        loop = HostLoop([self.fmu[c] for c in names], [outputs[c] for c in names],
                        [(names.index(a), ac, names.index(b), bc) for a, ac, b, bc in CONNECTIONS])
        where = {(names[i], name): 1 + k for k, (i, name) in enumerate(loop.columns)}
        bar = None
        if progress:
            from tqdm import tqdm
            bar = tqdm(total=n, unit="step", unit_scale=True, leave=False)
        parts = []
        try:
            for raw in loop.chunks(n, t0, h):
                parts.append(_machine_rows(raw, where))
                if bar is not None:
                    bar.update(len(raw))
        except FmuError as err:
            err.partial = np.concatenate(parts + [_machine_rows(err.partial, where)])
            raise
        finally:
            if bar is not None:
                bar.close()
        return np.concatenate(parts)

    def _loop_python(self, n: int, h: float, t0: float, progress: bool) -> np.ndarray:
        f = self.fmu
        nc, ws = f["nc"], f["workspace"]
        plants, ests = [f[f"plant_{a}"] for a in AXES], [f[f"estimator_{a}"] for a in AXES]
        dbl = ctypes.c_double
        nc_r, nc_b, nc_i = (dbl * len(NC_REAL))(), nc.bool_array(len(NC_BOOL)), (ctypes.c_int32 * len(NC_INT))()
        vr_nc_r, vr_nc_b, vr_nc_i = nc.vr_array(NC_REAL), nc.vr_array(NC_BOOL), nc.vr_array(NC_INT)
        vr_w_tool, w_tool = ws.vr_array(["tool"]), (ctypes.c_int32 * 1)()
        p_r = [(dbl * len(PLANT_REAL))() for _ in AXES]
        p_b = [p.bool_array(len(PLANT_BOOL)) for p in plants]
        vr_p_r, vr_p_b = [p.vr_array(PLANT_REAL) for p in plants], [p.vr_array(PLANT_BOOL) for p in plants]
        vr_p_in = [p.vr_array(["position_command", "velocity_command", "acceleration_command", "force_external"])
                   for p in plants]
        vr_p_stop = [p.vr_array(["stop"]) for p in plants]
        vr_nc_alarm = nc.vr_array([f"alarm_{a}" for a in AXES])
        alarm_buf = nc.bool_array(3)
        p_in = [(dbl * 4)() for _ in AXES]
        stop_buf = [p.bool_array(1) for p in plants]
        e_r = [(dbl * len(EST_REAL))() for _ in AXES]
        vr_e_r = [e.vr_array(EST_REAL) for e in ests]
        vr_e_in = [e.vr_array(["current_ref", "position"]) for e in ests]
        vr_e_cut = [e.vr_array(["cutting"]) for e in ests]
        e_in = [(dbl * 2)() for _ in AXES]
        cut_buf = [e.bool_array(1) for e in ests]
        w_r, w_b = (dbl * len(WS_REAL))(), ws.bool_array(len(WS_BOOL))
        vr_w_r, vr_w_b = ws.vr_array(WS_REAL), ws.vr_array(WS_BOOL)
        vr_w_in = ws.vr_array([f"position_{a}" for a in AXES] + [f"velocity_{a}" for a in AXES] + ["spindle_speed"])
        w_in = (dbl * 7)()
        i_pos, i_vel = PLANT_REAL.index("position_true"), PLANT_REAL.index("velocity_true")
        i_det = EST_REAL.index("detection_time")
        i_cut, i_stop = NC_BOOL.index("cutting"), NC_BOOL.index("stop")
        everyone = [nc, *plants, *ests, ws]
        steps = [(inst.c, inst.raw_do_step, inst) for inst in everyone]
        rows = []
        bar = None
        if progress:
            from tqdm import tqdm
            bar = tqdm(total=n, unit="step", unit_scale=True, leave=False)
        stop_state = False
        cut_state = False
        alarms_state = [False, False, False]
        k = 0
        try:
            while True:
                t = t0 + k * h
                nc.raw_get_real(nc.c, vr_nc_r, len(NC_REAL), nc_r)
                nc.raw_get_boolean(nc.c, vr_nc_b, len(NC_BOOL), nc_b)
                nc.raw_get_integer(nc.c, vr_nc_i, len(NC_INT), nc_i)
                ws.raw_get_real(ws.c, vr_w_r, len(WS_REAL), w_r)
                ws.raw_get_boolean(ws.c, vr_w_b, len(WS_BOOL), w_b)
                alarms = [False, False, False]
                row = [t, *nc_r, *[bool(b) for b in nc_b]]
                for i, (p, e) in enumerate(zip(plants, ests)):
                    p.raw_get_real(p.c, vr_p_r[i], len(PLANT_REAL), p_r[i])
                    p.raw_get_boolean(p.c, vr_p_b[i], len(PLANT_BOOL), p_b[i])
                    row += [*p_r[i], bool(p_b[i][0])]
                for i, e in enumerate(ests):
                    e.raw_get_real(e.c, vr_e_r[i], len(EST_REAL), e_r[i])
                    alarms[i] = e_r[i][i_det] >= 0.0  # collision: detection_time >= 0 while latched
                    row += [*e_r[i]]
                row += [*w_r, *[bool(b) for b in w_b], int(nc_i[0]), int(nc_i[1])]
                rows.append(tuple(row))
                if k == n:
                    break
                cutting = bool(nc_b[i_cut])
                nc_stop = bool(nc_b[i_stop])
                if alarms != alarms_state:
                    alarm_buf[0], alarm_buf[1], alarm_buf[2] = alarms
                    nc.raw_set_boolean(nc.c, vr_nc_alarm, 3, alarm_buf)
                    alarms_state = alarms
                for i, (p, e) in enumerate(zip(plants, ests)):
                    buf = p_in[i]
                    buf[0], buf[1], buf[2], buf[3] = nc_r[i], nc_r[3 + i], nc_r[6 + i], w_r[i]
                    p.raw_set_real(p.c, vr_p_in[i], 4, buf)
                    if nc_stop != stop_state:
                        stop_buf[i][0] = nc_stop
                        p.raw_set_boolean(p.c, vr_p_stop[i], 1, stop_buf[i])
                    e_in[i][0], e_in[i][1] = p_r[i][0], p_r[i][1]
                    e.raw_set_real(e.c, vr_e_in[i], 2, e_in[i])
                    if cutting != cut_state:
                        cut_buf[i][0] = cutting
                        e.raw_set_boolean(e.c, vr_e_cut[i], 1, cut_buf[i])
                    w_in[i], w_in[3 + i] = p_r[i][i_pos], p_r[i][i_vel]
                stop_state = nc_stop
                cut_state = cutting
                w_in[6] = nc_r[9]
                if nc_i[1] != w_tool[0]:  # the tool in the spindle, set when the NC changes it (and first)
                    w_tool[0] = nc_i[1]
                    ws.raw_set_integer(ws.c, vr_w_tool, 1, w_tool)
                ws.raw_set_real(ws.c, vr_w_in, 7, w_in)
                for c, do_step, inst in steps:
                    status = do_step(c, t, h, 1)
                    if status > 1:
                        raise FmuError(f"fmi{inst.fmi_version}DoStep ({inst.path.stem})", status, inst.messages, t)
                k += 1
                if bar is not None and k % 8192 == 0:
                    bar.update(8192)
        except FmuError as err:
            err.partial = _array(rows)
            raise
        finally:
            if bar is not None:
                bar.close()
        return _array(rows)


def _source(column: str) -> tuple[str, str]:
    """A column (``x.position``, ``x.estimator.force_collision``, ``nc.line``) -> (component, variable)."""
    head, _, rest = column.partition(".")
    if head in AXES:
        if rest.startswith("estimator."):
            return f"estimator_{head}", rest[len("estimator."):]
        return f"plant_{head}", rest
    return head, rest


def _machine_rows(raw: np.ndarray, where: Mapping[tuple[str, str], int]) -> np.ndarray:
    """The C loop's float rows as :data:`DTYPE` rows (``where``: (component, variable) -> column)."""
    rows = np.empty(len(raw), dtype=DTYPE)
    rows["time"] = raw[:, 0]
    for name in DTYPE.names[1:]:
        col = raw[:, where[_source(name)]]
        kind = DTYPE[name]
        rows[name] = col != 0.0 if kind == bool else col.astype(kind) if kind != float else col
    return rows


def _dtype() -> np.dtype:
    kinds = []
    for name in COLUMNS:
        short = name.rsplit(".", 1)[-1]
        kind = bool if short in NC_BOOL + PLANT_BOOL + WS_BOOL else np.int32 if short in NC_INT else float
        kinds.append((name, kind))
    return np.dtype(kinds)


DTYPE = _dtype()


def _array(rows: list) -> np.ndarray:
    return np.array(rows, dtype=DTYPE) if rows else np.zeros(0, dtype=DTYPE)


def _score(rows: np.ndarray, h: float, crash_line: int | None = None) -> MachineRun:
    contact = rows["workspace.contact"]
    touched = contact.any()
    first_contact = float(rows["time"][np.argmax(contact)]) if touched else None
    if crash_line is not None:
        at = rows["nc.line"] == crash_line
        crashed = contact & (np.arange(len(rows)) >= (np.argmax(at) if at.any() else len(rows)))
    else:
        crashed = (contact & ~rows["workspace.cutting"]) | rows["workspace.tool_broken"]
    first = float(rows["time"][np.argmax(crashed)]) if crashed.any() else None
    detections = {}
    for a in AXES:
        det = rows[f"{a}.estimator.detection_time"]
        detections[a] = float(det[det >= 0.0][0]) if (det >= 0.0).any() else None
    found = [(t, a) for a, t in detections.items() if t is not None]
    first_detector, first_detection = (min(found)[1], min(found)[0]) if found else (None, None)
    latency = first_detection - first if first is not None and first_detection is not None else None
    false_alarm = first_detection is not None and (first_contact is None or first_detection < first_contact)
    travel = 0.0
    if first is not None:
        k = int(np.argmax(crashed))
        travel = math.sqrt(sum((float(rows[f"{a}.position_true"][-1]) - float(rows[f"{a}.position_true"][k])) ** 2
                               for a in AXES))
    return MachineRun(rows=rows, first_contact=first_contact, crash=first, detections=detections,
                      first_detector=first_detector,
                      latency=latency, false_alarm=false_alarm, peak_force=float(rows["workspace.force_peak"][-1]),
                      holder_contact=bool(rows["workspace.holder_contact"].any()),
                      tool_broken=bool(rows["workspace.tool_broken"].any()), travel_after_crash=travel)


def write_rows(rows: np.ndarray, out: str | Path) -> Path:
    """A run's rows to ``.csv`` or ``.parquet`` (pyarrow)."""
    out = Path(out)
    if out.suffix == ".parquet":
        import pyarrow as pa
        import pyarrow.parquet as pq

        pq.write_table(pa.table({name: rows[name] for name in rows.dtype.names}), out)
    elif out.suffix == ".csv":
        import csv

        with open(out, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(rows.dtype.names)
            for r in rows.tolist():
                w.writerow([int(x) if isinstance(x, bool) else repr(x) if isinstance(x, float) else x for x in r])
    else:
        raise ValueError(f"{out}: the result file must end in .csv or .parquet")
    return out
