"""A machine's NC playing a planned part program (dobguard's NC core).

Plain Python, no FMI and no G-code (``dobguard.machine`` reads and plans programs): the FMU
wrapper ``fmu_wrapper.py`` (module ``nc_program_fmu`` inside the FMU) and the offline tools
call :class:`NcProgram`.
"""

from .core import KINDS, NcProgram, ParameterError, PathTable, StateError, TableBlock, TableError
from .variables import DEFAULTS, PARAMETERS, VARIABLES

__all__ = ["KINDS", "NcProgram", "ParameterError", "PathTable", "StateError", "TableBlock", "TableError",
           "DEFAULTS", "PARAMETERS", "VARIABLES"]
