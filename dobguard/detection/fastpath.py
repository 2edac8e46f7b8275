r"""Fast path for long idle runs: hours of cruise at constant feed in seconds, for false-alarm counts.

At constant feed the closed loop -- rigid axis, current lag, cascade P/PI drive
with feed-forward -- is linear in the deviations from its steady state, as long
as the velocity keeps its sign (Coulomb friction constant), the current stays
below its limit and the encoder's quantization inside the loop is neglected.
Its states ``[e_k, w_k, di_k, e_{k-1}, dI_k]`` (position error, velocity
deviation, current-lag deviation, previous position error, integrator
deviation) obey ``S_{k+1} = A S_k + B u_k``; the plant part of ``A`` is the exact
zero-order-hold discretization (matrix exponential) of

.. math::  M_a \dot w = k_f\,\delta i - D_a w + u,\quad \dot e = w,\quad \dot{\delta i} = \omega_c(\delta i_{ref} - \delta i)

and the drive part mirrors ``BallScrewAxis._control`` sample by sample.  The
disturbance ``u = -(n + r)`` is the plant's own AR(1) random force (same std,
same corner) and its friction ripple at the cruise position.  The transfer
functions from ``u`` to the current reference and the position error are run as
second-order sections (``scipy.signal.sosfilt``) chunk by chunk, the position
is quantized like the encoder, and the estimator's vectorized path does the
rest -- the same estimator code as everywhere else.

What it leaves out (and the agreement test against the FMU bench bounds): the
substep integration (semi-implicit Euler against exact), the quantization
inside the loop, stiction (never active at cruise).  Noise comes from numpy's
generator, so runs agree with the bench statistically, not sample by sample.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Iterable, Mapping

import numpy as np

H = 0.000125
SECONDS_PER_HOUR = 3600.0
#: With adapt = 1 the estimator's settle_time is at least this [s] (FastIdle): the start transient is past.
START_SETTLE = 0.05
#: Samples per block of the ripple's angle addition (FastIdle.ripple; offline.c IDLE_RIPPLE_BLOCK).
RIPPLE_BLOCK = 256


@dataclass
class IdleStatistics:
    """Statistics of F_col^ over a long idle run (accumulated chunk by chunk)."""

    samples: int = 0
    sum: float = 0.0
    sum_sq: float = 0.0
    lag_products: np.ndarray = field(default_factory=lambda: np.zeros(9))
    counts: dict = field(default_factory=dict)  # threshold factor -> detections

    @property
    def mean(self) -> float:
        return self.sum / self.samples

    @property
    def std(self) -> float:
        return math.sqrt(max(self.sum_sq / self.samples - self.mean ** 2, 0.0))

    def autocorrelation(self) -> np.ndarray:
        """rho_0..rho_8 (from the accumulated lag products, mean removed): enough for N <= 7."""
        n, m = self.samples, self.mean
        var = self.sum_sq / n - m * m
        return np.array([(self.lag_products[k] / (n - k) - m * m) / var for k in range(self.lag_products.size)])

    def hours(self, sample_time: float = H) -> float:
        return self.samples * sample_time / SECONDS_PER_HOUR


class FastIdle:
    """Linearized closed loop at cruise feeding the estimator's array path (its C core where a
    compiler is found, :mod:`dobguard.fmi.corelib`, else the Python core's vectorized path; the
    two give the same bits).

    Parameters
    ----------
    plant : mapping, optional
        Plant parameters (``BallScrewAxis``); the cruise is at ``feed_rate`` in
        the direction of ``end_position - start_position``.
    estimator : mapping, optional
        Estimator parameters (``CollisionEstimator``; e.g. a calibration).
    axis : str, optional
        Preset for both (``"x"``, ``"z"``).
    seed : int
        numpy seed of the random force.
    host_every : int
        A host steps the estimator every this many samples: :meth:`chunk` returns what it sees.
    native : bool, optional
        The estimator's C core (True), the Python core (False), or C where it builds (None).
    """

    def __init__(self, plant: Mapping[str, Any] | None = None, estimator: Mapping[str, Any] | None = None,
                 axis: str | None = None, seed: int = 0, host_every: int = 1, native: bool | None = None) -> None:
        import warnings

        from scipy.linalg import expm
        from scipy.signal import BadCoefficients, ss2zpk, zpk2sos

        from ballscrew_axis import BallScrewAxis
        ax = BallScrewAxis(preset=axis, **dict(plant or {}))
        p = ax.p
        self.plant = ax
        self.estimator_params = dict(estimator or {})
        if int(self.estimator_params.get("adapt", 0)) == 1:
            # the loop starts in cruise while the estimator primes at rest: the adaptation does not learn
            # from that start transient (its acceleration would teach it the mass)
            self.estimator_params["settle_time"] = max(float(self.estimator_params.get("settle_time", 0.0)),
                                                       START_SETTLE)
        self.axis = axis
        h, kf, m = ax.h, ax.kf, ax.mass_total
        if p["two_mass"]:
            raise ValueError("the fast path models the rigid axis only (two_mass = false)")
        if p["damping_rate"] != 0.0:
            raise ValueError("the fast path linearizes at a constant viscous friction (damping_rate = 0)")
        self.direction = 1.0 if p["end_position"] >= p["start_position"] else -1.0
        self.v_ref = self.direction * p["feed_rate"]
        coulomb = p["coulomb"] * self.direction
        self.i_ss = (p["damping"] * self.v_ref + coulomb + ax.force_gravity) / kf
        if abs(self.i_ss) >= p["current_limit"]:
            raise ValueError("the cruise current exceeds the current limit: the loop is not linear there")
        # Continuous plant in deviations: x = [e, w, di]; inputs [di_ref, u].
        wc = p["current_bandwidth"]
        ac = np.array([[0.0, 1.0, 0.0], [0.0, -p["damping"] / m, kf / m], [0.0, 0.0, -wc]])
        bc = np.array([[0.0, 0.0], [0.0, 1.0 / m], [wc, 0.0]])
        big = np.zeros((5, 5))
        big[:3, :3], big[:3, 3:] = ac, bc
        phi_gamma = expm(big * h)  # exact ZOH discretization
        phi, gam = phi_gamma[:3, :3], phi_gamma[:3, 3:]
        kv, kp, ki = p["position_gain"], ax.kp_v, ax.ki_v
        # Drive at sample k: e_v = -Kv e_k - (e_k - e_{k-1})/h; di_ref = (Kp e_v + I_before)/kf,
        # I_after = I_before + Ki h e_v.  State holds I_after, so I_before = I_after - Ki h e_v.
        ev = np.array([-kv - 1.0 / h, 0.0, 0.0, 1.0 / h, 0.0])      # e_v as a row on S
        c_iref = ((kp - ki * h) * ev + np.array([0, 0, 0, 0, 1.0])) / kf
        a = np.zeros((5, 5))
        b = np.zeros((5, 1))
        a[:3, :] = phi @ np.eye(3, 5) + np.outer(gam[:, 0], c_iref)
        b[:3, 0] = gam[:, 1]
        a[3, 0] = 1.0                                                # e_prev <- e_k
        # I_{k+1} = I_k + Ki h e_v,k+1, and e_v,k+1 depends on S_{k+1}: substitute.
        ev_next = ev[0] * a[0] + ev[3] * np.eye(5)[0]  # e_v,k+1 = (-Kv - 1/h) e_{k+1} + e_k / h
        a[4] = np.eye(5)[4] + ki * h * ev_next
        b[4, 0] = ki * h * ev[0] * b[0, 0]
        self.a, self.b = a, b
        if np.max(np.abs(np.linalg.eigvals(a))) >= 1.0:
            raise ValueError("the linearized closed loop is unstable for these parameters")
        out_c = np.vstack([c_iref, np.eye(5)[0]])  # outputs: di_ref_k, e_k
        self.sos = []
        for j in range(2):  # second-order sections: direct forms of order 5 lose digits here
            with warnings.catch_warnings():
                # The numerator's leading coefficient is ~0 (no direct feedthrough): scipy trims it.
                warnings.simplefilter("ignore", BadCoefficients)
                zeros, poles, gain = ss2zpk(a, b, out_c[j:j + 1], np.zeros((1, 1)), input=0)
            self.sos.append(zpk2sos(zeros, poles, gain))
        self.zi = [np.zeros((s.shape[0], 2)) for s in self.sos]
        self.noise_a, self.noise_b = ax.noise_a, ax.noise_b
        # the ripple's phase steps phi_j (ripple()): sin and cos of 2 pi v j h / period, j < RIPPLE_BLOCK
        phi = [2 * math.pi * (self.v_ref * (float(j) * h)) / p["ripple_period"] for j in range(RIPPLE_BLOCK)]
        self.ripple_table = (np.array([math.sin(x) for x in phi]), np.array([math.cos(x) for x in phi]))
        self.noise_state = 0.0
        self.rng = np.random.default_rng(seed)
        self.k = 0
        # the estimator's C core where a compiler builds it (bit-equal, 9x faster with detector 0), else Python
        from ..fmi.corelib import offline_estimator

        self.est = offline_estimator(axis, native, **self.estimator_params)
        # A host stepping the estimator every host_every samples: chunk() returns what it sees
        # (collision_estimator.core.host_inputs with the estimator's input_interpolation).
        if int(host_every) < 1:
            raise ValueError(f"host_every must be >= 1, got {host_every!r}")
        self.host_every = int(host_every)
        self._host_last: tuple[float, float] | None = None
        # the generator in C too where the estimator is (numpy's own normal deviates: the same run)
        self._native = None
        from ..fmi.corelib import NativeEstimator, NativeIdle
        from ..fmi.nativebuild import NativeBuildError

        if isinstance(self.est, NativeEstimator):
            try:
                self._native = NativeIdle(self)
            except NativeBuildError:
                if native:
                    raise

    @property
    def native(self) -> bool:
        """Whether the generator and the estimator run in C (:mod:`dobguard.fmi.corelib`)."""
        return self._native is not None

    def ripple(self, k: np.ndarray) -> np.ndarray:
        """The friction ripple at samples ``k`` [N]: ``A sin(theta_k) dir``, theta_k = 2 pi p_ref,k / period.

        The sine by angle addition from the sample's block of ``RIPPLE_BLOCK``: sin(theta_b + phi_j) =
        sin(theta_b) cos(phi_j) + cos(theta_b) sin(phi_j), theta_b at the block's first sample (exact
        there), phi_j = 2 pi v j h / period; both sines from ``math`` (the C library's, as the C
        generator's): one library sine per block, not per sample.
        """
        p = self.plant.p
        j = k % RIPPLE_BLOCK
        first = k - j
        bases = np.unique(first)
        theta = [2 * math.pi * (p["start_position"] + self.v_ref * (float(b) * self.plant.h)) / p["ripple_period"]
                 for b in bases]
        at = np.searchsorted(bases, first)
        sin_b = np.array([math.sin(x) for x in theta])[at]
        cos_b = np.array([math.cos(x) for x in theta])[at]
        sin_t, cos_t = self.ripple_table
        return p["ripple_amplitude"] * (sin_b * cos_t[j] + cos_b * sin_t[j]) * self.direction

    def _generate(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """The next ``n`` plant samples (current_ref, position): numpy and scipy, over whole arrays."""
        from scipy.signal import lfilter, sosfilt

        p = self.plant.p
        white = self.rng.standard_normal(n) * self.noise_b
        noise, zf = lfilter([1.0], [1.0, -self.noise_a], white, zi=[self.noise_a * self.noise_state])
        self.noise_state = float(noise[-1])
        k = self.k + np.arange(n)
        p_ref = p["start_position"] + self.v_ref * (k * self.plant.h)
        u = -(noise + self.ripple(k))
        di, self.zi[0] = sosfilt(self.sos[0], u, zi=self.zi[0])
        err, self.zi[1] = sosfilt(self.sos[1], u, zi=self.zi[1])
        cpm = self.plant.counts_per_meter
        position = np.floor((p_ref + err) * cpm) / cpm
        current = self.i_ss + di
        self.k += n
        return current, position

    def chunk(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """The next ``n`` samples of (current_ref [A], encoder position [m])."""
        first = self.k
        current, position = self._native.chunk(n) if self._native else self._generate(n)
        m = self.host_every
        if m == 1:
            return current, position
        from collision_estimator.core import host_view

        if n % m:
            raise ValueError(f"with host_every = {m} a chunk is a whole number of host steps, got {n} samples")
        h, ep = self.plant.h, self.est.params
        prev = self._host_last or (None, None)
        self._host_last = (float(current[-m]), float(position[-m]))  # the last communication point
        return (host_view(current, m, h, ep.sample_time, ep.input_interpolation, first, prev[0]),
                host_view(position, m, h, ep.sample_time, ep.input_interpolation, first, prev[1]))

    def run(self, hours: float, threshold_factors: Iterable[float] = (2.0, 3.0, 4.0, 5.0),
            chunk: int = 1 << 20, settle: float = 0.05) -> IdleStatistics:
        """Simulate ``hours`` of cruise; statistics of F_col^ and detections at mu +- k sigma.

        The thresholds are set from the first ``10 * chunk`` samples' mean and
        std (a calibration), then applied to all of the run with the
        estimator's own rule (``consecutive`` successive samples).  BLAS runs
        single-threaded meanwhile: its threads only slow the chunk's dot products
        down (1.7x under load on 2 cores), and leave the cores to Dask workers.
        """
        from threadpoolctl import threadpool_limits

        with threadpool_limits(limits=1, user_api="blas"):
            return self._run(hours, threshold_factors, chunk, settle)

    def _run(self, hours, threshold_factors, chunk, settle) -> IdleStatistics:
        from .calibration import count_detections

        n_total = int(round(hours * SECONDS_PER_HOUR / self.plant.h))
        stats = IdleStatistics()
        skip = int(round(settle / self.plant.h))
        prev_tail = np.zeros(0)
        factors = list(threshold_factors)
        calib: list[np.ndarray] = []
        pending: list[np.ndarray] = []
        mu = sigma = None
        n_req = self.est.params.consecutive
        if n_req > stats.lag_products.size - 2:
            raise ValueError(f"consecutive = {n_req}: the fast path keeps autocorrelations for N <= "
                             f"{stats.lag_products.size - 2}")
        done = 0
        while done < n_total:
            n = min(chunk, n_total - done)
            cur, pos = self.chunk(n)
            f = self.est.run(cur, pos).force_collision
            if done < skip:
                f = f[skip - done:]
            done += n
            if f.size == 0:
                continue
            x = np.concatenate((prev_tail, f))
            stats.samples += f.size
            stats.sum += float(f.sum())
            stats.sum_sq += float(f @ f)
            for lag in range(stats.lag_products.size):
                stats.lag_products[lag] += float(x[prev_tail.size:] @ x[prev_tail.size - lag: x.size - lag]) \
                    if lag <= prev_tail.size else float(f[lag:] @ f[:f.size - lag])
            prev_tail = x[-stats.lag_products.size:]
            if mu is None:
                calib.append(f)
                pending.append(f)
                if sum(c.size for c in calib) >= 10 * chunk or done >= n_total:
                    allc = np.concatenate(calib)
                    mu, sigma = float(allc.mean()), float(allc.std())
                    for g in pending:
                        self._count(stats, g, mu, sigma, factors, n_req, count_detections)
                    pending = []
            else:
                self._count(stats, f, mu, sigma, factors, n_req, count_detections)
        stats.counts["_mu"], stats.counts["_sigma"] = mu, sigma
        return stats

    @staticmethod
    def _count(stats, f, mu, sigma, factors, n_req, count_detections):
        # Runs cut by a chunk boundary are counted in both halves if both reach N; at
        # 1 M-sample chunks this changes counts by far less than their Poisson spread.
        for k in factors:
            stats.counts[k] = stats.counts.get(k, 0) + count_detections(f, mu + k * sigma, mu - k * sigma, n_req)


def false_alarm_study(hours: float, factors: Iterable[float] = (2.0, 3.0, 4.0, 5.0), axis: str | None = None,
                      seed: int = 0, **plant: Any) -> dict[str, Any]:
    """Count detections over ``hours`` of idle cruise and compare with the predictions.

    Returns, per threshold factor k: detections counted per hour, the
    prediction from the run's own measured autocorrelation (Gaussian orthant
    probabilities, :func:`dobguard.detection.calibration.false_alarms_per_hour`) and the
    paper's independence argument.
    """
    from scipy import stats as sstats

    from .calibration import false_alarms_per_hour

    fast = FastIdle(plant=plant, axis=axis, seed=seed)
    st = fast.run(hours, threshold_factors=factors)
    rho = st.autocorrelation()
    n_req = fast.est.params.consecutive
    h = fast.plant.h
    rows = []
    for k in factors:
        rows.append({"k": k, "counted": st.counts[k], "counted_per_hour": st.counts[k] / st.hours(h),
                     "predicted_per_hour": false_alarms_per_hour(k, k, rho, n_req, h),
                     "independent_per_hour": 2 * sstats.norm.sf(k) ** n_req * SECONDS_PER_HOUR / h})
    return {"hours": st.hours(h), "mean": st.mean, "std": st.std, "autocorrelation": rho.tolist(), "rows": rows}
