"""Servo-driven ball-screw feed axis plant (dobguard's plant core).

Plain Python, no FMI: the FMU wrapper ``fmu_wrapper.py`` (module
``ballscrew_axis_fmu`` inside the FMU) and the offline tools both call :class:`BallScrewAxis`.
"""

from .core import BallScrewAxis, ParameterError, ProfileError, load_profile, s_curve, tool_properties
from .presets import AXES, IMPACTS, preset_parameters
from .variables import DEFAULTS, IMPACT_TYPES, PARAMETERS, VARIABLES

__all__ = ["BallScrewAxis", "ParameterError", "ProfileError", "load_profile", "s_curve", "tool_properties",
           "AXES", "IMPACTS", "preset_parameters", "DEFAULTS", "IMPACT_TYPES", "PARAMETERS", "VARIABLES"]
