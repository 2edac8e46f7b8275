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
from typing import Any, Mapping

import numpy as np

from .fmurun import FmuError, FmuInstance
from .scenarios import Scenario, ScenarioError

PLANT_REAL = ("current_ref", "position", "position_true", "velocity_true", "force_collision_true",
              "force_cutting_true", "position_reference")
PLANT_BOOL = ("contact", "tool_broken", "stopped")
EST_REAL = ("force_disturbance", "force_collision", "velocity", "detection_time")
EST_BOOL = ("collision",)  # read as detection_time >= 0: the FMU outputs -1 while no alarm is latched

#: Column names of a bench result (component prefix + the FMUs' variable names).
COLUMNS = (("time",) + tuple(f"plant.{n}" for n in PLANT_REAL + PLANT_BOOL)
           + tuple(f"estimator.{n}" for n in EST_REAL + EST_BOOL))
DTYPE = np.dtype([("time", float)] + [(f"plant.{n}", float) for n in PLANT_REAL]
                 + [(f"plant.{n}", bool) for n in PLANT_BOOL]
                 + [(f"estimator.{n}", float) for n in EST_REAL]
                 + [(f"estimator.{n}", bool) for n in EST_BOOL])

DEFAULT_DIST = Path(__file__).resolve().parent.parent / "dist"


class Bench:
    """The two-FMU collision test bench.

    Parameters
    ----------
    plant_fmu, estimator_fmu : path, optional
        The FMUs (default: ``dist/``).  Missing files raise FileNotFoundError
        naming the path.
    """

    def __init__(self, plant_fmu: str | Path | None = None, estimator_fmu: str | Path | None = None) -> None:
        self.plant = FmuInstance(plant_fmu or DEFAULT_DIST / "BallScrewAxis.fmu", "plant")
        try:
            self.estimator = FmuInstance(estimator_fmu or DEFAULT_DIST / "CollisionEstimator.fmu", "estimator")
        except Exception:
            self.plant.close()
            raise
        p, e = self.plant, self.estimator
        self._vr = (p.vr_array(PLANT_REAL), p.vr_array(PLANT_BOOL), p.vr_array(["stop"]),
                    e.vr_array(["current_ref", "position"]), e.vr_array(EST_REAL))

    def close(self) -> None:
        """Free both instances."""
        self.plant.close()
        self.estimator.close()

    def __enter__(self) -> "Bench":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def run(self, scenario: Scenario, calibration: Mapping[str, Any] | None = None,
            start_time: float = 0.0, progress: bool = False) -> np.ndarray:
        """Run one scenario; returns the structured result (:data:`DTYPE`, n + 1 rows).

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

        Raises
        ------
        ScenarioError
            Inconsistent step sizes, unknown parameters, a bad duration.
        FmuError
            An FMU refused initialization or a step; ``exc.partial`` holds the
            rows computed before.
        """
        h = scenario.sample_time()
        n = scenario.steps()
        plant_start = scenario.plant_parameters()
        est_start = scenario.estimator_parameters(calibration)
        stop_time = start_time + n * h
        self.plant.initialize(plant_start, start_time, stop_time)
        self.estimator.initialize(est_start, start_time, stop_time)
        return self._loop(n, h, start_time, scenario.stop_reaction, progress)

    def _loop(self, n: int, h: float, t0: float, stop_reaction: bool, progress: bool) -> np.ndarray:
        p, e = self.plant, self.estimator
        vr_pr, vr_pb, vr_stop, vr_ein, vr_er = self._vr
        n_pr, n_pb, n_er = len(PLANT_REAL), len(PLANT_BOOL), len(EST_REAL)
        pr, pb = (ctypes.c_double * n_pr)(), (ctypes.c_int * n_pb)()
        er = (ctypes.c_double * n_er)()
        stop_buf = (ctypes.c_int * 1)()
        pc, ec = p.c, e.c
        p_step, e_step = p.raw_do_step, e.raw_do_step
        p_get_r, p_get_b, p_set_b = p.raw_get_real, p.raw_get_boolean, p.raw_set_boolean
        e_set_r, e_get_r = e.raw_set_real, e.raw_get_real
        bar = None
        if progress:
            from tqdm import tqdm
            bar = tqdm(total=n, unit="step", unit_scale=True, leave=False)
        rows = []
        append = rows.append
        stop_state = 0
        k = 0
        try:
            while True:
                t = t0 + k * h
                p_get_r(pc, vr_pr, n_pr, pr)
                p_get_b(pc, vr_pb, n_pb, pb)
                e_set_r(ec, vr_ein, 2, pr)  # current_ref, position are the first two plant reals
                e_get_r(ec, vr_er, n_er, er)
                alarm = er[3] >= 0.0  # detection_time: -1 while no alarm is latched
                append((t, *pr, *pb, *er, alarm))
                if k == n:
                    break
                if stop_reaction and alarm != stop_state:
                    stop_state = stop_buf[0] = alarm
                    p_set_b(pc, vr_stop, 1, stop_buf)
                status = p_step(pc, t, h, 1)
                if status > 1:
                    raise FmuError("fmi2DoStep (plant)", status, p.messages, t)
                status = e_step(ec, t, h, 1)
                if status > 1:
                    raise FmuError("fmi2DoStep (estimator)", status, e.messages, t)
                k += 1
                if bar is not None and k % 8000 == 0:
                    bar.update(8000)
        except FmuError as err:
            err.partial = np.array(rows, dtype=DTYPE)
            raise
        finally:
            if bar is not None:
                bar.close()
        return np.array(rows, dtype=DTYPE)


def run_scenario(scenario: Scenario, calibration: Mapping[str, Any] | None = None,
                 plant_fmu: str | Path | None = None, estimator_fmu: str | Path | None = None) -> np.ndarray:
    """Convenience: build a :class:`Bench`, run one scenario, free it."""
    with Bench(plant_fmu, estimator_fmu) as bench:
        return bench.run(scenario, calibration)


def write_csv(result: np.ndarray, path: str | Path) -> Path:
    """Write a bench result as CSV: header = column names, Booleans as 0/1, full precision."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    names = result.dtype.names
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(names)
        cols = [result[name].astype(int) if result[name].dtype == bool else result[name] for name in names]
        for row in zip(*cols):
            w.writerow([repr(float(v)) if isinstance(v, (float, np.floating)) else int(v) for v in row])
    return path


def read_csv(path: str | Path) -> np.ndarray:
    """Read a CSV written by :func:`write_csv` back into a structured array."""
    with open(path, newline="") as fh:
        header = next(csv.reader(fh))
    if tuple(header) != DTYPE.names:
        raise ValueError(f"{path}: header does not match the bench columns")
    raw = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    out = np.zeros(raw.shape[0], dtype=DTYPE)
    for i, name in enumerate(DTYPE.names):
        out[name] = raw[:, i]
    return out


__all__ = ["Bench", "COLUMNS", "DTYPE", "ScenarioError", "read_csv", "run_scenario", "write_csv"]
