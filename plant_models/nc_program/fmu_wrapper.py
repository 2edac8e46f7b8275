"""FMI 2.0 co-simulation wrapper of the NC (pythonfmu 0.7.0).

Thin: the variables come from ``nc_program.variables`` (via the shared ``dobguard_fmi_slave``
base) and every sample is :meth:`nc_program.NcProgram.step`.  Inside the FMU this file is the
module ``nc_program_fmu``, a unique name (pythonfmu FMUs share one interpreter and
``sys.modules``); importing it needs pythonfmu.

Timing: the outputs at t0 + n h are the interpolator's point for the drives' next sample, t0 +
(n + 1) h (BallScrewAxis with reference_source = 1 takes the command held over a step as the
reference at its end); the alarm inputs held over a step give the stop at its end.  A bad parameter or a missing or malformed ``path_table`` is logged at
exitInitializationMode with status fmi2Error naming it, and every doStep then returns
fmi2Discard (no exception: see the base).
"""

from pythonfmu.default_experiment import DefaultExperiment

from dobguard_fmi_slave import TableSlave
from nc_program.core import NcProgram as _Core
from nc_program.variables import VARIABLES

_OUTPUTS = tuple(v.name for v in VARIABLES if v.causality == "output")
#: the axes' monitors' alarms, held over each step (the core's attributes of these names)
_INPUTS = tuple(v.name for v in VARIABLES if v.causality == "input")


class NcProgram(TableSlave):
    """A machine's NC playing a planned part program: x, y, z references and the cutting signal."""

    VARIABLES = VARIABLES
    OUTPUT_INITIAL = "calculated"  # sample 0's outputs (the point for sample 1) are computed at initialization
    author = "dobguard"
    description = ("A machine's NC playing a planned part program (dobguard machine --plan): position, velocity "
                   "and acceleration references of x, y and z at the drives' sample rate, one sample ahead, "
                   "the cutting signal and the program line. Runtime: pythonfmu 0.7.0 - loads only into a host "
                   "process that already runs CPython 3.11 or later; the model uses only the Python standard "
                   "library. Hosts without Python: use the native build.")
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=12.0, step_size=0.000125)  # the shipped program

    def make_core(self, parameters):
        return _Core(resource_dir=self.resources, **parameters)

    def core_timing(self, core):
        return core.h, core.start_time, core.n

    def exit_initialization_mode(self):
        if self.init_core():
            self._core.reset(start_time=self._start_time)
            self._publish()

    def _publish(self):
        core, d = self._core, self.__dict__
        for name in _OUTPUTS:
            d[name] = getattr(core, name)

    def do_step(self, current_time, step_size):
        count = self.samples_in_step(current_time, step_size)
        if count is None:
            return False
        core = self._core
        for name in _INPUTS:
            setattr(core, name, bool(getattr(self, name)))
        step = core.step
        for _ in range(count):
            step()
        if count:
            self._publish()
        self._time = current_time + step_size
        return True
