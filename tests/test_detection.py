"""Detection logic (consecutive count, both thresholds, latch, acknowledge, settling)
and the equality of the per-sample and the vectorized path."""

import numpy as np
import pytest

from collision_estimator import DEFAULTS, CollisionEstimator, InputError, ParameterError

H = DEFAULTS["sample_time"]
N = 600
K_PULSE = 200


def pulse_inputs(sign=1.0, k0=K_PULSE, amp=10.0, width=4):
    """Stage at rest, a short current pulse: a smooth unimodal F_col bump."""
    cur = np.zeros(N)
    cur[k0:k0 + width] = sign * amp
    return cur, np.zeros(N)


def bump(sign=1.0, **kw):
    return CollisionEstimator(threshold=1e9, threshold_lower=-1e9).run(*pulse_inputs(sign, **kw)).force_collision


def threshold_for(run_length, values):
    """A threshold with exactly ``run_length`` samples of a unimodal bump above it."""
    top = np.sort(values)[::-1]
    return 0.5 * (top[run_length - 1] + top[run_length])


def step_all(est, cur, pos, ack=None):
    ack = np.zeros(cur.size, bool) if ack is None else ack
    rows = [est.step(float(c), float(p), bool(a)) for c, p, a in zip(cur, pos, ack)]
    return np.array([r[:3] for r in rows]), np.array([r[3] for r in rows])


@pytest.mark.parametrize("consecutive", [1, 3, 5])
@pytest.mark.parametrize("path", ["step", "run"])
def test_exactly_consecutive_samples_trip_one_fewer_does_not(consecutive, path):
    f = bump()
    for run_length, expect in ((consecutive, True), (consecutive - 1, False)):
        if run_length == 0:
            continue
        thr = threshold_for(run_length, f)
        assert (f > thr).sum() == run_length
        est = CollisionEstimator(threshold=thr, consecutive=consecutive)
        cur, pos = pulse_inputs()
        flags = est.run(cur, pos).collision if path == "run" else step_all(est, cur, pos)[1]
        assert flags[-1] == expect
        if expect:
            k_trip = int(np.flatnonzero(f > thr)[-1])  # the last of the run is the n-th
            assert int(np.argmax(flags)) == k_trip
            assert est.detection_index == k_trip
            assert est.detection_time == pytest.approx(k_trip * H, abs=1e-15)
            assert est.detection_count == 1


@pytest.mark.parametrize("path", ["step", "run"])
def test_lower_threshold_detects_negative_force(path):
    f = bump(sign=-1.0)
    lower = -threshold_for(3, -f)
    est = CollisionEstimator(threshold=1e6, threshold_lower=lower)
    cur, pos = pulse_inputs(sign=-1.0)
    flags = est.run(cur, pos).collision if path == "run" else step_all(est, cur, pos)[1]
    assert flags[-1] and est.detection_index == int(np.flatnonzero(f < lower)[-1])
    # The same bump with a lower threshold one sample short does not trip.
    est2 = CollisionEstimator(threshold=1e6, threshold_lower=-threshold_for(2, -f))
    assert not est2.run(cur, pos).collision.any()


@pytest.mark.parametrize("path", ["step", "run"])
def test_latch_holds_until_acknowledge_and_counts_every_detection(path):
    cur = np.zeros(N)
    for k in (100, 250, 450):
        cur[k:k + 4] = 10.0
    pos = np.zeros(N)
    ack = np.zeros(N, bool)
    ack[400] = True
    est = CollisionEstimator(threshold=500.0)
    if path == "run":
        r = est.run(cur, pos, ack)
        flags, exc = r.collision, r.exceeding
    else:
        flags = step_all(est, cur, pos, ack)[1]
        exc = None
    first = int(np.argmax(flags))
    assert 100 < first < 120
    assert flags[first:400].all()          # held through the second bump and the quiet time
    assert not flags[400]                  # acknowledged
    second = 400 + int(np.argmax(flags[400:]))
    assert 450 < second < 470 and flags[second:].all()
    assert est.detection_count == 3        # the bump at 250 counted while latched
    assert est.detection_index == second   # the latch in force was set by the third bump
    if exc is not None:
        assert not exc[400]


def test_acknowledge_held_suppresses_detection():
    cur, pos = pulse_inputs(amp=30.0)
    est = CollisionEstimator()
    r = est.run(cur, pos, np.ones(N, bool))
    assert not r.collision.any() and not r.exceeding.any() and est.detection_count == 0


def test_settle_time_blanks_start_up():
    """A large first current sample primes the filters; detection waits settle_time."""
    cur = np.zeros(400)
    cur[0] = 5.0  # primes F_l at 1963 N, which then decays through zero
    est0 = CollisionEstimator(settle_time=0.0)
    assert est0.run(cur, np.zeros(400)).collision.any()
    est = CollisionEstimator()  # default 5 ms = 40 samples
    r = est.run(cur, np.zeros(400))
    assert not r.collision.any()
    assert not r.exceeding[:40].any()


def random_case(seed, n=3000):
    rng = np.random.default_rng(seed)
    t = np.arange(n) * H
    pos = 0.3 + np.cumsum(rng.normal(0, 1e-5, n)) + 0.01 * np.sin(2 * np.pi * 3 * t)
    cur = rng.normal(0, 1.0, n) + 4 * np.sin(2 * np.pi * 5 * t)
    ack = rng.random(n) < 0.003
    thr = float(rng.uniform(300, 900))
    return cur, pos, ack, dict(threshold=thr, threshold_lower=-thr * rng.uniform(0.5, 1.5),
                               consecutive=int(rng.integers(1, 6)),
                               velocity_deadband=float(rng.choice([0.0, 1e-3])))


@pytest.mark.parametrize("seed", range(8))
def test_run_in_random_chunks_equals_per_sample_step(seed):
    """Vectorized path (split anywhere, even inside exceedance runs) == step loop, bit for bit."""
    cur, pos, ack, params = random_case(seed)
    ref_est = CollisionEstimator(**params)
    ref_out, ref_flag = step_all(ref_est, cur, pos, ack)
    assert ref_est.detection_count > 0  # the case exercises the detector

    est = CollisionEstimator(**params)
    cuts = np.sort(np.random.default_rng(100 + seed).choice(np.arange(1, cur.size), 12, replace=False))
    pieces = [est.run(cur[a:b], pos[a:b], ack[a:b])
              for a, b in zip(np.r_[0, cuts], np.r_[cuts, cur.size])]
    out = np.column_stack([np.concatenate([getattr(p, k) for p in pieces])
                           for k in ("force_disturbance", "force_collision", "velocity")])
    flags = np.concatenate([p.collision for p in pieces])
    np.testing.assert_allclose(out, ref_out, rtol=1e-9, atol=1e-9 * np.abs(ref_out).max())
    np.testing.assert_array_equal(flags, ref_flag)
    assert est.get_state() == ref_est.get_state()
    dets = np.concatenate([p.detections for p in pieces])
    assert dets.size == ref_est.detection_count


def test_state_round_trip_continues_identically():
    cur, pos, ack, params = random_case(11)
    a = CollisionEstimator(**params)
    a.run(cur[:1500], pos[:1500], ack[:1500])
    b = CollisionEstimator(**params)
    b.set_state(a.get_state())
    ra, rb = a.run(cur[1500:], pos[1500:], ack[1500:]), b.run(cur[1500:], pos[1500:], ack[1500:])
    np.testing.assert_array_equal(ra.force_collision, rb.force_collision)
    np.testing.assert_array_equal(ra.collision, rb.collision)


def test_non_finite_input_names_input_and_sample_and_keeps_state():
    est = CollisionEstimator()
    cur, pos = pulse_inputs()
    est.run(cur[:100], pos[:100])
    before = est.get_state()
    bad = cur[100:].copy()
    bad[17] = np.inf
    with pytest.raises(InputError, match=r"'current_ref' is inf at sample 117"):
        est.run(bad, pos[100:])
    badp = pos[100:].copy()
    badp[3] = np.nan
    with pytest.raises(InputError, match=r"'position' is nan at sample 103"):
        est.run(cur[100:], badp)
    assert est.get_state() == before


@pytest.mark.parametrize("name,value,match", [
    ("mass_total", 0.0, "'mass_total' must be > 0"),
    ("lead", -0.016, "'lead' must be >= 0.0001"),
    ("cutoff", 0.0, "'cutoff' must be > 0"),
    ("cutoff", 9000.0, r"'cutoff' = 9000.0 rad/s is too high .* = 1.12 > 1.0 \(Nyquist is pi/h = 2.513e\+04 rad/s\)"),
    ("consecutive", 0, "'consecutive' must be >= 1"),
    ("consecutive", 2.5, "'consecutive' must be an integer"),
    ("sample_time", 0.0, "'sample_time' must be >= 1e-09"),
    ("mass_stage", 300.0, "'mass_stage' .* exceeds 'mass_total'"),
    ("threshold_lower", 500.0, "'threshold_lower' .* must be below 'threshold'"),
    ("damping", float("nan"), "'damping' must be finite"),
    ("torque_constant", "abc", "'torque_constant' must be a number"),
    ("no_such", 1.0, "unknown estimator parameter"),
    # each non-negative parameter by name (a mutation run found none of them checked)
    ("mass_stage", -1.0, "'mass_stage' must be >= 0"),
    ("damping", -1.0, "'damping' must be >= 0"),
    ("coulomb", -1.0, "'coulomb' must be >= 0"),
    ("velocity_deadband", -1e-3, "'velocity_deadband' must be >= 0"),
    ("settle_time", -0.001, "'settle_time' must be >= 0"),
    ("lead", 1.5, "'lead' must be <= 1.0"),
    ("cutoff", 2e6, "'cutoff' must be <= 1000000.0"),
    ("threshold_lower", 391.8, "'threshold_lower' .* must be below 'threshold'"),  # equal is refused too
])
def test_impossible_parameters_are_rejected_by_name(name, value, match):
    with pytest.raises(ParameterError, match=match):
        CollisionEstimator(**{name: value})


def test_presets():
    z = CollisionEstimator(preset="z").params
    assert (z.mass_total, z.mass_stage, z.damping, z.coulomb, z.threshold) == (380.0, 175.0, 1968.0, 240.0, 653.8)
    with pytest.raises(ParameterError, match="unknown estimator preset 'y'"):
        CollisionEstimator(preset="y")


def test_a_stage_mass_equal_to_the_total_is_accepted():
    """A direct-drive axis: every moving kilogram is the stage; only 'exceeds' is refused."""
    p = CollisionEstimator(mass_total=80.0, mass_stage=80.0).params
    assert p.mass_stage == p.mass_total == 80.0


# ------------------------------------------------- boundaries a mutation run found unchecked
def _parked(n=40):
    """At rest, no current, no gravity, no friction sign: F_col^ is exactly 0.0 every sample."""
    return np.zeros(n), np.full(n, 0.25)


@pytest.mark.parametrize("path", ["step", "run"])
@pytest.mark.parametrize("thresholds,alarm", [
    ((0.0, -1.0), False),        # exactly at the upper threshold is not beyond it
    ((1.0, 0.0), False),         # nor exactly at the lower one
    ((-1e-300, -1.0), True),     # the smallest margin beyond either one is
    ((1.0, 1e-300), True),
])
def test_a_force_exactly_at_a_threshold_is_not_beyond_it(path, thresholds, alarm):
    upper, lower = thresholds
    est = CollisionEstimator(threshold=upper, threshold_lower=lower, settle_time=0.0, consecutive=2)
    cur, pos = _parked()
    if path == "step":
        f_col = np.array([est.step(c, p)[1] for c, p in zip(cur, pos)])
    else:
        f_col = est.run(cur, pos).force_collision
    assert np.all(f_col == 0.0)
    assert est.collision is alarm
    assert est.detection_index == (1 if alarm else -1)


def test_detection_time_is_minus_one_without_alarm_and_start_time_plus_index_h_with_one():
    est = CollisionEstimator(threshold=-1.0, threshold_lower=-2.0, consecutive=1, settle_time=0.0)
    est.reset(start_time=2.5)
    assert est.detection_time == -1.0
    est.step(0.0, 0.25)        # trips at its very first sample: index 0 is a detection
    assert est.detection_index == 0 and est.detection_time == 2.5
    assert est.time_of(8) == 2.5 + 8 * H
    quiet = CollisionEstimator()
    quiet.run(*_parked(400))
    assert (quiet.detection_index, quiet.detection_time) == (-1, -1.0)


def _boundary_case(threshold):
    """Exceedance runs of 1, 2, 3, 4, 3 and 2 samples (consecutive = 3: the 3, 4 and 3 trip),
    an acknowledge while latched in a quiet stretch, one after the second latch, and a short
    run while the third latch holds."""
    unit = np.zeros(60)
    unit[5] = 1.0
    shape = CollisionEstimator(threshold=1e9, threshold_lower=-1e9).run(unit, np.zeros(60)).force_collision
    n = 480
    cur, pos, ack = np.zeros(n), np.full(n, 0.25), np.zeros(n, bool)
    for k0, run_length in ((10, 1), (70, 2), (130, 3), (250, 4), (390, 3), (440, 2)):
        cur[k0] = threshold / threshold_for(run_length, shape)   # a bump exactly run_length samples above
    ack[[190, 330]] = True
    return cur, pos, ack


def test_run_split_at_every_sample_equals_step():
    """Two chunks, cut at each index in turn: a trip on a chunk's first sample, a run carried
    into an idle chunk, an acknowledge in a chunk without exceedance, a latch carried into a
    chunk with exceedances all give the per-sample path's flags and detections."""
    cur, pos, ack = _boundary_case(100.0)
    params = dict(threshold=100.0, threshold_lower=-100.0, settle_time=0.0, consecutive=3)
    ref = CollisionEstimator(**params)
    rows = [ref.step(float(c), float(p), bool(a)) for c, p, a in zip(cur, pos, ack)]
    ref_col = np.array([r[3] for r in rows])
    ref_exc = np.array([abs(r[1]) > 100.0 and not a for r, a in zip(rows, ack)])
    assert ref_exc.sum() == 1 + 2 + 3 + 4 + 3 + 2
    assert ref.detection_count == 3 and ref_col[200] == False and ref_col[-1] == True
    for cut in range(1, cur.size):
        est = CollisionEstimator(**params)
        first = est.run(cur[:cut], pos[:cut], ack[:cut] if ack[:cut].any() else None)
        second = est.run(cur[cut:], pos[cut:], ack[cut:] if ack[cut:].any() else None)
        col = np.concatenate([first.collision, second.collision])
        np.testing.assert_array_equal(col, ref_col, err_msg=f"cut at {cut}")
        np.testing.assert_array_equal(np.concatenate([first.exceeding, second.exceeding]), ref_exc)
        dets = np.concatenate([first.detections, second.detections])
        assert dets.size == ref.detection_count, f"cut at {cut}"
        assert est.get_state() == ref.get_state(), f"cut at {cut}"


@pytest.mark.parametrize("cur,pos", [
    (np.zeros((2, 5)), np.zeros((2, 5))),     # equal shapes, but not 1-D
    (np.zeros(5), np.zeros(4)),               # 1-D, unequal lengths
    (np.zeros(5), np.zeros((5, 1))),
])
def test_run_takes_only_1d_arrays_of_equal_length(cur, pos):
    est = CollisionEstimator()
    with pytest.raises(ValueError, match="1-D arrays of equal length"):
        est.run(cur, pos)
    assert est.sample_index == 0


def test_each_result_knows_the_absolute_index_of_its_first_sample():
    est = CollisionEstimator()
    firsts = [est.run(np.zeros(k), np.zeros(k)).first_index for k in (7, 0, 5, 3)]
    assert firsts == [0, 7, 7, 12] and est.sample_index == 15


def test_the_cutoff_may_reach_exactly_one_radian_per_sample():
    assert CollisionEstimator(cutoff=8000.0).params.cutoff * H == 1.0   # the bound is inclusive


def test_stream_of_chunks_equals_one_run():
    cur, pos, ack = _boundary_case(100.0)
    whole = CollisionEstimator(threshold=100.0, threshold_lower=-100.0, settle_time=0.0).run(cur, pos)
    est = CollisionEstimator(threshold=100.0, threshold_lower=-100.0, settle_time=0.0)
    parts = list(est.stream((cur[a:a + 50], pos[a:a + 50]) for a in range(0, cur.size, 50)))
    assert len(parts) == 10 and [p.first_index for p in parts] == list(range(0, 480, 50))
    np.testing.assert_array_equal(np.concatenate([p.force_collision for p in parts]), whole.force_collision)
    np.testing.assert_array_equal(np.concatenate([p.detections for p in parts]), whole.detections)
    assert whole.detections.size == 3


def test_an_acknowledge_in_a_quiet_chunk_clears_the_latch():
    """The vectorized path's idle shortcut must not skip an acknowledge."""
    cur, pos, ack = _boundary_case(100.0)
    params = dict(threshold=100.0, threshold_lower=-100.0, settle_time=0.0)
    ref = CollisionEstimator(**params)
    flags = [ref.step(float(c), float(p), bool(a))[3] for c, p, a in zip(cur, pos, ack)]
    est = CollisionEstimator(**params)
    est.run(cur[:180], pos[:180])                    # latched by the bump at 130
    assert est.collision
    quiet = est.run(cur[180:200], pos[180:200], ack[180:200])   # nothing exceeds; acknowledged at 190
    np.testing.assert_array_equal(quiet.collision, flags[180:200])
    assert not est.collision and est.detection_index == -1 and not quiet.exceeding.any()
