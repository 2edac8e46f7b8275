"""The native (C) CollisionEstimator, FMI 2.0 and 3.0: model description, bit-equality with the
Python core on the paper scenarios' plant traces, sampled-data stepping, the standard's error
semantics and states, a host without Python (the project's C driver), valgrind, and a fuzz test
of the FMI layer under AddressSanitizer."""

import ctypes
import os
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import simulate_fmu
from fmpy.validation import validate_fmu

from collision_estimator import VARIABLES, CollisionEstimator
from dobguard.fmi.fmurun import FmuError, FmuInstance, run_estimator_fmu
from dobguard.fmi.nativebuild import SANITIZE, build_native, host_target
from dobguard.bench.scenarios import PAPER_SCENARIOS

sys.path.insert(0, str(Path(__file__).parent / "native"))
from cross import build_driver, runner_env  # noqa: E402

H = 1.25e-4
VERSIONS = (2, 3)
OUT_REAL = ("force_disturbance", "force_collision", "velocity", "collision", "exceeding", "detection_time",
            "detection_count", "glr_statistic", "adapt_force_offset", "adapt_damping_ratio",
            "adapt_coulomb_ratio", "adapt_mass_ratio", "adapt_sigma_ratio", "model_health")


def core_outputs(cur, pos, ack=None, start_time=0.0, cutting=None, **params):
    """The oracle: CollisionEstimator.step per sample, every output, as a float array."""
    core = CollisionEstimator(**params)
    core.reset(start_time)
    ack = np.zeros(len(cur), bool) if ack is None else ack
    cut = np.zeros(len(cur), bool) if cutting is None else np.asarray(cutting, bool)
    rows = [core.step(c, p, a, u) + (core.exceeding, core.detection_time, core.detection_count, core.statistic)
            + core.adaptation
            for c, p, a, u in zip(np.asarray(cur).tolist(), np.asarray(pos).tolist(), ack.tolist(), cut.tolist())]
    return np.array(rows, dtype=float)


def fmu_outputs(out):
    return np.c_[[out[k].astype(float) for k in OUT_REAL]].T


def collision_case(n=4000, seed=0):
    rng = np.random.default_rng(seed)
    cur = rng.normal(0.0, 0.4, n)
    cur[2000:2012] += 6.0
    return cur, 0.2 + np.cumsum(rng.normal(0, 2e-6, n))


def plant_trace(name, seed):
    """(current_ref, position) of a paper scenario from the Python plant core, open loop."""
    from ballscrew_axis import BallScrewAxis

    sc = PAPER_SCENARIOS[name].with_seed(seed)
    plant = BallScrewAxis(**sc.plant_parameters())
    plant.reset()
    cur, pos = np.empty(sc.steps()), np.empty(sc.steps())
    for k in range(sc.steps()):
        cur[k], pos[k] = plant.current_ref, plant.position
        plant.step(False)
    return sc, cur, pos


@pytest.fixture(params=VERSIONS, ids=("fmi2", "fmi3"))
def version(request):
    return request.param


@pytest.fixture()
def fmu(native_estimator, version):
    inst = FmuInstance(native_estimator[version], f"native{version}")
    yield inst
    inst.close()


# ------------------------------------------------------------ model description
def test_validate_fmu_has_no_problems(native_estimator, version):
    assert validate_fmu(str(native_estimator[version])) == []


def test_model_description_declares_a_production_fmu(native_estimator, version):
    with zipfile.ZipFile(native_estimator[version]) as z:
        names = set(z.namelist())
        root = ET.fromstring(z.read("modelDescription.xml"))
    cs = root.find("CoSimulation")
    assert cs.get("needsExecutionTool") == "false"
    assert cs.get("canHandleVariableCommunicationStepSize") == "true"
    assert cs.get("canGetAndSetFMUstate" if version == 2 else "canGetAndSetFMUState") == "true"
    assert cs.get("canSerializeFMUstate" if version == 2 else "canSerializeFMUState") == "true"
    assert "Runtime: none" in root.get("description")
    # The same variable names, references and start values as the pythonfmu build (the table order).
    if version == 2:
        svs = root.find("ModelVariables").findall("ScalarVariable")
        typed = [sv[0] for sv in svs]
    else:
        svs = typed = [e for e in root.find("ModelVariables") if e.get("name") != "time"]
        time = root.find("ModelVariables")[0]
        assert (time.get("name"), time.get("causality"), time.get("valueReference")) == ("time", "independent", "1000000")
    assert [(sv.get("name"), int(sv.get("valueReference"))) for sv in svs] == [(v.name, i) for i, v in enumerate(VARIABLES)]
    for sv, t, var in zip(svs, typed, VARIABLES):
        assert sv.get("description") == var.description
        assert t.get("unit") == var.unit
        for attr in ("min", "max"):
            bound = getattr(var, attr)
            assert t.get(attr) == (None if bound is None else str(bound if var.type == "Integer" else float(bound)))
        assert t.get("start") is not None  # outputs are initial="exact"
    platform = "linux64" if version == 2 else "x86_64-linux"
    assert f"binaries/{platform}/CollisionEstimator.so" in names
    assert {"sources/all.c", "sources/core.c", "sources/fmu_core.c", "sources/variables.h"} <= names
    assert ("sources/buildDescription.xml" in names) == (version == 3)
    assert not any("fmi2Functions" in n or "fmi3Functions" in n for n in names)  # never ship the headers


def test_build_is_reproducible(native_estimator, version, tmp_path):
    again = build_native("CollisionEstimator", version, tmp_path, validate=False)
    assert again.read_bytes() == native_estimator[version].read_bytes()


def test_binary_needs_no_python(native_estimator, version, tmp_path):
    with zipfile.ZipFile(native_estimator[version]) as z:
        lib = next(n for n in z.namelist() if n.endswith(".so"))
        z.extract(lib, tmp_path)
    nm = subprocess.run(["nm", "-D", "--undefined-only", str(tmp_path / lib)], capture_output=True, text=True)
    assert nm.returncode == 0
    undefined = [line.split()[-1] for line in nm.stdout.splitlines()]
    assert undefined and not [s for s in undefined if s.startswith(("Py", "_Py"))]
    assert {s.split("@")[0] for s in undefined if not s.startswith(("_", "__"))} <= {
        "calloc", "ceil", "free", "malloc", "memchr", "memcmp", "memcpy", "memmove", "snprintf", "sqrt", "strcmp",
        "strlen", "strncmp", "strtod", "strtol", "vsnprintf"}


# ----------------------------------------------------------------- equality
@pytest.mark.parametrize("name", list(PAPER_SCENARIOS))
def test_bit_equal_to_the_core_on_paper_scenario_traces(fmu, name):
    for seed in (1, 2, 3):
        sc, cur, pos = plant_trace(name, seed)
        params = sc.estimator_parameters()
        ref = core_outputs(cur, pos, **params)
        out = run_estimator_fmu(fmu, cur, pos, parameters=params)
        got = fmu_outputs(out)
        assert got.tobytes() == ref.tobytes(), f"{name} seed {seed}"
        # the same detection sample as the core's
        assert np.array_equal(np.flatnonzero(np.diff(got[:, 6])), np.flatnonzero(np.diff(ref[:, 6])))


@pytest.fixture(scope="module")
def glr_parameters():
    """Detector 1 with a whitening fitted to two idle minutes of the fast path (x axis)."""
    from dobguard.detection.budget import fit_whitening, idle_estimates

    mean, a, sigma = fit_whitening([idle_estimates("x", {}, 2.0, seed=5)], order=12)
    return dict(detector=1, glr_mean=mean, glr_sigma=sigma, glr_threshold=6.9, velocity_deadband=0.02,
                **{f"whiten_{i}": v for i, v in enumerate(a, start=1)})


@pytest.mark.parametrize("name", ["drill_7mm_x", "drill_5mm_x", "idle_x", "long_drill_3mm_z"])
def test_detector_1_is_bit_equal_to_the_core(fmu, glr_parameters, name):
    """The whitened GLR bank in C: every output of every sample equals the Python core's, bit for bit."""
    sc, cur, pos = plant_trace(name, 2)
    params = {**sc.estimator_parameters(), **glr_parameters}
    ref = core_outputs(cur, pos, **params)
    got = fmu_outputs(run_estimator_fmu(fmu, cur, pos, parameters=params))
    assert got.tobytes() == ref.tobytes(), name
    assert np.abs(ref[:, 7]).max() > 3.0  # the statistic is live
    if name == "drill_7mm_x":
        assert ref[-1, 3] == 1.0          # and detects


@pytest.mark.parametrize("detector", [0, 1])
@pytest.mark.parametrize("name", ["drill_7mm_x", "long_drill_3mm_z"])
def test_the_adaptation_is_bit_equal_to_the_core(fmu, glr_parameters, name, detector):
    """adapt = 1 in C (FMI 2.0 and 3.0): every output of every sample, the learnt terms and model_health
    included, equals the Python core's on a plant whose viscous friction is 30 % above the model."""
    from ballscrew_axis import BallScrewAxis
    from ballscrew_axis.variables import DEFAULTS

    sc = PAPER_SCENARIOS[name].with_seed(3)
    plant_params = {**DEFAULTS, **sc.plant_parameters()}
    plant = BallScrewAxis(**{**plant_params, "damping": 1.3 * plant_params["damping"]})
    plant.reset()
    cur, pos = np.empty(sc.steps()), np.empty(sc.steps())
    for k in range(sc.steps()):
        cur[k], pos[k] = plant.current_ref, plant.position
        plant.step(False)
    params = {**sc.estimator_parameters(), **(glr_parameters if detector else {}), "adapt": 1, "adapt_time": 1.0}
    ref = core_outputs(cur, pos, **params)
    got = fmu_outputs(run_estimator_fmu(fmu, cur, pos, parameters=params))
    assert got.tobytes() == ref.tobytes(), name
    assert abs(ref[-1, 9] - 1.0) > 0.01  # it learnt (the damping ratio moved)


@pytest.mark.parametrize("detector", [0, 1])
def test_the_cutting_policy_is_bit_equal_to_the_core(fmu, glr_parameters, detector):
    """An 800 N cut with tooth harmonics and the 7 mm drill inside it, the NC's signal from the plant:
    level tracking, the pause after each change, detector 1's own threshold, all as the core."""
    from ballscrew_axis import BallScrewAxis

    from dobguard.bench.scenarios import cutting_scenario

    sc = cutting_scenario(800.0, "drill_7mm_x").with_seed(2)
    plant = BallScrewAxis(**sc.plant_parameters())
    cur, pos, cut = np.empty(sc.steps()), np.empty(sc.steps()), np.empty(sc.steps(), bool)
    for k in range(sc.steps()):
        cur[k], pos[k], cut[k] = plant.current_ref, plant.position, plant.cutting
        plant.step(False)
    assert cut.any() and not cut.all()
    params = {**sc.estimator_parameters(), **(glr_parameters if detector else {}), "cutting_settle": 0.01}
    ref = core_outputs(cur, pos, cutting=cut, **params)
    got = fmu_outputs(run_estimator_fmu(fmu, cur, pos, parameters=params, cutting=cut))
    assert got.tobytes() == ref.tobytes()
    assert ref[-1, 3] == 1.0  # the drill during the cut is detected


def test_detector_1_with_acknowledge_start_time_and_a_short_history(fmu, glr_parameters):
    cur, pos = collision_case()
    ack = np.zeros(cur.size, bool)
    ack[2500] = True
    params = {**glr_parameters, "whiten_3": 0.0, "whiten_16": 0.125, "glr_threshold": 4.0, "settle_time": 0.0}
    out = run_estimator_fmu(fmu, cur, pos, ack, parameters=params, start_time=0.75)
    assert fmu_outputs(out).tobytes() == core_outputs(cur, pos, ack, start_time=0.75, **params).tobytes()
    assert out["collision"][2100] and not out["collision"][2500]


def test_acknowledge_and_parameters_reach_the_model(fmu):
    cur, pos = collision_case()
    ack = np.zeros(cur.size, bool)
    ack[3000] = True
    params = dict(mass_total=300.0, damping=900.0, coulomb=150.0, cutoff=1200.0, threshold=250.0, consecutive=4,
                  sample_time=2.5e-4, gravity=1.0, mass_stage=80.0, settle_time=0.0013, velocity_deadband=1e-3)
    out = run_estimator_fmu(fmu, cur, pos, ack, parameters=params, start_time=1.5)
    assert fmu_outputs(out).tobytes() == core_outputs(cur, pos, ack, start_time=1.5, **params).tobytes()
    assert out["collision"][2100] and not out["collision"][3000]


@pytest.mark.parametrize("params", [
    dict(cutoff=8000.0),                                   # cutoff * h exactly 1: accepted
    dict(mass_stage=227.0, gravity=9.81),                  # stage mass equal to the total
    dict(threshold=0.0, threshold_lower=-1e-300, consecutive=1, settle_time=0.0),   # F_col^ == 0.0 at rest
    dict(threshold=1e-300, threshold_lower=0.0, consecutive=2, settle_time=0.0),
    dict(threshold=-1.0, threshold_lower=-2.0, consecutive=1, settle_time=0.0),     # trips at sample 0
])
def test_the_edges_the_core_accepts_give_the_cores_outputs(fmu, params):
    """Bounds that are allowed, a force exactly at a threshold, a detection at sample 0."""
    cur, pos = np.zeros(300), np.full(300, 0.25)
    cur[100:104] = 3.0
    ack = np.zeros(300, bool)
    ack[200] = True
    out = run_estimator_fmu(fmu, cur, pos, ack, parameters=params, start_time=0.5)
    assert fmu_outputs(out).tobytes() == core_outputs(cur, pos, ack, start_time=0.5, **params).tobytes()


def test_a_reset_instance_starts_counting_detections_from_zero(fmu):
    cur, pos = collision_case()
    first = run_estimator_fmu(fmu, cur, pos)          # detects the bump at 2000
    assert first["detection_count"][-1] > 0 and first["collision"][-1]
    again = run_estimator_fmu(fmu, np.zeros(300), np.full(300, 0.2))   # reset and re-initialized: at rest
    assert again["detection_count"].max() == 0 and not again["collision"].any()
    assert np.all(again["detection_time"] == -1.0)


def test_two_interleaved_instances_keep_their_own_state_and_messages(native_estimator, version):
    cur, pos = collision_case()
    a = FmuInstance(native_estimator[version], "a")
    b = FmuInstance(native_estimator[version], "b")
    try:
        a.initialize()
        b.initialize({"mass_total": 250.0, "threshold": 300.0})
        vr_in, vr_out = a.vr_array(["current_ref", "position"]), a.vr_array(["force_collision"])
        buf, out = (ctypes.c_double * 2)(), (ctypes.c_double * 1)()
        rows = {a: [], b: []}
        for k in range(cur.size):
            for inst, sign in ((a, 1.0), (b, -1.0)):
                buf[0], buf[1] = sign * cur[k], pos[k]
                inst.raw_set_real(inst.c, vr_in, 2, buf)
                assert inst.raw_do_step(inst.c, k * H, H, 1) == 0
                inst.raw_get_real(inst.c, vr_out, 1, out)
                rows[inst].append(out[0])
        assert np.array(rows[a]).tobytes() == core_outputs(cur, pos)[:, 1].tobytes()
        assert np.array(rows[b]).tobytes() == core_outputs(-cur, pos, mass_total=250.0, threshold=300.0)[:, 1].tobytes()
        # an error of b reaches b's logger only (FMPy's proxy has one global target)
        a.messages.clear()
        b.messages.clear()
        assert b.raw_do_step(b.c, 0.0, H, 1) == 3
        assert b.messages and not a.messages
    finally:
        a.close()
        b.close()


# ---------------------------------------------------------------- stepping
def _held_steps(inst, cur, pos, steps, t0=0.0):
    """doStep with the given step sizes, inputs changing only at communication points."""
    vr_in, vr_out = inst.vr_array(["current_ref", "position"]), inst.vr_array(["force_collision", "velocity"])
    buf, out = (ctypes.c_double * 2)(), (ctypes.c_double * 2)()
    t, rows = t0, []
    for k, step in enumerate(steps):
        buf[0], buf[1] = cur[k], pos[k]
        inst.raw_set_real(inst.c, vr_in, 2, buf)
        assert inst.raw_do_step(inst.c, t, step, 1) == 0, inst.messages
        t += step  # summed, as OMSimulator and fmusim do
        inst.raw_get_real(inst.c, vr_out, 2, out)
        rows.append(tuple(out))
    return np.array(rows), t


def core_host_steps(cur, pos, steps, t0=0.0, **params):
    """The oracle of a host's steps: CollisionEstimator.host_step with the layer's sample count,
    the time summed as in _held_steps; (force_collision, velocity) after each step."""
    core = CollisionEstimator(**params)
    core.reset(t0)
    h, t, rows, last = core.params.sample_time, t0, [], None
    for k, step in enumerate(steps):
        count, end = 0, t + step - 1e-6 * h
        while core.start_time + (core.sample_index + count) * h < end:
            count += 1
        out = core.host_step(t, step, count, float(cur[k]), float(pos[k]))
        last = out if out is not None else last
        rows.append((last[1], last[2]))
        t += step
    return np.array(rows)


@pytest.mark.parametrize("samples", [8, 3])
def test_a_step_of_several_samples_runs_them_with_inputs_held(fmu, samples):
    cur, pos = collision_case(n=400)
    fmu.initialize({"input_interpolation": 0}, start_time=0.25)
    got, _ = _held_steps(fmu, cur, pos, [samples * H] * cur.size, t0=0.25)
    held = core_outputs(np.repeat(cur, samples), np.repeat(pos, samples), start_time=0.25)
    assert got.tobytes() == held[samples - 1::samples, [1, 2]].tobytes()


@pytest.mark.parametrize("samples", [8, 3, 16])
def test_a_step_of_several_samples_interpolates_its_inputs_as_the_core(fmu, samples):
    """input_interpolation = 1 (the default): the core's host_step bit for bit, and not the held answer."""
    cur, pos = collision_case(n=400)
    fmu.initialize(start_time=0.25)
    got, _ = _held_steps(fmu, cur, pos, [samples * H] * cur.size, t0=0.25)
    assert got.tobytes() == core_host_steps(cur, pos, [samples * H] * cur.size, t0=0.25).tobytes()
    held = core_outputs(np.repeat(cur, samples), np.repeat(pos, samples), start_time=0.25)
    assert not np.array_equal(got, held[samples - 1::samples, [1, 2]])


def test_a_hosts_1ms_step_remainders_and_fractional_steps(fmu):
    cur, pos = collision_case(n=100)
    fmu.initialize()
    got, t = _held_steps(fmu, cur, pos, [1e-3] * cur.size)  # a host's 1 ms = 8 samples
    assert got.tobytes() == core_host_steps(cur, pos, [1e-3] * cur.size).tobytes()
    # a summed-time remainder runs no sample; half steps run one sample every other step
    vr = fmu.vr_array(["force_collision"])
    out = (ctypes.c_double * 1)()
    before = (fmu.raw_get_real(fmu.c, vr, 1, out), out[0])[1]
    assert fmu.raw_do_step(fmu.c, t, 2.45e-14, 1) == 0
    assert (fmu.raw_get_real(fmu.c, vr, 1, out), out[0])[1] == before
    t += 2.45e-14
    # [t, t + h/2) holds sample 800; half a sample is not a multiple: the warning, once
    assert fmu.raw_do_step(fmu.c, t, 0.5 * H, 1) == 1
    assert "is not a whole multiple of sample_time" in fmu.messages[-1]
    assert (fmu.raw_get_real(fmu.c, vr, 1, out), out[0])[1] != before
    value = out[0]
    assert fmu.raw_do_step(fmu.c, t + 0.5 * H, 0.5 * H, 1) == 0  # no sample in [t + h/2, t + h); said once
    assert (fmu.raw_get_real(fmu.c, vr, 1, out), out[0])[1] == value


def test_fmpy_simulate_with_its_defaults_runs_the_whole_experiment(native_estimator, version):
    res = simulate_fmu(str(native_estimator[version]), output=["force_collision", "collision"])
    assert res["time"][-1] == pytest.approx(0.1) and len(res) > 100
    res = simulate_fmu(str(native_estimator[version]), stop_time=0.7, output_interval=1e-3,
                       output=["force_collision"])
    assert res["time"][-1] == pytest.approx(0.7) and len(res) == 701


# ----------------------------------------------------------- error semantics
@pytest.mark.parametrize("params,name", [
    ({"mass_total": -1.0}, "mass_total"), ({"mass_total": 1e308}, "mass_total"),
    ({"torque_constant": 1e308}, "torque_constant"), ({"lead": 0.0}, "lead"), ({"cutoff": float("nan")}, "cutoff"),
    ({"consecutive": 0}, "consecutive"), ({"cutoff": 20000.0}, "cutoff"), ({"mass_stage": 500.0}, "mass_stage"),
    ({"threshold_lower": 500.0}, "threshold_lower"), ({"sample_time": float("inf")}, "sample_time"),
    # every check of the Python core, each by name (the C mutation run found these unchecked)
    ({"mass_stage": -1.0}, "mass_stage"), ({"damping": -1.0}, "damping"), ({"coulomb": -1.0}, "coulomb"),
    ({"velocity_deadband": -1e-3}, "velocity_deadband"), ({"settle_time": -0.001}, "settle_time"),
    ({"threshold_lower": 391.8}, "threshold_lower"), ({"cutoff": 8000.001}, "cutoff"),
    ({"torque_constant": 0.0}, "torque_constant"), ({"mass_total": 0.0}, "mass_total"),
    ({"sample_time": 0.0}, "sample_time"), ({"cutoff": 0.0}, "cutoff"),
])
def test_bad_parameters_are_an_error_at_initialization_naming_them(fmu, version, params, name):
    with pytest.raises(FmuError) as info:
        fmu.initialize(params)
    assert info.value.function == f"fmi{version}ExitInitializationMode" and info.value.status == 3
    assert f"CollisionEstimator not initialized: parameter '{name}'" in str(info.value)
    # the same first message as the Python core
    with pytest.raises(ValueError) as py:
        CollisionEstimator(**params)
    assert str(py.value).split(",")[0] in str(info.value)
    assert fmu.raw_do_step(fmu.c, 0.0, H, 1) == 3  # the instance is in the Error state
    assert "not allowed in state Error" in fmu.messages[-1]
    fmu.initialize()  # reset recovers it
    cur, pos = collision_case(n=100)
    assert run_estimator_fmu(fmu, cur, pos).size == 100


@pytest.mark.parametrize("name,value,what", [
    ("current_ref", np.nan, "is nan"), ("current_ref", np.inf, "is inf"), ("current_ref", -np.inf, "is -inf"),
    ("position", np.inf, "is inf"), ("position", -np.inf, "is -inf"),
    ("current_ref", 2e6, "is 2000000.0 A, beyond its range [-1000000.0, 1000000.0] A,"),
    ("position", -1.5e3, "is -1500.0 m, beyond its range [-1000.0, 1000.0] m,"),
])
def test_bad_inputs_are_an_error_and_nothing_computed_is_lost(fmu, version, name, value, what):
    cur, pos = collision_case(n=1000)
    (cur if name == "current_ref" else pos)[700] = value
    with pytest.raises(FmuError) as info:
        run_estimator_fmu(fmu, cur, pos)
    assert info.value.status == 3
    assert f"fmi{version}DoStep: input '{name}' {what} at t=0.0875 s" in str(info.value)
    ref = core_outputs(cur[:700], pos[:700])
    assert fmu_outputs(info.value.partial).tobytes() == ref.tobytes()
    assert fmu.get(["force_collision"])["force_collision"] == ref[-1, 1]  # outputs of the last good step
    cur[700] = pos[700] = 0.2
    assert run_estimator_fmu(fmu, cur, pos).size == 1000


def _raw(inst, name2, name3):
    return inst.fmu._functions[name2 if inst.fmi_version == 2 else name3]


def test_illegal_calls_are_errors_naming_the_variable(fmu, version):
    set_real = fmu.raw_set_real
    vr = lambda n: fmu.vr_array([n])  # noqa: E731
    one = (ctypes.c_double * 1)(1.0)
    # doStep before initialization
    assert fmu.raw_do_step(fmu.c, 0.0, H, 1) == 3 and "not allowed in state Instantiated" in fmu.messages[-1]
    fmu.initialize()
    cases = [
        (lambda: set_real(fmu.c, vr("mass_total"), 1, one), "'mass_total' is a fixed parameter"),
        (lambda: set_real(fmu.c, vr("force_collision"), 1, one), "'force_collision' is an output"),
        (lambda: set_real(fmu.c, (ctypes.c_uint * 1)(99), 1, one), "value reference 99 is not a variable"),
        (lambda: set_real(fmu.c, vr("acknowledge"), 1, one), "'acknowledge' (value reference 2) is a Boolean"),
        (lambda: fmu.raw_do_step(fmu.c, 0.5, H, 1), "t=0.5 s is not the FMU's time 0 s"),
        (lambda: fmu.raw_do_step(fmu.c, 0.0, float("nan"), 1), "time and step must be finite"),
        (lambda: fmu.raw_do_step(fmu.c, 0.0, 1e7 * H, 1), "more than 1000000 samples"),
    ]
    for call, message in cases:
        fmu.initialize()
        assert call() == 3, message
        assert message in fmu.messages[-1]
    # after terminate
    fmu.initialize()
    assert _raw(fmu, "fmi2Terminate", "fmi3Terminate")(fmu.c) == 0
    assert fmu.raw_do_step(fmu.c, 0.0, H, 1) == 3 and "not allowed in state Terminated" in fmu.messages[-1]


def test_a_wrong_token_is_refused_at_instantiation(fmu, version):
    wrong = b"{00000000-0000-0000-0000-000000000000}"
    f = fmu.fmu._functions
    if version == 2:
        c = f["fmi2Instantiate"](b"x", 1, wrong, b"", ctypes.byref(fmu._callbacks), False, True)
    else:
        from fmpy.fmi3 import fmi3IntermediateUpdateCallback

        c = f["fmi3InstantiateCoSimulation"](b"x", wrong, b"", False, True, False, False, None, 0, None,
                                             fmu._logger, fmi3IntermediateUpdateCallback())
    assert not c
    assert f"instantiation token {wrong.decode()} is not this FMU's" in fmu.messages[-1]


def test_log_messages_are_passed_as_arguments_not_formats(native_estimator, version):
    """A '%s%n' in a message (here, an unknown log category) reaches the host intact."""
    inst = FmuInstance(native_estimator[version], "fmt")
    try:
        cats = (ctypes.c_char_p * 1)(b"%s%n%s#")
        f = _raw(inst, "fmi2SetDebugLogging", "fmi3SetDebugLogging")
        assert f(inst.c, 1, 1, cats) == 3
        assert "unknown log category '%s%n%s##'" in inst.messages[-1]  # '#' doubled: the standards' escape
    finally:
        inst.close()


# -------------------------------------------------------------------- states
def _steps(inst, cur, pos, k0):
    vr_in, vr_out = inst.vr_array(["current_ref", "position"]), inst.vr_array(
        ["force_disturbance", "force_collision", "velocity", "detection_time"])
    vr_b, vr_i = inst.vr_array(["collision", "exceeding"]), inst.vr_array(["detection_count"])
    bi, bo, bb, bn = (ctypes.c_double * 2)(), (ctypes.c_double * 4)(), inst.bool_array(2), (ctypes.c_int * 1)()
    rows = []
    for k in range(cur.size):
        bi[0], bi[1] = cur[k], pos[k]
        inst.raw_set_real(inst.c, vr_in, 2, bi)
        assert inst.raw_do_step(inst.c, (k0 + k) * H, H, 1) == 0
        inst.raw_get_real(inst.c, vr_out, 4, bo)
        inst.raw_get_boolean(inst.c, vr_b, 2, bb)
        inst.raw_get_integer(inst.c, vr_i, 1, bn)
        rows.append((*bo, *bb, bn[0]))
    return np.array(rows, dtype=float)


def test_states_restore_every_output_in_this_and_another_instance(fmu, native_estimator, version):
    cur, pos = collision_case()
    k_snap = int(CollisionEstimator().run(cur, pos).detections[0]) - 1  # inside the exceedance run
    fmu.initialize()
    _steps(fmu, cur[:k_snap], pos[:k_snap], 0)
    get_state = fmu.fmu.getFMUstate if version == 2 else fmu.fmu.getFMUState
    set_state = fmu.fmu.setFMUstate if version == 2 else fmu.fmu.setFMUState
    serialize = fmu.fmu.serializeFMUstate if version == 2 else fmu.fmu.serializeFMUState
    state = get_state()
    blob = serialize(state)
    rest = _steps(fmu, cur[k_snap:], pos[k_snap:], k_snap)
    assert rest[:, 4].any()
    set_state(state)
    assert _steps(fmu, cur[k_snap:], pos[k_snap:], k_snap).tobytes() == rest.tobytes()
    other = FmuInstance(native_estimator[version], "other")
    try:
        other.initialize()
        deser = other.fmu.deSerializeFMUstate if version == 2 else other.fmu.deserializeFMUState
        (other.fmu.setFMUstate if version == 2 else other.fmu.setFMUState)(deser(blob))
        assert _steps(other, cur[k_snap:], pos[k_snap:], k_snap).tobytes() == rest.tobytes()
        # a flipped bit and a short blob are refused, naming why
        raw_deser = _raw(other, "fmi2DeSerializeFMUstate", "fmi3DeserializeFMUState")
        out = ctypes.c_void_p()
        bad = bytearray(blob)
        bad[100] ^= 4
        for data, why in ((bytes(bad), "checksum mismatch"), (blob[:-3], "bytes, this build's has")):
            buf = (raw_deser.argtypes[1]._type_ * len(data)).from_buffer_copy(data)
            other.initialize()
            assert raw_deser(other.c, buf, len(data), ctypes.byref(out)) == 3
            assert why in other.messages[-1]
    finally:
        other.close()
    # free NULLs the pointer; a second free of the old pointer is an error, not a crash
    free = _raw(fmu, "fmi2FreeFMUstate", "fmi3FreeFMUState")
    ptr = ctypes.c_void_p(state.value if hasattr(state, "value") else state)
    old = ctypes.c_void_p(ptr.value)
    assert free(fmu.c, ctypes.byref(ptr)) == 0 and ptr.value is None
    assert free(fmu.c, ctypes.byref(old)) == 3 and "not a live state" in fmu.messages[-1]


@pytest.mark.skipif(shutil.which("cmake") is None, reason="cmake is not installed")
def test_the_source_fmu_builds_with_fmpys_cmake_route_and_stays_bit_equal(native_estimator, version, tmp_path):
    """What a Windows or macOS user does: the binary removed, FMPy's build_platform_binary compiles sources/."""
    from fmpy import extract
    from fmpy.build import build_platform_binary

    from dobguard.fmi.fmubuild import write_zip

    unzipped = Path(extract(str(native_estimator[version]), unzipdir=str(tmp_path / "src")))
    shutil.rmtree(unzipped / "binaries")
    (tmp_path / "build").mkdir()
    build_platform_binary(str(unzipped), build_dir=str(tmp_path / "build"),
                          cmake_options={"CMAKE_C_FLAGS:STRING": "-ffp-contract=off"})
    files = {str(p.relative_to(unzipped)): p.read_bytes() for p in unzipped.rglob("*") if p.is_file()}
    assert any(name.startswith("binaries/") for name in files)
    rebuilt = write_zip(tmp_path / "CollisionEstimator.fmu", files, executable=("binaries/",))
    cur, pos = collision_case()
    inst = FmuInstance(rebuilt, "cmake")
    try:
        assert fmu_outputs(run_estimator_fmu(inst, cur, pos)).tobytes() == core_outputs(cur, pos).tobytes()
    finally:
        inst.close()


# ----------------------------------------------- the project's C host: no Python
def _compile_driver(fmu_path, dest, sanitize=False):
    exe, lib, _ = build_driver(fmu_path, dest, sanitize=sanitize)
    return exe, lib


def _clean_env():
    return runner_env(host_target())


def test_a_c_host_without_python_reproduces_the_core(native_estimator, version, tmp_path):
    exe, lib = _compile_driver(native_estimator[version], tmp_path)
    ldd = subprocess.run(["ldd", str(exe)], capture_output=True, text=True).stdout
    assert "python" not in ldd.lower()
    sc, cur, pos = plant_trace("drill_7mm_x", 1)
    (tmp_path / "in.bin").write_bytes(np.c_[cur, pos].tobytes())
    run = subprocess.run([str(exe), "trace", str(lib), str(version), str(tmp_path / "in.bin"),
                          str(tmp_path / "out.bin")], capture_output=True, text=True, env=_clean_env(), timeout=60)
    assert run.returncode == 0, run.stderr
    got = np.frombuffer((tmp_path / "out.bin").read_bytes()).reshape(-1, 7)
    ref = np.ascontiguousarray(core_outputs(cur, pos)[:, :7])  # the driver writes the first seven
    assert got.tobytes() == ref.tobytes()
    assert got[:, 3].any()  # the drill is detected, at the core's sample


def _params_file(path, params):
    """The driver's PARAMS file for start values (value references from the variable table)."""
    vr = {v.name: i for i, v in enumerate(VARIABLES)}
    by = {v.name: v for v in VARIABLES}
    path.write_text("".join(f"{'I' if by[k].type == 'Integer' else 'R'} {vr[k]} {float(v)!r}\n"
                            for k, v in params.items()))
    return path


@pytest.mark.skipif(shutil.which("valgrind") is None, reason="valgrind is not installed")
def test_valgrind_finds_no_invalid_access_and_no_leak(native_estimator, glr_parameters, tmp_path):
    exe, lib = _compile_driver(native_estimator[2], tmp_path)
    cur, pos = collision_case(n=2000)
    (tmp_path / "in.bin").write_bytes(np.c_[cur, pos].tobytes())
    glr = _params_file(tmp_path / "glr.txt", glr_parameters)
    for args in (["trace", str(lib), "2", str(tmp_path / "in.bin"), str(tmp_path / "out.bin")],
                 ["trace", str(lib), "2", str(tmp_path / "in.bin"), str(tmp_path / "out.bin"), str(glr)],
                 ["fuzz", str(lib), "2", "5", "20", "200"]):
        run = subprocess.run(["valgrind", "-q", "--error-exitcode=9", "--leak-check=full",
                              "--errors-for-leak-kinds=definite,indirect", str(exe), *args],
                             capture_output=True, text=True, env=_clean_env(), timeout=300)
        assert run.returncode == 0, run.stderr[-3000:]


FUZZ_SEEDS = int(os.environ.get("DOBGUARD_FUZZ_SEEDS", "4"))


@pytest.fixture(scope="module")
def asan_drivers(tmp_path_factory):
    out = {}
    for version in VERSIONS:
        dest = tmp_path_factory.mktemp(f"asan{version}")
        fmu = build_native("CollisionEstimator", version, dest, validate=False, extra_flags=SANITIZE,
                           dest=dest / "CollisionEstimator.fmu")
        out[version] = _compile_driver(fmu, dest, sanitize=True)
    return out


def test_detector_1_under_address_sanitizer_equals_the_core(asan_drivers, glr_parameters, version, tmp_path):
    """The GLR bank's ring buffers and filters, instrumented: no report, and the core's outputs."""
    exe, lib = asan_drivers[version]
    sc, cur, pos = plant_trace("drill_7mm_x", 3)
    params = {**sc.estimator_parameters(), **glr_parameters}
    (tmp_path / "in.bin").write_bytes(np.c_[cur, pos].tobytes())
    glr = _params_file(tmp_path / "glr.txt", {k: params[k] for k in glr_parameters})
    run = subprocess.run([str(exe), "trace", str(lib), str(version), str(tmp_path / "in.bin"),
                          str(tmp_path / "out.bin"), str(glr)], capture_output=True, text=True, env=_clean_env(),
                         timeout=120)
    assert run.returncode == 0, run.stderr[-3000:]
    got = np.frombuffer((tmp_path / "out.bin").read_bytes()).reshape(-1, 7)
    ref = np.ascontiguousarray(core_outputs(cur, pos, **params)[:, :7])
    assert got.tobytes() == ref.tobytes()
    assert got[:, 3].any()


@pytest.mark.parametrize("seed", range(1, FUZZ_SEEDS + 1))
def test_fuzz_the_fmi_layer_under_address_sanitizer(asan_drivers, version, seed):
    """500 random call sequences of 200 calls per seed, each batch in its own process: no crash,
    no hang, no sanitizer report, no leak, no non-finite output after OK, every status as the
    oracle of the standard's state machine expects (the driver checks and names the call)."""
    exe, lib = asan_drivers[version]
    nm = subprocess.run(["nm", "-D", str(lib)], capture_output=True, text=True).stdout
    assert "__asan" in nm  # really the instrumented build
    run = subprocess.run([str(exe), "fuzz", str(lib), str(version), str(seed), "500", "200"],
                         capture_output=True, text=True, env=_clean_env(), timeout=120)
    assert run.returncode == 0, run.stderr[-3000:]
    assert "all as the oracle expected" in run.stdout
    calls = int(run.stdout.split(" sequences, ")[1].split(" calls")[0])
    assert calls > 90_000
