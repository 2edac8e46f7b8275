r"""Calibration of the detectors to a false-alarm budget (alarms per hour of idle feeding).

The paper sets mu +- 5 sigma and argues from independent samples; on this axis
that gives a few alarms per hour (see :mod:`dobguard.detection.calibration`).  Here a
budget -- by default one alarm per 1000 hours -- sets the thresholds instead.

Detector 1 (the whitened GLR bank of :mod:`collision_estimator.core`)
-----------------------------------------------------------------------
1. **Whitening**: an AR model of order ``order`` (default 12) is fitted by least
   squares to idle F_col^ at cruise (mean removed): ``whiten_1..order``,
   ``glr_mean``, ``glr_sigma`` (the innovation's standard deviation).  Its
   residuals are checked white on *other* idle data (lags 1..10).
2. **Threshold** (the stated method): for a stationary Gaussian process the
   rate of upcrossings of a level u falls as phi(u) times a slowly varying factor
   (Rice); for the maximum over a finite bank of such processes the same holds
   with a factor that is a power of u.  So the alarm rate of the bank is modelled
   as

   .. math::  \lambda(u) = \exp(c_0 + c_1 \ln u - u^2/2)\ \text{per hour}

   and c_0, c_1 are fitted (weighted least squares on log counts, weights = the
   counts) to alarms counted at low levels (``FIT_LEVELS``, 3.5 to 4.5 sigma,
   where they are hundreds to thousands per hour) on a long idle run of the fast
   path (:class:`dobguard.detection.fastpath.FastIdle`).  ``glr_threshold`` solves
   lambda(u) = budget.
3. **Validation**: on an independent idle run (another seed), alarms are counted
   at ``CHECK_LEVELS`` (above the fit's levels) and compared with lambda(u);
   the result records each ratio.  The innovations' tails are a little lighter
   than Gaussian (kurtosis ~2.75 on x), so the extrapolation errs on the safe
   side: fewer alarms than predicted.

The paper's rule at the budget: the factor k for which the Gaussian-orthant
prediction of :func:`dobguard.detection.calibration.false_alarms_per_hour` (measured
autocorrelation) equals the budget.

An alarm is the first sample of a run beyond u on the side the estimator tests
(one-sided by the direction of motion, :func:`directional`), as it counts
detections; ``settle`` seconds at the start of each run are
skipped.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from .calibration import SECONDS_PER_HOUR, autocorrelation, false_alarms_per_hour

#: One false alarm per 1000 hours of idle feeding.
DEFAULT_BUDGET = 1e-3
#: Levels [innovation sigmas] of the tail fit and of the independent check.
FIT_LEVELS = (3.5, 3.75, 4.0, 4.25, 4.5)
CHECK_LEVELS = (4.75, 5.0, 5.25, 5.5)
#: Half-width of the Coulomb term's linear zone written with detector 1 [m/s]:
#: 2.4 % of the 50 m/min feed; starts and stops then raise nothing (tested).
DEFAULT_DEADBAND = 0.02
#: Rows of the whitening fit's design matrix a QR step takes.
WHITEN_BLOCK = 1 << 14
#: Samples per call of the C path (a few seconds each: the bar moves, Ctrl-C is heard).
C_CHUNK = 1 << 23


class BudgetError(ValueError):
    """A budget calibration cannot be done as asked; the message says why."""


def fit_whitening(segments: Iterable[np.ndarray], order: int = 12) -> tuple[float, list[float], float]:
    """Least-squares AR fit of idle estimates: ``(mean, [a_1..a_16], innovation sigma)``.

    Parameters
    ----------
    segments : iterable of array_like
        Idle F_col^ [N], each a run of successive samples (lags never cross
        segments).
    order : int
        AR order, 1 to 16 (the estimator's slots); the rest are zero.

    Returns
    -------
    mean : float
        [N], over all samples.
    coefficients : list of float
        16 values, ``e[k] = x[k] - sum_i a_i x[k-i]``.
    sigma : float
        Standard deviation of e [N].
    """
    from collision_estimator.variables import WHITEN_ORDER

    if not 1 <= order <= WHITEN_ORDER:
        raise BudgetError(f"whitening order must be 1..{WHITEN_ORDER}, got {order}")
    segs = [np.asarray(s, dtype=float) for s in segments]
    segs = [s for s in segs if s.size > 10 * order]
    total = sum(s.size for s in segs)
    if total < 1000 * order:
        raise BudgetError(f"the whitening fit needs at least {1000 * order} idle samples, got {total}")
    mean = float(np.concatenate(segs).mean())
    # least squares by QR a block of rows at a time: the triangle of [X | t] carried on, so memory stays
    # at a block (a 5-minute fit's design matrix alone would be 230 MB); the residuals' mean from the
    # column sums, for np.std's definition of sigma
    from scipy.linalg import solve_triangular
    from threadpoolctl import threadpool_limits

    sums = np.zeros(order + 1)
    with threadpool_limits(limits=1, user_api="blas"):  # small QRs: BLAS threads only spin
        r = _qr_rows(segs, mean, order, np.zeros((0, order + 1)), sums)
    n = sum(s.size - order for s in segs)

    a = solve_triangular(r[:order, :order], r[:order, order])
    rss = float(r[order, order]) ** 2  # |t - X a|^2
    e_mean = (sums[order] - sums[:order] @ a) / n
    sigma = math.sqrt(max(rss / n - e_mean * e_mean, 0.0))
    return mean, [float(v) for v in a] + [0.0] * (WHITEN_ORDER - order), sigma


def _qr_rows(segs, mean, order, r, sums):
    """The triangle of [X | t] (lags 1..order, target) over ``segs``, a block of rows at a time; the
    columns' sums added into ``sums``."""
    for s in segs:
        y = s - mean
        for start in range(order, y.size, WHITEN_BLOCK):
            stop = min(y.size, start + WHITEN_BLOCK)
            block = np.column_stack([y[start - i:stop - i] for i in range(1, order + 1)] + [y[start:stop]])
            r = np.linalg.qr(np.vstack([r, block]), mode="r")
            sums += block.sum(axis=0)
    return r


def residuals(values: np.ndarray, mean: float, coefficients: Sequence[float]) -> np.ndarray:
    """Whitening residuals e[k] of one segment (its first 16 samples dropped: no history)."""
    from scipy.signal import lfilter

    e = lfilter(np.r_[1.0, -np.asarray(coefficients, dtype=float)], [1.0], np.asarray(values, dtype=float) - mean)
    return e[len(coefficients):]


def directional(statistic: np.ndarray, velocity: np.ndarray, deadband: float) -> np.ndarray:
    """The statistic as detector 1 tests it: T moving in +, -T moving in -, |T| near rest.

    ``directional(...) > u`` is the estimator's exceedance at threshold u.
    """
    t = np.asarray(statistic, dtype=float)
    v = np.asarray(velocity, dtype=float)
    return np.where(v > deadband, t, np.where(v < -deadband, -t, np.abs(t)))


class UpcrossingCounter:
    """Alarms (starts of runs of ``statistic > u``) at several levels, fed chunk by chunk."""

    def __init__(self, levels: Sequence[float]) -> None:
        self.levels = tuple(float(u) for u in levels)
        self.counts = [0] * len(self.levels)
        self._above = [False] * len(self.levels)
        self.samples = 0
        self.rule_counts: dict[str, int] = {}
        #: the estimator's own detections over the counted samples
        self.detections = 0

    def add(self, statistic: np.ndarray) -> None:
        """Count the run starts in the next chunk (a run continuing across chunks counts once)."""
        a = np.asarray(statistic, dtype=float)
        if a.size == 0:
            return
        for i, u in enumerate(self.levels):
            beyond = a > u
            starts = int(np.count_nonzero(beyond[1:] & ~beyond[:-1])) + int(beyond[0] and not self._above[i])
            self.counts[i] += starts
            self._above[i] = bool(beyond[-1])
        self.samples += a.size


class RuleCounter:
    """Detections of the paper's rule (runs beyond ``upper`` or below ``lower`` reaching ``consecutive``
    samples, each side), fed chunk by chunk: a run continuing across chunks counts once, when it
    reaches the count (:func:`dobguard.detection.calibration.count_detections` over the whole run)."""

    def __init__(self, upper: float, lower: float, consecutive: int) -> None:
        self.upper, self.lower, self.consecutive = float(upper), float(lower), int(consecutive)
        self.count = 0
        self._runs = [0, 0]  # the runs beyond upper and below lower at the last sample

    def add(self, values: np.ndarray) -> None:
        """Count the detections in the next chunk."""
        x = np.asarray(values, dtype=float)
        if x.size == 0:
            return
        for side, beyond in enumerate((x > self.upper, x < self.lower)):
            b = np.concatenate(([False], beyond, [False])).astype(np.int8)
            starts, ends = np.flatnonzero(np.diff(b) == 1), np.flatnonzero(np.diff(b) == -1)
            lengths = ends - starts
            carried = np.zeros(lengths.size, dtype=np.int64)
            if starts.size and starts[0] == 0:
                carried[0] = self._runs[side]  # the run before this chunk goes on
            # a run counts in the chunk where its length reaches the count
            self.count += int(np.count_nonzero((carried < self.consecutive)
                                               & (carried + lengths >= self.consecutive)))
            if starts.size and ends[-1] == x.size:
                self._runs[side] = int(carried[-1] + lengths[-1])
            else:
                self._runs[side] = 0


@dataclass
class TailModel:
    """lambda(u) = exp(c0 + c1 ln u - u^2/2) alarms per hour, fitted to counts."""

    c0: float
    c1: float
    levels: list[float]
    counts: list[int]
    hours: float

    @classmethod
    def fit(cls, levels: Sequence[float], counts: Sequence[int], hours: float) -> "TailModel":
        """Weighted least squares on ``ln(count/hours) + u^2/2 = c0 + c1 ln u`` (weights: the counts)."""
        u = np.asarray(levels, dtype=float)
        n = np.asarray(counts, dtype=float)
        if np.any(n < 10):
            low = [f"{int(c)} at {a:g} sigma" for a, c in zip(u, n) if c < 10]
            raise BudgetError(f"the tail fit needs at least 10 alarms at each level, got {', '.join(low)} in "
                              f"{hours:.3g} idle hours: give more hours (dobguard calibrate --budget --hours)")
        z = np.log(n / hours) + u * u / 2
        design = np.column_stack([np.ones_like(u), np.log(u)])
        w = np.sqrt(n)
        c0, c1 = np.linalg.lstsq(design * w[:, None], z * w, rcond=None)[0]
        return cls(float(c0), float(c1), [float(v) for v in u], [int(c) for c in n], float(hours))

    def log_rate(self, u: float) -> float:
        """Natural log of :meth:`rate`."""
        return self.c0 + self.c1 * math.log(u) - u * u / 2

    def rate(self, u: float) -> float:
        """Predicted alarms per hour at level ``u``."""
        return math.exp(self.log_rate(u))

    def level(self, budget: float) -> float:
        """The level u at which ``rate(u) = budget`` (above the fitted levels)."""
        from scipy.optimize import brentq

        lo = max(self.levels)
        if self.rate(lo) <= budget:
            raise BudgetError(f"the budget {budget:g}/h is reached inside the fitted levels: fit lower levels")
        return float(brentq(lambda u: self.log_rate(u) - math.log(budget), lo, 50.0, xtol=1e-6))


def idle_counts(axis: str | None, estimator: Mapping[str, Any], hours: float, levels: Sequence[float],
                seed: int, plant: Mapping[str, Any] | None = None, settle: float = 0.05,
                chunk: int = 1 << 18, rules: Mapping[str, tuple] | None = None,
                host_every: int = 1, progress: bool = False, acknowledge: bool = False) -> UpcrossingCounter:
    """Alarms of detector 1 at ``levels`` over ``hours`` of idle cruise on the fast path.

    ``rules`` (name -> (upper, lower, consecutive)): the paper rule's detections
    on the same F_col^ are counted too, into ``counter.rule_counts`` (:class:`RuleCounter`: a run
    counts once, across chunks), and the estimator's own detections into
    ``counter.detections``.  ``host_every``: the estimator as a host
    stepping it every that many samples runs it (:class:`FastIdle`).  Where the C library builds,
    generator, estimator and counters run in C (the same counts bit for bit); ``progress``: a bar.
    ``settle``: the first seconds, not counted.  ``acknowledge``: each alarm is acknowledged once its
    exceedance ends (``auto_acknowledge``: with ``adapt = 1``, which learns nothing while an alarm is
    latched, an operator's acknowledgement).
    """
    from threadpoolctl import threadpool_limits

    from .fastpath import FastIdle

    fast = FastIdle(plant=plant, estimator=estimator, axis=axis, seed=seed, host_every=host_every)
    h = fast.plant.h
    n_total = int(round(hours * SECONDS_PER_HOUR / h))
    n_total -= n_total % host_every  # whole host steps
    skip = int(round(settle / fast.est.params.sample_time))  # in estimator samples
    deadband = float(fast.est.params.velocity_deadband)
    names = list(rules or {})
    counter = UpcrossingCounter(levels)
    bar = _progress(hours, progress)
    if fast.native and host_every == 1:
        # generator, estimator and counters in C, the same bits (dobguard.fmi.corelib.NativeIdle)
        c = None
        done = 0
        while done < n_total:
            n = min(C_CHUNK, n_total - done)
            c = fast._native.count(n, counter.levels, [rules[k] for k in names], skip, deadband, c,
                                   acknowledge=acknowledge)
            done += n
            bar.update(n * h / SECONDS_PER_HOUR)
        bar.close()
        counter.counts = [int(v) for v in c.counts[:len(counter.levels)]]
        counter.samples = int(c.samples)
        counter.rule_counts = {k: int(c.rule_counts[i]) for i, k in enumerate(names)}
        counter.detections = int(c.detections)
        return counter
    rule_counters = {k: RuleCounter(*rules[k]) for k in names}
    done = done_est = 0
    with threadpool_limits(limits=1, user_api="blas"):
        while done < n_total:
            n = min(chunk, n_total - done)
            cur, pos = fast.chunk(n)
            res = fast.est.run(cur, pos, auto_acknowledge=acknowledge)
            stat = directional(res.statistic, res.velocity, deadband)
            force = res.force_collision
            detections = res.detections
            if done_est < skip:
                stat, force = stat[skip - done_est:], force[skip - done_est:]
                detections = detections[detections >= skip]
            done += n
            done_est += res.force_collision.size
            counter.add(stat)
            counter.detections += int(detections.size)
            for k, rc in rule_counters.items():
                rc.add(force)
            bar.update(n * h / SECONDS_PER_HOUR)
    bar.close()
    counter.rule_counts = {k: rc.count for k, rc in rule_counters.items()}
    return counter


def _progress(hours: float, enabled: bool):
    """A tqdm bar over idle hours (disabled: a bar that shows nothing)."""
    from tqdm import tqdm

    return tqdm(total=hours, unit="idle h", disable=not enabled, leave=False,
                bar_format="{l_bar}{bar}| {n:.2f}/{total:.2f} idle h [{elapsed}<{remaining}]")


def idle_estimates(axis: str | None, estimator: Mapping[str, Any], minutes: float, seed: int,
                   plant: Mapping[str, Any] | None = None, settle: float = 0.05, host_every: int = 1) -> np.ndarray:
    """F_col^ over ``minutes`` of idle cruise on the fast path (one segment; ``host_every``: as a
    host stepping the estimator every that many samples)."""
    from .fastpath import FastIdle

    fast = FastIdle(plant=plant, estimator=estimator, axis=axis, seed=seed, host_every=host_every)
    n = int(round(minutes * 60.0 / fast.plant.h))
    n -= n % host_every
    step = (1 << 18) - (1 << 18) % host_every  # chunks of whole host steps: F_col^ alone is kept
    parts = []
    for start in range(0, n, step):
        parts.append(fast.est.run(*fast.chunk(min(step, n - start))).force_collision)
    return np.concatenate(parts)[int(round(settle / fast.est.params.sample_time)):]


@dataclass
class BudgetCalibration:
    """Result of :func:`calibrate_budget`; :meth:`parameters` are the FMU's start values."""

    axis: str | None
    budget: float
    sample_time: float
    order: int
    glr_mean: float
    glr_sigma: float
    whitening: list[float]
    velocity_deadband: float
    glr_threshold: float
    whiteness: list[float]          # residual autocorrelation, lags 1..10, on independent idle data
    tail: TailModel
    check: list[dict] = field(default_factory=list)
    #: The paper's rule at the budget: mean, sigma, autocorrelation of F_col^, factor k, thresholds.
    paper_rule: dict = field(default_factory=dict)
    #: Idle hours and seeds behind each step.
    runs: dict = field(default_factory=dict)
    #: The nominal model (estimator overrides) the estimates came from.
    model: dict = field(default_factory=dict)
    #: The host's communication step it was calibrated for [s] (0: every sample).
    host_step: float = 0.0
    #: What :meth:`parameters` gives: ``"glr"`` (detector 1) or ``"paper"`` (the paper's rule at the
    #: budget: the one that holds its budget at a host step above 0.25 ms, ``dobguard host-steps``).
    primary: str = "glr"

    def parameters(self) -> dict[str, Any]:
        """The start values to use: :meth:`glr_parameters`, or :meth:`paper_parameters` where
        :attr:`primary` is ``"paper"``."""
        return self.paper_parameters() if self.primary == "paper" else self.glr_parameters()

    def glr_parameters(self) -> dict[str, Any]:
        """Estimator start values for detector 1: the nominal model, whitening, threshold, deadband, and the
        paper rule's thresholds at the budget (applied while cutting)."""
        pr = self.paper_rule
        # the paper's rule at the budget is detector 1's rule while cutting
        out: dict[str, Any] = {**self.model, "detector": 1, "glr_mean": self.glr_mean, "glr_sigma": self.glr_sigma,
                               "glr_threshold": self.glr_threshold, "velocity_deadband": self.velocity_deadband,
                               "threshold": pr["threshold"], "threshold_lower": pr["threshold_lower"],
                               "consecutive": pr["consecutive"]}
        out.update({f"whiten_{i}": a for i, a in enumerate(self.whitening, start=1)})
        if self.host_step > 0.0:
            out["calibration_step"] = self.host_step
        return out

    def paper_parameters(self) -> dict[str, Any]:
        """Estimator start values for the paper's rule at the budget (detector 0; with the adaptation, the
        thresholds follow F_col's tracked sigma: ``force_collision_sigma``)."""
        p = self.paper_rule
        out = {**self.model, "detector": 0, "threshold": p["threshold"], "threshold_lower": p["threshold_lower"],
               "consecutive": p["consecutive"]}
        if "learning_std" in p and int(self.model.get("adapt", 0)) == 1:
            out["force_collision_sigma"] = p["learning_std"]
        if self.host_step > 0.0:
            out["calibration_step"] = self.host_step
        return out

    def save(self, path: str | Path) -> Path:
        """Write JSON ``{"parameters": ..., "paper_rule_parameters": ..., "calibration": ...}``."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps({"parameters": self.parameters(), "paper_rule_parameters": self.paper_parameters(),
                                    "glr_parameters": self.glr_parameters(), "calibration": asdict(self)}, indent=1))
        return path

    @classmethod
    def load(cls, path: str | Path) -> "BudgetCalibration":
        """Read a file written by :meth:`save`."""
        data = json.loads(Path(path).read_text())["calibration"]
        data["tail"] = TailModel(**data["tail"])
        return cls(**data)


def paper_k(rho: Sequence[float], consecutive: int, budget: float, sample_time: float = 0.000125) -> float:
    """The factor k of mu +- k sigma whose Gaussian-orthant prediction
    (:func:`dobguard.detection.calibration.false_alarms_per_hour`, autocorrelation ``rho``) is ``budget`` per hour.

    Remembered per arguments (a pure function; the comparison asks the same ones for every collision test).
    """
    return _paper_k_cached(tuple(float(r) for r in rho), int(consecutive), float(budget), float(sample_time))


#: The k at which the paper rule's predicted rate is computed once per autocorrelation: the root for
#: any budget between their rates is found on a cubic spline of the rate's logarithm through them
PAPER_K_GRID = tuple(3.0 + 0.5 * i for i in range(13))


@lru_cache(maxsize=64)
def _paper_rate_spline(rho: tuple, consecutive: int, sample_time: float):
    """log(predicted rate per hour) over :data:`PAPER_K_GRID`, as a cubic spline in k: smooth (the
    Gaussian tail's -k^2/2 and a slow factor), so its interpolation error (about 1e-6 in the log on this
    grid, measured) is far below the orthant integrals' own 1e-4."""
    from scipy.interpolate import CubicSpline

    logs = [math.log(false_alarms_per_hour(k, k, rho, consecutive, sample_time)) for k in PAPER_K_GRID]
    return CubicSpline(PAPER_K_GRID, logs)


@lru_cache(maxsize=256)
def _paper_k_cached(rho: tuple, consecutive: int, budget: float, sample_time: float) -> float:
    from scipy.optimize import brentq

    target = math.log(budget)
    spline = _paper_rate_spline(rho, consecutive, sample_time)
    lo, hi = PAPER_K_GRID[0], PAPER_K_GRID[-1]
    if float(spline(hi)) < target < float(spline(lo)):
        return float(brentq(lambda k: float(spline(k)) - target, lo, hi, xtol=1e-9))
    # a budget beyond the grid's rates: the root of the orthant integrals themselves
    return float(brentq(lambda k: math.log(false_alarms_per_hour(k, k, rho, consecutive, sample_time))
                        - target, 2.0, 12.0, xtol=1e-4))


def paper_rule_at_budget(values: np.ndarray, budget: float, consecutive: int = 3,
                         sample_time: float = 0.000125, guard: float | None = None) -> dict[str, Any]:
    """The paper's mu +- k sigma rule with k set so its predicted rate equals ``budget`` per hour.

    ``guard`` (the estimator's ``adapt_guard``, with ``adapt = 1``): also ``learning_std``, the RMS about mu
    of the samples whose predecessor is within ``guard`` of the half band k sigma: the value the
    adaptation's tracked sigma of F_col settles at on these estimates (``force_collision_sigma``).
    """
    x = np.asarray(values, dtype=float)
    mu, sigma = float(x.mean()), float(x.std())
    rho = autocorrelation(x, consecutive + 1)
    k = paper_k(rho, consecutive, budget, sample_time)
    out = {"mean": mu, "std": sigma, "autocorrelation": [float(r) for r in rho], "k": k, "consecutive": consecutive,
           "threshold": mu + k * sigma, "threshold_lower": mu - k * sigma,
           "predicted_per_hour_at_5": false_alarms_per_hour(5.0, 5.0, rho, consecutive, sample_time)}
    if guard is not None:
        d = x - mu
        learn = np.abs(d[:-1]) < guard * (k * sigma)  # the sample before was quiet
        out["learning_std"] = float(np.sqrt(np.mean(d[1:][learn] ** 2)))
    return out


def _adapt_guard(model: Mapping[str, Any]) -> float | None:
    """The model's ``adapt_guard`` where it adapts (``adapt = 1``), else None."""
    from collision_estimator.variables import DEFAULTS

    return float(model.get("adapt_guard", DEFAULTS["adapt_guard"])) if int(model.get("adapt", 0)) == 1 else None


def calibrate_budget(axis: str | None = "x", budget: float = DEFAULT_BUDGET, fit_hours: float = 1.0,
                     check_hours: float = 2.0, order: int = 12, deadband: float = DEFAULT_DEADBAND,
                     seed: int = 1, whiten_minutes: float = 5.0, plant: Mapping[str, Any] | None = None,
                     estimator: Mapping[str, Any] | None = None, fit_levels: Sequence[float] = FIT_LEVELS,
                     check_levels: Sequence[float] = CHECK_LEVELS, progress: bool = False,
                     paper_thresholds: Mapping[str, tuple] | None = None,
                     host_step: float | None = None) -> BudgetCalibration:
    """Fit the whitening, set the thresholds for ``budget`` alarms per hour, check on independent runs.

    Parameters
    ----------
    axis : str or None
        Preset of plant and estimator (``"x"``, ``"z"``).
    budget : float
        False alarms per hour of idle feeding (default 1e-3: one per 1000 h).
    fit_hours, check_hours : float
        Idle hours of the tail fit and of the independent check (fast path).
    order : int
        AR order of the whitening (1..16).
    deadband : float
        ``velocity_deadband`` written with detector 1 [m/s].
    seed : int
        Seeds ``seed`` (whitening), ``seed + 1`` (fit), ``seed + 2`` (check),
        ``seed + 3`` (whiteness check).
    whiten_minutes : float
        Idle minutes of the whitening fit and of the whiteness check.
    plant, estimator : mapping, optional
        Plant parameters of the idle runs; estimator overrides (a nominal model).
    fit_levels, check_levels : sequence of float
        Levels [innovation sigmas] of the fit and of the check.
    progress : bool
        Print a line per step.
    paper_thresholds : mapping, optional
        Further paper-rule thresholds (name -> (upper, lower, consecutive))
        whose detections are counted on the check run, beside the rule at the
        budget (``paper_budget``).
    host_step : float, optional
        Calibrate for an estimator a host steps every ``host_step`` [s], a multiple of the
        sample time (its inputs reconstructed as the FMU does); written as ``calibration_step``.

    Returns
    -------
    BudgetCalibration
    """
    if not budget > 0.0 or not math.isfinite(budget):
        raise BudgetError(f"the budget must be a positive number of alarms per hour, got {budget!r}")
    say = print if progress else (lambda *a, **k: None)
    model = dict(estimator or {})
    base = {**model, "velocity_deadband": deadband}
    h = float(base.get("sample_time", 0.000125))  # the estimator's (the host step where it runs at its rate)
    h_plant = float((plant or {}).get("sample_time", 0.000125))
    every = 1
    if host_step:
        from ..bench.scenarios import ScenarioError, samples_per_step

        try:
            every = samples_per_step(host_step, h_plant, "host step")
        except ScenarioError as exc:
            raise BudgetError(str(exc)) from None
    say(f"whitening: AR({order}) fit to {whiten_minutes:g} idle minutes (seed {seed}) ...")
    x_fit = idle_estimates(axis, base, whiten_minutes, seed, plant, host_every=every)
    mean, a, sigma = fit_whitening([x_fit], order)
    x_check = idle_estimates(axis, base, whiten_minutes, seed + 3, plant, host_every=every)
    rho = autocorrelation(residuals(x_check, mean, a), 10)[1:]
    glr = {**base, "detector": 1, "glr_mean": mean, "glr_sigma": sigma, "glr_threshold": 1e3,
           **{f"whiten_{i}": v for i, v in enumerate(a, start=1)}}
    say(f"tail fit: alarms at {list(fit_levels)} sigma over {fit_hours:g} idle hours (seed {seed + 1}) ...")
    fit = idle_counts(axis, glr, fit_hours, fit_levels, seed + 1, plant, host_every=every, progress=progress)
    tail = TailModel.fit(fit_levels, fit.counts, fit.samples * h / SECONDS_PER_HOUR)
    u_star = tail.level(budget)
    paper = paper_rule_at_budget(x_fit, budget, int(model.get("consecutive", 3)), h, _adapt_guard(model))
    rules = {"paper_budget": (paper["threshold"], paper["threshold_lower"], paper["consecutive"]),
             **dict(paper_thresholds or {})}
    say(f"check: alarms at {list(check_levels)} sigma over {check_hours:g} idle hours (seed {seed + 2}) ...")
    chk = idle_counts(axis, glr, check_hours, tuple(check_levels) + (u_star,), seed + 2, plant, rules=rules,
                      host_every=every, progress=progress)
    hours = chk.samples * h / SECONDS_PER_HOUR
    check = check_rows(tail, check_levels, chk.counts, hours)
    paper["consecutive"] = int(paper["consecutive"])
    return BudgetCalibration(
        axis=axis, budget=budget, sample_time=h, order=order, glr_mean=mean, glr_sigma=sigma, whitening=a,
        velocity_deadband=deadband, glr_threshold=u_star, whiteness=[float(r) for r in rho], tail=tail, check=check,
        paper_rule=paper, host_step=float(host_step or 0.0),
        runs={"whitening": {"minutes": whiten_minutes, "seed": seed},
              "whiteness": {"minutes": whiten_minutes, "seed": seed + 3},
              "fit": {"hours": fit.samples * h / SECONDS_PER_HOUR, "seed": seed + 1},
              "check": {"hours": hours, "seed": seed + 2, "glr_count": chk.counts[-1],
                        "paper_counts": chk.rule_counts}},
        model=model)


def check_rows(tail: "TailModel", levels: Sequence[float], counts: Sequence[int], hours: float) -> list[dict]:
    """The check's rows: per level the alarms counted, those the tail model predicts for these hours,
    and ``ratio`` = predicted / counted (above 1: the model overestimates, the budget errs safe;
    inf where none was counted)."""
    rows = []
    for u, c in zip(levels, counts):
        predicted = tail.rate(u) * hours
        rows.append({"level": u, "counted": c, "hours": hours, "predicted": predicted,
                     "ratio": predicted / c if c else math.inf})
    return rows


def _segments(mask: np.ndarray, min_length: int) -> list[tuple[int, int]]:
    """(start, end) of the runs of True in ``mask`` at least ``min_length`` long."""
    b = np.concatenate(([0], mask.astype(np.int8), [0]))
    starts, ends = np.flatnonzero(np.diff(b) == 1), np.flatnonzero(np.diff(b) == -1)
    return [(int(s), int(e)) for s, e in zip(starts, ends) if e - s >= min_length]


def split_halves(segments: Sequence[tuple[int, int]]) -> tuple[list[tuple[int, int]], list[tuple[int, int]]]:
    """The samples of ``segments`` (sorted, disjoint (start, end) ranges) cut at half their count, by
    time: the fit's half first, the check's after it.  The two never share a sample (independent
    data for the check), and together they are every sample of ``segments``."""
    total = sum(e - s for s, e in segments)
    fit, check, seen = [], [], 0
    for s, e in segments:
        cut = min(e, s + max(0, total // 2 - seen))
        if cut > s:
            fit.append((s, cut))
        if e > cut:
            check.append((cut, e))
        seen += e - s
    return fit, check


def calibrate_budget_trace(current_ref: np.ndarray, position: np.ndarray, budget: float = DEFAULT_BUDGET,
                           axis: str | None = "x", estimator: Mapping[str, Any] | None = None, order: int = 12,
                           deadband: float = DEFAULT_DEADBAND, fraction: float = 0.98,
                           fit_levels: Sequence[float] = FIT_LEVELS,
                           check_levels: Sequence[float] = CHECK_LEVELS) -> BudgetCalibration:
    """The budget calibration of :func:`calibrate_budget` from a recorded idle trace.

    The estimate's cruise samples (``|v^|`` within ``fraction`` of its maximum,
    stretches of at least 0.25 s) are split in two halves by time: the first
    fits the whitening and the tail model, the second checks whiteness and the
    predicted counts.  The trace must hold enough cruise for the fit (at least
    10 alarms at each fit level: several minutes).

    Parameters
    ----------
    current_ref, position : array_like
        The trace [A], [m], at the estimator's sample time.
    budget : float
        False alarms per hour.
    axis : str or None
        Estimator preset; ``estimator`` overrides it (the nominal model).
    order, deadband, fraction, fit_levels, check_levels
        As in :func:`calibrate_budget`; ``fraction`` selects the cruise samples.
    """
    from collision_estimator import CollisionEstimator

    if not budget > 0.0 or not math.isfinite(budget):
        raise BudgetError(f"the budget must be a positive number of alarms per hour, got {budget!r}")
    model = dict(estimator or {})
    base = {**model, "velocity_deadband": deadband}
    est0 = CollisionEstimator(preset=axis, **base)
    h = est0.params.sample_time
    r0 = est0.run(current_ref, position)
    speed = np.abs(r0.velocity)
    top = float(speed.max()) if speed.size else 0.0
    segs = _segments(speed >= fraction * top, int(round(0.25 / h))) if top > deadband else []
    total = sum(e - s for s, e in segs)
    if total == 0:
        raise BudgetError("the trace has no cruise stretch of 0.25 s or more at constant speed")
    fit_segs, chk_segs = split_halves(segs)
    f = r0.force_collision
    mean, a, sigma = fit_whitening([f[s:e] for s, e in fit_segs], order)
    rho = autocorrelation(np.concatenate([residuals(f[s:e], mean, a) for s, e in chk_segs]), 10)[1:]
    glr = {**base, "detector": 1, "glr_mean": mean, "glr_sigma": sigma, "glr_threshold": 1e3,
           **{f"whiten_{i}": v for i, v in enumerate(a, start=1)}}
    r1 = CollisionEstimator(preset=axis, **glr).run(current_ref, position)
    stat = directional(r1.statistic, r1.velocity, deadband)
    skip = 150  # the whitening and the bank's longest window settle at each stretch's start

    def count(segments, levels):
        counter = UpcrossingCounter(levels)
        for s, e in segments:
            if e - s > skip:
                counter.add(stat[s + skip:e])
        return counter

    fit = count(fit_segs, fit_levels)
    tail = TailModel.fit(fit_levels, fit.counts, fit.samples * h / SECONDS_PER_HOUR)
    u_star = tail.level(budget)
    chk = count(chk_segs, tuple(check_levels) + (u_star,))
    hours = chk.samples * h / SECONDS_PER_HOUR
    check = check_rows(tail, check_levels, chk.counts, hours)
    paper = paper_rule_at_budget(np.concatenate([f[s:e] for s, e in fit_segs]), budget,
                                 int(model.get("consecutive", 3)), h, _adapt_guard(model))
    paper["consecutive"] = int(paper["consecutive"])
    return BudgetCalibration(
        axis=axis, budget=budget, sample_time=h, order=order, glr_mean=mean, glr_sigma=sigma, whitening=a,
        velocity_deadband=deadband, glr_threshold=u_star, whiteness=[float(r) for r in rho], tail=tail, check=check,
        paper_rule=paper,
        runs={"trace": {"cruise_samples": total, "stretches": len(segs)},
              "fit": {"hours": fit.samples * h / SECONDS_PER_HOUR, "samples": [list(s) for s in fit_segs]},
              "check": {"hours": hours, "glr_count": chk.counts[-1], "paper_counts": {},
                        "samples": [list(s) for s in chk_segs]}},
        model=model)
