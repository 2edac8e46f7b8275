r"""A machine's NC playing a planned part program: per-axis references at the drives' sample rate.

No FMI here, and no G-code: ``dobguard.machine`` reads a part program and plans it into a
:class:`PathTable` (jerk-limited motion along each block's path), and this core plays the table,
sample by sample, as the NC's interpolator does: the FMU wrapper ``fmu_wrapper.py`` (module
``nc_program_fmu`` inside the FMU) and the C twin ``core.c`` call the same steps.

The table
---------
Blocks (the program's moves and dwells, in machine coordinates [m]) and phases (the motion along a
block's path: from ``t`` on, path position ``s(tau) = s0 + v0 tau + a0 tau^2/2 + j tau^3/6``, its
speed ``s'`` and acceleration ``s''``, ``tau = t_program - t``).  The axes follow from ``s``:

- line: ``p = p0 + u s``, ``p' = u s'``, ``p'' = u s''`` (``u`` the unit direction);
- arc (XY, helical in z): ``theta = theta0 + w s``, ``x = cx + R cos theta``, ``y = cy + R sin
  theta``, ``z = z0 + u_z s``; ``x' = -R sin(theta) w s'``, ``y' = R cos(theta) w s'``,
  ``x'' = -R cos(theta) (w s')^2 - R sin(theta) w s''``, ``y'' = -R sin(theta) (w s')^2 + R
  cos(theta) w s''`` (``w`` = swept angle / path length);
- spiral (an arc whose end radius differs from its start's, within RS274/NGC's tolerance: its radius
  changes in proportion to the angle, ``r = R + q s``, ``q`` = radius change / path length):
  ``x = cx + r cos theta``, ``dx/ds = q cos theta - r w sin theta``, ``d2x/ds2 = -2 q w sin theta -
  r w^2 cos theta``, ``dy/ds = q sin theta + r w cos theta``, ``d2y/ds2 = 2 q w cos theta - r w^2 sin
  theta``; ``x' = dx/ds s'``, ``x'' = d2x/ds2 s'^2 + dx/ds s''`` (and y alike);
- dwell: the block's start, at rest.

Each block also holds the tool in the spindle while it plays (``tool``, the NC's output).

Before the first phase and after the last the axes rest at the table's start and end points.  The
file is text, one row a line, every number a double written as its 64 bits in hex (exact and free of
the locale; ``PathTable.show`` prints it readable)::

    dobguard-nc-path 2
    S x y z                                   the start point
    B kind line cutting tool x0 y0 z0 ux uy uz cx cy R theta0 w S q
                                              (S: the spindle speed, 0 stopped; q: a spiral's radius rate)
    P t block s0 v0 a0 j
    E t x y z                                 the program's end: time and point

A table of version 1 (``dobguard-nc-path 1``: its block rows without ``tool`` and ``q``) is read with
both 0.

Timing: the outputs at sample n (time ``t0 + n h``) are the interpolator's point for the next
sample, ``t0 + (n + 1) h``: the NC one sample ahead of its drives, as ``BallScrewAxis`` with
``reference_source = 1`` expects (the command held over a step is the reference at its end).

The machine's stop: the inputs ``alarm_x``, ``alarm_y``, ``alarm_z`` (the axes' monitors) held over
a step give the output ``stop``, their OR, at its end (one NC cycle, as a PLC passes it on); with
``feed_hold`` the first alarm also holds the program where it is: from that step on the program
time no longer advances (``played``, the samples played, stops counting) and the references stand
at rest.  The program does not go on by itself (a new start, ``reset``, does).
"""

from __future__ import annotations

import bisect
import math
import os
import struct
from dataclasses import dataclass, field
from typing import Any

from .variables import DEFAULTS, PARAMETERS, PROGRAMS

#: Block kinds of the table
KINDS = {"rapid": 0, "feed": 1, "arc_cw": 2, "arc_ccw": 3, "dwell": 4}
#: The most blocks and phases a table holds (the native build keeps the table in its FMU state)
MAX_BLOCKS = 1024
#: The highest tool number a block may hold (the machine's magazine: 1 to this; 0 none)
MAX_TOOLS = 8
MAX_PHASES = 8 * MAX_BLOCKS
HEADER = "dobguard-nc-path 2"
#: The first version's header (its block rows have no tool and no spiral rate)
HEADER_V1 = "dobguard-nc-path 1"
#: The longest line of a table file (a block's row is 200 characters)
MAX_LINE = 500
PROGRAMS_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), "programs")


class ParameterError(ValueError):
    """A parameter value is impossible; the message names the parameter."""


class TableError(ValueError):
    """A path table is missing or malformed; the message names the file and the line."""


class StateError(ValueError):
    """A state given to :meth:`NcProgram.set_state` is not one the NC produces; names the field."""


def _hex(x: float) -> str:
    return format(struct.unpack("<Q", struct.pack("<d", float(x)))[0], "016x")


def _int(text: str) -> int:
    """A whole number as the table writes it (digits, a leading '-'), at most 10 digits."""
    digits = text[1:] if text.startswith("-") else text
    if not 1 <= len(digits) <= 10 or any(c not in "0123456789" for c in digits):
        raise ValueError(text)
    return int(text)


def _unhex(text: str) -> float:
    if len(text) != 16 or any(c not in "0123456789abcdef" for c in text):
        raise ValueError(text)
    return struct.unpack("<d", struct.pack("<Q", int(text, 16)))[0]


@dataclass
class TableBlock:
    """One block of a :class:`PathTable` (see the module docstring for the fields' meaning)."""

    kind: int
    line: int
    cutting: bool
    p0: tuple[float, float, float]
    u: tuple[float, float, float] = (0.0, 0.0, 0.0)
    center: tuple[float, float] = (0.0, 0.0)
    radius: float = 0.0
    theta0: float = 0.0
    w: float = 0.0
    spindle_speed: float = 0.0
    q: float = 0.0
    tool: int = 0


@dataclass
class PathTable:
    """A planned part program: blocks, phases (t, block, s0, v0, a0, j), start and end."""

    start: tuple[float, float, float]
    blocks: list[TableBlock] = field(default_factory=list)
    phases: list[tuple[float, int, float, float, float, float]] = field(default_factory=list)
    end_time: float = 0.0
    end: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def text(self) -> str:
        """The table's file text."""
        rows = [HEADER, "S " + " ".join(_hex(x) for x in self.start)]
        for b in self.blocks:
            rows.append(" ".join(["B", str(b.kind), str(b.line), str(int(b.cutting)), str(b.tool)]
                                 + [_hex(x) for x in (*b.p0, *b.u, *b.center, b.radius, b.theta0, b.w,
                                                      b.spindle_speed, b.q)]))
        for t, k, s0, v0, a0, j in self.phases:
            rows.append(" ".join(["P", _hex(t), str(k), _hex(s0), _hex(v0), _hex(a0), _hex(j)]))
        rows.append("E " + " ".join(_hex(x) for x in (self.end_time, *self.end)))
        return "\n".join(rows) + "\n"

    def show(self) -> str:
        """The table with its numbers in decimal (for reading; :meth:`text` is the file)."""
        out = [f"start {self.start}"]
        names = {v: k for k, v in KINDS.items()}
        for i, b in enumerate(self.blocks):
            out.append(f"block {i}: {names[b.kind]} line {b.line} cutting {b.cutting} tool {b.tool} p0 {b.p0} u {b.u} "
                       f"center {b.center} R {b.radius!r} theta0 {b.theta0!r} w {b.w!r} S {b.spindle_speed!r}"
                       f" q {b.q!r}")
        for p in self.phases:
            out.append("phase t %r block %d s0 %r v0 %r a0 %r j %r" % p)
        out.append(f"end t {self.end_time!r} at {self.end}")
        return "\n".join(out) + "\n"

    def write(self, path: str | os.PathLike) -> None:
        """Write the table's file."""
        with open(path, "w", newline="\n") as fh:
            fh.write(self.text())

    @classmethod
    def parse(cls, text: str, where: str = "table") -> "PathTable":
        """Read a table's text; :class:`TableError` names ``where`` and the line (the C twin's words)."""
        lines = text.split("\n")
        if lines and lines[-1] == "":
            lines.pop()
        if not lines or lines[0].rstrip("\r") not in (HEADER, HEADER_V1):
            raise TableError(f"{where}:1: not a path table (the first line must be {HEADER!r})")
        v1 = lines[0].rstrip("\r") == HEADER_V1
        block_fields = 16 if v1 else 18
        table = None
        ended = False
        for no, raw in enumerate(lines[1:], start=2):
            f = raw.rstrip("\r").split(" ")
            at = f"{where}:{no}"
            if len(raw) > MAX_LINE:
                raise TableError(f"{at}: a line longer than {MAX_LINE} characters")
            if ended:
                raise TableError(f"{at}: a row after the end row E")
            try:
                if f[0] == "S" and len(f) == 4 and table is None:
                    table = cls(start=tuple(_unhex(x) for x in f[1:]))
                elif f[0] == "B" and len(f) == block_fields and table is not None and not table.phases:
                    kind, line, cut = _int(f[1]), _int(f[2]), _int(f[3])
                    tool = 0 if v1 else _int(f[4])
                    x = [_unhex(v) for v in f[(4 if v1 else 5):]] + ([0.0] if v1 else [])
                    if kind not in KINDS.values() or cut not in (0, 1) or not 0 <= line <= 2 ** 31 - 1:
                        raise TableError(f"{at}: kind, line or cutting out of range")
                    if not 0 <= tool <= MAX_TOOLS:
                        raise TableError(f"{at}: tool {tool} is not 0 to {MAX_TOOLS}")
                    if len(table.blocks) == MAX_BLOCKS:
                        raise TableError(f"{at}: more than {MAX_BLOCKS} blocks")
                    if not x[11] >= 0.0:
                        raise TableError(f"{at}: a negative spindle speed")
                    table.blocks.append(TableBlock(kind, line, bool(cut), tuple(x[0:3]), tuple(x[3:6]),
                                                   tuple(x[6:8]), x[8], x[9], x[10], x[11], x[12], tool))
                elif f[0] == "P" and len(f) == 7 and table is not None:
                    t, k = _unhex(f[1]), _int(f[2])
                    s0, v0, a0, j = (_unhex(v) for v in f[3:])
                    if not 0 <= k < len(table.blocks):
                        raise TableError(f"{at}: block {k} is not in the table ({len(table.blocks)} blocks)")
                    if table.phases and not t >= table.phases[-1][0]:
                        raise TableError(f"{at}: phase time does not increase")
                    if len(table.phases) == MAX_PHASES:
                        raise TableError(f"{at}: more than {MAX_PHASES} phases")
                    table.phases.append((t, k, s0, v0, a0, j))
                elif f[0] == "E" and len(f) == 5 and table is not None:
                    table.end_time = _unhex(f[1])
                    table.end = tuple(_unhex(x) for x in f[2:])
                    if table.phases and not table.end_time >= table.phases[-1][0]:
                        raise TableError(f"{at}: the end time is before the last phase")
                    ended = True
                else:
                    raise TableError(f"{at}: not a row of the table here")
            except (ValueError, IndexError) as exc:
                if isinstance(exc, TableError):
                    raise
                raise TableError(f"{at}: a malformed number") from None
        if table is None or not ended:
            raise TableError(f"{where}: the table has no {'start row S' if table is None else 'end row E'}")
        values = [*table.start, table.end_time, *table.end]
        for b in table.blocks:
            values += [*b.p0, *b.u, *b.center, b.radius, b.theta0, b.w, b.spindle_speed, b.q]
        for p in table.phases:
            values += [p[0], *p[2:]]
        if not all(math.isfinite(v) for v in values):
            raise TableError(f"{where}: a number of the table is not finite")
        return table

    @classmethod
    def load(cls, spec: str, base_dir: str | None = None) -> "PathTable":
        """Read a table file: a path, or a bare file name looked up in ``base_dir`` (the FMU's
        resources) and then in the package's ``programs/`` folder."""
        candidates = [spec]
        if not os.path.isabs(spec) and os.path.basename(spec) == spec:
            candidates = ([os.path.join(base_dir, spec), os.path.join(base_dir, "programs", spec)] if base_dir else []) \
                + [os.path.join(PROGRAMS_DIR, spec)]
        path = next((c for c in candidates if os.path.isfile(c)), None)
        if path is None:
            raise TableError(f"path_table: file not found: '{spec}' (looked in: {', '.join(candidates)})")
        with open(path, newline="") as fh:
            return cls.parse(fh.read(), path)


def table_spec(parameters: dict[str, Any]) -> str:
    """The table the NC plays: the shipped program numbered ``program`` (``variables.PROGRAMS``), or
    ``path_table`` where ``program`` is 0."""
    k = parameters.get("program", 0)
    return PROGRAMS[k - 1] if k else parameters["path_table"]


def validate(values: dict[str, Any]) -> dict[str, Any]:
    """Merge ``values`` over the defaults and check them; :class:`ParameterError` names the parameter."""
    unknown = set(values) - set(DEFAULTS)
    if unknown:
        raise ParameterError(f"unknown NC parameter(s): {', '.join(sorted(unknown))}")
    merged = {**DEFAULTS, **values}
    p: dict[str, Any] = {}
    for var in PARAMETERS:
        raw = merged[var.name]
        if var.type == "Real":
            try:
                x = float(raw)
            except (TypeError, ValueError):
                raise ParameterError(f"parameter '{var.name}' must be a number, got {raw!r}") from None
            if not math.isfinite(x):
                raise ParameterError(f"parameter '{var.name}' must be finite, got {x!r}")
            if var.min is not None and x < var.min:
                raise ParameterError(f"parameter '{var.name}' must be >= {var.min!r}, got {x!r}")
            if var.max is not None and x > var.max:
                raise ParameterError(f"parameter '{var.name}' must be <= {var.max!r}, got {x!r}")
            p[var.name] = x
        elif var.type == "Boolean":
            if not isinstance(raw, (bool, int)) or raw not in (0, 1):
                raise ParameterError(f"parameter '{var.name}' must be a Boolean, got {raw!r}")
            p[var.name] = bool(raw)
        elif var.type == "Integer":
            if isinstance(raw, bool) or not isinstance(raw, int):
                raise ParameterError(f"parameter '{var.name}' must be an Integer, got {raw!r}")
            # the native layer's words (its declared range)
            if var.min is not None and raw < var.min:
                raise ParameterError(f"parameter '{var.name}' must be >= {int(var.min)}, got {raw}")
            if var.max is not None and raw > var.max:
                raise ParameterError(f"parameter '{var.name}' must be <= {int(var.max)}, got {raw}")
            p[var.name] = int(raw)
        else:
            p[var.name] = str(raw)
    return p


class NcProgram:
    """The NC's interpolator playing a :class:`PathTable` (the module docstring has the equations).

    Parameters
    ----------
    table : PathTable, optional
        The planned program (default: the ``path_table`` parameter's file).
    resource_dir : str, optional
        Where a bare ``path_table`` file name is looked up first (the FMU's resources).
    **parameters
        ``path_table``, ``start_delay``, ``sample_time``.

    Raises
    ------
    ParameterError, TableError
    """

    OUTPUTS = ("position_x", "position_y", "position_z", "velocity_x", "velocity_y", "velocity_z",
               "acceleration_x", "acceleration_y", "acceleration_z", "spindle_speed", "cutting", "line", "tool",
               "program_done", "stop", "held")

    def __init__(self, table: PathTable | None = None, resource_dir: str | None = None, **parameters: Any) -> None:
        self.p = p = validate(parameters)
        self.table = table if table is not None else PathTable.load(table_spec(p), resource_dir)
        self.h = p["sample_time"]
        self.start_delay = p["start_delay"]
        self._times = [ph[0] for ph in self.table.phases]
        self.alarm_x = self.alarm_y = self.alarm_z = False  # the inputs (held over a step)
        self.reset()

    def reset(self, start_time: float = 0.0) -> None:
        """The program at its start; the outputs are sample 0's (the point for sample 1)."""
        self.start_time = float(start_time)
        self.n = 0
        self.played = 0
        self.held = self.stop = False
        self._outputs()

    def point(self, tau: float) -> tuple[tuple[float, ...], float, bool, int, bool, int]:
        """(position, velocity, acceleration of x, y, z; spindle speed; cutting; line; done; tool) at
        program time ``tau`` [s]."""
        tb = self.table
        if not tb.phases or tau < tb.phases[0][0]:
            tool = tb.blocks[0].tool if tb.blocks else 0
            return (*tb.start, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0), 0.0, False, 0, False, tool
        if tau >= tb.end_time:
            tool = tb.blocks[-1].tool if tb.blocks else 0
            return (*tb.end, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0), 0.0, False, 0, True, tool
        k = bisect.bisect_right(self._times, tau) - 1
        t, i, s0, v0, a0, j = tb.phases[k]
        b = tb.blocks[i]
        d = tau - t
        # s = s0 + v0 d + a0 d^2/2 + j d^3/6;  s' = v0 + a0 d + j d^2/2;  s'' = a0 + j d
        s = s0 + v0 * d + a0 * d * d / 2.0 + j * d * d * d / 6.0
        sd = v0 + a0 * d + j * d * d / 2.0
        sdd = a0 + j * d
        x0, y0, z0 = b.p0
        ux, uy, uz = b.u
        if b.kind == 4:
            out = (x0, y0, z0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        elif b.kind <= 1:
            out = (x0 + ux * s, y0 + uy * s, z0 + uz * s, ux * sd, uy * sd, uz * sd, ux * sdd, uy * sdd, uz * sdd)
        elif b.q == 0.0:
            r, w = b.radius, b.w
            theta = b.theta0 + w * s
            c, sn = math.cos(theta), math.sin(theta)
            ws = w * sd
            out = (b.center[0] + r * c, b.center[1] + r * sn, z0 + uz * s,
                   -r * sn * ws, r * c * ws, uz * sd,
                   -r * c * ws * ws - r * sn * w * sdd, -r * sn * ws * ws + r * c * w * sdd, uz * sdd)
        else:
            # a spiral: r = R + q s;  dx/ds = q cos - r w sin,  d2x/ds2 = -2 q w sin - r w^2 cos (y alike)
            q, w = b.q, b.w
            r = b.radius + q * s
            theta = b.theta0 + w * s
            c, sn = math.cos(theta), math.sin(theta)
            dx, dy = q * c - r * w * sn, q * sn + r * w * c
            ddx, ddy = -2.0 * q * w * sn - r * w * w * c, 2.0 * q * w * c - r * w * w * sn
            out = (b.center[0] + r * c, b.center[1] + r * sn, z0 + uz * s,
                   dx * sd, dy * sd, uz * sd,
                   ddx * sd * sd + dx * sdd, ddy * sd * sd + dy * sdd, uz * sdd)
        return out, b.spindle_speed, b.cutting, b.line, False, b.tool

    def _outputs(self) -> None:
        # the point for the next sample: t0 + (n + 1) h, the program's time from start_delay on (held: where it stood)
        tau = (self.played + 1) * self.h - self.start_delay
        values, self.spindle_speed, self.cutting, self.line, self.program_done, self.tool = self.point(tau)
        if self.held:
            values = values[:3] + (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        (self.position_x, self.position_y, self.position_z, self.velocity_x, self.velocity_y, self.velocity_z,
         self.acceleration_x, self.acceleration_y, self.acceleration_z) = values

    def step(self) -> None:
        """Advance one sample with the alarms held over it; the outputs are then the point for the sample after it."""
        self.n += 1
        self.stop = bool(self.alarm_x or self.alarm_y or self.alarm_z)
        if self.stop and self.p["feed_hold"]:
            self.held = True
        if not self.held:
            self.played += 1
        self._outputs()

    @property
    def time(self) -> float:
        """Time of the current outputs [s]: ``start_time + n * h``."""
        return self.start_time + self.n * self.h

    def get_state(self) -> dict[str, Any]:
        """The run's state (the table is the parameters')."""
        return {"n": self.n, "start_time": self.start_time, "played": self.played, "held": int(self.held),
                "stop": int(self.stop)}

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore :meth:`get_state`'s state; :class:`StateError` names a field no run produces."""
        n, t0 = state.get("n"), state.get("start_time")
        if isinstance(n, bool) or not isinstance(n, int) or not 0 <= n <= 1 << 53:
            raise StateError(f"NC state: n = {n!r} is outside [0, {1 << 53}]")
        if isinstance(t0, bool) or not isinstance(t0, (int, float)) or not math.isfinite(t0):
            raise StateError(f"NC state: start_time = {t0!r} is not finite")
        played = state.get("played")
        if isinstance(played, bool) or not isinstance(played, int) or not 0 <= played <= n:
            raise StateError(f"NC state: played = {played!r} is outside [0, {n}]")
        flags = {}
        for key in ("held", "stop"):
            x = state.get(key)
            if isinstance(x, bool) or not isinstance(x, int) or x not in (0, 1):
                raise StateError(f"NC state: {key} = {x!r} is outside [0, 1]")
            flags[key] = bool(x)
        self.n, self.start_time, self.played = n, float(t0), played
        self.held, self.stop = flags["held"], flags["stop"]
        self._outputs()

    def simulate(self, n: int) -> dict[str, Any]:
        """``n`` samples from the current state: row 0 the current outputs, then one row a step."""
        import numpy as np

        names = ("time",) + self.OUTPUTS
        rows = [tuple(getattr(self, k) for k in names)]
        for _ in range(n):
            self.step()
            rows.append(tuple(getattr(self, k) for k in names))
        return {name: np.array(col) for name, col in zip(names, zip(*rows))}
