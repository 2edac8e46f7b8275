"""CollisionEstimator.fmu through FMPy: model description, equality with the core,
state save/restore, instance isolation, and the errors for bad input."""

import ctypes
import subprocess
import sys
import xml.etree.ElementTree as ET
import zipfile

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu

from collision_estimator import DEFAULTS, VARIABLES, CollisionEstimator
from dobguard.fmi.builds import build
from dobguard.replication.examples import estimator_demo
from dobguard.fmi.fmurun import FmuError, FmuInstance, run_estimator_fmu

H = DEFAULTS["sample_time"]


def collision_case(n=4000, seed=0):
    """Noisy idle current at rest plus a force pulse that trips the detector at ~k=2000."""
    rng = np.random.default_rng(seed)
    cur = rng.normal(0.0, 0.4, n)
    cur[2000:2012] += 6.0
    pos = 0.2 + np.cumsum(rng.normal(0, 2e-6, n))
    return cur, pos


@pytest.fixture()
def fmu(estimator_fmu):
    inst = FmuInstance(estimator_fmu, "test")
    yield inst
    inst.close()


def test_validate_fmu_has_no_problems(estimator_fmu):
    assert validate_fmu(str(estimator_fmu)) == []


def test_model_description_units_descriptions_structure(estimator_fmu):
    with zipfile.ZipFile(estimator_fmu) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
    units = {u.get("name") for u in root.find("UnitDefinitions")}
    svs = root.find("ModelVariables").findall("ScalarVariable")
    assert [sv.get("name") for sv in svs] == [v.name for v in VARIABLES]
    for sv, var in zip(svs, VARIABLES):
        assert sv.get("description"), var.name
        real = sv.find("Real")
        if real is not None:
            assert real.get("unit") == var.unit and var.unit in units
    outputs = root.find("ModelStructure/Outputs").findall("Unknown")
    assert len(outputs) == sum(v.causality == "output" for v in VARIABLES)
    assert all(u.get("dependencies") == "" for u in outputs)  # no direct feedthrough
    cs = root.find("CoSimulation")
    assert cs.get("canGetAndSetFMUstate") == "true" and cs.get("canSerializeFMUstate") == "true"
    assert cs.get("canHandleVariableCommunicationStepSize") == "true"
    assert float(root.find("DefaultExperiment").get("stepSize")) == H
    assert "CPython 3.11 or later" in root.get("description")
    md = read_model_description(str(estimator_fmu))
    assert {v.name: v.start for v in md.modelVariables if v.causality == "parameter"}["threshold"] == "391.8"


def test_build_is_reproducible(estimator_fmu, tmp_path):
    again = build("CollisionEstimator", tmp_path)
    assert again.read_bytes() == estimator_fmu.read_bytes()


def test_fmu_outputs_equal_core_vectorized_outputs(fmu):
    cur, pos = collision_case()
    ack = np.zeros(cur.size, bool)
    ack[3000] = True
    out = run_estimator_fmu(fmu, cur, pos, ack)
    core = CollisionEstimator()
    r = core.run(cur, pos, ack)
    for name in ("force_disturbance", "force_collision", "velocity"):
        np.testing.assert_allclose(out[name], getattr(r, name), rtol=0, atol=1e-12 * np.abs(getattr(r, name)).max())
    np.testing.assert_array_equal(out["collision"], r.collision)
    np.testing.assert_array_equal(out["exceeding"], r.exceeding)
    k = int(np.argmax(out["collision"]))
    assert r.detections[0] == k and out["detection_time"][k] == pytest.approx(k * H, abs=1e-15)
    assert out["collision"][2100] and not out["collision"][3000]
    assert out["detection_count"][-1] == r.detections.size
    np.testing.assert_array_equal(out["time"], np.arange(cur.size) * H)


def test_parameters_reach_the_core(fmu):
    cur, pos = collision_case()
    params = dict(mass_total=300.0, damping=900.0, coulomb=150.0, cutoff=1200.0,
                  threshold=250.0, consecutive=4, sample_time=2.5e-4, gravity=1.0, mass_stage=80.0)
    out = run_estimator_fmu(fmu, cur, pos, parameters=params, start_time=1.5)
    r = CollisionEstimator(**params).run(cur, pos)
    np.testing.assert_array_equal(out["force_collision"], r.force_collision)
    np.testing.assert_array_equal(out["collision"], r.collision)
    # Time is t0 + n*h, not accumulated.
    np.testing.assert_array_equal(out["time"], 1.5 + np.arange(cur.size) * 2.5e-4)


def test_the_adaptation_and_its_outputs_reach_the_host(fmu):
    """adapt = 1 through the pythonfmu build: the estimate and every adaptation output equal the core's
    step by step (the learnt terms, the sigma ratio, model_health) on a moving axis whose viscous friction
    is 30 % above the model."""
    from collision_estimator.core import ADAPTATION_OUTPUTS

    n = 6000
    t = np.arange(n) * H
    u = np.clip(t / 0.3, 0.0, 1.0)
    pos = (u ** 3 * (10 - 15 * u + 6 * u * u)) * 0.05 * np.sin(2 * np.pi * 2.0 * t)
    v = np.gradient(pos, H)
    kf = 2 * np.pi * 0.8 / 0.016
    cur = (227.0 * np.gradient(v, H) + 1.3 * 667.0 * v + 104.0 * np.clip(v / 0.01, -1, 1)) / kf
    params = dict(adapt=1, adapt_time=1.0, adapt_band=0.1, velocity_deadband=0.01)
    out = run_estimator_fmu(fmu, cur, pos, parameters=params)
    core = CollisionEstimator(**params)
    rows = []
    for c, p in zip(cur.tolist(), pos.tolist()):
        f_col = core.step(c, p)[1]
        rows.append((f_col, *core.adaptation))
    ref = np.array(rows)
    np.testing.assert_array_equal(out["force_collision"], ref[:, 0])
    for i, name in enumerate(ADAPTATION_OUTPUTS):
        np.testing.assert_array_equal(out[name], ref[:, 1 + i], err_msg=name)
    assert out["adapt_damping_ratio"][-1] > 1.2 and out["model_health"][-1] & 2  # learnt, beyond its 10 % band


def _steps(inst, cur, pos, t0_index):
    vr_in, vr_out = inst.vr_array(["current_ref", "position"]), inst.vr_array(["force_collision", "velocity"])
    vr_b = inst.vr_array(["collision"])
    bi, bo, bb = (ctypes.c_double * 2)(), (ctypes.c_double * 2)(), (ctypes.c_int * 1)()
    rows = []
    for k in range(cur.size):
        bi[0], bi[1] = cur[k], pos[k]
        inst.raw_set_real(inst.c, vr_in, 2, bi)
        inst.check(inst.raw_do_step(inst.c, (t0_index + k) * H, H, 1), "fmi2DoStep")
        inst.raw_get_real(inst.c, vr_out, 2, bo)
        inst.raw_get_boolean(inst.c, vr_b, 1, bb)
        rows.append((bo[0], bo[1], bb[0]))
    return np.array(rows)


def test_get_set_and_serialized_state_reproduce_the_rest_of_the_run(fmu, estimator_fmu):
    cur, pos = collision_case()
    # Snapshot inside the exceedance run, between its first and third sample,
    # so the run counter must be part of the state.
    r = CollisionEstimator().run(cur, pos)
    k_det = int(r.detections[0])
    k_snap = k_det - 1
    fmu.initialize()
    _steps(fmu, cur[:k_snap], pos[:k_snap], 0)
    state = fmu.fmu.getFMUstate()
    blob = fmu.fmu.serializeFMUstate(state)
    rest = _steps(fmu, cur[k_snap:], pos[k_snap:], k_snap)
    assert rest[:, 2].any()
    fmu.fmu.setFMUstate(state)
    again = _steps(fmu, cur[k_snap:], pos[k_snap:], k_snap)
    np.testing.assert_array_equal(again, rest)
    # Deserialized into a second, fresh instance.
    other = FmuInstance(estimator_fmu, "other")
    try:
        other.initialize()
        other.fmu.setFMUstate(other.fmu.deSerializeFMUstate(blob))
        np.testing.assert_array_equal(_steps(other, cur[k_snap:], pos[k_snap:], k_snap), rest)
    finally:
        other.close()
    fmu.fmu.freeFMUstate(state)


def test_two_instances_in_one_process_do_not_interfere(estimator_fmu):
    cur, pos = collision_case()
    a, b = FmuInstance(estimator_fmu, "a"), FmuInstance(estimator_fmu, "b")
    try:
        a.initialize()
        b.initialize({"mass_total": 250.0, "threshold": 300.0})
        rows_a, rows_b = [], []
        for k in range(0, cur.size, 50):  # interleave blocks of steps
            rows_a.append(_steps(a, cur[k:k + 50], pos[k:k + 50], k))
            rows_b.append(_steps(b, -cur[k:k + 50], pos[k:k + 50], k))
        ra = CollisionEstimator().run(cur, pos)
        rb = CollisionEstimator(mass_total=250.0, threshold=300.0).run(-cur, pos)
        np.testing.assert_array_equal(np.vstack(rows_a)[:, 0], ra.force_collision)
        np.testing.assert_array_equal(np.vstack(rows_b)[:, 0], rb.force_collision)
    finally:
        a.close()
        b.close()


@pytest.mark.parametrize("name,value", [("current_ref", np.nan), ("current_ref", np.inf), ("current_ref", -np.inf),
                                        ("position", np.inf), ("position", -np.inf)])
def test_non_finite_input_is_an_fmi_error_naming_variable_and_time(fmu, name, value):
    cur, pos = collision_case(n=1000)
    (cur if name == "current_ref" else pos)[700] = value
    with pytest.raises(FmuError) as info:
        run_estimator_fmu(fmu, cur, pos)
    err = info.value
    assert err.status == 2  # fmi2Discard: pythonfmu 0.7.0 cannot return fmi2Error from doStep
    assert f"input '{name}' is {value!r} at t=0.0875 s" in str(err)
    # Nothing computed before is lost, and the outputs keep the last good step.
    assert err.partial.size == 700
    ref = CollisionEstimator().run(cur[:700], pos[:700]).force_collision
    np.testing.assert_array_equal(err.partial["force_collision"], ref)
    assert fmu.get(["force_collision"])["force_collision"] == ref[-1]
    # The instance is still usable: reset and run a clean trace.
    cur[700] = pos[700] = 0.2
    assert run_estimator_fmu(fmu, cur, pos).size == 1000


@pytest.mark.parametrize("params,name", [
    ({"mass_total": -1.0}, "mass_total"), ({"lead": 0.0}, "lead"), ({"cutoff": 0.0}, "cutoff"),
    ({"consecutive": 0}, "consecutive"), ({"cutoff": 20000.0}, "cutoff"),
    ({"mass_stage": 500.0}, "mass_stage"),
])
def test_bad_parameters_rejected_at_initialization_by_name(fmu, params, name):
    with pytest.raises(FmuError) as info:
        fmu.initialize(params)
    assert info.value.function == "fmi2ExitInitializationMode" and info.value.status == 3
    assert f"[error] CollisionEstimator not initialized: parameter '{name}'" in str(info.value)
    # The FMU itself refuses to step (a host that ignores the log still stops).
    status = fmu.raw_do_step(fmu.c, 0.0, H, 1)
    assert status == 2 and f"parameter '{name}'" in fmu.messages[-1]
    fmu.initialize()  # reset recovers the instance
    cur, pos = collision_case(n=100)
    assert run_estimator_fmu(fmu, cur, pos).size == 100


def test_communication_points_other_than_the_fmu_time_are_refused(fmu):
    fmu.initialize()
    fmu.set({"current_ref": 0.0, "position": 0.0})
    assert fmu.raw_do_step(fmu.c, 0.0, 1e-3, 1) == 0  # 8 samples
    status = fmu.raw_do_step(fmu.c, 0.5, H, 1)  # not the FMU's time (1 ms)
    assert status == 2 and any("t=0.5 s is not the FMU's time 0.001" in m for m in fmu.messages)
    for t, step in ((float("nan"), H), (1e-3, float("nan")), (1e-3, -H), (1e-3, float("inf"))):
        assert fmu.raw_do_step(fmu.c, t, step, 1) == 2
        assert "time and step must be finite" in fmu.messages[-1]
    assert fmu.raw_do_step(fmu.c, 1e-3, 1e7 * H, 1) == 2
    assert "more than 1000000 samples" in fmu.messages[-1]


def test_fmpy_simulate_fmu_runs_to_stop_time(estimator_fmu):
    t = np.arange(0, 801) * H
    inputs = np.array(list(zip(t, np.where(t > 0.05, 5.0, 0.0), np.full(t.size, 0.1))),
                      dtype=[("time", float), ("current_ref", float), ("position", float)])
    res = simulate_fmu(str(estimator_fmu), stop_time=0.1, output_interval=H, input=inputs,
                       output=["force_collision", "collision"])
    assert res["time"][-1] == pytest.approx(0.1)  # a discard would stop early silently
    assert res["collision"][-1]


def test_fmu_module_imports_no_numpy(estimator_fmu, tmp_path):
    """The per-sample code inside the FMU needs the standard library only."""
    with zipfile.ZipFile(estimator_fmu) as z:
        z.extractall(tmp_path)
    code = ("import sys; sys.modules['numpy'] = None; sys.modules['scipy'] = None;"
            f"sys.path.insert(0, {str(tmp_path / 'resources')!r});"
            "import collision_estimator_fmu as m; s = m.CollisionEstimator(instance_name='x');"
            "s.exit_initialization_mode(); s.current_ref = 1.0; s.position = 0.1;"
            "assert s.do_step(0.0, 0.000125); print(s.force_disturbance)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    # First sample primes the filters at steady state: F_l = kf * I = 2 pi Kt / l * 1 A.
    assert float(out.stdout) == pytest.approx(2 * np.pi * 0.8 / 0.016, rel=1e-12)


def test_demo_detects_the_synthetic_collision(estimator_fmu):
    r = estimator_demo(estimator_fmu, seed=2)
    assert r.max_abs_core_difference == 0.0
    assert 0.0 < r.latency < 3e-3
    assert 0.85 * 81.3 < r.idle_std < 1.15 * 81.3
    assert not r.trace["collision"][r.trace["time"] < r.contact_time].any()


def test_sets_that_the_standard_forbids_are_refused_and_logged(fmu):
    """pythonfmu cannot return fmi2Error from a set: the value is ignored and an error logged,
    so a saved state never carries a parameter value the running core ignores."""
    fmu.initialize({"threshold": 250.0})
    fmu.set({"threshold": 999.0})
    assert "'threshold' is a fixed parameter, set after initialization; value ignored" in fmu.messages[-1]
    fmu.set({"force_collision": 5.0})
    assert "'force_collision' is an output; value ignored" in fmu.messages[-1]
    assert fmu.get(["threshold", "force_collision"]) == {"threshold": 250.0, "force_collision": 0.0}
    state = fmu.fmu.getFMUstate()
    cur, pos = collision_case(n=2500)
    rows = _steps(fmu, cur, pos, 0)
    fmu.fmu.setFMUstate(state)
    assert fmu.get(["threshold"]) == {"threshold": 250.0}
    np.testing.assert_array_equal(_steps(fmu, cur, pos, 0), rows)
    ref = CollisionEstimator(threshold=250.0).run(cur, pos)
    np.testing.assert_array_equal(rows[:, 2], ref.collision)


def test_steps_after_terminate_are_refused(fmu):
    fmu.initialize()
    fmu.terminate()
    assert fmu.raw_do_step(fmu.c, 0.0, H, 1) == 2
    assert "doStep called after terminate" in fmu.messages[-1]


@pytest.mark.parametrize("interpolation", [0, 1])
def test_a_step_of_several_samples_equals_the_cores_host_step(fmu, interpolation):
    """A host's 1 ms step runs 8 samples: held inputs with input_interpolation = 0, the first-order
    hold of host_inputs (the core's vectorized twin of host_step) with 1, the default; bit for bit."""
    from collision_estimator.core import host_inputs

    cur, pos = collision_case(n=300)
    fmu.initialize({"input_interpolation": interpolation})
    vr_in, vr_out = fmu.vr_array(["current_ref", "position"]), fmu.vr_array(["force_collision"])
    buf, out = (ctypes.c_double * 2)(), (ctypes.c_double * 1)()
    got = []
    for k in range(cur.size):
        buf[0], buf[1] = cur[k], pos[k]
        fmu.raw_set_real(fmu.c, vr_in, 2, buf)
        assert fmu.raw_do_step(fmu.c, (k * 8) * H, 8 * H, 1) == 0
        fmu.raw_get_real(fmu.c, vr_out, 1, out)
        got.append(out[0])
    c8, p8 = np.repeat(cur, 8), np.repeat(pos, 8)  # the grid signal a host reads every 8th sample of
    ref = CollisionEstimator().run(host_inputs(c8, 8, H, interpolation=interpolation),
                                   host_inputs(p8, 8, H, interpolation=interpolation)).force_collision[7::8]
    assert np.array(got).tobytes() == ref.tobytes()
    held = CollisionEstimator().run(c8, p8).force_collision[7::8]
    assert (np.array(got).tobytes() == held.tobytes()) == (interpolation == 0)


def test_a_step_that_is_not_a_multiple_is_said_once(fmu):
    cur, pos = collision_case(n=50)
    fmu.initialize()
    vr_in, buf = fmu.vr_array(["current_ref", "position"]), (ctypes.c_double * 2)()
    for k in range(cur.size):
        buf[0], buf[1] = cur[k], pos[k]
        fmu.raw_set_real(fmu.c, vr_in, 2, buf)
        assert fmu.raw_do_step(fmu.c, k * 3e-4, 3e-4, 1) == 0  # pythonfmu 0.7.0 cannot return fmi2Warning
    said = [m for m in fmu.messages if "not a whole multiple of sample_time" in m]
    assert len(said) == 1 and said[0].startswith("[warning]") and "0.0003 s" in said[0] and "0.000125 s" in said[0]
