"""FMI 2.0 co-simulation wrapper of the ball-screw axis plant (pythonfmu 0.7.0).

Thin: the variables come from ``ballscrew_axis.variables`` (via the shared
``dobguard_fmi_slave`` base) and every sample is
:meth:`ballscrew_axis.BallScrewAxis.step`.  Inside the FMU this file is
the module ``ballscrew_axis_fmu``, a unique name (pythonfmu FMUs share one interpreter
and ``sys.modules``); importing it needs pythonfmu.

Timing: after initialization the outputs hold sample 0 (the axis at rest at
``start_position``, the drive holding it).  Each sample k of a communication
step ``[t, t+H)`` takes the inputs (``stop``, and the NC's commands and the external force:
held over the step), integrates the
axis over [t_k, t_k + h] with ``current_ref[k]`` held, reads the encoder at
t_k+1 and computes ``current_ref[k+1]``: after ``doStep(t_k, h)`` the outputs
are sample k+1, after a step of 8h sample k+8.  No output depends directly on an
input.

Errors: a bad parameter or a missing/malformed ``impact_table`` file is logged
at exitInitializationMode with status fmi2Error naming it, and every doStep then
returns fmi2Discard (no exception: see the base); a bad step or
communication point is logged and refused with fmi2Discard.
"""

from pythonfmu.default_experiment import DefaultExperiment

from ballscrew_axis.core import BallScrewAxis as _Core
from ballscrew_axis.variables import VARIABLES
from dobguard_fmi_slave import TableSlave

_OUTPUTS = tuple(v.name for v in VARIABLES if v.causality == "output")
#: the NC's commands and the external force, held over each step (the core's attributes of these names)
_REAL_INPUTS = tuple(v.name for v in VARIABLES if v.causality == "input" and v.type == "Real")


class BallScrewAxis(TableSlave):
    """Servo-driven ball-screw feed axis with encoder, noise, cutting load and impacts."""

    VARIABLES = VARIABLES
    OUTPUT_INITIAL = "calculated"  # sample 0 is computed at initialization (holding current)
    author = "dobguard"
    description = ("Servo-driven ball-screw feed axis (cascade P/PI drive, current lag, Karnopp friction, "
                   "20-bit encoder, seeded noise, impact and cutting-force profiles) after Koike et al., "
                   "Procedia CIRP 14, 2014. Runtime: pythonfmu 0.7.0 - loads only into a host "
                   "process that already runs CPython 3.11 or later (tested 3.11-3.13: the binary takes its Py* "
                   "symbols from the host); the model uses only the Python standard library. Hosts without "
                   "Python: use the native build.")
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=0.7, step_size=0.000125)

    def make_core(self, parameters):
        return _Core(profile_dir=self.resources, **parameters)

    def core_timing(self, core):
        return core.h, core.start_time, core.n

    def exit_initialization_mode(self):
        if self.init_core():
            self._pass_inputs()
            self._core.reset(start_time=self._start_time)
            self._publish()

    def _publish(self):
        core, d = self._core, self.__dict__
        for name in _OUTPUTS:
            d[name] = getattr(core, name)

    def _pass_inputs(self):
        core = self._core
        for name in _REAL_INPUTS:
            setattr(core, name, float(getattr(self, name)))

    def do_step(self, current_time, step_size):
        count = self.samples_in_step(current_time, step_size)
        if count is None:
            return False
        self._pass_inputs()
        step, stop = self._core.step, self.stop
        for _ in range(count):
            step(stop)
        if count:
            self._publish()
        self._time = current_time + step_size
        return True
