"""The bench's wiring, declared once: its components, the connections between them and the
variables each side exchanges and records.

The master (:mod:`dobguard.bench.master`), the SSP (:mod:`dobguard.bench.ssp`) and the container
FMU (:mod:`dobguard.bench.container`) all read it, so the three run the same system.

Per step at t_k the master sets the estimator's inputs from the plant's outputs of t_k, then steps
both FMUs (see :mod:`dobguard.bench.master` for the timing).
"""

from __future__ import annotations

#: Component name on the bench -> model (FMU) name.
COMPONENTS = {"plant": "BallScrewAxis", "estimator": "CollisionEstimator"}

#: Connections of the bench (start component, connector, end component, connector).  The last one
#: is the stop reaction: the master makes it only in scenarios with ``stop_reaction``.
CONNECTIONS = (("plant", "current_ref", "estimator", "current_ref"),
               ("plant", "position", "estimator", "position"),
               ("plant", "cutting", "estimator", "cutting"),
               ("estimator", "collision", "plant", "stop"))

#: Plant outputs the master reads every step (and records), Real then Boolean.  The Real
#: connections to the estimator come first, in the order of :data:`CONNECTIONS`: the master passes
#: the first entries of its read buffer straight on.
PLANT_REAL = ("current_ref", "position", "position_true", "velocity_true", "force_collision_true",
              "force_cutting_true", "position_reference")
PLANT_BOOL = ("contact", "tool_broken", "stopped", "cutting")
#: Estimator outputs the master reads (and records).  ``collision`` is read as
#: ``detection_time >= 0``: the FMU outputs -1 while no alarm is latched.
EST_REAL = ("force_disturbance", "force_collision", "velocity", "glr_statistic", "detection_time")
EST_BOOL = ("collision",)

#: The scenario the SSP binds and the container carries by default.
DEFAULT_SCENARIO = "drill_7mm_x"


def connections(start: str, end: str) -> tuple[tuple[str, str], ...]:
    """(start connector, end connector) of every connection from component ``start`` to ``end``."""
    return tuple((ac, bc) for a, ac, b, bc in CONNECTIONS if a == start and b == end)


#: Plant Real outputs feeding the estimator, in connection order (a prefix of PLANT_REAL).
PLANT_TO_ESTIMATOR_REAL = tuple(c for c in connections("plant", "estimator") if c[0] in PLANT_REAL)
#: Plant Boolean outputs feeding the estimator (the NC's cutting signal).
PLANT_TO_ESTIMATOR_BOOL = tuple(c for c in connections("plant", "estimator") if c[0] in PLANT_BOOL)
#: Estimator outputs feeding the plant (the stop reaction).
ESTIMATOR_TO_PLANT = connections("estimator", "plant")

if PLANT_REAL[:len(PLANT_TO_ESTIMATOR_REAL)] != tuple(a for a, _ in PLANT_TO_ESTIMATOR_REAL):
    raise AssertionError("the plant's Real connections must lead PLANT_REAL, in connection order")
