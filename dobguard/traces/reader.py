"""Servo traces from a CNC's trace tool: column mapping, unit conversion, streaming, clear errors.

A :class:`TraceSpec` says which columns hold time, current reference and
position, and in which units; :func:`iter_trace` streams a CSV (or Parquet,
where pyarrow is installed) in chunks of bounded size, converts to s, A and m,
and checks every chunk.  Each problem is a :class:`TraceError` naming the
file, the line (CSV; the row for Parquet) and the column; chunks yielded before
it stay valid, so a caller writing results incrementally loses nothing.
"""

from __future__ import annotations

import csv
import itertools
import math
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, Iterator

import numpy as np

TIME_UNITS = {"s": 1.0, "ms": 1e-3}
CURRENT_UNITS = ("A", "mA", "%", "permille", "Nm")
#: The largest current a feed drive gives [A]; a larger value means a wrong current_unit (mA read as A).
MAX_CURRENT = 1000.0
POSITION_UNITS = ("m", "mm", "counts", "rad")
#: The machine's top feed (50 m/min); a larger position step per sample means a wrong unit.
MAX_FEED = 50.0 / 60.0


class TraceError(ValueError):
    """A malformed trace; the message names the file, line or row, and column."""


@dataclass
class TraceSpec:
    """Where the signals are in a trace file and in which units.

    Parameters
    ----------
    path : path
        CSV or Parquet (``.parquet``) file.
    time_column : str or None
        Time column; None: no time column, samples at ``sample_rate``.
    time_unit : str
        ``"s"`` or ``"ms"``.
    sample_rate : float or None
        [Hz] when there is no time column.
    current_column, current_unit : str
        Current reference column: ``"A"``, ``"mA"``, ``"%"`` or ``"permille"`` (of
        ``rated_current``, as servo tools log it), or ``"Nm"`` (a torque, with ``torque_constant``).
    rated_current : float or None
        [A] for ``"%"`` and ``"permille"``.
    torque_constant : float or None
        [N.m/A] for ``"Nm"``: current = torque / torque_constant.
    position_column, position_unit : str
        Position column, ``"m"``, ``"mm"``, ``"counts"`` (encoder counts, with
        ``counts_per_rev`` and ``lead``) or ``"rad"`` (screw angle, with ``lead``).
    counts_per_rev : int or None
        Encoder counts per screw revolution (e.g. 2**20).
    lead : float
        Screw lead [m/rev].
    sample_time : float
        The estimator's sample time [s]: the trace's step must match it.
    rate_tolerance : float
        Relative tolerance on the step.
    chunk_rows : int
        Rows per chunk (memory bound).
    delimiter : str or None
        CSV cell separator: ``","``, ``";"``, ``"\t"`` or ``"|"``; None: the one of these the header
        line holds (German-locale CNC exports write ``;``).
    decimal : str
        Decimal mark of the numbers: ``"."`` or ``","`` (with a delimiter other than ``,``).
    comment : str
        Lines starting with it (after blanks) are skipped, before the header too; ``""``: none.
    """

    path: Path
    time_column: str | None = "time"
    time_unit: str = "s"
    sample_rate: float | None = None
    current_column: str = "current_ref"
    current_unit: str = "A"
    rated_current: float | None = None
    torque_constant: float | None = None
    position_column: str = "position"
    position_unit: str = "m"
    counts_per_rev: int | None = None
    lead: float = 0.016
    sample_time: float = 0.000125
    rate_tolerance: float = 0.01
    chunk_rows: int = 1 << 17
    delimiter: str | None = None
    decimal: str = "."
    comment: str = "#"

    def __post_init__(self) -> None:
        self.path = Path(self.path)
        self._check_types()
        if self.time_unit not in TIME_UNITS:
            raise TraceError(f"time_unit must be one of {list(TIME_UNITS)}, got {self.time_unit!r}")
        if self.current_unit not in CURRENT_UNITS:
            raise TraceError(f"current_unit must be one of {list(CURRENT_UNITS)}, got {self.current_unit!r}")
        if self.position_unit not in POSITION_UNITS:
            raise TraceError(f"position_unit must be one of {list(POSITION_UNITS)}, got {self.position_unit!r}")
        if self.current_unit in ("%", "permille") and not (self.rated_current and self.rated_current > 0):
            raise TraceError(f"current_unit {self.current_unit!r} needs rated_current [A] > 0")
        if self.current_unit == "Nm" and not (self.torque_constant and self.torque_constant > 0):
            raise TraceError("current_unit 'Nm' needs torque_constant [N.m/A] > 0")
        if self.position_unit == "counts" and not (self.counts_per_rev and self.counts_per_rev > 0):
            raise TraceError("position_unit 'counts' needs counts_per_rev > 0")
        if self.time_column is None and not (self.sample_rate and self.sample_rate > 0):
            raise TraceError("a trace without a time column needs sample_rate [Hz] > 0")
        if self.lead <= 0 or self.sample_time <= 0 or self.chunk_rows < 2:
            raise TraceError("lead, sample_time must be > 0 and chunk_rows >= 2")
        if self.delimiter is not None and self.delimiter not in DELIMITERS:
            raise TraceError(f"delimiter must be one of {list(DELIMITERS)}, got {self.delimiter!r}")
        if self.decimal not in (".", ","):
            raise TraceError(f"decimal must be '.' or ',', got {self.decimal!r}")
        if self.decimal == "," and self.delimiter == ",":
            raise TraceError("decimal ',' needs another delimiter (';' as German-locale exports write)")
        if len(self.comment) > 1:
            raise TraceError(f"comment must be one character or empty, got {self.comment!r}")

    def _check_types(self) -> None:
        """Each option of the type it must have (a TOML ``lead = "0.016"`` is refused by name)."""
        for name in ("sample_rate", "rated_current", "torque_constant", "lead", "sample_time", "rate_tolerance"):
            value = getattr(self, name)
            if value is None and name in ("sample_rate", "rated_current", "torque_constant"):
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise TraceError(f"{name} must be a finite number, got {value!r}")
        for name in ("counts_per_rev", "chunk_rows"):
            value = getattr(self, name)
            if value is None and name == "counts_per_rev":
                continue
            if isinstance(value, float) and value.is_integer():
                value = int(value)
                setattr(self, name, value)
            if isinstance(value, bool) or not isinstance(value, int):
                raise TraceError(f"{name} must be an integer, got {value!r}")
        for name in ("time_column", "time_unit", "current_column", "current_unit", "position_column",
                     "position_unit", "delimiter", "decimal", "comment"):
            value = getattr(self, name)
            if not isinstance(value, str) and not (value is None and name in ("time_column", "delimiter")):
                raise TraceError(f"{name} must be a string, got {value!r}")

    @classmethod
    def from_toml(cls, toml_path: str | Path, **overrides: Any) -> "TraceSpec":
        """Read a spec from a TOML file (keys = the field names; ``path`` relative to the file)."""
        import tomllib

        toml_path = Path(toml_path)
        try:
            data = tomllib.loads(toml_path.read_text())
        except (OSError, tomllib.TOMLDecodeError) as exc:
            raise TraceError(f"{toml_path}: {exc}") from None
        known = {f.name for f in fields(cls)}
        unknown = set(data) - known
        if unknown:
            raise TraceError(f"{toml_path}: unknown key(s) {', '.join(sorted(unknown))}; known: {', '.join(sorted(known))}")
        data.update(overrides)
        if "path" not in data:
            raise TraceError(f"{toml_path}: no 'path' of the trace file (give it in the file or as TRACE)")
        if isinstance(data["path"], str) and not Path(data["path"]).is_absolute():
            data["path"] = toml_path.parent / data["path"]
        try:
            return cls(**data)
        except (TraceError, TypeError) as exc:
            raise TraceError(f"{toml_path}: {exc}") from None

    def columns(self) -> list[str]:
        """The columns read, in the order (time,) current, position."""
        cols = [self.current_column, self.position_column]
        return ([self.time_column] if self.time_column else []) + cols


@dataclass
class TraceChunk:
    """Converted samples of one chunk: time [s], current_ref [A], position [m]."""

    first_row: int            # 0-based data row of the chunk's first sample
    time: np.ndarray
    current_ref: np.ndarray
    position: np.ndarray


def iter_trace(spec: TraceSpec) -> Iterator[TraceChunk]:
    """Stream a trace in chunks of ``spec.chunk_rows`` converted and checked samples.

    Raises
    ------
    TraceError
        At the first problem; the chunks yielded before it are valid.
    """
    if not spec.path.is_file():
        raise TraceError(f"trace file not found: {spec.path}")
    raw = _parquet_chunks(spec) if spec.path.suffix.lower() in (".parquet", ".pq") else _csv_chunks(spec)
    checker = _Checker(spec)
    for first_row, cols, where in raw:
        yield checker.convert(first_row, cols, where)
    if checker.rows < 2:
        raise TraceError(f"{spec.path}: needs at least 2 data rows, got {checker.rows}")


def read_trace(spec: TraceSpec | str | Path) -> dict[str, np.ndarray]:
    """Whole trace in memory (for small files): ``{"time", "current_ref", "position"}``."""
    if not isinstance(spec, TraceSpec):
        spec = TraceSpec(path=Path(spec))
    chunks = list(iter_trace(spec))
    return {k: np.concatenate([getattr(c, k) for c in chunks]) for k in ("time", "current_ref", "position")}


# ------------------------------------------------------------------ readers
#: The cell separators a CSV trace may use (detected from the header line unless given).
DELIMITERS = (",", ";", "\t", "|")
_NAMES = {",": "','", ";": "';'", "\t": "tab", "|": "'|'"}


@dataclass
class _Layout:
    """Where a CSV trace's header is and how its cells are written."""

    header: list[str]
    header_line: int   # 1-based line number of the header
    delimiter: str
    skip: int          # lines before the data: the header and what precedes it


def _csv_layout(spec: TraceSpec) -> _Layout:
    """The header (a UTF-8 byte-order mark, blank and comment lines before it skipped) and the delimiter.

    Raises
    ------
    TraceError
        An empty file, or a header with none of :data:`DELIMITERS` where one was to be detected.
    """
    with open(spec.path, newline="", encoding="utf-8-sig") as fh:
        for number, line in enumerate(fh, start=1):
            text = line.strip()
            if not text or (spec.comment and text.startswith(spec.comment)):
                continue
            delimiter = spec.delimiter
            if delimiter is None:
                counts = {d: line.count(d) for d in DELIMITERS}
                delimiter = max(DELIMITERS, key=lambda d: counts[d])
                if counts[delimiter] == 0:
                    raise TraceError(f"{spec.path}:{number}: the header line {text!r} has none of the delimiters "
                                     f"{', '.join(_NAMES[d] for d in DELIMITERS)} (one column?): give --delimiter")
            header = [h.strip().strip('"') for h in next(csv.reader([line], delimiter=delimiter), [])]
            return _Layout(header, number, delimiter, number)
    raise TraceError(f"{spec.path}: the file is empty (no header line"
                     + (f", only blank or {spec.comment!r} comment lines)" if spec.comment else ")"))


def _csv_chunks(spec: TraceSpec):
    """(first data row, {column: float array}, location fn) per chunk of a CSV file.

    pyarrow's streaming CSV reader where it is installed (twice numpy's speed); at
    the first block it cannot convert, numpy's reader takes over from that block's
    first row, so the message names the line, column and cell exactly.
    """
    try:
        import pyarrow as pa
        import pyarrow.csv as pacsv
    except ImportError:
        yield from _csv_chunks_numpy(spec, 0)
        return
    layout = _csv_layout(spec)
    _column_index(spec, layout.header, f"line {layout.header_line}", layout.delimiter)  # as the numpy reader
    if spec.comment:  # pyarrow has no comment lines: the numpy reader reads a file that has any
        with open(spec.path, encoding="utf-8-sig") as fh:
            if any(ln.lstrip().startswith(spec.comment) for ln in itertools.islice(fh, layout.skip, None)):
                yield from _csv_chunks_numpy(spec, 0)
                return
    names = spec.columns()
    n = spec.chunk_rows
    row = 0  # data rows yielded: whole chunks of n, as the numpy reader yields them
    pending: dict[str, list] = {name: [] for name in names}
    held = 0
    try:
        reader = pacsv.open_csv(
            spec.path, read_options=pacsv.ReadOptions(block_size=max(1 << 16, min(48 * n, 1 << 20)),
                                                      use_threads=False, skip_rows=layout.skip,
                                                      column_names=layout.header),
            parse_options=pacsv.ParseOptions(ignore_empty_lines=False, delimiter=layout.delimiter),
            # no null values: an empty or "NA" cell is an error with its line, not a silent NaN
            convert_options=pacsv.ConvertOptions(include_columns=names, column_types={c: pa.float64() for c in names},
                                                 null_values=[], strings_can_be_null=False,
                                                 quoted_strings_can_be_null=False, decimal_point=spec.decimal))
        for batch in reader:
            for name in names:
                pending[name].append(batch.column(name).to_numpy(zero_copy_only=False))
            held += batch.num_rows
            while held >= n:
                yield from _emit(spec, pending, names, n, row, layout.skip)
                row += n
                held -= n
        if held:
            yield from _emit(spec, pending, names, held, row, layout.skip)
    except pa.ArrowInvalid:
        yield from _csv_chunks_numpy(spec, row)


def _emit(spec, pending, names, n, row, skip):
    """The first ``n`` pending rows as one chunk (the rest stays pending)."""
    cols = {}
    for name in names:
        arr = np.concatenate(pending[name]) if len(pending[name]) > 1 else pending[name][0]
        cols[name], rest = arr[:n], arr[n:]
        pending[name] = [rest] if rest.size else []
    yield row, cols, lambda k, r0=row: f"{spec.path}:{r0 + k + skip + 1}"


def _csv_chunks_numpy(spec: TraceSpec, start_row: int):
    """The numpy reader from data row ``start_row`` on (the rows before were read already).

    Comment lines are skipped (they count for the line numbers of messages, not as rows).
    """
    layout = _csv_layout(spec)
    header, d = layout.header, layout.delimiter
    index = _column_index(spec, header, f"line {layout.header_line}", d)
    usecols = [index[c] for c in spec.columns()]
    comment = spec.comment

    def is_comment(ln: str) -> bool:
        return bool(comment) and ln.lstrip().startswith(comment)

    with open(spec.path, newline="", encoding="utf-8-sig") as fh:
        numbered = enumerate(fh, start=1)
        for _ in itertools.islice(numbered, layout.skip):
            pass
        # data rows only: a chunk holds chunk_rows of them and their line numbers
        rows = ((n, ln) for n, ln in numbered if not is_comment(ln))
        for _ in itertools.islice(rows, start_row):
            pass
        row = start_row
        while True:
            block = list(itertools.islice(rows, spec.chunk_rows))
            if not block:
                return
            numbers = [n for n, _ in block]
            lines = [ln if spec.decimal == "." else ln.replace(",", ".") for _, ln in block]
            try:
                data = np.loadtxt(lines, delimiter=d, usecols=usecols, ndmin=2, dtype=float, comments=None)
            except ValueError:
                _locate_bad_cell(spec, [ln for _, ln in block], numbers, header, usecols, d)
                raise  # unreachable: _locate_bad_cell raises
            if data.shape[0] != len([ln for ln in lines if ln.strip()]):
                _locate_bad_cell(spec, [ln for _, ln in block], numbers, header, usecols, d)
            cols = {name: data[:, i] for i, name in enumerate(spec.columns())}
            yield row, cols, lambda k, nums=numbers: f"{spec.path}:{nums[k]}"
            row += len(block)


def _locate_bad_cell(spec, lines, numbers, header, usecols, delimiter):
    for line, raw in zip(numbers, lines):
        cells = next(csv.reader([raw], delimiter=delimiter), [])
        if not cells:
            raise TraceError(f"{spec.path}:{line}: empty line")
        if len(cells) != len(header):
            raise TraceError(f"{spec.path}:{line}: expected {len(header)} cells separated by "
                             f"{_NAMES[delimiter]}, got {len(cells)}")
        for c in usecols:
            cell = cells[c] if spec.decimal == "." else cells[c].replace(",", ".")
            try:
                float(cell)
            except ValueError:
                hint = (" (a decimal comma? give --decimal ,)" if spec.decimal == "." and "," in cells[c]
                        else "")
                raise TraceError(f"{spec.path}:{line}: column '{header[c]}': not a number: {cells[c]!r}{hint}") \
                    from None
    raise TraceError(f"{spec.path}: unreadable rows from line {numbers[0]}")


def _parquet_chunks(spec: TraceSpec):
    try:
        import pyarrow.parquet as pq
    except ImportError:
        raise TraceError(f"{spec.path}: reading Parquet needs pyarrow (pip install 'dobguard[parquet]')") from None
    # pre_buffer (pyarrow's default) grows memory with the file; a bounded read buffer does not.
    pf = pq.ParquetFile(spec.path, pre_buffer=False, buffer_size=1 << 20)
    _column_index(spec, pf.schema_arrow.names, "schema")
    row = 0
    for batch in pf.iter_batches(batch_size=spec.chunk_rows, columns=spec.columns()):
        cols = {}
        for name in spec.columns():
            arr = batch.column(name)
            try:
                cols[name] = arr.to_numpy(zero_copy_only=False).astype(float, copy=False)
            except (TypeError, ValueError):
                raise TraceError(f"{spec.path}: column '{name}' is not numeric ({arr.type})") from None
        yield row, cols, lambda k, r0=row: f"{spec.path}: row {r0 + k}"
        row += batch.num_rows


#: The columns of a bench result (``dobguard run --out``), read as a trace as it is.
BENCH_COLUMNS = {"current_column": "plant.current_ref", "position_column": "plant.position"}


def _column_index(spec: TraceSpec, header: list[str], where: str, delimiter: str | None = None) -> dict[str, int]:
    missing = [c for c in spec.columns() if c not in header]
    defaults = spec.current_column == "current_ref" and spec.position_column == "position"
    if missing and defaults and all(c in header for c in BENCH_COLUMNS.values()):
        for key, column in BENCH_COLUMNS.items():  # a bench result: its plant's signals are the trace
            setattr(spec, key, column)
        missing = [c for c in spec.columns() if c not in header]
    if missing:
        seen = f" (cells separated by {_NAMES[delimiter]}: give --delimiter if that is wrong)" if delimiter else ""
        raise TraceError(f"{spec.path} ({where}): missing column(s) {', '.join(map(repr, missing))}; "
                         f"the file has {', '.join(map(repr, header))}{seen} (map them with --time-column, "
                         f"--current-column, --position-column, or those keys of a --spec TOML)")
    return {name: i for i, name in enumerate(header)}


# ------------------------------------------------------------------ checks and units
class _Checker:
    """Converts units and checks continuity across chunks."""

    def __init__(self, spec: TraceSpec) -> None:
        self.spec = spec
        self.rows = 0
        self.last_time: float | None = None
        self.last_position: float | None = None
        h = spec.sample_time
        # Largest plausible position step: top feed for one sample, with margin.
        self.max_step = 1.5 * MAX_FEED * h

    def convert(self, first_row: int, cols: dict[str, np.ndarray], where) -> TraceChunk:
        s = self.spec
        for name, values in cols.items():
            bad = ~np.isfinite(values)
            if bad.any():
                k = int(np.argmax(bad))
                run = int(np.argmax(~bad[k:])) if (~bad[k:]).any() else int(bad[k:].size)
                raise TraceError(f"{where(k)}: column '{name}': {float(values[k])!r} ({run} non-finite row(s) from here)")
        n = next(iter(cols.values())).size
        if s.time_column:
            t = cols[s.time_column] * TIME_UNITS[s.time_unit]
        else:
            t = (self.rows + np.arange(n)) / s.sample_rate
        cur = cols[s.current_column]
        if s.current_unit == "%":
            cur = cur * (s.rated_current / 100.0)
        elif s.current_unit == "permille":
            cur = cur * (s.rated_current / 1000.0)
        elif s.current_unit == "mA":
            cur = cur / 1000.0
        elif s.current_unit == "Nm":
            cur = cur / s.torque_constant
        big = np.abs(cur) > MAX_CURRENT
        if big.any():
            k = int(np.argmax(big))
            raise TraceError(f"{where(k)}: column '{s.current_column}': a current of {float(cur[k]):.6g} A exceeds "
                             f"what a feed drive gives ({MAX_CURRENT:g} A): check current_unit (now "
                             f"{s.current_unit!r}; a trace in mA: --current-unit mA)")
        pos = cols[s.position_column]
        if s.position_unit == "mm":
            pos = pos / 1000.0
        elif s.position_unit == "counts":
            pos = pos / (s.counts_per_rev / s.lead)  # the same operation an encoder model uses
        elif s.position_unit == "rad":
            pos = pos * (s.lead / (2.0 * math.pi))
        # Time: strictly increasing, at the estimator's sample time.
        t_all = t if self.last_time is None else np.concatenate(([self.last_time], t))
        dt = np.diff(t_all)
        offset = 0 if self.last_time is None else -1
        if dt.size:
            nonpos = dt <= 0
            if nonpos.any():
                k = int(np.argmax(nonpos)) + 1 + offset
                kind = "duplicated" if dt[k - 1 - offset] == 0 else "non-monotonic"
                raise TraceError(f"{where(k)}: column '{s.time_column}': {kind} time stamp {float(t[k])!r}")
            h = s.sample_time
            off = np.abs(dt - h) > s.rate_tolerance * h
            if off.any():
                k = int(np.argmax(off)) + 1 + offset
                step = float(dt[k - 1 - offset])
                what = "gap" if step > 1.5 * h else "sample rate"
                hint = ""
                for factor, unit in ((1000.0, "ms"), (0.001, "s")):
                    # the whole column a thousand times too coarse or fine: the unit, not a gap
                    if unit != s.time_unit and np.all(np.abs(dt - factor * h) <= s.rate_tolerance * factor * h):
                        hint = (f"; every step is {factor:g} times the sample time: a time column in {unit}? "
                                f"set time_unit = '{unit}' (--time-unit {unit})")
                raise TraceError(f"{where(k)}: column '{s.time_column}': {what}: step {float(step):.9g} s, the "
                                 f"estimator runs at {h!r} s ({1 / step:.6g} Hz vs {1 / h:.6g} Hz){hint}")
        p_all = pos if self.last_position is None else np.concatenate(([self.last_position], pos))
        dp = np.abs(np.diff(p_all))
        if dp.size and (dp > self.max_step).any():
            k = int(np.argmax(dp > self.max_step)) + 1 + offset
            raise TraceError(f"{where(k)}: column '{s.position_column}': position jump of {dp[k - 1 - offset]:.6g} m "
                             f"in one sample exceeds what 50 m/min allows ({self.max_step:.3g} m): check "
                             f"position_unit (now {s.position_unit!r})")
        self.last_time, self.last_position = float(t[-1]), float(pos[-1])
        self.rows += n
        return TraceChunk(first_row, t, np.ascontiguousarray(cur), np.ascontiguousarray(pos))
