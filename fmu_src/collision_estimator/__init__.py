"""Disturbance-observer tool-collision estimator (dobguard's estimator core).

Plain Python, no FMI: the FMU wrapper ``fmu_wrapper.py`` (module
``collision_estimator_fmu`` inside the FMU) and the offline tools both call
:class:`CollisionEstimator`.
"""

from .core import (CollisionEstimator, Coefficients, EstimatorParameters, EstimatorResult, StateError,
                   InputError, ParameterError)
from .variables import DEFAULTS, PARAMETERS, PRESETS, VARIABLES, Variable

__all__ = ["CollisionEstimator", "Coefficients", "EstimatorParameters", "EstimatorResult",
           "InputError", "ParameterError", "StateError", "DEFAULTS", "PARAMETERS", "PRESETS",
           "VARIABLES", "Variable"]
