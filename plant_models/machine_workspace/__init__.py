"""The machine's workspace: the tool and the holder against workpiece, fixture and table (dobguard's
workspace core).

Plain Python, no FMI: the FMU wrapper ``fmu_wrapper.py`` (module ``machine_workspace_fmu`` inside
the FMU) and the machine bench call :class:`Workspace`.
"""

from .core import ParameterError, StateError, Workspace
from .variables import BODIES, BOXES, DEFAULTS, PARAMETERS, VARIABLES

__all__ = ["ParameterError", "StateError", "Workspace", "BODIES", "BOXES", "DEFAULTS", "PARAMETERS", "VARIABLES"]
