"""The bench on native FMUs: bit-identical to the pythonfmu bench, results streamed with bounded
memory, the SSP and container for other tools, and a C master with no Python in the process."""

import os
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
import zipfile
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu, supported_platforms

from dobguard.bench.master import COLUMNS, DTYPE, Bench, read_result
from dobguard.bench.scenarios import ScenarioError, get_scenario

sys.path.insert(0, str(Path(__file__).parent / "native"))
import cosim_host  # noqa: E402

H = 0.000125
SCENARIOS = ("drill_7mm_x", "obstacle_x_stop", "long_drill_3mm_z", "cutting_400N_x_drill_7mm_x")


@pytest.fixture(scope="module")
def benches(plant_fmu, estimator_fmu, native_plant, native_estimator):
    out = {"python": Bench(plant_fmu, estimator_fmu), "native": Bench(native_plant[2], native_estimator[2]),
           "fmi3": Bench(native_plant[3], native_estimator[3])}
    yield out
    for b in out.values():
        b.close()


@pytest.fixture(scope="module")
def reference(benches):
    return {name: benches["python"].run(get_scenario(name)) for name in SCENARIOS}


def as_matrix(result):
    return np.column_stack([np.asarray(result[n], dtype=float) for n in result.dtype.names])


@pytest.mark.parametrize("build", ["native", "fmi3"])
@pytest.mark.parametrize("name", SCENARIOS)
def test_every_build_gives_the_pythonfmu_benchs_result_bit_for_bit(benches, reference, build, name):
    got = benches[build].run(get_scenario(name))
    assert got.dtype == DTYPE and got.tobytes() == reference[name].tobytes()
    if name == "obstacle_x_stop":
        assert got["plant.stopped"][-1] and got["estimator.collision"].any()


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_a_streamed_run_writes_exactly_the_rows_of_an_in_memory_run(benches, reference, tmp_path, suffix):
    if suffix == ".parquet":
        pytest.importorskip("pyarrow")
    summary = benches["native"].run(get_scenario("drill_7mm_x"), out=tmp_path / f"r{suffix}")
    ref = reference["drill_7mm_x"]
    assert read_result(summary.path).tobytes() == ref.tobytes()
    assert summary.rows == ref.size and summary.end_time == ref["time"][-1]
    contact = np.flatnonzero(ref["plant.contact"])[0]
    alarm = np.flatnonzero(ref["estimator.collision"])[0]
    assert summary.first_contact_time == ref["time"][contact]
    assert summary.detection_time == ref["estimator.detection_time"][alarm]
    assert summary.peak_force_collision_true == np.abs(ref["plant.force_collision_true"]).max()


def test_asked_columns_are_the_only_ones_kept(benches, reference):
    cols = ("estimator.force_collision", "plant.contact")
    got = benches["native"].run(get_scenario("drill_7mm_x"), columns=cols)
    assert got.dtype.names == ("time", "plant.contact", "estimator.force_collision")
    for name in got.dtype.names:
        assert got[name].tobytes() == reference["drill_7mm_x"][name].tobytes()
    with pytest.raises(ScenarioError, match="unknown result column.*plant.nope"):
        benches["native"].run(get_scenario("drill_7mm_x"), columns=("plant.nope",))


MEMORY_SCRIPT = r"""
import sys
from dataclasses import replace
from dobguard.bench.master import Bench
from dobguard.bench.scenarios import get_scenario

def kib(field):  # from /proc/self/status: VmRSS now, VmHWM the peak of this process image
    for line in open("/proc/self/status"):
        if line.startswith(field + ":"):
            return int(line.split()[1])

plant, est, duration, out, warm = sys.argv[1], sys.argv[2], float(sys.argv[3]), sys.argv[4], sys.argv[5]
with Bench(plant, est) as bench:
    bench.run(replace(get_scenario("idle_x"), duration=0.01), out=warm)  # imports, pyarrow, first chunk
    base = kib("VmRSS")
    with open("/proc/self/clear_refs", "w") as fh:  # peak := now (Linux >= 4.0)
        fh.write("5")
    sc = replace(get_scenario("idle_x"), duration=duration)
    r = bench.run(sc, out=out) if out != "-" else bench.run(sc)
    peak = kib("VmHWM")
print(base, peak)
"""


def _peak_growth_kib(native_plant, native_estimator, duration, out, warm):
    proc = subprocess.run([sys.executable, "-c", MEMORY_SCRIPT, str(native_plant[2]), str(native_estimator[2]),
                           repr(duration), str(out), str(warm)], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    base, peak = map(int, proc.stdout.split())
    return peak - base


def test_streamed_memory_does_not_grow_with_the_run_length(native_plant, native_estimator, tmp_path):
    """Peak RSS above the warmed-up process for 2 s and 32 s of bench (16 000 and 256 000 steps):
    streamed, the same; kept in memory, it grows by the rows (the check can fail)."""
    pytest.importorskip("pyarrow")
    warm = tmp_path / "warm.parquet"
    short = _peak_growth_kib(native_plant, native_estimator, 2.0, tmp_path / "short.parquet", warm)
    long = _peak_growth_kib(native_plant, native_estimator, 32.0, tmp_path / "long.parquet", warm)
    kept = _peak_growth_kib(native_plant, native_estimator, 32.0, "-", warm)
    print(f"peak RSS growth: streamed 2 s {short} KiB, 32 s {long} KiB; kept in memory 32 s {kept} KiB")
    assert long - short < 4 * 1024, (short, long)  # 30 s more of rows would be ~24 MiB
    assert kept - short > 16 * 1024, (short, kept)


# ------------------------------------------------------------------ SSP and container
@pytest.fixture(scope="module")
def native_ssp(tmp_path_factory, native_plant, native_estimator):
    from dobguard.bench.ssp import write_ssp

    return write_ssp(tmp_path_factory.mktemp("ssp") / "bench.ssp", native_plant[2], native_estimator[2])


def test_the_ssp_carries_its_step_where_omsimulator_reads_it(native_ssp, reference):
    from fmpy.ssp.ssd import read_ssd

    from dobguard.bench.ssp import NS, OMS_NS, run_ssp

    read_ssd(str(native_ssp))  # schema-valid with the annotations
    with zipfile.ZipFile(native_ssp) as z:
        root = ET.fromstring(z.read("SystemStructure.ssd"))
    system = root.find("ssd:System", NS)
    master = system.find(f"ssd:Annotations/ssc:Annotation[@type='org.openmodelica']/{{{OMS_NS}}}Annotations/"
                         f"{{{OMS_NS}}}SimulationInformation/{{{OMS_NS}}}FixedStepMaster", NS)
    assert master is not None and float(master.get("stepSize")) == H
    exp = root.find("ssd:DefaultExperiment", NS)
    assert float(exp.get("startTime")) == 0.0 and float(exp.get("stopTime")) == 0.55
    # OMSimulator 3.0.0 reads the first annotation of DefaultExperiment only: its own
    assert [a.get("type") for a in exp.findall("ssd:Annotations/ssc:Annotation", NS)] == \
        ["org.openmodelica", "org.dobguard.bench"]
    got = run_ssp(native_ssp)
    assert got.tobytes() == reference["drill_7mm_x"].tobytes()


def test_the_ssp_has_no_string_where_no_scenario_sets_one(native_ssp, native_plant, native_estimator, tmp_path):
    """OMSimulator 3.0.0 has no String connectors or parameters (it reports each as an error): the
    paper's SSP carries none; one whose scenario sets an impact table carries the table's."""
    from dataclasses import replace

    from dobguard.bench.scenarios import PAPER_SCENARIOS
    from dobguard.bench.ssp import scenario_from_ssp, write_ssp

    def strings(ssp):
        with zipfile.ZipFile(ssp) as z:
            texts = [z.read(n).decode() for n in z.namelist() if n.endswith((".ssd", ".ssv"))]
        return [t.count("<ssc:String") + t.count("<ssv:String") for t in texts]

    assert sum(strings(native_ssp)) == 0
    table = replace(PAPER_SCENARIOS["drill_7mm_x"], name="table_hit",
                    plant={**PAPER_SCENARIOS["drill_7mm_x"].plant, "impact_type": 5, "impact_table": "double_hit.csv"})
    ssp = write_ssp(tmp_path / "t.ssp", native_plant[2], native_estimator[2], {**PAPER_SCENARIOS, "table_hit": table})
    assert sum(strings(ssp)) == 1 + len(PAPER_SCENARIOS) + 1  # the connector, and the parameter in each set
    assert scenario_from_ssp(ssp, "table_hit").plant_parameters()["impact_table"] == "double_hit.csv"
    assert scenario_from_ssp(native_ssp).plant_parameters().get("impact_table", "") == ""


@pytest.fixture(scope="module")
def native_container(tmp_path_factory, native_plant, native_estimator):
    from dobguard.bench.container import build_container

    return build_container(tmp_path_factory.mktemp("nc") / "CollisionTestBench.fmu", native_plant[2],
                           native_estimator[2])


def test_the_container_lists_only_platforms_all_its_fmus_have(native_container, plant_fmu, estimator_fmu,
                                                              tmp_path):
    from dobguard.bench.container import build_container, common_platforms

    assert supported_platforms(str(native_container)) == ["linux64"]
    assert "no Python needed" in read_model_description(str(native_container)).description
    mixed = build_container(tmp_path / "mixed.fmu", plant_fmu, estimator_fmu)
    assert set(supported_platforms(str(mixed))) == set(common_platforms(plant_fmu, estimator_fmu))
    assert "darwin64" not in supported_platforms(str(mixed))


def test_fmpy_simulate_of_the_native_container_with_its_defaults_equals_the_bench(native_container, reference):
    """No options: fmpy picks its output interval (1 ms here); the container still steps its FMUs at
    0.125 ms, so every row it returns is the bench's row of that instant."""
    res = simulate_fmu(str(native_container))
    ref = reference["drill_7mm_x"]
    assert res["time"][-1] == pytest.approx(0.55)
    k = np.rint(res["time"] / H).astype(int)
    assert np.all(np.abs(res["time"] - k * H) < 1e-12) and k.size > 500
    for name in COLUMNS[1:]:
        assert np.array_equal(np.asarray(res[name], float), np.asarray(ref[name][k], float)), name


# ------------------------------------------------------------------ a C host
@pytest.fixture(scope="module")
def c_master(tmp_path_factory, native_plant, native_estimator):
    return cosim_host.build(native_plant[2], native_estimator[2], tmp_path_factory.mktemp("cosim"))


def _env():
    return {k: v for k, v in os.environ.items() if not k.startswith(("PYTHON", "LD_PRELOAD"))}


@pytest.mark.parametrize("name", ["drill_7mm_x", "obstacle_x_stop", "cutting_400N_x_drill_7mm_x"])
def test_a_c_master_without_python_reproduces_the_bench(c_master, reference, tmp_path, name):
    """0.5 s of the 7 mm drill (and the stop scenario) by cosim.c: the trace equals the bench's."""
    sc = replace(get_scenario(name), duration=0.5)
    ldd = subprocess.run(["ldd", str(c_master["exe"])], capture_output=True, text=True).stdout
    assert "python" not in ldd.lower()
    rows, _ = cosim_host.run(c_master, sc, tmp_path, env=_env())
    ref = as_matrix(reference[name][: sc.steps() + 1])
    assert rows.shape == ref.shape and rows.tobytes() == ref.tobytes()
    assert rows[:, -1].any()  # the collision is detected


@pytest.mark.skipif(shutil.which("valgrind") is None, reason="valgrind is not installed")
def test_the_c_master_with_both_fmus_under_valgrind(c_master, reference, tmp_path):
    sc = replace(get_scenario("drill_7mm_x"), duration=0.05)
    rows, _ = cosim_host.run(c_master, sc, tmp_path, env=_env(), timeout=600,
                             wrapper=("valgrind", "-q", "--error-exitcode=9", "--leak-check=full",
                                      "--errors-for-leak-kinds=definite,indirect"))
    assert rows.tobytes() == as_matrix(reference["drill_7mm_x"][: sc.steps() + 1]).tobytes()


# ------------------------------------------------------------------ command line
def test_dobguard_run_takes_either_build_and_streams(tmp_path, capsys):
    """The CLI on dist/ (built if needed): the same file from the native and the pythonfmu build."""
    from dobguard.cli import main as cli

    outs = {}
    for build in ("native", "python"):
        out = tmp_path / f"{build}.csv"
        assert cli(["run", "drill_7mm_x", "--duration", "0.47", "--build", build, "--out", str(out)]) == 0
        text = capsys.readouterr().out
        assert f"({build} build): 3760 steps" in text and "collision detected" in text
        outs[build] = read_result(out)
    assert outs["native"].tobytes() == outs["python"].tobytes()
