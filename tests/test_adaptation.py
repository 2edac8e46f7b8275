"""The adaptation (adapt = 1): the estimator's nominal model follows the machine during quiet motion.

References: the linear algebra against numpy's solver; the learnt terms against the forces a current
made of known terms contains (an analytic machine: inertia, viscous and Coulomb friction, a static
force); the fast path's mismatched plant (damping +30 %: the idle mean it leaves, the innovation sigma
of its noise +20 % whitened independently by scipy); the Python core as the oracle of the C core, bit for
bit, across chunks, with cutting, acknowledge, auto-acknowledge, a detection inside a block and both
builds of the offline library; and the freezes (cutting, latched alarm, a loud estimate, at rest) as
invariants of the state.
"""

import json
import math

import numpy as np
import pytest

from collision_estimator import CollisionEstimator, StateError
from collision_estimator.core import ADAPT_INFO, ADAPT_TERMS, adapt_solve
from dobguard.fmi import corelib

H = 1.25e-4
KF = 2.0 * math.pi * 0.8 / 0.016  # the x preset's thrust gain [N/A]
#: The analytic machine's terms against the x preset's nominal model (227 kg, 667 N s/m, 104 N, 0 N).
TRUE = {"mass": 1.1, "damping": 1.3, "coulomb": 0.8, "offset": 30.0}
DEADBAND = 0.001
ADAPT = {"adapt": 1, "adapt_time": 5.0, "velocity_deadband": DEADBAND, "threshold": 1e5, "threshold_lower": -1e5}


def machine(seconds, seed, noise=0.3):
    """(current_ref, position) of a machine with the terms TRUE moving from rest (two sines under a 2 s
    smooth start): the current is exactly its forces over kf, plus white noise [A]."""
    n = int(round(seconds / H))
    t = np.arange(n) * H
    u = np.clip(t / 2.0, 0.0, 1.0)
    envelope = u ** 3 * (10 - 15 * u + 6 * u * u)
    pos = envelope * (0.1 * np.sin(2 * np.pi * 0.5 * t) + 0.05 * np.sin(2 * np.pi * 1.3 * t))
    v = np.gradient(pos, H)
    a = np.gradient(v, H)
    force = (227.0 * TRUE["mass"] * a + 667.0 * TRUE["damping"] * v
             + 104.0 * TRUE["coulomb"] * np.clip(v / DEADBAND, -1.0, 1.0) + TRUE["offset"])
    rng = np.random.default_rng(seed)
    return force / KF + rng.normal(0.0, noise, n), pos


@pytest.fixture(scope="module")
def glr():
    """Detector 1 fitted on a minute of the fast path's idle x (whitening, sigma), threshold 6.9."""
    from dobguard.detection.budget import fit_whitening, idle_estimates

    f_col = idle_estimates("x", {"velocity_deadband": 0.02}, 1.0, seed=5)
    mean, coefficients, sigma = fit_whitening([f_col], order=12)
    return {"detector": 1, "velocity_deadband": 0.02, "glr_mean": mean, "glr_sigma": sigma, "glr_threshold": 6.9,
            **{f"whiten_{i + 1}": a for i, a in enumerate(coefficients)}}


def test_the_solver_solves_the_system():
    rng = np.random.default_rng(3)
    for _ in range(200):
        b_mat = rng.normal(size=(ADAPT_TERMS, ADAPT_TERMS)) * rng.uniform(0.01, 1000.0, ADAPT_TERMS)
        a = b_mat @ b_mat.T + 0.1 * np.eye(ADAPT_TERMS)
        b = rng.normal(size=ADAPT_TERMS) * 100.0
        packed = [float(a[i, j]) for i in range(ADAPT_TERMS) for j in range(i, ADAPT_TERMS)]
        assert len(packed) == ADAPT_INFO
        theta, pivots = adapt_solve(packed, b.tolist())
        np.testing.assert_allclose(theta, np.linalg.solve(a, b), rtol=1e-6, atol=1e-9 * np.abs(theta).max())
        assert min(pivots) > 0.0
        assert math.isclose(math.prod(pivots), np.linalg.det(a), rel_tol=1e-6)


@pytest.mark.parametrize("detector", [0, 1])
def test_an_adaptation_that_never_learns_changes_nothing(detector, glr):
    """adapt_guard = 0: no sample is quiet, so nothing is learnt; the estimate is the fixed model's (the
    same bits with detector 0; detector 1 divides by sqrt(glr_sigma^2), not glr_sigma: to the last bits)."""
    cur, pos = machine(3.0, 0)
    params = glr if detector else {}
    fixed = CollisionEstimator(**params).run(cur, pos)
    frozen = CollisionEstimator(**params, adapt=1, adapt_guard=0.0)
    got = frozen.run(cur, pos)
    assert got.force_collision.tobytes() == fixed.force_collision.tobytes()
    np.testing.assert_allclose(got.statistic, fixed.statistic, rtol=1e-12, atol=1e-12)
    assert frozen.adaptation == (0.0, 1.0, 1.0, 1.0, 1.0, 0)
    assert CollisionEstimator(**params).adaptation == (0.0, 1.0, 1.0, 1.0, 1.0, 0)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_learnt_terms_are_the_machines(seed):
    cur, pos = machine(60.0, seed)
    est = corelib.offline_estimator(None, **ADAPT)
    fixed = CollisionEstimator(velocity_deadband=DEADBAND).run(cur, pos)
    res = est.run(cur, pos)
    offset, damping, coulomb, mass, sigma, health = est.adaptation
    assert abs(offset - TRUE["offset"]) < 1.5
    assert abs(damping - TRUE["damping"]) < 0.015
    assert abs(coulomb - TRUE["coulomb"]) < 0.04
    assert abs(mass - TRUE["mass"]) < 0.01
    assert (sigma, health) == (1.0, 0)
    last = slice(-int(20.0 / H), None)
    # what is left is the noise: 81 N of model error gone
    assert abs(res.force_collision[last].mean()) < 2.0 and abs(fixed.force_collision[last].mean()) > 25.0
    assert res.force_collision[last].std() < 0.3 * fixed.force_collision[last].std()
    # model_health: at a band of 25 % the static force (30 N > 0.25 x 104 N) and the damping (+30 %) leave it
    narrow = corelib.offline_estimator(None, **ADAPT, adapt_band=0.25)
    narrow.run(cur, pos)
    assert narrow.adaptation[5] == 1 + 2


def test_the_mass_is_not_learnt_from_the_noise():
    """At constant feed the only accelerations are those the random force drives: the mass stays nominal
    (learnt from them, it would cancel the noise: the sigma of the estimate falls)."""
    from dobguard.detection.fastpath import FastIdle

    # the Python core (the C core's bits are its bits: test_the_c_core_learns_the_same_bits)
    fast = FastIdle(axis="x", seed=8, estimator={"adapt": 1, "settle_time": 0.05, "velocity_deadband": 0.02},
                    native=False)
    fixed = FastIdle(axis="x", seed=8, estimator={"settle_time": 0.05, "velocity_deadband": 0.02}, native=False)
    n = int(30.0 / H)
    got = fast.est.run(*fast.chunk(n))
    ref = fixed.est.run(*fixed.chunk(n))
    assert fast.est.adaptation[3] == 1.0  # mass: not one sample above 2.5 m/s2
    last = slice(-int(20.0 / H), None)
    assert got.force_collision[last].std() == pytest.approx(ref.force_collision[last].std(), rel=0.02)
    # and the rest: the idle mean the preset's true Coulomb friction leaves (-14.7 N) is learnt away
    assert abs(got.force_collision[last].mean()) < 3.0 and ref.force_collision[last].mean() < -10.0


def test_a_mismatched_plant_is_absorbed_on_the_fast_path(glr):
    """Viscous friction +30 %: the fixed model leaves its idle mean (+150 N at 50 m/min); adapted, the
    mean is gone.  Noise +20 %: the tracked innovation sigma is the one scipy's whitening of the fixed
    estimate measures."""
    from scipy.signal import lfilter

    from dobguard.detection.fastpath import FastIdle

    est = {**glr, "settle_time": 0.05}
    n = int(60.0 / H)
    last = slice(-int(20.0 / H), None)
    fixed = FastIdle(plant={"damping": 667.0 * 1.3}, axis="x", seed=9, estimator=est)
    adapted = FastIdle(plant={"damping": 667.0 * 1.3}, axis="x", seed=9, estimator={**est, "adapt": 1})
    f_fixed = fixed.est.run(*fixed.chunk(n)).force_collision
    f_adapted = adapted.est.run(*adapted.chunk(n), auto_acknowledge=True).force_collision
    assert f_fixed[last].mean() > 120.0 and abs(f_adapted[last].mean()) < 5.0

    noisy = {"noise_force_std": 130.0 * 1.2}
    plain = FastIdle(plant=noisy, axis="x", seed=10, estimator=est)
    tracked = FastIdle(plant=noisy, axis="x", seed=10, estimator={**est, "adapt": 1, "adapt_time": 10.0})
    x = plain.est.run(*plain.chunk(n)).force_collision[int(0.05 / H):] - glr["glr_mean"]
    a = [glr[f"whiten_{i}"] for i in range(1, 17)]
    innovation = lfilter(np.r_[1.0, -np.array(a)], [1.0], x)[100:]
    expected = innovation[-int(40.0 / H):].std() / glr["glr_sigma"]
    tracked.est.run(*tracked.chunk(n), auto_acknowledge=True)
    assert expected > 1.03  # the noise does reach the innovation
    assert tracked.est.adaptation[4] == pytest.approx(expected, rel=0.02)


def test_each_filter_tracks_its_own_variance(glr):
    """Noise +20 %: the long windows' sums grow more than the innovation (the noise changed the estimate's
    spectrum, the whitening is fixed).  Each filter's tracked variance V_f is the mean square of its sum over
    norm that the bank's own taps, run by numpy over the innovation whitened by scipy from the run's
    estimate, give relative to the innovation's; at nominal noise every V_f stays near 1.  (glr_mean = 0:
    the adapted estimate has no idle mean; the paper thresholds, whose half band sets the learning's
    guard, where a budget calibration of x puts them: 6.37 idle sigmas.)"""
    from scipy.signal import lfilter

    from dobguard.detection.fastpath import FastIdle

    est = {**glr, "settle_time": 0.05, "glr_mean": 0.0, "adapt": 1, "threshold": 516.0, "threshold_lower": -516.0}
    a = [glr[f"whiten_{i}"] for i in range(1, 17)]
    bank = CollisionEstimator(**est).bank
    for noise, seed in ((1.2, 12), (1.0, 13)):
        tracked = FastIdle(plant={"noise_force_std": 130.0 * noise}, axis="x", seed=seed, estimator=est)
        tracked.est.run(*tracked.chunk(int(180.0 / H)), auto_acknowledge=True)
        x = tracked.est.run(*tracked.chunk(int(120.0 / H)), auto_acknowledge=True).force_collision
        u = lfilter(np.r_[1.0, -np.array(a)], [1.0], x)[100:]
        expected = np.array([np.mean(np.convolve(u, taps, "valid") ** 2) / norm ** 2
                             for _, taps, norm in bank]) / np.mean(u * u)
        got = np.array(tracked.est.learnt()["adapt_filter_variance"])
        assert got.shape == (len(bank),)
        np.testing.assert_allclose(got, expected, rtol=0.06)
        if noise == 1.0:
            np.testing.assert_allclose(got, 1.0, atol=0.06)
        else:
            assert expected[-4:].min() > 1.1  # the longest windows: 10 % and more beyond the innovation's
            assert got[-4:].min() > 1.1


def test_the_paper_rule_follows_the_noise():
    """Detector 0 with force_collision_sigma: F_col's tracked sigma is the RMS about the thresholds' midpoint
    that numpy gives of the run's own estimate (on the samples that learn), at nominal noise and at +20 %;
    and the share of samples beyond the thresholds (3 idle sigmas) stays the nominal one, while the fixed
    thresholds' share grows as the Gaussian tail at 3 / 1.2 sigmas says.  (The guard at the thresholds, in
    the tracked scale as they are: learning pauses after a sample beyond them, and the reference leaves those
    out too.)"""
    from scipy.stats import norm

    from dobguard.detection.fastpath import FastIdle

    nominal = FastIdle(axis="x", seed=21, estimator={"settle_time": 0.05, "adapt": 1})
    nominal.est.run(*nominal.chunk(int(60.0 / H)))
    sigma0 = float(np.sqrt(np.mean(nominal.est.run(*nominal.chunk(int(120.0 / H))).force_collision ** 2)))
    assert 70.0 < sigma0 < 95.0  # the x axis's idle sigma (81.5 N in a budget calibration)
    rule = {"settle_time": 0.05, "adapt": 1, "threshold": 3.0 * sigma0, "threshold_lower": -3.0 * sigma0,
            "consecutive": 1, "adapt_guard": 1.0}
    share = {}
    for noise, seed in ((1.0, 22), (1.2, 23)):
        for sigma in (0.0, sigma0):
            fast = FastIdle(plant={"noise_force_std": 130.0 * noise}, axis="x", seed=seed,
                            estimator={**rule, "force_collision_sigma": sigma})
            fast.est.run(*fast.chunk(int(180.0 / H)), auto_acknowledge=True)
            res = fast.est.run(*fast.chunk(int(120.0 / H)), auto_acknowledge=True)
            x = res.force_collision
            share[noise, sigma > 0.0] = float(np.mean(np.abs(x) > 3.0 * sigma0))
            if sigma > 0.0:
                # the last 60 s weigh 63 % of var (adapt_time 60 s): the RMS of the run's last 120 s over
                # the samples that learn (the one before within the guard)
                learn = np.abs(x[:-1]) < 3.0 * sigma0 * fast.est.adaptation[4]
                expected = float(np.sqrt(np.mean(x[1:][learn] ** 2))) / sigma0
                assert fast.est.adaptation[4] == pytest.approx(expected, rel=0.03)
                assert fast.est.adaptation[4] == pytest.approx(noise, rel=0.04)
                # the decisions: beyond mid +- 3 sigma0 sqrt(var) / sigma0, nearly the nominal share
                share[noise, "scaled"] = float(np.mean(res.exceeding))
    gauss = 2.0 * norm.sf(3.0)
    assert 0.4 * gauss < share[1.0, False] < 2.5 * gauss
    assert share[1.2, False] > 2.5 * share[1.0, False]  # the fixed thresholds: 2 Phi(-2.5) / 2 Phi(-3) = 4.6
    assert 0.4 * share[1.0, False] < share[1.2, "scaled"] < 2.0 * share[1.0, False]
    assert share[1.2, "scaled"] < 0.5 * share[1.2, False]


@pytest.mark.parametrize("build", ["vectors", "portable"])
@pytest.mark.parametrize("detector, sigma0", [(0, 0.0), (0, 80.0), (1, 0.0)])
def test_the_c_core_learns_the_same_bits(lib, monkeypatch, tmp_path, glr, detector, sigma0, build):
    """Every output bit of the C core's arrays against the Python core, with a detection inside a block
    (the block runs again sample by sample), a cut, an acknowledge, auto-acknowledge and odd chunks
    (detector 0 with fixed thresholds, and with F_col's sigma tracked: force_collision_sigma > 0)."""
    from dobguard.detection.fastpath import FastIdle

    path = lib if build == "vectors" else corelib.build_library(tmp_path, defines=("-DOFF_PORTABLE",))
    monkeypatch.setattr(corelib, "build_library", lambda dest_dir=None, p=path: p)
    fast = FastIdle(plant={"damping": 667.0 * 1.3}, axis="x", seed=11, estimator=glr, native=False)
    cur, pos = fast.chunk(60_000)
    cur[30_000:30_040] += 5.0  # a collision: detected, latched
    cut = np.zeros(cur.size, bool)
    cut[40_000:42_000] = True
    ack = np.zeros(cur.size, bool)
    ack[35_000] = True
    params = {**glr, "detector": detector, "adapt": 1, "settle_time": 0.05, "force_collision_sigma": sigma0}
    for acknowledge, auto in ((None, False), (None, True), (ack, False)):
        py = CollisionEstimator(**params)
        ref = py.run(cur, pos, acknowledge, cut, auto_acknowledge=auto)
        c = corelib.NativeEstimator(**params)
        parts = []
        for lo, hi in ((0, 777), (777, 30_500), (30_500, cur.size)):
            parts.append(c.run(cur[lo:hi], pos[lo:hi], None if acknowledge is None else acknowledge[lo:hi],
                               cut[lo:hi], auto_acknowledge=auto))
        for name in ("force_disturbance", "force_collision", "velocity", "statistic", "collision", "exceeding",
                     "detections"):
            got = np.concatenate([getattr(p, name) for p in parts])
            assert got.tobytes() == getattr(ref, name).tobytes(), (name, acknowledge is not None, auto)
        assert c.adaptation == py.adaptation and c.learnt() == py.learnt()
        assert ref.detections.size >= 1 and py.adaptation[1] > 1.1  # it detected, and it learnt
        # with sigma0 the force's sigma was tracked (its ratio moved off 1); without, nothing tracks it
        assert (py.adaptation[4] != 1.0) == (sigma0 > 0.0 or detector == 1)


def test_frozen_means_frozen():
    """The learnt model does not move while cutting (and in the pause after), while an alarm is latched,
    after a loud estimate, or at rest; it moves again after the acknowledge."""
    cur, pos = machine(6.0, 4)
    n = cur.size
    cut = np.zeros(n, bool)
    cut[int(3.0 / H):int(3.5 / H)] = True
    cur[int(4.5 / H):int(4.52 / H)] += 20.0  # a collision at 4.5 s, never acknowledged before 5.5 s
    est = CollisionEstimator(**{**ADAPT, "threshold": 391.8, "threshold_lower": -421.2})
    keys = ("adapt_information", "adapt_vector", "adapt_parameters", "adapt_variance", "adapt_filter_variance")
    learnt = []
    for k in range(n):
        est.step(float(cur[k]), float(pos[k]), k == int(5.5 / H), bool(cut[k]))
        learnt.append(json.dumps([est.get_state()[key] for key in keys]))
    at = lambda t: learnt[int(round(t / H))]  # noqa: E731
    pause = est.params.cutting_settle
    assert at(2.9) != at(3.0)                               # it learns before the cut
    assert at(3.0) == at(3.5 + pause - H)                   # cutting and the pause after it: frozen
    assert at(4.0) != at(4.4)                               # learning again
    assert learnt[int(4.5 / H) + 10] == at(5.5 - H)         # the collision latched: frozen until acknowledged
    assert at(5.5) != at(5.9)                               # acknowledged: learning again
    # at rest (the first 2 s under the smooth start are slow; before the motion, nothing at all)
    assert learnt[0] == learnt[int(0.005 / H)]


def test_a_loud_estimate_stops_the_learning():
    """An estimate beyond adapt_guard of the thresholds' band (0.5 x 200 N): the sample after it learns
    nothing, and so on while it stays loud; quiet again, it learns."""
    cur, pos = machine(3.0, 5)
    # (consecutive: the paper rule never detects here, so no alarm latches)
    est = CollisionEstimator(**{**ADAPT, "threshold": 200.0, "threshold_lower": -200.0, "adapt_guard": 0.5,
                                "consecutive": 1_000_000})
    k0 = int(2.5 / H)
    bump = np.zeros(cur.size)
    bump[k0:k0 + 80] = 400.0 / KF  # 400 N for 10 ms: the estimate rises beyond 100 N within a few samples
    rows = []
    for k in range(int(2.7 / H)):
        _, f_col, _, _ = est.step(float(cur[k] + bump[k]), float(pos[k]))
        rows.append((abs(f_col) < 100.0, json.dumps(est.learnt())))
    quiet = np.array([q for q, _ in rows])
    loud = np.flatnonzero(~quiet[k0:]) + k0
    assert loud.size > 40 and quiet[k0 - 100:k0].all()
    for k in loud:
        assert rows[k + 1][1] == rows[k][1]  # after a loud sample: nothing learnt
    assert rows[k0 - 1][1] != rows[k0 - 2][1]  # quiet: it learns
    back = loud[-1] + 2
    assert quiet[back - 1] and rows[back][1] != rows[back - 1][1]  # quiet again: it learns again


def test_restore_and_a_carried_model_continue_bit_for_bit(lib, monkeypatch):
    monkeypatch.setattr(corelib, "build_library", lambda dest_dir=None: lib)
    cur, pos = machine(8.0, 6)
    half = cur.size // 2
    whole = CollisionEstimator(**ADAPT)
    ref = whole.run(cur, pos)
    first = CollisionEstimator(**ADAPT)
    first.run(cur[:half], pos[:half])
    again = CollisionEstimator(**ADAPT)
    again.set_state(json.loads(json.dumps(first.get_state())))  # a host's checkpoint file
    assert again.run(cur[half:], pos[half:]).force_collision.tobytes() == ref.force_collision[half:].tobytes()
    native = corelib.NativeEstimator(**ADAPT)
    native.run(cur[:half], pos[:half])
    snap = native.snapshot()
    other = corelib.NativeEstimator(**ADAPT)
    other.restore(snap)
    assert other.run(cur[half:], pos[half:]).force_collision.tobytes() == ref.force_collision[half:].tobytes()
    # a learnt model carried into a fresh run: the same in both cores
    py, c = CollisionEstimator(**ADAPT), corelib.NativeEstimator(**ADAPT)
    py.load_learnt(first.learnt())
    c.load_learnt(first.learnt())
    assert py.run(cur, pos).force_collision.tobytes() == c.run(cur, pos).force_collision.tobytes()
    assert py.adaptation == c.adaptation


def test_a_forged_learnt_model_is_refused():
    est = CollisionEstimator(**ADAPT)
    good = est.learnt()
    bad = dict(good, adapt_parameters=[0.5, 0.0, 0.0, 0.0])
    with pytest.raises(StateError, match=r"learnt model: adapt_parameters\[0\] = 0.5 is not the solution 0.0"):
        est.load_learnt(bad)
    with pytest.raises(StateError, match="adapt_variance = -1.0 is not > 0"):
        est.load_learnt(dict(good, adapt_variance=-1.0))
    with pytest.raises(StateError, match="not positive definite"):
        est.load_learnt(dict(good, adapt_information=[-1.0] + good["adapt_information"][1:]))
    with pytest.raises(StateError, match=r"adapt_filter_variance\[5\] = -2.0 is not > 0"):
        est.load_learnt(dict(good, adapt_filter_variance=[1.0] * 5 + [-2.0] + [1.0] * 21))
    with pytest.raises(StateError, match="adapt_filter_variance"):
        est.load_learnt(dict(good, adapt_filter_variance=[1.0] * 26))
    assert est.learnt() == good


def test_parameters_the_adaptation_cannot_run_with_are_refused():
    from collision_estimator.core import ParameterError

    with pytest.raises(ParameterError, match="'adapt_time' .* must be at least 'sample_time'"):
        CollisionEstimator(adapt=1, adapt_time=1e-5)
    with pytest.raises(ParameterError, match="'adapt_band' must be > 0 with adapt = 1"):
        CollisionEstimator(adapt=1, adapt_band=0.0)
    CollisionEstimator(adapt=0, adapt_band=0.0)  # without the adaptation it is not used
