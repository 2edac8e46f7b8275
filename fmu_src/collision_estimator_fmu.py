"""FMI 2.0 co-simulation wrapper of the collision estimator (pythonfmu 0.7.0).

Thin on purpose: the variables come from ``collision_estimator.variables`` (via
the shared ``dobguard_fmi_slave`` base) and every sample is
:meth:`collision_estimator.CollisionEstimator.step`.  The module name is unique
(pythonfmu FMUs share one interpreter and ``sys.modules``).

Timing: ``doStep(t_k, h)`` reads the inputs sampled at ``t_k`` and publishes the
estimate of that sample at ``t_k + h`` -- the one-sample computation delay of a
sampled drive, and the reason the outputs have no direct feedthrough.

Errors, within what pythonfmu 0.7.0 can return: an impossible parameter is
logged at exitInitializationMode with status fmi2Error naming it, and every
doStep then returns fmi2Discard with the same message (no exception: see the
base).  A NaN/Inf input, a wrong step or communication point is logged as an
error naming the variable and time, and doStep returns fmi2Discard with the
state and the outputs of the last good step kept.
"""

from pythonfmu.default_experiment import DefaultExperiment
from pythonfmu.enums import Fmi2Status

from collision_estimator.core import CollisionEstimator as _Core
from collision_estimator.variables import VARIABLES
from dobguard_fmi_slave import TableSlave


class CollisionEstimator(TableSlave):
    """Sensorless tool-collision estimator: DOB on current reference and encoder position."""

    VARIABLES = VARIABLES
    OUTPUT_INITIAL = "exact"  # before the first step the outputs are their start values
    author = "dobguard"
    description = ("Disturbance-observer tool-collision estimator for a ball-screw feed axis "
                   "(Koike et al., Procedia CIRP 14, 2014). Runtime: pythonfmu 0.7.0 - the host "
                   "process must provide CPython 3.11 (libpython3.11); the model itself uses only "
                   "the Python standard library.")
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=0.1, step_size=0.000125)

    def make_core(self, parameters):
        return _Core(**parameters)

    def core_timing(self, core):
        return core.params.sample_time, core.time_of(core.sample_index)

    def exit_initialization_mode(self):
        if self.init_core():
            self._core.reset(start_time=self._start_time)

    def do_step(self, current_time, step_size):
        if not self.check_step(current_time, step_size):
            return False
        core = self._core
        current_ref, position = self.current_ref, self.position
        # NaN != NaN; x - x is NaN for +-Inf: one comparison catches both.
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
