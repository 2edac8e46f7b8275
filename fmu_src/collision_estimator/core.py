r"""Disturbance-observer collision-force estimator (Koike et al., Procedia CIRP 14, 2014).

This module knows nothing of FMI.  The same :class:`CollisionEstimator` object
serves the FMU (per-sample :meth:`~CollisionEstimator.step`, plain floats and
``math``), the offline vectorized path (:meth:`~CollisionEstimator.run`, numpy
and ``scipy.signal.lfilter`` over whole arrays) and the tests.  Both paths use
one set of coefficients and one state, so a run may switch between them.

Continuous-time structure (eq. 9 of the paper)
----------------------------------------------
With the thrust force :math:`F_{in} = (2\pi/l) K_{tn} I_{ref}` and one cutoff
:math:`g` for all three filters,

.. math::

    \hat v &= \frac{g s}{s+g} z                              && \text{pseudo-derivative}\\
    F_{in,f} &= \frac{g}{s+g} F_{in}                          && \text{input-side LPF (aligns thrust with inertia)}\\
    \hat F_l &= \frac{g}{s+g}\left(F_{in,f} + g M_{an}\hat v\right) - g M_{an}\hat v && \text{DOB}\\
    \hat F_{col} &= \hat F_l - M_{zn} g_{grav} - (D_{an}\hat v + C_{an}\,\mathrm{sgn}\,\hat v)

so that :math:`\hat F_l = \left(\frac{g}{s+g}\right)^2 (F_{in} - M_{an} s^2 z)`: thrust and
inertia force pass through the same second-order low-pass, and no raw
second derivative of the position is ever formed.

Discretization: Tustin (bilinear), sample time h
------------------------------------------------
With :math:`s \to \frac{2}{h}\frac{1-z^{-1}}{1+z^{-1}}` and

.. math::  \alpha = \frac{g h}{2 + g h},\quad \beta = \frac{g h - 2}{g h + 2},\quad
           \gamma = \frac{2 g}{2 + g h}

the low-pass is :math:`\alpha(1+z^{-1})/(1+\beta z^{-1})` and the
pseudo-derivative :math:`\gamma(1-z^{-1})/(1+\beta z^{-1})`.  Each filter is run in
transposed direct form II (one state each), exactly as ``scipy.signal.lfilter``
runs it, so the two paths agree to rounding::

    F_in[k]   = kf * I[k]                          kf = 2*pi*Ktn/l
    F_f[k]    = alpha*F_in[k] + s1[k-1]            s1[k] = alpha*F_in[k] - beta*F_f[k]
    v[k]      = gamma*(z[k] - z[k-1]) + sv[k-1]    sv[k] = -beta*v[k]
    w[k]      = F_f[k] + g*Man*v[k]
    y[k]      = alpha*w[k] + s2[k-1]               s2[k] = alpha*w[k] - beta*y[k]
    F_l[k]    = y[k] - g*Man*v[k]
    F_col[k]  = F_l[k] - Mzn*g_grav - Dan*v[k] - Can*sgn(v[k])

Tustin keeps the filters' DC gains exact and maps the cutoff with a warping of
tan(g*h/2)/(g*h/2) - 1 = 0.3 % at the paper's g*h = 0.1875.  The first sample
primes all states at steady state (the axis at rest, holding that current, at
that position), so a run that starts at z != 0 or with a holding current on a
vertical axis gives no start-up transient.

Detection
---------
A sample is *exceeding* when ``F_col > threshold`` or ``F_col < threshold_lower``,
except during the first ``settle_time`` after a reset, while the filters settle
from the primed first sample (a noisy first current sample is an outlier on the
filtered scale: the unfiltered noise is about 3x the filtered sigma).
When ``consecutive`` successive samples exceed on the same side, a detection is
counted and the ``collision`` alarm latches.  It stays set until a sample with
``acknowledge`` true, which clears the alarm and both run counters (that sample
is not counted).  The sample index of the detection that set the alarm is
``detection_index`` (time ``start_time + detection_index * h``).

Detector 1: whitened matched-filter GLR bank
--------------------------------------------
The idle estimate is strongly autocorrelated (rho_1 ~ 0.99), so the paper's
amplitude rule spends most of its margin on slow noise.  With ``detector = 1``
the estimate is first whitened by an AR model fitted to idle runs
(``dobguard calibrate --budget``)::

    x[k] = F_col[k] - glr_mean
    r[k] = (x[k] - sum_{i=1..16} a_i x[k-i]) / glr_sigma          a_i = whiten_i

(white, unit variance on idle data).  A collision is a force step or ramp
starting at an unknown sample; as the estimate sees it, it is that force through
the DOB's low-pass (g/(s+g))^2, and after whitening a known shape q_j
(j samples after the onset).  For each shape and each window
L in :data:`GLR_WINDOWS` (onset L-1 samples ago) the matched filter::

    T_L[k] = sum_{j=0..L-1} q_j r[k-L+1+j] / ||q_{0..L-1}||

is, for unknown amplitude, the generalized likelihood-ratio statistic
sqrt(2 ln LR) of "this shape started L-1 samples ago" against "noise only"
(signed: a positive amplitude gives a positive T).  ``glr_statistic`` is the
output of largest magnitude over the bank.  A collision opposes the motion, so
the test is one-sided by the direction of motion: a sample exceeds when
``glr_statistic > glr_threshold`` while ``v^ >= -velocity_deadband``, or
``glr_statistic < -glr_threshold`` while ``v^ <= velocity_deadband`` (both
sides near rest).  The first sample of each run of exceedances is a detection
(``consecutive`` is the paper rule's alone).  The whitening history
starts at the first sample's value and the bank's at zero, so a start raises
nothing; ``settle_time`` applies as for the paper's rule.  The Coulomb term
must be smoothed (``velocity_deadband`` > 0): a sign step of Can is a step of
~20 innovation sigmas.

Cutting (the NC's ``cutting`` input)
------------------------------------
A cutting load is a force on the axis like a collision, with tooth-passing
harmonics the idle noise model does not hold.  While ``cutting`` is true, both
detectors apply the paper's rule (``threshold``, ``threshold_lower``,
``consecutive``) to the change from the cutting level::

    L[k] = L[k-1] + lam ((F_col[k] - m) - L[k-1])      lam = min(1, h / cutting_time_constant)
    test = F_col[k] - L[k]

(m: ``glr_mean`` for detector 1, the thresholds' midpoint for detector 0; L
starts from 0 at each cut entry).  Detection pauses for ``cutting_settle`` after
each change of ``cutting`` (entry and exit), and detector 1's bank receives
zero residuals while cutting and in the pause after it, so the cut's harmonics
never reach it.

Adaptation (``adapt = 1``)
--------------------------
The nominal model's change is learnt in four terms scaled to their bands (``s_i = adapt_band *
nominal_i``; the static force's nominal is ``Can + |Mzn g|``)::

    phi[k] = [s0, s1 v[k], s2 sgn(v[k]), s3 a[k]]     a[k] = gamma (v[k] - v[k-1]) + sa; sa = -beta a[k]
    F_col[k] = F_col,nominal[k] - phi[k] . theta
    A = lam A + w (phi phi' + rho^2 I),  b = lam b + w phi F_col,nominal,  theta = A^-1 b (LDL')

(``w = h / adapt_time``, ``lam = 1 - w``, ``rho = adapt_prior``; A starts at rho^2 I) on the samples
that learn: moving (``|v| > velocity_deadband``), not cutting nor in its pause, after ``settle_time``,
no alarm latched, and the previous estimate within ``adapt_guard`` of the paper thresholds' half band
from their midpoint; the mass term only where ``|a| > adapt_acceleration``.  Detector 1 divides its
innovation ``u`` by ``sqrt(var)``, ``var += w (u^2 - var)`` on the same samples, and each filter's
sum by its tracked norm: ``T_f = sum_f / (norm_f sqrt(V_f))``, where ``V_f`` tracks the variance of
``t_f = sum_f / norm_f`` (1 at nominal) as ``V_f += W (t_f^2 - V_f)``, ``W = min(1, 16 w)``, on every
16th sample index that learns (a change of the noise changes the estimate's spectrum, not only its scale:
the long windows' sums grow more than the innovation).  Detector 0 with ``force_collision_sigma`` (sigma0)
> 0 tracks F_col's variance about the thresholds' midpoint m on the same samples and tests in the
calibration's units: ``test = m + (test - m) sigma0 / sqrt(var)``, ``var += w ((F_col - m)^2 - var)``
(its guard in the same scale).  docs/detectors.md says what it can absorb and what not.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Iterable, Iterator

from .variables import DEFAULTS, PARAMETERS, PRESETS, WHITEN_ORDER

if TYPE_CHECKING:  # numpy is needed by the vectorized path only, not inside the FMU
    import numpy as np

#: Largest cutoff*sample_time accepted: beyond ~1 rad the Tustin warping of the
#: corner exceeds 9 % and the corner approaches the Nyquist frequency pi/h.
MAX_CUTOFF_TIMES_STEP = 1.0
#: host_step: a sample within HOST_SNAP*h of the communication point's own instant takes its inputs exactly.
HOST_SNAP = 1e-6

#: Windows (samples since the onset, plus one) of the GLR bank: 1 to 128, about
#: sqrt(2) apart, so any onset is within a factor of 1.5 of a window's.
GLR_WINDOWS = (1, 2, 3, 4, 6, 8, 12, 16, 24, 32, 48, 64, 96, 128)
#: Longest window: the length of the whitened-residual history.
GLR_HISTORY = GLR_WINDOWS[-1]
#: Detector 1's filters: a step per window, a ramp for each window of 2 samples or more.
GLR_FILTERS = 2 * len(GLR_WINDOWS) - 1
#: With the adaptation, the filters' variances learn on sample indices that are multiples of this
#: (the long windows' sums change little in 2 ms; the offline path's selection runs between them).
ADAPT_FILTER_EVERY = 16

#: Sample index of the last change of ``cutting`` before there was one.
NO_EDGE = -(1 << 62)

#: Samples processed at a time by :meth:`CollisionEstimator.run`: keeps the
#: temporaries in cache and the memory bounded whatever the trace length.
CHUNK = 1 << 16


class ParameterError(ValueError):
    """A parameter value is impossible; the message names the parameter."""


class InputError(ValueError):
    """An input sample is not finite; the message names the input and sample."""


class StateError(ValueError):
    """A state given to :meth:`CollisionEstimator.set_state` is not one the estimator produces; the
    message names the field (the C twin's restore check, model_check_state, says the same)."""


#: Most samples a restored counter may hold (model.h DOB_MAX_SAMPLE_INDEX): 2**53.
MAX_SAMPLE_INDEX = 1 << 53


class _StateCheck:
    # model.h's dob_check_* helpers: the same tests, the same messages.
    def __init__(self, label: str, state: dict[str, Any]):
        self.label, self.state = label, state

    def within(self, field: str, lo: int, hi: int, value: Any = None) -> int:
        x = self.state[field] if value is None else value
        if isinstance(x, float) and x.is_integer():
            x = int(x)
        if not isinstance(x, int):
            raise StateError(f"{self.label}: {field} = {x!r} is not an integer")
        if not lo <= x <= hi:
            raise StateError(f"{self.label}: {field} = {int(x)} is outside [{lo}, {hi}]")
        return int(x)

    def finite(self, field: str) -> float:
        x = self.state[field]
        if isinstance(x, bool) or not isinstance(x, (int, float)):
            raise StateError(f"{self.label}: {field} = {x!r} is not a number")
        if not math.isfinite(x):
            raise StateError(f"{self.label}: {field} = {float(x)!r} is not finite")
        return float(x)

    def finite_list(self, field: str, length: int) -> list[float]:
        xs = self.state[field]
        if not isinstance(xs, (list, tuple)) or len(xs) != length:
            n = len(xs) if isinstance(xs, (list, tuple)) else "no"
            raise StateError(f"{self.label}: {field} needs {length} values, got {n}")
        for i, x in enumerate(xs):
            if isinstance(x, bool) or not isinstance(x, (int, float)):
                raise StateError(f"{self.label}: {field}[{i}] = {x!r} is not a number")
            if not math.isfinite(x):
                raise StateError(f"{self.label}: {field}[{i}] = {float(x)!r} is not finite")
        return [float(x) for x in xs]


@dataclass(frozen=True)
class EstimatorParameters:
    """Validated nominal model and detector settings (see ``variables.py`` for units)."""

    torque_constant: float
    lead: float
    mass_total: float
    mass_stage: float
    damping: float
    coulomb: float
    gravity: float
    cutoff: float
    threshold: float
    threshold_lower: float
    consecutive: int
    sample_time: float
    settle_time: float
    velocity_deadband: float
    detector: int
    glr_mean: float
    glr_sigma: float
    glr_threshold: float
    cutting_time_constant: float
    cutting_settle: float
    input_interpolation: int
    calibration_step: float
    adapt: int
    adapt_time: float
    adapt_guard: float
    adapt_band: float
    adapt_acceleration: float
    adapt_prior: float
    force_collision_sigma: float
    whiten_1: float
    whiten_2: float
    whiten_3: float
    whiten_4: float
    whiten_5: float
    whiten_6: float
    whiten_7: float
    whiten_8: float
    whiten_9: float
    whiten_10: float
    whiten_11: float
    whiten_12: float
    whiten_13: float
    whiten_14: float
    whiten_15: float
    whiten_16: float

    @property
    def whitening(self) -> tuple[float, ...]:
        """The AR coefficients a_1 .. a_16 of the whitening filter."""
        return tuple(getattr(self, f"whiten_{i}") for i in range(1, WHITEN_ORDER + 1))

    @classmethod
    def from_values(cls, **values: Any) -> "EstimatorParameters":
        """Build from keyword values, defaults from the variable table, and validate.

        Raises
        ------
        ParameterError
            Unknown name, non-finite value or impossible value; the message
            names the parameter.
        """
        unknown = set(values) - set(DEFAULTS)
        if unknown:
            raise ParameterError(f"unknown estimator parameter(s): {', '.join(sorted(unknown))}; "
                                 f"known: {', '.join(DEFAULTS)}")
        merged = {**DEFAULTS, **values}
        clean: dict[str, Any] = {}
        for var in PARAMETERS:
            raw = merged[var.name]
            if var.type == "Integer":
                if isinstance(raw, bool) or not float(raw).is_integer():
                    raise ParameterError(f"parameter '{var.name}' must be an integer, got {raw!r}")
                clean[var.name] = int(raw)
            else:
                try:
                    value = float(raw)
                except (TypeError, ValueError):
                    raise ParameterError(f"parameter '{var.name}' must be a number, got {raw!r}") from None
                if not math.isfinite(value):
                    raise ParameterError(f"parameter '{var.name}' must be finite, got {value!r}")
                clean[var.name] = value
            check_range(var, clean[var.name])
        p = cls(**clean)
        p._check()
        return p

    def _check(self) -> None:
        for name in ("torque_constant", "lead", "mass_total", "cutoff", "sample_time"):
            if getattr(self, name) <= 0.0:
                raise ParameterError(f"parameter '{name}' must be > 0, got {getattr(self, name)!r}")
        for name in ("mass_stage", "damping", "coulomb", "velocity_deadband", "settle_time", "cutting_settle"):
            if getattr(self, name) < 0.0:
                raise ParameterError(f"parameter '{name}' must be >= 0, got {getattr(self, name)!r}")
        if self.mass_stage > self.mass_total:
            raise ParameterError(f"parameter 'mass_stage' ({self.mass_stage} kg) exceeds "
                                 f"'mass_total' ({self.mass_total} kg): the total includes the stage")
        if self.consecutive < 1:
            raise ParameterError(f"parameter 'consecutive' must be >= 1, got {self.consecutive}")
        if self.threshold_lower >= self.threshold:
            raise ParameterError(f"parameter 'threshold_lower' ({self.threshold_lower} N) must be "
                                 f"below 'threshold' ({self.threshold} N)")
        if self.detector == 1:
            for name in ("glr_sigma", "glr_threshold", "velocity_deadband"):
                if getattr(self, name) <= 0.0:
                    raise ParameterError(f"parameter '{name}' must be > 0 with detector = 1, "
                                         f"got {getattr(self, name)!r}")
        if self.adapt == 1:
            if self.adapt_time < self.sample_time:
                raise ParameterError(f"parameter 'adapt_time' ({self.adapt_time!r} s) must be at least "
                                     f"'sample_time' ({self.sample_time!r} s) with adapt = 1")
            if self.adapt_band <= 0.0:
                raise ParameterError(f"parameter 'adapt_band' must be > 0 with adapt = 1, got {self.adapt_band!r}")
        gh = self.cutoff * self.sample_time
        if gh > MAX_CUTOFF_TIMES_STEP:
            raise ParameterError(
                f"parameter 'cutoff' = {self.cutoff} rad/s is too high for sample_time = "
                f"{self.sample_time} s: cutoff*sample_time = {gh:.3g} > {MAX_CUTOFF_TIMES_STEP} "
                f"(Nyquist is pi/h = {math.pi / self.sample_time:.4g} rad/s)")

    def as_dict(self) -> dict[str, Any]:
        """Parameters as a plain dict (JSON-ready)."""
        return {v.name: getattr(self, v.name) for v in PARAMETERS}


@dataclass(frozen=True)
class Coefficients:
    """Tustin coefficients shared by the per-sample and the vectorized path."""

    alpha: float        # LPF numerator, both taps
    beta: float         # pole term of all three filters (denominator 1 + beta z^-1)
    gamma: float        # pseudo-derivative gain, 1/s
    thrust_gain: float  # kf = 2 pi Ktn / l, N/A
    g_mass: float       # g * Man, N/(m/s)
    force_gravity: float  # Mzn * g_grav, N

    @classmethod
    def tustin(cls, p: EstimatorParameters) -> "Coefficients":
        """Discretize the continuous filters of eq. (9) at ``p.sample_time``."""
        gh = p.cutoff * p.sample_time
        return cls(alpha=gh / (2.0 + gh), beta=(gh - 2.0) / (gh + 2.0),
                   gamma=2.0 * p.cutoff / (2.0 + gh),
                   thrust_gain=2.0 * math.pi * p.torque_constant / p.lead,
                   g_mass=p.cutoff * p.mass_total, force_gravity=p.mass_stage * p.gravity)


def glr_bank(coef: Coefficients, whitening: tuple[float, ...]) -> tuple[tuple[int, tuple[float, ...], float], ...]:
    """The matched filters of detector 1: ``(window L, taps q_0..q_{L-1}, norm)`` each.

    The shapes are a unit force step and a unit force ramp (1, 2, 3, ... N per
    sample) from zero, through the estimator's low-pass twice (the DOB's
    (g/(s+g))^2, TDF-II as in :meth:`CollisionEstimator.step`), then through the
    whitening filter with zero history.  Per window: the step, then the ramp
    (omitted for L = 1, where both are one sample).  ``norm`` is the Euclidean
    norm of the taps, summed in order; the statistic is ``(sum_j q_j r_j) / norm``.

    Parameters
    ----------
    coef : Coefficients
        The estimator's Tustin coefficients (alpha, beta of the low-pass).
    whitening : tuple of float
        a_1 .. a_16.
    """
    a, b = coef.alpha, coef.beta
    n = GLR_HISTORY
    whitened = []
    for ramp in (False, True):
        s1 = s2 = 0.0
        seen = []
        for j in range(n):
            u = float(j + 1) if ramp else 1.0
            # two low-passes in series: y = alpha u + s; s = alpha u - beta y
            y1 = a * u + s1
            s1 = a * u - b * y1
            y2 = a * y1 + s2
            s2 = a * y1 - b * y2
            seen.append(y2)
        q = []
        for j in range(n):
            acc = 0.0
            for i in range(min(j, WHITEN_ORDER)):
                acc += whitening[i] * seen[j - 1 - i]
            q.append(seen[j] - acc)
        whitened.append(q)
    filters = []
    for window in GLR_WINDOWS:
        for ramp in (False, True):
            if ramp and window == 1:
                continue
            taps = tuple(whitened[ramp][:window])
            ss = 0.0
            for t in taps:
                ss += t * t
            filters.append((window, taps, math.sqrt(ss)))
    return tuple(filters)


@dataclass
class EstimatorResult:
    """Outputs of :meth:`CollisionEstimator.run`, one entry per input sample.

    Attributes
    ----------
    force_disturbance, force_collision, velocity : numpy.ndarray
        F_l^ [N], F_col^ [N], v^ [m/s].
    collision : numpy.ndarray of bool
        The latched alarm after each sample.
    exceeding : numpy.ndarray of bool
        Sample beyond a threshold (acknowledged samples are never exceeding).
    statistic : numpy.ndarray
        Detector 1's ``glr_statistic`` (zeros with detector 0).
    detections : numpy.ndarray of int
        Absolute sample indices (counted from the last reset) of all detections.
    first_index : int
        Absolute sample index of the first sample in this result.
    """

    force_disturbance: "np.ndarray"
    force_collision: "np.ndarray"
    velocity: "np.ndarray"
    collision: "np.ndarray"
    exceeding: "np.ndarray"
    detections: "np.ndarray"
    first_index: int
    statistic: "np.ndarray"


_STATE_KEYS = ("primed", "s1", "sv", "s2", "z_prev", "run_up", "run_lo", "latched",
               "detection_index", "detection_count", "sample_index", "start_time",
               "whiten_history", "residual_history", "statistic", "cutting", "cutting_level", "cutting_edge",
               "host_primed", "host_time", "host_current_ref", "host_position",
               "adapt_velocity", "adapt_acceleration_state", "adapt_information", "adapt_vector",
               "adapt_parameters", "adapt_variance", "adapt_filter_variance", "adapt_quiet")

#: The adaptation's outputs, in the order of :attr:`CollisionEstimator.adaptation`.
ADAPTATION_OUTPUTS = ("adapt_force_offset", "adapt_damping_ratio", "adapt_coulomb_ratio", "adapt_mass_ratio",
                      "adapt_sigma_ratio", "model_health")

#: Terms the adaptation learns (static force, viscous, Coulomb, mass) and the entries of the upper
#: triangle of their information matrix, row by row (00 01 02 03 11 12 13 22 23 33).
ADAPT_TERMS = 4
ADAPT_INFO = ADAPT_TERMS * (ADAPT_TERMS + 1) // 2


def _tri(i: int, j: int) -> int:
    # index of A_ij (i <= j) in the packed upper triangle
    return i * ADAPT_TERMS - i * (i - 1) // 2 + (j - i)


def adapt_solve(info: list[float], vec: list[float]) -> tuple[list[float], list[float]]:
    """Solve ``A theta = b`` for the packed symmetric ``A`` by LDL^T without pivoting (A is positive
    definite: the prior is on its diagonal); the C twin (core.c adapt_solve) runs the same operations.

    Returns
    -------
    theta, pivots : list of float
        The solution and the pivots d_j of the factorization (all > 0 for a positive definite A).
    """
    m = ADAPT_TERMS
    low = [[0.0] * m for _ in range(m)]
    d = [0.0] * m
    for j in range(m):
        acc = info[_tri(j, j)]
        for k in range(j):
            acc -= low[j][k] * low[j][k] * d[k]
        d[j] = acc
        for i in range(j + 1, m):
            acc = info[_tri(j, i)]
            for k in range(j):
                acc -= low[i][k] * low[j][k] * d[k]
            low[i][j] = acc / d[j]
    # L y = b, then L^T theta = D^-1 y
    y = [0.0] * m
    for i in range(m):
        acc = vec[i]
        for k in range(i):
            acc -= low[i][k] * y[k]
        y[i] = acc
    theta = [0.0] * m
    for i in range(m - 1, -1, -1):
        acc = y[i] / d[i]
        for k in range(i + 1, m):
            acc -= low[k][i] * theta[k]
        theta[i] = acc
    return theta, d


class CollisionEstimator:
    """The paper's DOB collision-force estimator and threshold detector.

    Parameters
    ----------
    preset : str, optional
        ``"x"`` (default values) or ``"z"``: the paper's nominal axis models.
    **parameters
        Any parameter of the variable table (``torque_constant``, ``lead``,
        ``mass_total``, ``mass_stage``, ``damping``, ``coulomb``, ``gravity``,
        ``cutoff``, ``threshold``, ``threshold_lower``, ``consecutive``,
        ``sample_time``, ``velocity_deadband``, ``detector``, ``glr_*``,
        ``whiten_*``); overrides the preset.

    Raises
    ------
    ParameterError
        An unknown preset or parameter, or an impossible value.
    """

    __slots__ = ("params", "coef", "_c", "_thr", "_thr_lo", "_n_req", "_deadband", "_n_settle",
                 "_primed", "_s1", "_sv", "_s2", "_z_prev", "_run_up", "_run_lo", "_latched",
                 "_det_index", "_det_count", "_n", "start_time",
                 "_glr", "_whiten", "_hx", "_rbuf", "_rpos", "_stat", "bank",
                 "_lam", "_n_cut_settle", "_cut_mid", "_rule", "_cut", "_level", "_cut_edge",
                 "_interp", "_host_primed", "_host_t", "_host_c", "_host_p",
                 "_adapt", "_a_scale", "_a_lam", "_a_w", "_a_prior", "_a_guard", "_a_mid", "_a_info0", "_a_acc",
                 "_a_vprev", "_a_sa", "_theta", "_info", "_vec", "_var", "_fvar", "_a_wf", "_quiet", "_learn",
                 "_a_sigma0")

    def __init__(self, preset: str | None = None, **parameters: Any) -> None:
        base: dict[str, Any] = {}
        if preset is not None:
            if preset not in PRESETS:
                raise ParameterError(f"unknown estimator preset '{preset}'; known: {', '.join(PRESETS)}")
            base = dict(PRESETS[preset])
        self.params = EstimatorParameters.from_values(**{**base, **parameters})
        self.coef = Coefficients.tustin(self.params)
        c = self.coef
        # One tuple unpacked per step is cheaper than eight attribute loads.
        self._c = (c.alpha, c.beta, c.gamma, c.thrust_gain, c.g_mass, c.force_gravity,
                   self.params.damping, self.params.coulomb)
        self._thr = self.params.threshold
        self._thr_lo = self.params.threshold_lower
        self._n_req = self.params.consecutive
        self._deadband = self.params.velocity_deadband
        self._n_settle = math.ceil(self.params.settle_time / self.params.sample_time - 1e-9)
        self._glr = self.params.detector == 1
        self._whiten = self.params.whitening
        self.bank = glr_bank(self.coef, self._whiten) if self._glr else ()
        if self._glr:
            self._thr, self._thr_lo, self._n_req = self.params.glr_threshold, -self.params.glr_threshold, 1
        # While cutting: the level L (relative to the idle mean) tracked by L += lam (F_col - mean - L)
        # is subtracted and both detectors apply the paper's rule to the change.
        self._lam = min(1.0, self.params.sample_time / self.params.cutting_time_constant)
        self._n_cut_settle = math.ceil(self.params.cutting_settle / self.params.sample_time - 1e-9)
        self._cut_mid = self.params.glr_mean if self._glr else \
            (self.params.threshold + self.params.threshold_lower) / 2.0
        self._rule = (self.params.threshold, self.params.threshold_lower, self.params.consecutive)
        self._interp = self.params.input_interpolation == 1
        # Adaptation: the terms in units of their bands (scale_i = band * nominal_i, static force: band *
        # (Can + |Mzn g|)), so theta_i = 1 is one band away; forgetting lam = 1 - h/tau, the prior rho^2 per
        # unit theta^2 on the diagonal; learning pauses after an estimate at guard x the paper thresholds' half
        # band from their midpoint (both detectors: a model mismatch raises detector 1's statistic as a collision does).
        p = self.params
        self._adapt = p.adapt == 1
        band = p.adapt_band
        self._a_scale = (band * (p.coulomb + abs(c.force_gravity)), band * p.damping, band * p.coulomb,
                         band * p.mass_total)
        self._a_w = p.sample_time / p.adapt_time
        self._a_lam = 1.0 - self._a_w
        self._a_wf = min(1.0, ADAPT_FILTER_EVERY * self._a_w)
        rho2 = p.adapt_prior * p.adapt_prior
        self._a_prior = self._a_w * rho2
        self._a_info0 = [rho2 if i == j else 0.0 for i in range(ADAPT_TERMS) for j in range(i, ADAPT_TERMS)]
        self._a_acc = p.adapt_acceleration
        self._a_mid = (p.threshold + p.threshold_lower) / 2.0
        self._a_guard = p.adapt_guard * ((p.threshold - p.threshold_lower) / 2.0)
        # detector 0: the thresholds' scale follows F_col's tracked sigma over the calibration's (0: fixed)
        self._a_sigma0 = p.force_collision_sigma if self._adapt and not self._glr else 0.0
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self, start_time: float = 0.0) -> None:
        """Forget all history; the next sample primes the filters at steady state.

        Parameters
        ----------
        start_time : float
            Time of sample 0 [s]; sample n is at ``start_time + n * sample_time``.
        """
        self._primed = False
        self._s1 = self._sv = self._s2 = self._z_prev = 0.0
        self._run_up = self._run_lo = 0
        self._latched = False
        self._det_index = -1
        self._det_count = 0
        self._n = 0
        self.start_time = float(start_time)
        # Detector 1: whitening history x[k-1..k-16] (most recent first) and the
        # residuals r, twice over so the last L of them are one slice.
        self._hx = [0.0] * WHITEN_ORDER
        self._rbuf = [0.0] * (2 * GLR_HISTORY)
        self._rpos = GLR_HISTORY - 1
        self._stat = 0.0
        self._cut = False
        self._level = 0.0
        self._cut_edge = NO_EDGE
        # host_step: the inputs of the last communication point (none yet: the first step holds)
        self._host_primed = False
        self._host_t = self._host_c = self._host_p = 0.0
        # adaptation: the acceleration regressor's filter, the weighted sums (prior alone), the terms at
        # nominal, the tracked variance at glr_sigma^2 (detector 0: force_collision_sigma^2), the filters'
        # variances at 1
        self._a_vprev = self._a_sa = 0.0
        self._info = list(self._a_info0)
        self._vec = [0.0] * ADAPT_TERMS
        self._theta = [0.0] * ADAPT_TERMS
        sigma0 = self._a_sigma0 if self._a_sigma0 > 0.0 else self.params.glr_sigma
        self._var = sigma0 * sigma0
        self._fvar = [1.0] * GLR_FILTERS
        self._quiet = True
        self._learn = False

    def _prime(self, current_ref: float, position: float) -> None:
        # Steady state of the TDF-II filters for constant inputs, axis at rest.
        a, b = self.coef.alpha, self.coef.beta
        f0 = self.coef.thrust_gain * current_ref
        self._s1 = (a - b) * f0
        self._s2 = (a - b) * f0
        self._sv = 0.0
        self._z_prev = position
        self._primed = True

    def get_state(self) -> dict[str, Any]:
        """Full internal state as plain Python values (JSON-serializable)."""
        return {"primed": self._primed, "s1": self._s1, "sv": self._sv, "s2": self._s2,
                "z_prev": self._z_prev, "run_up": self._run_up, "run_lo": self._run_lo,
                "latched": self._latched, "detection_index": self._det_index,
                "detection_count": self._det_count, "sample_index": self._n,
                "start_time": self.start_time, "whiten_history": list(self._hx),
                "residual_history": self._residuals(), "statistic": self._stat,
                "cutting": self._cut, "cutting_level": self._level, "cutting_edge": self._cut_edge,
                "host_primed": self._host_primed, "host_time": self._host_t,
                "host_current_ref": self._host_c, "host_position": self._host_p,
                "adapt_velocity": self._a_vprev, "adapt_acceleration_state": self._a_sa,
                "adapt_information": list(self._info), "adapt_vector": list(self._vec),
                "adapt_parameters": list(self._theta), "adapt_variance": self._var,
                "adapt_filter_variance": list(self._fvar), "adapt_quiet": self._quiet}

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore a state from :meth:`get_state` (values are copied).

        A state is input (a host's checkpoint file): every field is checked against what the
        estimator produces, in the order and with the messages of the C twin's restore check.

        Raises
        ------
        StateError
            Naming the first field that is not one a run produces; the estimator is unchanged.
        """
        missing = set(_STATE_KEYS) - set(state)
        if missing:
            raise StateError(f"estimator state lacks {', '.join(sorted(missing))}")
        check = _StateCheck("estimator state", state)
        # sample_index first: the counters are bounded by it
        n = check.within("sample_index", 0, MAX_SAMPLE_INDEX)
        primed = check.within("primed", 0, 1)
        s1, sv, s2, z_prev = check.finite("s1"), check.finite("sv"), check.finite("s2"), check.finite("z_prev")
        run_up, run_lo = check.within("run_up", 0, n), check.within("run_lo", 0, n)
        latched = check.within("latched", 0, 1)
        # the latched alarm's sample, -1 with none
        det_index = check.within("detection_index", 0, n - 1) if latched else check.within("detection_index", -1, -1)
        det_count = check.within("detection_count", 0, n)
        start_time = check.finite("start_time")
        hx = check.finite_list("whiten_history", WHITEN_ORDER)
        rh = check.finite_list("residual_history", GLR_HISTORY)
        stat = check.finite("statistic")
        cutting, level = check.within("cutting", 0, 1), check.finite("cutting_level")
        edge = state["cutting_edge"]
        # the sample of the last change of cutting, NO_EDGE before the first
        edge = NO_EDGE if edge == NO_EDGE else check.within("cutting_edge", 0, n - 1)
        host_primed = check.within("host_primed", 0, 1)
        host_t, host_c = check.finite("host_time"), check.finite("host_current_ref")
        host_p = check.finite("host_position")
        a_vprev, a_sa = check.finite("adapt_velocity"), check.finite("adapt_acceleration_state")
        info, vec, theta, var, fvar = _checked_learnt(check)
        quiet = check.within("adapt_quiet", 0, 1)
        # all checked: now the estimator changes
        self._primed, self._s1, self._sv, self._s2, self._z_prev = bool(primed), s1, sv, s2, z_prev
        self._run_up, self._run_lo, self._latched = run_up, run_lo, bool(latched)
        self._det_index, self._det_count, self._n, self.start_time = det_index, det_count, n, start_time
        self._hx = hx
        self._rbuf = rh + rh
        self._rpos = GLR_HISTORY - 1
        self._stat = stat
        self._cut, self._level, self._cut_edge = bool(cutting), level, edge
        self._host_primed, self._host_t, self._host_c, self._host_p = bool(host_primed), host_t, host_c, host_p
        self._a_vprev, self._a_sa, self._info, self._vec, self._theta = a_vprev, a_sa, info, vec, theta
        self._var, self._fvar, self._quiet = var, fvar, bool(quiet)

    def learnt(self) -> dict[str, Any]:
        """The adaptation's learnt model: the weighted sums, the terms, the innovation variance and the
        filters' variances (the ``adapt_*`` fields of :meth:`get_state` a later run may start from,
        :meth:`load_learnt`)."""
        return {"adapt_information": list(self._info), "adapt_vector": list(self._vec),
                "adapt_parameters": list(self._theta), "adapt_variance": self._var,
                "adapt_filter_variance": list(self._fvar)}

    def load_learnt(self, learnt: dict[str, Any]) -> None:
        """Start the adaptation from a model another run of the same parameters learnt (:meth:`learnt`),
        as a host that keeps the learnt model across runs would; nothing else of the state changes.

        Raises
        ------
        StateError
            A field that is not one a run produces (the restore check's words); nothing changes.
        """
        self._info, self._vec, self._theta, self._var, self._fvar = _checked_learnt(_StateCheck("learnt model", learnt))

    def _residuals(self) -> list[float]:
        # The last GLR_HISTORY whitened residuals, oldest first.
        p = self._rpos
        return self._rbuf[p + 1:p + 1 + GLR_HISTORY]

    # -------------------------------------------------------------- read-outs
    @property
    def collision(self) -> bool:
        """The latched alarm."""
        return self._latched

    @property
    def sample_index(self) -> int:
        """Number of samples processed since the last reset."""
        return self._n

    @property
    def detection_index(self) -> int:
        """Sample index of the detection that set the latched alarm (-1: no alarm)."""
        return self._det_index

    @property
    def detection_time(self) -> float:
        """Time of the detection that set the latched alarm [s] (-1.0: no alarm)."""
        if self._det_index < 0:
            return -1.0
        return self.start_time + self._det_index * self.params.sample_time

    @property
    def detection_count(self) -> int:
        """Number of detections since the last reset (acknowledge does not clear it)."""
        return self._det_count

    @property
    def statistic(self) -> float:
        """Detector 1's ``glr_statistic`` of the last sample (0.0 with detector 0)."""
        return self._stat

    @property
    def adaptation(self) -> tuple[float, float, float, float, float, int]:
        """The adaptation's outputs: ``adapt_force_offset`` [N], ``adapt_damping_ratio``,
        ``adapt_coulomb_ratio``, ``adapt_mass_ratio``, ``adapt_sigma_ratio`` and ``model_health``
        (bits 1, 2, 4, 8, 16: static force, damping, Coulomb, mass, sigma beyond ``adapt_band``)."""
        th = self._theta
        band = self.params.adapt_band
        # theta_i is in bands of nominal_i: ratio = (nominal + band nominal theta) / nominal
        ratios = [1.0 + band * th[i] for i in (1, 2, 3)]
        sigma = 1.0
        if self._adapt and self._glr:
            sigma = math.sqrt(self._var) / self.params.glr_sigma
        elif self._a_sigma0 > 0.0:
            sigma = math.sqrt(self._var) / self._a_sigma0
        health = 0
        for i in range(ADAPT_TERMS):
            if th[i] > 1.0 or th[i] < -1.0:
                health += 1 << i
        if sigma - 1.0 > band or sigma - 1.0 < -band:
            health += 16
        return self._a_scale[0] * th[0], ratios[0], ratios[1], ratios[2], sigma, health

    @property
    def exceeding(self) -> bool:
        """Whether the last sample was beyond a threshold."""
        return self._run_up > 0 or self._run_lo > 0

    def time_of(self, index: int) -> float:
        """Time of sample ``index`` [s]: ``start_time + index * sample_time``."""
        return self.start_time + index * self.params.sample_time

    # ------------------------------------------------------- per-sample path
    def step(self, current_ref: float, position: float, acknowledge: bool = False, cutting: bool = False
             ) -> tuple[float, float, float, bool]:
        """Process one sample (plain floats and ``math``; this runs inside the FMU).

        Parameters
        ----------
        current_ref : float
            Current reference of this sample [A].
        position : float
            Encoder position of this sample [m].
        acknowledge : bool
            Clear the alarm and the counters at this sample.
        cutting : bool
            The NC's cutting signal at this sample.

        Returns
        -------
        force_disturbance, force_collision, velocity : float
            F_l^ [N], F_col^ [N], v^ [m/s] of this sample.
        collision : bool
            The latched alarm after this sample.

        Notes
        -----
        Inputs are not checked for NaN here, to keep the step cheap: the FMU
        wrapper checks them before calling, and :meth:`run` checks whole arrays.
        """
        if not self._primed:
            self._prime(current_ref, position)
        a, b, c, kf, gm, fg, dmp, cl = self._c
        f_in = kf * current_ref
        f_f = a * f_in + self._s1
        self._s1 = a * f_in - b * f_f
        v = c * (position - self._z_prev) + self._sv
        self._sv = -b * v
        self._z_prev = position
        w = f_f + gm * v
        y = a * w + self._s2
        self._s2 = a * w - b * y
        f_l = y - gm * v
        db = self._deadband
        if db > 0.0:
            sgn = v / db
            sgn = 1.0 if sgn > 1.0 else (-1.0 if sgn < -1.0 else sgn)
        else:
            sgn = 1.0 if v > 0.0 else (-1.0 if v < 0.0 else 0.0)
        f_col = f_l - fg - dmp * v - cl * sgn
        if self._adapt:
            # a^ = gamma (v - v_prev) + sa; sa = -beta a^: (g/(s+g))^2 s^2 z, the mass error's regressor
            acc = c * (v - self._a_vprev) + self._a_sa
            self._a_sa = -b * acc
            self._a_vprev = v
            sc0, sc1, sc2, sc3 = self._a_scale
            p0, p1, p2, p3 = sc0, sc1 * v, sc2 * sgn, sc3 * acc
            th = self._theta
            f_nom = f_col
            # F_col = F_col,nominal - phi . theta (the learnt change of the model)
            f_col = f_nom - (((p0 * th[0] + p1 * th[1]) + p2 * th[2]) + p3 * th[3])

        n = self._n
        self._n = n + 1
        thr, thr_lo, n_req = self._thr, self._thr_lo, self._n_req
        if cutting != self._cut:  # cut entry or exit: the level starts again from zero
            self._cut = cutting
            self._cut_edge = n
            self._level = 0.0
        paused = n - self._cut_edge < self._n_cut_settle  # the pause after a change of cutting
        if self._adapt:
            # learn in non-cutting motion after a quiet sample, outside every pause, with no alarm latched
            self._learn = learn = (not cutting and not paused and n >= self._n_settle and not self._latched
                                   and self._quiet and (v > db or v < -db))
            if learn:
                # the mass only from commanded accelerations (the random force's would teach it to cancel noise)
                amin = self._a_acc
                self._learn_model(p0, p1, p2, p3 if (acc > amin or acc < -amin) else 0.0, f_nom)
            # quiet (the next sample may learn): this sample's estimate stayed within the guard (detector 0
            # with F_col's sigma tracked: in the tracked scale, as its thresholds)
            d = f_col - self._a_mid
            if self._a_sigma0 > 0.0:
                # detector 0: scale = sigma0 / sqrt(var) (this sample's, before it learns: the test's below);
                # var += w ((F_col - mid)^2 - var) where learning (the paper rule's mu +- k sigma, sigma tracked)
                scale = self._a_sigma0 / math.sqrt(self._var)
                if learn:
                    self._var = self._var + self._a_w * (d * d - self._var)
                d = d * scale
            self._quiet = -self._a_guard < d < self._a_guard
        up_ok = lo_ok = True
        if cutting:
            # L += lam ((F_col - mean) - L): the cutting level; the paper's rule on F_col - L
            level = self._level
            self._level = level = level + self._lam * ((f_col - self._cut_mid) - level)
            test = f_col - level
            thr, thr_lo, n_req = self._rule
            if self._glr:  # the bank keeps its histories, muted: the cut's harmonics are not idle noise
                self._glr_step(test, n, True)
        elif self._glr:
            test = self._glr_step(f_col, n, paused)
            # one-sided by the direction of motion (a collision opposes it); both sides near rest
            up_ok, lo_ok = v >= -db, v <= db
        else:
            test = f_col
        if self._a_sigma0 > 0.0:
            # detector 0: test = mid + (test - mid) sigma0 / sqrt(var), in the calibration's units
            test = self._a_mid + (test - self._a_mid) * scale
        if acknowledge:
            self._latched = False
            self._det_index = -1
            self._run_up = self._run_lo = 0
        elif n < self._n_settle or paused:
            # settling after the start or a change of cutting: counters stay at zero
            self._run_up = self._run_lo = 0
        elif up_ok and test > thr:
            self._run_lo = 0
            self._run_up += 1
            if self._run_up == n_req:
                self._detect(n)
        elif lo_ok and test < thr_lo:
            self._run_up = 0
            self._run_lo += 1
            if self._run_lo == n_req:
                self._detect(n)
        else:
            self._run_up = self._run_lo = 0
        return f_l, f_col, v, self._latched

    def _learn_model(self, p0: float, p1: float, p2: float, p3: float, f_nom: float) -> None:
        # A = lam A + w phi phi' + w rho^2 I;  b = lam b + w phi F_col,nominal;  theta = A^-1 b
        lam, w, prior = self._a_lam, self._a_w, self._a_prior
        phi = (p0, p1, p2, p3)
        info, vec = self._info, self._vec
        k = 0
        for i in range(ADAPT_TERMS):
            for j in range(i, ADAPT_TERMS):
                if i == j:
                    info[k] = lam * info[k] + (w * (phi[i] * phi[j]) + prior)
                else:
                    info[k] = lam * info[k] + w * (phi[i] * phi[j])
                k += 1
            vec[i] = lam * vec[i] + w * (phi[i] * f_nom)
        self._theta = adapt_solve(info, vec)[0]

    def _glr_step(self, f_col: float, n: int, mute: bool = False) -> float:
        # x = F_col - mean; the history starts at the first sample's value (a start raises nothing)
        x = f_col - self.params.glr_mean
        hx = self._hx
        if n == 0:
            hx[:] = [x] * WHITEN_ORDER
        # r = (x - sum_i a_i x[k-i]) / sigma
        acc = 0.0
        for a_i, x_i in zip(self._whiten, hx):
            acc += a_i * x_i
        # muted (while cutting and in the pause after it): the residual enters the bank as no evidence
        if not self._adapt:
            r = 0.0 if mute else (x - acc) / self.params.glr_sigma
        else:
            u = x - acc
            r = 0.0 if mute else u / math.sqrt(self._var)
            if self._learn:
                # var += w (u^2 - var): the innovation variance, on the samples the model learns from
                self._var = self._var + self._a_w * (u * u - self._var)
        hx.pop()
        hx.insert(0, x)
        p = self._rpos + 1
        if p == GLR_HISTORY:
            p = 0
        buf = self._rbuf
        buf[p] = buf[p + GLR_HISTORY] = r
        self._rpos = p
        # T = max over the bank of |sum_j q_j r[k-L+1+j]| / norm, signed
        end = p + GLR_HISTORY + 1
        best = 0.0
        if not self._adapt:
            for window, taps, norm in self.bank:
                acc = 0.0
                for q_j, r_j in zip(taps, buf[end - window:end]):
                    acc += q_j * r_j
                t = acc / norm
                if abs(t) > abs(best):
                    best = t
        else:
            # T_f = sum / (norm sqrt(V_f)); V_f += W ((sum / norm)^2 - V_f) on every 16th sample that learns
            fvar = self._fvar
            learn = self._learn and n % ADAPT_FILTER_EVERY == 0
            wf = self._a_wf
            for f, (window, taps, norm) in enumerate(self.bank):
                acc = 0.0
                for q_j, r_j in zip(taps, buf[end - window:end]):
                    acc += q_j * r_j
                v_f = fvar[f]
                t = acc / (norm * math.sqrt(v_f))
                if learn:
                    u = acc / norm
                    fvar[f] = v_f + wf * (u * u - v_f)
                if abs(t) > abs(best):
                    best = t
        self._stat = best
        return best

    def _detect(self, n: int) -> None:
        self._det_count += 1
        if not self._latched:
            self._latched = True
            self._det_index = n

    # ------------------------------------------------------- vectorized path
    def step_mismatch(self, step_size: float) -> str | None:
        """What to say when a host steps by ``step_size`` but the thresholds were calibrated for
        another ``calibration_step`` (None: the same, or not stated)."""
        cal, h = self.params.calibration_step, self.params.sample_time
        if cal > 0.0 and step_size > 0.0 and abs(step_size - cal) > HOST_SNAP * h:
            return (f"communication step {step_size!r} s is not the step {cal!r} s the thresholds were "
                    f"calibrated for (calibration_step): expect another false-alarm rate; calibrate with "
                    f"dobguard calibrate --host-step {step_size!r} (said once per instance)")
        return None

    def host_step(self, time: float, step_size: float, count: int, current_ref: float, position: float,
                  acknowledge: bool = False, cutting: bool = False) -> tuple[float, float, float, bool] | None:
        """Run the ``count`` samples of a host's communication step ``[time, time + step_size)``.

        The host gives the inputs at its communication points only.  With
        ``input_interpolation = 1`` sample ``s`` of the step sees them on the line
        through the last two communication points ``(t_p, u_p)``, ``(time, u)`` at
        ``tau = s - (step_size - h)``::

            u(s) = u + d * (u - u_p) / (time - t_p),   d = (s - time) - (step_size - h)

        and exactly ``u`` where ``|d| <= 1e-6 h`` (the step's last sample when the
        step is a multiple of h, every sample when it is h: the same numbers as
        :meth:`step`).  A step that is not a multiple of h extrapolates the line
        by less than one sample.  ``t_p`` is the last communication point whose
        step ran a sample; the inputs are held before there is one, where
        ``time - t_p < step_size - h`` (the line would be extrapolated backwards),
        and with ``input_interpolation = 0``.  ``acknowledge`` and ``cutting`` are held.

        Parameters
        ----------
        time, step_size : float
            The communication point and step [s].
        count : int
            Samples in the step (the FMI layer's count: grid samples in
            ``[time, time + step_size)``).
        current_ref, position : float
            The inputs at ``time`` [A], [m].
        acknowledge, cutting : bool
            Held over the step.

        Returns
        -------
        tuple or None
            :meth:`step`'s outputs of the last sample (None when ``count`` is 0).
        """
        h = self.params.sample_time
        delay = step_size - h
        tol = HOST_SNAP * h
        slope_c = slope_p = 0.0
        dt = time - self._host_t
        # the line reaches back over (t_p, t] only: a t_p closer than H - h would extrapolate it
        if self._interp and self._host_primed and dt > 0.0 and dt >= delay - tol:
            slope_c = (current_ref - self._host_c) / dt
            slope_p = (position - self._host_p) / dt
        step, start, n = self.step, self.start_time, self._n
        out = None
        for j in range(count):
            d = ((start + (n + j) * h) - time) - delay
            if -tol <= d <= tol:
                out = step(current_ref, position, acknowledge, cutting)
            else:
                out = step(current_ref + d * slope_c, position + d * slope_p, acknowledge, cutting)
        if count > 0:  # a step without a sample (a summed-time remainder) is no t_p
            self._host_primed = True
            self._host_t, self._host_c, self._host_p = time, current_ref, position
        return out

    def run(self, current_ref: "np.ndarray", position: "np.ndarray",
            acknowledge: "np.ndarray | None" = None, cutting: "np.ndarray | None" = None,
            auto_acknowledge: bool = False) -> EstimatorResult:
        """Process whole arrays of samples; continues from, and updates, the state.

        Equal to calling :meth:`step` on each sample in turn (to rounding; see
        the tests), but runs ``scipy.signal.lfilter`` over chunks of
        :data:`CHUNK` samples, so a long trace can also be fed in pieces by
        calling ``run`` repeatedly.

        Parameters
        ----------
        current_ref, position : array_like, shape (n,)
            Current reference [A] and encoder position [m].
        acknowledge : array_like of bool, shape (n,), optional
            Acknowledge input per sample (default: never).
        cutting : array_like of bool, shape (n,), optional
            The NC's cutting signal per sample (default: never).
        auto_acknowledge : bool
            Without ``acknowledge``: acknowledge each alarm at the first sample after its
            exceedance ends, as an operator would (counting alarms with the adaptation running:
            it is frozen while an alarm is latched).

        Returns
        -------
        EstimatorResult

        Raises
        ------
        InputError
            A NaN or Inf sample; the message names the input and the sample
            index.  The state is left as it was before the call.
        """
        import numpy as np

        cur = np.ascontiguousarray(current_ref, dtype=np.float64)
        pos = np.ascontiguousarray(position, dtype=np.float64)
        if cur.ndim != 1 or cur.shape != pos.shape:
            raise ValueError(f"current_ref and position must be 1-D arrays of equal length, "
                             f"got shapes {cur.shape} and {pos.shape}")
        n = cur.size
        ack = None
        if acknowledge is not None:
            ack = np.ascontiguousarray(acknowledge, dtype=bool)
            if ack.shape != cur.shape:
                raise ValueError(f"acknowledge must have shape {cur.shape}, got {ack.shape}")
        cut = None
        if cutting is not None:
            cut = np.ascontiguousarray(cutting, dtype=bool)
            if cut.shape != cur.shape:
                raise ValueError(f"cutting must have shape {cur.shape}, got {cut.shape}")
        check_finite_array(cur, "current_ref", self._n)
        check_finite_array(pos, "position", self._n)

        out_fl = np.empty(n)
        out_fc = np.empty(n)
        out_v = np.empty(n)
        out_col = np.empty(n, dtype=bool)
        out_exc = np.empty(n, dtype=bool)
        out_stat = np.zeros(n)
        first = self._n
        detections = []
        for lo in range(0, n, CHUNK):
            hi = min(n, lo + CHUNK)
            args = (cur[lo:hi], pos[lo:hi], None if ack is None else ack[lo:hi], None if cut is None else cut[lo:hi],
                    out_fl[lo:hi], out_fc[lo:hi], out_v[lo:hi], out_col[lo:hi], out_exc[lo:hi], out_stat[lo:hi])
            if auto_acknowledge and ack is None:
                det = self._serial_chunk(*args, auto_acknowledge=True)
            else:
                det = self._run_chunk(*args)
            if det.size:
                detections.append(det)
        dets = np.concatenate(detections) if detections else np.empty(0, dtype=np.int64)
        return EstimatorResult(out_fl, out_fc, out_v, out_col, out_exc, dets, first, out_stat)

    def _glr_chunk(self, f_col, out_stat, mute=None):
        # step()'s _glr_step over a chunk, each sum in the same order (bit-equal).
        import numpy as np

        n = f_col.size
        x = f_col - self.params.glr_mean
        if self._n == 0:
            self._hx[:] = [float(x[0])] * WHITEN_ORDER
        p_ord = WHITEN_ORDER
        # x history oldest first, then the chunk: x[k-1-i] is ext[p_ord-1-i+k]
        ext = np.concatenate((np.array(self._hx[::-1]), x))
        acc = np.zeros(n)
        for i, a_i in enumerate(self._whiten):
            acc += a_i * ext[p_ord - 1 - i:p_ord - 1 - i + n]
        r = (x - acc) / self.params.glr_sigma
        if mute is not None:
            r[mute] = 0.0
        hist = GLR_HISTORY
        # residuals: the last hist-1 before the chunk, then the chunk; r[k] is rext[hist-1+k]
        rext = np.concatenate((np.array(self._residuals()[1:]), r))
        best = out_stat
        best[:] = 0.0
        best_abs = np.zeros(n)
        for window, taps, norm in self.bank:
            acc = np.zeros(n)
            start = hist - window
            for j, q_j in enumerate(taps):
                acc += q_j * rext[start + j:start + j + n]
            t = acc / norm
            t_abs = np.abs(t)
            better = t_abs > best_abs
            best[better] = t[better]
            best_abs[better] = t_abs[better]
        self._hx = ext[::-1][:p_ord].tolist()
        tail = rext[-hist:].tolist()
        self._rbuf = tail + tail
        self._rpos = hist - 1
        self._stat = float(best[-1])
        return best

    def _cutting_chunk(self, cut, f_col):
        # step()'s cutting level over a chunk: (F_col - L, detection-off mask, cutting mask or None).
        import numpy as np

        n = f_col.size
        first = self._n
        prev = np.concatenate(([self._cut], cut[:-1]))
        edge = cut != prev
        last_edge = np.maximum.accumulate(np.where(edge, first + np.arange(n), self._cut_edge))
        paused = (first + np.arange(n)) - last_edge < self._n_cut_settle
        self._cut_edge = int(last_edge[-1])
        if not cut.any():
            self._cut, self._level = False, 0.0
            return f_col, paused, None
        # the level is a recursion in sample order: a plain loop, the same expression as step()
        level_out = np.zeros(n)
        level, lam, mid = self._level, self._lam, self._cut_mid
        f_l = f_col.tolist()
        c_l = cut.tolist()
        e_l = edge.tolist()
        for k in range(n):
            if e_l[k]:
                level = 0.0
            if c_l[k]:
                level = level + lam * ((f_l[k] - mid) - level)
                level_out[k] = level
        self._cut, self._level = bool(cut[-1]), level if cut[-1] else 0.0
        f_test = np.where(cut, f_col - level_out, f_col)
        return f_test, paused, cut

    def _run_chunk(self, cur, pos, ack, cut, out_fl, out_fc, out_v, out_col, out_exc, out_stat):
        import numpy as np
        from scipy.signal import lfilter

        n = cur.size  # >= 1: run() never passes an empty chunk
        if self._adapt:
            return self._serial_chunk(cur, pos, ack, cut, out_fl, out_fc, out_v, out_col, out_exc, out_stat)
        if not self._primed:
            self._prime(float(cur[0]), float(pos[0]))
        a, b, c, kf, gm, fg, dmp, cl = self._c
        lpf_b = np.array([a, a])
        den = np.array([1.0, b])

        f_in = kf * cur
        f_f, zf1 = lfilter(lpf_b, den, f_in, zi=np.array([self._s1]))
        dz = np.empty(n)
        dz[0] = pos[0] - self._z_prev
        np.subtract(pos[1:], pos[:-1], out=dz[1:])
        v, zfv = lfilter(np.array([c, 0.0]), den, dz, zi=np.array([self._sv]))
        gmv = gm * v
        y, zf2 = lfilter(lpf_b, den, f_f + gmv, zi=np.array([self._s2]))
        np.subtract(y, gmv, out=out_fl)
        db = self._deadband
        sgn = np.clip(v / db, -1.0, 1.0) if db > 0.0 else np.sign(v)
        # Same operation order as step(): ((F_l - Mzn g) - Dan v) - Can sgn(v).
        np.subtract(out_fl, fg, out=out_fc)
        out_fc -= dmp * v
        out_fc -= cl * sgn
        out_v[:] = v
        self._s1, self._sv, self._s2 = float(zf1[0]), float(zfv[0]), float(zf2[0])
        self._z_prev = float(pos[-1])

        f_test, paused, cutting = out_fc, None, None
        if cut is not None or self._cut or self._n - self._cut_edge < self._n_cut_settle:
            f_test, paused, cutting = self._cutting_chunk(np.zeros(n, bool) if cut is None else cut, out_fc)
        n_req = self._n_req
        if self._glr:
            mute = paused if cutting is None else (paused | cutting)
            test = self._glr_chunk(f_test, out_stat, mute)
            up = (test > self._thr) & (v >= -db)
            lo = (test < self._thr_lo) & (v <= db)
            if cutting is not None and cutting.any():
                # while cutting: the paper's rule on F_col - L, both sides, `consecutive` samples
                thr, thr_lo, consecutive = self._rule
                up = np.where(cutting, f_test > thr, up)
                lo = np.where(cutting, f_test < thr_lo, lo)
                n_req = np.where(cutting, consecutive, 1)
        else:
            up = f_test > self._thr
            lo = f_test < self._thr_lo
        if paused is not None:
            up &= ~paused
            lo &= ~paused
        if ack is not None:
            up &= ~ack
            lo &= ~ack
        settle = self._n_settle - self._n
        if settle > 0:
            up[:settle] = False
            lo[:settle] = False
        np.logical_or(up, lo, out=out_exc)
        first = self._n
        self._n += n
        if ack is None and not out_exc.any():
            # Idle chunk: nothing exceeds and nothing is acknowledged.
            self._run_up = self._run_lo = 0
            out_col[:] = self._latched
            return np.empty(0, dtype=np.int64)

        idx = np.arange(n)
        run_up = _run_lengths(up, self._run_up, idx)
        run_lo = _run_lengths(lo, self._run_lo, idx)
        trips = np.flatnonzero((run_up == n_req) | (run_lo == n_req))
        self._run_up, self._run_lo = int(run_up[-1]), int(run_lo[-1])
        # Latched after sample k if the last trip at or before k is later than
        # the last acknowledge at or before k (the carried latch counts as a
        # trip at -1, an earlier acknowledge as -2).
        trip_mark = np.full(n, -1 if self._latched else -2, dtype=np.int64)
        trip_mark[trips] = trips
        last_trip = np.maximum.accumulate(trip_mark)
        if ack is not None:
            last_ack = np.maximum.accumulate(np.where(ack, idx, -2 if self._latched else -1))
        else:
            last_ack = np.full(n, -2 if self._latched else -1, dtype=np.int64)
        np.greater(last_trip, last_ack, out=out_col)

        # Detection index of the latch in force at the end of the chunk; a latch
        # carried in with no acknowledge in this chunk keeps its index.
        ack_last = int(last_ack[-1])
        if not out_col[-1]:
            self._det_index = -1
        elif ack_last >= 0 or not self._latched:
            self._det_index = first + int(trips[trips > ack_last][0])
        self._latched = bool(out_col[-1])
        self._det_count += int(trips.size)
        return first + trips

    def _serial_chunk(self, cur, pos, ack, cut, out_fl, out_fc, out_v, out_col, out_exc, out_stat,
                      auto_acknowledge=False):
        # step() per sample: the adaptation feeds each sample's test back into the next sample's model,
        # so there is nothing to vectorize (the C core, dobguard.fmi.corelib, is the fast path)
        import numpy as np

        n = cur.size
        first, count = self._n, self._det_count
        acks = [False] * n if ack is None else ack.tolist()
        cuts = [False] * n if cut is None else cut.tolist()
        rows = []
        dets = []
        step = self.step
        for k, (c, p, a, u) in enumerate(zip(cur.tolist(), pos.tolist(), acks, cuts)):
            if auto_acknowledge:  # the first sample after an alarm's exceedance ends
                a = self._latched and not (self._run_up > 0 or self._run_lo > 0)
            rows.append(step(c, p, a, u) + (self._run_up > 0 or self._run_lo > 0, self._stat))
            if self._det_count != count:
                count = self._det_count
                dets.append(first + k)
        out = np.array(rows, dtype=float)
        out_fl[:], out_fc[:], out_v[:], out_stat[:] = out[:, 0], out[:, 1], out[:, 2], out[:, 5]
        out_col[:], out_exc[:] = out[:, 3] != 0.0, out[:, 4] != 0.0
        return np.array(dets, dtype=np.int64)

    def stream(self, chunks: Iterable[tuple["np.ndarray", "np.ndarray"]]) -> Iterator[EstimatorResult]:
        """Run successive (current_ref, position) chunks with bounded memory.

        Parameters
        ----------
        chunks : iterable of (array, array)
            Consecutive pieces of one trace.

        Yields
        ------
        EstimatorResult
            One per chunk, sample indices continuing across chunks.
        """
        for cur, pos in chunks:
            yield self.run(cur, pos)


def _checked_learnt(check: _StateCheck) -> tuple[list[float], list[float], list[float], float, list[float]]:
    # the learnt model's fields (set_state, load_learnt), in the C restore check's order and words
    info = check.finite_list("adapt_information", ADAPT_INFO)
    vec = check.finite_list("adapt_vector", ADAPT_TERMS)
    theta = check.finite_list("adapt_parameters", ADAPT_TERMS)
    _check_adaptation(check.label, info, vec, theta)
    var = check.finite("adapt_variance")
    if not var > 0.0:
        raise StateError(f"{check.label}: adapt_variance = {var!r} is not > 0")
    fvar = check.finite_list("adapt_filter_variance", GLR_FILTERS)
    for f, v_f in enumerate(fvar):
        if not v_f > 0.0:
            raise StateError(f"{check.label}: adapt_filter_variance[{f}] = {v_f!r} is not > 0")
    return info, vec, theta, var, fvar


def _check_adaptation(label: str, info: list[float], vec: list[float], theta: list[float]) -> None:
    # a restored adaptation: a positive definite information matrix whose solution the terms are, bit for bit
    solved, pivots = adapt_solve(info, vec)
    for j, d in enumerate(pivots):
        if not (d > 0.0 and math.isfinite(d)):
            raise StateError(f"{label}: adapt_information is not positive definite (pivot {j} = {d!r})")
    for i, (t, t_solved) in enumerate(zip(theta, solved)):
        if t != t_solved:
            raise StateError(f"{label}: adapt_parameters[{i}] = {t!r} is not the solution {t_solved!r} of "
                             f"adapt_information and adapt_vector")


def check_range(var, value) -> None:
    """Raise :class:`ParameterError` if ``value`` is outside the declared range of ``var``.

    The ranges of the variable table are wide enough for any machine and keep
    every coefficient and intermediate of the estimate finite (a mass of
    1e308 kg would make ``cutoff * mass_total`` overflow to inf).
    """
    if var.min is not None and value < var.min:
        raise ParameterError(f"parameter '{var.name}' must be >= {var.min!r}, got {value!r}")
    if var.max is not None and value > var.max:
        raise ParameterError(f"parameter '{var.name}' must be <= {var.max!r}, got {value!r}")


def _run_lengths(cond: "np.ndarray", carried: int, idx: "np.ndarray") -> "np.ndarray":
    """Length of the run of True ending at each sample, continuing a run of ``carried``."""
    import numpy as np

    breaks = np.where(cond, -1 - carried, idx)
    return idx - np.maximum.accumulate(breaks)


def check_finite_array(values: "np.ndarray", name: str, first_index: int) -> None:
    """Raise :class:`InputError` at the first non-finite element, naming its sample index."""
    import numpy as np

    bad = ~np.isfinite(values)
    if bad.any():
        k = int(np.argmax(bad))
        raise InputError(f"input '{name}' is {float(values[k])!r} at sample {first_index + k}")


def host_inputs(values: "np.ndarray", every: int, sample_time: float, start_time: float = 0.0,
                interpolation: int = 1, first_index: int = 0, previous: float | None = None) -> "np.ndarray":
    """The per-sample inputs an estimator stepped by a host every ``every`` samples sees
    (:meth:`CollisionEstimator.host_step`, vectorized and bit-equal to it).

    The host reads ``values`` (one per sample of the grid ``start_time + k*h``) at its
    communication points ``t_i = start_time + (i*every)*h`` and steps by ``H = every*h``.

    Parameters
    ----------
    values : array
        The signal at every grid sample (the host sees ``values[::every]``).
    every : int
        Samples per host step (>= 1).
    sample_time : float
        h [s].
    start_time : float
        Time of sample 0 of the grid [s].
    interpolation : int
        ``input_interpolation``: 1 first-order hold, 0 held.
    first_index : int
        Grid index of ``values[0]``, a multiple of ``every`` (a later chunk of one run).
    previous : float, optional
        The value at the communication point before ``values[0]`` (the last chunk's last
        one); None: ``values[0]``'s step is the first and holds.

    Returns
    -------
    array
        What each sample of ``values`` is processed with.
    """
    import numpy as np

    if every < 1 or first_index % every:
        raise ValueError(f"every must be >= 1 and first_index a multiple of it, got {every}, {first_index}")
    x = np.asarray(values, dtype=float)
    h = float(sample_time)
    k = np.arange(x.size)
    j0 = (k // every) * every  # index in x of the communication point of k's step
    u = x[j0]
    if interpolation != 1 or every == 1:
        return u.copy()
    i0 = first_index + j0      # its grid index
    t_i = start_time + i0 * h
    prev = j0 - every
    first = prev < 0
    u_p = np.where(first, x[0] if previous is None else float(previous), x[np.maximum(prev, 0)])
    t_p = start_time + (i0 - every) * h
    with np.errstate(invalid="ignore", divide="ignore"):
        slope = (u - u_p) / (t_i - t_p)
    if previous is None:
        slope = np.where(first, 0.0, slope)  # no previous point: held
    d = ((start_time + (first_index + k) * h) - t_i) - (every * h - h)
    tol = HOST_SNAP * h
    return np.where((d >= -tol) & (d <= tol), u, u + d * slope)


def host_view(values: "np.ndarray", every: int, grid_time: float, sample_time: float, interpolation: int = 1,
              first_index: int = 0, previous: float | None = None) -> "np.ndarray":
    """What an estimator of ``sample_time`` processes when a host reads ``values`` (a signal on the grid
    ``k*grid_time``) every ``every`` samples and steps it by ``every*grid_time``: every ``every``-th
    value where the estimator runs at the host's rate (``sample_time = every*grid_time``: one sample a
    step), else :func:`host_inputs` (the samples inside each step, as ``input_interpolation`` makes them).
    """
    import numpy as np

    if abs(sample_time - every * grid_time) <= 1e-9 * every * grid_time:
        return np.asarray(values, dtype=float)[::every].copy()
    return host_inputs(values, every, grid_time, 0.0, interpolation, first_index, previous)
