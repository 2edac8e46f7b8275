"""The machine's set-up for part programs (offset tables, where the program starts) and the shipped
examples, planned into the NC's path tables."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

from nc_program.core import PROGRAMS_DIR, PathTable

from .gcode import read_program
from .planner import MachineLimits, plan

#: The shipped part programs (G-code)
EXAMPLES_DIR = Path(__file__).resolve().parent.parent / "data" / "machine"


@dataclass(frozen=True)
class Setup:
    """What the NC knows of the machine's set-up when a program runs.

    Attributes
    ----------
    tool_offsets : dict of int to float
        Tool length offset table, ``H`` number -> length [m] (what the operator entered).
    work_offset : tuple of float
        ``G54``: machine position of the work coordinate system's origin [m].
    start : tuple of float
        Machine position of x, y, z when the program starts [m] (the spindle above the table).
    """

    tool_offsets: dict = field(default_factory=lambda: {1: 0.100})
    work_offset: tuple = (0.100, 0.050, 0.050)
    start: tuple = (0.0, 0.0, 0.300)

    def with_offset_error(self, error: float, number: int = 1) -> "Setup":
        """The same set-up with tool offset ``number`` entered ``error`` [m] off (negative: too short)."""
        offsets = dict(self.tool_offsets)
        if number not in offsets:
            raise ValueError(f"tool offset H{number} is not in the offset table ({sorted(offsets)})")
        offsets[number] = offsets[number] + error
        return replace(self, tool_offsets=offsets)


#: The mark of a crash scenario's crash line in its program (a comment)
CRASH_MARK = "(the crash)"


def crash_line(path: str | Path) -> int | None:
    """The line of a program marked with :data:`CRASH_MARK`, or None."""
    for number, line in enumerate(Path(path).read_text().splitlines(), start=1):
        if CRASH_MARK in line:
            return number
    return None


def crash_scenarios() -> dict[str, Path]:
    """The shipped crash scenarios: name -> program (``crash_x_plus``, ... ``crash_diagonal``)."""
    return {p.stem: p for p in sorted(EXAMPLES_DIR.glob("crash_*.nc"))}


def plan_program(source, setup: Setup = Setup(), limits: MachineLimits = MachineLimits(),
                 name: str | None = None, rapid_lines=()) -> PathTable:
    """A part program (text or a ``.nc`` path) read with ``setup`` (and the ``G1`` of ``rapid_lines`` run as
    ``G0``: :func:`dobguard.machine.gcode.read_program`) and planned with ``limits``."""
    program = read_program(source, tool_offsets=setup.tool_offsets, work_offset=setup.work_offset,
                           start=setup.start, name=name, rapid_lines=rapid_lines)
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
