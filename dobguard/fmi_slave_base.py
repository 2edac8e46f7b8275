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

from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real, String
from pythonfmu.enums import Fmi2Initial, Fmi2Status

_TYPES = {"Real": Real, "Integer": Integer, "Boolean": Boolean, "String": String}
_CAUSALITY = {"parameter": Fmi2Causality.parameter, "input": Fmi2Causality.input,
              "output": Fmi2Causality.output}
_VARIABILITY = {"fixed": Fmi2Variability.fixed, "continuous": Fmi2Variability.continuous,
                "discrete": Fmi2Variability.discrete}
_INITIAL = {"exact": Fmi2Initial.exact, "calculated": Fmi2Initial.calculated}
#: Relative tolerance on the communication step and the communication points.
STEP_RTOL = 1e-9


class TableSlave(Fmi2Slave):
    """A pythonfmu slave whose variables come from a component's variable table.

    Subclasses set :attr:`VARIABLES` (the table), :attr:`OUTPUT_INITIAL`
    (``"exact"`` or ``"calculated"``) and implement :meth:`make_core` and
    :meth:`core_timing`.
    """

    VARIABLES = ()
    OUTPUT_INITIAL = "exact"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._names = {"Real": {}, "Integer": {}, "Boolean": {}, "String": {}}
        for var in self.VARIABLES:
            setattr(self, var.name, var.start)
            initial = _INITIAL[self.OUTPUT_INITIAL] if var.causality == "output" else None
            sv = _TYPES[var.type](var.name, causality=_CAUSALITY[var.causality],
                                  variability=_VARIABILITY[var.variability], initial=initial,
                                  description=var.description)
            self.register_variable(sv)
            self._names[var.type][sv.value_reference] = var.name
        self._parameters = tuple(v.name for v in self.VARIABLES if v.causality == "parameter")
        self._core = None
        self._error = None
        self._start_time = 0.0

    # ------------------------------------------------------------ core
    def make_core(self, parameters):
        """Build the component's core from parameter values (raise ValueError if impossible)."""
        raise NotImplementedError

    def core_timing(self, core):
        """(sample time [s], time of the next sample [s]) of the core."""
        raise NotImplementedError

    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self._start_time = float(start_time)

    def init_core(self):
        """Build the core at exitInitializationMode; log (never raise) a refusal.

        Returns True on success.  pythonfmu 0.7.0 turns an exception into
        fmi2Fatal, after which a host's reset-init-free sequence crashes it, so
        an impossible parameter is logged with status fmi2Error and every
        doStep is refused with the same message.
        """
        try:
            self._core = self.make_core({name: getattr(self, name) for name in self._parameters})
        except ValueError as exc:
            self._core = None
            self._error = f"{self.modelName} not initialized: {exc}"
            self.log(self._error, Fmi2Status.error)
            return False
        self._error = None
        return True

    def check_step(self, current_time, step_size):
        """Log and return False unless initialized and the step is one sample from the next sample time."""
        if self._core is None:
            self.log(self._error or "doStep called before initialization", Fmi2Status.error)
            return False
        sample_time, expected_time = self.core_timing(self._core)
        if abs(step_size - sample_time) > STEP_RTOL * sample_time:
            self.log(f"communication step {step_size!r} s at t={current_time:.9g} s differs from parameter "
                     f"'sample_time' = {sample_time!r} s (set sample_time to the communication step)",
                     Fmi2Status.error)
            return False
        if abs(current_time - expected_time) > STEP_RTOL * max(sample_time, abs(expected_time)):
            self.log(f"communication point t={current_time:.9g} s is not the next sample time "
                     f"{expected_time:.9g} s", Fmi2Status.error)
            return False
        return True

    # ------------------------------------------------------------ fast accessors
    def _get(self, kind, vrs):
        d, names = self.__dict__, self._names[kind]
        try:
            return [d[names[vr]] for vr in vrs]
        except KeyError:
            bad = [vr for vr in vrs if vr not in names]
            raise TypeError(f"valueReference(s) {bad} are not {kind} variables") from None

    def _set(self, kind, vrs, values):
        d, names = self.__dict__, self._names[kind]
        try:
            for vr, value in zip(vrs, values):
                d[names[vr]] = value
        except KeyError:
            bad = [vr for vr in vrs if vr not in names]
            raise TypeError(f"valueReference(s) {bad} are not {kind} variables") from None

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
        state["__core"] = None if self._core is None else self._core.get_state()
        return state

    def _set_fmu_state(self, state):
        for var in self.VARIABLES:
            setattr(self, var.name, state[var.name])
        self._start_time = state["__start_time"]
        self._error = state["__error"]
        if state["__core"] is None:
            self._core = None
        else:
            self._core = self.make_core({name: state[name] for name in self._parameters})
            self._core.set_state(dict(state["__core"]))
