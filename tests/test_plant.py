"""The plant core against analytic results, its own invariants, and the paper's idle statistics."""

import math

import numpy as np
import pytest
from scipy import stats

from ballscrew_axis import IMPACTS, BallScrewAxis, ParameterError, ProfileError, load_profile, tool_properties
from ballscrew_axis.core import MAX_FEED, _friction_step, s_curve
from collision_estimator import CollisionEstimator

H = 1.25e-4
QUIET = dict(noise_force_std=0.0, ripple_amplitude=0.0)


def kf(p):
    return 2 * math.pi * p["torque_constant"] / p["lead"]


def cruise_mask(r, feed, sign=1.0, margin=0.03):
    """Samples well inside the cruise phase of the reference."""
    v_ref = np.gradient(r["position_reference"], H)
    cruise = sign * v_ref > 0.9999 * feed
    idx = np.flatnonzero(cruise)
    keep = np.zeros_like(cruise)
    keep[idx[0] + int(margin / H): idx[-1] - int(0.005 / H)] = True
    return keep & cruise


@pytest.mark.parametrize("axis", ["x", "z"])
def test_steady_current_at_constant_feed(axis):
    """I = (Da v + Ca sgn v + Mz g) l / (2 pi Kt) at constant feed; within the noise with noise on."""
    quiet = BallScrewAxis(preset=axis, **QUIET)
    p = quiet.p
    sign = math.copysign(1.0, p["end_position"] - p["start_position"])
    v = sign * p["feed_rate"]
    expected = (p["damping"] * v + p["coulomb"] * sign + p["mass_stage"] * p["gravity"]) / kf(p)
    r = quiet.simulate(int(0.55 / H))
    cruise = cruise_mask(r, p["feed_rate"], sign)
    assert cruise.sum() > 1000
    i = r["current_ref"][cruise]
    assert i.mean() == pytest.approx(expected, rel=2e-3)
    # Sample by sample it flickers by the encoder's velocity quantization: one
    # count per sample through the velocity gain.
    flicker = quiet.kp_v * (p["lead"] / 2 ** p["encoder_bits"]) / H / kf(p)
    assert np.max(np.abs(i - expected)) < 1.5 * flicker
    np.testing.assert_allclose(r["velocity_true"][cruise], v, rtol=1e-4)
    noisy_axis = BallScrewAxis(preset=axis)
    i_noisy = noisy_axis.simulate(int(0.55 / H))["current_ref"][cruise]
    # Within the noise: 4 standard errors of the mean of an AR(1) force, N_eff = N (1-a)/(1+a).
    a = noisy_axis.noise_a
    n_eff = cruise.sum() * (1 - a) / (1 + a)
    assert abs(i_noisy.mean() - expected) < 4 * noisy_axis.p["noise_force_std"] / math.sqrt(n_eff) / kf(p)


def test_free_acceleration_from_known_current_matches_total_mass():
    """Open loop (current held at I0, no friction): z = a (t^2/2 - t/w + (1 - e^-wt)/w^2), a = kf I0 / Ma."""
    ax = BallScrewAxis(damping=0.0, coulomb=0.0, stiction=0.0, **QUIET)
    i0 = 5.0
    ax._control = lambda t: i0  # known current: drive loop bypassed
    ax.i_ref, ax.i_act = i0, 0.0
    n = 2000
    r = ax.simulate(n)
    t = r["time"]
    w = ax.p["current_bandwidth"]
    a = kf(ax.p) * i0 / ax.mass_total
    assert ax.mass_total == pytest.approx(227.0, rel=1e-9)
    z = a * (t ** 2 / 2 - t / w + (1 - np.exp(-w * t)) / w ** 2)
    # Semi-implicit Euler: first order in dt = h/4.
    np.testing.assert_allclose(r["position_true"], z, rtol=0, atol=2e-3 * z[-1])
    np.testing.assert_allclose(r["current_actual"][1:], i0 * (1 - np.exp(-w * t[1:])), rtol=1e-12)
    acc = np.gradient(np.gradient(r["position_true"], H), H)[n // 2: -5]
    np.testing.assert_allclose(acc, a, rtol=2e-3)


def test_karnopp_sticks_below_stiction_and_slides_above():
    """Zero current, a constant external force: below stiction the axis stays exactly put."""
    for force, moves in ((0.9 * 125.0, False), (1.5 * 125.0, True)):
        ax = BallScrewAxis(impact_type=4, impact_onset=0.0, impact_peak=force, **QUIET)
        ax._control = lambda t: 0.0
        ax.i_ref = ax.i_act = 0.0
        r = ax.simulate(4000)
        if moves:
            # a = (F - Ca - Da v)/Ma towards -position; after 0.5 s clearly moving.
            assert r["velocity_true"][-1] < -0.05
        else:
            assert np.all(r["velocity_true"] == 0.0) and np.all(r["position_true"] == 0.0)


@pytest.mark.parametrize("noise", [True, False])
def test_no_chatter_or_drift_at_rest_between_reciprocating_moves(noise):
    """Karnopp stick in the dwells: velocity exactly 0 nearly always, no sign chatter.

    The servo's integrator does wind up against stiction (125 N = 0.4 A) and the
    axis then slips by a fraction of a micrometre (stick-slip hunting, a real
    servo effect), but the velocity never flips sign at rest.
    """
    ax = BallScrewAxis(reciprocate=True, dwell_time=0.4, end_position=0.1, **({} if noise else QUIET))
    r = ax.simulate(int(1.6 / H))
    at_rest = np.abs(np.gradient(r["position_reference"], H)) < 1e-12
    run = np.zeros(at_rest.size, int)
    for k in range(1, at_rest.size):
        run[k] = run[k - 1] + 1 if at_rest[k] else 0
    rest = run > int(0.15 / H)  # settled: 0.15 s into a dwell
    assert rest.sum() > 2000
    v = r["velocity_true"]
    assert np.mean(v[rest] != 0.0) < 0.05
    moving = v[v != 0.0]
    flips = np.sum(np.diff(np.sign(moving)) != 0)
    assert flips <= 4  # the two reversals of the reciprocating moves, and no chatter
    starts = np.flatnonzero(np.diff(rest.astype(int)) == 1) + 1
    for k in starts:
        seg = r["position_true"][k:k + int(0.2 / H)]
        assert np.ptp(seg) < 1e-6


def test_obstacle_contact_force_is_spring_times_penetration():
    ax = BallScrewAxis(impact="obstacle_x", obstacle_damping=0.0, **QUIET)
    r = ax.simulate(int(0.5 / H))
    pen = r["position_true"] - 0.3
    touching = pen > 0
    assert touching.sum() > 10 and r["contact"][touching].all() and not r["contact"][~touching].any()
    np.testing.assert_allclose(r["force_collision_true"][touching], 5e7 * pen[touching], rtol=1e-12)
    assert np.all(r["force_collision_true"][~touching] == 0.0)


@pytest.mark.parametrize("impact", ["drill_7mm_x", "drill_5mm_x", "drill_3mm_x"])
def test_drill_is_a_spring_that_breaks_at_its_break_force(impact):
    ax = BallScrewAxis(impact=impact, **QUIET)
    k, f_break = ax.tool_stiffness, ax.tool_break_force
    r = ax.simulate(int(0.5 / H))
    pen = r["position_true"] - 0.3
    intact = (pen > 0) & ~r["tool_broken"]
    np.testing.assert_allclose(r["force_collision_true"][intact], k * pen[intact], rtol=1e-12)
    assert r["tool_broken"][-1]
    # Sampled at 8 kHz the force rises k*v*h per sample: the last intact sample is within that of F_break.
    assert f_break - k * 0.84 * H <= r["force_collision_true"].max() < f_break
    after = r["tool_broken"]
    assert np.all(r["force_collision_true"][after] == 0.0)


def test_drill_physics_orders_of_magnitude():
    """Issue's rough checks: cantilever 1e5-3e5 N/m (7 and 5 mm), 100 N (3 mm) to 1 kN (7 mm) break;
    axial loading far stiffer and failing by buckling at a much higher force."""
    k7, f7 = tool_properties(0.007, 0.045, 210e9, 3.0e9, 0)
    k5, _ = tool_properties(0.005, 0.040, 210e9, 3.0e9, 0)
    _, f3 = tool_properties(0.003, 0.045, 210e9, 3.0e9, 0)
    assert 1e5 <= k5 < k7 <= 5e5 and 800 < f7 < 1500 and 60 < f3 < 150
    k_ax, f_buckle = tool_properties(0.003, 0.08, 210e9, 3.0e9, 1)
    k_bend, f_bend = tool_properties(0.003, 0.08, 210e9, 3.0e9, 0)
    assert k_ax > 100 * k_bend and f_buckle > 10 * f_bend


def test_long_drill_z_buckles_breaks_and_hits_again():
    ax = BallScrewAxis(preset="z", impact="long_drill_3mm_z", **QUIET)
    r = ax.simulate(int(0.45 / H))
    f = -r["force_collision_true"]  # moving down: the force pushes up (negative)
    hits = np.flatnonzero(np.diff((f > 0).astype(int)) == 1)
    assert hits.size == 2                       # the first hit and the broken tool's second hit
    assert f.max() == pytest.approx(ax.tool_break_force, rel=1e-9)  # the buckling plateau
    plateau = np.sum(np.isclose(f, ax.tool_break_force))
    # 2 mm at 0.833 m/s = 2.4 ms = 19 samples on the plateau, per hit.
    assert 2 * 15 <= plateau <= 2 * 22


@pytest.mark.parametrize("two_mass", [False, True])
def test_substeps_converge_and_four_suffice(two_mass):
    """Against S = 64 substeps on the 7 mm drill collision: the sampled contact force converges
    first order; at the default S = 4 the estimator's output differs by < 5 % of the idle sigma
    (RMS; a floor of ~2 N comes from encoder-count flips at any S) and detects on the same sample."""
    def run(substeps):
        ax = BallScrewAxis(impact="drill_7mm_x", two_mass=two_mass, substeps=substeps, **QUIET)
        r = ax.simulate(int(0.48 / H))
        return r, CollisionEstimator().run(r["current_ref"], r["position"])
    ref, eref = run(64)
    force_err, est_rms = {}, {}
    for s in (2, 4, 8):
        r, e = run(s)
        force_err[s] = np.max(np.abs(r["force_collision_true"] - ref["force_collision_true"]))
        est_rms[s] = np.sqrt(np.mean((e.force_collision - eref.force_collision) ** 2))
        if s == 4:
            assert abs(int(e.detections[0]) - int(eref.detections[0])) <= 1
            assert np.max(np.abs(r["position_true"] - ref["position_true"])) < 1e-6
    assert force_err[2] / force_err[8] > 3.0       # first order: 4x for 4x the substeps
    assert force_err[4] < 1e-4 * 1341.0
    assert est_rms[4] < 0.05 * 81.3


def test_two_mass_resonance_matches_formula():
    """Free oscillation of the coupling (drive off, no friction): w = sqrt(kc (1/Ms + 1/Mz))."""
    ax = BallScrewAxis(two_mass=True, coupling_damping=0.0, damping=0.0, coulomb=0.0, stiction=0.0,
                       substeps=16, **QUIET)
    ax._control = lambda t: 0.0
    ax.i_ref = ax.i_act = 0.0
    ax.z += 1e-6  # stretch the coupling by 1 um
    n = 800
    zs, z = [], []
    for _ in range(n):
        ax.step()
        zs.append(ax.zs)
        z.append(ax.z)
    rel = np.array(zs) - np.array(z)
    crossings = np.flatnonzero(np.diff(np.sign(rel)) != 0)
    period = 2 * np.mean(np.diff(crossings)) * H
    w = math.sqrt(ax.p["coupling_stiffness"] * (1 / ax.mass_screw + 1 / ax.mass_stage))
    assert 2 * math.pi / period == pytest.approx(w, rel=0.01)
    # Momentum is conserved: the centre of mass does not move.
    com = (ax.mass_screw * np.array(zs) + ax.mass_stage * np.array(z)) / ax.mass_total
    assert np.ptp(com) < 1e-12


def test_trajectory_reaches_feed_within_limits():
    ax = BallScrewAxis(**QUIET)
    p = ax.p
    r = ax.simulate(int(0.8 / H))
    ref = r["position_reference"]
    v = np.diff(ref) / H
    a = np.diff(v) / H
    j = np.diff(a) / H
    assert v.max() == pytest.approx(p["feed_rate"], rel=1e-6)
    assert np.abs(a).max() <= p["acceleration"] * (1 + 1e-6)
    assert np.abs(j).max() <= p["jerk"] * 1.01
    assert ref[-1] == pytest.approx(p["end_position"], abs=1e-12)
    assert r["position_true"][-1] == pytest.approx(p["end_position"], abs=2e-6)
    # Feed-forward keeps the following error small (position loop alone: v/Kv = 14 mm).
    assert np.max(np.abs(ref - r["position_true"])) < 5e-5


def test_short_move_lowers_peak_velocity():
    ax = BallScrewAxis(end_position=0.01, **QUIET)
    r = ax.simulate(int(0.3 / H))
    v = np.diff(r["position_reference"]) / H
    assert 0.05 < v.max() < ax.p["feed_rate"] and r["position_reference"][-1] == pytest.approx(0.01, abs=1e-12)


@pytest.mark.parametrize("decel,category", [(10.0, 1), (0.0, 1), (10.0, 2)])
def test_stop_brings_the_axis_to_rest_within_braking_distance(decel, category):
    """Torque braking with Ma*a (or at the current limit): the travel lies between v^2/(2 (a + friction/Ma))
    and v^2/(2 a); then the axis rests and stays (torque off, or holding)."""
    ax = BallScrewAxis(stop_deceleration=decel, stop_category=category, **QUIET)
    n_stop = int(0.3 / H)
    stop = np.zeros(int(0.5 / H), bool)
    stop[n_stop:] = True
    r = ax.simulate(stop.size, stop)
    a = ax.stop_deceleration
    if decel == 0.0:  # what 30 A gives against 227 kg: 41.5 m/s2
        assert a == pytest.approx(30 * kf(ax.p) / 227.0)
    else:
        assert a == pytest.approx(decel)
    v0 = r["velocity_true"][n_stop]
    friction = (ax.p["coulomb"] + ax.p["damping"] * v0) / ax.mass_total
    travel = r["position_true"][-1] - r["position_true"][n_stop]
    # The drive brakes from its next sample (h later) and the current lags: margin v0*2h.
    assert v0 ** 2 / (2 * (a + friction)) <= travel <= v0 ** 2 / (2 * a) + v0 * 2 * H
    assert r["stopped"][-1] and r["velocity_true"][-1] == 0.0
    assert np.ptp(r["position_true"][-400:]) < 1e-6  # at rest
    if decel == 0.0:
        assert np.abs(r["current_ref"]).max() == pytest.approx(30.0)  # braking at the limit


def obstacle_run(stiffness, stop_delay):
    n = int(0.6 / H)
    k_contact = int(np.argmax(BallScrewAxis(impact="obstacle_x", obstacle_stiffness=stiffness, **QUIET)
                              .simulate(n)["contact"]))
    stop = np.zeros(n, bool)
    if stop_delay is not None:
        stop[k_contact + int(round(stop_delay / H)):] = True  # like a detection after stop_delay
    ax = BallScrewAxis(impact="obstacle_x", obstacle_stiffness=stiffness, **QUIET)
    return ax, ax.simulate(n, stop), k_contact


def test_stop_against_a_stiff_obstacle_ends_the_push_but_not_the_impact():
    """5e7 N/m at 0.833 m/s: the peak v*sqrt(k*Ma) comes a quarter period (pi/2)/sqrt(k/Ma) = 3.3 ms
    after contact, so a stop 3 ms after contact hardly lowers it; it ends the push at the current limit
    (stop category 1: torque off).  (A stop at the real detection, 0.5 ms, does lower it: see the bench tests.)"""
    ax, free, kc = obstacle_run(5e7, None)
    _, stopped, _ = obstacle_run(5e7, 0.003)
    w = math.sqrt(5e7 / ax.mass_total)
    # Energy bound: between the bare impact v*sqrt(k*Ma) and that with the drive pushing at its limit.
    push = 30.0 * kf(ax.p)
    bare = 0.833 * math.sqrt(5e7 * ax.mass_total)
    assert bare < free["force_collision_true"].max() < push + math.sqrt(push ** 2 + bare ** 2)
    assert (np.argmax(free["force_collision_true"]) - kc) * H == pytest.approx(math.pi / 2 / w, abs=3e-4)
    assert stopped["force_collision_true"].max() == pytest.approx(free["force_collision_true"].max(), rel=0.01)
    assert free["force_collision_true"][-800:].mean() == pytest.approx(push, rel=0.2)
    assert stopped["force_collision_true"][-800:].mean() < 0.01 * push
    assert stopped["stopped"][-1]


def test_stop_against_a_compliant_obstacle_reduces_peak_and_travel():
    """2e6 N/m: the force builds over ~20 ms, so braking 3 ms after contact lowers peak and travel."""
    _, free, _ = obstacle_run(2e6, None)
    _, stopped, _ = obstacle_run(2e6, 0.003)
    assert stopped["force_collision_true"].max() < 0.9 * free["force_collision_true"].max()
    assert stopped["position_true"].max() < free["position_true"].max() - 1e-3


def test_seeded_noise_is_reproducible():
    a = BallScrewAxis(seed=7).simulate(2000)
    b = BallScrewAxis(seed=7).simulate(2000)
    c = BallScrewAxis(seed=8).simulate(2000)
    np.testing.assert_array_equal(a["current_ref"], b["current_ref"])
    assert not np.array_equal(a["current_ref"], c["current_ref"])


def idle_force_collision(axis, seeds):
    """Estimated F_col (the paper's estimator) in the cruise at 50 m/min, several seeds."""
    out = []
    for seed in seeds:
        ax = BallScrewAxis(preset=axis, seed=seed)
        r = ax.simulate(int(0.6 / H))
        e = CollisionEstimator(preset=axis).run(r["current_ref"], r["position"])
        sign = math.copysign(1.0, ax.p["end_position"] - ax.p["start_position"])
        out.append(e.force_collision[cruise_mask(r, ax.p["feed_rate"], sign, margin=0.02)])
    return np.concatenate(out)


@pytest.mark.parametrize("axis,sigma,mean", [("x", 81.3, -14.7), ("z", 128.6, 10.8)])
def test_idle_estimate_matches_the_papers_statistics(axis, sigma, mean):
    f = idle_force_collision(axis, range(1, 7))
    assert f.size > 10000
    assert abs(f.std() - sigma) < 0.10 * sigma
    assert abs(f.mean() - mean) < 0.25 * sigma  # "of the order the paper reports"
    assert abs(stats.skew(f)) < 0.15 and abs(stats.kurtosis(f)) < 0.3
    # Chi-square goodness of fit to the normal on samples spaced 5 filter time
    # constants apart (roughly independent), 20 equiprobable bins, 2 fitted parameters.
    sub = f[::27]
    edges = stats.norm.ppf(np.linspace(0, 1, 21)[1:-1], sub.mean(), sub.std())
    observed = np.bincount(np.searchsorted(edges, sub), minlength=20)
    chi2 = np.sum((observed - sub.size / 20) ** 2 / (sub.size / 20))
    assert chi2 < stats.chi2.ppf(0.95, 20 - 3)


def test_cutting_load_has_tooth_passing_frequency_and_mean():
    ax = BallScrewAxis(cutting_mean=200.0, cutting_amplitude=100.0, spindle_speed=6000.0, teeth=2,
                       cutting_start=0.2, cutting_end=0.4, **QUIET)
    r = ax.simulate(int(0.5 / H))
    f = r["force_cutting_true"]
    on = (r["time"] >= 0.2) & (r["time"] < 0.4)
    assert np.all(f[~on] == 0.0)
    assert f[on].mean() == pytest.approx(200.0, abs=2.0)
    spectrum = np.abs(np.fft.rfft(f[on] - f[on].mean()))
    freqs = np.fft.rfftfreq(on.sum(), H)
    assert freqs[np.argmax(spectrum)] == pytest.approx(200.0, abs=5.0)  # 6000/60 * 2 teeth
    # The waveform itself, sample by sample: tooth frequency 200 Hz and its 2nd, 3rd harmonics.
    w = 2 * np.pi * 200.0 * (r["time"][on] - 0.2)
    np.testing.assert_allclose(f[on], 200.0 + 100.0 * (np.sin(w) + np.sin(2 * w) / 2 + np.sin(3 * w) / 3),
                               rtol=0, atol=1e-9)


def test_tabulated_profile_is_followed():
    times, forces = load_profile("double_hit.csv")
    ax = BallScrewAxis(impact_type=5, impact_table="double_hit.csv", impact_onset=0.1, **QUIET)
    r = ax.simulate(int(0.12 / H))
    np.testing.assert_allclose(r["force_collision_true"], np.interp(r["time"] - 0.1, times, forces, 0, 0),
                               rtol=1e-12, atol=1e-9)


@pytest.mark.parametrize("content,match", [
    ("time,force\n0,0\n0.001,abc\n", r":3: non-numeric cell"),
    ("time,force\n0,0\n0.001,5\n0.0005,2\n", r":4: time 0.0005 does not increase \(previous 0.001\)"),
    ("time,force\n0,0\n0.001,5\n0.001,6\n", r":4: time 0.001 does not increase \(previous 0.001\)"),
    ("time,force\n0,0\n\n0.001,5\n0.0005,6\n", r":5: time 0.0005 does not increase"),   # past a blank line
    ("time,force\n0,0\n0.001,5\n0.002,5\n0.003,5\n0.0025,2\n", r":6: time 0.0025 does not increase \(previous 0.003\)"),
    ("time\n0\n", r":1: header must have 2 columns"),
    ("time,force\n0,0\n0.001,5,7\n", r":3: expected 2 columns, got 3"),
    ("time,force\n0,0\n0.001,nan\n", r":3: non-finite value"),
    ("time,force\n0,0\n", r"needs at least 2 data rows"),
])
def test_malformed_profile_names_file_and_line(tmp_path, content, match):
    path = tmp_path / "bad.csv"
    path.write_text(content)
    with pytest.raises(ProfileError, match=match):
        BallScrewAxis(impact_type=5, impact_table=str(path))


def test_a_profile_path_with_folders_is_taken_as_given():
    with pytest.raises(ProfileError, match=r"file not found: 'sub/none.csv' \(looked in: sub/none.csv\)$"):
        BallScrewAxis(impact_type=5, impact_table="sub/none.csv")


def test_missing_profile_is_a_clear_error():
    with pytest.raises(ProfileError, match=r"impact_table: file not found: 'no_such.csv'"):
        BallScrewAxis(impact_type=5, impact_table="no_such.csv")


@pytest.mark.parametrize("params,match", [
    ({"mass_stage": 0.0}, "'mass_stage' must be >= 0.001, got 0.0"),
    ({"lead": -1.0}, "'lead' must be >= 0.0001, got -1.0"),
    ({"spindle_speed": 0.0}, "'spindle_speed' = 0.0 must be > 0"),
    ({"jerk": 1e300}, "'jerk' must be <= 10000000.0, got 1e\\+300"),
    ({"return_feed_rate": 1e-300}, "'return_feed_rate' = 1e-300 must be 0 .the feed rate. or >= 1e-06"),
    ({"feed_rate": 1.0}, "'feed_rate' = 1.0 exceeds the machine's 50 m/min"),
    ({"stiction": 50.0}, "'stiction' = 50.0 must be >= coulomb"),
    ({"damping": float("inf")}, "'damping' must be finite"),
    ({"impact_type": 9}, "'impact_type' = 9 must be one of"),
    ({"encoder_bits": 4}, "'encoder_bits' must be >= 8, got 4"),
    ({"end_position": 1e-300}, "too short for the jerk limit"),
    ({"two_mass": True, "substeps": 1, "coupling_stiffness": 1e10}, "'substeps' = 1 too few for the coupling"),
    ({"gravity": 9.81, "mass_stage": 2000.0, "screw_inertia": 1e-3}, "'current_limit' = 30.0 cannot hold"),
    ({"impact_type": 5}, "'impact_table' = '' must name a CSV file"),
    ({"wheels": 4}, "unknown plant parameter"),
    ({"mass_stage": None}, "'mass_stage' must be a number, got None"),
    ({"encoder_bits": True}, "'encoder_bits' must be an integer, got True"),
    ({"ripple_amplitude": 89.3}, "'ripple_amplitude' = 89.3 must be below coulomb"),   # = coulomb
    ({"impact_type": 3, "impact_rise": 0.0}, "'impact_rise' = 0.0 must be > 0 and at most half of impact_duration"),
    ({"gravity": 9.81, "mass_stage": 1121.0, "screw_inertia": 1e-3},
     r"'current_limit' = 30.0 cannot hold the stage against gravity \(35 A needed\)"),
    ({"impact_type": 7, "obstacle_stiffness": 1e12}, "'substeps' = 4 too few for the obstacle contact"),
    ({"noise_bandwidth": 4000.0}, "'noise_bandwidth' = 4000.0 must be below the Nyquist frequency"),  # = 0.5/h
    ({"impact_type": 1, "impact_duration": 0.0}, "'impact_duration' = 0.0 must be > 0"),
    ({"impact_type": 3, "impact_duration": 0.0}, "'impact_duration' = 0.0 must be > 0"),
    ({"return_feed_rate": 5e-7}, "'return_feed_rate' = 5e-07 must be 0 .the feed rate. or >= 1e-06"),
])
def test_impossible_parameters_rejected_by_name(params, match):
    with pytest.raises(ParameterError, match=match):
        BallScrewAxis(**params)


def test_state_round_trip_mid_contact_reproduces_the_rest():
    a = BallScrewAxis(impact="drill_7mm_x")
    a.simulate(int(0.46 / H))  # contact starts at 0.4584 s
    assert a.contact and not a.broken
    b = BallScrewAxis(impact="drill_7mm_x")
    b.set_state(a.get_state())
    ra, rb = a.simulate(200), b.simulate(200)
    for k in ("current_ref", "position", "force_collision_true"):
        np.testing.assert_array_equal(ra[k], rb[k])
    assert ra["tool_broken"][-1]


def test_presets_are_known():
    assert set(IMPACTS) >= {"drill_7mm_x", "drill_5mm_x", "drill_3mm_x", "long_drill_3mm_z", "obstacle_x"}
    with pytest.raises(ParameterError, match="unknown impact preset 'drill_9mm'"):
        BallScrewAxis(impact="drill_9mm")


@pytest.mark.parametrize("kind,area_factor", [(1, 2 / math.pi), (2, 0.5), (3, 1 - 0.001 / 0.003), (4, None)])
def test_parametric_pulses(kind, area_factor):
    """Half-sine, triangle, trapezoid (rise 1 ms), step: peak, support and area as specified."""
    onset, dur, peak = 0.05, 0.003, 800.0
    ax = BallScrewAxis(impact_type=kind, impact_onset=onset, impact_duration=dur, impact_peak=peak,
                       impact_rise=0.001, substeps=1, **QUIET)
    r = ax.simulate(int(0.06 / H))
    t, f = r["time"], r["force_collision_true"]
    assert np.all(f[t < onset] == 0.0)
    assert f.max() == pytest.approx(peak, rel=0.02)
    if area_factor is None:
        assert np.all(f[t >= onset] == peak)
    else:
        assert np.all(f[t > onset + dur + 1e-12] == 0.0)
        assert np.sum(f) * H == pytest.approx(area_factor * peak * dur, rel=0.02)


# ----------------------------------------------- behaviours a mutation run found unchecked
@pytest.mark.parametrize("params", [{"noise_bandwidth": 3999.0}, {"return_feed_rate": 1e-6},
                                    {"return_feed_rate": MAX_FEED * (1 + 1e-9)},   # the inclusive bound
                                    {"obstacle_stiffness": 1e12},   # no obstacle: its stiffness is free
                                    {"impact_type": 7, "obstacle_stiffness": 1e12, "substeps": 64},
                                    {"impact_type": 2, "impact_duration": 1e-4}])
def test_the_bounds_themselves_are_accepted(params):
    assert BallScrewAxis(**params).p == {**BallScrewAxis().p, **params}


def test_the_return_stroke_runs_at_return_feed_rate():
    ax = BallScrewAxis(reciprocate=True, end_position=0.16, dwell_time=0.02, return_feed_rate=0.25, **QUIET)
    r = ax.simulate(int(0.8 / H))
    v = np.diff(r["position_reference"]) / H
    assert v.max() == pytest.approx(ax.p["feed_rate"], rel=1e-6)
    assert v.min() == pytest.approx(-0.25, rel=1e-6)


def test_no_cutting_force_without_cutting_and_no_collision_force_without_impact():
    r = BallScrewAxis(**QUIET).simulate(int(0.3 / H))
    assert np.all(r["force_cutting_true"] == 0.0) and np.all(r["force_collision_true"] == 0.0)
    assert not r["contact"].any() and not r["tool_broken"].any()


def test_long_drill_breaks_when_the_buckled_tool_has_yielded_its_travel():
    ax = BallScrewAxis(preset="z", impact="long_drill_3mm_z", second_hit_gap=0.0, **QUIET)
    r = ax.simulate(int(0.45 / H))
    f = -r["force_collision_true"]
    on_plateau = np.flatnonzero(np.isclose(f, ax.tool_break_force))
    k_break = int(np.argmax(r["tool_broken"]))
    assert r["tool_broken"][-1] and not r["tool_broken"][on_plateau].any()
    assert k_break > on_plateau[-1] and np.all(f[k_break:] == 0.0)
    # The travel on the plateau is the yield travel (to one sample's advance).
    pen = -(r["position_true"] - r["position_true"][on_plateau[0]])
    assert pen[k_break] == pytest.approx(ax.p["tool_yield_travel"], abs=0.84 * H)


@pytest.mark.parametrize("category", [1, 2])
def test_a_stop_at_rest_holds_at_once(category):
    ax = BallScrewAxis(move_start=0.2, stop_category=category, **QUIET)   # at rest until the move would start
    stop = np.zeros(int(0.4 / H), bool)
    stop[int(0.1 / H):] = True
    r = ax.simulate(stop.size, stop)
    k = int(0.1 / H)
    assert not r["stopped"][k] and r["stopped"][k + 1:].all()   # the row after the stop sample
    assert np.all(r["current_ref"] == 0.0)        # holding at rest with nothing to integrate
    assert np.all(r["position_reference"][k + 1:] == r["position"][k])
    assert np.ptp(r["position_true"]) == 0.0


@pytest.mark.parametrize("category", [1, 2])
@pytest.mark.parametrize("encoder_bits", [8, 22])
def test_braking_ends_at_the_first_sample_without_a_forward_count(category, encoder_bits):
    """The brake current holds from the sample after the stop until the encoder shows no forward
    count (with 8 bits that is a sample with no count at all while still creeping forward)."""
    ax = BallScrewAxis(stop_deceleration=10.0, stop_category=category, encoder_bits=encoder_bits, **QUIET)
    n_stop = int(0.3 / H)
    stop = np.zeros(int(0.5 / H), bool)
    stop[n_stop:] = True
    r = ax.simulate(stop.size, stop)
    counts = np.round(np.diff(r["position"][n_stop:]) * ax.counts_per_meter)
    k_rest = n_stop + int(np.argmax(counts <= 0)) + 1      # first row without a forward count
    if encoder_bits == 8:
        assert counts[k_rest - n_stop - 1] == 0 and r["velocity_true"][k_rest] > 0.0
    braking = r["current_ref"][n_stop + 1:k_rest]
    assert braking.size > 100 and np.all(braking == braking[0]) and braking[0] < -1.0
    assert r["stopped"][k_rest] and not r["stopped"][k_rest - 1]
    assert r["current_ref"][k_rest] != braking[0]


@pytest.mark.parametrize("two_mass", [False, True])
def test_torque_ripple_has_the_spatial_period_of_the_screw(two_mass):
    """Ripple of period ripple_period in travel: at feed v the current fluctuates at v / period."""
    ax = BallScrewAxis(noise_force_std=0.0, two_mass=two_mass, end_position=0.4)
    r = ax.simulate(int(0.55 / H))
    keep = cruise_mask(r, ax.p["feed_rate"])
    i = r["current_ref"][keep] - r["current_ref"][keep].mean()
    spectrum = np.abs(np.fft.rfft(i * np.hanning(i.size)))
    f_peak = np.fft.rfftfreq(i.size, H)[np.argmax(spectrum)]
    assert f_peak == pytest.approx(ax.p["feed_rate"] / ax.p["ripple_period"], rel=0.06)
    assert np.ptp(i) > 0.02                       # 15 N of ripple through kf = 314 N/A


def test_the_random_force_fades_linearly_below_noise_velocity():
    """Same seed, same draws: in cruise at half noise_velocity the noise's effect on the current
    is half of what it is at any feed above noise_velocity (the closed loop is linear there)."""
    def noise_effect(feed):
        common = dict(feed_rate=feed, end_position=0.05, ripple_amplitude=0.0, seed=5)
        with_noise = BallScrewAxis(**common).simulate(int(0.3 / H))
        without = BallScrewAxis(**common, noise_force_std=0.0).simulate(int(0.3 / H))
        return (with_noise["current_ref"] - without["current_ref"])[int(0.08 / H):]
    v_noise = BallScrewAxis().p["noise_velocity"]
    slow, fast = noise_effect(0.5 * v_noise), noise_effect(2.0 * v_noise)
    assert np.std(slow) / np.std(fast) == pytest.approx(0.5, rel=0.05)


def test_a_stop_while_moving_in_minus_direction_brakes_against_that_motion():
    ax = BallScrewAxis(start_position=0.3, end_position=0.0, stop_deceleration=10.0, **QUIET)
    n_stop = int(0.3 / H)
    stop = np.zeros(int(0.5 / H), bool)
    stop[n_stop:] = True
    r = ax.simulate(stop.size, stop)
    v0 = r["velocity_true"][n_stop]
    assert v0 < -0.5
    assert np.all(r["current_ref"][n_stop + 1:n_stop + 100] > 1.0)   # braking pushes towards +position
    travel = r["position_true"][n_stop] - r["position_true"][-1]
    assert v0 ** 2 / (2 * (10.0 + 2000 / ax.mass_total)) <= travel <= v0 ** 2 / 20.0 + abs(v0) * 2 * H
    assert r["stopped"][-1]


def test_the_tool_breaks_at_its_break_force_itself():
    ax = BallScrewAxis(impact="drill_7mm_x", **QUIET)
    pen = 0.004
    ax.tool_break_force = ax.tool_stiffness * pen           # the force at pen is exactly F_break
    assert ax._tool(pen) == ax.tool_break_force and ax.tool_broken
    assert ax._tool(pen + 1e-4) == 0.0


def test_yield_travel_is_for_axial_loading_only():
    """A bending drill breaks at once whatever tool_yield_travel says."""
    ax = BallScrewAxis(impact="drill_7mm_x", tool_yield_travel=0.05, **QUIET)
    r = ax.simulate(int(0.5 / H))
    k_break = int(np.argmax(r["tool_broken"]))
    assert k_break > 0 and np.all(r["force_collision_true"][k_break + 1:] == 0.0)


def test_the_buckled_tool_carries_its_load_for_the_yield_travel_then_nothing():
    """The tool law itself, pen by pen: spring, buckling plateau for tool_yield_travel, then 0."""
    ax = BallScrewAxis(preset="z", impact="long_drill_3mm_z", second_hit_gap=0.0, **QUIET)
    k, f_b, travel = ax.tool_stiffness, ax.tool_break_force, ax.p["tool_yield_travel"]
    pen_buckle = f_b / k
    pens = np.linspace(0.0, pen_buckle + 1.5 * travel, 4001)
    forces = np.array([ax._tool(float(x)) for x in pens])
    spring = pens < pen_buckle
    np.testing.assert_allclose(forces[spring], k * pens[spring], rtol=1e-12)
    first = int(np.argmax(~spring))
    plateau = pens[first:] - pens[first] < travel
    assert np.all(forces[first:][plateau] == f_b)
    assert np.all(forces[first:][~plateau] == 0.0) and ax.tool_broken
    # Buckled and pulled back by delta, it unloads elastically: F_break - k delta.
    ax = BallScrewAxis(preset="z", impact="long_drill_3mm_z", second_hit_gap=0.0, **QUIET)
    ax._tool(pen_buckle * 1.01)                        # buckles at this penetration
    for delta in (0.1 * pen_buckle, 0.5 * pen_buckle):
        assert ax._tool(pen_buckle * 1.01 - delta) == pytest.approx(f_b - k * delta, rel=1e-9)
    assert ax._tool(pen_buckle * 1.01 - 1.5 * pen_buckle) == 0.0   # pulled clear: no pull


def test_a_table_is_interpolated_up_to_and_including_its_last_time(tmp_path):
    path = tmp_path / "ramp.csv"
    path.write_text("time,force\n0,10\n0.001,200\n0.002,50\n")
    ax = BallScrewAxis(impact_type=5, impact_table=str(path), impact_onset=0.0, **QUIET)
    assert [ax._impact(t, 0.0, 0.0) for t in (0.0, 0.0005, 0.001, 0.0015, 0.002)] == [10.0, 105.0, 200.0, 125.0, 50.0]
    assert ax._impact(0.0020001, 0.0, 0.0) == 0.0 and ax._impact(-1e-9, 0.0, 0.0) == 0.0
    path.write_text("time,force\n0,300\n0.004,100\n")          # two rows are enough
    ax = BallScrewAxis(impact_type=5, impact_table=str(path), impact_onset=0.0, **QUIET)
    assert ax._impact(0.001, 0.0, 0.0) == 250.0


def test_s_curve_lowers_the_acceleration_when_the_feed_comes_first():
    """v_max * j_max < a_max^2: the acceleration peaks at sqrt(v_max j_max) with no constant phase."""
    segments = s_curve(0.2, 0.5, 10.0, 100.0)
    jerk_time, const_time = segments[0][0], segments[1][0]
    assert jerk_time == pytest.approx(math.sqrt(0.5 / 100.0), rel=1e-12) and const_time == 0.0
    a_peak = 100.0 * jerk_time
    assert a_peak == pytest.approx(math.sqrt(0.5 * 100.0), rel=1e-12) and a_peak < 10.0
    full = s_curve(0.2, 0.5, 5.0, 100.0)            # v j = 50 >= a^2 = 25: a_max reached
    assert full[0][0] == pytest.approx(0.05) and full[1][0] == pytest.approx(0.5 / 5.0 - 0.05)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_anti_windup_integrates_only_out_of_saturation(sign):
    """Saturated at +-current_limit the integrator takes ki e_v h only when e_v points back
    out of the limit; pointing further in, it holds."""
    ax = BallScrewAxis(move_start=1.0, **QUIET)        # the reference rests at start_position
    def integ_after(e_v):
        ax.integ = sign * 1e6                           # wound far into the limit at sign
        ax.position = ax.p["start_position"]
        ax.pos_prev = ax.position + e_v * ax.h          # v_meas = -e_v: e_v = Kp*0 + 0 - v_meas
        i = ax._control(0.0)
        assert i == sign * ax.p["current_limit"]
        v_meas = (ax.position - ax.pos_prev) / ax.h
        return ax.integ - sign * 1e6, -v_meas
    for e_v in (0.5, 0.01):
        change, e = integ_after(-sign * e_v)            # back out of saturation: integrates
        assert change == pytest.approx(ax.ki_v * e * ax.h, rel=1e-9) and change * sign < 0
        change, _ = integ_after(sign * e_v)             # further in: holds
        assert change == 0.0


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_breakaway_under_one_newton_slides_with_friction_against_the_force(sign):
    """Below 1 N too: the Coulomb force opposes the applied force that breaks the stick."""
    m, dt = 10.0, 1e-4
    v = _friction_step(0.0, sign * 0.7, m, dt, 0.0, 0.5, 0.5, 1e-5, 0.0)
    assert v == pytest.approx(sign * 0.2 / m * dt, rel=1e-12)
    assert _friction_step(0.0, sign * 0.4, m, dt, 0.0, 0.5, 0.5, 1e-5, 0.0) == 0.0   # sticks


def test_s_curve_of_no_distance_has_no_segments():
    assert s_curve(0.0, 0.5, 5.0, 100.0) == [] and s_curve(-0.1, 0.5, 5.0, 100.0) == []


def test_tool_properties_are_the_beam_formulas():
    """Cantilever: k = 3EI/L^3, F = sigma I/(c L); axial: k = EA/L, Euler buckling fixed-pinned
    pi^2 EI/(0.7 L)^2; core diameter 0.8 d (flutes)."""
    d, L, E, S = 0.007, 0.045, 210e9, 3.0e9
    de = 0.8 * d
    inertia, area = math.pi * de ** 4 / 64, math.pi * de ** 2 / 4
    k, f = tool_properties(d, L, E, S, 0)
    assert k == pytest.approx(3 * E * inertia / L ** 3, rel=1e-12)
    assert f == pytest.approx(S * inertia / (de / 2) / L, rel=1e-12)
    k, f = tool_properties(d, L, E, S, 1)
    assert k == pytest.approx(E * area / L, rel=1e-12)
    assert f == pytest.approx(math.pi ** 2 * E * inertia / (0.7 * L) ** 2, rel=1e-12)


@pytest.mark.parametrize("bits", [8, 12])
def test_the_encoder_counts_lead_over_two_to_the_bits(bits):
    ax = BallScrewAxis(encoder_bits=bits, end_position=0.02, **QUIET)
    r = ax.simulate(int(0.2 / H))
    quantum = ax.p["lead"] / 2 ** bits
    counts = r["position"] / quantum
    np.testing.assert_allclose(counts, np.round(counts), rtol=0, atol=1e-9)
    assert np.diff(np.unique(r["position"])).min() == pytest.approx(quantum, rel=1e-9)
    assert np.all((r["position_true"] - r["position"] >= 0) & (r["position_true"] - r["position"] < quantum))


def test_a_later_start_time_shifts_the_run_and_nothing_else():
    a, b = BallScrewAxis(move_start=0.01, seed=3), BallScrewAxis(move_start=0.01, seed=3)
    b.reset(start_time=2.0)
    ra, rb = a.simulate(2000), b.simulate(2000)
    np.testing.assert_allclose(rb["time"], 2.0 + ra["time"], rtol=0, atol=1e-12)
    for name in BallScrewAxis.OUTPUTS:   # equal to the rounding of t - start_time
        np.testing.assert_allclose(ra[name].astype(float), rb[name].astype(float), rtol=1e-9, atol=1e-12,
                                   err_msg=name)


def test_a_force_starting_mid_sample_acts_from_its_first_substep():
    """A constant force from onset = t_k + h/2 acts in substeps 3 and 4 of 4 of that sample:
    the velocity changes by -F * (h/2) / M by the end of it (the current is held over the sample)."""
    n = int(0.3 / H)
    common = dict(substeps=4, **QUIET)
    free = BallScrewAxis(**common).simulate(n + 1)
    hit = BallScrewAxis(impact_type=4, impact_peak=1000.0, impact_onset=(n + 0.5) * H, **common).simulate(n + 1)
    assert np.array_equal(free["velocity_true"][:n + 1], hit["velocity_true"][:n + 1])
    dv = hit["velocity_true"][n + 1] - free["velocity_true"][n + 1]
    ax = BallScrewAxis(**common)
    assert dv == pytest.approx(-1000.0 * 0.5 * H / ax.mass_total, rel=0.01)


@pytest.mark.parametrize("mean,amplitude", [(150.0, 0.0), (0.0, 40.0), (0.0, -1.0), (0.0, 1.0), (-1.0, 0.0)])
def test_any_cutting_mean_or_amplitude_cuts(mean, amplitude):
    ax = BallScrewAxis(cutting_mean=mean, cutting_amplitude=amplitude, spindle_speed=6000.0, teeth=2, **QUIET)
    r = ax.simulate(int(0.45 / H))
    on = (r["time"] >= 0.2) & (r["time"] < 0.4)
    w = 2 * np.pi * 200.0 * (r["time"][on] - 0.2)
    np.testing.assert_allclose(r["force_cutting_true"][on],
                               mean + amplitude * (np.sin(w) + np.sin(2 * w) / 2 + np.sin(3 * w) / 3), atol=1e-9)
    assert np.all(r["force_cutting_true"][~on] == 0.0)
    assert ax._cutting(0.2) == mean and ax._cutting(0.4) == 0.0     # from the start time on, not at the end


def test_the_coupling_resonance_bound_on_substeps_is_omega_dt_one_half():
    """omega = sqrt(k (1/m_screw + 1/m_stage)), m_screw = J (2 pi / lead)^2; omega dt < 0.5 accepted."""
    p = BallScrewAxis().p
    m_screw = p["screw_inertia"] * (2 * math.pi / p["lead"]) ** 2
    dt = p["sample_time"] / p["substeps"]
    def stiffness(omega_dt):
        return (omega_dt / dt) ** 2 / (1 / m_screw + 1 / p["mass_stage"])
    BallScrewAxis(two_mass=True, coupling_stiffness=stiffness(0.499))
    with pytest.raises(ParameterError, match="'substeps' = 4 too few for the coupling resonance"):
        BallScrewAxis(two_mass=True, coupling_stiffness=stiffness(0.501))


def test_a_broken_bending_drill_can_hit_again_from_zero_force():
    """second_hit_gap after the break: the stub touches again, its force rising from 0 like the
    intact drill's did; the bending law is the same as the axial one here."""
    ax = BallScrewAxis(impact="drill_7mm_x", second_hit_gap=0.002, **QUIET)
    k, f_b, gap = ax.tool_stiffness, ax.tool_break_force, 0.002
    pens = np.linspace(0.0, 2.5 * f_b / k + gap, 6001)
    forces = np.array([ax._tool(float(x)) for x in pens])
    first_break = int(np.argmax(forces == f_b))
    pen_break = pens[first_break]
    second = pens >= pen_break + gap
    after = second & (k * (pens - pen_break - gap) < f_b)
    np.testing.assert_allclose(forces[after], k * (pens[after] - pen_break - gap), rtol=1e-9, atol=1e-6)
    assert np.all(forces[first_break + 1:][~second[first_break + 1:]] == 0.0)
    assert ax.hits == 2


def test_a_force_exactly_at_stiction_does_not_carry_the_axis_through_zero():
    """Sliding at -2e-5 m/s (outside the stick band), F = +stiction: friction and F would reverse it
    within the step; Karnopp stops it at zero instead."""
    assert _friction_step(-2e-5, 120.0, 10.0, 1e-3, 0.0, 100.0, 120.0, 1e-5, 0.0) == 0.0
    assert _friction_step(-2e-5, 120.001, 10.0, 1e-3, 0.0, 100.0, 120.0, 1e-5, 0.0) > 0.0
    assert _friction_step(2e-5, -120.0, 10.0, 1e-3, 0.0, 100.0, 120.0, 1e-5, 0.0) == 0.0   # the mirror case
    for f in (120.0, -120.0):   # at rest, exactly at stiction either way: it sticks
        assert _friction_step(0.0, f, 10.0, 1e-3, 0.0, 100.0, 120.0, 1e-5, 0.0) == 0.0


def test_a_damped_obstacle_pushes_only_in_contact():
    """The damper acts only while touching: no force at negative penetration however fast."""
    ax = BallScrewAxis(impact="obstacle_x", obstacle_damping=2e4, **QUIET)
    r = ax.simulate(int(0.5 / H))
    before = r["position_true"] < ax.p["contact_position"]
    assert before.sum() > 100 and np.all(r["force_collision_true"][before] == 0.0)
    assert ax._impact(0.0, ax.p["contact_position"] - 0.5, 1.0) == 0.0   # 0.5 m short, at 1 m/s


def test_a_vertical_stop_brakes_within_the_current_limit_leaving_room_for_gravity():
    """Braking at the limit on z: the brake current is the limit less the holding current, so the
    commanded current (brake + gravity compensation) never exceeds current_limit."""
    ax = BallScrewAxis(preset="z", stop_deceleration=0.0, **QUIET)
    n_stop = int(0.3 / H)
    stop = np.zeros(int(0.5 / H), bool)
    stop[n_stop:] = True
    r = ax.simulate(stop.size, stop)
    hold = ax.force_gravity / ax.kf
    assert hold != 0.0
    assert ax.stop_current == pytest.approx(ax.p["current_limit"] - abs(hold), rel=1e-12)
    assert r["velocity_true"][n_stop] < -0.8                       # moving down at the stop
    braking = r["current_ref"][n_stop + 1:n_stop + 20]               # brake up + hold = the limit
    np.testing.assert_allclose(braking, ax.stop_current + hold, rtol=1e-12)
    np.testing.assert_allclose(braking, ax.p["current_limit"], rtol=1e-12)
    assert np.abs(r["current_ref"]).max() <= ax.p["current_limit"] * (1 + 1e-12)


def test_braked_to_rest_the_drive_holds_with_a_fresh_integrator():
    """The first sample without a forward count ends braking: hold where it is, integrator at 0."""
    ax = BallScrewAxis(stop_category=2, **QUIET)
    ax.stopping, ax.stopped, ax.stop_direction, ax.integ = True, False, 1.0, 123.0
    ax.pos_prev = ax.position                         # no count in the last sample
    ax._control(0.01)
    assert ax.stopped and ax.hold_position == ax.position and ax.integ == 0.0


@pytest.mark.parametrize("name", ["damping", "coulomb", "stick_velocity", "coupling_damping", "ripple_amplitude",
                                  "return_feed_rate", "noise_force_std", "stop_deceleration", "tool_yield_travel",
                                  "second_hit_gap", "obstacle_damping", "dwell_time", "move_start"])
def test_a_slightly_negative_non_negative_parameter_is_refused(name):
    with pytest.raises(ParameterError, match=f"'{name}'"):
        BallScrewAxis(**{name: -0.5})


def test_an_intact_tool_short_of_contact_does_not_pull():
    ax = BallScrewAxis(impact="drill_7mm_x", **QUIET)
    assert ax._tool(-0.5 / ax.tool_stiffness) == 0.0 and ax._tool(-1e-3) == 0.0


def test_each_row_holds_the_reference_of_its_own_time():
    """position_reference in row k is the S-curve at t_k (not a sample early or late)."""
    ax = BallScrewAxis(move_start=0.01, **QUIET)
    r = ax.simulate(int(0.2 / H))
    fresh = BallScrewAxis(move_start=0.01, **QUIET)
    expected = np.array([fresh.reference(t)[0] for t in r["time"]])
    np.testing.assert_array_equal(r["position_reference"], expected)


def test_a_step_without_arguments_does_not_stop():
    ax, ref = BallScrewAxis(**QUIET), BallScrewAxis(**QUIET)
    for _ in range(2500):
        ax.step()
        ref.step(False)
    assert not ax.stopping and ax.get_state() == ref.get_state()


def test_the_viscous_friction_drifts_at_its_rate():
    """damping_rate: at constant feed the drive's current follows Da(t) = damping + rate t; over 0.6 s at
    0.5 m/s and 2000 N/(m/s)/s the viscous force grows 600 N, so the cruise current by 600 N / kf; held at
    0 from below (a negative rate stops at no friction, not at a negative one)."""
    import numpy as np

    from ballscrew_axis import BallScrewAxis

    def cruise_current(**p):
        ax = BallScrewAxis(end_position=5.0, feed_rate=0.5, noise_force_std=0.0, ripple_amplitude=0.0, **p)
        ax.reset()
        cur = []
        for _ in range(int(0.9 / ax.h)):
            cur.append(ax.current_ref)
            ax.step(False)
        return np.array(cur), ax

    base, ax = cruise_current()
    drift, _ = cruise_current(damping_rate=2000.0)
    k1, k2 = int(0.3 / ax.h), int(0.9 / ax.h) - 1
    grown = (drift[k2] - base[k2]) - (drift[k1] - base[k1])
    assert grown * ax.kf == pytest.approx(2000.0 * 0.5 * (k2 - k1) * ax.h, rel=0.01)
    floor, _ = cruise_current(damping_rate=-1e6)   # Da = 0 from 0.7 ms on
    none, _ = cruise_current(damping=0.0)
    assert np.allclose(floor[k1:], none[k1:], atol=1e-9)
