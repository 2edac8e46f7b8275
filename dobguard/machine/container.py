"""The machine as one FMU: ``Machine.fmu`` built with ``fmpy.container_fmu``.

``fmpy simulate dist/Machine.fmu`` runs a crash scenario from the shell.  The container holds the eight
components of :mod:`dobguard.machine.wiring` and all its connections, exposes every non-String parameter
of each as ``<component>.<name>`` (start values: one shipped program's run, the NC's program by number)
and the machine bench's columns as outputs ``<component>.<variable>``.  It steps its components at the
sample time inside (fmpy's container passes every connection, then steps every component: Jacobi, as the
bench does).
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping

from .ssp import DEFAULT_SCENARIO, MachineScenario, _column_source, machine_scenarios
from .wiring import CONNECTIONS


def build_machine_container(path: str | Path, fmus: Mapping[str, str | Path] | None = None,
                            scenario: MachineScenario | str = DEFAULT_SCENARIO) -> Path:
    """Build the machine's container FMU (reproducible archive) and return its path.

    Parameters
    ----------
    path : path
        Output ``.fmu``.
    fmus : mapping, optional
        Model name -> FMI 2.0 FMU (default: the native builds, :func:`dobguard.machine.bench.machine_fmus`).
    scenario : MachineScenario or str
        Whose start values and duration it carries (default ``crash_z_minus``, a name of
        :func:`dobguard.machine.ssp.machine_scenarios`).
    """
    from ..bench.container import common_platforms, pack_container
    from ..bench.scenarios import SAMPLE_TIME
    from .bench import COLUMNS, machine_fmus
    from .wiring import COMPONENTS

    sc = machine_scenarios()[scenario] if isinstance(scenario, str) else scenario
    fmus = dict(fmus) if fmus is not None else machine_fmus("native")
    components = {comp: Path(fmus[model]) for comp, model in COMPONENTS.items()}
    outputs = [tuple(_column_source(c).split(".", 1)) for c in COLUMNS if c != "time"]
    platforms = common_platforms(*components.values())
    return pack_container(
        path, "Machine", components, sc.values(), outputs, CONNECTIONS, SAMPLE_TIME, sc.duration,
        "Three-axis machine (fmpy.container_fmu): NcProgram, three BallScrewAxis drives with a "
        "CollisionEstimator each, the Workspace, one stop; fixed step "
        f"{SAMPLE_TIME} s; start values: {sc.name} (nc.program selects a shipped program by number). "
        f"Platforms: {', '.join(platforms)}.")
