"""The machine bench: the NC, three drives with an estimator each, the workspace, one stop (eight FMUs).

The wiring is checked against the components themselves: each drive's reference is the NC's point of
the sample before (one sample ahead, bit for bit), each estimator's outputs are its core's on the drive's
recorded signals (bit for bit); the shipped program runs without a crash or an alarm, every axis within
10 um of its reference; the crash scenarios give what their physics says, the stop shortens the travel
after the crash, and the native and pythonfmu builds give the same rows."""

import re
from pathlib import Path

import numpy as np
import pytest

from collision_estimator import CollisionEstimator
from collision_estimator.variables import PRESETS
from dobguard.machine.bench import AXES, AXIS_PRESET, MachineBench, machine_fmus
from dobguard.detection.monitor import Monitor
from dobguard.machine.programs import crash_line, crash_scenarios
from nc_program.core import PROGRAMS_DIR

H = 0.000125


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    from conftest import native_or_skip

    dest = tmp_path_factory.mktemp("machine")
    return native_or_skip(lambda: machine_fmus("native", dest))


@pytest.fixture(scope="module")
def bench(fmus):
    with MachineBench(fmus=fmus) as mb:
        yield mb


@pytest.fixture(scope="module")
def watch():
    """The machine's monitor: detector 1 at one false alarm per 1000 h, each axis calibrated for itself."""
    return Monitor().estimators()


@pytest.fixture(scope="module")
def pocket(bench, watch):
    return bench.run(Path(PROGRAMS_DIR) / "pocket_drill.path", 12.0, seed=4, estimators=watch)


def test_the_shipped_program_cuts_without_a_crash_or_an_alarm(pocket):
    rows = pocket.rows
    assert pocket.crash is None and not pocket.false_alarm and all(t is None for t in pocket.detections.values())
    assert not pocket.tool_broken and not pocket.holder_contact
    assert rows["workspace.cutting"].sum() * H > 5.0  # 6.4 s in the material
    assert 300.0 < pocket.peak_force < 700.0  # the cut's own force (541-545 N measured)
    for a in AXES:
        assert np.max(np.abs(rows[f"{a}.position_true"] - rows[f"{a}.position_reference"])) < 10e-6
    assert rows["nc.program_done"][-1]


def test_each_drive_follows_the_ncs_point_for_its_next_sample(pocket):
    rows = pocket.rows
    for a in AXES:
        assert np.array_equal(rows[f"{a}.position_reference"][1:], rows[f"nc.position_{a}"][:-1])


def test_each_estimator_is_its_core_on_its_drives_signals(pocket, watch):
    """Row k + 1 of an estimator holds its estimate of sample k, from the drive's current_ref and position
    of row k and the NC's cutting signal: the Python core replayed on the recorded columns, bit for bit."""
    rows = pocket.rows
    for a in AXES:
        core = CollisionEstimator(**{**PRESETS[AXIS_PRESET[a]], **watch[a]})
        n = 30000  # 3.75 s: the approach, the plunge and the pocket's first cuts
        got = [core.step(float(c), float(p), cutting=bool(k))[1] for c, p, k in
               zip(rows[f"{a}.current_ref"][:n], rows[f"{a}.position"][:n], rows["nc.cutting"][:n])]
        assert np.array_equal(np.array(got), rows[f"{a}.estimator.force_collision"][1:n + 1]), a


@pytest.mark.parametrize("stop", (False, True), ids=("no_stop", "stop"))
def test_the_rapid_plunge_is_seen_by_z_within_a_millisecond_and_the_stop_ends_it(bench, stop):
    prog = crash_scenarios()["crash_z_minus"]
    run = bench.run(Path(PROGRAMS_DIR) / "crash_z_minus.path", 1.6, seed=2, stop=stop, crash_line=crash_line(prog))
    assert run.first_detector == "z" and 0.0 < run.latency < 0.001 and not run.false_alarm
    assert not run.tool_broken and 3000.0 < run.peak_force < 10000.0  # the z drive at its current limit
    assert (run.travel_after_crash < 0.003) if stop else (run.travel_after_crash > 0.009)


def test_the_fixture_is_seen_by_x_and_the_stop_cuts_the_travel_twentyfold(bench):
    prog = crash_scenarios()["crash_x_minus"]
    runs = {stop: bench.run(Path(PROGRAMS_DIR) / "crash_x_minus.path", 1.6, seed=3, stop=stop,
                            crash_line=crash_line(prog)) for stop in (False, True)}
    for run in runs.values():
        assert run.first_detector == "x" and 0.0 < run.latency < 0.01 and run.tool_broken
    assert runs[False].travel_after_crash > 20 * runs[True].travel_after_crash


def test_a_tool_snapping_on_a_rapid_into_the_stock_is_one_samples_impulse(bench):
    """Across into the stock at the rapid rate the cut asks 20 times what the 7 mm tool carries: it breaks
    in the first sample of contact at its bending strength, an impulse of 1149 N for 0.125 ms that the
    drives hardly feel (no estimator alarms: what a current-based monitor cannot see)."""
    prog = crash_scenarios()["crash_x_plus"]
    run = bench.run(Path(PROGRAMS_DIR) / "crash_x_plus.path", 1.4, seed=5, crash_line=crash_line(prog))
    rows = run.rows
    assert run.tool_broken and run.peak_force == pytest.approx(1149.404, rel=1e-5)
    assert (rows["workspace.force_x"] != 0.0).sum() == 1
    assert all(t is None for t in run.detections.values())


def test_the_native_and_pythonfmu_machines_give_the_same_rows(fmus, tmp_path):
    python = machine_fmus("python", tmp_path)
    path = Path(PROGRAMS_DIR) / "crash_z_minus.path"
    with MachineBench(fmus=fmus) as native_bench, MachineBench(fmus=python) as python_bench:
        a = native_bench.run(path, 0.9, seed=7, stop=True).rows
        b = python_bench.run(path, 0.9, seed=7, stop=True).rows
    assert a.tobytes() == b.tobytes()
    assert a["z.estimator.detection_time"][-1] > 0  # the run reached the crash and the stop


def test_the_machine_command_prints_the_crash_and_writes_the_rows(fmus, tmp_path, capsys, monkeypatch):
    from dobguard.cli import main

    monkeypatch.setenv("DOBGUARD_DIST", str(Path(fmus["NcProgram"]).parent.parent))
    import dobguard.fmi.builds as builds

    monkeypatch.setattr(builds, "DIST", Path(fmus["NcProgram"]).parent.parent)
    out = tmp_path / "run.csv"
    assert main(["machine", "dobguard/data/machine/crash_z_minus.nc", "--stop", "--duration", "1.0",
                 "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "first detector z" in text and "tool broken: False" in text
    header = out.read_text().splitlines()[0].split(",")
    assert header[:3] == ["time", "nc.position_x", "nc.position_y"] and "workspace.force_peak" in header


@pytest.fixture()
def dist(fmus, monkeypatch):
    """The fixture's FMUs as the dist folder (what the commands build into and read)."""
    import dobguard.fmi.builds as builds

    folder = Path(fmus["NcProgram"]).parent.parent
    monkeypatch.setattr(builds, "DIST", folder)
    return folder


def test_the_crash_table_and_the_offset_sweep(dist, tmp_path, watch):
    """Two seeds of the fixture crash, and the shipped program with its offset right and entered 9 mm short:
    short, the deeper cut overloads the tool.  At the budget (the default) the cut's rule is the paper's at
    6.4 sigma, and the tool breaks at its bending strength before any estimator sees the rise, stop or not;
    at the preset's 5 sigma x sees it 0.6 ms before and the stop ends the cut before the tool breaks (what the
    budget costs)."""
    from dobguard.machine import crashes

    rows = crashes.crash_table(seeds=(1, 2), names=["crash_x_minus"], build="native", estimators=watch)
    summary = crashes.summarize(rows)
    assert [(s["stop"], s["runs"], s["first_detector"]) for s in summary] == [(False, 2, {"x": 2}), (True, 2, {"x": 2})]
    assert summary[1]["travel_after_crash"][2] < summary[0]["travel_after_crash"][1] / 10
    sweep = crashes.offset_sweep(errors=(0.0, -0.009), duration=3.2, build="native", estimators=watch)
    got = {(r["offset_error"], r["stop"]): r for r in sweep}
    assert got[0.0, False]["crash"] is None and not got[0.0, False]["false_alarm"] and got[0.0, True]["peak_force"] < 700
    assert got[-0.009, False]["tool_broken"] and got[-0.009, False]["peak_force"] == pytest.approx(1149.404, rel=1e-5)
    assert got[-0.009, True]["tool_broken"] and got[-0.009, True]["first_detector"] is None
    preset = {r["stop"]: r for r in crashes.offset_sweep(errors=(-0.009,), duration=3.2, build="native",
                                                         estimators=Monitor("preset").estimators())}
    assert preset[False]["tool_broken"] and -0.001 < preset[False]["latency"] < 0.0
    assert not preset[True]["tool_broken"] and preset[True]["first_detector"] == "x"
    files = crashes.write(rows, sweep, tmp_path / "out")
    assert "| crash_x_minus | on | x 2 |" in files["summary"].read_text()
    assert files["figure"].stat().st_size > 10000


def test_the_workspace_and_the_stop_are_wired_as_the_wiring_table_says(bench):
    """The workspace's outputs of row k + 1 are its core's with the drives' true positions and velocities and
    the NC's spindle speed of row k; the NC's stop of row k + 1 is the OR of the estimators' alarms of row k."""
    from machine_workspace import Workspace

    prog = crash_scenarios()["crash_z_minus"]
    run = bench.run(Path(PROGRAMS_DIR) / "crash_z_minus.path", 1.2, seed=6, stop=True, crash_line=crash_line(prog))
    rows = run.rows
    ws = Workspace()
    for a in AXES:
        setattr(ws, f"position_{a}", float(rows[f"{a}.position_true"][0]))
    ws.reset()
    for k in range(len(rows) - 1):
        for a in AXES:
            setattr(ws, f"position_{a}", float(rows[f"{a}.position_true"][k]))
            setattr(ws, f"velocity_{a}", float(rows[f"{a}.velocity_true"][k]))
        ws.spindle_speed = float(rows["nc.spindle_speed"][k])
        ws.step()
        got = (ws.force_x, ws.force_y, ws.force_z, ws.force_peak)
        want = tuple(float(rows[f"workspace.{n}"][k + 1]) for n in ("force_x", "force_y", "force_z", "force_peak"))
        assert got == want, k
    alarms = np.zeros(len(rows), bool)
    for a in AXES:
        alarms |= rows[f"{a}.estimator.detection_time"] >= 0.0
    assert alarms.any() and np.array_equal(rows["nc.stop"][1:], alarms[:-1])
    assert rows["workspace.force_peak"][-1] > 1000.0


def test_a_machine_study_runs_resumes_and_reports(dist, tmp_path):
    from dobguard.studies.machine import MachineStudy, machine_report, read_machine_results, run_machine_study
    from dobguard.studies.runner import StudyError

    spec = tmp_path / "m.toml"
    spec.write_text('[study]\nkind = "machine"\nname = "m"\n\n[axes]\nprogram = ["crash_z_minus"]\n'
                    'stop = [false, true]\nthreshold_factor = [1.0]\n')
    study = MachineStudy.from_toml(spec)
    out = tmp_path / "m.csv"
    run_machine_study(study, out, serial=True, progress=False)
    rows = read_machine_results(out)
    assert [(r["stop"], r["first_detector"], r["error"]) for r in rows] == [(0.0, "z", ""), (1.0, "z", "")]
    assert rows[1]["travel_after_crash"] < rows[0]["travel_after_crash"] / 3
    run_machine_study(study, out, serial=True, progress=False)  # nothing left: no new rows
    assert len(read_machine_results(out)) == 2
    files = machine_report(out, tmp_path / "report")
    assert "| crash_z_minus | on | 1 | z 1 |" in files["summary"].read_text()
    for text, words in (('[study]\nkind = "machine"\n[axes]\noffset = [0.0]\n', "unknown axis 'offset'"),
                        ('[study]\nkind = "machine"\nspeed = 1\n', "unknown [study] key(s) speed"),
                        ('[study]\nkind = "machine"\n[axes]\nstop = [1]\n', "axis 'stop': 1 is not true/false")):
        spec.write_text(text)
        with pytest.raises(StudyError, match=re.escape(words)):
            MachineStudy.from_toml(spec)
    spec.write_text('[study]\nkind = "machine"\n[axes]\nprogram = ["nowhere"]\n')
    with pytest.raises(StudyError, match="program 'nowhere' is neither a shipped program"):
        run_machine_study(MachineStudy.from_toml(spec), tmp_path / "x.csv", serial=True, progress=False)


def test_the_shipped_machine_study_file_reads():
    from dobguard.studies.machine import MachineStudy

    study = MachineStudy.from_toml(Path(__file__).resolve().parent.parent / "dobguard" / "data" / "studies"
                                   / "machine_offset.toml")
    assert len(study.points()) == 56 and study.duration == 4.0
    assert study.axes["offset_error"][-1] == pytest.approx(-0.039)


def test_a_wrong_program_line_crashes_where_it_is_and_z_sees_it(bench, tmp_path):
    """The shipped program's plunge (line 8, G1 Z-2. F600.) run as a rapid: into the stock at 50 m/min with
    the spindle turning; z alarms within a millisecond of the contact and the stop ends the plunge 0.5 mm in."""
    from dobguard.machine.programs import EXAMPLES_DIR, plan_program

    table = plan_program(EXAMPLES_DIR / "pocket_drill.nc", rapid_lines=(8,))
    path = tmp_path / "wrong.path"
    table.write(path)
    run = bench.run(path, 1.2, seed=8, stop=True, crash_line=8)
    assert run.first_detector == "z" and 0.0 < run.latency < 0.001 and not run.tool_broken
    assert run.travel_after_crash < 0.001


def test_a_machine_study_chooses_the_detector_and_the_budget(dist, tmp_path):
    """The study's monitor axes reach the estimators: on the clamp crash the preset's 5 sigma sees x before
    detector 1 at 1 per 1000 h, which sees it before the paper's rule at the same budget; the report
    tabulates the detector."""
    from dobguard.studies.machine import MachineStudy, machine_report, read_machine_results, run_machine_study

    spec = tmp_path / "d.toml"
    spec.write_text('[study]\nkind = "machine"\nname = "d"\n\n[axes]\nprogram = ["crash_x_minus"]\n'
                    'detector = ["glr", "paper", "preset"]\nseed = [3]\n')
    out = tmp_path / "d.csv"
    run_machine_study(MachineStudy.from_toml(spec), out, serial=True, progress=False)
    rows = {r["detector"]: r for r in read_machine_results(out)}
    assert {d: rows[d]["first_detector"] for d in rows} == {"glr": "x", "paper": "x", "preset": "x"}
    assert rows["preset"]["latency"] < rows["glr"]["latency"] < rows["paper"]["latency"]
    assert "detector" in machine_report(out, tmp_path / "report")["summary"].read_text()
    spec.write_text('[study]\nkind = "machine"\n[axes]\ndetector = ["cusum"]\n')
    from dobguard.studies.runner import StudyError
    with pytest.raises(StudyError, match="axis 'detector'"):
        MachineStudy.from_toml(spec)


def test_the_machine_command_runs_at_the_budget_and_takes_the_preset(dist, capsys):
    from dobguard.cli import main

    args = ["machine", "dobguard/data/machine/crash_x_minus.nc", "--duration", "1.4", "--seed", "3"]
    assert main(args) == 0
    glr = capsys.readouterr().out
    assert "detector 1 at 0.001 false alarms per hour" in glr and "first detector x" in glr
    assert main(args + ["--detector", "preset"]) == 0
    preset = capsys.readouterr().out
    assert "the paper's rule at 5 sigma (preset)" in preset
    latency = [float(re.search(r"latency ([0-9.]+) ms", t).group(1)) for t in (glr, preset)]
    assert latency[1] < latency[0]
    assert main(args + ["--budget", "0"]) == 2  # a usage error, before any work
    assert "budget 0.0 is not a number of false alarms per hour" in capsys.readouterr().err
