r"""Threshold calibration from an idle run (the paper's section 3.2) and honest false-alarm rates.

From idle estimates of F_col at high-speed feed: mean, standard deviation,
histogram, a chi-square goodness-of-fit test against the fitted normal
(degrees of freedom, statistic, critical value at 0.05, as the paper's
Table 3), and the thresholds mu +- k sigma (k = 5).

False alarms.  The paper multiplies single-sample probabilities, which assumes
independent samples.  The estimate is low-pass filtered, so successive samples
are strongly correlated.  Here the estimate is modelled as a stationary Gaussian
process with the *measured* autocorrelation rho_1..rho_N; a detection (a run of
N successive samples beyond a threshold reaching length N) starts at a sample
with probability

.. math::  P_N - P_{N+1},\qquad P_m = P(X_1 > u, \dots, X_m > u)

computed as a Gaussian orthant probability (``scipy.stats.multivariate_normal``)
with the Toeplitz correlation matrix; both thresholds counted.  The
assumption: the joint distribution of N + 1 successive samples is Gaussian with
the measured correlations (checked by counting alarms directly at lower
thresholds, where they are frequent).
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np

SECONDS_PER_HOUR = 3600.0


@dataclass
class ChiSquare:
    """Chi-square goodness of fit of a sample to the fitted normal distribution."""

    samples: int
    bins: int
    dof: int
    statistic: float
    critical: float  # at the 0.05 level
    p_value: float

    @property
    def passed(self) -> bool:
        """The normal fit is not rejected at the 0.05 level."""
        return self.statistic < self.critical


def chi_square_normal(values: np.ndarray, bin_width: float | None = None, min_expected: float = 5.0) -> ChiSquare:
    """Chi-square test of ``values`` against the normal with their mean and std.

    Bins of ``bin_width`` (default 0.1 sigma, ~8 N for the paper's x axis, which
    reproduces the paper's 90 and 140 degrees of freedom over its ranges) over
    the data range; from each end the outermost bin is merged into its neighbour
    until it expects at least ``min_expected`` counts (the bins inside it may
    expect fewer, a few counts); dof = bins - 1 - 2 fitted parameters.
    """
    from scipy import stats

    x = np.asarray(values, dtype=float)
    if x.size < 2 * min_expected:
        raise ValueError(f"a chi-square test needs at least {2 * min_expected:g} samples, got {x.size}")
    mu, sigma = float(x.mean()), float(x.std())
    width = bin_width or 0.1 * sigma
    edges = np.arange(x.min(), x.max() + width, width)
    counts, edges = np.histogram(x, edges)
    cdf = stats.norm.cdf(edges, mu, sigma)
    cdf[0], cdf[-1] = 0.0, 1.0  # open-ended outer bins
    expected = np.diff(cdf) * x.size
    # Merge from both tails inwards until every bin expects >= min_expected.
    obs, exp = list(counts.astype(float)), list(expected)
    for side in (0, -1):
        while len(exp) > 1 and exp[side] < min_expected:
            j = 1 if side == 0 else -2
            exp[j] += exp[side]
            obs[j] += obs[side]
            del exp[side], obs[side]
    obs_a, exp_a = np.array(obs), np.array(exp)
    stat = float(np.sum((obs_a - exp_a) ** 2 / exp_a))
    dof = len(obs_a) - 3
    return ChiSquare(samples=int(x.size), bins=len(obs_a), dof=dof, statistic=stat,
                     critical=float(stats.chi2.ppf(0.95, dof)), p_value=float(stats.chi2.sf(stat, dof)))


def autocorrelation(values: np.ndarray, max_lag: int) -> np.ndarray:
    """Normalized autocorrelation rho_0..rho_max_lag (rho_0 = 1)."""
    x = np.asarray(values, dtype=float) - np.mean(values)
    var = float(np.dot(x, x))
    return np.array([1.0] + [float(np.dot(x[:-k], x[k:])) / var for k in range(1, max_lag + 1)])


def correlation_matrix(rho: Sequence[float], m: int) -> np.ndarray:
    """The m x m correlation matrix of m successive samples, Toeplitz in ``rho``, made valid.

    An autocorrelation estimated from a finite record need not give a positive
    semidefinite Toeplitz matrix (rho_1 close to 1 and a noisy rho_2 ... are enough).
    Then its eigenvalues are clipped at a small positive floor and the result is
    rescaled to a unit diagonal -- a congruence, so it stays positive definite: the
    closest valid matrix of the same eigenvectors.  A valid matrix is returned unchanged.
    """
    from scipy.linalg import toeplitz

    cov = toeplitz(np.asarray(rho[:m], dtype=float))
    w, v = np.linalg.eigh(cov)
    if w.min() >= -1e-12 * max(1.0, float(w.max())):  # valid (singular allowed): unchanged
        return cov
    fixed = (v * np.maximum(w, 1e-10 * m)) @ v.T
    d = np.sqrt(np.diag(fixed))
    fixed = fixed / np.outer(d, d)
    return (fixed + fixed.T) / 2


def orthant_probability(u: float, rho: Sequence[float], m: int) -> float:
    """P(X_1 > u, ..., X_m > u) for a standard Gaussian process with autocorrelation ``rho``
    (its correlation matrix made valid by :func:`correlation_matrix` where the estimate is not)."""
    from scipy import stats

    if m == 1:
        return float(stats.norm.sf(u))
    cov = correlation_matrix(rho, m)
    # Genz's algorithm, relative accuracy ~1e-4 even for probabilities of 1e-12.
    return float(stats.multivariate_normal.cdf(-u * np.ones(m), mean=np.zeros(m), cov=cov, allow_singular=True,
                                               abseps=1e-300,
                                               releps=1e-4, maxpts=50_000 * m, rng=0))


def run_start_probability(u: float, rho: Sequence[float], consecutive: int) -> float:
    """Probability per sample that a run beyond ``u`` (in sigma) reaches ``consecutive`` samples there:
    P(X_0 <= u, X_1 > u, ..., X_c > u), one Gaussian orthant of c + 1 samples with X_0's sign turned
    (by stationarity the difference of the c- and (c+1)-sample orthants, but computed without that
    difference's cancellation: with rho_1 near 1 nearly every run of c goes on, and the two orthants
    agree to a few parts in a thousand)."""
    from scipy import stats

    cov = correlation_matrix(rho, consecutive + 1).copy()
    cov[0, 1:] *= -1.0
    cov[1:, 0] *= -1.0
    limits = np.full(consecutive + 1, -u)
    limits[0] = u  # -X_0 >= -u, X_i > u: the orthant of (-X_0, X_1, ..., X_c) above (-u, u, ..., u)
    return float(stats.multivariate_normal.cdf(limits, mean=np.zeros(consecutive + 1), cov=cov, allow_singular=True,
                                               abseps=1e-300, releps=1e-4, maxpts=50_000 * (consecutive + 1),
                                               rng=0))


def false_alarms_per_hour(u_upper: float, u_lower: float, rho: Sequence[float], consecutive: int,
                          sample_time: float) -> float:
    """Expected detections per hour on an idle estimate, both thresholds (in sigma from the mean)."""
    upper = run_start_probability(u_upper, rho, consecutive)
    lower = upper if u_lower == u_upper else run_start_probability(u_lower, rho, consecutive)
    per_sample = upper + lower
    return per_sample * SECONDS_PER_HOUR / sample_time


def count_detections(values: np.ndarray, upper: float, lower: float, consecutive: int) -> int:
    """Detections of the rule (runs beyond a threshold reaching ``consecutive``), both sides."""
    total = 0
    for beyond in (values > upper, values < lower):
        b = np.concatenate(([False], beyond, [False])).astype(np.int8)
        starts, ends = np.flatnonzero(np.diff(b) == 1), np.flatnonzero(np.diff(b) == -1)
        total += int(np.sum(ends - starts >= consecutive))
    return total


@dataclass
class Calibration:
    """Result of :func:`calibrate` (JSON-serializable via :meth:`save`)."""

    axis: str | None
    samples: int
    sample_time: float
    mean: float
    std: float
    k: float
    consecutive: int
    threshold: float
    threshold_lower: float
    chi2_all: ChiSquare
    chi2_decimated: ChiSquare
    decimation: int
    autocorrelation: list[float]
    false_alarms_per_hour: float
    false_alarms_per_hour_ar1: float
    false_alarms_per_hour_independent: float
    histogram_counts: list[int] = field(repr=False)
    histogram_edges: list[float] = field(repr=False)
    check: list[dict] = field(default_factory=list)
    #: The nominal model the estimates came from (e.g. an identified set, the motor's Kt): the
    #: thresholds are forces of that model, so they travel with it as start values.
    model: dict = field(default_factory=dict)
    #: The host's communication step the estimates were computed at [s] (0: every sample).
    host_step: float = 0.0

    def parameters(self) -> dict[str, Any]:
        """Estimator start values: the nominal model used (if any), the thresholds, the consecutive count,
        and the host step they belong to (``calibration_step``) where one was given."""
        out = {**self.model, "threshold": self.threshold, "threshold_lower": self.threshold_lower,
               "consecutive": self.consecutive}
        if self.host_step > 0.0:
            out["calibration_step"] = self.host_step
        return out

    def save(self, path: str | Path) -> Path:
        """Write JSON: ``{"parameters": {...}, "calibration": {...}}`` (the first part are start values)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        data = asdict(self)
        path.write_text(json.dumps({"parameters": self.parameters(), "calibration": data}, indent=1))
        return path

    @classmethod
    def load(cls, path: str | Path) -> "Calibration":
        """Read a file written by :meth:`save`."""
        data = json.loads(Path(path).read_text())["calibration"]
        data["chi2_all"] = ChiSquare(**data["chi2_all"])
        data["chi2_decimated"] = ChiSquare(**data["chi2_decimated"])
        return cls(**data)


def load_parameters(path: str | Path) -> dict[str, Any]:
    """The estimator start values of a calibration file (for the FMU and the master).

    Raises
    ------
    FileNotFoundError
        Naming the file, if there is none.
    ValueError
        Naming the file, if it is not a calibration file (no ``parameters`` object
        of numbers).
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such file (a JSON from dobguard calibrate or identify)")
    try:
        params = json.loads(path.read_text())["parameters"]
        if not isinstance(params, dict) or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                                   for v in params.values()):
            raise TypeError("'parameters' must map names to numbers")
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ValueError(f"{path}: not a dobguard calibration file ({exc!r})") from None
    return dict(params)


def calibrate(force_collision: np.ndarray, k: float = 5.0, consecutive: int = 3, sample_time: float = 0.000125,
              axis: str | None = None, bin_width: float | None = None,
              check_factors: Sequence[float] = (1.5, 2.0, 2.5, 3.0)) -> Calibration:
    """Calibrate the thresholds mu +- k sigma from idle estimates of F_col.

    Parameters
    ----------
    force_collision : array_like
        Idle estimates [N], high-speed feed (samples of one run in order: the
        autocorrelation is measured from them).
    k : float
        Threshold factor (paper: 5).
    consecutive : int
        Samples beyond a threshold that declare a collision (paper: 3).
    sample_time : float
        [s], for the rates per hour.
    axis : str, optional
        Recorded in the result.
    bin_width : float, optional
        Histogram bin width [N] for the chi-square test (default 0.1 sigma).
    check_factors : sequence of float
        Lower threshold factors at which alarms are counted directly and
        compared with the prediction (recorded in ``check``).

    Returns
    -------
    Calibration
    """
    from scipy import stats

    x = np.asarray(force_collision, dtype=float)
    if x.ndim != 1 or x.size < 1000:
        raise ValueError(f"calibration needs at least 1000 idle samples, got {x.size}")
    if not np.all(np.isfinite(x)):
        raise ValueError("calibration samples contain NaN or Inf")
    mu, sigma = float(x.mean()), float(x.std())
    rho = autocorrelation(x, max(consecutive + 1, 60))
    # Decimate to roughly independent samples: the first lag with |rho| < 0.05.
    below = np.flatnonzero(np.abs(rho) < 0.05)
    decimation = int(below[0]) if below.size else len(rho)
    counts, edges = np.histogram(x, bins=max(20, int(np.ptp(x) / (bin_width or 0.1 * sigma))))
    q = float(stats.norm.sf(k))
    independent = (q ** consecutive) * 2 * SECONDS_PER_HOUR / sample_time
    rho_ar1 = rho[1] ** np.arange(consecutive + 2)
    cal = Calibration(
        axis=axis, samples=int(x.size), sample_time=sample_time, mean=mu, std=sigma, k=k,
        consecutive=consecutive, threshold=mu + k * sigma, threshold_lower=mu - k * sigma,
        chi2_all=chi_square_normal(x, bin_width), chi2_decimated=chi_square_normal(x[::decimation], bin_width),
        decimation=decimation, autocorrelation=[float(r) for r in rho[:consecutive + 2]],
        false_alarms_per_hour=false_alarms_per_hour(k, k, rho, consecutive, sample_time),
        false_alarms_per_hour_ar1=false_alarms_per_hour(k, k, rho_ar1, consecutive, sample_time),
        false_alarms_per_hour_independent=independent,
        histogram_counts=[int(c) for c in counts], histogram_edges=[float(e) for e in edges])
    hours = x.size * sample_time / SECONDS_PER_HOUR
    for f in check_factors:
        counted = count_detections(x, mu + f * sigma, mu - f * sigma, consecutive)
        predicted = false_alarms_per_hour(f, f, rho, consecutive, sample_time) * hours
        cal.check.append({"k": f, "counted": counted, "predicted": predicted,
                          "independent": 2 * stats.norm.sf(f) ** consecutive * x.size})
    return cal


def write_ssv(calibration: Calibration, path: str | Path) -> Path:
    """The calibration's start values as an SSP parameter set (``estimator.threshold`` ...)."""
    import xml.etree.ElementTree as ET

    from collision_estimator.variables import VARIABLES

    from ..bench.ssp import NS

    table = {v.name: v for v in VARIABLES}
    root = ET.Element(f"{{{NS['ssv']}}}ParameterSet", {"version": "1.0", "name": f"calibration_{calibration.axis}"})
    params = ET.SubElement(root, f"{{{NS['ssv']}}}Parameters")
    for name, value in calibration.parameters().items():
        p = ET.SubElement(params, f"{{{NS['ssv']}}}Parameter", {"name": f"estimator.{name}"})
        var = table[name]
        if var.type == "Integer":
            ET.SubElement(p, f"{{{NS['ssv']}}}Integer", {"value": str(int(value))})
        else:
            ET.SubElement(p, f"{{{NS['ssv']}}}Real", {"value": repr(float(value)), **({"unit": var.unit} if var.unit
                                                                                     else {})})
    ET.indent(root)
    path = Path(path)
    ET.ElementTree(root).write(path, encoding="UTF-8", xml_declaration=True)
    return path


def cruise_samples(velocity: np.ndarray, values: np.ndarray, fraction: float = 0.98) -> np.ndarray:
    """Samples of ``values`` where |velocity| is within ``fraction`` of its maximum (high-speed feed)."""
    v = np.abs(np.asarray(velocity, dtype=float))
    keep = v >= fraction * v.max()
    return np.asarray(values)[keep]


#: Noise seeds of the bench's idle runs the paper replication calibrates from.
CALIBRATION_SEEDS = (1, 2, 3, 4)


def idle_estimates(bench, axis: str, seeds: Iterable[int], traces: dict | None = None,
                   host_step: float | None = None, estimator: dict | None = None) -> np.ndarray:
    """The cruise samples of F_col^ from the bench's idle runs of ``axis``, one per seed, concatenated.

    Parameters
    ----------
    bench : dobguard.bench.master.Bench
    axis : {"x", "z"}
    seeds : iterable of int
        Noise seeds of the plant (the paper replication uses :data:`CALIBRATION_SEEDS`).
    traces : dict, optional
        Receives the whole run of seed 1 as ``idle_<axis>`` (the figures show it).
    host_step : float, optional
        A host's communication step [s] (a multiple of the sample time): every sample of the
        estimator as the FMU stepped at that step computes it (its core on
        ``host_inputs`` of the plant's signals: bit-equal to the FMU), not only the
        communication points a bench result holds.
    estimator : dict, optional
        Estimator start values (a nominal model) for the idle runs.
    """
    from ..bench.scenarios import PAPER_SCENARIOS, samples_per_step

    segments = []
    for seed in seeds:
        sc = PAPER_SCENARIOS[f"idle_{axis}"].with_seed(seed)
        r = bench.run(sc, estimator)
        if seed == 1 and traces is not None:
            traces[f"idle_{axis}"] = r
        if host_step:
            from collision_estimator import CollisionEstimator
            from collision_estimator.core import host_view

            h = sc.sample_time()
            m = samples_per_step(host_step, h)
            core = CollisionEstimator(**sc.estimator_parameters(estimator))
            hp = core.params
            est = core.run(host_view(r["plant.current_ref"], m, h, hp.sample_time, hp.input_interpolation),
                           host_view(r["plant.position"], m, h, hp.sample_time, hp.input_interpolation))
            segments.append(cruise_samples(est.velocity, est.force_collision))
        else:
            segments.append(cruise_samples(r["estimator.velocity"], r["estimator.force_collision"]))
    return np.concatenate(segments)
