"""BallScrewAxis.fmu through FMPy: model description, equality with the core, state,
profiles, errors, and the two FMUs together in one process."""

import ctypes
import xml.etree.ElementTree as ET
import zipfile

import numpy as np
import pytest
from fmpy.validation import validate_fmu

from ballscrew_axis import IMPACTS, VARIABLES, BallScrewAxis, load_profile
from collision_estimator import CollisionEstimator
from dobguard.fmi.builds import build
from dobguard.fmi.fmurun import (PLANT_OUTPUTS_BOOL, PLANT_OUTPUTS_REAL, FmuError, FmuInstance, run_estimator_fmu, run_plant_fmu)

H = 1.25e-4


@pytest.fixture()
def plant(plant_fmu):
    inst = FmuInstance(plant_fmu, "plant")
    yield inst
    inst.close()


def test_validate_fmu_has_no_problems(plant_fmu):
    assert validate_fmu(str(plant_fmu)) == []


def test_model_description(plant_fmu):
    with zipfile.ZipFile(plant_fmu) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
        names = z.namelist()
    units = {u.get("name") for u in root.find("UnitDefinitions")}
    svs = root.find("ModelVariables").findall("ScalarVariable")
    assert [sv.get("name") for sv in svs] == [v.name for v in VARIABLES]
    for sv, var in zip(svs, VARIABLES):
        assert sv.get("description")
        if sv.find("Real") is not None:
            assert sv.find("Real").get("unit") == var.unit and var.unit in units
    outputs = root.find("ModelStructure/Outputs").findall("Unknown")
    assert all(u.get("dependencies") == "" for u in outputs)
    initial = root.find("ModelStructure/InitialUnknowns").findall("Unknown")
    assert [u.get("index") for u in initial] == [u.get("index") for u in outputs]
    assert float(root.find("DefaultExperiment").get("stepSize")) == H
    assert "resources/ballscrew_axis/profiles/double_hit.csv" in names
    assert root.find("CoSimulation").get("canSerializeFMUstate") == "true"


def test_build_is_reproducible(plant_fmu, tmp_path):
    assert build("BallScrewAxis", tmp_path).read_bytes() == plant_fmu.read_bytes()


def test_fmu_equals_core_with_collision_and_stop(plant):
    n = int(0.5 / H)
    stop = np.zeros(n, bool)
    stop[3700:] = True
    params = dict(IMPACTS["drill_7mm_x"], seed=3)
    out = run_plant_fmu(plant, n, params, stop)
    core = BallScrewAxis(**params).simulate(n, stop)
    for name in core:
        np.testing.assert_array_equal(out[name], core[name], err_msg=name)
    assert out["tool_broken"][-1] and out["stopped"][-1]


def test_initial_outputs_hold_the_axis(plant):
    """After initialization a vertical axis already holds its weight (initial = calculated)."""
    out = run_plant_fmu(plant, 0, {"gravity": 9.80665, "mass_stage": 175.0})
    assert out["current_ref"][0] == pytest.approx(175.0 * 9.80665 * 0.016 / (2 * np.pi * 0.8), rel=1e-12)


def test_state_save_restore_mid_contact(plant, plant_fmu):
    """Every output (Reals and Booleans) after a restore equals the uninterrupted run, in this
    instance and in a fresh one that deserializes the state."""
    params = dict(IMPACTS["drill_7mm_x"])
    plant.initialize(params)

    def steps(inst, k0, n):
        vr_r, vr_b = inst.vr_array(PLANT_OUTPUTS_REAL), inst.vr_array(PLANT_OUTPUTS_BOOL)
        buf_r, buf_b = (ctypes.c_double * len(PLANT_OUTPUTS_REAL))(), inst.bool_array(len(PLANT_OUTPUTS_BOOL))
        rows = []
        for k in range(k0, k0 + n):
            inst.check(inst.raw_do_step(inst.c, k * H, H, 1), "fmi2DoStep")
            inst.raw_get_real(inst.c, vr_r, len(PLANT_OUTPUTS_REAL), buf_r)
            inst.raw_get_boolean(inst.c, vr_b, len(PLANT_OUTPUTS_BOOL), buf_b)
            rows.append((*buf_r, *[float(b) for b in buf_b]))
        return np.array(rows)
    k_snap = int(0.46 / H)
    steps(plant, 0, k_snap)
    assert plant.get(["contact"])["contact"]
    state = plant.fmu.getFMUstate()
    blob = plant.fmu.serializeFMUstate(state)
    rest = steps(plant, k_snap, 300)
    assert rest[:, len(PLANT_OUTPUTS_REAL) + PLANT_OUTPUTS_BOOL.index("tool_broken")].any()  # the break is in it
    plant.fmu.setFMUstate(state)
    assert steps(plant, k_snap, 300).tobytes() == rest.tobytes()
    other = FmuInstance(plant_fmu, "other")
    try:
        other.initialize(params)
        other.fmu.setFMUstate(other.fmu.deSerializeFMUstate(blob))
        assert steps(other, k_snap, 300).tobytes() == rest.tobytes()
    finally:
        other.close()


def test_packed_and_user_profiles_are_followed(plant, tmp_path):
    n = int(0.12 / H)
    out = run_plant_fmu(plant, n, {"impact_type": 5, "impact_table": "double_hit.csv", "impact_onset": 0.1,
                                   "noise_force_std": 0.0})
    times, forces = load_profile("double_hit.csv")
    np.testing.assert_allclose(out["force_collision_true"], np.interp(out["time"] - 0.1, times, forces, 0, 0),
                               atol=1e-9)
    user = tmp_path / "mine.csv"
    user.write_text("t,F\n0,0\n0.002,300\n0.004,0\n")
    out = run_plant_fmu(plant, n, {"impact_type": 5, "impact_table": str(user), "impact_onset": 0.05})
    assert out["force_collision_true"].max() == pytest.approx(300.0, abs=1e-6)


def test_malformed_profile_is_an_fmi_error_naming_file_and_line(plant, tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("time,force\n0,0\n0.001,x\n")
    with pytest.raises(FmuError, match=r"bad.csv:3: non-numeric cell"):
        run_plant_fmu(plant, 10, {"impact_type": 5, "impact_table": str(bad)})
    with pytest.raises(FmuError, match=r"impact_table: file not found: 'missing.csv'"):
        run_plant_fmu(plant, 10, {"impact_type": 5, "impact_table": "missing.csv"})
    assert plant.raw_do_step(plant.c, 0.0, H, 1) == 2  # refuses to step
    assert run_plant_fmu(plant, 10).size == 11  # reset recovers


@pytest.mark.parametrize("params,name", [({"mass_stage": -5.0}, "mass_stage"), ({"feed_rate": 2.0}, "feed_rate"),
                                         ({"substeps": 0}, "substeps"), ({"damping": float("nan")}, "damping")])
def test_bad_parameters_named(plant, params, name):
    with pytest.raises(FmuError, match=rf"BallScrewAxis not initialized: parameter '{name}'"):
        plant.initialize(params)


def test_steps_of_several_samples_equal_single_samples(plant):
    """A host's 1 ms step runs 8 samples; a summed-time remainder (~1e-14 s) runs none."""
    params = dict(IMPACTS["drill_7mm_x"])
    n = 1600
    ref = run_plant_fmu(plant, n, params)
    plant.initialize(params)
    vr = plant.vr_array(["position", "current_ref"])
    buf = (ctypes.c_double * 2)()
    t, rows = 0.0, []
    for k in range(n // 8):
        assert plant.raw_do_step(plant.c, t, 8 * H, 1) == 0, plant.messages
        t += 8 * H  # summed, as OMSimulator does
        plant.raw_get_real(plant.c, vr, 2, buf)
        rows.append(tuple(buf))
    np.testing.assert_array_equal(np.array(rows), np.c_[ref["position"], ref["current_ref"]][8::8])
    assert plant.raw_do_step(plant.c, t, 2.45e-14, 1) == 0
    plant.raw_get_real(plant.c, vr, 2, buf)
    assert tuple(buf) == rows[-1]
    assert plant.raw_do_step(plant.c, t + 2.45e-14, 0.5 * H, 1) == 0  # half a step: sample 1600
    plant.raw_get_real(plant.c, vr, 2, buf)
    assert tuple(buf) != rows[-1]


def test_both_fmus_in_one_process(plant, estimator_fmu):
    """Unique bundled names: the estimator FMU on the plant FMU's outputs equals core on core."""
    n = int(0.5 / H)
    params = dict(IMPACTS["drill_7mm_x"])
    p_out = run_plant_fmu(plant, n, params)
    est = FmuInstance(estimator_fmu, "est")
    try:
        e_out = run_estimator_fmu(est, p_out["current_ref"], p_out["position"])
    finally:
        est.close()
    core = BallScrewAxis(**params).simulate(n)
    ref = CollisionEstimator().run(core["current_ref"], core["position"])
    np.testing.assert_array_equal(e_out["force_collision"], ref.force_collision)
    assert e_out["collision"][-1]
