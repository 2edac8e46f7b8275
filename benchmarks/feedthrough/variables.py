"""A trivial component for the benchmarks: the estimator's interface, outputs copied from inputs.

Built as a native FMU on dobguard's FMI layer, it measures what the FMI calls
themselves cost in a host loop, so the estimator's figure can be read as a ratio.
"""

from collision_estimator.variables import VARIABLES as _ESTIMATOR

#: The estimator's table with its parameters reduced to the sample time.
VARIABLES = tuple(v for v in _ESTIMATOR if v.causality != "parameter" or v.name == "sample_time")
