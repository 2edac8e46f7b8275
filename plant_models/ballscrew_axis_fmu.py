"""FMI 2.0 co-simulation wrapper of the ball-screw axis plant (pythonfmu 0.7.0).

Thin: registers the variables of ``ballscrew_axis.variables`` and calls
:class:`ballscrew_axis.BallScrewAxis`.  The module name is unique (pythonfmu FMUs
share one interpreter and ``sys.modules``).

Timing: after initialization the outputs hold sample 0 (the axis at rest at
``start_position``, the drive holding it).  ``doStep(t_k, h)`` takes the ``stop``
input of t_k, integrates the axis over [t_k, t_k + h] with ``current_ref[k]``
held, reads the encoder at t_k+1 and computes ``current_ref[k+1]``: the outputs
after the step are sample k+1.  No output depends directly on ``stop``.

Errors (pythonfmu 0.7.0 turns an exception into fmi2Fatal, after which a host's
reset-init-free sequence crashes it, so nothing here raises): a bad parameter or
a missing/malformed ``impact_table`` file is logged at exitInitializationMode
with status fmi2Error naming it, and every doStep then returns fmi2Discard; a
wrong step or communication point is logged and refused with fmi2Discard.
"""

import os

from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real, String
from pythonfmu.default_experiment import DefaultExperiment
from pythonfmu.enums import Fmi2Initial, Fmi2Status

from ballscrew_axis.core import BallScrewAxis as _Core
from ballscrew_axis.core import ParameterError, ProfileError
from ballscrew_axis.variables import PARAMETERS, VARIABLES

_TYPES = {"Real": Real, "Integer": Integer, "Boolean": Boolean, "String": String}
_CAUSALITY = {"parameter": Fmi2Causality.parameter, "input": Fmi2Causality.input,
              "output": Fmi2Causality.output}
_VARIABILITY = {"fixed": Fmi2Variability.fixed, "continuous": Fmi2Variability.continuous,
                "discrete": Fmi2Variability.discrete}
_OUTPUTS = tuple(v.name for v in VARIABLES if v.causality == "output")
_STEP_RTOL = 1e-9


class BallScrewAxis(Fmi2Slave):
    """Servo-driven ball-screw feed axis with encoder, noise, cutting load and impacts."""

    author = "dobguard"
    description = ("Servo-driven ball-screw feed axis (cascade P/PI drive, current lag, Karnopp friction, "
                   "20-bit encoder, seeded noise, impact and cutting-force profiles) after Koike et al., "
                   "Procedia CIRP 14, 2014. Runtime: pythonfmu 0.7.0 - the host process must provide "
                   "CPython 3.11 (libpython3.11); the model uses only the Python standard library.")
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=0.7, step_size=0.000125)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        for var in VARIABLES:
            setattr(self, var.name, var.start)
            initial = Fmi2Initial.calculated if var.causality == "output" else None
            self.register_variable(_TYPES[var.type](
                var.name, causality=_CAUSALITY[var.causality],
                variability=_VARIABILITY[var.variability], initial=initial,
                description=var.description))
        self._core = None
        self._error = None
        self._start_time = 0.0

    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self._start_time = float(start_time)

    def exit_initialization_mode(self):
        try:
            self._core = _Core(profile_dir=self.resources,
                               **{p.name: getattr(self, p.name) for p in PARAMETERS})
        except (ParameterError, ProfileError) as exc:
            self._core = None
            self._error = f"BallScrewAxis not initialized: {exc}"
            self.log(self._error, Fmi2Status.error)
            return
        self._error = None
        self._core.reset(start_time=self._start_time)
        self._publish()

    def _publish(self):
        core = self._core
        for name in _OUTPUTS:
            setattr(self, name, getattr(core, name))

    def do_step(self, current_time, step_size):
        core = self._core
        if core is None:
            self.log(self._error or "doStep called before initialization", Fmi2Status.error)
            return False
        h = core.h
        if abs(step_size - h) > _STEP_RTOL * h:
            self.log(f"communication step {step_size!r} s at t={current_time:.9g} s differs from "
                     f"parameter 'sample_time' = {h!r} s (the drive runs at sample_time)", Fmi2Status.error)
            return False
        if abs(current_time - core.time) > _STEP_RTOL * max(h, abs(core.time)):
            self.log(f"communication point t={current_time:.9g} s is not the next sample time "
                     f"{core.time:.9g} s", Fmi2Status.error)
            return False
        core.step(self.stop)
        self._publish()
        return True

    def _get_fmu_state(self):
        state = {var.name: getattr(self, var.name) for var in VARIABLES}
        state["__start_time"] = self._start_time
        state["__error"] = self._error
        state["__core"] = None if self._core is None else self._core.get_state()
        return state

    def _set_fmu_state(self, state):
        for var in VARIABLES:
            setattr(self, var.name, state[var.name])
        self._start_time = state["__start_time"]
        self._error = state["__error"]
        if state["__core"] is None:
            self._core = None
        else:
            self._core = _Core(profile_dir=self.resources, **{p.name: state[p.name] for p in PARAMETERS})
            self._core.set_state(state["__core"])
