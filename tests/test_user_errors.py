"""The mistakes a new user made (issue 12), each reproduced: a clear message naming the file, key or
value, exit status 2, nothing partial left behind, no result written inside the package."""

import json
from pathlib import Path

import numpy as np
import pytest

from dobguard.cli import main as cli

DATA = Path(__file__).resolve().parent.parent / "dobguard" / "data"


@pytest.fixture()
def dist(tmp_path, monkeypatch):
    """The working folder's dist/ (dobguard.fmi.builds.DIST) moved to a temporary folder."""
    out = tmp_path / "dist"
    monkeypatch.setattr("dobguard.fmi.builds.DIST", out)
    monkeypatch.chdir(tmp_path)
    return out


def _spec(tmp_path, **keys):
    body = {"path": str(DATA / "example_trace_x.csv"), **keys}
    text = "\n".join(f"{k} = {json.dumps(v)}" for k, v in body.items())
    path = tmp_path / "spec.toml"
    path.write_text(text + "\n")
    return path


@pytest.mark.parametrize("keys,message", [
    ({"lead": "0.016"}, "lead must be a finite number, got '0.016'"),
    ({"current_unit": "%", "rated_current": "10"}, "rated_current must be a finite number, got '10'"),
    ({"position_unit": "counts", "counts_per_rev": 1048576.5}, "counts_per_rev must be an integer, got 1048576.5"),
    ({"time_unit": "us"}, "time_unit must be one of ['s', 'ms'], got 'us'"),
    ({"position_unit": "inch"}, "position_unit must be one of"),
])
def test_a_bad_trace_spec_value_names_the_file_and_the_key(tmp_path, dist, capsys, keys, message):
    spec = _spec(tmp_path, **keys)
    assert cli(["replay", "--spec", str(spec)]) == 2
    err = capsys.readouterr().err
    assert f"{spec}: {message}" in err and "Traceback" not in err
    assert not dist.exists()  # nothing written


def test_replicate_without_seeds_is_refused_before_any_work(dist, capsys):
    assert cli(["replicate", "--seeds", "0", "--out", str(dist / "rep")]) == 2
    assert "at least one noise seed" in capsys.readouterr().err
    assert not dist.exists()


@pytest.mark.parametrize("out", [None, "ghost_out.parquet"])
def test_a_missing_trace_leaves_no_empty_result(tmp_path, dist, capsys, out):
    args = ["replay", str(tmp_path / "ghost.csv")] + (["--out", str(tmp_path / out)] if out else [])
    assert cli(args) == 2
    assert "ghost.csv" in capsys.readouterr().err
    assert not list(tmp_path.rglob("ghost_*")) and not dist.exists()


@pytest.mark.parametrize("command", [["run", "drill_7mm_x", "--calibration"], ["replay", str(DATA / "example_trace_x.csv"),
                                                                          "--parameters"]])
def test_a_missing_parameter_file_is_said_to_be_missing(tmp_path, dist, capsys, command):
    assert cli(command + [str(tmp_path / "nope.json")]) == 2
    err = capsys.readouterr().err
    assert f"{tmp_path / 'nope.json'}: no such file" in err and "not a dobguard calibration file" not in err


def test_a_file_that_is_not_a_calibration_says_so(tmp_path, dist, capsys):
    bad = tmp_path / "bad.json"
    bad.write_text('{"parameters": {"threshold": "400"}}')
    assert cli(["run", "drill_7mm_x", "--calibration", str(bad)]) == 2
    assert f"{bad}: not a dobguard calibration file" in capsys.readouterr().err


@pytest.mark.parametrize("study,message", [
    ('[study]\nduration = "0.55"\n[axes]\nseed = [1]\n', '[study] duration must be a number, got \'0.55\''),
    ('[study]\nsamples = 2.5\nmode = "random"\n[axes]\nseed = [1]\n', "[study] samples must be an integer"),
    ("[axes]\nseed = 1\n", "axis 'seed': give a list of values ([1] for one)"),
])
def test_a_bad_study_file_names_the_file_and_the_key(tmp_path, dist, capsys, study, message):
    path = tmp_path / "s.toml"
    path.write_text(study)
    assert cli(["study", str(path), "--serial"]) == 2
    assert f"{path}: " in (err := capsys.readouterr().err) and message in err
    assert not dist.exists()


def test_default_results_go_under_the_working_folders_dist_never_beside_shipped_data(dist, capsys):
    before = set(DATA.iterdir())
    assert cli(["replay", "--spec", str(DATA / "example_trace_x.toml")]) == 0
    assert cli(["identify", "--spec", str(DATA / "example_trace_x.toml")]) == 0
    assert set(DATA.iterdir()) == before
    written = {p.name for p in dist.iterdir()}
    assert {"example_trace_x_identified.json"} <= written and any(n.startswith("example_trace_x_replay") for n in written)


def test_identify_takes_the_motors_torque_constant_and_records_it(tmp_path, dist, capsys):
    """The fit is of force = 2 pi Kt / l * current: Kt = 1.0 instead of the assumed 0.8 scales every
    identified force and mass by 1.25, and the written parameter set says which Kt it belongs to."""
    spec = str(DATA / "example_trace_x.toml")
    out = {}
    for kt in (None, 1.0):
        path = tmp_path / f"id{kt}.json"
        assert cli(["identify", "--spec", spec, "--out", str(path)] + (["--torque-constant", str(kt)] if kt else [])) == 0
        out[kt] = json.loads(path.read_text())["parameters"]
    assert out[None]["torque_constant"] == 0.8 and out[1.0]["torque_constant"] == 1.0
    for name in ("mass_total", "damping", "coulomb"):
        assert out[1.0][name] / out[None][name] == pytest.approx(1.25, rel=1e-9), name
    # replay with that file uses its Kt: the estimate is the identified model's, not the assumed one's
    assert cli(["replay", "--spec", spec, "--parameters", str(tmp_path / "id1.0.json"), "--out",
                str(tmp_path / "r.csv")]) == 0


def test_fmpy_simulate_of_the_pythonfmu_plant_with_its_defaults_runs_the_whole_experiment(plant_fmu):
    """`fmpy simulate dist/BallScrewAxis.fmu` once stopped at t = 0 and exited 0; now it runs the
    default experiment (0.7 s; FMPy's 1 ms steps run 8 samples each)."""
    from fmpy import simulate_fmu

    from ballscrew_axis import BallScrewAxis

    res = simulate_fmu(str(plant_fmu))
    assert res["time"][-1] == pytest.approx(0.7)
    core = BallScrewAxis().simulate(5600)
    k = np.rint(res["time"] / 0.000125).astype(int)
    assert np.array_equal(res["position"], core["position"][k])  # every 1 ms row is the core's sample
    assert res["position"][-1] > 0.48  # most of the 0.5 m move is done


def test_every_option_of_every_command_has_help_text():
    """`dobguard CMD --help` explains each option; the program description is plain text."""
    import argparse

    from dobguard.cli import build_parser

    parser = build_parser()
    assert "``" not in (parser.description or "")
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    missing = [f"{name} {'/'.join(a.option_strings) or a.dest}" for name, p in sub.choices.items()
               for a in p._actions if not isinstance(a, argparse._HelpAction) and not a.help]
    assert not missing, missing


def test_calibrate_reads_a_bench_result_as_its_idle_trace(tmp_path, dist, capsys):
    """The README's `dobguard run idle_x --out idle.csv`, then `dobguard calibrate --trace idle.csv`:
    the bench's plant.current_ref / plant.position are the trace; the same thresholds as the core gives."""
    from collision_estimator import CollisionEstimator

    from dobguard.detection.calibration import calibrate, cruise_samples
    from dobguard.bench.master import read_result

    idle = tmp_path / "idle.csv"
    assert cli(["run", "idle_x", "--out", str(idle)]) == 0
    assert cli(["calibrate", "--trace", str(idle), "--out", str(tmp_path / "cal.json")]) == 0
    got = json.loads((tmp_path / "cal.json").read_text())["parameters"]
    r = read_result(idle)
    est = CollisionEstimator(preset="x").run(r["plant.current_ref"], r["plant.position"])
    ref = calibrate(cruise_samples(est.velocity, est.force_collision, 0.98), axis="x")
    assert got["threshold"] == pytest.approx(ref.threshold, rel=1e-12)
    # a file with neither layout names the options that map it
    other = tmp_path / "other.csv"
    other.write_text("t,i,x\n0,0,0\n0.000125,0,0\n")
    assert cli(["calibrate", "--trace", str(other)]) == 2
    assert "--current-column" in capsys.readouterr().err


FIGURES = Path(__file__).resolve().parent.parent / "docs" / "figures"


def test_the_committed_figures_are_current(tmp_path, native_plant, native_estimator):
    """docs/figures come from `dobguard replicate --figures docs/figures`: beside them
    figure_inputs.json holds what they were drawn from (plotting code, every number, each trace
    column's summary and samples), and each PNG carries that file's digest.  A fresh replication
    must give the same inputs within INPUTS_RTOL, on any machine: the numbers' last bits depend on
    the BLAS kernel and thread count (else: regenerate them with that command)."""
    from dobguard.replication.paper import load, replicate
    from dobguard.replication.report import (INPUTS_FILE, figure_digest, figure_inputs, inputs_differences, inputs_file_digest)

    replicate(tmp_path / "rep", seeds=range(1, 11), progress=False, plant_fmu=native_plant[2],
              estimator_fmu=native_estimator[2])
    committed = FIGURES / INPUTS_FILE
    differences = inputs_differences(json.loads(committed.read_text()), figure_inputs(*load(tmp_path / "rep")))
    assert not differences, ("docs/figures are stale: run `dobguard replicate --figures docs/figures`\n"
                             + "\n".join(differences[:20]))
    for name in ("fig4_idle", "fig5_histogram", "fig6_x_collisions", "fig7_z_collision", "fig8_zoom_7mm",
                 "obstacle_stop"):
        assert figure_digest(FIGURES / f"{name}.png") == inputs_file_digest(committed), (
            f"docs/figures/{name}.png was not drawn from {INPUTS_FILE}: run `dobguard replicate --figures docs/figures`")


def test_the_figure_inputs_tolerate_last_bits_and_nothing_a_figure_shows():
    """The staleness check passes what another BLAS kernel moves (1e-14 relative: measured with
    OPENBLAS_NUM_THREADS=1) and fails on anything a figure could show: one trace sample moved by a
    millionth of its column's range, a count, a threshold, a column added, the plotting code."""
    import copy

    from dobguard.replication.report import inputs_differences

    base = json.loads((FIGURES / "figure_inputs.json").read_text())
    assert not inputs_differences(base, copy.deepcopy(base))

    def changed(edit):
        other = copy.deepcopy(base)
        edit(other)
        return inputs_differences(base, other)

    x = base["numbers"]["calibrations"]["x"]
    assert not changed(lambda d: d["numbers"]["calibrations"]["x"].update(
        false_alarms_per_hour=x["false_alarms_per_hour"] * (1 + 1e-14)))
    assert not changed(lambda d: d["traces"]["idle_x"]["estimator.force_collision"]["samples"].__setitem__(
        3, base["traces"]["idle_x"]["estimator.force_collision"]["samples"][3] * (1 + 1e-13)))
    col = base["traces"]["drill_7mm_x"]["estimator.force_collision"]
    assert changed(lambda d: d["traces"]["drill_7mm_x"]["estimator.force_collision"]["samples"].__setitem__(
        5, col["samples"][5] + 1e-6 * (col["max"] - col["min"])))
    assert changed(lambda d: d["numbers"]["calibrations"]["x"].update(threshold=x["threshold"] + 1e-3))
    assert changed(lambda d: d["numbers"]["calibrations"]["x"].update(decimation=x["decimation"] + 1))
    assert changed(lambda d: d["traces"]["idle_x"].update(extra=col))
    assert changed(lambda d: d.update(code="0" * 64))
    # NaN (a run without detection) equals NaN, and not a number
    assert not inputs_differences({"a": float("nan")}, {"a": float("nan")})
    assert inputs_differences({"a": float("nan")}, {"a": 1.0})
    assert set(base) == {"code", "numbers", "traces"} and len(col["samples"]) == 16


def test_a_calibration_from_a_trace_carries_the_model_its_thresholds_belong_to(tmp_path, dist):
    """Thresholds are forces of the nominal model that produced the estimates (here Kt = 1.0):
    the written parameter set (JSON and SSV) carries that model with them, units from the table."""
    import xml.etree.ElementTree as ET

    idle = tmp_path / "idle.parquet"
    assert cli(["run", "idle_x", "--out", str(idle)]) == 0
    assert cli(["calibrate", "--trace", str(idle), "--torque-constant", "1.0", "--out", str(tmp_path / "c.json")]) == 0
    params = json.loads((tmp_path / "c.json").read_text())["parameters"]
    assert params["torque_constant"] == 1.0 and {"threshold", "threshold_lower", "consecutive"} <= set(params)
    units = {p.get("name"): (child.tag.split("}")[1], child.get("unit"))
             for p in ET.parse(tmp_path / "c.ssv").getroot().findall(".//{*}Parameter") for child in p}
    assert units["estimator.torque_constant"] == ("Real", "N.m/A")
    assert units["estimator.threshold"] == ("Real", "N") and units["estimator.consecutive"] == ("Integer", None)


# ------------------------------------------------- issue 21: what a new user met, round 2
def test_a_misspelt_fmu_name_is_an_error_naming_the_known_ones_before_any_build(dist, capsys):
    assert cli(["build", "CollisionEstimater"]) == 2
    err = capsys.readouterr().err
    assert "unknown FMU 'CollisionEstimater'; known: CollisionEstimator, BallScrewAxis" in err
    assert "Traceback" not in err and not dist.exists()


def test_a_zero_duration_is_refused_not_replaced_by_the_default(dist, capsys):
    assert cli(["run", "drill_7mm_x", "--duration", "0"]) == 2
    assert "duration 0.0 s is not a positive multiple of the sample time" in capsys.readouterr().err


@pytest.mark.parametrize("seed", ["-1", "4294967297", "2147483648"])
def test_a_seed_the_fmus_integer_cannot_hold_is_refused_naming_the_option(dist, capsys, seed):
    with pytest.raises(SystemExit) as exc:
        cli(["run", "drill_7mm_x", "--seed", seed])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "--seed" in err and "outside 0 to 2147483647" in err and not dist.exists()


def _native_study(tmp_path, native_plant, native_estimator, axes: str):
    """A study file over the native FMUs copied into a folder of their own; ``axes``: its [axes] lines."""
    import shutil

    folder = tmp_path / "fmus" / "native"
    folder.mkdir(parents=True)
    shutil.copy(native_plant[2], folder / "BallScrewAxis.fmu")
    shutil.copy(native_estimator[2], folder / "CollisionEstimator.fmu")
    spec = tmp_path / "s.toml"
    spec.write_text(f'[study]\nname = "s"\nfmu_dir = "{(tmp_path / "fmus").as_posix()}"\nbuild = "native"\n'
                    f'[axes]\n{axes}')
    return spec


def test_a_study_with_a_failed_point_fails_the_command(tmp_path, dist, capsys, native_plant, native_estimator,
                                                       monkeypatch):
    """A point that fails at run time (every value is checked before: here an FMU's refusal, planted)
    is its row's error, and the command exits 1 naming the first."""
    from conftest import refuse_points

    refuse_points(monkeypatch, "estimator_step", 0.001, "refused for the test")
    spec = _native_study(tmp_path, native_plant, native_estimator,
                         "drill_diameter = [0.007]\nestimator_step = [0.000125, 0.001]\n")
    assert cli(["study", str(spec), "--serial", "--out", str(tmp_path / "s.csv")]) == 1
    out = capsys.readouterr().out
    assert "2 points in" in out and "1 failed" in out and "refused for the test" in out


def test_the_tail_fits_shortfall_names_the_option_that_helps():
    from dobguard.detection.budget import BudgetError, TailModel

    with pytest.raises(BudgetError) as exc:
        TailModel.fit((3.5, 4.0, 4.5), (40, 12, 4), 0.01)
    msg = str(exc.value)
    assert "got 4 at 4.5 sigma in 0.01 idle hours" in msg and "--hours" in msg and "4.5: 4" not in msg


def test_trace_time_errors_say_plain_numbers(tmp_path):
    from dobguard.traces.reader import TraceError, TraceSpec, read_trace

    bad = tmp_path / "t.csv"
    bad.write_text("time,current_ref,position\n0.0,0,0\n0.000125,0,0\n0.0001,0,0\n")
    with pytest.raises(TraceError) as exc:
        read_trace(TraceSpec(path=bad))
    assert "non-monotonic time stamp 0.0001" in str(exc.value) and "np.float64" not in str(exc.value)
    gap = tmp_path / "g.csv"
    gap.write_text("time,current_ref,position\n0.0,0,0\n0.000125,0,0\n0.0015,0,0\n")
    with pytest.raises(TraceError) as exc:
        read_trace(TraceSpec(path=gap))
    assert "gap: step 0.001375 s" in str(exc.value)


def test_a_report_of_a_csv_that_is_not_a_study_says_so(tmp_path, dist, capsys):
    trace = tmp_path / "trace.csv"
    trace.write_text("time,current_ref,position\n0.0,0.1,0.2\n")
    assert cli(["report", str(trace)]) == 2
    err = capsys.readouterr().err
    assert f"{trace}: not a study's results file (its columns: time, current_ref, position" in err
    assert "KeyError" not in err and "Traceback" not in err


@pytest.mark.parametrize("command", [["calibrate"], ["identify", "--spec", str(DATA / "example_trace_x.toml")],
                                     ["run", "drill_7mm_x"]])
def test_an_output_that_cannot_be_written_is_refused_before_the_work(tmp_path, dist, capsys, command):
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")
    out = blocker / "out.json"
    assert cli(command + ["--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"{out}: cannot be written ({blocker} is a file, not a folder)" in err and "Traceback" not in err
    assert not dist.exists()  # nothing built or run first
    assert cli(command + ["--out", str(tmp_path)]) == 2
    assert "is a folder: give a file name for --out" in capsys.readouterr().err


def test_a_second_study_on_the_same_results_refuses_naming_the_first(tmp_path):
    """Two studies appending to one CSV interleaved their rows (97 rows for 48 points): the second
    refuses while the first's process lives; a lock left by a killed study is taken over."""
    import os
    import subprocess
    import sys

    from dobguard.studies.runner import StudyError, StudySpec, run_study

    out = tmp_path / "same.csv"
    spec = StudySpec(name="s", axes={"seed": [1]}, fmu_dir=str(tmp_path))
    lock = tmp_path / "same.csv.lock"
    lock.write_text(f"{os.getpid()}\n")  # a live writer: this very process
    with pytest.raises(StudyError, match=f"being written by another study \\(process {os.getpid()}"):
        run_study(spec, out, serial=True, progress=False)
    assert lock.exists() and not out.exists()
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    lock.write_text(dead.stdout)  # its writer is gone
    run_study(spec, out, serial=True, progress=False, limit=0)
    assert not lock.exists() and out.exists()


def test_a_result_file_of_an_unknown_kind_is_refused_before_the_run(tmp_path, dist, capsys):
    assert cli(["run", "drill_7mm_x", "--out", str(tmp_path / "run.xlsx")]) == 2
    assert "run.xlsx: a result file is .csv or .parquet, not '.xlsx'" in capsys.readouterr().err
    assert not (tmp_path / "run.xlsx").exists()


def test_csv_and_out_are_one_option_for_one_file(tmp_path, dist, capsys):
    with pytest.raises(SystemExit) as exc:
        cli(["run", "drill_7mm_x", "--csv", str(tmp_path / "a.csv"), "--out", str(tmp_path / "b.csv")])
    assert exc.value.code == 2 and "not allowed with argument --csv" in capsys.readouterr().err


def test_an_interrupted_streamed_run_leaves_no_truncated_file_under_its_name(tmp_path, native_plant,
                                                                            native_estimator, monkeypatch):
    """Ctrl-C in a streamed run: the rows so far stay in .NAME.part, the name asked for is not written;
    a finished run renames the part to it."""
    from dobguard.bench import master
    from dobguard.bench.master import Bench
    from dobguard.bench.scenarios import PAPER_SCENARIOS

    out = tmp_path / "run.csv"
    calls = {"n": 0}
    real = master._Sink.put_array  # where every chunk of either loop goes

    def put(self, rows):
        calls["n"] += 1
        if calls["n"] == 2:
            raise KeyboardInterrupt
        real(self, rows)

    with Bench(native_plant[2], native_estimator[2]) as bench:
        monkeypatch.setattr(master._Sink, "put_array", put)
        with pytest.raises(KeyboardInterrupt):
            bench.run(PAPER_SCENARIOS["idle_x"].__class__(name="long", duration=3.0), out=out)
        assert not out.exists() and (tmp_path / ".run.csv.part").stat().st_size > 0
        monkeypatch.setattr(master._Sink, "put_array", real)
        s = bench.run(PAPER_SCENARIOS["drill_7mm_x"], out=out)
    assert out.exists() and not (tmp_path / ".run.csv.part").exists() and s.rows == 4401


def test_a_subcommands_unknown_option_shows_that_subcommands_usage(capsys):
    with pytest.raises(SystemExit) as exc:
        cli(["run", "drill_7mm_x", "--sed", "3"])
    err = capsys.readouterr().err
    assert exc.value.code == 2 and "usage: dobguard run" in err and "unrecognized arguments: --sed 3" in err
    with pytest.raises(SystemExit):
        cli(["demo", "--seed=-5"])
    assert "argument --seed: -5 is outside 0 to 2147483647" in capsys.readouterr().err


def test_a_rerun_study_says_it_is_complete_or_resuming(tmp_path, dist, capsys, native_plant, native_estimator):
    spec = _native_study(tmp_path, native_plant, native_estimator, "drill_diameter = [0.007]\nseed = [1, 2]\n")
    out = tmp_path / "s.csv"
    from dobguard.studies.runner import StudySpec, run_study
    run_study(StudySpec.from_toml(spec), out, serial=True, progress=False, limit=1)
    assert cli(["study", str(spec), "--serial", "--out", str(out)]) == 0
    assert "resuming, 1 of 2 points already in" in capsys.readouterr().out
    assert cli(["study", str(spec), "--serial", "--out", str(out)]) == 0
    assert "already complete, all 2 points in" in capsys.readouterr().out


def test_a_missing_fmu_names_the_command_that_builds_it(tmp_path):
    from dobguard.fmi.fmurun import FmuInstance

    with pytest.raises(FileNotFoundError, match="build it with `dobguard build`"):
        FmuInstance(tmp_path / "CollisionEstimator.fmu")


def test_a_time_column_in_ms_declared_as_s_names_the_unit_not_a_gap(tmp_path):
    from dobguard.traces.reader import TraceError, TraceSpec, read_trace

    ms = tmp_path / "ms.csv"
    ms.write_text("time,current_ref,position\n" + "".join(f"{k * 0.125!r},0,0\n" for k in range(20)))
    with pytest.raises(TraceError) as exc:
        read_trace(TraceSpec(path=ms))
    assert "a time column in ms? set time_unit = 'ms' (--time-unit ms)" in str(exc.value)
    assert len(read_trace(TraceSpec(path=ms, time_unit="ms"))["time"]) == 20  # and then it reads
    gap = tmp_path / "g.csv"  # a real gap is not a unit
    gap.write_text("time,current_ref,position\n0.0,0,0\n0.000125,0,0\n0.0015,0,0\n")
    with pytest.raises(TraceError) as exc:
        read_trace(TraceSpec(path=gap))
    assert "gap" in str(exc.value) and "time_unit" not in str(exc.value)


def test_identify_says_its_default_file_and_that_it_replaced_one(tmp_path, dist, capsys):
    import argparse

    from dobguard.cli import build_parser

    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    helps = {name: next(a.help for a in sub.choices[name]._actions if "--out" in a.option_strings)
             for name in ("identify", "replay")}
    assert "TRACE_identified.json" in helps["identify"] and "replay" not in helps["identify"]
    assert "TRACE_replay.parquet" in helps["replay"] and "identified" not in helps["replay"]
    spec, out = str(DATA / "example_trace_x.toml"), tmp_path / "id.json"
    assert cli(["identify", "--spec", spec, "--out", str(out)]) == 0
    assert "replaced" not in capsys.readouterr().out
    assert cli(["identify", "--spec", spec, "--out", str(out)]) == 0
    assert "it replaced the previous result there" in capsys.readouterr().out


def test_a_report_of_a_replication_prints_its_table_and_saves_it(tmp_path, dist, capsys, native_plant,
                                                                  native_estimator):
    from dobguard.replication.paper import load, replicate, table

    replicate(tmp_path / "rep", seeds=range(1, 3), progress=False, plant_fmu=native_plant[2],
              estimator_fmu=native_estimator[2])
    capsys.readouterr()
    assert cli(["report", str(tmp_path / "rep")]) == 0
    printed = capsys.readouterr().out
    want = table(load(tmp_path / "rep")[0])
    assert want in printed and (tmp_path / "rep" / "replication.md").read_text() == want + "\n"
    assert "| 7 mm drill, x |" in want


def test_build_says_what_its_sources_files_are(tmp_path, capsys):
    from dobguard.build import main

    assert main(["CollisionEstimator", "--dest", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert ".fmu.sources beside it records what it was built from" in out
    assert (tmp_path / "CollisionEstimator.fmu.sources").exists()


def _captured_figures(monkeypatch):
    """Every matplotlib figure saved from now on, by file stem, drawn (so extents are known)."""
    import matplotlib.figure

    seen = {}
    original = matplotlib.figure.Figure.savefig

    def savefig(self, fname, *args, **kwargs):
        seen[Path(str(fname)).stem] = self
        self.canvas.draw()
        return original(self, fname, *args, **kwargs)

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", savefig)
    return seen


def test_the_replication_figures_show_what_their_captions_say(tmp_path, monkeypatch, native_plant, native_estimator):
    """Fig. 7's legend lies beside the axes (it covered the lower threshold line); the obstacle
    figure runs to the end of the run (it stopped at 25 ms, before the no-stop drive's second hit)
    and marks that hit; every figure's texts stay inside the figure."""
    from dobguard.replication.paper import load, replicate
    from dobguard.replication.report import figures

    replicate(tmp_path / "rep", seeds=range(1, 3), progress=False, plant_fmu=native_plant[2],
              estimator_fmu=native_estimator[2])
    seen = _captured_figures(monkeypatch)
    figures(tmp_path / "rep", tmp_path / "fig")
    fig7 = seen["fig7_z_collision"]
    ax = fig7.axes[0]
    legend = ax.get_legend().get_window_extent()
    assert legend.x0 >= ax.get_window_extent().x1  # beside the axes, over no line
    obstacle = seen["obstacle_stop"]
    traces = load(tmp_path / "rep")[1]
    r = traces["obstacle_x"]
    contact = np.flatnonzero(r["plant.contact"])
    end_ms = (r["time"][-1] - r["time"][contact[0]]) * 1e3
    second = (r["time"][contact[np.flatnonzero(np.diff(contact) > 1)[0] + 1]] - r["time"][contact[0]]) * 1e3
    assert obstacle.axes[0].get_xlim()[1] >= end_ms > second  # the whole run, the second hit in it
    assert any(f"contact again at {second:.0f} ms" in t.get_text() for t in obstacle.axes[0].texts)
    for name, fig in seen.items():
        box = fig.bbox
        for text in [t for a in fig.axes for t in a.texts]:
            extent = text.get_window_extent()
            assert box.x0 <= extent.x0 and extent.x1 <= box.x1 and extent.y1 <= box.y1, (name, text.get_text())
