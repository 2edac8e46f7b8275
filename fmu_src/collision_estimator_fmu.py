"""FMI 2.0 co-simulation wrapper of the collision estimator (pythonfmu 0.7.0).

Thin on purpose: it registers the variables of ``collision_estimator.variables``
and calls :class:`collision_estimator.CollisionEstimator`.  The module name is
unique (pythonfmu FMUs share one interpreter and ``sys.modules``).

Timing: ``doStep(t_k, h)`` reads the inputs sampled at ``t_k`` and publishes the
estimate of that sample at ``t_k + h`` -- the one-sample computation delay of a
sampled drive, and the reason the outputs have no direct feedthrough.

Error reporting within what pythonfmu 0.7.0 can return: it turns a Python
exception into fmi2Fatal, and a host that then resets, re-initializes and frees
that instance crashes at its next garbage collection (reproduced with fmpy
0.3.32).  So nothing here raises.  A bad parameter is logged at
``exitInitializationMode`` with status fmi2Error, naming the parameter, and
every ``doStep`` then returns fmi2Discard with the same message.  A NaN/Inf
input or a wrong step is logged as an error naming the variable and time and
``doStep`` returns fmi2Discard, the state and the outputs of the last good step
kept.
"""

from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real
from pythonfmu.default_experiment import DefaultExperiment
from pythonfmu.enums import Fmi2Initial, Fmi2Status

from collision_estimator.core import CollisionEstimator as _Core
from collision_estimator.core import ParameterError
from collision_estimator.variables import PARAMETERS, VARIABLES

_TYPES = {"Real": Real, "Integer": Integer, "Boolean": Boolean}
_CAUSALITY = {"parameter": Fmi2Causality.parameter, "input": Fmi2Causality.input,
              "output": Fmi2Causality.output}
_VARIABILITY = {"fixed": Fmi2Variability.fixed, "continuous": Fmi2Variability.continuous,
                "discrete": Fmi2Variability.discrete}
# Relative tolerance on the communication step and the communication points.
_STEP_RTOL = 1e-9


class CollisionEstimator(Fmi2Slave):
    """Sensorless tool-collision estimator: DOB on current reference and encoder position."""

    author = "dobguard"
    description = ("Disturbance-observer tool-collision estimator for a ball-screw feed axis "
                   "(Koike et al., Procedia CIRP 14, 2014). Runtime: pythonfmu 0.7.0 - the host "
                   "process must provide CPython 3.11 (libpython3.11); the model itself uses only "
                   "the Python standard library.")
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=0.1, step_size=0.000125)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        for var in VARIABLES:
            setattr(self, var.name, var.start)
            initial = Fmi2Initial.exact if var.causality == "output" else None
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
            self._core = _Core(**{p.name: getattr(self, p.name) for p in PARAMETERS})
        except ParameterError as exc:
            self._core = None
            self._error = f"CollisionEstimator not initialized: {exc}"
            self.log(self._error, Fmi2Status.error)
            return
        self._error = None
        self._core.reset(start_time=self._start_time)

    def do_step(self, current_time, step_size):
        core = self._core
        if core is None:
            self.log(self._error or "doStep called before initialization", Fmi2Status.error)
            return False
        h = core.params.sample_time
        if abs(step_size - h) > _STEP_RTOL * h:
            self.log(f"communication step {step_size!r} s at t={current_time:.9g} s differs from "
                     f"parameter 'sample_time' = {h!r} s: the filters are discretized at "
                     f"sample_time; set it to the communication step", Fmi2Status.error)
            return False
        t_expected = core.time_of(core.sample_index)
        if abs(current_time - t_expected) > _STEP_RTOL * max(h, abs(t_expected)):
            self.log(f"communication point t={current_time:.9g} s is not the next sample time "
                     f"{t_expected:.9g} s (sample {core.sample_index})", Fmi2Status.error)
            return False
        current_ref, position = self.current_ref, self.position
        # NaN != NaN; x - x is NaN for +-Inf: one check catches both.
        if current_ref - current_ref != 0.0:
            self.log(f"input 'current_ref' is {current_ref!r} at t={current_time:.9g} s", Fmi2Status.error)
            return False
        if position - position != 0.0:
            self.log(f"input 'position' is {position!r} at t={current_time:.9g} s", Fmi2Status.error)
            return False
        (self.force_disturbance, self.force_collision, self.velocity,
         self.collision) = core.step(current_ref, position, self.acknowledge)
        self.exceeding = core.exceeding
        self.detection_time = core.detection_time
        self.detection_count = core.detection_count
        return True

    # Full state: registered variables plus the core's filters, counters and latch.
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
            self._core = _Core(**{p.name: state[p.name] for p in PARAMETERS})
            self._core.set_state(dict(state["__core"]))
