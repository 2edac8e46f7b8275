"""dobguard robustness: the plant changed from the calibration, both detectors fixed and adaptive.

The stroke counting against a reference made by hand; the bench part on x with the viscous friction
30 % above the model: the fixed detector 1 misses the drill behind its early alarms, the adaptive one
detects all 20 with the nominal latency (the issue's target: the median within 0.25 ms); the idle part's
task counts what idle_counts counts; a forged mismatch is refused naming the known ones."""

import math

import numpy as np
import pytest

from dobguard.studies import robustness as R


def test_strokes_and_reversals_are_counted_from_the_reference():
    h = 0.001
    ref = np.concatenate([np.zeros(10), np.linspace(0, 1, 50), np.ones(20), np.linspace(1, 0, 50), np.zeros(20),
                          np.linspace(0, 1, 30)])  # two whole strokes, a third cut by the run's end
    segs = R.strokes(ref)
    assert segs[:2] == [(11, 59), (81, 129)] and len(segs) == 3
    # the reversal between strokes 1 and 2 reaches 50 ms (50 samples) either side of its dwell: 9 to 131
    got = R.motion_alarms(np.array([135]), ref, h)  # after stroke 2, beyond its reversal: neither
    assert got == {"strokes": 2, "strokes_alarmed": 0, "reversals": 1, "reversals_alarmed": 0}
    got = R.motion_alarms(np.array([70, 140]), ref, h)  # in the dwell: the reversal, no stroke
    assert got == {"strokes": 2, "strokes_alarmed": 0, "reversals": 1, "reversals_alarmed": 1}
    got = R.motion_alarms(np.array([100]), ref, h)  # inside stroke 2 (and its reversal's margin)
    assert got == {"strokes": 2, "strokes_alarmed": 1, "reversals": 1, "reversals_alarmed": 1}
    assert R.motion_alarms(np.array([], dtype=int), ref, h)["strokes_alarmed"] == 0


def test_mismatches_scale_the_presets_values():
    assert R.plant_overrides("x", "viscous +30 %") == {"damping": pytest.approx(667.0 * 1.3)}
    z = R.plant_overrides("z", "mass -10 %")
    assert z["mass_stage"] == pytest.approx(175.0 * 0.9) and set(z) == {"mass_stage", "screw_inertia"}
    with pytest.raises(KeyError, match="known: nominal, viscous"):
        R.plant_overrides("x", "viscous +31 %")


@pytest.fixture(scope="module")
def calibration():
    from dobguard.detection.budget import calibrate_budget

    return calibrate_budget("x", 1e-3, fit_hours=0.1, check_hours=0.05, whiten_minutes=1.0, seed=1)


@pytest.fixture(scope="module")
def calibration_adapt():
    from dobguard.detection.budget import calibrate_budget

    return calibrate_budget("x", 1e-3, fit_hours=0.1, check_hours=0.05, whiten_minutes=1.0, seed=1,
                            estimator=R.ADAPT)


def test_the_adaptive_detector_keeps_the_nominal_latency_where_the_fixed_one_fails(calibration, calibration_adapt,
                                                                                   native_plant, native_estimator):
    from dobguard.bench.master import Bench

    with Bench(native_plant[2], native_estimator[2]) as bench:
        nominal = R.motion_row("x", calibration, "nominal", warmup_motion=20.0, counted_motion=10.0, bench=bench,
                               cal_adapt=calibration_adapt)
        viscous = R.motion_row("x", calibration, "viscous +30 %", warmup_motion=20.0, counted_motion=10.0,
                               bench=bench, cal_adapt=calibration_adapt)
    assert calibration_adapt.model == R.ADAPT and abs(calibration_adapt.glr_mean) < 5.0 < abs(calibration.glr_mean)
    fixed, adaptive = viscous["detector 1, fixed"], viscous["detector 1, adapt"]
    assert nominal["detector 1, fixed"]["drill_detected"] == 20
    assert fixed["drill_detected"] < 10                      # alarms before the contact
    assert adaptive["drill_detected"] == 20 and adaptive["strokes_alarmed"] == 0
    assert abs(adaptive["drill_latency_median_ms"] - nominal["detector 1, fixed"]["drill_latency_median_ms"]) <= 0.25
    # what the strokes identify: the friction force at the feed rate (viscous and Coulomb are one number
    # at one speed: their split is the prior's) and the mass (5 m/s2 accelerations)
    offset, damping, coulomb, mass = adaptive["learnt"][:4]
    v = 50.0 / 60.0
    true = 1.3 * 667.0 * v + 89.3                           # the x plant's: Da +30 %, Ca 89.3 N
    learnt = offset + damping * 667.0 * v + coulomb * 104.0  # the estimator's nominal 667 N s/m, 104 N
    assert learnt == pytest.approx(true, rel=0.04) and 1.15 < damping < 1.45
    assert mass == pytest.approx(1.0, abs=0.01)               # the plant's Ma is the nominal 227 kg
    assert "| viscous +30 % | detector 1, adapt | 0/" in R.table({"x": {"idle": {}, "motion": {"viscous +30 %": viscous}}})


def test_an_idle_task_counts_what_idle_counts_counts(calibration):
    from dataclasses import asdict

    from dobguard.detection.budget import idle_counts

    row = R.idle_task("x", asdict(calibration), "noise +20 %", True, 0.02, 2001, warmup=30.0)
    est = R.detector_settings(calibration, True)["detector 1"]
    pr = calibration.paper_rule
    c = idle_counts("x", est, 0.02 + 30.0 / 3600.0, [calibration.glr_threshold], 2001,
                    plant=R.plant_overrides("x", "noise +20 %"), settle=30.0,
                    rules={"p": (pr["threshold"], pr["threshold_lower"], int(pr["consecutive"]))}, acknowledge=True)
    assert row["hours"] == pytest.approx(0.02, rel=1e-6)
    assert (row["detector_1"], row["paper_budget"]) == (c.detections, c.rule_counts["p"])
    assert R.rate(0, 300.0)["per_hour_95"][1] == pytest.approx(3.6889 / 300.0, rel=1e-3)
    assert math.isnan(R.rate(0, 0.0)["per_hour"])


def test_the_adaptive_paper_rule_runs_as_its_own_estimator(calibration, calibration_adapt):
    """The adaptive calibration's paper rule tracks F_col's sigma: its start value is the RMS of the
    calibration's estimates on the samples that learn (a little below their std: the guard leaves out the
    samples after a loud one); an idle task runs it as its own estimator on the same seed, and the table
    says so.  The fixed calibration's rule stays fixed, counted on detector 1's estimates."""
    from dataclasses import asdict

    from dobguard.detection.budget import idle_counts

    pr = calibration_adapt.paper_rule
    paper = R.detector_settings(calibration_adapt, True)["paper rule"]
    assert paper["detector"] == 0 and paper["force_collision_sigma"] == pr["learning_std"]
    assert 0.97 * pr["std"] < pr["learning_std"] < pr["std"]
    assert "force_collision_sigma" not in R.detector_settings(calibration, True)["paper rule"]
    assert "paper_rule" not in R.idle_task("x", asdict(calibration), "nominal", True, 0.005, 2001, warmup=1.0)
    row = R.idle_task("x", asdict(calibration_adapt), "noise +20 %", True, 0.01, 2001, warmup=30.0)
    c = idle_counts("x", paper, 0.01 + 30.0 / 3600.0, [], 2001, plant=R.plant_overrides("x", "noise +20 %"),
                    settle=30.0, acknowledge=True)
    assert row["paper_rule"] == c.detections and c.samples == pytest.approx(0.01 * 3600 / 1.25e-4, abs=1)
    line = R.table({"x": {"idle": {"noise +20 %, adapt": {
        "tasks": 1, "detector 1": R.rate(0, 300.0), "paper rule": {**R.rate(1, 100.0), "tracked": True}}}}})
    assert "| noise +20 % | adapt | 0 (0, 0-0.0123) | 300 | 1 (0.01, 100 h, tracked) |" in line


def test_every_mismatch_is_a_plant_both_axes_accept():
    from ballscrew_axis import BallScrewAxis

    for axis in ("x", "z"):
        for mismatch in R.MISMATCHES:
            moves = R.MOTION_SCENARIOS[R.MOVES[axis]].plant
            BallScrewAxis(preset=axis, **{**moves, **R.plant_overrides(axis, mismatch)})
