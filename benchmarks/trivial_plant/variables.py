"""A trivial plant for the benchmarks: the BallScrewAxis interface, outputs from a sample counter.

Built on dobguard's FMI layer, it measures what the bench's FMI calls cost in
the master's loop, so the bench's figure can be read as a ratio.
"""

from ballscrew_axis.variables import VARIABLES as _PLANT

#: The plant's whole table (a host sets the same start values), of which only the sample time is used.
VARIABLES = _PLANT
