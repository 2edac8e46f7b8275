"""Shared base of dobguard's pythonfmu wrappers; bundled into each FMU as ``dobguard_fmi_slave``.

Standard library and pythonfmu only: it runs inside the FMUs.  It registers the
variables of a component's table, replaces pythonfmu's per-variable getter and
setter lambdas by direct attribute lookups (pythonfmu 0.7.0 spends ~0.25 us a
variable on ``isinstance`` and a lambda), checks communication steps, and
saves the full state (registered variables plus the core's own state).

Like the ``pythonfmu`` package that every pythonfmu FMU bundles under that
name, this module is shared by all dobguard FMUs loaded in one host; FMUs of
one dobguard version carry the same file.
"""

import math

from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real, String
from pythonfmu.enums import Fmi2Initial, Fmi2Status

_TYPES = {"Real": Real, "Integer": Integer, "Boolean": Boolean, "String": String}
_CAUSALITY = {"parameter": Fmi2Causality.parameter, "input": Fmi2Causality.input,
              "output": Fmi2Causality.output}
_VARIABILITY = {"fixed": Fmi2Variability.fixed, "continuous": Fmi2Variability.continuous,
                "discrete": Fmi2Variability.discrete}
_INITIAL = {"exact": Fmi2Initial.exact, "calculated": Fmi2Initial.calculated}
#: Relative tolerance on the communication points (hosts compute them as t0 + k*H or by summing).
STEP_RTOL = 1e-9
#: A sample of the grid at or after ``t + H - REMAINDER*h`` belongs to the next step, so a
#: host's remainder step shorter than ``REMAINDER*h`` (summed time, ~1e-14 s) runs no sample.
REMAINDER = 1e-6
#: Most samples one communication step may run (a typo'd step of hours would hang the host).
MAX_SAMPLES_PER_STEP = 1_000_000
#: A step within ``STEP_MULTIPLE_TOL*h`` of a whole multiple of the sample time is one (else: a warning).
STEP_MULTIPLE_TOL = 1e-6


_ZERO = {"Real": 0.0, "Integer": 0, "Boolean": False, "String": ""}


def _bound(var, which, default):
    value = getattr(var, which, None)
    return default if value is None else value


class TableSlave(Fmi2Slave):
    """A pythonfmu slave whose variables come from a component's variable table.

    Subclasses set :attr:`VARIABLES` (the table), :attr:`OUTPUT_INITIAL`
    (``"exact"`` or ``"calculated"``) and implement :meth:`make_core` and
    :meth:`core_timing`.

    Sampled-data stepping (the native builds do the same arithmetic): a
    communication step ``[t, t+H)`` runs every sample ``t0 + n*h`` of the core's
    grid that falls in it, with the inputs held; ``t`` must be the FMU's own time
    (the end of the previous step).  pythonfmu 0.7.0 cannot return fmi2Error:
    every refusal is logged with status error and returns fmi2Discard, with the
    state and outputs of the last good step kept.
    """

    VARIABLES = ()
    OUTPUT_INITIAL = "exact"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._names = {"Real": {}, "Integer": {}, "Boolean": {}, "String": {}}
        self._settable_after_init = {"Real": set(), "Integer": set(), "Boolean": set(), "String": set()}
        self._outputs = set()
        for var in self.VARIABLES:
            setattr(self, var.name, var.start)
            initial = _INITIAL[self.OUTPUT_INITIAL] if var.causality == "output" else None
            sv = _TYPES[var.type](var.name, causality=_CAUSALITY[var.causality],
                                  variability=_VARIABILITY[var.variability], initial=initial,
                                  description=var.description)
            self.register_variable(sv)
            self._names[var.type][sv.value_reference] = var.name
            if var.causality == "input":
                self._settable_after_init[var.type].add(sv.value_reference)
            elif var.causality == "output":
                self._outputs.add(sv.value_reference)
        self._parameters = tuple(v.name for v in self.VARIABLES if v.causality == "parameter")
        self._checked_inputs = tuple((v.name, v.type, _bound(v, "min", -math.inf), _bound(v, "max", math.inf),
                                      v.unit or "") for v in self.VARIABLES
                                     if v.causality == "input" and v.type in ("Real", "Integer"))
        self._core = None
        self._error = None
        self._start_time = 0.0
        self._time = 0.0          # the FMU's time: the end of the last communication step
        self._terminated = False
        self._warned_step = False  # a step that is not a multiple of h is said once per instance
        self._initializing = False  # entered Initialization Mode (its gets compute the initial values)
        self._initial_stale = False  # Initialization Mode: a set since the initial values were computed
        self._not_initialized = "not initialized"

    # ------------------------------------------------------------ core
    def make_core(self, parameters):
        """Build the component's core from parameter values (raise ValueError if impossible)."""
        raise NotImplementedError

    def core_timing(self, core):
        """(sample time h [s], time of sample 0 [s], index of the next sample to run) of the core."""
        raise NotImplementedError

    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self._start_time = float(start_time)

    def terminate(self):
        self._terminated = True

    def enter_initialization_mode(self):
        self._initializing = self._initial_stale = True

    def _initial_values(self):
        """Initialization Mode: the outputs the parameters and inputs set so far give (``calculated``),
        as exitInitializationMode will, for a master that passes them on before it leaves the mode
        (OMSimulator does); the native layer's rule.  The core is dropped again: still in the mode."""
        self._initial_stale = False
        self._not_initialized = "has no initial values"
        try:
            self.exit_initialization_mode()
        finally:
            self._not_initialized = "not initialized"
            self._core, self._error = None, None

    def init_core(self):
        """Build the core at exitInitializationMode; log (never raise) a refusal.

        Returns True on success.  pythonfmu 0.7.0 turns an exception into
        fmi2Fatal, after which a host's reset-init-free sequence crashes it, so
        an impossible parameter (or any other failure) is logged with status
        fmi2Error and every doStep is refused with the same message.
        """
        why = self.input_error("at initialization")
        if why:
            self._core = None
            self._error = f"{self.modelName} {self._not_initialized}: {why}"
            self.log(self._error, Fmi2Status.error)
            return False
        try:
            self._core = self.make_core({name: getattr(self, name) for name in self._parameters})
        except Exception as exc:  # noqa: BLE001 - an exception here would be fmi2Fatal
            self._core = None
            self._error = f"{self.modelName} {self._not_initialized}: {exc}"
            self.log(self._error, Fmi2Status.error)
            return False
        self._error = None
        self._time = self._start_time
        return True

    def samples_in_step(self, current_time, step_size):
        """Number of core samples in ``[current_time, current_time + step_size)``, or None if refused.

        Refused (logged as an error): no initialized core, terminated, a
        non-finite or negative time or step, a communication point that is
        not the FMU's time, a step of more than :data:`MAX_SAMPLES_PER_STEP`
        samples, or a Real input that is not finite or beyond its range.
        """
        if self._core is None:
            self.log(self._error or "doStep called before initialization", Fmi2Status.error)
            return None
        if self._terminated:
            self.log("doStep called after terminate", Fmi2Status.error)
            return None
        h, *grid = self.core_timing(self._core)
        # Written as "not (ok)" so that NaN arguments are refused too.
        if not (math.isfinite(current_time) and math.isfinite(step_size) and step_size >= 0.0):
            self.log(f"doStep(t={current_time!r}, H={step_size!r}): time and step must be finite, "
                     f"step >= 0", Fmi2Status.error)
            return None
        if not abs(current_time - self._time) <= STEP_RTOL * max(h, abs(self._time)):
            self.log(f"communication point t={current_time:.17g} s is not the FMU's time "
                     f"{self._time:.17g} s (the end of the previous step)", Fmi2Status.error)
            return None
        if step_size > MAX_SAMPLES_PER_STEP * h:
            self.log(f"communication step {step_size!r} s would run more than {MAX_SAMPLES_PER_STEP} "
                     f"samples of sample_time {h!r} s", Fmi2Status.error)
            return None
        why = self.input_error(f"at t={current_time:.9g} s")
        if why:
            self.log(why, Fmi2Status.error)
            return None
        # Sample n of the grid is at t0 + n*h (the cores' own time_of arithmetic).
        t0, n = grid
        end = current_time + step_size - REMAINDER * h
        count = 0
        while t0 + (n + count) * h < end:
            count += 1
        multiple = math.floor(step_size / h + 0.5)
        if not self._warned_step and step_size > 0.0 and abs(step_size - multiple * h) > STEP_MULTIPLE_TOL * h:
            self._warned_step = True  # the native builds return fmi2Warning; pythonfmu 0.7.0 cannot
            self.log(f"fmi2DoStep: communication step {step_size!r} s is not a whole multiple of sample_time "
                     f"{h!r} s: the samples inside a step do not line up with the communication points (the "
                     f"outputs at t+H are the last sample's before it); step at a multiple of sample_time "
                     f"(said once per instance)", Fmi2Status.warning)
        return count

    def input_error(self, when: str) -> str | None:
        """The first Real or Integer input that is not finite or beyond its declared range, as a
        message (the native layer's words), or None."""
        d = self.__dict__
        for name, kind, lo, hi, unit in self._checked_inputs:
            value = d[name]
            if not lo <= value <= hi:  # also refuses NaN
                if value - value != 0.0:
                    return f"input '{name}' is {value!r} {when}"
                text = (lambda x: repr(float(x))) if kind == "Real" else (lambda x: f"{x:.0f}")
                sp = " " if unit else ""
                return (f"input '{name}' is {text(value)}{sp}{unit}, beyond its range [{text(lo)}, {text(hi)}]"
                        f"{sp}{unit}, {when}")
        return None

    # ------------------------------------------------------------ fast accessors
    def _get(self, kind, vrs):
        if self._initial_stale and self._initializing and self._core is None and self._error is None and vrs:
            self._initial_values()
        d, names = self.__dict__, self._names[kind]
        try:
            return [d[names[vr]] for vr in vrs]
        except KeyError:
            # An exception would be fmi2Fatal (and a later free crashes the host): log instead.
            bad = [vr for vr in vrs if vr not in names]
            self.log(f"get{kind}: value reference(s) {bad} are not {kind} variables", Fmi2Status.error)
            return [_ZERO[kind]] * len(vrs)

    def _set(self, kind, vrs, values):
        d, names = self.__dict__, self._names[kind]
        # Refusals are logged, never raised (an exception is fmi2Fatal in pythonfmu 0.7.0);
        # nothing of the call is applied.
        initialized = self._core is not None or self._error is not None
        allowed = self._settable_after_init[kind] if initialized else None
        for vr in vrs:
            if vr not in names:
                self.log(f"set{kind}: value reference {vr} is not a {kind} variable", Fmi2Status.error)
                return
            if vr in self._outputs or (allowed is not None and vr not in allowed):
                what = "an output" if vr in self._outputs else "a fixed parameter, set after initialization"
                self.log(f"set{kind}: '{names[vr]}' is {what}; value ignored", Fmi2Status.error)
                return
        for vr, value in zip(vrs, values):
            d[names[vr]] = value
        if self._initializing and not initialized:
            self._initial_stale = True

    def get_real(self, vrs):
        return self._get("Real", vrs)

    def set_real(self, vrs, values):
        self._set("Real", vrs, values)

    def get_integer(self, vrs):
        return self._get("Integer", vrs)

    def set_integer(self, vrs, values):
        self._set("Integer", vrs, values)

    def get_boolean(self, vrs):
        return self._get("Boolean", vrs)

    def set_boolean(self, vrs, values):
        self._set("Boolean", vrs, values)

    def get_string(self, vrs):
        return self._get("String", vrs)

    def set_string(self, vrs, values):
        self._set("String", vrs, values)

    # ------------------------------------------------------------ full state
    def _get_fmu_state(self):
        state = {var.name: getattr(self, var.name) for var in self.VARIABLES}
        state["__start_time"] = self._start_time
        state["__error"] = self._error
        state["__time"] = self._time
        state["__terminated"] = self._terminated
        state["__core"] = None if self._core is None else self._core.get_state()
        return state

    def _set_fmu_state(self, state):
        # the core first: a state it refuses (StateError, naming the field) leaves the instance as it was
        core = None
        if state["__core"] is not None:
            core = self.make_core({name: state[name] for name in self._parameters})
            core.set_state(dict(state["__core"]))
        for var in self.VARIABLES:
            setattr(self, var.name, state[var.name])
        self._start_time = state["__start_time"]
        self._error = state["__error"]
        self._time = state["__time"]
        self._terminated = state["__terminated"]
        self._core = core
