"""Documentation generated from the variable tables (the README's tables come from here)."""

from __future__ import annotations


def variable_table(variables) -> str:
    """Markdown table of an FMU's variables: name, causality, type, unit, default, meaning."""
    lines = ["| name | causality | type | unit | default | meaning |",
             "|---|---|---|---|---|---|"]
    for v in variables:
        start = str(v.start).lower() if isinstance(v.start, bool) else f"{v.start:g}" \
            if isinstance(v.start, float) else str(v.start)
        lines.append(f"| `{v.name}` | {v.causality} | {v.type} | {v.unit or ''} | {start} | "
                     f"{v.description.replace('|', '/')} |")
    return "\n".join(lines)


def estimator_table() -> str:
    """The CollisionEstimator variable table."""
    from collision_estimator.variables import VARIABLES
    return variable_table(VARIABLES)


def plant_table() -> str:
    """The BallScrewAxis variable table."""
    from ballscrew_axis.variables import VARIABLES
    return variable_table(VARIABLES)


def workspace_table() -> str:
    """The Workspace variable table."""
    from machine_workspace.variables import VARIABLES
    return variable_table(VARIABLES)


def nc_table() -> str:
    """The NcProgram variable table."""
    from nc_program.variables import VARIABLES
    return variable_table(VARIABLES)
