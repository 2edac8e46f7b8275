"""The machine's wiring, declared once: its components and the connections between them.

The machine bench's master (:mod:`dobguard.machine.bench`) and its container FMU
(:mod:`dobguard.machine.container`) read it, so the two run the same system.  Every connection is
a plain copy of an output to an input at each communication point (the stop's OR is the NC's:
its ``alarm_*`` inputs and its ``stop`` output), so any co-simulation master can run it.
"""

from __future__ import annotations

AXES = ("x", "y", "z")
#: Component name on the machine -> model (FMU) name.
COMPONENTS = {"nc": "NcProgram", **{f"plant_{a}": "BallScrewAxis" for a in AXES},
              **{f"estimator_{a}": "CollisionEstimator" for a in AXES}, "workspace": "Workspace"}

#: Connections (start component, connector, end component, connector), the stop's last.
SIGNALS = tuple(
    [c for a in AXES for c in (("nc", f"position_{a}", f"plant_{a}", "position_command"),
                               ("nc", f"velocity_{a}", f"plant_{a}", "velocity_command"),
                               ("nc", f"acceleration_{a}", f"plant_{a}", "acceleration_command"),
                               ("workspace", f"force_{a}", f"plant_{a}", "force_external"),
                               (f"plant_{a}", "current_ref", f"estimator_{a}", "current_ref"),
                               (f"plant_{a}", "position", f"estimator_{a}", "position"),
                               ("nc", "cutting", f"estimator_{a}", "cutting"),
                               (f"plant_{a}", "position_true", "workspace", f"position_{a}"),
                               (f"plant_{a}", "velocity_true", "workspace", f"velocity_{a}"))]
    + [("nc", "spindle_speed", "workspace", "spindle_speed"), ("nc", "tool", "workspace", "tool")])
#: The stop: each estimator's alarm to the NC, the NC's stop (their OR) to every drive
STOP = tuple([(f"estimator_{a}", "collision", "nc", f"alarm_{a}") for a in AXES]
             + [("nc", "stop", f"plant_{a}", "stop") for a in AXES])
CONNECTIONS = SIGNALS + STOP
