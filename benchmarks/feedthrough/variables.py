"""A trivial component for the benchmarks: the estimator's interface, outputs copied from inputs.

Built as a native FMU on dobguard's FMI layer, it measures what the FMI calls
themselves cost in a host loop, so the estimator's figure can be read as a ratio.
"""

from collision_estimator.variables import VARIABLES as _ESTIMATOR

#: The estimator's whole table (a host sets the same start values), of which only the sample time is used.
VARIABLES = _ESTIMATOR
