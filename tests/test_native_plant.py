"""The native BallScrewAxis (C, FMI 2.0 and 3.0) against its Python core as the oracle, bit for bit:
every paper scenario and several seeds (the noise generator is a twin of random.Random), every
feature of the plant, the impact table in C with the core's messages, multi-sample steps, errors,
FMU states, and the C core under AddressSanitizer."""

import ctypes
import os
import random
import subprocess
import sys
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy.validation import validate_fmu

from ballscrew_axis import BallScrewAxis
from ballscrew_axis.core import MAX_TABLE_ROWS, PROFILES_DIR, ParameterError, ProfileError
from dobguard.fmi.fmurun import PLANT_OUTPUTS_BOOL, PLANT_OUTPUTS_REAL, FmuError, FmuInstance, run_plant_fmu
from dobguard.fmi.nativebuild import SANITIZE, build_native
from dobguard.bench.scenarios import PAPER_SCENARIOS

H = 1.25e-4
VERSIONS = (2, 3)
OUTPUTS = PLANT_OUTPUTS_REAL + PLANT_OUTPUTS_BOOL


@pytest.fixture(params=VERSIONS, ids=("fmi2", "fmi3"))
def version(request):
    return request.param


@pytest.fixture()
def fmu(native_plant, version):
    inst = FmuInstance(native_plant[version], f"plant{version}")
    yield inst
    inst.close()


def core_rows(n, stop=None, **params):
    """The core's per-sample step (what the FMUs run): row 0 after reset, then one row per sample."""
    ax = BallScrewAxis(**params)
    r = ax.simulate(n, stop)
    return np.column_stack([np.asarray(r[k], dtype=float) for k in ("time",) + OUTPUTS])


def fmu_rows(out):
    return np.column_stack([np.asarray(out[k], dtype=float) for k in ("time",) + OUTPUTS])


def assert_bit_equal(got, ref):
    if got.tobytes() != ref.tobytes():
        row, col = np.argwhere(~((got == ref) | (np.isnan(got) & np.isnan(ref))) | (np.signbit(got) != np.signbit(ref)))[0]
        raise AssertionError(f"first difference at sample {row}, {(('time',) + OUTPUTS)[col]}: "
                             f"{got[row, col]!r} vs core {ref[row, col]!r}")


# ------------------------------------------------------------------ the FMU itself
def test_validate_fmu_has_no_problems(native_plant, version):
    assert validate_fmu(str(native_plant[version])) == []


def test_model_description_declares_the_table_with_its_string_and_ranges(native_plant, version):
    with zipfile.ZipFile(native_plant[version]) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
        names = z.namelist()
    assert "resources/profiles/double_hit.csv" in names  # bare impact_table names resolve inside the FMU
    assert any(n.startswith("sources/") and n.endswith("core.c") for n in names)
    if version == 2:
        sv = {v.get("name"): v for v in root.iter("ScalarVariable")}
        table = sv["impact_table"].find("String")
        assert table is not None and table.get("start") == ""
        jerk = sv["jerk"].find("Real")
        assert (jerk.get("unit"), jerk.get("min"), jerk.get("max")) == ("m/s3", "0.01", "10000000.0")
        assert sv["position"].get("initial") == "calculated" and sv["position"].find("Real").get("start") is None
    else:
        table = next(v for v in root.find("ModelVariables") if v.get("name") == "impact_table")
        assert table.tag == "String" and table.find("Start").get("value") == ""
        assert root.find("CoSimulation").get("fixedInternalStepSize") == "0.000125"


# ------------------------------------------------------------------ bit equality
@pytest.mark.parametrize("name", list(PAPER_SCENARIOS))
def test_bit_equal_to_the_core_on_every_paper_scenario_and_seed(fmu, name):
    for seed in (1, 2, 3):
        params = PAPER_SCENARIOS[name].with_seed(seed).plant_parameters()
        n = PAPER_SCENARIOS[name].steps()
        assert_bit_equal(fmu_rows(run_plant_fmu(fmu, n, params)), core_rows(n, **params))


FEATURES = {
    "two_mass_reciprocating": dict(two_mass=True, substeps=8, reciprocate=True, end_position=0.02,
                                   return_feed_rate=0.4, dwell_time=0.01, feed_rate=0.5),
    "short_move_lowered_peak": dict(end_position=0.003, jerk=2000.0),
    "negative_move_gravity_z": dict(preset="z", end_position=-0.05, seed=-12345),
    "half_sine": dict(impact_type=1, impact_onset=0.05, impact_peak=800.0),
    "triangle": dict(impact_type=2, impact_onset=0.05, impact_peak=-600.0),
    "trapezoid": dict(impact_type=3, impact_onset=0.05, impact_rise=0.0005),
    "step": dict(impact_type=4, impact_onset=0.05),
    "table_in_resources": dict(impact_type=5, impact_table="double_hit.csv", impact_onset=0.05),
    "axial_buckling_second_hit": dict(impact_type=6, tool_loading=1, contact_position=0.01, tool_yield_travel=5e-4,
                                      second_hit_gap=1e-3, tool_diameter=0.003, tool_overhang=0.08),
    "tool_negative_side": dict(impact_type=6, contact_side=-1, start_position=0.05, end_position=0.0,
                               contact_position=0.03, seed=2 ** 31 - 1),
    "obstacle_two_mass": dict(impact_type=7, contact_position=0.02, two_mass=True, substeps=8),
    "cutting_load": dict(cutting_mean=150.0, cutting_amplitude=60.0, cutting_start=0.02, cutting_end=0.06),
    "saturation_no_feedforward": dict(current_limit=5.0, feedforward=0.0, seed=0),
    "no_noise_no_ripple": dict(noise_force_std=0.0, ripple_amplitude=0.0, coulomb=0.0, stiction=0.0),
    "damping_drift_two_mass": dict(damping_rate=2000.0, two_mass=True, substeps=8),
    "damping_drift_to_zero": dict(damping_rate=-20000.0),
}


@pytest.mark.parametrize("case", list(FEATURES))
def test_bit_equal_on_every_feature(native_plant, version, case):
    params = dict(FEATURES[case])
    preset = params.pop("preset", None)
    from ballscrew_axis.presets import preset_parameters

    params = {**preset_parameters(preset, None), **params}
    n = 800
    ref = core_rows(n, **params)
    with FmuInstance(native_plant[version], "f") as inst:
        got = fmu_rows(run_plant_fmu(inst, n, params))
    assert_bit_equal(got, ref)


@pytest.mark.parametrize("stop_params", [dict(stop_category=1), dict(stop_category=2, stop_deceleration=3.0),
                                         dict(stop_category=1, preset="z", end_position=-0.05),
                                         # 8 bits: samples with no count while braking (the brake's end)
                                         dict(stop_category=2, stop_deceleration=10.0, encoder_bits=8)])
def test_stop_reaction_bit_equal_with_its_categories(native_plant, version, stop_params):
    from ballscrew_axis.presets import preset_parameters

    params = dict(stop_params)
    params = {**preset_parameters(params.pop("preset", None), None), **params, "stop_enabled": True}
    n = 1200
    stop = np.zeros(n, bool)
    stop[500:] = True  # braking mid-move, then holding
    stop[900:950] = False  # a second edge while stopped changes nothing
    ref = core_rows(n, stop, **params)
    with FmuInstance(native_plant[version], "s") as inst:
        got = fmu_rows(run_plant_fmu(inst, n, params, stop=stop))
    assert_bit_equal(got, ref)
    assert got[-1, 1 + OUTPUTS.index("stopped")] == 1.0


@pytest.mark.parametrize("seed", [0, -1, 2 ** 31 - 1, -2 ** 31])
def test_noise_seed_extremes_bit_equal(native_plant, seed):
    params = dict(seed=seed, move_start=0.0)
    ref = core_rows(600, **params)
    with FmuInstance(native_plant[2], "seed") as inst:
        got = fmu_rows(run_plant_fmu(inst, 600, params))
    assert_bit_equal(got, ref)
    assert np.ptp(ref[:, 1]) > 0.0  # the noise moved the current


def test_a_hosts_1ms_step_runs_8_samples(fmu):
    params = PAPER_SCENARIOS["drill_7mm_x"].plant_parameters()
    ref = core_rows(4400, **params)
    fmu.initialize(params)
    vr = fmu.vr_array(PLANT_OUTPUTS_REAL)
    buf = (ctypes.c_double * len(PLANT_OUTPUTS_REAL))()
    for k in range(550):
        assert fmu.raw_do_step(fmu.c, k * 1e-3, 1e-3, 1) == 0
        fmu.raw_get_real(fmu.c, vr, len(PLANT_OUTPUTS_REAL), buf)
        assert np.array(buf).tobytes() == ref[8 * (k + 1), 1:1 + len(PLANT_OUTPUTS_REAL)].tobytes(), k


def test_fmpy_simulate_with_its_defaults_runs_the_default_experiment(native_plant, version):
    """`fmpy simulate BallScrewAxis.fmu`: FMPy's 1 ms output interval, 8 samples a step, the core's rows."""
    from fmpy import simulate_fmu

    res = simulate_fmu(str(native_plant[version]))
    ref = core_rows(5600)
    assert res["time"][-1] == pytest.approx(0.7)
    k = np.rint(res["time"] / H).astype(int)
    for name in ("position", "current_ref", "velocity_true"):
        assert np.array_equal(res[name], ref[k, 1 + OUTPUTS.index(name)]), name


# ------------------------------------------------------------------ errors
@pytest.mark.parametrize("params", [
    {"mass_stage": 0.0}, {"jerk": float("nan")}, {"spindle_speed": 0.0}, {"stiction": 50.0},
    {"impact_type": 9}, {"encoder_bits": 40}, {"two_mass": True, "substeps": 1, "coupling_stiffness": 1e10},
    {"gravity": 9.81, "mass_stage": 2000.0, "screw_inertia": 1e-3}, {"impact_type": 5},
    {"end_position": 1e-300}, {"return_feed_rate": 1e-300}, {"noise_bandwidth": 5000.0},
    {"impact_type": 3, "impact_rise": 0.002}, {"feed_rate": 1.0}, {"impact_type": 7, "obstacle_stiffness": 1e12},
    {"tool_modulus": 1e14}, {"substeps": 0}, {"seed": 5, "teeth": 0}, {"sample_time": float("inf")},
    # found by mutating the C twin: each bound by name
    {"return_feed_rate": 50.0 / 60.0 * (1 + 2e-9)}, {"ripple_amplitude": 89.3}, {"impact_type": 3, "impact_rise": 0.0},
    {"impact_type": 1, "impact_duration": 0.0}, {"gravity": 9.81, "mass_stage": 1121.0, "screw_inertia": 1e-3},
])
def test_bad_parameters_give_the_cores_message_at_initialization(fmu, version, params):
    with pytest.raises((ParameterError, ProfileError)) as py:
        BallScrewAxis(**params)
    with pytest.raises(FmuError) as info:
        fmu.initialize(params)
    assert info.value.function == f"fmi{version}ExitInitializationMode" and info.value.status == 3
    assert f"BallScrewAxis not initialized: {py.value}" in str(info.value)
    assert fmu.raw_do_step(fmu.c, 0.0, H, 1) == 3  # the instance is in the Error state
    fmu.initialize()  # reset recovers it
    assert run_plant_fmu(fmu, 10).size == 11


TABLES = [
    "time,force\n0,0\n0.001,abc\n",
    "time,force\n0,0\n0.001,5\n0.0005,2\n",
    "time,force\n0,0\n0.001,5\n0.001,2\n",  # a repeated time stamp: a division by zero if accepted
    "time\n0\n",
    "",
    "t,f,g\n0,0\n",
    "time,force\n0,0\n0.001,5,7\n",
    "time,force\n0,0\n0.001,nan\n",
    "time,force\n0,0\n0.001,-Infinity\n",
    "time,force\n0,0\n0.001,-inf\n",
    "time,force\n0,0\n0.001,inf\n",
    "time,force\n0,0\n0.001,1_\n",
    "time,force\n0,0\n0.001,1_000\n0.002,_1\n",
    "time,force\n0,0\n0.001,1_000\n0.002,0\n",
    "time,force\n0,0\n0.001,1e999\n",
    "time,force\n0,0\n",
    "time,force\n0,0\n0x10,1\n",
    "time,force\n0,0\n0.001,5 junk\n",
    "time,force\n0,0\n0.001,'5'\n",
    "time,force\n0,0\n0.001,1__0\n",
    "time,force\n0,0\n\n  ,  \n0.002,1_0\n",
    'time,force\r\n0,0\r\n" 0.001 ",".5e3"\r\n0.003,0\r\n',
    "time,force\n" + "".join(f"{k * 1e-4!r},1\n" for k in range(MAX_TABLE_ROWS + 1)),
]


@pytest.mark.parametrize("content", TABLES, ids=range(len(TABLES)))
def test_the_impact_table_reads_like_the_core_with_its_messages(native_plant, tmp_path, content):
    """Every file the core accepts gives the same forces; every file it refuses, the same message."""
    path = tmp_path / "table.csv"
    path.write_bytes(content.encode())
    params = dict(impact_type=5, impact_table=str(path), impact_onset=0.001)
    try:
        ref = core_rows(60, **params)
    except ProfileError as exc:
        ref, message = None, str(exc)
    with FmuInstance(native_plant[2], "t") as inst:
        if ref is None:
            with pytest.raises(FmuError) as info:
                inst.initialize(params)
            assert f"BallScrewAxis not initialized: {message}" in str(info.value)
        else:
            assert_bit_equal(fmu_rows(run_plant_fmu(inst, 60, params)), ref)
            assert np.any(ref[:, 1 + OUTPUTS.index("force_collision_true")] != 0.0)


def test_a_missing_table_names_where_it_looked(fmu):
    with pytest.raises(FmuError) as info:
        fmu.initialize(dict(impact_type=5, impact_table="no_such.csv"))
    text = str(info.value)
    assert "impact_table: file not found: 'no_such.csv' (looked in: " in text
    assert "resources/no_such.csv, " in text and "resources/profiles/no_such.csv, no_such.csv)" in text


def test_a_table_path_with_folders_is_taken_as_given(fmu):
    with pytest.raises(FmuError) as info:
        fmu.initialize(dict(impact_type=5, impact_table="sub/none.csv"))
    assert "impact_table: file not found: 'sub/none.csv' (looked in: sub/none.csv)" in str(info.value)


@pytest.mark.parametrize("params", [{"return_feed_rate": 50.0 / 60.0 * (1 + 1e-9)}, {"noise_bandwidth": 3999.0},
                                    {"impact_type": 2, "impact_duration": 1e-4}])
def test_the_bounds_themselves_are_accepted_and_run_like_the_core(fmu, params):
    assert_bit_equal(fmu_rows(run_plant_fmu(fmu, 40, params)), core_rows(40, **params))


def test_the_string_parameter_is_checked_and_fixed_after_initialization(fmu, version):
    fmu.initialize()
    assert fmu.get(["impact_table"])["impact_table"] in ("", b"")
    vr = fmu.vr_array(["impact_table"])
    value = (ctypes.c_char_p * 1)(b"x.csv")
    set_string = fmu.fmu._functions["fmi2SetString" if version == 2 else "fmi3SetString"]
    args = (fmu.c, vr, 1, value) if version == 2 else (fmu.c, vr, 1, value, 1)
    assert set_string(*args) == 3
    assert "'impact_table' is a fixed parameter" in fmu.messages[-1]
    fmu.fmu.reset()
    long = (ctypes.c_char_p * 1)(b"a" * 1024)
    args = (fmu.c, vr, 1, long) if version == 2 else (fmu.c, vr, 1, long, 1)
    assert set_string(*args) == 3
    assert "'impact_table': 1024 bytes, longer than the 1023 this FMU holds" in fmu.messages[-1]
    fmu.initialize()
    vr_stop = fmu.vr_array(["stop"])
    args = (fmu.c, vr_stop, 1, value) if version == 2 else (fmu.c, vr_stop, 1, value, 1)
    assert set_string(*args) == 3
    assert "'stop' (value reference 0) is a Boolean, not a String" in fmu.messages[-1]


# ------------------------------------------------------------------ states
def test_states_carry_the_table_and_the_tool_into_another_instance(native_plant, version, tmp_path):
    params = dict(impact_type=5, impact_table=str(Path(PROFILES_DIR) / "double_hit.csv"), impact_onset=0.002,
                  seed=7)
    n, k_snap = 200, 20  # the snapshot before the table acts
    ref = core_rows(n, **params)
    a = FmuInstance(native_plant[version], "a")
    b = FmuInstance(native_plant[version], "b")
    try:
        run_plant_fmu(a, k_snap, params)
        get_state = a.fmu.getFMUstate if version == 2 else a.fmu.getFMUState
        serialize = a.fmu.serializeFMUstate if version == 2 else a.fmu.serializeFMUState
        blob = serialize(get_state())
        b.initialize()  # no table configured in b: the state brings it
        deser = b.fmu.deSerializeFMUstate if version == 2 else b.fmu.deserializeFMUState
        (b.fmu.setFMUstate if version == 2 else b.fmu.setFMUState)(deser(blob))
        vr = b.vr_array(PLANT_OUTPUTS_REAL)
        buf = (ctypes.c_double * len(PLANT_OUTPUTS_REAL))()
        for k in range(k_snap, n):
            assert b.raw_do_step(b.c, k * H, H, 1) == 0
            b.raw_get_real(b.c, vr, len(PLANT_OUTPUTS_REAL), buf)
            assert np.array(buf).tobytes() == ref[k + 1, 1:1 + len(PLANT_OUTPUTS_REAL)].tobytes(), k
        assert np.any(ref[k_snap:, 1 + OUTPUTS.index("force_collision_true")] != 0.0)
    finally:
        a.close()
        b.close()


# ------------------------------------------------------------------ memory safety
ASAN_SCRIPT = r"""
import sys, numpy as np
from dobguard.fmi.fmurun import FmuInstance, run_plant_fmu
from dobguard.bench.scenarios import PAPER_SCENARIOS
path, tables = sys.argv[1], sys.argv[2:]
inst = FmuInstance(path, "asan")
for name, sc in PAPER_SCENARIOS.items():
    run_plant_fmu(inst, 400, sc.plant_parameters())
for t in tables:
    try:
        run_plant_fmu(inst, 50, dict(impact_type=5, impact_table=t))
    except Exception as exc:
        assert "not initialized" in str(exc), exc
# The layer's String calls with random values, lengths around the bound, NULLs and bad references,
# then states of a run with its table: get, serialize, corrupt, deserialize, set, free.
import ctypes, random
f = inst.fmu._functions
rng = random.Random(3)
vr_table = inst.variables["impact_table"].vr
for k in range(3000):
    inst.fmu.reset()
    n = rng.choice([0, 1, 255, 1022, 1023, 1024, 1025, 4000])
    value = bytes(rng.randrange(1, 256) for _ in range(n))
    vrs = (ctypes.c_uint * 2)(vr_table, rng.choice([vr_table, 0, 5, 99999]))
    vals = (ctypes.c_char_p * 2)(value, None if rng.random() < 0.1 else b"x.csv")
    status = f["fmi2SetString"](inst.c, vrs, rng.choice([0, 1, 2]), vals)
    assert status in (0, 3), status
    out = (ctypes.c_char_p * 2)()
    status = f["fmi2GetString"](inst.c, vrs, rng.choice([1, 2]), out)
    assert status in (0, 3), status
inst.fmu.reset()
params = dict(impact_type=5, impact_table="double_hit.csv", impact_onset=0.001)
run_plant_fmu(inst, 20, params)
for k in range(200):
    state = inst.fmu.getFMUstate()
    blob = bytearray(inst.fmu.serializeFMUstate(state))
    if k % 2:
        blob[rng.randrange(len(blob))] ^= 1 << rng.randrange(8)
    buf = (ctypes.c_char * len(blob)).from_buffer_copy(bytes(blob))
    other = ctypes.c_void_p()
    truncated = k % 3 == 2
    status = f["fmi2DeSerializeFMUstate"](inst.c, buf, len(blob) - truncated, ctypes.byref(other))
    assert status == (3 if k % 2 or truncated else 0), (k, status)  # a flipped bit or a short blob: refused
    if status == 0:
        assert f["fmi2SetFMUstate"](inst.c, other) == 0
        f["fmi2FreeFMUstate"](inst.c, ctypes.byref(other))
    inst.fmu.reset()
    run_plant_fmu(inst, 5, params)
    inst.fmu.freeFMUstate(state)
inst.close()
print("asan run done")
"""


def test_the_plant_core_and_its_table_reader_under_address_sanitizer(tmp_path):
    """The instrumented plant in a Python host (libasan preloaded): scenarios; every table above plus
    random bytes, long lines and cells; 3000 random String sets and gets around the 1023-byte bound
    with NULLs and bad references; 200 state round trips with the table, half of them corrupted."""
    libasan = subprocess.run(["gcc", "-print-file-name=libasan.so"], capture_output=True, text=True).stdout.strip()
    if not os.path.isfile(libasan):
        pytest.skip("libasan is not installed")
    fmu = build_native("BallScrewAxis", 2, tmp_path, validate=False, extra_flags=SANITIZE,
                       dest=tmp_path / "BallScrewAxis.fmu")
    with zipfile.ZipFile(fmu) as z:
        lib = next(n for n in z.namelist() if n.endswith(".so"))
        z.extract(lib, tmp_path / "x")
    assert "__asan" in subprocess.run(["nm", "-D", str(tmp_path / "x" / lib)], capture_output=True, text=True).stdout
    rng = np.random.default_rng(5)
    files = []
    extra = [rng.integers(0, 256, 3000, dtype=np.uint8).tobytes(), b"time,force\n" + b"1" * 9000 + b",1\n",
             b"time,force\n0,0\n" + b"9" * 300 + b",1\n", b'"' * 5000, b",\n" * 3000, b"time,force\n0,\x00\n"]
    for i, data in enumerate([t.encode() for t in TABLES] + extra):
        f = tmp_path / f"t{i}.csv"
        f.write_bytes(data)
        files.append(str(f))
    env = {**os.environ, "LD_PRELOAD": libasan, "ASAN_OPTIONS": "detect_leaks=0:abort_on_error=1",
           "UBSAN_OPTIONS": "halt_on_error=1"}
    run = subprocess.run([sys.executable, "-c", ASAN_SCRIPT, str(fmu), *files], capture_output=True, text=True,
                         env=env, timeout=600)
    assert run.returncode == 0, run.stderr[-3000:]
    assert "asan run done" in run.stdout
    assert "runtime error" not in run.stderr
