"""The machine's set-up for part programs (offset tables, where the program starts) and the shipped
examples, planned into the NC's path tables."""

from __future__ import annotations

from pathlib import Path

from nc_program.core import PROGRAMS_DIR, PathTable

from .gcode import read_program
from .planner import MachineLimits, plan
from .setup import Setup, Tool  # noqa: F401 - the set-up is the programs' (re-exported here)

#: The shipped part programs (G-code)
EXAMPLES_DIR = Path(__file__).resolve().parent.parent / "data" / "machine"


#: The mark of a crash scenario's crash line in its program (a comment)
CRASH_MARK = "(the crash)"


def crash_line(path: str | Path) -> int | None:
    """The line of a program marked with :data:`CRASH_MARK`, or None."""
    for number, line in enumerate(Path(path).read_text().splitlines(), start=1):
        if CRASH_MARK in line:
            return number
    return None


def first_tool(source, setup: Setup = Setup()) -> int:
    """The tool that cuts first in a program (its first feed move with the spindle on), or the one in the
    spindle when it starts if none cuts."""
    for block in read_program(source, setup=setup).blocks:
        if block.cutting:
            return block.tool
    return setup.spindle_tool


def offset_setup(source, error: float, tool: int = 0, setup: Setup = Setup()) -> Setup:
    """``setup`` with the length offset of ``tool`` (0: :func:`first_tool` of the program) entered ``error``
    [m] off (negative: too short); ``setup`` itself where ``error`` is 0.

    Raises
    ------
    ValueError
        As :meth:`dobguard.machine.setup.Setup.with_offset_error`.
    """
    if not error:
        return setup
    return setup.with_offset_error(error, tool or first_tool(source, setup))


def crash_scenarios() -> dict[str, Path]:
    """The shipped crash scenarios: name -> program (``crash_x_plus``, ... ``crash_diagonal``)."""
    return {p.stem: p for p in sorted(EXAMPLES_DIR.glob("crash_*.nc"))}


def plan_program(source, setup: Setup = Setup(), limits: MachineLimits = MachineLimits(),
                 name: str | None = None, rapid_lines=()) -> PathTable:
    """A part program (text or a ``.nc`` path) read with ``setup`` (and the ``G1`` of ``rapid_lines`` run as
    ``G0``: :func:`dobguard.machine.gcode.read_program`) and planned with ``limits``."""
    program = read_program(source, name=name, rapid_lines=rapid_lines, setup=setup)
    return plan(program, limits)


def example_tables() -> dict[str, PathTable]:
    """The shipped programs planned with the default set-up: file name in the NC's programs -> table."""
    return {f"{path.stem}.path": plan_program(path) for path in sorted(EXAMPLES_DIR.glob("*.nc"))}


def write_example_tables(folder: str | Path = PROGRAMS_DIR) -> list[Path]:
    """Write :func:`example_tables` into ``folder`` (the NC package's ``programs/``, which the FMUs carry)."""
    out = []
    for name, table in example_tables().items():
        path = Path(folder) / name
        table.write(path)
        out.append(path)
    return out
