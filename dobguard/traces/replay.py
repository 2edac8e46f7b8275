r"""Replay logged servo traces through the estimator, and identify the nominal model from them.

Replay streams a trace (:mod:`dobguard.traces.reader`) through the estimator's
vectorized path chunk by chunk -- one estimator state carried across chunks, so
the result equals one pass over the whole trace and the memory stays bounded --
writing the estimates incrementally (Parquet or CSV) and collecting the
detections.  With ``use_fmu`` the same samples go through
``CollisionEstimator.fmu`` instead (identical results; 80 k rows/s).

Identification fits eq. (8) with every term through the estimator's own
second-order low-pass (the same Tustin filters at the same cutoff):

.. math::  \mathrm{LPF}^2(k_f I) = M_{an}\,\mathrm{LPF}^2(s^2 z) + D_{an}\,\mathrm{LPF}^2(s z)
           + C_{an}\,\mathrm{LPF}^2(\mathrm{sgn}\,\dot z) + F_g

by least squares over the samples where the estimator's velocity exceeds
``min_speed``.  The acceleration channel is the estimator's inertia channel
itself.  (Fitting against the estimator's once-filtered velocity instead would
leak the lag mismatch ``-D a / g`` into the mass and smear the Coulomb step at
reversals: a few per cent of bias.)  Confidence
intervals (95 %) use the normal equations with the residual variance inflated
by the residual's autocorrelation (effective sample size ``N (1-r)/(1+r)``
from its lag-1 correlation ``r``).
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from .reader import TraceSpec, iter_trace

OUTPUT_COLUMNS = ("time", "current_ref", "position", "force_disturbance", "force_collision", "velocity", "collision")


@dataclass
class Detection:
    """One detection: the detecting sample's time and the peak |F_col^| of its exceedance run."""

    time: float
    row: int
    peak_force: float


@dataclass
class ReplayResult:
    """Summary of :func:`replay` (the samples are in the output file)."""

    rows: int
    duration: float
    detections: list[Detection]
    output: str | None
    parameters: dict


class _Writer:
    """Incremental result writer: Parquet (pyarrow) or CSV, by the file suffix.

    The file is created with the first chunk: a trace refused before any sample
    (missing, bad header) leaves no empty result behind.
    """

    def __init__(self, path: Path | None) -> None:
        self.path, self._pq, self._fh = path, None, None
        if path is not None and path.suffix.lower() in (".parquet", ".pq"):
            import pyarrow  # noqa: F401  (missing pyarrow is said before any work)

    def _open(self) -> None:
        path = self.path
        path.parent.mkdir(parents=True, exist_ok=True)
        if path.suffix.lower() in (".parquet", ".pq"):
            import pyarrow as pa
            import pyarrow.parquet as pq
            self._pa = pa
            # Dictionary encoding of float samples only costs time (5x slower writes).
            self._pq = pq.ParquetWriter(path, pa.schema([(c, pa.bool_() if c == "collision" else pa.float64())
                                                        for c in OUTPUT_COLUMNS]), use_dictionary=False)
        else:
            self._fh = open(path, "w")
            self._fh.write(",".join(OUTPUT_COLUMNS) + "\n")

    def write(self, cols: dict[str, np.ndarray]) -> None:
        if self.path is not None and self._pq is None and self._fh is None:
            self._open()
        if self._pq is not None:
            self._pq.write_table(self._pa.table({c: cols[c] for c in OUTPUT_COLUMNS}))
        elif self._fh is not None:
            data = np.column_stack([cols[c].astype(float) for c in OUTPUT_COLUMNS])
            np.savetxt(self._fh, data, delimiter=",", fmt=["%.17g"] * 6 + ["%d"])

    def close(self) -> None:
        if self._pq is not None:
            self._pq.close()
        if self._fh is not None:
            self._fh.close()


def replay(spec: TraceSpec, output: str | Path | None = None, parameters: Mapping[str, Any] | None = None,
           preset: str = "x", use_fmu: bool = False, fmu_path: str | Path | None = None) -> ReplayResult:
    """Run a trace through the estimator; write the estimates; return the detections.

    Parameters
    ----------
    spec : TraceSpec
        The trace and its columns/units.
    output : path, optional
        Result file (``.parquet`` or CSV); None writes nothing.
    parameters : mapping, optional
        Estimator parameters (e.g. from ``dobguard calibrate``/``identify``), over ``preset``.
    preset : str
        Nominal axis model (``"x"``, ``"z"``).
    use_fmu : bool
        Run ``CollisionEstimator.fmu`` through FMPy instead of the core (the
        whole trace in memory).
    fmu_path : path, optional
        The FMU (default ``dist/``, built if missing).

    Raises
    ------
    TraceError
        A malformed trace; what was written before the bad chunk stays in the output.
    """
    from collision_estimator import CollisionEstimator

    params = dict(parameters or {})
    params.setdefault("sample_time", spec.sample_time)
    est = CollisionEstimator(preset=preset, **params)
    writer = _Writer(Path(output) if output else None)
    detections: list[Detection] = []
    open_run: Detection | None = None
    rows, t_first, t_last = 0, None, None
    try:
        chunks = [_read_all(spec)] if use_fmu else iter_trace(spec)
        for chunk in chunks:
            if use_fmu:
                out = _fmu_outputs(chunk, est, params, preset, fmu_path)
            else:
                r = est.run(chunk.current_ref, chunk.position)
                out = {"force_disturbance": r.force_disturbance, "force_collision": r.force_collision,
                       "velocity": r.velocity, "collision": r.collision, "exceeding": r.exceeding,
                       "detections": r.detections - r.first_index}
            cols = {"time": chunk.time, "current_ref": chunk.current_ref, "position": chunk.position, **out}
            writer.write(cols)
            open_run = _collect(detections, open_run, chunk, out)
            rows += chunk.time.size
            t_first = chunk.time[0] if t_first is None else t_first
            t_last = chunk.time[-1]
    finally:
        writer.close()
    return ReplayResult(rows=rows, duration=float(t_last - t_first + spec.sample_time) if rows else 0.0,
                        detections=detections, output=str(output) if output else None,
                        parameters=est.params.as_dict())


def _collect(detections, open_run, chunk, out):
    """Detections with the peak |F_col^| of their exceedance run (runs may span chunks)."""
    f, exc = np.abs(out["force_collision"]), out["exceeding"]
    n = exc.size
    # Exceedance runs of this chunk as [start, end) pairs.
    edges = np.diff(np.concatenate(([0], exc.astype(np.int8), [0])))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    if open_run is not None:  # a run continuing from the previous chunk
        if starts.size and starts[0] == 0:
            open_run.peak_force = max(open_run.peak_force, float(f[:ends[0]].max()))
            if ends[0] < n:
                open_run = None
        else:
            open_run = None
    for k in out["detections"]:
        k = int(k)
        j = int(np.searchsorted(starts, k, side="right")) - 1
        a, b = (starts[j], ends[j]) if j >= 0 and ends[j] > k else (k, k + 1)
        d = Detection(time=float(chunk.time[k]), row=chunk.first_row + k, peak_force=float(f[a:b].max()))
        detections.append(d)
        if b == n:
            open_run = d
    return open_run


def _read_all(spec: TraceSpec):
    from .reader import TraceChunk, read_trace

    tr = read_trace(spec)
    return TraceChunk(0, tr["time"], tr["current_ref"], tr["position"])


def _fmu_outputs(chunk, est, params, preset, fmu_path):
    from collision_estimator.variables import PRESETS

    from ..fmi.builds import DIST
    from ..build import ensure_built
    from ..fmi.fmurun import FmuInstance, run_estimator_fmu

    if fmu_path is None:
        ensure_built(DIST)
        fmu_path = DIST / "CollisionEstimator.fmu"
    fmu = FmuInstance(fmu_path, "replay")
    try:
        res = run_estimator_fmu(fmu, chunk.current_ref, chunk.position, parameters={**PRESETS[preset], **params},
                                start_time=float(chunk.time[0]))
    finally:
        fmu.close()
    # The FMU publishes sample k's estimate after doStep k: row k holds sample k.
    det = np.flatnonzero(np.diff(np.concatenate(([0], res["detection_count"]))) > 0)
    exceeding = res["exceeding"]
    return {"force_disturbance": res["force_disturbance"], "force_collision": res["force_collision"],
            "velocity": res["velocity"], "collision": res["collision"], "exceeding": exceeding, "detections": det}


# ------------------------------------------------------------------ identification
@dataclass
class Identification:
    """Result of :func:`identify`; ``parameters()`` are estimator start values."""

    mass_total: float
    damping: float
    coulomb: float
    force_gravity: float
    ci95: dict[str, float]
    residual_std: float
    samples: int
    samples_used: int
    residual_lag1: float
    mass_stage: float
    velocity_sign_correlation: float
    torque_constant: float = 0.8
    lead: float = 0.016
    warnings: list[str] = field(default_factory=list)

    def parameters(self) -> dict[str, float]:
        """Estimator start values (``gravity`` = ``force_gravity / mass_stage``), with the torque
        constant and lead the fit assumed: the masses and forces scale with ``torque_constant / lead``."""
        return {"mass_total": self.mass_total, "damping": self.damping, "coulomb": self.coulomb,
                "mass_stage": self.mass_stage, "gravity": self.force_gravity / self.mass_stage,
                "torque_constant": self.torque_constant, "lead": self.lead}

    def save(self, path: str | Path) -> Path:
        """JSON ``{"parameters": {...}, "identification": {...}}`` (read by ``load_parameters``)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps({"parameters": self.parameters(), "identification": asdict(self)}, indent=1))
        return path


class _Lowpass:
    """The estimator's Tustin low-pass g/(s+g) as a stateful lfilter (primed at steady state)."""

    def __init__(self, est) -> None:
        a, b = est.coef.alpha, est.coef.beta
        self.num, self.den, self.ab = np.array([a, a]), np.array([1.0, b]), a - b
        self.zi = None

    def __call__(self, x: np.ndarray) -> np.ndarray:
        from scipy.signal import lfilter

        if self.zi is None:
            self.zi = np.array([self.ab * x[0]])
        y, self.zi = lfilter(self.num, self.den, x, zi=self.zi)
        return y


class _Regressors:
    """Target and regressors of eq. (8), all through the estimator's filters, chunk by chunk.

    ``y = LPF^2(kf I)``; ``a = LPF^2(s^2 z)`` (the estimator's inertia channel),
    ``v = LPF(v^) = LPF^2(s z)``, ``sgn = LPF^2(sgn dz)`` and 1: every term passes the
    same second-order low-pass, so the fit has no lag mismatch between them.
    """

    def __init__(self, est) -> None:
        self.est = est
        self.lp = [_Lowpass(est) for _ in range(5)]
        self.z_prev = None

    def __call__(self, chunk) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        est = self.est
        r = est.run(chunk.current_ref, chunk.position)
        y = self.lp[1](self.lp[0](est.coef.thrust_gain * chunk.current_ref))
        acc = (y - r.force_disturbance) / est.params.mass_total  # LPF^2(s^2 z)
        v = self.lp[2](r.velocity)
        z = chunk.position
        dz = np.diff(z, prepend=z[0] if self.z_prev is None else self.z_prev)
        self.z_prev = float(z[-1])
        sgn = self.lp[4](self.lp[3](np.sign(dz)))
        return y, np.column_stack([acc, v, sgn, np.ones_like(v)]), r.velocity


def identify(spec: TraceSpec, preset: str = "x", mass_stage: float | None = None, min_speed: float = 0.005,
             settle: float = 0.01, torque_constant: float | None = None, lead: float | None = None) -> Identification:
    """Least-squares fit of Man, Dan, Can and the constant (gravity) force from a trace.

    Two passes over the file (normal equations, then the residual), bounded memory.

    Parameters
    ----------
    spec : TraceSpec
        The trace: idle or reciprocating motion, with accelerations and both
        velocity signs for all parameters to be determined.
    preset : str
        Axis preset for the filter settings (cutoff, lead, torque constant) and
        the default stage mass.
    mass_stage : float, optional
        Stage mass [kg] to turn the constant force into ``gravity`` (default: the preset's).
    min_speed : float
        Samples with |v^| below this [m/s] are left out (sgn is ill-defined there).
    settle : float
        Time [s] left out at the start (filter priming).
    torque_constant, lead : float, optional
        The motor's torque constant [N.m/A] and the screw lead [m] that turn the
        current into force (default: the preset's, Kt = 0.8 N.m/A ASSUMED): the fit is
        of force = 2 pi Kt / l * current, so the identified masses and forces scale with
        them; they are recorded in the result.
    """
    from collision_estimator import CollisionEstimator
    from collision_estimator.variables import PRESETS

    names = ("mass_total", "damping", "coulomb", "force_gravity")
    xtx, xty, yty = np.zeros((4, 4)), np.zeros(4), 0.0
    n_total = n_used = 0
    signs = set()
    skip = int(round(settle / spec.sample_time))
    gains = {"sample_time": spec.sample_time}
    gains.update({k: v for k, v in (("torque_constant", torque_constant), ("lead", lead)) if v is not None})
    used = CollisionEstimator(preset=preset, **gains).params

    def passes():
        regress = _Regressors(CollisionEstimator(preset=preset, **gains))
        row = 0
        for chunk in iter_trace(spec):
            y, x, v_hat = regress(chunk)
            keep = np.abs(v_hat) > min_speed
            keep[: max(0, skip - row)] = False
            row += y.size
            yield y[keep], x[keep], y.size

    for y, x, n in passes():
        xtx += x.T @ x
        xty += x.T @ y
        yty += float(y @ y)
        n_total += n
        n_used += y.size
        signs.update(np.unique(np.sign(x[:, 1])).tolist())
    warnings = []
    active = [0, 1, 2, 3]
    if signs != {-1.0, 1.0}:
        warnings.append("no velocity reversal in the trace: Coulomb friction and the constant (gravity) force "
                        "cannot be told apart; the constant force is taken as 0 (horizontal axis)")
        active = [0, 1, 2]
    if n_used < 100:
        raise ValueError(f"{spec.path}: only {n_used} samples faster than {min_speed} m/s: nothing to identify")
    # Viscous and Coulomb friction separate only if |v| varies: their regressors'
    # correlation over the used samples (from the normal equations).
    n_ = xtx[3, 3]
    m_v, m_s = xtx[1, 3] / n_, xtx[2, 3] / n_
    cov_vs = xtx[1, 2] / n_ - m_v * m_s
    var_v, var_s = xtx[1, 1] / n_ - m_v ** 2, xtx[2, 2] / n_ - m_s ** 2
    corr_vs = cov_vs / math.sqrt(var_v * var_s) if var_v > 0 and var_s > 0 else 1.0
    if abs(corr_vs) > 0.98:
        warnings.append(f"velocity and its sign are nearly collinear in this trace (correlation {corr_vs:.3f}): "
                        f"damping and coulomb trade off; use a trace with several feed rates")
    sub = xtx[np.ix_(active, active)]
    beta_a = np.linalg.solve(sub, xty[active])
    beta = np.zeros(4)
    beta[active] = beta_a
    # Second pass: the residual (the estimate of F_col) and its lag-1 autocorrelation.
    ss = lag = 0.0
    prev_last = None
    for y, x, _ in passes():
        e = y - x @ beta
        ss += float(e @ e)
        lag += float(e[1:] @ e[:-1]) + (prev_last * e[0] if prev_last is not None and e.size else 0.0)
        prev_last = float(e[-1]) if e.size else prev_last
    dof = max(n_used - len(active), 1)
    sigma2 = ss / dof
    r1 = min(max(lag / ss if ss > 0 else 0.0, 0.0), 0.9999)
    inflation = (1 + r1) / (1 - r1)  # variance of the mean of an AR(1) residual
    cov = np.linalg.inv(sub) * sigma2 * inflation
    ci = {names[j]: 1.96 * math.sqrt(max(cov[i, i], 0.0)) for i, j in enumerate(active)}
    for i, j in enumerate(active):
        # The constant force may well be ~0 (horizontal axis): judge it on the friction's scale.
        scale = max(abs(beta[j]), abs(beta[2])) if j == 3 else abs(beta[j])
        if ci[names[j]] > 0.25 * scale:
            warnings.append(f"{names[j]} is poorly determined by this trace: {beta[j]:.4g} +- {ci[names[j]]:.3g} "
                            f"(95 %); a trace with more acceleration/velocity variation is needed")
    ms = mass_stage if mass_stage is not None else PRESETS[preset]["mass_stage"]
    return Identification(mass_total=float(beta[0]), damping=float(beta[1]), coulomb=float(beta[2]),
                          force_gravity=float(beta[3]), ci95=ci, residual_std=math.sqrt(sigma2),
                          samples=n_total, samples_used=n_used, residual_lag1=r1, mass_stage=float(ms),
                          velocity_sign_correlation=float(corr_vs), torque_constant=float(used.torque_constant),
                          lead=float(used.lead), warnings=warnings)


def plot_replay(result_file: str | Path, result, png: str | Path, max_points: int = 200_000) -> Path:
    """Plot a replay's result file: F_col^ with the thresholds and the detections (decimated)."""
    from ..plotting import pyplot

    plt = pyplot()
    path = Path(result_file)
    if path.suffix.lower() in (".parquet", ".pq"):
        import pyarrow.parquet as pq
        table = pq.read_table(path, columns=["time", "force_collision"])
        t, f = table.column("time").to_numpy(), table.column("force_collision").to_numpy()
    else:
        data = np.loadtxt(path, delimiter=",", skiprows=1, usecols=(0, 4), ndmin=2)
        t, f = data[:, 0], data[:, 1]
    step = max(1, t.size // max_points)
    fig, ax = plt.subplots(figsize=(9, 3.6))
    ax.plot(t[::step], f[::step], lw=0.6, label="estimated F_col")
    p = result.parameters
    ax.axhline(p["threshold"], color="tab:red", ls="--", lw=1, label=f"threshold {p['threshold']:.1f} N")
    ax.axhline(p["threshold_lower"], color="tab:red", ls=":", lw=1, label=f"lower {p['threshold_lower']:.1f} N")
    for i, d in enumerate(result.detections):
        ax.axvline(d.time, color="tab:green", lw=1,
                   label=f"detection ({len(result.detections)})" if i == 0 else None)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("force [N]")
    ax.set_title(f"{path.name}: {len(result.detections)} detection(s)", fontsize=9)
    ax.legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    png = Path(png)
    fig.savefig(png, dpi=110)
    plt.close(fig)
    return png
