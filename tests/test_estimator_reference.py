"""The estimator core against independent references: continuous-time models
(scipy.signal), analytic responses, and the explaining current of eq. (8)."""

import math

import numpy as np
import pytest
from scipy import signal

from collision_estimator import DEFAULTS, PRESETS, CollisionEstimator
from dobguard.replication.synthetic import explaining_current, trapezoidal_move

H = DEFAULTS["sample_time"]
G = DEFAULTS["cutoff"]


def thrust_gain(p=DEFAULTS):
    return 2 * math.pi * p["torque_constant"] / p["lead"]


def smooth_inputs(n, seed=0):
    """Band-limited inputs (components far below Nyquist) starting at rest."""
    t = np.arange(n) * H
    rng = np.random.default_rng(seed)
    cur = np.zeros(n)
    pos = np.zeros(n)
    for f in (3.0, 17.0, 60.0, 150.0):
        a, ph = rng.uniform(0.2, 1.0), rng.uniform(0, 2 * np.pi)
        cur += a * (np.sin(2 * np.pi * f * t + ph) - np.sin(ph))
        pos += 1e-3 * a / f * (np.cos(2 * np.pi * f * t + ph) - np.cos(ph))
    ramp = np.clip(t / 0.02, 0, 1) ** 3  # start at rest, smoothly
    return t, cur * ramp, pos * ramp


def test_matches_continuous_time_model_lsim():
    """Tustin core vs the continuous transfer functions of eq. (9) simulated by lsim.

    F_l = (g/(s+g))^2 * (kf*I - Man*s^2*z), v = g*s/(s+g) * z.  Tolerance: 0.5 % of
    the signal range; Tustin's error at 150 Hz is (w*h)^2/12 ~ 1e-4, the rest
    is lsim's linear interpolation of the inputs.
    """
    n = 4000
    t, cur, pos = smooth_inputs(n)
    r = CollisionEstimator().run(cur, pos)
    kf, man = thrust_gain(), DEFAULTS["mass_total"]
    lpf2 = signal.lti([G * G], [1, 2 * G, G * G])
    dob_z = signal.lti([-man * G * G, 0, 0], [1, 2 * G, G * G])
    f_l = signal.lsim(lpf2, kf * cur, t)[1] + signal.lsim(dob_z, pos, t)[1]
    v = signal.lsim(signal.lti([G, 0], [1, G]), pos, t)[1]
    assert np.max(np.abs(r.force_disturbance - f_l)) < 5e-3 * np.ptp(f_l)
    assert np.max(np.abs(r.velocity - v)) < 5e-3 * np.ptp(v)
    # And it is the same system, not just close: the error shrinks with h^2.


def test_equals_bilinear_discretization_from_scipy():
    """The difference equations equal scipy's bilinear transform of the continuous TFs.

    Reference: F_l = LPF(LPF(kf*I)) - Man*HPD(HPD(z)), each first-order section
    discretized by ``cont2discrete(method="bilinear")`` and run by lfilter -- a
    different composition from the DOB form (no +-g*Man*v).  Run as one
    second-order direct form instead, the z path (coefficients ~4e8) loses
    ~1e-3 relative in double precision, while the core matches exact rational
    arithmetic to 1e-12: a reason for the paper's cascade structure.
    """
    n = 3000
    _, cur, pos = smooth_inputs(n, seed=3)
    r = CollisionEstimator().run(cur, pos)
    kf, man = thrust_gain(), DEFAULTS["mass_total"]
    lp_b, lp_a = signal.cont2discrete(([G], [1, G]), H, method="bilinear")[:2]
    hp_b, hp_a = signal.cont2discrete(([G, 0], [1, G]), H, method="bilinear")[:2]
    lp = lambda x: signal.lfilter(lp_b.ravel(), lp_a, x)  # noqa: E731
    hp = lambda x: signal.lfilter(hp_b.ravel(), hp_a, x)  # noqa: E731
    f_l = lp(lp(kf * cur)) - man * hp(hp(pos))
    scale = np.max(np.abs(f_l))
    np.testing.assert_allclose(r.force_disturbance, f_l, rtol=0, atol=1e-9 * scale)
    np.testing.assert_allclose(r.velocity, hp(pos), rtol=0, atol=1e-9 * np.max(np.abs(r.velocity)))


def step_response_lpf2(t, g):
    """Analytic unit-step response of (g/(s+g))^2."""
    return 1 - np.exp(-g * t) * (1 + g * t)


def test_current_step_at_rest_gives_second_order_lowpass_step():
    """At rest a current step dI gives F_l = kf*dI*(1 - e^-gt (1 + g t)), F_col = F_l."""
    n, k0, d_i = 400, 40, 2.0
    cur = np.where(np.arange(n) >= k0, d_i, 0.0)
    pos = np.full(n, 0.123)  # at rest, off zero: the first sample primes the filters
    r = CollisionEstimator().run(cur, pos)
    assert np.all(r.velocity == 0.0)
    f_step = thrust_gain() * d_i
    # Tustin sees the sampled step as a ramp over one sample: the response is
    # the continuous one delayed by h/2, to O((g h)^2).
    t = (np.arange(n) - k0 + 0.5) * H
    expected = f_step * np.where(t > 0, step_response_lpf2(np.clip(t, 0, None), G), 0.0)
    assert np.all(r.force_disturbance[:k0] == 0.0)
    assert np.max(np.abs(r.force_disturbance - expected)) < 0.01 * f_step
    assert r.force_disturbance[-1] == pytest.approx(f_step, rel=1e-12)  # exact DC gain
    np.testing.assert_array_equal(r.force_collision, r.force_disturbance)  # v = 0: no friction term


@pytest.mark.parametrize("axis", ["x", "z"])
def test_explaining_current_gives_zero_collision_force(axis):
    """A motion driven by exactly the current of eq. (8) leaves F_col -> 0.

    During constant acceleration a the simple friction compensation lags by
    one filter: F_col -> -Dan*a/g exactly (LPF^2 of a ramp lags 2/g, v^ lags
    1/g).  At constant velocity F_col -> 0.  Positive current accelerates
    towards +position: a sign error would leave 2*Man*a.
    """
    p = PRESETS[axis]
    n, accel, feed = 12000, 5.0, 50.0 / 60.0
    m = trapezoidal_move(n, H, feed, accel, z0=0.2, t_start=0.01)
    cur = explaining_current(m, p["torque_constant"], p["lead"], p["mass_total"], p["mass_stage"],
                             p["damping"], p["coulomb"], p["gravity"])
    r = CollisionEstimator(preset=axis).run(cur, m.position)
    t = m.time
    t_acc_end = 0.01 + feed / accel
    accelerating = (t > 0.01 + 0.02) & (t < t_acc_end)
    cruising = t > t_acc_end + 0.03
    assert accelerating.sum() > 500 and cruising.sum() > 1000
    np.testing.assert_allclose(r.force_collision[accelerating], -p["damping"] * accel / p["cutoff"],
                               rtol=0, atol=1e-6)
    np.testing.assert_allclose(r.force_collision[cruising], 0.0, atol=1e-6)
    np.testing.assert_allclose(r.velocity[cruising], feed, rtol=1e-9)
    assert not r.collision.any()


def test_external_force_is_recovered():
    """An external force in the explaining current appears in F_col (after the double LPF)."""
    p = DEFAULTS
    n = 8000
    m = trapezoidal_move(n, H, 50 / 60, 5.0, t_start=0.0)
    t = m.time
    force = np.where(t > 0.5, 800.0, 0.0)  # during cruise (accel ends at 0.167 s)
    cur = explaining_current(m, p["torque_constant"], p["lead"], p["mass_total"], p["mass_stage"],
                             p["damping"], p["coulomb"], p["gravity"], force)
    r = CollisionEstimator().run(cur, m.position)
    assert r.force_collision[-1] == pytest.approx(800.0, abs=1e-6)
    assert r.collision[-1] and r.detections.size == 1
    # The detection sample is the third above 391.8 N of the analytic step response.
    k_on = int(np.argmax(t > 0.5))
    tt = (np.arange(n) - k_on + 0.5) * H
    analytic = 800.0 * np.where(tt > 0, step_response_lpf2(np.clip(tt, 0, None), G), 0)
    k_first = int(np.argmax(analytic > DEFAULTS["threshold"]))
    assert r.detections[0] in (k_first + 2 - 1, k_first + 2, k_first + 2 + 1)


def test_tustin_error_shrinks_with_h_squared():
    """Halving the sample time cuts the deviation from the continuous model ~4x."""
    errs = []
    for h in (2 * H, H):
        n = int(0.08 / h)
        t = np.arange(n) * h
        cur = np.sin(2 * np.pi * 200 * t) * np.clip(t / 0.01, 0, 1) ** 3
        r = CollisionEstimator(sample_time=h).run(cur, np.zeros(n))
        ref = signal.lsim(signal.lti([G * G], [1, 2 * G, G * G]), thrust_gain() * cur, t)[1]
        errs.append(np.max(np.abs(r.force_disturbance - ref)[t > 0.04]))
    assert 2.5 < errs[0] / errs[1] < 6.0
