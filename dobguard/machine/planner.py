"""A part program's blocks planned into the NC's path table: jerk-limited motion along each block.

Every block starts and ends at rest (exact stop, as ``G61``): along its path the speed follows the
plant's own jerk-limited S-curve (:func:`ballscrew_axis.core.s_curve`: seven phases of constant
jerk) up to the block's feed rate, or the machine's rapid rate for ``G0``, within the machine's
path acceleration and jerk; on an arc the speed is also held to ``sqrt(a R)``, so that the
centripetal acceleration stays within the limit (on a spiral, at its smaller radius).  Each axis's share of the path is at most the
path's, so each axis stays within the limits too.  Blending of blocks (``G64``) is not modelled:
exact stop is what a cautious program runs near a workpiece, and it bounds the time of a crash
scenario from above.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ballscrew_axis.core import ParameterError as PlantParameterError
from ballscrew_axis.core import s_curve
from nc_program.core import KINDS, MAX_BLOCKS, MAX_PHASES, PathTable, TableBlock

from .gcode import Program, ProgramError


@dataclass(frozen=True)
class MachineLimits:
    """The NC's limits along a path (the paper's machine: 50 m/min; the plant's default acceleration and jerk).

    Attributes
    ----------
    rapid : float
        Rapid rate of ``G0`` [m/s].
    feed_max : float
        Highest programmed feed [m/s]; a higher ``F`` is clamped to it.
    acceleration, jerk : float
        Path acceleration [m/s2] and jerk [m/s3] limits.
    feed_override : float
        Factor on every programmed feed (the operator's override; rapids unchanged), > 0.
    """

    rapid: float = 50.0 / 60.0
    feed_max: float = 50.0 / 60.0
    acceleration: float = 5.0
    jerk: float = 500.0
    feed_override: float = 1.0


def block_speed(block, limits: MachineLimits) -> float:
    """The speed a block's S-curve reaches at most [m/s]."""
    if block.kind == "rapid":
        return limits.rapid
    v = min(block.feed * limits.feed_override, limits.feed_max)
    if block.center is not None:
        v = min(v, math.sqrt(limits.acceleration * min(block.radius, block.end_radius)))
    return v


def plan(program: Program, limits: MachineLimits = MachineLimits()) -> PathTable:
    """The path table of ``program`` (:class:`nc_program.core.PathTable`).

    Raises
    ------
    ProgramError
        A block too short for the jerk limit, or a program beyond the table's sizes, naming the line.
    """
    if not limits.feed_override > 0.0:
        raise ValueError(f"feed_override must be > 0, got {limits.feed_override!r}")
    first = program.blocks[0].start if program.blocks else program.final
    table = PathTable(start=tuple(first))
    t = 0.0
    for b in program.blocks:
        where = f"{program.name}:{b.line}"
        if len(table.blocks) == MAX_BLOCKS:
            raise ProgramError(f"{where}: more than {MAX_BLOCKS} blocks for the NC's table")
        index = len(table.blocks)
        cutting = b.spindle and b.kind != "rapid"
        speed = b.spindle_speed if b.spindle else 0.0
        if b.kind == "dwell":
            table.blocks.append(TableBlock(KINDS["dwell"], b.line, cutting, tuple(b.start), spindle_speed=speed,
                                           tool=b.tool))
            table.phases.append((t, index, 0.0, 0.0, 0.0, 0.0))
            t += b.dwell
            continue
        length = b.length
        try:
            segments = s_curve(length, block_speed(b, limits), limits.acceleration, limits.jerk)
        except PlantParameterError:
            raise ProgramError(f"{where}: a move of {length!r} m is too short for the jerk limit "
                               f"{limits.jerk!r} m/s3: {b.source!r}") from None
        if b.center is None:
            u = tuple((e - s) / length for s, e in zip(b.start, b.end))
            table.blocks.append(TableBlock(KINDS[b.kind], b.line, cutting, tuple(b.start), u, spindle_speed=speed,
                                           tool=b.tool))
        else:
            cx, cy = b.center
            theta0 = math.atan2(b.start[1] - cy, b.start[0] - cx)
            uz = (b.end[2] - b.start[2]) / length
            # a spiral to the programmed end (RS274/NGC's): the radius changes with the angle swept
            q = (b.end_radius - b.radius) / length if b.end_radius != b.radius else 0.0
            table.blocks.append(TableBlock(KINDS[b.kind], b.line, cutting, tuple(b.start), (0.0, 0.0, uz),
                                           (cx, cy), b.radius, theta0, b.sweep / length, speed, q, b.tool))
        s = v = a = 0.0
        for duration, jerk in segments:
            if duration <= 0.0:
                continue
            if len(table.phases) == MAX_PHASES:
                raise ProgramError(f"{where}: more than {MAX_PHASES} phases for the NC's table")
            table.phases.append((t, index, s, v, a, jerk))
            s, v, a = (s + v * duration + a * duration ** 2 / 2 + jerk * duration ** 3 / 6,
                       v + a * duration + jerk * duration ** 2 / 2, a + jerk * duration)
            t += duration
    table.end_time = t
    table.end = tuple(program.final)
    return table
