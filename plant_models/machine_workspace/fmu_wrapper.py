"""FMI 2.0 co-simulation wrapper of the machine's workspace (pythonfmu 0.7.0).

Thin: the variables come from ``machine_workspace.variables`` (via the shared ``dobguard_fmi_slave``
base) and every sample is :meth:`machine_workspace.Workspace.step`.  Inside the FMU this file is the
module ``machine_workspace_fmu``, a unique name (pythonfmu FMUs share one interpreter and
``sys.modules``); importing it needs pythonfmu.

Timing: each sample of a step takes the inputs held over it (the three axes' true positions and
velocities, the spindle speed) and computes the contact force on each axis; the outputs after a
step are its last sample's, which the drives apply over the next step.  A bad parameter is logged
at exitInitializationMode with status fmi2Error naming it, and every doStep then returns
fmi2Discard (no exception: see the base).
"""

from pythonfmu.default_experiment import DefaultExperiment

from dobguard_fmi_slave import TableSlave
from machine_workspace.core import Workspace as _Core
from machine_workspace.variables import VARIABLES

_OUTPUTS = tuple(v.name for v in VARIABLES if v.causality == "output")
_INPUTS = tuple((v.name, int if v.type == "Integer" else float) for v in VARIABLES if v.causality == "input")


class Workspace(TableSlave):
    """The tool and the holder against workpiece, fixture and table: contact force on each axis."""

    VARIABLES = VARIABLES
    OUTPUT_INITIAL = "calculated"  # the force of the inputs set at initialization
    author = "dobguard"
    description = ("The machine's workspace: the tool (cutting the workpiece where the spindle turns, else "
                   "touching, bending or buckling until it breaks) and the holder against workpiece, fixture and "
                   "table as axis-aligned boxes; contact force on each axis for the drives. Runtime: pythonfmu "
                   "0.7.0 - loads only into a host process that already runs CPython 3.11 or later; the model "
                   "uses only the Python standard library. Hosts without Python: use the native build.")
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=0.1, step_size=0.000125)

    def make_core(self, parameters):
        return _Core(**parameters)

    def core_timing(self, core):
        return core.h, core.start_time, core.n

    def _pass_inputs(self):
        core = self._core
        for name, kind in _INPUTS:
            setattr(core, name, kind(getattr(self, name)))

    def exit_initialization_mode(self):
        if self.init_core():
            self._pass_inputs()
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
        self._pass_inputs()
        step = self._core.step
        for _ in range(count):
            step()
        if count:
            self._publish()
        self._time = current_time + step_size
        return True
