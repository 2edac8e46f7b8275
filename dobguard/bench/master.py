"""Co-simulation master: BallScrewAxis.fmu and CollisionEstimator.fmu through FMPy.

Each FMU is extracted and instantiated once; every run resets and
re-initializes them (about 1.5 ms against 9 ms for a fresh instance).  The
per-step loop uses FMPy's raw ctypes functions with pre-built buffers.

Communication scheme (fixed step h = 0.125 ms, t_k = t0 + k h, never summed)
--------------------------------------------------------------------------
At each communication point t_k the master reads both FMUs' outputs, then
sets the estimator's inputs to the plant's ``current_ref`` and ``position`` of
t_k and (with the stop reaction) the plant's ``stop`` to the estimator's
``collision`` of t_k, then steps both FMUs from t_k to t_k+1 (Jacobi).

Sample alignment: the plant computes ``current_ref[k]`` from ``position[k]``,
the encoder reading at t_k, so the estimator receives a pair belonging to one
instant -- the same pairing as the drive's own servo trace -- and there is no
relative shift between thrust and inertia terms that would bias the estimate
during acceleration (a shift by one sample would add ``Man * jerk * h`` in
the jerk phases).  The estimator publishes the estimate of sample k at t_k+1,
so a result row at t_k holds the plant's sample k and the estimator's estimate
of sample k-1, exactly what an FMI importer reads at t_k; the stop reaction
acts one sample after the detecting sample, as a drive would.  The estimator's
``detection_time`` is the detecting sample's own time.

Result rows are k = 0..n (n + 1 rows, the last at t0 + n h).  Six FMI calls a
step (two reads and a doStep on the plant side, a write, a read and a doStep on
the estimator side): the FMPy/pythonfmu bridge costs about 2 us a call, so the
loop reads what scoring needs and no more (the estimator's ``collision`` is
``detection_time >= 0``, which the FMU guarantees).
"""

from __future__ import annotations

import csv
import ctypes
from pathlib import Path
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np

from ..fmi.fmurun import FmuError, FmuInstance
from .scenarios import Scenario, ScenarioError
from .wiring import (EST_BOOL, EST_REAL, ESTIMATOR_TO_PLANT, PLANT_BOOL, PLANT_REAL, PLANT_TO_ESTIMATOR_BOOL,
                     PLANT_TO_ESTIMATOR_REAL)

#: Column names of a bench result (component prefix + the FMUs' variable names).
COLUMNS = (("time",) + tuple(f"plant.{n}" for n in PLANT_REAL + PLANT_BOOL)
           + tuple(f"estimator.{n}" for n in EST_REAL + EST_BOOL))
DTYPE = np.dtype([("time", float)] + [(f"plant.{n}", float) for n in PLANT_REAL]
                 + [(f"plant.{n}", bool) for n in PLANT_BOOL]
                 + [(f"estimator.{n}", float) for n in EST_REAL]
                 + [(f"estimator.{n}", bool) for n in EST_BOOL])

#: Rows gathered before they go to the result file or the kept columns (bounds the loop's memory).
CHUNK_ROWS = 1 << 14


class Bench:
    """The two-FMU collision test bench.

    Parameters
    ----------
    plant_fmu, estimator_fmu : path, optional
        The FMUs; where not given, those of ``build`` in ``dist/``.  Missing
        files raise FileNotFoundError naming the path.
    build : str, optional
        Which build of both FMUs (see :data:`dobguard.fmi.builds.BUILDS`): ``"native"``
        (C, FMI 2.0), ``"fmi3"`` (C, FMI 3.0) or ``"python"`` (pythonfmu); default
        :func:`dobguard.fmi.builds.default_build` -- native where a C compiler built it.
        Results are bit-identical between builds.
    """

    def __init__(self, plant_fmu: str | Path | None = None, estimator_fmu: str | Path | None = None,
                 build: str | None = None) -> None:
        from ..fmi.builds import DIST, default_build, fmu_paths

        if plant_fmu is None or estimator_fmu is None:
            self.build = build or default_build(DIST)
            default_plant, default_est = fmu_paths(self.build, DIST)
            plant_fmu, estimator_fmu = plant_fmu or default_plant, estimator_fmu or default_est
        else:
            self.build = build
        self.plant = FmuInstance(plant_fmu, "plant")
        try:
            self.estimator = FmuInstance(estimator_fmu, "estimator")
        except Exception:
            self.plant.close()
            raise
        p, e = self.plant, self.estimator
        ((_, stop_in),) = ESTIMATOR_TO_PLANT
        ((_, cut_in),) = PLANT_TO_ESTIMATOR_BOOL
        self._vr = (p.vr_array(PLANT_REAL), p.vr_array(PLANT_BOOL), p.vr_array([stop_in]),
                    e.vr_array([b for _, b in PLANT_TO_ESTIMATOR_REAL]), e.vr_array(EST_REAL), e.vr_array([cut_in]))

    def close(self) -> None:
        """Free both instances."""
        self.plant.close()
        self.estimator.close()

    def runs_bar(self, total: int, desc: str, enabled: bool = True):
        """A tqdm bar over the next ``total`` runs (each :meth:`run` moves it); a context manager.
        ``enabled`` False: no bar."""
        from tqdm import tqdm

        bench = self

        class _Bar:
            def __enter__(self):
                self.bar = tqdm(total=total, desc=desc, unit="run", disable=not enabled, leave=False)
                bench._runs_bar = self.bar
                return self.bar

            def __exit__(self, *exc):
                bench._runs_bar = None
                self.bar.close()

        return _Bar()

    def __enter__(self) -> "Bench":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def run(self, scenario: Scenario, calibration: Mapping[str, Any] | None = None,
            start_time: float = 0.0, progress: bool = False, out: str | Path | None = None,
            columns: Sequence[str] | None = None) -> np.ndarray | "RunSummary":
        """Run one scenario; returns the structured result (:data:`DTYPE`, n + 1 rows).

        Memory stays bounded for a run of any length with ``out`` (rows streamed
        to the file :data:`CHUNK_ROWS` at a time) or ``columns`` (only those kept).

        Parameters
        ----------
        scenario : Scenario
            Start values of both FMUs and the run length.
        calibration : mapping, optional
            Estimator start values from a calibration (thresholds, ...), applied
            before the scenario's own estimator overrides.
        start_time : float
            t0 [s].
        progress : bool
            Show a progress bar (tqdm).
        out : path, optional
            Stream every row to this ``.csv`` or ``.parquet`` file (Parquet needs
            pyarrow) and return a :class:`RunSummary` instead of the rows.
        columns : sequence of str, optional
            Keep only these columns (of :data:`COLUMNS`; ``time`` always) in the
            returned array.

        Raises
        ------
        ScenarioError
            Inconsistent step sizes, unknown parameters, a bad duration, unknown columns.
        FmuError
            An FMU refused initialization or a step; ``exc.partial`` holds the
            rows computed before (the kept columns; with ``out``, the last chunk,
            the rows before it being in the file).
        """
        h = scenario.sample_time()
        n = scenario.steps()
        scenario.estimator_every()  # refuse a bad estimator_step before any FMU call
        keep = _kept_columns(columns)
        plant_start = scenario.plant_parameters()
        est_start = scenario.estimator_parameters(calibration)
        stop_time = start_time + n * h
        sink = _Sink(out, keep)
        kept = False
        try:
            self.plant.initialize(plant_start, start_time, stop_time)
            self.estimator.initialize(est_start, start_time, stop_time)
            self._loop(n, h, start_time, scenario.stop_reaction, progress, sink, scenario.estimator_every())
            kept = True
        except FmuError:
            kept = True  # the rows before the FMU's refusal are a result: they go to the file, named so
            raise
        finally:
            # interrupted (Ctrl-C, any other error): the rows so far stay in the .part file only
            sink.close(complete=kept)
            if getattr(self, "_runs_bar", None) is not None:
                self._runs_bar.update(1)
        return sink.summary(scenario.name) if out is not None else sink.result()

    @staticmethod
    def rerun_estimator(result: np.ndarray, scenario: Scenario,
                        calibration: Mapping[str, Any] | None = None) -> np.ndarray:
        """``result`` (a bench run of ``scenario``) with the estimator's columns those of other estimator
        start values (``calibration``): the run :meth:`run` would give with them, without the plant.

        Where the plant does not hear the estimator (no stop reaction), its columns do not depend on
        the estimator's settings; the estimator's are its core's outputs on the recorded plant columns
        (``current_ref``, ``position``, ``cutting``) with the bench's alignment (row k + 1 holds the
        estimate of sample k, row 0 the initialized outputs).  The estimator's C core where it builds
        (:func:`dobguard.fmi.corelib.offline_estimator`): the FMU's bits, tested equal to the bench
        run's, at a fraction of a bench run's time.

        Raises
        ------
        ScenarioError
            The scenario stops the plant on an alarm, or steps the estimator at another rate than
            the plant: then the plant depends on the estimator, or the samples differ; use :meth:`run`.
        """
        from ..fmi.corelib import offline_estimator

        if scenario.stop_reaction:
            raise ScenarioError(f"scenario '{scenario.name}': the stop reaction makes the plant depend on the "
                                "estimator; run it on the bench")
        if scenario.estimator_every() != 1:
            raise ScenarioError(f"scenario '{scenario.name}': the estimator steps every "
                                f"{scenario.estimator_every()} samples; run it on the bench")
        (cur_name, _), (pos_name, _) = PLANT_TO_ESTIMATOR_REAL
        ((cut_name, _),) = PLANT_TO_ESTIMATOR_BOOL
        params = scenario.estimator_parameters(calibration)
        est = offline_estimator(None, **params)
        t0 = float(result["time"][0])
        est.reset(t0)
        n = len(result) - 1
        res = est.run(result[f"plant.{cur_name}"][:n], result[f"plant.{pos_name}"][:n],
                      cutting=result[f"plant.{cut_name}"][:n])
        out = result.copy()
        first = res.detections[0] if res.detections.size else n
        h = float(est.params.sample_time)
        detection_time = np.full(n, -1.0)
        detection_time[first:] = t0 + float(first) * h  # the core's start + idx * h
        for name, column in (("force_disturbance", res.force_disturbance), ("force_collision", res.force_collision),
                             ("velocity", res.velocity), ("glr_statistic", res.statistic),
                             ("detection_time", detection_time), ("collision", detection_time >= 0.0)):
            out[f"estimator.{name}"][1:] = column
        return out

    def _loop(self, n: int, h: float, t0: float, stop_reaction: bool, progress: bool, sink: "_Sink",
              every: int = 1) -> None:
        from ..fmi.hostloop import usable

        if self._c_usable is None:  # asked once: both instances stay these FMUs for the bench's life
            self._c_usable = usable([self.plant, self.estimator])
        if self._c_usable:
            return self._loop_c(n, h, t0, stop_reaction, progress, sink, every)
        return self._loop_python(n, h, t0, stop_reaction, progress, sink, every)

    _c_usable: bool | None = None

    def _host_loop(self, stop_reaction: bool, every: int):
        """The C loop of this wiring, made once per (stop reaction, estimator step) and instance pair
        (each run resets the same instances, so their handles and value references stay)."""
        from ..fmi.hostloop import HostLoop

        key = (stop_reaction, every, self.plant.c, self.estimator.c)
        loops = self.__dict__.setdefault("_loops", {})
        if key not in loops:
            est_out = {"Real": EST_REAL, **({"Boolean": EST_BOOL} if stop_reaction else {})}
            conns = [(0, a, 1, b) for a, b in PLANT_TO_ESTIMATOR_REAL + PLANT_TO_ESTIMATOR_BOOL]
            if stop_reaction:
                conns += [(1, a, 0, b) for a, b in ESTIMATOR_TO_PLANT]
            loops[key] = HostLoop([self.plant, self.estimator], [{"Real": PLANT_REAL, "Boolean": PLANT_BOOL},
                                                                 est_out], conns, [1, every])
        return loops[key]

    def _loop_c(self, n: int, h: float, t0: float, stop_reaction: bool, progress: bool, sink: "_Sink",
                every: int) -> None:
        """The same steps as :meth:`_loop_python` in :mod:`dobguard.fmi.hostloop`'s C loop (native FMUs):
        the same calls, so the same bits (tested); the estimator's ``collision`` read only where the
        stop reaction passes it on."""
        loop = self._host_loop(stop_reaction, every)
        bar = None
        if progress:
            from tqdm import tqdm
            bar = tqdm(total=n, unit="step", unit_scale=True, leave=False)
        keep = None if sink.writer is not None else sink.keep  # a file gets every column
        try:
            for raw in loop.chunks(n, t0, h, CHUNK_ROWS):
                sink.put_array(_rows_of(raw, keep))
                if bar is not None:
                    bar.update(len(raw))
        except FmuError as err:
            err.partial = sink.select(_rows_of(err.partial))
            raise
        finally:
            if bar is not None:
                bar.close()

    def _loop_python(self, n: int, h: float, t0: float, stop_reaction: bool, progress: bool, sink: "_Sink",
                     every: int = 1) -> None:
        p, e = self.plant, self.estimator
        vr_pr, vr_pb, vr_stop, vr_ein, vr_er, vr_ecut = self._vr
        n_pr, n_pb, n_er = len(PLANT_REAL), len(PLANT_BOOL), len(EST_REAL)
        pr, pb = (ctypes.c_double * n_pr)(), p.bool_array(n_pb)
        er = (ctypes.c_double * n_er)()
        stop_buf, cut_buf = p.bool_array(1), e.bool_array(1)
        i_cut = PLANT_BOOL.index(PLANT_TO_ESTIMATOR_BOOL[0][0])
        n_ein = len(PLANT_TO_ESTIMATOR_REAL)
        pc, ec = p.c, e.c
        p_step, e_step = p.raw_do_step, e.raw_do_step
        p_get_r, p_get_b, p_set_b = p.raw_get_real, p.raw_get_boolean, p.raw_set_boolean
        e_set_r, e_get_r, e_set_b = e.raw_set_real, e.raw_get_real, e.raw_set_boolean
        p_name, e_name = f"fmi{p.fmi_version}DoStep (plant)", f"fmi{e.fmi_version}DoStep (estimator)"
        bar = None
        if progress:
            from tqdm import tqdm
            bar = tqdm(total=n, unit="step", unit_scale=True, leave=False)
        i_det = EST_REAL.index("detection_time")
        h_est = every * h  # the estimator's communication step
        rows: list = []
        append = rows.append
        stop_state = cut_state = False
        k = 0
        try:
            while True:
                t = t0 + k * h
                p_get_r(pc, vr_pr, n_pr, pr)
                p_get_b(pc, vr_pb, n_pb, pb)
                est_point = k % every == 0  # a communication point of the estimator
                if est_point:
                    e_set_r(ec, vr_ein, n_ein, pr)  # the connected plant reals lead PLANT_REAL (wiring)
                    if bool(pb[i_cut]) != cut_state:  # the NC's cutting signal, set when it changes
                        cut_state = cut_buf[0] = bool(pb[i_cut])
                        e_set_b(ec, vr_ecut, 1, cut_buf)
                    e_get_r(ec, vr_er, n_er, er)
                alarm = er[i_det] >= 0.0  # detection_time: -1 while no alarm is latched
                append((t, *pr, *pb, *er, alarm))
                if k == n:
                    break
                if stop_reaction and alarm != stop_state:
                    stop_state = stop_buf[0] = alarm
                    p_set_b(pc, vr_stop, 1, stop_buf)
                status = p_step(pc, t, h, 1)
                if status > 1:
                    raise FmuError(p_name, status, p.messages, t)
                if est_point:
                    status = e_step(ec, t, h_est, 1)
                    if status > 1:
                        raise FmuError(e_name, status, e.messages, t)
                k += 1
                if len(rows) == CHUNK_ROWS:
                    sink.put(rows)
                    rows.clear()
                    if bar is not None:
                        bar.update(CHUNK_ROWS)
        except FmuError as err:
            err.partial = sink.chunk(rows)
            raise
        finally:
            if bar is not None:
                bar.close()
        sink.put(rows)


#: Where each column of the C loop's rows is (time, plant Reals, plant Booleans, estimator Reals).
_RAW_INDEX = {name: i for i, name in enumerate(("time",) + tuple(f"plant.{n}" for n in PLANT_REAL + PLANT_BOOL)
                                              + tuple(f"estimator.{n}" for n in EST_REAL))}


def _rows_of(raw: np.ndarray, keep: Sequence[str] | None = None) -> np.ndarray:
    """The C loop's float rows (time, plant Reals, plant Booleans, estimator Reals[, collision]) as
    :data:`DTYPE` rows, or as the ``keep`` columns alone (``time`` first, as :func:`_kept_columns` gives
    them); ``collision`` is ``detection_time >= 0``, as the Python loop reads it."""
    names = DTYPE.names if keep is None or keep == DTYPE.names else keep
    rows = np.empty(len(raw), dtype=[(k, DTYPE[k]) for k in names] if names is not DTYPE.names else DTYPE)
    for name in names:
        if name == "estimator.collision":
            rows[name] = raw[:, _RAW_INDEX["estimator.detection_time"]] >= 0.0
        else:
            c = _RAW_INDEX[name]
            rows[name] = raw[:, c] if DTYPE[name] != bool else raw[:, c] != 0.0
    return rows


def _kept_columns(columns: Sequence[str] | None) -> tuple[str, ...]:
    if columns is None:
        return DTYPE.names
    unknown = [c for c in columns if c not in DTYPE.names]
    if unknown:
        raise ScenarioError(f"unknown result column(s) {', '.join(unknown)}; known: {', '.join(COLUMNS)}")
    return ("time",) + tuple(c for c in DTYPE.names if c in columns and c != "time")


@dataclass
class RunSummary:
    """What a streamed run leaves in memory: its size, file and the events scoring needs.

    Attributes
    ----------
    scenario : str
    path : Path
        The result file.
    rows : int
        Rows written (n + 1).
    end_time : float
        Time of the last row [s].
    first_contact_time : float or None
        Time of the first row with ``plant.contact`` [s].
    peak_force_collision_true : float
        Largest ``|plant.force_collision_true|`` [N].
    detection_time : float or None
        ``estimator.detection_time`` of the first row with ``estimator.collision`` [s].
    """

    scenario: str
    path: Path
    rows: int = 0
    end_time: float = float("nan")
    first_contact_time: float | None = None
    peak_force_collision_true: float = 0.0
    detection_time: float | None = None

    def update(self, chunk: np.ndarray) -> None:
        """Fold one chunk of full rows in."""
        if chunk.size == 0:
            return
        self.rows += chunk.size
        self.end_time = float(chunk["time"][-1])
        if self.first_contact_time is None and chunk["plant.contact"].any():
            self.first_contact_time = float(chunk["time"][np.argmax(chunk["plant.contact"])])
        self.peak_force_collision_true = max(self.peak_force_collision_true,
                                             float(np.abs(chunk["plant.force_collision_true"]).max()))
        if self.detection_time is None and chunk["estimator.collision"].any():
            self.detection_time = float(chunk["estimator.detection_time"][np.argmax(chunk["estimator.collision"])])


class _Sink:
    """Where the loop's rows go: a result file (streamed) and/or the kept columns."""

    def __init__(self, out: str | Path | None, keep: tuple[str, ...]) -> None:
        self.keep = keep
        self.path = None if out is None else Path(out)
        self.parts: list[np.ndarray] = []
        self.writer = None
        self.track = RunSummary("", self.path) if self.path is not None else None
        if self.path is not None:
            self.writer = ResultWriter(self.path)

    def chunk(self, rows: list) -> np.ndarray:
        return self.select(np.array(rows, dtype=DTYPE))

    def select(self, full: np.ndarray) -> np.ndarray:
        """Full rows (:data:`DTYPE`) as the kept columns."""
        return full if self.keep == DTYPE.names else _select(full, self.keep)

    def put(self, rows: list) -> None:
        if rows:
            self.put_array(np.array(rows, dtype=DTYPE))

    def put_array(self, full: np.ndarray) -> None:
        """Full rows (:data:`DTYPE`), or rows of the kept columns already, to the file or the kept columns."""
        if not full.size:
            return
        if self.writer is not None:
            self.writer.write(full)
            self.track.update(full)
        else:
            self.parts.append(full if full.dtype.names == self.keep else _select(full, self.keep))

    def close(self, complete: bool = True) -> None:
        if self.writer is not None:
            self.writer.close(complete)

    def result(self) -> np.ndarray:
        dtype = DTYPE if self.keep == DTYPE.names else _select(np.zeros(0, DTYPE), self.keep).dtype
        if len(self.parts) == 1:
            return self.parts[0]
        return np.concatenate(self.parts) if self.parts else np.zeros(0, dtype)

    def summary(self, scenario: str) -> RunSummary:
        self.track.scenario = scenario
        return self.track


def _select(full: np.ndarray, keep: tuple[str, ...]) -> np.ndarray:
    out = np.empty(full.size, dtype=[(k, full.dtype[k]) for k in keep])
    for k in keep:
        out[k] = full[k]
    return out


class ResultWriter:
    """Streams bench rows to a ``.csv`` or ``.parquet`` file, a chunk at a time.

    CSV: header = column names, Booleans as 0/1, every float in its shortest
    round-trip text (pyarrow's writer where installed, else the csv module).
    Parquet: one row group per chunk, no dictionary encoding.  The rows go to
    ``.NAME.part`` beside the file, renamed to the file's name by ``close()``: a run
    that is interrupted leaves no truncated file under the name asked for.

    Raises
    ------
    ValueError
        A suffix other than ``.csv``, ``.parquet`` or ``.pq``; Parquet without pyarrow.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        suffix = self.path.suffix.lower()
        if suffix not in (".csv", ".parquet", ".pq"):
            raise ValueError(f"{self.path}: a result file is .csv or .parquet, not {suffix or 'without a suffix'!r}")
        self.kind = "parquet" if suffix in (".parquet", ".pq") else "csv"
        try:
            import pyarrow  # noqa: F401
            self.arrow = True
        except ImportError:
            if self.kind == "parquet":
                raise ValueError(f"{self.path}: writing Parquet needs pyarrow: python -m pip install "
                                 f"'dobguard[parquet]' (or write .csv)") from None
            self.arrow = False
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.part = self.path.with_name(f".{self.path.name}.part")
        self._writer = None
        self._fh = None

    def write(self, chunk: np.ndarray) -> None:
        """Append one structured chunk (:data:`DTYPE`)."""
        if self.arrow:
            import pyarrow as pa

            table = pa.table({n: (chunk[n].astype(np.int8) if self.kind == "csv" and chunk.dtype[n] == bool
                                  else chunk[n]) for n in chunk.dtype.names})
            if self._writer is None:
                if self.kind == "parquet":
                    import pyarrow.parquet as pq
                    self._writer = pq.ParquetWriter(self.part, table.schema, use_dictionary=False)
                else:
                    import pyarrow.csv as pacsv
                    # The header as the csv module writes it (pyarrow would quote the names).
                    self._fh = open(self.part, "wb")
                    self._fh.write((",".join(table.column_names) + "\r\n").encode())
                    self._writer = pacsv.CSVWriter(self._fh, table.schema, write_options=pacsv.WriteOptions(
                        include_header=False, quoting_style="none"))
            self._writer.write_table(table)
            return
        if self._fh is None:
            self._fh = open(self.part, "w", newline="")
            self._csv = csv.writer(self._fh)
            self._csv.writerow(chunk.dtype.names)
        cols = [chunk[n].astype(int).tolist() if chunk.dtype[n] == bool else chunk[n].tolist()
                for n in chunk.dtype.names]
        self._csv.writerows(zip(*cols))

    def close(self, complete: bool = True) -> None:
        """Finish the file: renamed to its name, or (``complete`` False: an interrupted run) left as
        ``.NAME.part`` with the rows so far."""
        if self._writer is not None:
            self._writer.close()
            self._writer = None
        if self._fh is not None:
            self._fh.close()
            self._fh = None
        if complete and self.part.exists():
            self.part.replace(self.path)


def run_scenario(scenario: Scenario, calibration: Mapping[str, Any] | None = None,
                 plant_fmu: str | Path | None = None, estimator_fmu: str | Path | None = None,
                 build: str | None = None) -> np.ndarray:
    """Convenience: build a :class:`Bench`, run one scenario, free it."""
    with Bench(plant_fmu, estimator_fmu, build) as bench:
        return bench.run(scenario, calibration)


def write_csv(result: np.ndarray, path: str | Path) -> Path:
    """Write a bench result as CSV: header = column names, Booleans as 0/1, shortest round-trip floats."""
    writer = ResultWriter(Path(path).with_suffix(".csv") if Path(path).suffix.lower() != ".csv" else path)
    try:
        writer.write(result)
    finally:
        writer.close()
    return writer.path


def read_csv(path: str | Path) -> np.ndarray:
    """Read a CSV written by :func:`write_csv` (or streamed by :meth:`Bench.run`) into a structured array."""
    with open(path, newline="") as fh:
        header = next(csv.reader(fh))
    if tuple(header) != DTYPE.names:
        raise ValueError(f"{path}: header does not match the bench columns")
    raw = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    out = np.zeros(raw.shape[0], dtype=DTYPE)
    for i, name in enumerate(DTYPE.names):
        out[name] = raw[:, i]
    return out


def read_result(path: str | Path) -> np.ndarray:
    """Read a bench result file, ``.csv`` or ``.parquet``, into a structured array (:data:`DTYPE`)."""
    path = Path(path)
    if path.suffix.lower() not in (".parquet", ".pq"):
        return read_csv(path)
    import pyarrow.parquet as pq

    table = pq.read_table(path, pre_buffer=False)
    if tuple(table.column_names) != DTYPE.names:
        raise ValueError(f"{path}: columns do not match the bench columns")
    out = np.zeros(table.num_rows, dtype=DTYPE)
    for name in DTYPE.names:
        out[name] = table.column(name).to_numpy()
    return out


__all__ = ["Bench", "COLUMNS", "DTYPE", "ResultWriter", "RunSummary", "ScenarioError", "read_csv", "read_result",
           "run_scenario", "write_csv"]
