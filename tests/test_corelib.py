"""The estimator's C core over arrays (dobguard.fmi.corelib): the offline paths' engine.

The Python core is the oracle: every output bit of the per-sample step() and of the vectorized
run(), for both detectors, with acknowledge and cutting, across chunks; the fast path gives the
same idle statistics through either; without a compiler the Python core serves.
"""

import numpy as np
import pytest

from collision_estimator import CollisionEstimator
from dobguard.fmi import corelib
from dobguard.fmi.nativebuild import NativeBuildError

GLR = {"detector": 1, "velocity_deadband": 0.02, "glr_sigma": 30.0, "glr_threshold": 6.0, "glr_mean": -12.0,
       "whiten_1": 0.9, "whiten_2": -0.2, "whiten_5": 0.05}


def case(n=6000, seed=0):
    rng = np.random.default_rng(seed)
    cur = rng.normal(0, 0.4, n)
    cur[3000:3012] += 6.0
    cur[4500:4520] -= 5.0
    pos = 0.2 + np.cumsum(rng.normal(1e-5, 2e-6, n))
    ack = np.zeros(n, bool)
    ack[3500] = True
    cut = np.zeros(n, bool)
    cut[4000:4800] = True
    return cur, pos, ack, cut


def fields(r):
    return [r.force_disturbance, r.force_collision, r.velocity, r.collision, r.exceeding, r.statistic, r.detections]


@pytest.mark.parametrize("params", [{}, GLR, {"preset": "z"}], ids=("paper", "glr", "z"))
def test_every_output_bit_is_the_python_cores(lib, monkeypatch, params):
    monkeypatch.setattr(corelib, "build_library", lambda dest_dir=None: lib)
    cur, pos, ack, cut = case()
    params = dict(params)
    preset = params.pop("preset", None)
    native = corelib.NativeEstimator(preset, **params)
    got = [native.run(cur[:2500], pos[:2500], ack[:2500], cut[:2500]),
           native.run(cur[2500:], pos[2500:], ack[2500:], cut[2500:])]  # two chunks: the state carries
    ref = CollisionEstimator(preset, **params).run(cur, pos, ack, cut)
    step = CollisionEstimator(preset, **params)
    per = np.array([step.step(float(c), float(p), bool(a), bool(u))[1] for c, p, a, u in zip(cur, pos, ack, cut)])
    for a, b in zip(zip(*(fields(g) for g in got)), fields(ref)):
        assert np.concatenate(a).tobytes() == np.asarray(b).tobytes()
    assert np.concatenate([g.force_collision for g in got]).tobytes() == per.tobytes()
    assert got[1].first_index == 2500 and native.sample_index == cur.size
    assert ref.detections.size > 0  # the case detects, so the detection indices are compared


def test_bad_parameters_and_inputs_are_refused_as_the_python_core_refuses_them(lib, monkeypatch):
    from collision_estimator.core import InputError, ParameterError

    monkeypatch.setattr(corelib, "build_library", lambda dest_dir=None: lib)
    with pytest.raises(ParameterError, match="cutoff"):
        corelib.NativeEstimator(cutoff=1e5)
    est = corelib.NativeEstimator()
    cur, pos, _, _ = case()
    cur, pos = cur[:100], pos[:100]
    cur[40] = np.nan
    with pytest.raises(InputError, match="'current_ref' is nan at sample 40"):
        est.run(cur, pos)
    assert est.sample_index == 0  # nothing ran


def test_the_fast_path_gives_the_same_statistics_through_either_core(lib, monkeypatch):
    from dobguard.detection.fastpath import FastIdle

    monkeypatch.setattr(corelib, "build_library", lambda dest_dir=None: lib)
    a = FastIdle(axis="x", seed=3, native=True)
    b = FastIdle(axis="x", seed=3, native=False)
    assert isinstance(a.est, corelib.NativeEstimator) and isinstance(b.est, CollisionEstimator)
    sa, sb = a.run(20.0 / 3600.0, chunk=1 << 15), b.run(20.0 / 3600.0, chunk=1 << 15)
    assert (sa.mean, sa.std, sa.samples) == (sb.mean, sb.std, sb.samples)


def test_without_a_compiler_the_python_core_serves(monkeypatch, tmp_path):
    def none():
        raise NativeBuildError("no C compiler found")

    monkeypatch.setattr(corelib, "compiler", none)
    monkeypatch.setattr(corelib, "library_path", lambda dest_dir=None, defines=(): tmp_path / "absent.so")
    assert isinstance(corelib.offline_estimator("x"), CollisionEstimator)
    with pytest.raises(NativeBuildError):
        corelib.offline_estimator("x", native=True)


def test_the_library_is_named_by_its_sources(tmp_path):
    a = corelib.library_path(tmp_path)
    assert a.name.startswith("libdobguard_estimator-") and a == corelib.library_path(tmp_path)


def test_a_process_whose_core_package_has_no_c_files_uses_the_python_core(monkeypatch, tmp_path):
    """A Dask worker that loaded a pythonfmu FMU first has the FMU's copy of collision_estimator (no
    C files): the offline paths fall back to the Python core there instead of failing every point."""
    import collision_estimator

    copy = tmp_path / "collision_estimator"
    copy.mkdir()
    (copy / "__init__.py").write_text("")
    monkeypatch.setattr(collision_estimator, "__file__", str(copy / "__init__.py"))
    with pytest.raises(NativeBuildError, match="has no core.c"):
        corelib.library_path(tmp_path)
    assert isinstance(corelib.offline_estimator("x"), CollisionEstimator)


@pytest.mark.parametrize("splits", [(1, 1023, 1024, 1025, 2927), (4096, 1904)], ids=("odd", "long"))
def test_the_block_schedule_is_the_per_sample_bank_at_any_chunk_boundary(lib, monkeypatch, splits):
    """Detector 1's bank runs by blocks of 1024 samples in C: chunks that start and end anywhere
    in a block give the Python core's bits (statistic, detections)."""
    monkeypatch.setattr(corelib, "build_library", lambda dest_dir=None: lib)
    cur, pos, ack, cut = case()
    native = corelib.NativeEstimator(**GLR)
    got, at = [], 0
    for n in splits:
        got.append(native.run(cur[at:at + n], pos[at:at + n], ack[at:at + n], cut[at:at + n]))
        at += n
    ref = CollisionEstimator(**GLR).run(cur, pos, ack, cut)
    for a, b in zip(zip(*(fields(g) for g in got)), fields(ref)):
        assert np.concatenate(a).tobytes() == np.asarray(b).tobytes()


@pytest.mark.parametrize("axis", ["x", "z"])
def test_the_c_generator_draws_fastidles_samples_bit_for_bit(lib, monkeypatch, axis):
    """NativeIdle.chunk against FastIdle's numpy/scipy path: the same normal deviates (numpy's own
    generator through its C API), sosfilt's and lfilter's recursions, the ripple, the encoder;
    chunks of any length, and the Python path continues where C stopped."""
    from dobguard.detection.fastpath import FastIdle

    monkeypatch.setattr(corelib, "build_library", lambda dest_dir=None: lib)
    a, b = FastIdle(axis=axis, seed=5, native=True), FastIdle(axis=axis, seed=5, native=False)
    assert a.native and not b.native
    for n in (1, 255, 1000, 70001):
        for x, y in zip(a.chunk(n), b.chunk(n)):
            assert x.tobytes() == y.tobytes()
    a._native = None  # the state C left behind, on in numpy
    for x, y in zip(a.chunk(3000), b.chunk(3000)):
        assert x.tobytes() == y.tobytes()


def test_the_ripple_is_the_sine_of_the_reference_position():
    """FastIdle.ripple's angle addition against numpy's sine of 2 pi p_ref / period: exact at each
    block's first sample, within 1e-9 N elsewhere (the rounding of a 1e6 rad angle)."""
    import math

    from dobguard.detection.fastpath import RIPPLE_BLOCK, FastIdle

    fast = FastIdle(axis="z", seed=1, native=False)
    p = fast.plant.p
    k = np.arange(0, 2_000_000, 13)
    ref = p["ripple_amplitude"] * np.sin(2 * math.pi * (p["start_position"] + fast.v_ref * (k * fast.plant.h))
                                         / p["ripple_period"]) * fast.direction
    got = fast.ripple(k)
    assert np.max(np.abs(got - ref)) < 1e-9
    first = k % RIPPLE_BLOCK == 0
    assert first.sum() > 100 and np.array_equal(got[first], ref[first])


def test_idle_counts_in_c_are_the_python_paths_counts(lib, monkeypatch):
    """idle_counts through generator, estimator and counters in C, and through numpy with the Python
    core: the same alarms at every level, the same paper-rule detections, the same estimator
    detections, over the same counted samples (settle skipped)."""
    from dobguard.detection import budget, fastpath

    monkeypatch.setattr(corelib, "build_library", lambda dest_dir=None: lib)
    est = {**GLR, "glr_sigma": 45.0, "glr_threshold": 4.2}
    rules = {"tight": (150.0, -160.0, 3), "one": (200.0, -210.0, 1)}
    args = dict(axis="x", estimator=est, hours=1.5 / 60, levels=(3.0, 3.5, 4.0), seed=4, rules=rules)
    c = budget.idle_counts(**args)
    original = fastpath.FastIdle.__init__

    def python_only(self, *a, **k):
        original(self, *a, **{**k, "native": False})

    monkeypatch.setattr(fastpath.FastIdle, "__init__", python_only)
    p = budget.idle_counts(**args, chunk=100_003)  # chunk boundaries anywhere
    assert (c.counts, c.rule_counts, c.detections, c.samples) == (p.counts, p.rule_counts, p.detections, p.samples)
    assert min(c.counts) > 10 and min(c.rule_counts.values()) > 5 and c.detections > 5  # all of it is compared
    assert c.samples == int(round(1.5 * 60 / 0.000125)) - int(round(0.05 / 0.000125))


def test_the_rule_counter_counts_a_run_once_across_chunks():
    """RuleCounter fed in chunks cut anywhere (inside runs too) against count_detections over the
    whole array (runs beyond either threshold reaching the count)."""
    from dobguard.detection.budget import RuleCounter
    from dobguard.detection.calibration import count_detections

    rng = np.random.default_rng(2)
    x = np.convolve(rng.standard_normal(200_000), np.ones(4) / 2.0, mode="same")
    for consecutive in (1, 3, 7):
        ref = count_detections(x, 1.2, -1.3, consecutive)
        rc, at = RuleCounter(1.2, -1.3, consecutive), 0
        for n in rng.integers(1, 9, size=100_000):
            rc.add(x[at:at + n])
            at += n
        rc.add(x[at:])
        assert rc.count == ref and ref > 100


def test_the_portable_build_gives_the_same_bits(lib, monkeypatch, tmp_path):
    """offline.c with OFF_PORTABLE (plain C99 loops: what a compiler without GCC's vector types
    builds) against the default build (vector types, AVX2 where the CPU has it): est_run's every
    output and idle_count's every count."""
    from dobguard.detection.fastpath import FastIdle

    portable = corelib.build_library(tmp_path, defines=("-DOFF_PORTABLE",))
    assert portable != lib
    cur, pos, ack, cut = case()
    got = {}
    for name, path in (("vectors", lib), ("portable", portable)):
        monkeypatch.setattr(corelib, "build_library", lambda dest_dir=None, p=path: p)
        est = corelib.NativeEstimator(**GLR)
        res = est.run(cur, pos, ack, cut)
        fast = FastIdle(axis="x", seed=2, estimator={**GLR, "glr_sigma": 45.0}, native=True)
        c = fast._native.count(200_000, (3.0, 3.5), [(150.0, -160.0, 3)], 400, 0.02)
        got[name] = ([np.asarray(a).tobytes() for a in fields(res)],
                     (list(c.counts[:2]), c.rule_counts[0], c.detections, c.samples))
    assert got["vectors"] == got["portable"]
    assert min(got["portable"][1][0]) > 0


@pytest.mark.parametrize("levels", [(5.0, 5.5), (2.5, 3.0, 4.0)], ids=("high", "low"))
def test_the_screen_counts_what_the_exact_bank_counts(lib, monkeypatch, levels):
    """idle_count's screen (detector 1's statistic exactly only where a float estimate, within its
    proven margin, may reach a level or the threshold) against the exact bank on every sample: the
    same counts, detections and estimator state; and the screen does leave most samples out."""
    from dobguard.detection.fastpath import FastIdle

    monkeypatch.setattr(corelib, "build_library", lambda dest_dir=None: lib)
    est = {**GLR, "glr_sigma": 40.0, "glr_threshold": max(levels) - 0.2}
    got = []
    for screen in (True, False):
        fast = FastIdle(axis="x", seed=6, estimator=est, native=True)
        c = fast._native.count(600_000, levels, [(150.0, -160.0, 3)], 400, 0.02, screen=screen)
        state = fast.est._state.raw
        got.append(((list(c.counts[:len(levels)]), c.detections, c.samples), state, c.exact))
    (screened, s_state, s_exact), (exact, e_state, e_exact) = got
    assert screened == exact and s_state == e_state
    assert min(exact[0]) > 0 and exact[1] > 0  # alarms at every level and of the estimator
    assert e_exact == 600_000 and s_exact < 600_000 * (0.8 if min(levels) < 3 else 0.2)


#: a budget calibration's whitening of x (dobguard calibrate --budget, rounded): the AR(12) of the idle F_col^
BUDGET_WHITENING = {f"whiten_{i + 1}": a for i, a in enumerate(
    (1.52159, -0.05983, -0.40879, -0.20261, 0.01692, 0.08581, 0.05089, 0.00560, -0.01241, -0.01269, -0.00164,
     0.00345))}


def screen_residuals(taps, kind, m=1024, seed=3):
    """127 + m residuals for the screen's bound: white, or built to defeat it (each long filter's taps
    beyond the screen's head line up with the window of a sample, scaled to the largest residual the
    screen takes, and the same taps minus their straight line, what the bound's miss term is for; the
    head windows of 12 and 16 taps their own taps, just over a level of 5)."""
    rng = np.random.default_rng(seed)
    r = rng.standard_normal(127 + m)
    if kind == "white":
        return r
    r *= 0.5
    at = 127 + 40
    for window, q, norm in taps:
        if window in (12, 16) and kind == "aligned" and at + 17 <= r.size:
            # a head window's own taps at |T| = 5.005 (its energy then is 5.005^2, barely over a level of 5)
            r[at - window + 1:at + 1] = np.asarray(q) * (5.005 / norm) * rng.choice((-1.0, 1.0))
            r[at + 1:at + 17] = 0.0
            at += 40
        if window < 24:
            continue
        q = np.asarray(q)
        tail = q.copy()
        j = np.arange(16, window)
        line = np.polyval(np.polyfit(j - 16, q[16:], 1), j - 16)
        tail[16:] = q[16:] - line
        for shape in (q, tail):
            if at + 128 > r.size:
                break
            seg = shape[:window] / np.abs(shape[:window]).max() * (60.0 if kind == "large" else 3.0)
            r[at - window + 1:at + 1] = seg * rng.choice((-1.0, 1.0))
            at += 150
    return np.clip(r, -63.9, 63.9)


@pytest.mark.parametrize("kind", ["white", "aligned", "large"])
@pytest.mark.parametrize("whitening", [GLR, BUDGET_WHITENING], ids=("short", "budget"))
def test_the_screens_bound_holds_against_the_exact_statistic(lib, monkeypatch, whitening, kind):
    """The screen's bound on detector 1's |T| (the head windows' sums in float, or the energy of the
    last residuals where it proves them below the level; the long windows' tails as a line plus
    what the line misses) against the exact statistic of every sample, each filter's sum in float64
    here (numpy, independent of the C code's order): with no level, |T| <= bound + 0.01 always; at a
    level, every sample the screen clears (bound < level - 0.01) has |T| < level.  On white
    residuals, on residuals shaped like the filters' taps and their distance from the line (where
    Cauchy-Schwarz is tight), and at the largest residuals it takes; on white residuals at 5 sigma
    it clears nearly all samples, and with no level its bound is within 0.25 of |T| at the median."""
    monkeypatch.setattr(corelib, "build_library", lambda dest_dir=None: lib)
    params = {**GLR, **whitening}
    core = CollisionEstimator(**params)
    est = corelib.NativeEstimator(**params)
    r = screen_residuals(core.bank, kind)
    m = r.size - 127
    # T_k = max over filters of |sum_j q_j r[k - L + 1 + j]| / norm
    exact = np.zeros(m)
    for window, taps, norm in core.bank:
        sums = np.correlate(r, np.asarray(taps), mode="valid")[128 - window:128 - window + m]
        exact = np.maximum(exact, np.abs(sums) / norm)
    if kind != "white":
        assert np.max(exact) > 5.0  # shaped to reach a counted level
    for level in (0.0, 2.0, 3.0, 4.0, 5.0):
        bound = np.empty(m)
        assert est._lib.est_screen_bound(est._state, np.ascontiguousarray(r), m, level, bound) == 0
        if level == 0.0:
            assert np.all(exact <= bound + 0.01), float(np.max(exact - bound))
            if kind == "white":
                assert np.median(bound - exact) < 0.25
        cleared = bound < level - 0.01
        assert np.all(exact[cleared] < level), (level, float(np.max(exact[cleared], initial=0.0)))
        if kind == "white" and level == 5.0:
            assert cleared.mean() > 0.99


CORELIB_ASAN_SCRIPT = r"""
import sys
import numpy as np
from dobguard.fmi import corelib
from dobguard.detection.fastpath import FastIdle
sys.path.insert(0, sys.argv[2])
from test_corelib import GLR, BUDGET_WHITENING, case, screen_residuals
from collision_estimator import CollisionEstimator
corelib.build_library = lambda dest_dir=None, defines=(): sys.argv[1]
glr = {**GLR, **BUDGET_WHITENING, "glr_sigma": 40.0, "glr_threshold": 5.2}
for est in ({}, glr, {**glr, "adapt": 1}, {"adapt": 1, "force_collision_sigma": 80.0}):
    fast = FastIdle(axis="x", seed=3, estimator=est, native=True)
    for n in (1, 1023, 70001):
        c = fast._native.count(n, (5.0, 5.5), [(150.0, -160.0, 3)], 400, 0.02, acknowledge=bool(n % 2))
    fast._native.chunk(3001)
    e = corelib.NativeEstimator(**est)
    cur, pos, ack, cut = case()
    e.run(cur, pos, ack, cut)
core = CollisionEstimator(**glr)
e = corelib.NativeEstimator(**glr)
for kind in ("white", "aligned", "large"):
    for m in (1, 5, 1024):
        r = screen_residuals(core.bank, kind, m=m)
        bound = np.empty(m)
        assert e._lib.est_screen_bound(e._state, r, m, 5.0, bound) == 0
print("asan run done")
"""


def test_the_offline_library_under_address_sanitizer(tmp_path):
    """offline.c instrumented (AddressSanitizer, UndefinedBehaviorSanitizer) in a Python host: the
    idle generator and counters with both detectors, the adaptation, the screen (blocks of 1, 1023
    and 70001 samples, acknowledges), est_run with acknowledges and a cut, the screen's bound on
    residuals built to defeat it, at every block length edge."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    from conftest import native_or_skip

    from dobguard.fmi.nativebuild import SANITIZE

    libasan = subprocess.run(["gcc", "-print-file-name=libasan.so"], capture_output=True, text=True).stdout.strip()
    if not os.path.isfile(libasan):
        pytest.skip("libasan is not installed")
    path = native_or_skip(lambda: corelib.build_library(tmp_path, defines=SANITIZE))
    assert "__asan" in subprocess.run(["nm", "-D", str(path)], capture_output=True, text=True).stdout
    env = {**os.environ, "LD_PRELOAD": libasan, "ASAN_OPTIONS": "detect_leaks=0:abort_on_error=1",
           "UBSAN_OPTIONS": "halt_on_error=1"}
    run = subprocess.run([sys.executable, "-c", CORELIB_ASAN_SCRIPT, str(path), str(Path(__file__).parent)],
                         capture_output=True, text=True, env=env, timeout=900)
    assert run.returncode == 0, run.stderr[-3000:]
    assert "asan run done" in run.stdout and "runtime error" not in run.stderr
