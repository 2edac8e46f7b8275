"""Behaviours a mutation run found unchecked (issue 15): each test fails on the planted bug it names
and passes on the right code."""

import math

import numpy as np
import pytest
from scipy import stats

from ballscrew_axis import BallScrewAxis
from ballscrew_axis.core import _friction_step
from collision_estimator import CollisionEstimator
from dobguard.detection.calibration import calibrate, false_alarms_per_hour

H = 0.000125


# ------------------------------------------------------------------ calibration
def test_both_thresholds_are_mu_plus_and_minus_k_sigma():
    """Bug caught: threshold_lower = -mu - k sigma (30 N off on x) passed; only the upper was checked."""
    rng = np.random.default_rng(3)
    f = 40.0 + 80.0 * rng.standard_normal(20_000)
    for k in (3.0, 5.0):
        cal = calibrate(f, k=k)
        mu, sigma = float(f.mean()), float(f.std())
        assert cal.threshold == pytest.approx(mu + k * sigma, rel=1e-12, abs=0)
        assert cal.threshold_lower == pytest.approx(mu - k * sigma, rel=1e-12, abs=0)
        assert cal.parameters()["threshold_lower"] == cal.threshold_lower


def test_the_independent_samples_rate_is_two_sided_to_the_last_factor():
    """Bug caught: a factor 2 lost on the two-sided rule; pytest.approx's absolute 1e-12 swamped
    values this small, so every check on tiny probabilities here is relative only."""
    rng = np.random.default_rng(4)
    cal = calibrate(rng.standard_normal(50_000), k=5.0, consecutive=3)
    per_sample = 2 * stats.norm.sf(5.0) ** 3
    assert cal.false_alarms_per_hour_independent == pytest.approx(per_sample * 3600 / H, rel=1e-9, abs=0)
    rho = np.array(cal.autocorrelation[:4])
    assert cal.false_alarms_per_hour == pytest.approx(false_alarms_per_hour(5.0, 5.0, rho, 3, H), rel=1e-6, abs=0)
    for row in cal.check:   # the direct counts' independent-samples reference, both sides
        assert row["independent"] == pytest.approx(2 * stats.norm.sf(row["k"]) ** 3 * 50_000, rel=1e-12, abs=0)
    # The AR(1) model of the same estimate: rho_k = rho_1^k.
    rho_ar1 = rho[1] ** np.arange(5)
    assert cal.false_alarms_per_hour_ar1 == pytest.approx(false_alarms_per_hour(5.0, 5.0, rho_ar1, 3, H),
                                                          rel=1e-6, abs=0)


def test_the_stored_histogram_has_bins_of_the_bin_width_and_at_least_20():
    x = np.random.default_rng(6).standard_normal(20_000) * 50.0
    fine, coarse = calibrate(x, bin_width=5.0), calibrate(x, bin_width=1000.0)
    assert len(fine.histogram_counts) == int(np.ptp(x) / 5.0) and sum(fine.histogram_counts) == x.size
    assert len(coarse.histogram_counts) == 20 and sum(coarse.histogram_counts) == x.size


# ------------------------------------------------------------------ estimator
def _detecting_case(n=6000, seed=8):
    rng = np.random.default_rng(seed)
    pos = np.full(n, 0.3)  # parked: the estimate is the current's force, its noise ~94 N
    cur = rng.normal(0, 0.3, n)
    for k0 in (1500, 3000, 4500):  # three bumps of 12 samples, each a detection
        cur[k0:k0 + 16] += 5.0
    ack = np.zeros(n, bool)
    ack[[2500, 4000]] = True  # acknowledged in between, so each bump latches anew
    return cur, pos, ack


def test_detection_count_and_every_output_survive_a_state_restore():
    """Bug caught: a state that drops the detection count (or any run state) restored a detector
    that counted from 0; the old round trip compared two outputs only."""
    cur, pos, ack = _detecting_case()
    a = CollisionEstimator(threshold=600.0, threshold_lower=-600.0)
    a.run(cur[:3500], pos[:3500], ack[:3500])
    assert a.detection_count == 2
    b = CollisionEstimator(threshold=600.0, threshold_lower=-600.0)
    b.set_state(a.get_state())
    assert b.get_state() == a.get_state() and b.detection_count == 2
    ra, rb = a.run(cur[3500:], pos[3500:], ack[3500:]), b.run(cur[3500:], pos[3500:], ack[3500:])
    for name in ("force_disturbance", "force_collision", "velocity", "collision", "exceeding", "detections"):
        assert np.asarray(getattr(ra, name)).tobytes() == np.asarray(getattr(rb, name)).tobytes(), name
    assert a.detection_count == b.detection_count == 3 and a.get_state() == b.get_state()


@pytest.mark.parametrize("settle_time,blank", [(0.005, 40), (0.0050625, 41), (0.000125, 1), (0.0, 0)])
def test_start_up_blanking_is_exactly_ceil_settle_time_over_h(settle_time, blank):
    """Bug caught: one sample too long (or too short) passed, also for a settle_time that is not a
    multiple of h.  A force far beyond the threshold from sample 0 exceeds from the first sample
    after the blanking, in both paths."""
    n = 200
    cur = np.full(n, 3.0)  # 1178 N, steady: F_col^ stays far above 391.8 N
    est = CollisionEstimator(settle_time=settle_time, consecutive=1)
    r = est.run(cur, np.zeros(n))
    assert int(np.argmax(r.exceeding)) == blank and r.exceeding[blank:].all()
    est2 = CollisionEstimator(settle_time=settle_time, consecutive=1)
    first = next(k for k in range(n) if (est2.step(3.0, 0.0), est2.exceeding)[1])
    assert first == blank


# ------------------------------------------------------------------ plant
def test_reset_reseeds_the_noise():
    """Bug caught: reset() that keeps the generator's state (the FMU hid it by building a new core)."""
    ax = BallScrewAxis(move_start=0.0)
    a = ax.simulate(400)
    ax.reset()
    b = ax.simulate(400)
    for name in a:
        assert a[name].tobytes() == b[name].tobytes(), name


def test_a_state_saved_while_holding_after_a_stop_restores_the_hold():
    """Bug caught: a state without the hold position (stop category 2) restored an axis that drove
    back to the start; the state test saved only mid-contact, before any stop."""
    params = dict(stop_category=2, stop_enabled=True)
    n, k_stop, k_save = 3000, 1200, 2200
    stop = np.zeros(n, bool)
    stop[k_stop:] = True
    ref = BallScrewAxis(**params)
    full = ref.simulate(n, stop)
    assert full["stopped"][k_save] and abs(full["position_reference"][k_save] - full["position_true"][k_save]) < 1e-3
    a = BallScrewAxis(**params)
    a.simulate(k_save, stop[:k_save])
    b = BallScrewAxis(**params)
    b.set_state(a.get_state())
    assert b.get_state() == a.get_state()
    rest = b.simulate(n - k_save, stop[k_save:])
    for name in rest:
        assert rest[name].tobytes() == full[name][k_save:].tobytes(), name
    assert abs(rest["position_true"][-1] - full["position_true"][k_save]) < 1e-4  # still holding there


def test_breakaway_goes_the_way_of_the_applied_force():
    """Bug caught: inside the stick band the friction sign taken from the velocity (0 there), not
    from the applied force: a stuck axis pushed beyond stiction must accelerate with the force."""
    m, dt, damping, coulomb, stiction, band = 227.0, H / 4, 667.0, 89.3, 125.0, 1e-5
    for f in (200.0, -200.0):
        v = _friction_step(0.0, f, m, dt, damping, coulomb, stiction, band, 0.0)
        assert v == pytest.approx((f - math.copysign(coulomb, f)) / m * dt, rel=1e-15, abs=0)
    assert _friction_step(0.0, 100.0, m, dt, damping, coulomb, stiction, band, 0.0) == 0.0  # below stiction: stuck
    # moving, friction opposes the velocity even against a small opposite force
    v = _friction_step(0.01, -50.0, m, dt, damping, coulomb, stiction, band, 0.0)
    assert v == pytest.approx(0.01 + (-50.0 - coulomb - damping * 0.01) / m * dt, rel=1e-15, abs=0)


def test_a_sample_delivers_the_exact_impulse_of_the_lagged_current():
    """Bug caught: the substep force taken from the lagged current at the substep's end (or start)
    instead of its exact average.  A free, frictionless axis at rest with the current reference
    stepped to i: the velocity after one sample is kf/M times the integral of the first-order lag,
    i (h - (1 - exp(-w h)) / w)."""
    ax = BallScrewAxis(noise_force_std=0.0, coulomb=0.0, stiction=0.0, damping=0.0, ripple_amplitude=0.0,
                       move_start=1.0)
    i_step, w = 10.0, ax.p["current_bandwidth"]
    ax.i_ref, ax.i_act = i_step, 0.0
    ax.step()
    impulse = i_step * (H - (1.0 - math.exp(-w * H)) / w)
    assert ax.v == pytest.approx(ax.kf / ax.mass_total * impulse, rel=1e-12, abs=0)
    assert ax.i_act == pytest.approx(i_step * (1.0 - math.exp(-w * H)), rel=1e-12, abs=0)


# ------------------------------------------------------------------ studies
def test_the_study_false_alarm_column_follows_k(tmp_path, estimator_fmu, plant_fmu):
    """Bug caught: a cache key without k gave every k the rate of the first one computed.  Each k's
    rate equals the orthant prediction with that configuration's idle autocorrelation."""
    import shutil

    from dobguard.studies import runner as studies
    from dobguard.studies.runner import StudySpec, read_results, run_study

    folder = tmp_path / "fmus"
    folder.mkdir()
    shutil.copy(estimator_fmu, folder / "CollisionEstimator.fmu")
    shutil.copy(plant_fmu, folder / "BallScrewAxis.fmu")
    spec = StudySpec(name="k", axes={"k": [3.0, 4.0, 5.0], "drill_diameter": [0.007]}, fmu_dir=str(folder),
                     build="python")
    rows = sorted(read_results(run_study(spec, tmp_path / "k.csv", serial=True, progress=False)),
                  key=lambda r: r["k"])
    point = spec.points()[0]
    rho = studies.prepare([point])["rho"]  # the configuration's calibration, made again
    rates = [r["false_alarms_per_hour"] for r in rows]
    assert rates[0] > rates[1] > rates[2] > 0
    for r in rows:
        assert r["false_alarms_per_hour"] == pytest.approx(false_alarms_per_hour(r["k"], r["k"], rho, 3, H),
                                                           rel=1e-6, abs=0)


def test_an_estimated_autocorrelation_that_is_not_positive_definite_still_predicts():
    """Issue 14: 4 of 2000 study points failed with scipy's 'The input matrix must be symmetric
    positive semidefinite' -- a Toeplitz matrix of estimated autocorrelations need not be valid.
    The prediction now uses the nearest valid correlation matrix of the same eigenvectors."""
    from scipy.linalg import toeplitz

    from dobguard.detection.calibration import correlation_matrix, orthant_probability

    rho = np.array([1.0, 0.999, 0.99, 0.9999, 0.98, 0.97])
    assert np.linalg.eigvalsh(toeplitz(rho[:4])).min() < -1e-3  # what scipy refused
    with pytest.raises(ValueError, match="positive semidefinite"):
        stats.multivariate_normal.cdf(-3 * np.ones(4), mean=np.zeros(4), cov=toeplitz(rho[:4]), allow_singular=True)
    c = correlation_matrix(rho, 4)
    assert np.allclose(np.diag(c), 1.0, rtol=0, atol=1e-12) and np.linalg.eigvalsh(c).min() > 0
    assert np.abs(c - toeplitz(rho[:4])).max() < 0.02  # close to the estimate
    p = orthant_probability(3.0, rho, 4)
    assert 0.0 < p <= stats.norm.sf(3.0)
    for n in (2, 3, 4, 5):
        assert false_alarms_per_hour(3.0, 3.0, rho, n, H) > 0.0
    # a valid matrix, even a singular one, is used unchanged
    valid = 0.9 ** np.arange(6)
    assert np.array_equal(correlation_matrix(valid, 5), toeplitz(valid[:5]))
    assert np.array_equal(correlation_matrix(np.ones(6), 4), np.ones((4, 4)))


def test_decimation_is_the_first_lag_below_005_and_at_most_61():
    """Lags 1..60 are measured: an estimate correlated beyond them is decimated by 61."""
    rng = np.random.default_rng(12)
    e = rng.standard_normal(200_000)
    for phi, expect in ((0.5, 5), (0.995, 61)):     # 0.5^5 = 0.031 < 0.05 <= 0.5^4; 0.995^60 = 0.74
        x = np.empty_like(e)
        x[0] = e[0]
        for i in range(1, x.size):
            x[i] = phi * x[i - 1] + e[i]
        assert calibrate(x).decimation == expect


@pytest.mark.parametrize("seed", [0, 1])
def test_chi_square_merges_each_tail_until_its_outer_bin_expects_five(seed):
    """Against the same test done another way: tails merged by cumulative sums from each end."""
    from dobguard.detection.calibration import chi_square_normal
    x = np.random.default_rng(seed).standard_normal(5000) * 80.0 + 30.0
    width = 8.0
    res = chi_square_normal(x, bin_width=width)
    mu, sigma = x.mean(), x.std()
    edges = np.arange(x.min(), x.max() + width, width)
    obs = np.histogram(x, edges)[0].astype(float)
    cdf = stats.norm.cdf(edges, mu, sigma)
    cdf[0], cdf[-1] = 0.0, 1.0
    exp = np.diff(cdf) * x.size
    lo = int(np.argmax(np.cumsum(exp) >= 5.0))            # bins 0..lo become one
    hi = exp.size - 1 - int(np.argmax(np.cumsum(exp[::-1]) >= 5.0))
    assert 0 < lo and hi < exp.size - 1                    # both tails do merge here
    o = np.r_[obs[:lo + 1].sum(), obs[lo + 1:hi], obs[hi:].sum()]
    e = np.r_[exp[:lo + 1].sum(), exp[lo + 1:hi], exp[hi:].sum()]
    assert e[0] >= 5.0 and e[-1] >= 5.0 and res.bins == o.size and res.dof == o.size - 3 and res.samples == 5000
    assert res.statistic == pytest.approx(float(np.sum((o - e) ** 2 / e)), rel=1e-12, abs=0)
    assert res.critical == pytest.approx(stats.chi2.ppf(0.95, o.size - 3), rel=1e-12, abs=0)


def test_cruise_samples_keep_the_top_speed_itself():
    from dobguard.detection.calibration import cruise_samples
    v = np.array([0.0, 1.0, 2.0, -2.0, 1.99, 2.0])
    np.testing.assert_array_equal(cruise_samples(v, np.arange(6), fraction=1.0), [2, 3, 5])
    np.testing.assert_array_equal(cruise_samples(v, np.arange(6), fraction=0.99), [2, 3, 4, 5])


def test_a_chi_square_of_too_few_samples_is_refused():
    from dobguard.detection.calibration import chi_square_normal
    with pytest.raises(ValueError, match="needs at least 10 samples, got 9"):
        chi_square_normal(np.arange(9.0))
    assert chi_square_normal(np.arange(10.0)).samples == 10
