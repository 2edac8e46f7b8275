"""Detector 1 (whitened matched-filter GLR bank) and its calibration to a false-alarm budget.

References: the whiteness of the fitted filter's residuals on independent idle
data; a brute-force likelihood ratio built from the AR model's Gaussian density
and an independently discretized low-pass (scipy.signal.bilinear); counted
against predicted false alarms on long idle runs; the per-sample path as the
oracle of the vectorized one.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import minimize_scalar
from scipy.signal import bilinear, lfilter

from collision_estimator import CollisionEstimator
from collision_estimator.core import GLR_WINDOWS, ParameterError
from dobguard.detection.budget import (BudgetError, TailModel, UpcrossingCounter, calibrate_budget, directional, fit_whitening, idle_estimates, residuals)

H = 0.000125
#: The bank's windows as docs/detectors.md states them (14, 1 to 128 samples): the reference's own list.
BANK_WINDOWS = (1, 2, 3, 4, 6, 8, 12, 16, 24, 32, 48, 64, 96, 128)


@pytest.fixture(scope="module")
def whitening():
    return fit_whitening([idle_estimates("x", {}, 2.0, seed=11)], order=12)


@pytest.fixture(scope="module")
def glr(whitening):
    mean, a, sigma = whitening
    # the paper's rule at 1 per 1000 h (mu +- 6.4 sigma of the idle estimate): the rule while cutting
    return dict(detector=1, glr_mean=mean, glr_sigma=sigma, glr_threshold=6.9, velocity_deadband=0.02,
                threshold=505.0, threshold_lower=-534.0, **{f"whiten_{i}": v for i, v in enumerate(a, start=1)})


def plant_trace(impact, seed, axis="x", duration=0.55, **plant):
    from ballscrew_axis import BallScrewAxis
    from ballscrew_axis.presets import preset_parameters

    p = preset_parameters(axis, impact)
    p.update(seed=seed, **plant)
    r = BallScrewAxis(**p).simulate(int(round(duration / H)))
    return r["current_ref"], r["position"], r["contact"]


# ------------------------------------------------------------------ whitening
def test_the_fitted_filter_leaves_idle_residuals_white(whitening):
    """Lags 1..10 of the residual autocorrelation below 0.02 on idle data the fit never saw;
    the raw estimate is far from white (rho_1 ~ 0.99)."""
    mean, a, sigma = whitening
    other = idle_estimates("x", {}, 2.0, seed=12)
    e = residuals(other, mean, a)
    e = e - e.mean()
    rho = np.array([e[k:] @ e[:-k] / (e @ e) for k in range(1, 11)])
    assert np.all(np.abs(rho) < 0.02), rho
    x = other - other.mean()
    assert x[1:] @ x[:-1] / (x @ x) > 0.95
    assert e.std() == pytest.approx(sigma, rel=0.03)
    assert sigma < 0.1 * other.std()  # the innovation is a small part of the idle spread
    assert a[12:] == [0.0] * 4


def test_the_whitening_fit_refuses_too_little_data_and_a_bad_order():
    with pytest.raises(BudgetError, match="order must be 1..16"):
        fit_whitening([np.zeros(100000)], order=17)
    with pytest.raises(BudgetError, match="at least 12000 idle samples"):
        fit_whitening([np.random.default_rng(0).normal(size=5000)], order=12)


# --------------------------------------------------------- GLR vs brute force
def _brute_force_statistic(x, mean, a, sigma, g, k):
    """max over the bank's hypotheses (step or ramp force from onset k-L+1, through (g/(s+g))^2)
    and over the amplitude of sqrt(2 ln LR) from the AR model's conditional Gaussian density."""
    num, den = bilinear([g * g], [1.0, 2 * g, g * g], fs=1.0 / H)   # independent of the core's TDF-II form
    p = len(a)
    best, best_abs = 0.0, 0.0
    for window in BANK_WINDOWS:
        for ramp in (False, True):
            if ramp and window == 1:
                continue
            onset = k - window + 1
            if onset < p:
                continue
            force = np.zeros(k + 1)
            force[onset:] = np.arange(1, window + 1) if ramp else 1.0
            shape = lfilter(num, den, force)

            def neg_log_lr(amp):
                y = x[:k + 1] - mean - amp * shape
                # innovations e_j = y_j - sum_i a_i y_{j-i}, written out (no filter routine)
                ss1 = sum((y[j] - sum(a[i] * y[j - 1 - i] for i in range(p))) ** 2 for j in range(onset, k + 1))
                y0 = x[:k + 1] - mean
                ss0 = sum((y0[j] - sum(a[i] * y0[j - 1 - i] for i in range(p))) ** 2 for j in range(onset, k + 1))
                return -(ss0 - ss1) / (2 * sigma * sigma)

            res = minimize_scalar(neg_log_lr, bounds=(-2000.0, 2000.0), method="bounded",
                                  options={"xatol": 1e-9})
            t = math.copysign(math.sqrt(max(-2 * res.fun, 0.0)), res.x)
            if abs(t) > best_abs:
                best, best_abs = t, abs(t)
    return best


@pytest.mark.parametrize("case", ["noise", "ramp", "step"])
def test_the_bank_equals_a_brute_force_likelihood_ratio(whitening, case):
    """On 300-sample signals (AR noise from the fitted model, plus a force ramp or step), the
    core's statistic at the last sample equals the maximum over the bank of sqrt(2 ln LR), each
    LR maximized over the amplitude numerically from the Gaussian density."""
    mean, a, sigma = whitening
    rng = np.random.default_rng({"noise": 1, "ramp": 2, "step": 3}[case])
    n = 300
    e = rng.normal(0.0, sigma, n + 500)
    x = mean + lfilter([1.0], np.r_[1.0, -np.array(a)], e)[500:]
    g = 1500.0
    num, den = bilinear([g * g], [1.0, 2 * g, g * g], fs=1.0 / H)
    force = np.zeros(n)
    if case == "ramp":
        force[n - 30:] = 60.0 * np.arange(1, 31)
    elif case == "step":
        force[n - 10:] = 1500.0
    x = x + lfilter(num, den, force)
    est = CollisionEstimator("x", detector=1, glr_mean=mean, glr_sigma=sigma, glr_threshold=7.0,
                             velocity_deadband=0.02, **{f"whiten_{i}": v for i, v in enumerate(a, start=1)})
    # drive the detector stage directly with x as F_col^ (the filters ahead of it are tested elsewhere)
    for k in range(n):
        t = est._glr_step(float(x[k]), k)
    ref = _brute_force_statistic(x, mean, a[:12], sigma, g, n - 1)
    assert t == pytest.approx(ref, rel=1e-6, abs=1e-6)
    # the bank as documented: the 14 windows, a step each and a ramp from L = 2, taps as long as the window
    assert GLR_WINDOWS == BANK_WINDOWS and len(est.bank) == 27
    assert [w for w, _, _ in est.bank] == [w for w in BANK_WINDOWS for _ in range(1 if w == 1 else 2)]
    assert all(len(taps) == w for w, taps, _ in est.bank)
    if case != "noise":
        assert t > 7.0


# ------------------------------------------------------------ the two paths
def test_step_and_run_give_the_same_statistic_and_detection(glr):
    cur, pos, contact = plant_trace("drill_7mm_x", 4)
    a = CollisionEstimator("x", **glr)
    per = [(a.step(c, p)[3], a.statistic) for c, p in zip(cur.tolist(), pos.tolist())]
    b = CollisionEstimator("x", **glr)
    res = b.run(cur, pos)
    stat = np.array([s for _, s in per])
    assert np.max(np.abs(stat - res.statistic)) <= 1e-9
    assert np.array_equal(stat, res.statistic)              # in fact bit-equal: the same sums in order
    assert np.array_equal(np.array([c for c, _ in per]), res.collision)
    assert a.detection_index == int(res.detections[0]) == b.detection_index
    assert int(res.detections[0]) == int(np.flatnonzero(res.exceeding)[0])  # a run's first sample detects
    k0 = int(np.flatnonzero(contact)[0])
    assert 0 < (a.detection_index - k0) * H < 0.004         # the 7 mm drill within 4 ms


def test_both_paths_agree_from_an_unsteady_first_sample_and_after_a_cut(glr):
    """Random current from the first sample (the whitening history starts at sample 0's value), and
    a chunk holding a cut and, after its pause, a detection by the bank: step() and run() agree."""
    rng = np.random.default_rng(7)
    cur = rng.normal(0.0, 2.0, 3000)
    pos = 0.2 + np.cumsum(rng.normal(0, 2e-6, 3000))
    a = CollisionEstimator("x", **glr)
    stat = [a.step(c, p) and a.statistic for c, p in zip(cur.tolist(), pos.tolist())]
    assert np.array_equal(np.array(stat), CollisionEstimator("x", **glr).run(cur, pos).statistic)
    cur, pos, contact = plant_trace("drill_7mm_x", 8)
    cut = np.zeros(cur.size, bool)
    cut[2000:2400] = True
    ref = CollisionEstimator("x", **glr)
    for c, p, u in zip(cur.tolist(), pos.tolist(), cut.tolist()):
        ref.step(c, p, False, u)
    est = CollisionEstimator("x", **glr)
    est.run(cur, pos, cutting=cut)
    assert est.detection_index == ref.detection_index > int(np.flatnonzero(contact)[0])


def test_chunks_and_a_restored_state_continue_the_same_run(glr):
    cur, pos, _ = plant_trace("drill_7mm_x", 5)
    whole = CollisionEstimator("x", **glr).run(cur, pos)
    est = CollisionEstimator("x", **glr)
    edges = [0, 777, 1554, 2331, 3000]
    parts = [est.run(cur[i:j], pos[i:j]).statistic for i, j in zip(edges, edges[1:])]
    saved = est.get_state()
    other = CollisionEstimator("x", **glr)
    other.set_state(saved)
    rest = [other.step(c, p) and other.statistic for c, p in zip(cur[3000:].tolist(), pos[3000:].tolist())]
    assert np.array_equal(np.concatenate(parts + [np.array(rest)]), whole.statistic)
    assert other.detection_index == int(whole.detections[0])
    bad = dict(saved, residual_history=saved["residual_history"][:-1])
    with pytest.raises(ValueError, match="residual_history needs 128 values, got 127"):
        other.set_state(bad)


def test_detector_1_is_one_sided_by_the_direction_of_motion(glr):
    """A force step against the motion alarms; the same step along it (a pull, not a collision)
    does not, though its statistic is as large; in -x the sides swap."""
    for direction in (1.0, -1.0):
        for against in (True, False):
            cur, pos, _ = plant_trace(None, 3, impact_type=4, impact_onset=0.3, end_position=0.5 * direction,
                                      impact_peak=(1200.0 if against else -1200.0) * direction)
            res = CollisionEstimator("x", **glr).run(cur, pos)
            k = int(round(0.3 / H))
            assert np.abs(res.statistic[k:k + 80]).max() > 2 * glr["glr_threshold"]
            assert bool(res.collision.any()) == against
            expected = directional(res.statistic, res.velocity, 0.02) > glr["glr_threshold"]
            expected[:40] = False
            assert np.array_equal(res.exceeding, expected)


def test_at_rest_both_sides_are_tested(glr):
    """Within velocity_deadband of rest a force of either sign is a collision (a moving workpiece,
    a crash at standstill): both paths alarm."""
    for peak in (1500.0, -1500.0):
        cur, pos, _ = plant_trace(None, 5, duration=0.9, impact_type=4, impact_onset=0.8, impact_peak=peak)
        res = CollisionEstimator("x", **glr).run(cur, pos)
        k = int(round(0.8 / H))
        assert np.abs(res.velocity[k:]).max() < 0.02 and not res.collision[:k].any()
        assert res.collision[-1]
        a = CollisionEstimator("x", **glr)
        for c, p in zip(cur.tolist(), pos.tolist()):
            a.step(c, p)
        assert a.detection_index == int(res.detections[0])


def test_a_pause_carries_into_a_run_without_the_cutting_argument(glr):
    """A cut that ends inside a chunk: the next chunks, run without `cutting`, still pause for
    cutting_settle (25 ms: the drill's contact falls in it), as step() does."""
    for params in ({}, glr):
        cur, pos, _ = plant_trace("drill_7mm_x", 6)
        cut = np.zeros(cur.size, bool)
        k0 = 3600
        cut[3000:3550] = True                         # the exit at 3550, its pause into the next chunk
        ref = CollisionEstimator("x", cutting_settle=0.025, **params)
        for c, p, u in zip(cur.tolist(), pos.tolist(), cut.tolist()):
            ref.step(c, p, False, u)
        est = CollisionEstimator("x", cutting_settle=0.025, **params)
        est.run(cur[:k0], pos[:k0], cutting=cut[:k0])
        res = est.run(cur[k0:3700], pos[k0:3700])      # inside the pause, no cut in it
        assert not res.exceeding.any()
        assert est.get_state()["cutting_edge"] == 3550 and est.get_state()["cutting"] is False
        est.run(cur[3700:], pos[3700:])
        assert est.detection_index == ref.detection_index


def test_full_moves_and_reversals_raise_nothing_but_the_sign_step_would(glr):
    """Starts, stops and reversals: no alarm with the smoothed Coulomb term; with the paper's sign
    function the same whitened statistic jumps far beyond the threshold at the start."""
    for plant in ({}, {"end_position": 0.1, "reciprocate": True, "dwell_time": 0.02}):
        cur, pos, _ = plant_trace(None, 2, duration=0.8, **plant)
        res = CollisionEstimator("x", **glr).run(cur, pos)
        assert not res.collision.any()
        assert np.abs(res.statistic[40:]).max() < glr["glr_threshold"]
    sharp = CollisionEstimator("x", **glr)
    object.__setattr__(sharp, "_deadband", 0.0)  # the paper's sgn(v) in front of the same detector
    res = sharp.run(cur, pos)
    assert np.abs(res.statistic[40:]).max() > 2 * glr["glr_threshold"]


def test_detector_1_parameters_are_checked_by_name():
    with pytest.raises(ParameterError, match="'velocity_deadband' must be > 0 with detector = 1"):
        CollisionEstimator("x", detector=1)
    with pytest.raises(ParameterError, match="'glr_sigma' must be > 0 with detector = 1"):
        CollisionEstimator("x", detector=1, glr_sigma=0.0, velocity_deadband=0.01)
    with pytest.raises(ParameterError, match="'detector' must be <= 1"):
        CollisionEstimator("x", detector=2)
    CollisionEstimator("x", glr_sigma=0.0)  # unused by detector 0


# ---------------------------------------------------------------- calibration
def test_upcrossings_count_run_starts_across_chunks():
    c = UpcrossingCounter([1.0])
    c.add(np.array([0.0, 2.0, 2.0, 0.0, 3.0]))
    c.add(np.array([3.0, 0.0, 5.0]))
    assert c.counts == [3] and c.samples == 8


def test_the_tail_model_recovers_a_known_rate():
    u = np.array([3.5, 3.75, 4.0, 4.25, 4.5])
    rate = np.exp(16.0 + 0.5 * np.log(u) - u * u / 2)
    tail = TailModel.fit(u, np.rint(rate * 2.0).astype(int), 2.0)
    assert tail.c0 == pytest.approx(16.0, abs=0.05) and tail.c1 == pytest.approx(0.5, abs=0.05)
    level = tail.level(1e-3)
    assert tail.rate(level) == pytest.approx(1e-3, rel=1e-4) and 6.5 < level < 7.5
    with pytest.raises(BudgetError, match="at least 10 alarms at each level"):
        TailModel.fit(u, [100, 50, 20, 9, 3], 1.0)


def test_counted_false_alarms_match_the_prediction_on_independent_idle_runs(tmp_path):
    """The budget calibration's own check (fast path, an independent seed): counted vs predicted
    within a factor of 2 at three levels above the fitted ones; whitened, and written as start values."""
    bc = calibrate_budget("x", 1e-3, fit_hours=0.25, check_hours=0.5, fit_levels=(3.25, 3.5, 3.75, 4.0, 4.25),
                          check_levels=(4.5, 4.75, 5.0))
    for row in bc.check:
        assert row["counted"] >= 10
        assert 0.5 <= row["predicted"] / row["counted"] <= 2.0, row
    assert max(abs(r) for r in bc.whiteness) < 0.02
    assert 6.3 < bc.glr_threshold < 7.5
    assert 6.0 < bc.paper_rule["k"] < 6.8            # the paper rule at 1 per 1000 h (issue: 6.4 sigma)
    assert bc.runs["check"]["paper_counts"]["paper_budget"] == 0
    path = bc.save(tmp_path / "b.json")
    import json

    params = json.loads(path.read_text())["parameters"]
    est = CollisionEstimator("x", **params)          # everything the FMU needs
    assert est.params.detector == 1 and est.params.glr_threshold == bc.glr_threshold
    again = type(bc).load(path)
    assert again.tail.rate(5.0) == bc.tail.rate(5.0)


# -------------------------------------------------------------------- cutting
def cutting_trace(mean, impact=None, seed=1):
    from ballscrew_axis import BallScrewAxis

    from dobguard.bench.scenarios import cutting_scenario

    sc = cutting_scenario(mean, impact).with_seed(seed)
    r = BallScrewAxis(**sc.plant_parameters()).simulate(sc.steps())
    return r["current_ref"], r["position"], r["cutting"], r["contact"]


@pytest.mark.parametrize("detector", [0, 1])
def test_the_cutting_policy_is_the_same_in_both_paths_and_across_chunks(glr, detector):
    cur, pos, cut, _ = cutting_trace(400.0, "drill_7mm_x", seed=3)
    params = glr if detector else {}
    a = CollisionEstimator("x", **params)
    per = [(a.step(c, p, False, u), a.statistic, a.exceeding)
           for c, p, u in zip(cur.tolist(), pos.tolist(), cut.tolist())]
    res = CollisionEstimator("x", **params).run(cur, pos, cutting=cut)
    assert np.array_equal(np.array([s for _, s, _ in per]), res.statistic)
    assert np.array_equal(np.array([e for _, _, e in per]), res.exceeding)
    assert np.array_equal(np.array([o[3] for o, _, _ in per]), res.collision)
    edges = [0, 2001, 2050, 3600, 3700, cur.size]  # chunks that start and end inside the cut and its pause
    b = CollisionEstimator("x", **params)
    stats = []
    for i, j in zip(edges, edges[1:]):
        if i == 3700:  # restore a state saved during the cut
            saved = b.get_state()
            b = CollisionEstimator("x", **params)
            b.set_state(saved)
        stats.append(b.run(cur[i:j], pos[i:j], cutting=cut[i:j]).statistic)
    assert np.array_equal(np.concatenate(stats), res.statistic)
    assert b.detection_index == a.detection_index >= 0


def test_cutting_alone_raises_nothing_and_the_drill_during_the_cut_is_detected(glr):
    """800 N with tooth harmonics +-400 N: without the NC's signal detector 1 alarms at the cut
    entry; with it (the paper's rule at the budget on the change from the cutting level), nothing,
    and the 7 mm drill in the cut is still detected within 4 ms."""
    cur, pos, cut, _ = cutting_trace(800.0, seed=4)
    assert CollisionEstimator("x", **glr).run(cur, pos).collision.any()
    res = CollisionEstimator("x", **glr).run(cur, pos, cutting=cut)
    assert not res.collision.any()
    cur, pos, cut, contact = cutting_trace(800.0, "drill_7mm_x", seed=4)
    est = CollisionEstimator("x", **glr)
    est.run(cur, pos, cutting=cut)
    k0 = int(np.flatnonzero(contact)[0])
    assert 0 < (est.detection_index - k0) * H < 0.004
    on = np.flatnonzero(cut)
    assert np.all(res.statistic[on[0] + 128:on[-1]] == 0.0)  # the bank is muted while cutting


def test_the_pause_after_a_change_of_cutting_and_the_tracked_level():
    """Detection pauses for cutting_settle after each change; while cutting, the paper rule tests
    F_col^ minus the level L += h/tau (F_col^ - mean - L), so a steady cutting load is not a collision."""
    est = CollisionEstimator("x", threshold=100.0, threshold_lower=-100.0, consecutive=1, settle_time=0.0,
                             cutting_settle=0.001, cutting_time_constant=0.002)
    n = 400
    cur = np.zeros(n)
    cur[100:] = 300.0 / est.coef.thrust_gain      # a 300 N load appears with the cut at sample 100
    cut = np.zeros(n, bool)
    cut[100:300] = True
    res = est.run(cur, np.zeros(n), cutting=cut)
    paused = np.zeros(n, bool)
    paused[100:108] = paused[300:308] = True       # 1 ms = 8 samples after each change
    assert not res.exceeding[paused].any()
    assert not res.exceeding[150:300].any()        # the level tracks the load
    assert res.exceeding[308] and res.detections[-1] == 308   # the cut ended, the load did not: detected
    one = CollisionEstimator("x", threshold=100.0, threshold_lower=-100.0, consecutive=1, settle_time=0.0,
                             cutting_settle=0.001, cutting_time_constant=0.002)
    per = []
    for c, u in zip(cur.tolist(), cut.tolist()):
        one.step(c, 0.0, False, u)
        per.append(one.exceeding)
    assert np.array_equal(np.array(per), res.exceeding)
    assert est.get_state()["cutting"] is False and est.get_state()["cutting_level"] == 0.0
    half = CollisionEstimator("x", threshold=100.0, threshold_lower=-100.0, consecutive=1, settle_time=0.0,
                              cutting_settle=0.001, cutting_time_constant=0.002)
    half.run(cur[:200], np.zeros(200), cutting=cut[:200])
    lam, level, f = H / 0.002, 0.0, res.force_collision
    for k in range(100, 200):                      # the level about the thresholds' midpoint (0 N here)
        level = level + lam * ((f[k] - 0.0) - level)
    assert half.get_state()["cutting_level"] == level
    assert level == pytest.approx(300.0, rel=0.01)


def test_a_budget_calibration_from_an_idle_trace_agrees_with_the_simulated_one():
    """Six minutes of recorded idle cruise (here: the fast path's current and encoder samples, as a
    servo trace would give them): whitening and threshold from the first half, checked on the second."""
    from dobguard.detection.budget import calibrate_budget_trace
    from dobguard.detection.fastpath import FastIdle

    fast = FastIdle(axis="x", seed=21)
    cur, pos = fast.chunk(int(round(360.0 / H)))
    bc = calibrate_budget_trace(cur, pos, 1e-3, axis="x", fit_levels=(3.25, 3.5, 3.75, 4.0, 4.25),
                                check_levels=(4.0, 4.25))
    assert bc.runs["trace"]["stretches"] == 1
    assert max(abs(r) for r in bc.whiteness) < 0.02
    assert 6.3 < bc.glr_threshold < 7.5
    for row in bc.check:
        assert 0.5 <= row["predicted"] / row["counted"] <= 2.0, row
    with pytest.raises(BudgetError, match="no cruise stretch"):
        calibrate_budget_trace(np.zeros(5000), np.zeros(5000))


def test_the_comparisons_offline_rules_find_the_fmus_own_alarm(glr, native_plant, native_estimator):
    """dobguard.detection.detectors finds each detector's first detection again from the bench's outputs
    (for the latency against the budget): at the FMU's own thresholds it is the FMU's alarm row."""
    from dobguard.detection.detectors import first_glr_detection, first_rule_detection
    from dobguard.bench.master import Bench
    from dobguard.bench.scenarios import PAPER_SCENARIOS

    settle = int(round(0.005 / H)) + 1
    paper = {"threshold": 391.8, "threshold_lower": -421.2, "consecutive": 3}
    with Bench(native_plant[2], native_estimator[2]) as bench:
        for seed in (1, 2):
            sc = PAPER_SCENARIOS["drill_7mm_x"].with_seed(seed)
            r = bench.run(sc, glr)
            row = first_glr_detection(r["estimator.glr_statistic"], r["estimator.velocity"], 0.02,
                                      glr["glr_threshold"], settle)
            assert row == int(np.flatnonzero(r["estimator.collision"])[0])
            r = bench.run(sc, paper)
            row = first_rule_detection(r["estimator.force_collision"], 391.8, -421.2, 3, settle)
            assert row == int(np.flatnonzero(r["estimator.collision"])[0])


@pytest.mark.parametrize("detector", [0, 1])
def test_the_cutting_level_starts_from_zero_at_every_cut_entry(detector):
    """Two cuts: at the second entry the level restarts from 0 (L = lam (x - mean) after its first
    sample), in the per-sample path and in the vectorized one, whatever the first cut left."""
    from collision_estimator import CollisionEstimator

    params = {"detector": detector, "velocity_deadband": 0.02, "glr_mean": 5.0, "glr_sigma": 30.0}
    rng = np.random.default_rng(4)
    n = 3000
    cur = rng.normal(2.0, 0.3, n)
    pos = 0.1 + np.cumsum(rng.normal(1e-5, 1e-6, n))
    cut = np.zeros(n, bool)
    cut[500:1200] = True
    cut[2000:2600] = True
    est = CollisionEstimator(**params)
    for k in range(2001):  # through the second entry's first sample
        out = est.step(float(cur[k]), float(pos[k]), False, bool(cut[k]))
        if k == 1199:
            first_cut_level = est.get_state()["cutting_level"]
    state = est.get_state()
    mid = est._cut_mid
    assert first_cut_level != 0.0
    assert state["cutting_level"] == est._lam * (out[1] - mid - 0.0)  # from zero, not from the first cut's level
    vec = CollisionEstimator(**params)
    vec.run(cur[:2001], pos[:2001], cutting=cut[:2001])
    assert vec.get_state()["cutting_level"] == state["cutting_level"]
