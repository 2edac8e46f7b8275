"""The machine's SSP: its structure, its parameter sets, its run by a master that knows nothing of the
machine, and the comparison of another tool's result with it.

The package is checked against the wiring table and the variable tables (every connector, every
connection, no String, which OMSimulator 3.0 refuses), and its FMPy run (components, connections and
parameters read from the SSD and SSV alone) against the machine bench bit for bit, with and without the
stop.  OMSimulator's runs of every set, bit-equal too, are measured in docs/machine.md (not on CI: it
does not install from the package registries)."""

import xml.etree.ElementTree as ET
import zipfile

import numpy as np
import pytest

from dobguard.machine.bench import DTYPE, MachineBench, machine_fmus
from dobguard.machine.ssp import (ANNOTATION, NS, compare_result, machine_scenarios, run_machine_ssp,
                                  write_machine_ssp)
from dobguard.machine.wiring import COMPONENTS, CONNECTIONS

H = 0.000125


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    from conftest import native_or_skip

    return native_or_skip(lambda: machine_fmus("native", tmp_path_factory.mktemp("machine_ssp")))


@pytest.fixture(scope="module")
def ssp(fmus, tmp_path_factory):
    return write_machine_ssp(tmp_path_factory.mktemp("ssp") / "Machine.ssp", fmus)


@pytest.fixture(scope="module")
def bench(fmus):
    with MachineBench(fmus=fmus) as mb:
        yield mb


def _ssd(ssp):
    with zipfile.ZipFile(ssp) as z:
        return ET.fromstring(z.read("SystemStructure.ssd")), z.namelist(), z


def test_the_package_has_every_component_connector_and_connection_and_no_string(ssp):
    from fmpy.ssp.ssd import read_ssd

    from dobguard.fmi.builds import SPECS
    from nc_program.variables import PROGRAMS

    system = read_ssd(str(ssp)).system  # schema-valid
    assert {e.name: e.source for e in system.elements} == {c: f"resources/{m}.fmu" for c, m in COMPONENTS.items()}
    for e in system.elements:
        table = SPECS[COMPONENTS[e.name]].variables()
        assert [(c.name, c.kind) for c in e.connectors] == [(v.name, v.causality) for v in table if v.type != "String"]
    assert [(c.startElement, c.startConnector, c.endElement, c.endConnector) for c in system.connections] \
        == list(CONNECTIONS)
    root, names, _ = _ssd(ssp)
    with zipfile.ZipFile(ssp) as z:
        texts = [z.read(n).decode() for n in names if n.endswith((".ssd", ".ssv"))]
    assert sum(t.count("<ssc:String") + t.count("<ssv:String") for t in texts) == 0
    sets = sorted(n[len("resources/"):-4] for n in names if n.endswith(".ssv"))
    stems = sorted(p[:-5] for p in PROGRAMS)
    assert sets == sorted(stems + [s + "_nostop" for s in stems])
    master = root.find(".//{*}FixedStepMaster")
    assert float(master.get("stepSize")) == H
    exp = root.find("ssd:DefaultExperiment", NS)
    assert float(exp.get("stopTime")) == machine_scenarios()["crash_z_minus"].duration


def test_each_parameter_set_names_its_program_by_number_and_carries_its_run(ssp):
    from fmpy.ssp.ssd import read_ssv

    from nc_program.variables import PROGRAMS

    for name, sc in machine_scenarios().items():
        params = {p.name: p.value for p in read_ssv(str(ssp), resource=f"resources/{name}.ssv").parameters}
        assert PROGRAMS[int(params["nc.program"]) - 1] == sc.program == f"{name.removesuffix('_nostop')}.path"
        assert params["nc.feed_hold"] == params["plant_x.stop_enabled"] == ("true" if sc.stop else "false")
        assert [params[f"plant_{a}.seed"] for a in "xyz"] == ["1", "1001", "2001"]
        with zipfile.ZipFile(ssp) as z:
            run = ET.fromstring(z.read(f"resources/{name}.ssv")).find(
                f".//{{{NS['ssc']}}}Annotation[@type='{ANNOTATION}']/Run")
        assert float(run.get("duration")) == sc.duration and run.get("stop") == ("true" if sc.stop else "false")
        assert run.get("crashLine") == (None if sc.crash_line is None else str(sc.crash_line))


@pytest.mark.parametrize("stop", [True, False])
def test_the_packages_fmpy_run_is_the_machine_bench_bit_for_bit(ssp, bench, stop):
    name = "crash_z_minus" if stop else "crash_z_minus_nostop"
    sc = machine_scenarios()[name]
    got = run_machine_ssp(ssp, name)
    ref = bench.run(sc.program, sc.duration, seed=sc.seed, stop=stop, crash_line=sc.crash_line)
    assert got.rows.dtype == DTYPE and len(got.rows) == round(sc.duration / H) + 1
    for column in DTYPE.names:
        assert np.array_equal(got.rows[column], ref.rows[column]), column
    assert got.summary() == ref.summary()
    # what the crash is: z sees the plunge; the stop ends it within 2 mm, without it the drive goes on
    assert got.first_detector == "z" and got.latency < 0.001
    assert (got.travel_after_crash < 0.002) == stop


def test_a_set_that_is_not_there_is_refused_naming_the_sets(ssp):
    with pytest.raises(ValueError, match="no parameter set 'crash_q'.*crash_diagonal, crash_diagonal_nostop"):
        run_machine_ssp(ssp, "crash_q")


# ------------------------------------------------------------------ another tool's result
def _signals(rows):
    """The run as a tool records it: every communication point twice after the first (before and after
    it passes the connections; the second is the one that counts), under a prefix."""
    from dobguard.machine.ssp import _column_source

    k = np.r_[0, np.repeat(np.arange(1, len(rows)), 2)]
    out = {"time": rows["time"][k]}
    for name in rows.dtype.names[1:]:
        v = rows[name].astype(float)[k]
        v[1::2] = -7.0  # the first record of a point: not compared
        out["Machine.Machine." + _column_source(name)] = v
    return out


def _write_dymola_mat(path, signals):
    """Dymola's result layout (binTrans), as OMSimulator writes it: names and descriptions as character
    columns, dataInfo (matrix, column), the signals over time in data_2 (one row each, time first)."""
    import scipy.io

    names = list(signals)
    width = max(map(len, names))
    chars = np.ascontiguousarray(np.array([list(n.ljust(width)) for n in names]).T)
    info = np.ascontiguousarray(np.array([[0 if n == "time" else 2, i + 1, 0, -1] for i, n in enumerate(names)],
                                         dtype=np.int32).T)
    data_2 = np.vstack([signals[n] for n in names])
    aclass = np.array([list(s.ljust(11)) for s in ("Atrajectory", "1.1", "", "binTrans")])
    scipy.io.savemat(str(path), {"Aclass": aclass, "name": chars, "description": np.array([list(" " * 4)] * 1).T,
                                 "dataInfo": info, "data_1": np.zeros((1, 2)), "data_2": data_2}, format="4")


def _write_csv(path, signals):
    names = list(signals)
    with open(path, "w") as fh:
        fh.write(",".join(f'"{n}"' for n in names) + "\n")
        for i in range(len(signals["time"])):
            fh.write(", ".join(f"{signals[n][i]:.12g}" for n in names) + "\n")


@pytest.fixture(scope="module")
def short_run(bench):
    sc = machine_scenarios()["crash_z_minus"]
    return bench.run(sc.program, 0.05, seed=1, stop=True).rows


@pytest.mark.parametrize("suffix", [".mat", ".csv"])
def test_another_tools_result_is_compared_column_by_column(short_run, tmp_path, suffix):
    signals = _signals(short_run)
    path = tmp_path / f"r{suffix}"
    (_write_dymola_mat if suffix == ".mat" else _write_csv)(path, signals)
    report = compare_result(path, short_run)
    assert report.equal and report.rows == len(short_run) and report.exact == (suffix == ".mat"), report.text()
    # one sample of one column off by a part in 1e9; one column missing
    key = "Machine.Machine.plant_z.position"
    bad = dict(signals)
    bad[key] = bad[key].copy()
    bad[key][-1] *= 1 + 1e-9
    del bad["Machine.Machine.workspace.force_peak"]
    (_write_dymola_mat if suffix == ".mat" else _write_csv)(path, bad)
    report = compare_result(path, short_run)
    assert not report.equal
    assert list(report.differing) == ["z.position"] and report.differing["z.position"][0] == 1
    assert report.missing == ("workspace.force_peak",)
    assert "z.position: 1 samples differ" in report.text() and "workspace.force_peak: not in the file" in report.text()


def test_a_result_of_another_length_is_refused(short_run, tmp_path):
    signals = _signals(short_run[:-3])
    _write_csv(tmp_path / "r.csv", signals)
    with pytest.raises(ValueError, match="communication points"):
        compare_result(tmp_path / "r.csv", short_run)


def test_the_command_writes_runs_and_compares(ssp, tmp_path, capsys):
    from dobguard.cli import main

    out = tmp_path / "M.ssp"
    assert main(["machine-ssp", "--write", str(out), "--bind", "crash_x_minus", "--run", "crash_x_minus"]) == 0
    text = capsys.readouterr().out
    assert "binds crash_x_minus" in text and "first detector x" in text and "tool broken: True" in text
    root, _, _ = _ssd(out)
    assert root.find("ssd:System/ssd:ParameterBindings/ssd:ParameterBinding", NS).get("source") \
        == "resources/crash_x_minus.ssv"
    # the same set's result, once as it is and once with a column 1 mm off: exit 0, then 1 naming it
    signals = _signals(run_machine_ssp(out).rows)
    _write_dymola_mat(tmp_path / "same.mat", signals)
    signals["Machine.Machine.nc.position_z"] = signals["Machine.Machine.nc.position_z"] + 1e-3
    _write_dymola_mat(tmp_path / "off.mat", signals)
    assert main(["machine-ssp", "--ssp", str(out), "--compare", str(tmp_path / "same.mat")]) == 0
    assert "every column equal" in capsys.readouterr().out
    assert main(["machine-ssp", "--ssp", str(out), "--compare", str(tmp_path / "off.mat")]) == 1
    assert "nc.position_z:" in capsys.readouterr().out


# ------------------------------------------------------------------ the container
@pytest.fixture(scope="module")
def container(fmus, tmp_path_factory):
    from dobguard.machine.container import build_machine_container

    return build_machine_container(tmp_path_factory.mktemp("machine_fmu") / "Machine.fmu", fmus)


def test_the_container_validates_and_fmpy_simulate_with_its_defaults_is_the_bench(container, bench, fmus):
    """No options: fmpy picks its output interval (2 ms here); the container steps its eight FMUs at the
    sample time inside, so every row it returns is the bench's row of that instant."""
    from fmpy import simulate_fmu, supported_platforms
    from fmpy.validation import validate_fmu

    from dobguard.machine.ssp import _column_source

    from dobguard.bench.container import common_platforms

    assert validate_fmu(str(container)) == []
    # the binaries all eight have (this machine's where built here; every platform where the package ships them)
    assert supported_platforms(str(container)) == common_platforms(*fmus.values()) and "linux64" in \
        supported_platforms(str(container))
    sc = machine_scenarios()["crash_z_minus"]
    ref = bench.run(sc.program, sc.duration, seed=sc.seed, stop=True, crash_line=sc.crash_line).rows
    res = simulate_fmu(str(container))
    k = np.rint(res["time"] / H).astype(int)
    assert np.array_equal(res["time"], k * H) and k[-1] >= len(ref) - 20 and len(np.unique(np.diff(k))) == 1
    for column in DTYPE.names[1:]:
        assert np.array_equal(res[_column_source(column)].astype(float), ref[column][k].astype(float)), column


def test_the_containers_parameters_choose_another_program_and_the_stop(container, bench):
    """``nc.program`` plays another shipped program, ``plant_*.stop_enabled`` and ``nc.feed_hold`` switch the
    stop off: the clamp crash without the stop, every sample the bench's."""
    from fmpy import simulate_fmu

    from dobguard.machine.ssp import _column_source
    from nc_program.variables import PROGRAMS

    sc = machine_scenarios()["crash_x_minus_nostop"]
    starts = {f"{comp}.{name}": value for comp, values in sc.values().items() for name, value in values.items()}
    changed = {k: v for k, v in starts.items()
               if k.split(".")[0] in ("nc", "plant_x", "plant_y", "plant_z")
               and v != machine_scenarios()["crash_z_minus"].values()[k.split(".")[0]][k.split(".", 1)[1]]}
    assert changed == {"nc.program": PROGRAMS.index("crash_x_minus.path") + 1, "nc.feed_hold": False,
                       "plant_x.stop_enabled": False, "plant_y.stop_enabled": False, "plant_z.stop_enabled": False}
    res = simulate_fmu(str(container), start_values=changed, stop_time=sc.duration, output_interval=H)
    ref = bench.run(sc.program, sc.duration, seed=sc.seed, stop=False, crash_line=sc.crash_line).rows
    assert len(res) == len(ref)
    for column in DTYPE.names[1:]:
        assert np.array_equal(res[_column_source(column)].astype(float), ref[column].astype(float)), column
    assert res["workspace.tool_broken"][-1] and ref["x.estimator.detection_time"][-1] > 0
