"""Thin, fast FMPy plumbing: one FMU instance, loaded once, reset and re-initialized per run.

The per-step loop calls FMPy's raw ctypes functions (``FMU2Slave._functions``,
stable in the pinned fmpy 0.3.32) with pre-built value-reference and value
arrays; FMPy's list-taking wrappers cost about twice as much per call.  Log
messages of the FMU are collected in :attr:`FmuInstance.messages` so callers can
report them.
"""

from __future__ import annotations

import ctypes
import math
import itertools
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

FMI2_STATUS = ("ok", "warning", "discard", "error", "fatal", "pending")


class FmuError(RuntimeError):
    """An FMI call returned discard, error or fatal; the message holds the FMU's log."""

    def __init__(self, function: str, status: int, messages: Sequence[str], time: float | None = None):
        label = FMI2_STATUS[status] if 0 <= status < len(FMI2_STATUS) else str(status)
        where = "" if time is None else f" at t={time:.9g} s"
        log = "; ".join(messages) if messages else "(no log message)"
        super().__init__(f"{function} returned {label}{where}: {log}")
        self.function, self.status, self.messages, self.time = function, status, list(messages), time


@dataclass(frozen=True)
class _Var:
    name: str
    vr: int
    type: str
    causality: str
    start: Any


#: Messages of native FMI 2 instances, by component-environment key (see _native_logger).
_NATIVE_LOGS: dict[int, list] = {}
_NATIVE_LOGGER = None
_next_key = itertools.count(1)


def _native_logger():
    """The one process-wide FMI 2 logger of native FMUs, behind FMPy's logger proxy.

    A native FMI 2 FMU passes its message as an argument to a ``"%s"`` format
    (never as the format).  ctypes cannot take variadic callbacks, so FMPy's C
    proxy formats and forwards; it keeps a single global target, so every
    native instance shares this one callback and messages are routed by the
    component environment, a key of :data:`_NATIVE_LOGS`.
    """
    global _NATIVE_LOGGER
    if _NATIVE_LOGGER is None:
        from fmpy.fmi2 import fmi2CallbackLoggerTYPE

        def _log(env, name, status, category, message):
            target = _NATIVE_LOGS.get(env or 0)
            if target is not None:
                target.append(f"[{FMI2_STATUS[status] if status < 6 else status}] "
                              f"{message.decode('utf-8', 'replace')}")

        _NATIVE_LOGGER = fmi2CallbackLoggerTYPE(_log)
    return _NATIVE_LOGGER


class FmuInstance:
    """A co-simulation FMU (FMI 2.0 or 3.0; pythonfmu or native), extracted and instantiated once.

    Parameters
    ----------
    path : str or Path
        The ``.fmu`` file.
    instance_name : str
        Instance name passed to the FMU's instantiate function.

    Attributes
    ----------
    fmi_version : int
        2 or 3.
    native : bool
        Built by dobguard's native generator (C), as opposed to pythonfmu.
    bool_type : ctypes type
        Element type of Boolean value arrays for the raw calls (int in FMI 2, bool in FMI 3).

    Raises
    ------
    FileNotFoundError
        No file at ``path``.
    """

    def __init__(self, path: str | Path, instance_name: str = "instance") -> None:
        from fmpy import extract, read_model_description

        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"FMU not found: {path} (build it with `dobguard build`)")
        self.path = path
        self.model_description = md = read_model_description(str(path))
        self.fmi_version = int(md.fmiVersion.split(".")[0])
        self.native = (md.generationTool or "").startswith("dobguard.fmi.nativegen")
        self.variables = {v.name: _Var(v.name, v.valueReference, v.type, v.causality, v.start)
                          for v in md.modelVariables}
        self._unzip = extract(str(path))
        self.messages: list[str] = []
        self._key = None
        if self.fmi_version == 3:
            self._instantiate3(md, instance_name)
        else:
            self._instantiate2(md, instance_name)
        self._fresh = True

    def _instantiate2(self, md, instance_name):
        from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, defaultCallbacks

        self._callbacks = fmi2CallbackFunctions()
        if self.native:
            from fmpy.logging import addLoggerProxy

            self._key = next(_next_key)
            _NATIVE_LOGS[self._key] = self.messages
            self._callbacks.logger = _native_logger()
            self._callbacks.componentEnvironment = self._key
            addLoggerProxy(ctypes.byref(self._callbacks))
        else:
            # pythonfmu passes its message as the format: no proxy, which would format it again.
            def _log(env, name, status, category, message):
                self.messages.append(f"[{FMI2_STATUS[status] if status < 6 else status}] "
                                     f"{message.decode('utf-8', 'replace')}")

            self._logger = fmi2CallbackLoggerTYPE(_log)  # keep a reference: C holds the pointer
            self._callbacks.logger = self._logger
        self._callbacks.allocateMemory = defaultCallbacks.allocateMemory
        self._callbacks.freeMemory = defaultCallbacks.freeMemory
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=self._unzip,
                             modelIdentifier=md.coSimulation.modelIdentifier, instanceName=instance_name)
        self.fmu.instantiate(callbacks=self._callbacks, loggingOn=True)
        f = self.fmu._functions
        self.c = self.fmu.component
        self.bool_type = ctypes.c_int
        self.raw_do_step = f["fmi2DoStep"]
        self.raw_set_real = f["fmi2SetReal"]
        self.raw_get_real = f["fmi2GetReal"]
        self.raw_set_boolean = f["fmi2SetBoolean"]
        self.raw_get_boolean = f["fmi2GetBoolean"]
        self.raw_get_integer = f["fmi2GetInteger"]
        self.raw_set_integer = f["fmi2SetInteger"]

    def _instantiate3(self, md, instance_name):
        from fmpy.fmi3 import FMU3Slave, fmi3IntermediateUpdateCallback, fmi3LogMessageCallback

        def _log(env, status, category, message):
            self.messages.append(f"[{FMI2_STATUS[status] if status < 6 else status}] "
                                 f"{message.decode('utf-8', 'replace')}")

        self._logger = fmi3LogMessageCallback(_log)
        self.fmu = FMU3Slave(guid=md.guid, unzipDirectory=self._unzip,
                             modelIdentifier=md.coSimulation.modelIdentifier, instanceName=instance_name)
        f = self.fmu._functions
        resources = os.path.join(self._unzip, "resources") + os.path.sep
        self.c = f["fmi3InstantiateCoSimulation"](
            instance_name.encode(), md.guid.encode(), resources.encode(), False, True, False, False,
            None, 0, None, self._logger, fmi3IntermediateUpdateCallback())
        if not self.c:
            raise FmuError("fmi3InstantiateCoSimulation", 3, self.messages)
        self.fmu.component = self.c
        self.bool_type = ctypes.c_bool
        do_step, set_real, get_real = f["fmi3DoStep"], f["fmi3SetFloat64"], f["fmi3GetFloat64"]
        set_bool, get_bool, get_int = f["fmi3SetBoolean"], f["fmi3GetBoolean"], f["fmi3GetInt32"]
        set_int = f["fmi3SetInt32"]
        flags = (ctypes.c_bool(), ctypes.c_bool(), ctypes.c_bool(), ctypes.c_double())
        refs = tuple(ctypes.byref(x) for x in flags)
        # The FMI 2 raw signatures, so one loop drives either version.
        self.raw_do_step = lambda c, t, h, no_set: do_step(c, t, h, no_set, *refs)
        self.raw_set_real = lambda c, vr, n, v: set_real(c, vr, n, v, n)
        self.raw_get_real = lambda c, vr, n, v: get_real(c, vr, n, v, n)
        self.raw_set_boolean = lambda c, vr, n, v: set_bool(c, vr, n, v, n)
        self.raw_get_boolean = lambda c, vr, n, v: get_bool(c, vr, n, v, n)
        self.raw_get_integer = lambda c, vr, n, v: get_int(c, vr, n, v, n)
        self.raw_set_integer = lambda c, vr, n, v: set_int(c, vr, n, v, n)

    def bool_array(self, n: int) -> ctypes.Array:
        """A Boolean value buffer of ``n`` elements for the raw calls."""
        return (self.bool_type * n)()

    # ----------------------------------------------------------- lifecycle
    def initialize(self, start_values: Mapping[str, Any] | None = None, start_time: float = 0.0,
                   stop_time: float | None = None) -> None:
        """(Reset if used before,) set start values, and run the initialization sequence.

        Raises
        ------
        KeyError
            A start value names no variable of this FMU.
        FmuError
            The FMU rejected the initialization; the message carries its log.
        """
        self.enter_initialization(start_values, start_time, stop_time)
        self.exit_initialization()

    def enter_initialization(self, start_values: Mapping[str, Any] | None = None, start_time: float = 0.0,
                             stop_time: float | None = None) -> None:
        """(Reset if used before,) enter Initialization Mode and set start values: a master passes its
        connections then (the FMU's outputs are its initial values), before :meth:`exit_initialization`."""
        start_values = dict(start_values or {})
        unknown = [k for k in start_values if k not in self.variables]
        if unknown:
            raise KeyError(f"{self.path.name} has no variable(s) {', '.join(unknown)}")
        self.messages.clear()
        try:
            if not self._fresh or self.native:  # a native reset is cheap and legal in any state
                self.fmu.reset()
            self._fresh = False
            if self.fmi_version == 3:
                self.fmu.enterInitializationMode(startTime=start_time, stopTime=stop_time)
            else:
                self.fmu.setupExperiment(startTime=start_time, stopTime=stop_time)
                self.fmu.enterInitializationMode()
            self.set(start_values)
        except Exception as exc:  # FMICallException: re-raise with the FMU's own words
            status = getattr(exc, "status", 3)
            raise FmuError(getattr(exc, "function", "initialization"), status, self.messages) from exc

    def exit_initialization(self) -> None:
        """Leave Initialization Mode (see :meth:`enter_initialization`)."""
        try:
            self.fmu.exitInitializationMode()
        except Exception as exc:  # FMICallException: re-raise with the FMU's own words
            status = getattr(exc, "status", 3)
            raise FmuError(getattr(exc, "function", "initialization"), status, self.messages) from exc
        # pythonfmu FMUs cannot return fmi2Error from initialization (see the
        # estimator's wrapper): an error-status log message is the refusal.
        errors = [m for m in self.messages if m.startswith(("[error]", "[fatal]"))]
        if errors:
            raise FmuError("fmi2ExitInitializationMode", 3, errors)

    def set(self, values: Mapping[str, Any]) -> None:
        """Set variables by name (any type) through FMPy's checked wrappers."""
        by_type: dict[str, tuple[list[int], list[Any]]] = {}
        for name, value in values.items():
            var = self.variables[name]
            vrs, vals = by_type.setdefault(var.type, ([], []))
            vrs.append(var.vr)
            vals.append(value)
        for typ, (vrs, vals) in by_type.items():
            getattr(self.fmu, f"set{typ}")(vrs, [bool(v) if typ == "Boolean" else v for v in vals])

    def get(self, names: Sequence[str]) -> dict[str, Any]:
        """Get variables by name (any type)."""
        out = {}
        for name in names:
            var = self.variables[name]
            out[name] = getattr(self.fmu, f"get{var.type}")([var.vr])[0]
        return out

    def vr_array(self, names: Sequence[str]) -> ctypes.Array:
        """Value references of ``names`` as a ctypes uint array, for the raw calls."""
        return (ctypes.c_uint * len(names))(*[self.variables[n].vr for n in names])

    def check(self, status: int, function: str, time: float | None = None) -> None:
        """Raise :class:`FmuError` if a raw call's status is worse than warning."""
        if status > 1:
            raise FmuError(function, status, self.messages, time)

    def terminate(self) -> None:
        """fmi2Terminate (the instance can still be reset and re-initialized)."""
        self.fmu.terminate()

    def close(self) -> None:
        """Free the instance and remove the extracted files."""
        import shutil

        # Free the instance only, no dlclose (FMPy's freeInstance does both):
        # the pythonfmu runtime's code shares the host's interpreter, so the
        # library stays loaded until the process exits.
        if self.c is not None:
            if self.fmi_version == 3:
                self.fmu.fmi3FreeInstance(self.c)
            else:
                self.fmu.fmi2FreeInstance(self.c)
            self.c = None
        if self._key is not None:
            _NATIVE_LOGS.pop(self._key, None)
            self._key = None
        shutil.rmtree(self._unzip, ignore_errors=True)

    def __enter__(self) -> "FmuInstance":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


ESTIMATOR_OUTPUTS_REAL = ("force_disturbance", "force_collision", "velocity", "glr_statistic", "detection_time",
                          "adapt_force_offset", "adapt_damping_ratio", "adapt_coulomb_ratio", "adapt_mass_ratio",
                          "adapt_sigma_ratio")
ESTIMATOR_OUTPUTS_BOOL = ("collision", "exceeding")
ESTIMATOR_OUTPUTS_INT = ("detection_count", "model_health")


def run_estimator_fmu(fmu: FmuInstance, current_ref: np.ndarray, position: np.ndarray,
                      acknowledge: np.ndarray | None = None, parameters: Mapping[str, Any] | None = None,
                      start_time: float = 0.0, cutting: np.ndarray | None = None,
                      host_step: float | None = None) -> np.ndarray:
    """Feed recorded samples through a CollisionEstimator FMU as a host does.

    By default one doStep per sample: sample k is set as input at ``t_k = start_time + k*h``
    and the outputs read after ``doStep(t_k, h)`` are that sample's estimate (see the FMU's
    timing).  With ``host_step`` H the host's communication points are ``t_i = start_time + i*H``:
    it sets the inputs of the latest sample at or before ``t_i`` (a host reading a signal of the
    grid ``start_time + k*h``) and calls ``doStep(t_i, H)``; one row per communication point.

    Parameters
    ----------
    fmu : FmuInstance
        A loaded ``CollisionEstimator.fmu`` (reset and re-initialized here).
    current_ref, position : array_like, shape (n,)
        Input samples [A], [m].
    acknowledge : array_like of bool, optional
        Acknowledge input per sample.
    parameters : mapping, optional
        Start values of parameters.
    start_time : float
        Time of sample 0 [s].
    cutting : array_like of bool, optional
        The NC's cutting signal per sample.
    host_step : float, optional
        The host's communication step H [s] (default: the sample time).

    Returns
    -------
    numpy.ndarray
        Structured array with ``time`` and the estimator's outputs per sample (with
        ``host_step``: per communication point, the outputs read after its step).

    Raises
    ------
    FmuError
        The FMU refused a step; the rows computed before it are in
        ``exc.partial`` (a structured array).
    """
    parameters = dict(parameters or {})
    cur = np.asarray(current_ref, dtype=float)
    pos = np.asarray(position, dtype=float)
    n = cur.size
    ack = None if acknowledge is None else np.asarray(acknowledge, dtype=bool)
    cut_l = None if cutting is None else np.asarray(cutting, dtype=bool).tolist()
    h = float(parameters.get("sample_time", fmu.variables["sample_time"].start))
    fmu.initialize(parameters, start_time=start_time, stop_time=start_time + n * h)

    dtype = [("time", float)] + [(k, float) for k in ESTIMATOR_OUTPUTS_REAL] + \
            [(k, bool) for k in ESTIMATOR_OUTPUTS_BOOL] + [(k, np.int32) for k in ESTIMATOR_OUTPUTS_INT]
    out = np.zeros(n, dtype=dtype)
    vr_in = fmu.vr_array(["current_ref", "position"])
    vr_ack = fmu.vr_array(["acknowledge"])
    vr_cut = fmu.vr_array(["cutting"])
    buf_cut = fmu.bool_array(1)
    vr_real = fmu.vr_array(ESTIMATOR_OUTPUTS_REAL)
    vr_bool = fmu.vr_array(ESTIMATOR_OUTPUTS_BOOL)
    vr_int = fmu.vr_array(ESTIMATOR_OUTPUTS_INT)
    buf_in = (ctypes.c_double * 2)()
    buf_ack = fmu.bool_array(1)
    buf_real = (ctypes.c_double * len(ESTIMATOR_OUTPUTS_REAL))()
    buf_bool = fmu.bool_array(len(ESTIMATOR_OUTPUTS_BOOL))
    buf_int = (ctypes.c_int * len(ESTIMATOR_OUTPUTS_INT))()
    c = fmu.c
    do_step, set_real, get_real = fmu.raw_do_step, fmu.raw_set_real, fmu.raw_get_real
    set_bool, get_bool, get_int = fmu.raw_set_boolean, fmu.raw_get_boolean, fmu.raw_get_integer
    cur_l, pos_l = cur.tolist(), pos.tolist()
    ack_l = None if ack is None else ack.tolist()
    rows = []
    if host_step is None:
        points = [(start_time + k * h, k) for k in range(n)]
        H = h
    else:
        H = float(host_step)
        m = int(math.floor((n - 1) * h / H + 1e-9)) + 1
        # the latest grid sample at or before each communication point t_i = start_time + i*H
        points = [(start_time + i * H, min(n - 1, int(math.floor(i * H / h + 1e-6)))) for i in range(m)]
        out = np.zeros(m, dtype=dtype)
    for row, (t, k) in enumerate(points):
        buf_in[0] = cur_l[k]
        buf_in[1] = pos_l[k]
        set_real(c, vr_in, 2, buf_in)
        if ack_l is not None:
            buf_ack[0] = ack_l[k]
            set_bool(c, vr_ack, 1, buf_ack)
        if cut_l is not None:
            buf_cut[0] = cut_l[k]
            set_bool(c, vr_cut, 1, buf_cut)
        status = do_step(c, t, H, 1)
        if status > 1:
            out = out[:row]
            _fill_rows(out, rows)
            err = FmuError(f"fmi{fmu.fmi_version}DoStep", status, fmu.messages, t)
            err.partial = out
            raise err
        get_real(c, vr_real, len(ESTIMATOR_OUTPUTS_REAL), buf_real)
        get_bool(c, vr_bool, len(ESTIMATOR_OUTPUTS_BOOL), buf_bool)
        get_int(c, vr_int, len(ESTIMATOR_OUTPUTS_INT), buf_int)
        rows.append((t, *buf_real, *buf_bool, *buf_int))
    _fill_rows(out, rows)
    return out


def _fill_rows(out: np.ndarray, rows: list) -> None:
    """Copy collected row tuples into a structured array of the same length."""
    if rows:
        out[:] = np.array(rows, dtype=out.dtype)


NC_OUTPUTS_REAL = ("position_x", "position_y", "position_z", "velocity_x", "velocity_y", "velocity_z",
                   "acceleration_x", "acceleration_y", "acceleration_z", "spindle_speed")
NC_OUTPUTS_BOOL = ("cutting", "program_done", "stop", "held")


def run_nc_fmu(fmu: FmuInstance, n: int, parameters: Mapping[str, Any] | None = None,
               start_time: float = 0.0, alarms: Mapping[str, Any] | None = None) -> np.ndarray:
    """Run an NcProgram FMU for ``n`` steps of one sample; row 0 is the state after initialization.

    ``alarms``: ``alarm_x``, ``alarm_y``, ``alarm_z`` inputs, ``n`` values each (value k held over step k).

    Returns
    -------
    numpy.ndarray
        Structured array of ``n + 1`` rows: ``time``, the axes' references, ``cutting``,
        ``program_done`` and ``line``.

    Raises
    ------
    FmuError
        Initialization or a step refused; rows computed before are in ``exc.partial``.
    """
    parameters = dict(parameters or {})
    h = float(parameters.get("sample_time", fmu.variables["sample_time"].start))
    fmu.initialize(parameters, start_time=start_time, stop_time=start_time + n * h)
    dtype = ([("time", float)] + [(k, float) for k in NC_OUTPUTS_REAL] + [(k, bool) for k in NC_OUTPUTS_BOOL]
             + [("line", np.int32)])
    alarm_names = list(alarms or {})
    alarm_rows = np.column_stack([np.asarray(alarms[a], dtype=bool) for a in alarm_names]).tolist() \
        if alarm_names else None
    vr_alarm = fmu.vr_array(alarm_names) if alarm_names else None
    buf_alarm = fmu.bool_array(max(len(alarm_names), 1))
    vr_real, vr_bool, vr_int = fmu.vr_array(NC_OUTPUTS_REAL), fmu.vr_array(NC_OUTPUTS_BOOL), fmu.vr_array(["line"])
    buf_real = (ctypes.c_double * len(NC_OUTPUTS_REAL))()
    buf_bool = fmu.bool_array(len(NC_OUTPUTS_BOOL))
    buf_int = (ctypes.c_int32 * 1)()
    c, do_step = fmu.c, fmu.raw_do_step
    get_real, get_bool, get_int = fmu.raw_get_real, fmu.raw_get_boolean, fmu.raw_get_integer
    rows = []

    def read(t):
        get_real(c, vr_real, len(NC_OUTPUTS_REAL), buf_real)
        get_bool(c, vr_bool, len(NC_OUTPUTS_BOOL), buf_bool)
        get_int(c, vr_int, 1, buf_int)
        rows.append((t, *buf_real, *buf_bool, buf_int[0]))

    read(start_time)
    for k in range(n):
        t = start_time + k * h
        if alarm_rows is not None:
            buf_alarm[:len(alarm_names)] = alarm_rows[k]
            fmu.raw_set_boolean(c, vr_alarm, len(alarm_names), buf_alarm)
        status = do_step(c, t, h, 1)
        if status > 1:
            err = FmuError(f"fmi{fmu.fmi_version}DoStep", status, fmu.messages, t)
            err.partial = np.array(rows, dtype=dtype)
            raise err
        read(start_time + (k + 1) * h)
    return np.array(rows, dtype=dtype)


PLANT_OUTPUTS_REAL = ("current_ref", "position", "position_true", "velocity_true", "force_collision_true",
                      "force_cutting_true", "current_actual", "position_reference")
PLANT_OUTPUTS_BOOL = ("contact", "tool_broken", "stopped", "cutting")


def run_plant_fmu(fmu: FmuInstance, n: int, parameters: Mapping[str, Any] | None = None,
                  stop: np.ndarray | None = None, start_time: float = 0.0,
                  inputs: Mapping[str, Any] | None = None) -> np.ndarray:
    """Run a BallScrewAxis FMU for ``n`` steps; row 0 is the state after initialization.

    Parameters
    ----------
    fmu : FmuInstance
        A loaded ``BallScrewAxis.fmu`` (reset and re-initialized here).
    n : int
        Number of steps.
    parameters : mapping, optional
        Start values of parameters.
    stop : array_like of bool, shape (n,), optional
        The stop input during each step.
    start_time : float
        Time of sample 0 [s].
    inputs : mapping of str to array_like, optional
        Real inputs (``position_command``, ``velocity_command``, ``acceleration_command``,
        ``force_external``): ``n + 1`` values each, the first set in initialization mode (sample 0's),
        value ``k + 1`` during step ``k``.

    Returns
    -------
    numpy.ndarray
        Structured array of ``n + 1`` rows: ``time`` and the plant's outputs.

    Raises
    ------
    FmuError
        Initialization or a step refused; rows computed before are in ``exc.partial``.
    """
    parameters = dict(parameters or {})
    h = float(parameters.get("sample_time", fmu.variables["sample_time"].start))
    names = list(inputs or {})
    values = [np.asarray(inputs[k], dtype=float) for k in names]
    for name, x in zip(names, values):
        if x.shape != (n + 1,):
            raise ValueError(f"input {name!r}: {x.shape} values, expected ({n + 1},)")
    fmu.initialize({**parameters, **{k: float(x[0]) for k, x in zip(names, values)}}, start_time=start_time,
                   stop_time=start_time + n * h)
    vr_in = fmu.vr_array(names) if names else None
    buf_in = (ctypes.c_double * max(len(names), 1))()
    rows_in = np.column_stack(values).tolist() if names else None
    dtype = [("time", float)] + [(k, float) for k in PLANT_OUTPUTS_REAL] + [(k, bool) for k in PLANT_OUTPUTS_BOOL]
    vr_real, vr_bool = fmu.vr_array(PLANT_OUTPUTS_REAL), fmu.vr_array(PLANT_OUTPUTS_BOOL)
    vr_stop = fmu.vr_array(["stop"])
    buf_real = (ctypes.c_double * len(PLANT_OUTPUTS_REAL))()
    buf_bool = fmu.bool_array(len(PLANT_OUTPUTS_BOOL))
    buf_stop = fmu.bool_array(1)
    c, do_step = fmu.c, fmu.raw_do_step
    get_real, get_bool, set_bool = fmu.raw_get_real, fmu.raw_get_boolean, fmu.raw_set_boolean
    stop_l = None if stop is None else np.asarray(stop, dtype=bool).tolist()
    rows = []

    def read(t):
        get_real(c, vr_real, len(PLANT_OUTPUTS_REAL), buf_real)
        get_bool(c, vr_bool, len(PLANT_OUTPUTS_BOOL), buf_bool)
        rows.append((t, *buf_real, *buf_bool))

    read(start_time)
    for k in range(n):
        t = start_time + k * h
        if stop_l is not None:
            buf_stop[0] = stop_l[k]
            set_bool(c, vr_stop, 1, buf_stop)
        if rows_in is not None:
            buf_in[:] = rows_in[k + 1]
            status = fmu.raw_set_real(c, vr_in, len(names), buf_in)
            if status > 1:
                err = FmuError(f"fmi{fmu.fmi_version}SetReal", status, fmu.messages, t)
                err.partial = np.array(rows, dtype=dtype)
                raise err
        status = do_step(c, t, h, 1)
        if status > 1:
            out = np.array(rows, dtype=dtype)
            err = FmuError(f"fmi{fmu.fmi_version}DoStep", status, fmu.messages, t)
            err.partial = out
            raise err
        read(start_time + (k + 1) * h)
    return np.array(rows, dtype=dtype)
