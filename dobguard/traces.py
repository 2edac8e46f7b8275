"""Reading servo traces (time [s], current_ref [A], position [m]) from CSV, with errors naming file and line."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

REQUIRED = ("time", "current_ref", "position")


class TraceError(ValueError):
    """A malformed trace file; the message names the file, line and column."""


def read_trace(path: str | Path, sample_time: float = 0.000125, rtol: float = 0.01) -> dict[str, np.ndarray]:
    """Read a trace CSV with a header naming ``time``, ``current_ref`` and ``position`` (any order).

    Raises
    ------
    TraceError
        Missing file or columns, a non-numeric or non-finite cell, a time that
        does not increase, or a step that differs from ``sample_time`` by more
        than ``rtol``.
    """
    path = Path(path)
    if not path.is_file():
        raise TraceError(f"trace file not found: {path}")
    with open(path, newline="") as fh:
        rows = csv.reader(fh)
        header = [h.strip() for h in next(rows, [])]
        missing = [c for c in REQUIRED if c not in header]
        if missing:
            raise TraceError(f"{path}:1: missing column(s) {', '.join(missing)} (header: {header})")
        cols = [header.index(c) for c in REQUIRED]
        data: list[tuple[float, float, float]] = []
        for line, row in enumerate(rows, start=2):
            if not row:
                continue
            if len(row) != len(header):
                raise TraceError(f"{path}:{line}: expected {len(header)} cells, got {len(row)}")
            values = []
            for name, c in zip(REQUIRED, cols):
                try:
                    x = float(row[c])
                except ValueError:
                    raise TraceError(f"{path}:{line}: column '{name}': not a number: {row[c]!r}") from None
                if not math.isfinite(x):
                    raise TraceError(f"{path}:{line}: column '{name}': not finite: {row[c]!r}")
                values.append(x)
            if data:
                dt = values[0] - data[-1][0]
                if dt <= 0:
                    raise TraceError(f"{path}:{line}: column 'time': {values[0]!r} does not increase")
                if abs(dt - sample_time) > rtol * sample_time:
                    raise TraceError(f"{path}:{line}: column 'time': step {dt!r} s differs from the sample "
                                     f"time {sample_time!r} s")
            data.append(tuple(values))
    if len(data) < 2:
        raise TraceError(f"{path}: needs at least 2 data rows, got {len(data)}")
    arr = np.array(data)
    return {name: arr[:, i] for i, name in enumerate(REQUIRED)}
