"""Semantic bugs a single-token mutation does not make, each pinned by a test against an independent
computation: the budget check's ratio, the independence of the budget's fit and check data, the
comparison's latency and its detection rules, and the oracle's statistic."""
import math

import numpy as np
import pytest

from dobguard.detection import budget as B
from dobguard.detection.budget import TailModel, check_rows, split_halves
from dobguard.detection.detectors import _latency, _oracle, first_glr_detection, first_rule_detection

H = 0.000125


# ------------------------------------------------------------------ the budget
def test_the_check_ratio_is_predicted_over_counted():
    """calibrate --budget prints it and the result keeps it: predicted / counted, so above 1 the
    model overestimates and the budget errs on the safe side (inverted, it says the opposite)."""
    tail = TailModel(c0=16.0, c1=0.4, levels=[3.5, 4.5], counts=[100, 20], hours=1.0)
    rows = check_rows(tail, [4.75, 5.0, 5.5], [532, 144, 0], 2.0)
    for row in rows:
        assert row["predicted"] == pytest.approx(tail.rate(row["level"]) * 2.0, rel=1e-12)
    assert rows[0]["ratio"] == pytest.approx(rows[0]["predicted"] / 532, rel=1e-12)
    assert rows[1]["ratio"] == pytest.approx(rows[1]["predicted"] / 144, rel=1e-12)
    assert rows[2]["ratio"] == math.inf  # nothing counted


class _Recorder:
    """Fakes of the fast-path idle runs: what each step of calibrate_budget asks for, and data that
    tells the steps apart (each seed's own noise level and counts)."""

    def __init__(self):
        self.estimates, self.counts = {}, {}

    def idle_estimates(self, axis, estimator, minutes, seed, plant=None, settle=0.05, host_every=1):
        x = -14.0 + (4.0 + seed) * np.random.default_rng(seed).standard_normal(int(minutes * 60 / H) // 20)
        self.estimates[seed] = x
        return x

    def idle_counts(self, axis, estimator, hours, levels, seed, plant=None, rules=None, host_every=1, **kw):
        counter = B.UpcrossingCounter(levels)
        # a Gaussian-like tail, scaled by the seed so each run's counts are its own
        counter.counts = [int(round(seed * 3e5 * hours * math.exp(-u * u / 2))) for u in counter.levels]
        counter.samples = int(round(hours * 3600 / H))
        counter.rule_counts = {name: 10 * seed for name in (rules or {})}
        self.counts[seed] = (tuple(counter.levels), list(counter.counts))
        return counter


def test_the_budgets_four_steps_use_four_independent_runs(monkeypatch):
    """Whitening fit, whiteness check, tail fit and counted check each on their own seed (the docs
    call the checks independent), and each step gets its own run's data."""
    rec = _Recorder()
    monkeypatch.setattr(B, "idle_estimates", rec.idle_estimates)
    monkeypatch.setattr(B, "idle_counts", rec.idle_counts)
    seen = {}
    fit_whitening, residuals = B.fit_whitening, B.residuals

    def spy_fit(segments, order=12):
        seen["fit"] = [id(s) for s in segments]
        return fit_whitening(segments, order)

    def spy_residuals(values, mean, coefficients):
        seen["whiteness"] = id(values)
        return residuals(values, mean, coefficients)

    monkeypatch.setattr(B, "fit_whitening", spy_fit)
    monkeypatch.setattr(B, "residuals", spy_residuals)
    bc = B.calibrate_budget("x", 1e-3, fit_hours=0.5, check_hours=1.0, seed=7, whiten_minutes=1.0)
    seeds = {step: bc.runs[step]["seed"] for step in ("whitening", "whiteness", "fit", "check")}
    assert seeds == {"whitening": 7, "whiteness": 10, "fit": 8, "check": 9}
    assert len(set(seeds.values())) == 4 and set(rec.estimates) == {7, 10} and set(rec.counts) == {8, 9}
    assert seen["fit"] == [id(rec.estimates[7])] and seen["whiteness"] == id(rec.estimates[10])
    assert bc.tail.counts == rec.counts[8][1]  # the tail is fitted to the fit run's counts ...
    levels, counted = rec.counts[9]
    assert [r["counted"] for r in bc.check] == counted[:len(bc.check)]  # ... and checked on the check run's
    assert bc.runs["check"]["glr_count"] == counted[-1] and levels[-1] == pytest.approx(bc.glr_threshold)
    for row in bc.check:
        assert row["ratio"] == pytest.approx(row["predicted"] / row["counted"], rel=1e-12)


@pytest.mark.parametrize("seed", range(20))
def test_a_traces_fit_and_check_halves_share_no_sample(seed):
    """calibrate --budget --trace: the cruise samples cut at half their count, by time; the check
    half never overlaps the fit half and together they are every cruise sample."""
    rng = np.random.default_rng(seed)
    edges = np.sort(rng.choice(np.arange(1, 100_000), size=2 * int(rng.integers(1, 8)), replace=False))
    segments = [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2])]
    fit, check = split_halves(segments)
    covered = lambda parts: set().union(*(range(a, b) for a, b in parts)) if parts else set()
    total = sum(b - a for a, b in segments)
    assert covered(fit) & covered(check) == set()
    assert covered(fit) | covered(check) == covered(segments)
    assert sum(b - a for a, b in fit) == total // 2
    assert not fit or not check or max(b for _, b in fit) <= min(a for a, _ in check)  # fit first, by time


# ------------------------------------------------------------------ the comparison's rules
def test_the_paper_rule_reports_the_first_side_to_detect_after_the_settling():
    f = np.zeros(200)
    f[40:45] = -10.0   # lower side: 5 samples from 40 -> the third is row 42
    f[60:63] = 10.0    # upper side: 3 samples from 60 -> row 62
    f[5:8] = 10.0      # inside the settling: not counted
    assert first_rule_detection(f, 5.0, -5.0, 3, settle=10) == 42
    assert first_rule_detection(-f, 5.0, -5.0, 3, settle=10) == 42   # the sides swapped: the same row
    assert first_rule_detection(f, 5.0, -5.0, 6, settle=10) == -1    # no run of 6
    f[90:92] = 10.0
    assert first_rule_detection(f[80:], 5.0, -5.0, 3, settle=0) == -1  # two samples are not three


def test_detector_1_is_one_sided_by_the_direction_of_motion_in_the_comparison():
    stat = np.zeros(100)
    stat[30] = 8.0     # a positive statistic
    stat[50] = -8.0    # a negative one
    v = np.full(100, 0.5)  # moving in +
    assert first_glr_detection(stat, v, 0.01, 6.0, settle=0) == 30
    assert first_glr_detection(stat, -v, 0.01, 6.0, settle=0) == 50  # moving in -: the negative one
    assert first_glr_detection(stat, np.zeros(100), 0.01, 6.0, settle=0) == 30  # at rest: either side
    assert first_glr_detection(stat, v, 0.01, 6.0, settle=31) == -1  # settling hides the first


def test_the_latency_is_the_detected_samples_time_minus_the_contact():
    """Row i of the bench holds the estimator's outputs of the sample at time[i] - h: a latency one
    sample too long is what a missing '- h' gives."""
    rows = np.zeros(100, dtype=[("time", float)])
    rows["time"] = np.arange(100) * H
    assert _latency(60, rows, 40, H) == (True, pytest.approx(19 * H, abs=1e-15), False)
    assert _latency(40, rows, 40, H) == (False, pytest.approx(math.nan, nan_ok=True), True)  # before contact
    assert _latency(41, rows, 40, H) == (True, 0.0, False)  # the contact's own sample: detected, not early
    assert _latency(-1, rows, 40, H)[0] is False


def test_the_latency_agrees_with_the_fmus_own_detection_time(native_plant, native_estimator):
    """On a bench run of the 7 mm drill: the comparison's latency of the first alarm row equals the
    FMU's detection_time output (start + index * h, computed inside the estimator) minus the time of
    the first contact."""
    from dobguard.bench.master import Bench
    from dobguard.bench.scenarios import get_scenario

    sc = get_scenario("drill_7mm_x")
    with Bench(native_plant[2], native_estimator[2], "native") as bench:
        r = bench.run(sc, {})
    k0 = int(np.flatnonzero(r["plant.contact"])[0])
    row = int(np.flatnonzero(r["estimator.collision"])[0])
    detected, latency, early = _latency(row, r, k0, H)
    assert detected and not early
    assert latency == pytest.approx(float(r["estimator.detection_time"][row]) - float(r["time"][k0]), abs=1e-12)
    assert 0.0015 < latency < 0.0045  # the paper's 2.9 ms, within the seeds' spread


# ------------------------------------------------------------------ the oracle
class _Calibration:
    whitening = []
    glr_mean = 0.0

    def __init__(self, sigma):
        self.glr_sigma = sigma


def _rows(force, contact_from):
    rows = np.zeros(force.size, dtype=[("plant.contact", bool), ("estimator.force_collision", float)])
    rows["estimator.force_collision"] = force
    rows["plant.contact"][contact_from:] = True
    return rows


def test_the_oracle_statistic_is_in_sigmas_and_crosses_where_its_closed_form_says():
    """T_k = sum s_j r_j / sqrt(sum s_j^2): on the expected response itself (no noise) T_k is
    sqrt(sum s_j^2), the detection the first k with it above the level; on white noise of sigma,
    a one-sample response detects noise of any sigma at the standard normal's rate."""
    sigma = 7.0
    s = np.r_[np.zeros(50), np.linspace(0.0, 60.0, 150)]
    move = np.zeros(200)
    hit = _rows(s, 50)
    level = 3.0
    row = _oracle(hit, hit, _rows(move, 50), _Calibration(sigma), level)
    energy = np.sqrt(np.cumsum((s[50:] / sigma) ** 2))
    assert row == 50 + int(np.flatnonzero(energy > level)[0])
    # a one-sample response: T at that sample is the whitened residual there, in sigmas, so the
    # oracle detects white noise of any sigma with the standard normal's tail probability
    one = np.zeros(200)
    one[60] = 25.0
    rng = np.random.default_rng(5)
    detections = 0
    for _ in range(4000):
        noise = _rows(sigma * rng.standard_normal(200), 50)
        found = _oracle(noise, _rows(one, 50), _rows(move, 50), _Calibration(sigma), 1.0)
        assert found in (-1, 60)
        detections += found == 60
        assert _oracle(noise, hit, _rows(move, 50), _Calibration(sigma), math.inf) == -1
    assert detections / 4000 == pytest.approx(0.158655, abs=0.02)  # P(N(0,1) > 1)


# ------------------------------------------------------------------ compare() end to end
@pytest.fixture(scope="module")
def small_comparison(tmp_path_factory, native_plant, native_estimator):
    """detectors.compare on one seed, one motion seed and 0.05 budget hours (the CI smoke's size), at a
    budget of 100 false alarms per hour."""
    import shutil

    from dobguard.detection.detectors import compare
    from dobguard.fmi import builds

    dist = tmp_path_factory.mktemp("cmp_dist")
    for fmu in (native_plant[2], native_estimator[2]):
        (dist / "native").mkdir(exist_ok=True)
        shutil.copy(fmu, dist / "native" / fmu.name)
        shutil.copy(fmu.with_suffix(".fmu.sources"), dist / "native" / f"{fmu.stem}.fmu.sources")
    saved = builds.DIST
    builds.DIST = dist
    try:
        out = dist / "detectors"
        # a budget of 100 per hour: the check hours then count alarms of every detector (at one per
        # 1000 h they all count 0, and a count taken from the wrong detector would go unseen)
        comp = compare(out, seeds=[1], budget=100.0, hours=0.05, motion_seeds=[1], build="native", progress=False)
    finally:
        builds.DIST = saved
    return comp, out, native_plant[2], native_estimator[2]


def test_the_comparisons_latencies_and_counts_are_what_the_runs_give(small_comparison):
    """Each detector's latency in the table is the FMU's own detection_time of the first alarm minus
    the first contact of a bench run with that detector's parameters (rerun here); the counted and
    predicted false alarms are the budget calibration's; the latency sweep at the calibrated
    budget finds detector 1's alarm where the FMU raised it."""
    from dobguard.bench.master import Bench
    from dobguard.bench.scenarios import PAPER_SCENARIOS
    from dobguard.detection.budget import BudgetCalibration
    from dobguard.detection.detectors import COLLISIONS, SWEEP

    comp, out, plant, est = small_comparison
    bcs = {a: BudgetCalibration.load(out / f"budget_{a}.json") for a in ("x", "z")}
    with Bench(plant, est, "native") as bench:
        for name in COLLISIONS:
            sc = PAPER_SCENARIOS[name].with_seed(1)
            bc = bcs[sc.axis]
            cal5 = comp.calibrations[sc.axis]["paper_5sigma"]
            params = {"paper_5sigma": {"threshold": cal5["threshold"], "threshold_lower": cal5["threshold_lower"],
                                       "consecutive": cal5["consecutive"], "detector": 0},
                      "paper_budget": bc.paper_parameters(), "glr_budget": bc.parameters()}
            for det, p in params.items():
                r = bench.run(sc, p)
                got = comp.runs[name][det][0]
                alarm = np.flatnonzero(r["estimator.collision"])
                t_contact = float(r["time"][np.flatnonzero(r["plant.contact"])[0]])
                if alarm.size and float(r["estimator.detection_time"][alarm[0]]) >= t_contact:
                    assert got["detected"] and not got["early"], (name, det)
                    want = float(r["estimator.detection_time"][alarm[0]]) - t_contact
                    assert got["latency"] == pytest.approx(want, abs=1e-12), (name, det)
                else:
                    assert not got["detected"], (name, det)
            glr = comp.runs[name]["glr_budget"][0]
            tighter = comp.sweep[name]["glr_budget"][SWEEP.index(1e-1)]  # a higher threshold: no earlier
            if glr["detected"] and tighter is not None:
                assert tighter >= glr["latency"] - 1e-12, name
    counts = []
    for axis, bc in bcs.items():
        fa = comp.false_alarms[axis]
        counts += [fa["glr_budget"]["counted"], fa["paper_budget"]["counted"], fa["paper_5sigma"]["counted"]]
        assert fa["paper_5sigma"]["counted"] == bc.runs["check"]["paper_counts"]["paper_5sigma"]
        assert fa["glr_budget"]["counted"] == bc.runs["check"]["glr_count"]
        assert fa["glr_budget"]["predicted_per_hour"] == pytest.approx(bc.tail.rate(bc.glr_threshold), rel=1e-12)
        assert fa["paper_budget"]["counted"] == bc.runs["check"]["paper_counts"]["paper_budget"]
        assert fa["paper_5sigma"]["hours"] == pytest.approx(bc.runs["check"]["hours"])
    assert len(set(counts)) > 2  # the counts differ: a count taken from the wrong detector shows
    # the oracle, recomputed from its definition: the whitened residual of F_col^ - mean in sigmas
    # against the whitened expected response, T_k = sum s r / sqrt(sum s^2) from the contact on, at
    # the standard-normal level of budget * h per sample
    from dataclasses import asdict

    from scipy.signal import lfilter
    from scipy.stats import norm

    quiet = {"noise_force_std": 0.0, "encoder_bits": 32}
    for name in COLLISIONS:  # the weak drills too: there a wrong centring or level moves the detection
        sc = PAPER_SCENARIOS[name]
        bc = bcs[sc.axis]
        with Bench(plant, est, "native") as bench:
            noisy = bench.run(sc.with_seed(1), bc.parameters())
            hit = bench.run(sc.__class__(**{**asdict(sc), "plant": {**sc.plant, **quiet}}), bc.parameters())
            move = bench.run(sc.__class__(**{**asdict(sc), "impact": None, "plant": {**sc.plant, **quiet}}),
                             bc.parameters())
        a = np.r_[1.0, -np.asarray(bc.whitening)]
        k0, c0 = (int(np.flatnonzero(x["plant.contact"])[0]) for x in (noisy, hit))
        r = lfilter(a, [1.0], noisy["estimator.force_collision"] - bc.glr_mean) / bc.glr_sigma
        s = lfilter(a, [1.0], hit["estimator.force_collision"] - move["estimator.force_collision"]) / bc.glr_sigma
        n = min(r.size - k0, s.size - c0)
        t = np.cumsum(s[c0:c0 + n] * r[k0:k0 + n]) / np.sqrt(np.maximum(np.cumsum(s[c0:c0 + n] ** 2), 1e-300))
        crossed = np.flatnonzero(t > norm.isf(comp.budget * H / 3600.0))
        got = comp.runs[name]["oracle"][0]
        if crossed.size:
            row = k0 + int(crossed[0])
            want = float(noisy["time"][row]) - H - float(noisy["time"][k0])
            assert got["detected"] and got["latency"] == pytest.approx(want, abs=1e-12), name
        else:
            assert not got["detected"], name
    # the 7 mm drill: every detector finds it, the oracle (which knows the onset) no later than detector 1
    assert all(comp.runs["drill_7mm_x"][d][0]["detected"] for d in comp.runs["drill_7mm_x"])
    assert comp.runs["drill_7mm_x"]["oracle"][0]["latency"] <= comp.runs["drill_7mm_x"]["glr_budget"][0]["latency"]


def test_the_tail_fit_is_weighted_least_squares_with_the_counts_as_weights():
    """ln(count/hours) + u^2/2 = c0 + c1 ln u, each level weighted by its count (a count's Poisson
    variance makes ln(count) vary as 1/count): against numpy's weighted polyfit, on counts the model
    does not fit exactly (so the weights matter)."""
    levels = [3.5, 3.75, 4.0, 4.25, 4.5]
    counts = [4000, 1500, 300, 120, 15]
    hours = 1.0
    tail = TailModel.fit(levels, counts, hours)
    u, n = np.array(levels), np.array(counts, float)
    c1, c0 = np.polyfit(np.log(u), np.log(n / hours) + u * u / 2, 1, w=np.sqrt(n))  # minimizes sum n r^2
    assert (tail.c0, tail.c1) == (pytest.approx(c0, rel=1e-9), pytest.approx(c1, rel=1e-9))
    c1_flat, c0_flat = np.polyfit(np.log(u), np.log(n / hours) + u * u / 2, 1)
    assert abs(c1_flat - c1) > 0.05  # the weights change the fit here: the test can tell them apart


def test_whitening_residuals_start_where_the_filter_has_its_history():
    """e[k] = (x[k] - m) - sum_i a_i (x[k-i] - m), from k = order on (before it the filter has no
    history: those samples are left out of the whiteness check)."""
    rng = np.random.default_rng(2)
    x = rng.standard_normal(500) * 30 - 14
    a = [0.5, -0.2, 0.1]
    e = B.residuals(x, -14.0, a)
    want = [(x[k] + 14) - sum(a[i] * (x[k - 1 - i] + 14) for i in range(3)) for k in range(3, 500)]
    assert e.size == 497 and np.allclose(e, want, rtol=0, atol=1e-9)


def test_the_paper_rule_at_the_budget_sits_k_sigma_either_side_of_the_mean():
    """mu +- k sigma with k such that the Gaussian-orthant prediction is the budget."""
    from dobguard.detection.calibration import autocorrelation, false_alarms_per_hour

    rng = np.random.default_rng(4)
    x = np.convolve(rng.standard_normal(200_000), np.ones(8) / 8, mode="valid") * 80 - 14.0  # correlated
    rule = B.paper_rule_at_budget(x, 1e-3, 3, H)
    mu, sigma = float(x.mean()), float(x.std())
    assert rule["threshold"] == pytest.approx(mu + rule["k"] * sigma, rel=1e-12)
    assert rule["threshold_lower"] == pytest.approx(mu - rule["k"] * sigma, rel=1e-12)
    rho = autocorrelation(x, 4)
    assert false_alarms_per_hour(rule["k"], rule["k"], rho, 3, H) == pytest.approx(1e-3, rel=0.01)


@pytest.mark.parametrize("budget", [1e-5, 1e-3, 0.1, 3.0, 1e-9])
def test_paper_k_is_the_root_of_the_orthant_prediction_itself(budget):
    """paper_k finds the root on a spline of the prediction's logarithm over a grid of k (13 orthant
    integrals per autocorrelation instead of 16 a budget): against the root of the integrals themselves
    (brentq to 1e-7), within 3e-5 in k (the integrals' own accuracy, 1e-4 relative, over the log-rate's
    slope of about 6 per unit k; the spline's error is far below it); a budget beyond the grid's rates
    (1e-9: k > 9) takes the integrals' own root.  Two autocorrelations: the bench's x estimate's and a
    slower one."""
    from scipy.optimize import brentq

    from dobguard.detection.calibration import false_alarms_per_hour

    for rho in ((1.0, 0.99187, 0.97041, 0.93647, 0.89223), (1.0, 0.95, 0.85, 0.72, 0.58)):
        exact = brentq(lambda k: math.log(false_alarms_per_hour(k, k, rho, 3, H)) - math.log(budget),
                       2.0, 12.0, xtol=1e-7)
        assert B.paper_k(rho, 3, budget, H) == pytest.approx(exact, abs=3e-5 if budget > 1e-8 else 1e-4)


def test_the_comparisons_summary_counts_the_detections_within_7_ms():
    """summary(): latencies in ms, the 7 ms window in ms too (in seconds it would count none)."""
    from dobguard.detection.detectors import Comparison

    runs = [{"seed": s, "detected": d, "latency": lat, "early": e}
            for s, (d, lat, e) in enumerate([(True, 0.003, False), (True, 0.0069, False), (True, 0.008, False),
                                             (False, math.nan, True), (False, math.nan, False)])]
    comp = Comparison(seeds=list(range(5)), budget=1e-3, calibrations={}, runs={"drill_5mm_x": {"glr_budget": runs}},
                      motions={}, motion_seeds=[], false_alarms={}, sweep={})
    s = comp.summary("drill_5mm_x", "glr_budget")
    assert (s["detected"], s["runs"], s["within_7ms"], s["early"]) == (3, 5, 2, 1)
    assert s["latency_ms"] == (pytest.approx(6.9), pytest.approx(3.0), pytest.approx(8.0))
