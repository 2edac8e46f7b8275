"""FMI 2.0 co-simulation wrapper of the collision estimator (pythonfmu 0.7.0).

Thin on purpose: the variables come from ``collision_estimator.variables`` (via
the shared ``dobguard_fmi_slave`` base) and every sample is
:meth:`collision_estimator.CollisionEstimator.step`.  Inside the FMU this file
is the module ``collision_estimator_fmu``, a unique name (pythonfmu FMUs share one
interpreter and ``sys.modules``); importing it needs pythonfmu.

Timing: ``doStep(t, H)`` runs every sample ``t0 + n*h`` in ``[t, t+H)``
(:meth:`collision_estimator.CollisionEstimator.host_step`: one sample when H = h,
eight for a host's 1 ms step, their inputs on the line through the last two
communication points with ``input_interpolation = 1``) and publishes the estimate
of the last of them at ``t + H`` -- the one-sample computation delay of a sampled
drive, and the reason the outputs have no direct feedthrough.

Errors, within what pythonfmu 0.7.0 can return: an impossible parameter is
logged at exitInitializationMode with status fmi2Error naming it, and every
doStep then returns fmi2Discard with the same message (no exception: see the
base).  A NaN/Inf or out-of-range input, a bad step or communication point is
logged as an error naming the variable and time, and doStep returns
fmi2Discard with the state and the outputs of the last good step kept.
"""

from pythonfmu.default_experiment import DefaultExperiment
from pythonfmu.enums import Fmi2Status

from collision_estimator.core import CollisionEstimator as _Core
from collision_estimator.variables import VARIABLES
from dobguard_fmi_slave import TableSlave

INT32_MAX = 2**31 - 1  # an FMI Integer; the count saturates there (2**31 detections: days of alarms)


class CollisionEstimator(TableSlave):
    """Sensorless tool-collision estimator: DOB on current reference and encoder position."""

    VARIABLES = VARIABLES
    OUTPUT_INITIAL = "exact"  # before the first step the outputs are their start values
    author = "dobguard"
    description = ("Disturbance-observer tool-collision estimator for a ball-screw feed axis "
                   "(Koike et al., Procedia CIRP 14, 2014). Runtime: pythonfmu 0.7.0 - loads only into a "
                   "host process that already runs CPython 3.11 or later (tested 3.11-3.13: the binary takes "
                   "its Py* symbols from the host); the model itself uses only the Python standard library. "
                   "Hosts without Python: use the native build.")
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=0.1, step_size=0.000125)

    def make_core(self, parameters):
        core = _Core(**parameters)
        # the calibration step is checked until its warning is said, and only where one is stated
        self._check_calibration = core.params.calibration_step > 0.0
        return core

    def core_timing(self, core):
        return core.params.sample_time, core.start_time, core.sample_index

    def exit_initialization_mode(self):
        if self.init_core():
            self._core.reset(start_time=self._start_time)

    def do_step(self, current_time, step_size):
        count = self.samples_in_step(current_time, step_size)
        if count is None:
            return False
        core = self._core
        if self._check_calibration:
            said = core.step_mismatch(step_size)
            if said:
                self._check_calibration = False  # said once
                self.log(f"fmi2DoStep: {said}", Fmi2Status.warning)
        out = core.host_step(current_time, step_size, count, self.current_ref, self.position, self.acknowledge,
                             self.cutting)
        if out is not None:
            self.force_disturbance, self.force_collision, self.velocity, self.collision = out
            self.exceeding = core.exceeding
            self.glr_statistic = core.statistic
            self.detection_time = core.detection_time
            self.detection_count = min(core.detection_count, INT32_MAX)
            (self.adapt_force_offset, self.adapt_damping_ratio, self.adapt_coulomb_ratio, self.adapt_mass_ratio,
             self.adapt_sigma_ratio, self.model_health) = core.adaptation
        self._time = current_time + step_size
        return True
