"""A saved FMU state is untrusted input: every field is checked when a state is restored.

The native FMUs (both models, FMI 2.0 and 3.0) refuse a forged field, in a serialized state with
its checksum resealed and in a held state's memory, with an Error naming it and the instance
unchanged; the Python cores' set_state refuse the same field with the same words (the cores stay
the oracle); and the project's fuzz driver, instrumented with AddressSanitizer and UBSan, plays the
plant's random call sequences with forged states among them."""
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

from ballscrew_axis import BallScrewAxis
from ballscrew_axis.errors import StateError as PlantStateError
from collision_estimator import CollisionEstimator, StateError
from dobguard.fmi.nativebuild import SANITIZE, build_native, host_target

from conftest import native_or_skip

sys.path.insert(0, str(Path(__file__).parent / "native"))
from cross import build_driver, runner_env  # noqa: E402

PROFILES = Path(__file__).resolve().parent.parent / "plant_models" / "ballscrew_axis" / "profiles"
STEPS = 50
FUZZ_SEEDS = int(os.environ.get("DOBGUARD_FUZZ_SEEDS", "2"))

# (forged C field, the message after "refused: ", the Python core's key and value, or None where
# only the C state holds the field).  The estimator after 50 samples at rest, the plant after 50
# samples with impact_type 5 (a table from its resources) in use.
ESTIMATOR_CASES = [
    ("ms.n=-5", "sample_index = -5 is outside [0, 9007199254740992]", ("sample_index", -5)),
    ("ms.n=-1000000000000000000", "sample_index = -1000000000000000000 is outside [0, 9007199254740992]",
     ("sample_index", -10 ** 18)),
    ("ms.primed=3", "primed = 3 is outside [0, 1]", ("primed", 3)),
    ("ms.s1=nan", "s1 = nan is not finite", ("s1", math.nan)),
    ("ms.sv=inf", "sv = inf is not finite", ("sv", math.inf)),
    ("ms.s2=-inf", "s2 = -inf is not finite", ("s2", -math.inf)),
    ("ms.z_prev=nan", "z_prev = nan is not finite", ("z_prev", math.nan)),
    ("ms.run_up=-1", "run_up = -1 is outside [0, 50]", ("run_up", -1)),
    ("ms.run_lo=51", "run_lo = 51 is outside [0, 50]", ("run_lo", 51)),
    ("ms.latched=2", "latched = 2 is outside [0, 1]", ("latched", 2)),
    ("ms.detection_index=7", "detection_index = 7 is outside [-1, -1]", ("detection_index", 7)),
    ("ms.detection_count=51", "detection_count = 51 is outside [0, 50]", ("detection_count", 51)),
    ("ms.start_time=inf", "start_time = inf is not finite", ("start_time", math.inf)),
    ("ms.hx[3]=nan", "whiten_history[3] = nan is not finite", ("whiten_history", (3, math.nan))),
    ("ms.statistic=-inf", "statistic = -inf is not finite", ("statistic", -math.inf)),
    ("ms.cutting=5", "cutting = 5 is outside [0, 1]", ("cutting", 5)),
    ("ms.cut_level=nan", "cutting_level = nan is not finite", ("cutting_level", math.nan)),
    ("ms.cut_edge=1000", "cutting_edge = 1000 is outside [0, 49]", ("cutting_edge", 1000)),
    ("ms.host_primed=-1", "host_primed = -1 is outside [0, 1]", ("host_primed", -1)),
    ("ms.host_t=inf", "host_time = inf is not finite", ("host_time", math.inf)),
    ("ms.host_cur=nan", "host_current_ref = nan is not finite", ("host_current_ref", math.nan)),
    ("ms.host_pos=nan", "host_position = nan is not finite", ("host_position", math.nan)),
    # the adaptation (its sums are the prior's, 25 I, after 50 samples at rest; the variance glr_sigma^2 = 1)
    ("ms.adapt_vprev=nan", "adapt_velocity = nan is not finite", ("adapt_velocity", math.nan)),
    ("ms.adapt_sa=inf", "adapt_acceleration_state = inf is not finite", ("adapt_acceleration_state", math.inf)),
    ("ms.adapt_info[4]=nan", "adapt_information[4] = nan is not finite", ("adapt_information", (4, math.nan))),
    ("ms.adapt_info[0]=-1", "adapt_information is not positive definite (pivot 0 = -1.0)",
     ("adapt_information", (0, -1.0))),
    ("ms.adapt_info[1]=30", "adapt_information is not positive definite (pivot 1 = -11.0)",
     ("adapt_information", (1, 30.0))),
    ("ms.adapt_vec[1]=3", "adapt_parameters[1] = 0.0 is not the solution 0.12 of adapt_information and adapt_vector",
     ("adapt_vector", (1, 3.0))),
    ("ms.adapt_theta[2]=0.5", "adapt_parameters[2] = 0.5 is not the solution 0.0 of adapt_information and "
     "adapt_vector", ("adapt_parameters", (2, 0.5))),
    ("ms.adapt_var=0", "adapt_variance = 0.0 is not > 0", ("adapt_variance", 0.0)),
    ("ms.adapt_var=-inf", "adapt_variance = -inf is not finite", ("adapt_variance", -math.inf)),
    ("ms.adapt_fvar[3]=nan", "adapt_filter_variance[3] = nan is not finite", ("adapt_filter_variance", (3, math.nan))),
    ("ms.adapt_fvar[26]=0", "adapt_filter_variance[26] = 0.0 is not > 0", ("adapt_filter_variance", (26, 0.0))),
    ("ms.adapt_quiet=2", "adapt_quiet = 2 is outside [0, 1]", ("adapt_quiet", 2)),
    # only in the C state: the ring of residuals, the derived constants, the layer's fields
    ("ms.rpos=128", "rpos = 128 is outside [0, 127]", None),
    ("ms.rpos=-2147483648", "rpos = -2147483648 is outside [0, 127]", None),
    ("ms.rbuf[0]=1.5", "the residual ring's two copies differ at 0", None),
    ("ms.alpha=0.5", "constant 'alpha' is not the one its parameters give", None),
    ("ms.sample_time=0", "constant 'sample_time' is not the one its parameters give", None),
    ("ms.n_settle=-1", "constant 'n_settle' is not the one its parameters give", None),
    ("ms.n_required=0", "constant 'n_required' is not the one its parameters give", None),
    ("ms.filter_window[0]=100000", "constant 'filter_window' is not the one its parameters give", None),
    ("ms.glr=1", "constant 'glr' is not the one its parameters give", None),
    ("ms.adapt=1", "constant 'adapt' is not the one its parameters give", None),
    ("ms.adapt_lambda=0.5", "constant 'adapt_lambda' is not the one its parameters give", None),
    ("ms.adapt_info0[9]=1", "constant 'adapt_info0' is not the one its parameters give", None),
    ("vars.force_collision=nan", "force_collision = nan is not finite", None),
    ("vars.collision=2", "collision = 2 is outside [0, 1]", None),
]
ESTIMATOR_LAYER_CASES = [
    ("phase=9", "phase = 9 is outside [0, 4]"),
    ("phase=-1", "phase = -1 is outside [0, 4]"),
    ("stop_time_defined=7", "stop_time_defined = 7 is not 0 or 1"),
    ("time=-inf", "start time 0.0, time -inf or stop time not finite or out of order"),
    ("time=1000000000", "estimator state: next sample 50 at 0.00625 s does not follow the FMU's time "
                        "1000000000.0 s"),
    ("ms.n=1000000", "estimator state: next sample 1000000 at 125.0 s does not follow the FMU's time 0.00625 s"),
    ("vars.threshold=nan", "parameter 'threshold' must be finite, got nan"),
]
PLANT_CASES = [
    ("ms.n=-1000000000000000000", "n = -1000000000000000000 is outside [0, 9007199254740992]", ("n", -10 ** 18)),
    ("ms.z=nan", "z = nan is not finite", ("z", math.nan)),
    ("ms.v=inf", "v = inf is not finite", ("v", math.inf)),
    ("ms.integ=nan", "integ = nan is not finite", ("integ", math.nan)),
    ("ms.noise=-inf", "noise = -inf is not finite", ("noise", -math.inf)),
    ("ms.start_time=-inf", "start_time = -inf is not finite", ("start_time", -math.inf)),
    ("ms.stop_direction=0.5", "stop_direction = 0.5 is not -1, 0 or 1", ("stop_direction", 0.5)),
    ("ms.phase=3", "phase = 3 is outside [0, 2]", ("phase", 3)),
    ("ms.hits=0", "hits = 0 is outside [1, 2]", ("hits", 0)),
    ("ms.broken=-1", "broken = -1 is outside [0, 1]", ("broken", -1)),
    ("ms.stopped=2", "stopped = 2 is outside [0, 1]", ("stopped", 2)),
    ("ms.rng.index=-2147483648", "rng.index = -2147483648 is outside [0, 624]", ("rng.index", -2 ** 31)),
    ("ms.rng.index=-624", "rng.index = -624 is outside [0, 624]", ("rng.index", -624)),
    ("ms.rng.index=625", "rng.index = 625 is outside [0, 624]", ("rng.index", 625)),
    ("vars.position_true=inf", "position_true = inf is not finite", ("position_true", math.inf)),
    ("vars.current_ref=nan", "current_ref = nan is not finite", ("current_ref", math.nan)),
    # only in the C state: the impact table, the profiles, the generator's flag, the constants
    ("ms.n_table=1048576", "n_table = 1048576 is outside [2, 4096]", None),
    ("ms.n_table=-1", "n_table = -1 is outside [2, 4096]", None),
    ("ms.table_time[1]=nan", "table_time[1] = nan is not finite", None),
    ("ms.table_time[1]=-5", "table_time[1] does not increase", None),
    ("ms.table_force[0]=inf", "table_force[0] = inf is not finite", None),
    ("ms.table_time[4095]=1", "table row 4095 is after the last (n_table = 6) but not empty", None),
    ("ms.rng.has_gauss_next=5", "rng.has_gauss_next = 5 is outside [0, 1]", None),
    ("ms.fwd.n_segments=13", "constant 'fwd.n_segments' is not the one its parameters give", None),
    ("ms.fwd.t[3]=1e300", "constant 'fwd.t' is not the one its parameters give", None),
    ("ms.kf=1", "constant 'kf' is not the one its parameters give", None),
    ("ms.h=0", "constant 'h' is not the one its parameters give", None),
    ("ms.noise_a=nan", "constant 'noise_a' is not the one its parameters give", None),
    ("ms.noise_a=-inf", "constant 'noise_a' is not the one its parameters give", None),  # the fuzz found it
    ("ms.kf=inf", "constant 'kf' is not the one its parameters give", None),
    ("ms.impact_on=0", "constant 'impact_on' is not the one its parameters give", None),
    ("vars.impact_table=fill", "'impact_table' has no terminating NUL within its 1024 bytes", None),
    ("vars.contact=7", "contact = 7 is outside [0, 1]", None),
]
PLANT_LAYER_CASES = [
    ("ms.start_time=-1e308", "plant state: next sample 50 at -1e+308 s does not follow the FMU's time 0.00625 s"),
    ("vars.mass_stage=-1", "parameter 'mass_stage' must be >= 0.001, got -1.0"),
]


@pytest.fixture(scope="module")
def drivers(tmp_path_factory):
    """Both models, both versions, built with AddressSanitizer and UBSan, and the driver for each."""
    out = {}
    for model in ("CollisionEstimator", "BallScrewAxis"):
        for version in (2, 3):
            dest = tmp_path_factory.mktemp(f"{model}{version}")
            fmu = native_or_skip(lambda: build_native(model, version, dest, validate=False, extra_flags=SANITIZE,
                                                      dest=dest / f"{model}.fmu"))
            out[model, version] = build_driver(fmu, dest, sanitize=True)
    return out


def _env(resources):
    env = runner_env(host_target())
    env["DRIVER_RESOURCES"] = str(resources)
    return env


def _forge(drivers, model, version, cases, tmp_path):
    exe, lib, resources = drivers[model, version]
    params = "-"
    if model == "BallScrewAxis":
        from ballscrew_axis.variables import VARIABLES
        vr = {v.name: i for i, v in enumerate(VARIABLES)}
        params = tmp_path / "params.txt"
        params.write_text(f"I {vr['impact_type']} 5\nS {vr['impact_table']} double_hit.csv\n")
    run = subprocess.run([str(exe), "forge", str(lib), str(version), str(params), str(STEPS), *cases],
                         capture_output=True, text=True, env=_env(resources), timeout=120)
    assert run.returncode == 0, run.stderr[-3000:]
    rows = [line.split("\t") for line in run.stdout.splitlines()]
    assert len(rows) == 2 * len(cases)
    return {(case, path): (int(status), message) for case, path, status, message in rows}


def _python_state(model):
    if model == "CollisionEstimator":
        core = CollisionEstimator()
        for _ in range(STEPS):
            core.step(0.0, 0.0)
    else:
        core = BallScrewAxis(impact_type=5, impact_table="double_hit.csv", profile_dir=str(PROFILES))
        core.reset()
        for _ in range(STEPS):
            core.step(False)
    return core


def _forged(state, key, value):
    state = dict(state)
    if key == "rng.index":
        version, internal, gauss = state["rng"]
        state["rng"] = [version, list(internal[:624]) + [value], gauss]
    elif isinstance(value, tuple):
        items = list(state[key])
        items[value[0]] = value[1]
        state[key] = items
    else:
        state[key] = value
    return state


@pytest.mark.parametrize("version", (2, 3), ids=("fmi2", "fmi3"))
@pytest.mark.parametrize("model", ("CollisionEstimator", "BallScrewAxis"))
def test_a_forged_field_is_refused_naming_it_and_the_python_core_says_the_same(drivers, model, version, tmp_path):
    label = "estimator state" if model == "CollisionEstimator" else "plant state"
    cases = ESTIMATOR_CASES if model == "CollisionEstimator" else PLANT_CASES
    layer = ESTIMATOR_LAYER_CASES if model == "CollisionEstimator" else PLANT_LAYER_CASES
    got = _forge(drivers, model, version, [c for c, _, _ in cases] + [c for c, _ in layer], tmp_path)
    functions = {2: ("fmi2DeSerializeFMUstate", "fmi2SetFMUstate"), 3: ("fmi3DeserializeFMUState", "fmi3SetFMUState")}
    expected = [(case, f"{label}: {text}") for case, text, _ in cases] + layer
    for case, text in expected:
        for path, function, prefix in (("deserialize", functions[version][0], "serialized state refused"),
                                       ("set", functions[version][1], "state refused")):
            status, message = got[case, path]
            assert (status, message) == (3, f"{function}: {prefix}: {text}"), (case, path)
    # the cores: the same field, the same words, the core unchanged
    core = _python_state(model)
    error = StateError if model == "CollisionEstimator" else PlantStateError
    saved = core.get_state()
    for case, text, python in cases:
        if python is None:
            continue
        with pytest.raises(error) as refused:
            core.set_state(_forged(saved, *python))
        assert str(refused.value) == f"{label}: {text}", case
        assert core.get_state() == saved or math.isnan(saved.get("statistic", 0.0))


@pytest.mark.parametrize("version", (2, 3), ids=("fmi2", "fmi3"))
@pytest.mark.parametrize("model", ("CollisionEstimator", "BallScrewAxis"))
def test_what_a_host_may_hold_restores(drivers, model, version, tmp_path):
    """An intact state, and fields a host may set to anything (an input, before the step checks it)
    or that a run leaves unused, restore with OK."""
    cases = ["time=0.00625"]  # the FMU's own time: an unchanged state
    if model == "CollisionEstimator":
        cases += ["vars.current_ref=nan", "vars.position=1e300"]
    else:
        cases += ["ms.rng.gauss_next=nan"]  # gauss() has no cached value after an even count of draws
    got = _forge(drivers, model, version, cases, tmp_path)
    assert all(status == 0 for status, _ in got.values()), got


@pytest.mark.parametrize("seed", range(1, FUZZ_SEEDS + 1))
@pytest.mark.parametrize("version", (2, 3), ids=("fmi2", "fmi3"))
def test_fuzz_the_plant_with_forged_states_under_address_sanitizer(drivers, version, seed):
    """500 random call sequences of 200 calls on the plant per seed (its String and table among the
    parameters, states forged with a resealed checksum or in memory among the calls): no crash, no
    hang, no sanitizer report, no non-finite output after OK, no string past its buffer, every
    status as the oracle expects."""
    exe, lib, resources = drivers["BallScrewAxis", version]
    run = subprocess.run([str(exe), "fuzz", str(lib), str(version), str(seed), "500", "200"],
                         capture_output=True, text=True, env=_env(resources), timeout=300)
    assert run.returncode == 0, run.stderr[-3000:]
    assert "all as the oracle expected" in run.stdout
    forged, refused = (int(x) for x in run.stdout.split(" calls: ")[1].split(", ")[2].split(" forged states (")[:1]
                       + [run.stdout.split(" forged states (")[1].split(" refused")[0]])
    assert forged > 1000 and 0 < refused < forged


def _members(header, struct):
    """Member names of `typedef struct {...} struct;` in a C header (comments dropped)."""
    import re
    text = re.sub(r"/\*.*?\*/", "", header.read_text(), flags=re.S)
    body = re.search(r"typedef struct \{([^{}]*)\}\s*" + struct + ";", text)[1]
    names = []
    for decl in body.split(";"):
        decl = decl.strip()
        if not decl:
            continue
        for part in decl.split(" ", 1)[1].split(","):
            names.append(re.sub(r"\[.*", "", part.strip()).lstrip("*"))
    return names


@pytest.mark.parametrize("package", ("fmu_src/collision_estimator", "plant_models/ballscrew_axis", "plant_models/nc_program",
                                     "plant_models/machine_workspace"))
def test_every_field_of_the_c_state_is_checked_on_restore(package):
    """The restore check stays in step with the state's declaration: every member of ModelState
    (and of the plant's generator and profile) is named in model_check_state or its constants
    table.  The only exemption: the generator's 624 words, each of which any 32-bit value is."""
    import re
    root = Path(__file__).resolve().parent.parent / package
    source = (root / "core.c").read_text()
    check = source[source.index("/* A derived constant"):]
    unchecked = [m for m in _members(root / "core.h", "ModelState") if not re.search(rf"\b{m}\b", check)]
    if "ballscrew" in package:
        unchecked += [f"rng.{m}" for m in _members(root / "core.h", "PyRandom")
                      if not re.search(rf"rng\.{m}\b", check)]
        unchecked += [f"profile.{m}" for m in _members(root / "core.h", "Profile")
                      if not re.search(rf"f\.{m}\b", check)]
        unchecked.remove("rng.mt")
    assert unchecked == []
