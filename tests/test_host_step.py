"""The estimator at a host's step (issue 23): a toolchain steps it at 0.25, 0.5, 1 or 2 ms.

References: the per-sample core (H = h must not move a bit), an analytic ramp (what a first-order
hold reconstructs), the Python core as the oracle of the native FMUs at every step, and the
bench's detections after a calibration at the same step.
"""

import ctypes
import math
from dataclasses import replace

import numpy as np
import pytest

from collision_estimator import CollisionEstimator
from collision_estimator.core import host_inputs
from dobguard.bench.scenarios import MOTION_SCENARIOS, PAPER_SCENARIOS
from dobguard.fmi.fmurun import FmuInstance, run_estimator_fmu

H = 0.000125
STEPS = (0.000125, 0.00025, 0.0005, 0.001, 0.002)


def _count(core, t, step):
    """The FMI layer's sample count of [t, t + step) (fmi_slave_base.samples_in_step)."""
    h, n, end = core.params.sample_time, core.sample_index, t + step - 1e-6 * core.params.sample_time
    count = 0
    while core.start_time + (n + count) * h < end:
        count += 1
    return count


def host_oracle(cur, pos, step, **params):
    """The Python core stepped as a host does: inputs of the latest grid sample at each point."""
    core = CollisionEstimator(**params)
    n = cur.size
    points = int(math.floor((n - 1) * H / step + 1e-9)) + 1
    rows = []
    for i in range(points):
        t = i * step
        k = min(n - 1, int(math.floor(i * step / H + 1e-6)))
        out = core.host_step(t, step, _count(core, t, step), float(cur[k]), float(pos[k]))
        rows.append((out[1], out[2], core.collision, core.detection_time))
    return np.array(rows)


def random_trace(n=2000, seed=0):
    rng = np.random.default_rng(seed)
    return np.cumsum(rng.normal(0, 0.3, n)), 0.1 + np.cumsum(rng.normal(2e-4, 5e-6, n))


# ------------------------------------------------------------------ the core
def test_at_the_sample_time_host_step_is_the_per_sample_step():
    cur, pos = random_trace()
    a, b = CollisionEstimator(), CollisionEstimator()
    for k in range(cur.size):
        assert a.host_step(k * H, H, 1, float(cur[k]), float(pos[k])) == b.step(float(cur[k]), float(pos[k]))
    assert a.get_state()["z_prev"] == b.get_state()["z_prev"]


@pytest.mark.parametrize("every", [2, 3, 8, 16])
@pytest.mark.parametrize("interpolation", [0, 1])
def test_host_step_and_its_vectorized_twin_agree_bit_for_bit(every, interpolation):
    cur, pos = random_trace(n=1601)
    core = CollisionEstimator(input_interpolation=interpolation)
    last = []
    for i in range(0, cur.size, every):
        n = min(every, cur.size - i)
        last.append(core.host_step((i) * H, every * H, n, float(cur[i]), float(pos[i]))[1])
    ref = CollisionEstimator().run(host_inputs(cur, every, H, interpolation=interpolation),
                                   host_inputs(pos, every, H, interpolation=interpolation)).force_collision
    ends = np.minimum(np.arange(0, cur.size, every) + every, cur.size) - 1
    assert np.array(last).tobytes() == ref[ends].tobytes()


def test_held_inputs_are_a_step_function():
    x = np.arange(32, dtype=float)
    np.testing.assert_array_equal(host_inputs(x, 8, H, interpolation=0), np.repeat(x[::8], 8))


def test_a_first_order_hold_reconstructs_a_ramp_one_host_step_late():
    """Position v*t read every 8 samples: every sample after the first step sees v*(s - (H - h)),
    the ramp delayed by H - h (to rounding); the held input is a staircase instead."""
    v, every = 0.8, 8
    t = np.arange(400) * H
    got = host_inputs(v * t, every, H)
    want = v * (t - (every * H - H))
    np.testing.assert_allclose(got[every:], want[every:], rtol=0, atol=1e-15)
    np.testing.assert_array_equal(got[:every], np.zeros(every))  # the first step holds
    assert np.abs(host_inputs(v * t, every, H, interpolation=0)[every:] - want[every:]).max() > 3 * v * H


def test_the_velocity_of_a_constant_feed_has_no_spikes_at_the_host_rate():
    """At 1 ms the pseudo-derivative of the first-order hold sees a constant feed as one (to
    rounding); the held input swings it by most of the feed every step (what turned into 100 kN)."""
    v, n = 0.8, 4000
    pos = 0.05 + v * np.arange(n) * H
    cur = np.full(n, 1.0)
    foh = CollisionEstimator().run(host_inputs(cur, 8, H), host_inputs(pos, 8, H))
    held = CollisionEstimator().run(host_inputs(cur, 8, H, interpolation=0), host_inputs(pos, 8, H, interpolation=0))
    tail = slice(2000, None)
    assert np.abs(foh.velocity[tail] - v).max() < 1e-6
    assert np.abs(held.velocity[tail] - v).max() > 0.3 * v


def test_the_last_communication_point_is_state():
    """A state saved between host steps carries (t_p, u_p): the restored instance goes on bit-equal;
    a fresh one (no t_p) holds its first step and differs."""
    cur, pos = random_trace(n=800)
    a = CollisionEstimator()
    rows = []
    for i in range(0, 800, 8):
        if i == 400:
            saved = a.get_state()
        rows.append(a.host_step(i * H, 8 * H, 8, float(cur[i]), float(pos[i])))
    b, c = CollisionEstimator(), CollisionEstimator()
    b.set_state(saved)
    c.set_state({**saved, "host_primed": False})
    again = [b.host_step(i * H, 8 * H, 8, float(cur[i]), float(pos[i])) for i in range(400, 800, 8)]
    other = [c.host_step(i * H, 8 * H, 8, float(cur[i]), float(pos[i])) for i in range(400, 800, 8)]
    assert again == rows[50:]
    assert other != rows[50:]


def test_a_step_without_a_sample_is_no_communication_point():
    """A summed-time remainder (a step too short for a sample) must not become t_p: the next
    step's line would be steep by 1/remainder."""
    cur, pos = random_trace(n=64)
    a, b = CollisionEstimator(), CollisionEstimator()
    for i in range(0, 32, 8):
        a.host_step(i * H, 8 * H, 8, float(cur[i]), float(pos[i]))
        b.host_step(i * H, 8 * H, 8, float(cur[i]), float(pos[i]))
    assert a.host_step(32 * H, 2.45e-14, 0, float(cur[32]) + 50.0, float(pos[32])) is None
    assert a.host_step(32 * H + 2.45e-14, 8 * H, 8, float(cur[32]), float(pos[32]))[1] == pytest.approx(
        b.host_step(32 * H, 8 * H, 8, float(cur[32]), float(pos[32]))[1], rel=1e-6)


def test_calibration_step_mismatch_is_said():
    core = CollisionEstimator(calibration_step=0.001)
    assert core.step_mismatch(0.001) is None and core.step_mismatch(0.001 + 1e-12) is None
    said = core.step_mismatch(0.0005)
    assert "0.0005 s is not the step 0.001 s" in said and "--host-step 0.0005" in said
    assert CollisionEstimator().step_mismatch(0.0005) is None  # not stated: nothing to say


# ------------------------------------------------------------------ the FMUs
@pytest.fixture(scope="module")
def drill_trace(native_plant, native_estimator):
    from dobguard.bench.master import Bench

    with Bench(native_plant[2], native_estimator[2]) as bench:
        r = bench.run(PAPER_SCENARIOS["drill_7mm_x"])
    return np.ascontiguousarray(r["plant.current_ref"]), np.ascontiguousarray(r["plant.position"])


@pytest.mark.parametrize("version", [2, 3], ids=("fmi2", "fmi3"))
@pytest.mark.parametrize("step", STEPS)
def test_the_native_fmu_at_each_host_step_is_the_core_bit_for_bit(native_estimator, drill_trace, version, step):
    cur, pos = drill_trace
    fmu = FmuInstance(native_estimator[version], "host")
    try:
        out = run_estimator_fmu(fmu, cur, pos, host_step=step)
    finally:
        fmu.close()
    ref = host_oracle(cur, pos, step)
    got = np.c_[out["force_collision"], out["velocity"], out["collision"], out["detection_time"]]
    assert got.tobytes() == ref.astype(float).tobytes()
    # the 7 mm drill (first contact at 0.458375 s) with the paper's thresholds, not before it, up to
    # 1 ms; at 2 ms the interpolated start of the move crosses them (docs/fmus.md: use the host's rate)
    first = out["time"][np.argmax(out["collision"])]
    assert out["collision"].any() and (first > 0.458375) == (step <= 0.001)


def test_the_pythonfmu_build_at_1ms_is_the_core(estimator_fmu, drill_trace):
    cur, pos = drill_trace
    fmu = FmuInstance(estimator_fmu, "host")
    try:
        out = run_estimator_fmu(fmu, cur, pos, host_step=0.001)
    finally:
        fmu.close()
    ref = host_oracle(cur, pos, 0.001)
    assert np.c_[out["force_collision"], out["velocity"]].tobytes() == ref[:, :2].tobytes()


@pytest.mark.parametrize("version", [2, 3], ids=("fmi2", "fmi3"))
def test_a_step_that_is_not_a_multiple_warns_once_and_still_detects(native_estimator, drill_trace, version):
    """0.3 ms (2.4 samples): today's silent answer missed the 7 mm drill; now fmiWarning once,
    naming both times, and the drill is detected."""
    cur, pos = drill_trace
    fmu = FmuInstance(native_estimator[version], "odd")
    try:
        fmu.initialize({})
        vr_in, buf = fmu.vr_array(["current_ref", "position"]), (ctypes.c_double * 2)()
        vr_col, col = fmu.vr_array(["collision"]), fmu.bool_array(1)
        statuses, detected = [], False
        for i in range(int(0.55 / 0.0003)):
            k = min(cur.size - 1, int(math.floor(i * 0.0003 / H + 1e-6)))
            buf[0], buf[1] = cur[k], pos[k]
            fmu.raw_set_real(fmu.c, vr_in, 2, buf)
            statuses.append(fmu.raw_do_step(fmu.c, i * 0.0003, 0.0003, 1))
            fmu.raw_get_boolean(fmu.c, vr_col, 1, col)
            detected = detected or bool(col[0])
    finally:
        fmu.close()
    assert statuses[0] == 1 and set(statuses[1:]) == {0}
    said = [m for m in fmu.messages if "not a whole multiple" in m]
    assert len(said) == 1 and "0.0003 s" in said[0] and "sample_time 0.000125 s" in said[0]
    assert said[0].startswith("[warning]")
    assert detected


@pytest.mark.parametrize("version", [2, 3], ids=("fmi2", "fmi3"))
def test_a_step_other_than_the_calibrations_warns_once(native_estimator, version):
    fmu = FmuInstance(native_estimator[version], "cal")
    try:
        fmu.initialize({"calibration_step": 0.001})
        assert fmu.raw_do_step(fmu.c, 0.0, 0.001, 1) == 0
        assert fmu.raw_do_step(fmu.c, 0.001, 0.0005, 1) == 1
        assert fmu.raw_do_step(fmu.c, 0.0015, 0.0005, 1) == 0  # said once
    finally:
        fmu.close()
    said = [m for m in fmu.messages if "calibrated for" in m]
    assert len(said) == 1 and "0.0005 s is not the step 0.001 s" in said[0]


# ------------------------------------------------------------------ the bench
@pytest.fixture(scope="module")
def bench(native_plant, native_estimator):
    from dobguard.bench.master import Bench

    with Bench(native_plant[2], native_estimator[2]) as b:
        yield b


def test_the_bench_refuses_an_estimator_step_that_is_not_a_multiple(bench):
    from dobguard.bench.scenarios import ScenarioError

    with pytest.raises(ScenarioError, match="estimator_step 0.0003 s is not a positive whole multiple"):
        bench.run(replace(PAPER_SCENARIOS["drill_7mm_x"], estimator_step=0.0003))


def test_the_bench_at_the_sample_time_is_unchanged(bench):
    a = bench.run(PAPER_SCENARIOS["drill_7mm_x"])
    b = bench.run(replace(PAPER_SCENARIOS["drill_7mm_x"], estimator_step=H))
    assert a.tobytes() == b.tobytes()


def test_the_bench_at_1ms_equals_the_estimator_fmu_driven_alone(bench, native_estimator):
    """The master's estimator rows at 1 ms are the FMU's outputs at its communication points,
    held between them, bit-equal to the FMU stepped alone on the plant's signals."""
    r = bench.run(replace(PAPER_SCENARIOS["drill_7mm_x"], estimator_step=0.001))
    fmu = FmuInstance(native_estimator[2], "alone")
    try:
        alone = run_estimator_fmu(fmu, r["plant.current_ref"], r["plant.position"], host_step=0.001)
    finally:
        fmu.close()
    rows = np.arange(8, r.size, 8)  # row 8i + 8 holds what the host read after the step from row 8i
    np.testing.assert_array_equal(r["estimator.force_collision"][rows], alone["force_collision"][: rows.size])
    assert (r["estimator.force_collision"][rows[0]:rows[0] + 8] == r["estimator.force_collision"][rows[0]]).all()


@pytest.mark.parametrize("step,mode", [(s, "foh") for s in STEPS[:4]] + [(0.001, "rate"), (0.002, "rate")])
def test_calibrated_at_its_step_the_estimator_detects_the_drill_and_nothing_else(bench, step, mode):
    """At each host step, thresholds calibrated from idle runs stepped the same way (mu +- 5 sigma,
    the paper's rule): the 7 mm drill 10/10, no alarm in 10 idle full strokes and 10 reversal runs
    per axis.  Up to 1 ms with the first-order hold; at 1 and 2 ms with the DOB at the host's rate.
    At 2 ms that DOB's cutoff (450 rad/s) costs sensitivity: the drill is caught 7/10 (seeds 1-10,
    measured), and at least 6 of 10 is required; no move may alarm at any step."""
    from dobguard.detection.calibration import calibrate, idle_estimates
    from dobguard.detection.hoststep import mode_parameters

    cal = {}
    for axis in ("x", "z"):
        model = mode_parameters(mode, step)
        seeds = (1, 2, 3, 4) if step < 0.002 else tuple(range(1, 9))  # >= 1000 cruise samples at 2 ms
        f = idle_estimates(bench, axis, seeds, None, None if step == H else step, model)
        c = calibrate(f, axis=axis, sample_time=model.get("sample_time", H))
        c.model, c.host_step = model, (0.0 if step == H else step)
        cal[axis] = c.parameters()
        if step != H:
            assert cal[axis]["calibration_step"] == step
    detected = 0
    for seed in range(1, 11):
        r = bench.run(replace(PAPER_SCENARIOS["drill_7mm_x"].with_seed(seed), estimator_step=step), cal["x"])
        detected += bool(r["estimator.collision"].any())
    assert detected >= (6 if step == 0.002 else 10)
    for name in ("idle_x", "idle_z", "reversals_x", "reversals_z"):
        sc = {**PAPER_SCENARIOS, **MOTION_SCENARIOS}[name]
        for seed in range(21, 31):  # seeds the calibration never used
            r = bench.run(replace(sc.with_seed(seed), estimator_step=step), cal[sc.axis])
            assert not r["estimator.collision"].any(), (name, seed, step)


def test_an_ssp_and_a_container_at_1ms_run_what_the_bench_runs(bench, native_plant, native_estimator, tmp_path):
    """The SSP's and the container's one fixed step is the estimator's: at 1 ms the SSP (through
    run_ssp) gives the bench's rows bit for bit, and fmpy simulate of the container the bench's
    estimate at every communication point."""
    from fmpy import simulate_fmu

    from dobguard.bench.container import build_container
    from dobguard.bench.ssp import run_ssp, scenario_from_ssp, ssd_fixed_step, write_ssp

    sc = replace(PAPER_SCENARIOS["drill_7mm_x"], estimator_step=0.001)
    ssp = write_ssp(tmp_path / "bench_1ms.ssp", native_plant[2], native_estimator[2],
                    {**PAPER_SCENARIOS, "drill_7mm_x": sc})
    assert ssd_fixed_step(ssp) == 0.001 and scenario_from_ssp(ssp).estimator_step == 0.001
    ref = bench.run(sc)
    assert run_ssp(ssp).tobytes() == ref.tobytes()
    container = build_container(tmp_path / "bench_1ms.fmu", native_plant[2], native_estimator[2], sc)
    res = simulate_fmu(str(container), output=["estimator.force_collision", "estimator.collision"])
    assert res["time"][1] - res["time"][0] == pytest.approx(0.001)
    k = np.rint(res["time"] / H).astype(int)
    np.testing.assert_array_equal(res["estimator.force_collision"][1:], ref["estimator.force_collision"][k[1:]])
    assert res["estimator.collision"].any()


def test_calibrate_for_a_host_step_writes_the_step_and_the_estimators_configuration(tmp_path, monkeypatch, capsys):
    """`dobguard calibrate --host-step`: the thresholds and the step they belong to (calibration_step,
    in the JSON and the SSV), with the DOB at the host's rate above 1 ms (sample_time, cutoff); a
    step that is not a multiple is refused naming the option, before any work."""
    import json
    import xml.etree.ElementTree as ET

    from dobguard.cli import main as cli

    monkeypatch.setattr("dobguard.fmi.builds.DIST", tmp_path / "dist")
    monkeypatch.chdir(tmp_path)
    assert cli(["calibrate", "--host-step", "0.0003", "--out", str(tmp_path / "bad.json")]) == 2
    assert "--host-step: estimator_step 0.0003 s is not a positive whole multiple" in capsys.readouterr().err
    assert not (tmp_path / "bad.json").exists()
    assert cli(["calibrate", "--host-step", "0.001", "--out", str(tmp_path / "c1.json")]) == 0
    p1 = json.loads((tmp_path / "c1.json").read_text())["parameters"]
    assert p1["calibration_step"] == 0.001 and "sample_time" not in p1
    assert cli(["calibrate", "--host-step", "0.002", "--out", str(tmp_path / "c2.json")]) == 0
    p2 = json.loads((tmp_path / "c2.json").read_text())["parameters"]
    assert (p2["sample_time"], p2["cutoff"], p2["calibration_step"]) == (0.002, 450.0, 0.002)
    ssv = {p.get("name"): p[0].get("value") for p in ET.parse(tmp_path / "c2.ssv").getroot().iter()
           if p.tag.endswith("}Parameter")}
    assert ssv["estimator.calibration_step"] == "0.002" and ssv["estimator.sample_time"] == "0.002"


def test_the_budget_calibration_above_a_quarter_millisecond_writes_the_paper_rule(tmp_path, monkeypatch, capsys):
    """Detector 1 does not hold its budget at a host step above 0.25 ms (dobguard host-steps: at 1 ms with
    the first-order hold 40 of 40 moves alarmed, the paper's rule at the budget none): the written start
    values are the paper's rule at the budget, detector 1's kept under glr_parameters."""
    import json

    from dobguard.cli import main as cli

    monkeypatch.setattr("dobguard.fmi.builds.DIST", tmp_path / "dist")
    assert cli(["calibrate", "--budget", "--hours", "0.05", "--host-step", "0.001",
                "--out", str(tmp_path / "b.json")]) == 0
    data = json.loads((tmp_path / "b.json").read_text())
    assert data["parameters"]["detector"] == 0 and data["parameters"]["calibration_step"] == 0.001
    assert data["glr_parameters"]["detector"] == 1 and data["parameters"] == data["paper_rule_parameters"]
    assert "does not hold its budget" in capsys.readouterr().out


def test_the_pythonfmu_build_says_a_step_other_than_the_calibrations_once(estimator_fmu):
    fmu = FmuInstance(estimator_fmu, "cal")
    try:
        fmu.initialize({"calibration_step": 0.001})
        for k in range(3):
            assert fmu.raw_do_step(fmu.c, k * 0.0005, 0.0005, 1) == 0  # pythonfmu 0.7.0: logged, status OK
    finally:
        fmu.close()
    said = [m for m in fmu.messages if "calibrated for" in m]
    assert len(said) == 1 and said[0].startswith("[warning]") and "0.0005 s is not the step 0.001 s" in said[0]


def test_the_study_scores_an_alarm_before_contact_as_no_detection():
    from dobguard.detection.hoststep import score

    assert score([-3.0, 2.0, 4.0]) == {"detected": 2, "alarmed_before_contact": 1, "median_ms": 3.0, "worst_ms": 4.0}
    none = score([-1.0])
    assert none["detected"] == 0 and math.isnan(none["median_ms"])


def test_a_trace_calibration_at_a_host_step_sees_what_the_bench_calibration_sees(tmp_path, monkeypatch, bench):
    """`calibrate --trace idle.csv --host-step 0.002`: the trace on its 8 kHz grid, the DOB at the host's
    rate reading every 16th sample, as on the bench: the idle spread agrees with the bench's calibration
    at that step (within 25 %; other seeds and samples)."""
    import json

    from dobguard.cli import main as cli

    from dobguard.bench.scenarios import Scenario

    monkeypatch.setattr("dobguard.fmi.builds.DIST", tmp_path / "dist")
    idle = tmp_path / "idle.csv"  # a 2 m stroke: enough cruise for a calibration at 2 ms (>= 1000 samples)
    bench.run(Scenario("long_idle_x", "x", None, duration=3.0, seed=7, plant={"end_position": 2.0}), out=idle)
    assert cli(["calibrate", "--trace", str(idle), "--host-step", "0.002", "--out", str(tmp_path / "t.json")]) == 0
    assert cli(["calibrate", "--host-step", "0.002", "--out", str(tmp_path / "b.json")]) == 0
    t, b = (json.loads((tmp_path / n).read_text())["calibration"] for n in ("t.json", "b.json"))
    assert t["std"] == pytest.approx(b["std"], rel=0.25) and 30.0 < b["std"] < 70.0
