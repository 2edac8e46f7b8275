"""The co-simulation bench: master against the offline cores, SSP and container against the master,
calibration and false-alarm rates, the paper's scenarios, the stop reaction, bad input."""

import math
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest
from fmpy import simulate_fmu
from fmpy.validation import validate_fmu
from scipy import stats

from ballscrew_axis import BallScrewAxis
from collision_estimator import CollisionEstimator
from dobguard.detection.calibration import (calibrate, count_detections, false_alarms_per_hour, load_parameters, orthant_probability)
from dobguard.cli import main as cli
from dobguard.bench.master import COLUMNS, Bench, read_csv, write_csv
from dobguard.bench.scenarios import PAPER_SCENARIOS, Scenario, ScenarioError, get_scenario

H = 0.000125


@pytest.fixture(scope="module")
def bench(estimator_fmu, plant_fmu):
    b = Bench(plant_fmu, estimator_fmu)
    yield b
    b.close()


def test_master_equals_offline_cores_with_the_stated_alignment(bench):
    """Plant columns = plant core; estimator row k = the estimate of sample k-1 (published at t_k)."""
    sc = get_scenario("drill_7mm_x")
    r = bench.run(sc)
    n = sc.steps()
    assert len(r) == n + 1
    np.testing.assert_array_equal(r["time"], np.arange(n + 1) * H)  # t0 + n h
    core = BallScrewAxis(**sc.plant_parameters()).simulate(n)
    for name in ("current_ref", "position", "position_true", "force_collision_true", "contact"):
        np.testing.assert_array_equal(r[f"plant.{name}"], core[name])
    est = CollisionEstimator(**sc.estimator_parameters()).run(core["current_ref"], core["position"])
    np.testing.assert_array_equal(r["estimator.force_collision"][1:], est.force_collision[:-1])
    np.testing.assert_array_equal(r["estimator.collision"][1:], est.collision[:-1])
    # detection_time is the detecting sample's own time.
    k = int(est.detections[0])
    assert r["estimator.detection_time"][-1] == pytest.approx(k * H, abs=1e-15)


GLR = {"detector": 1, "velocity_deadband": 0.02, "glr_mean": -14.7, "glr_sigma": 35.0, "glr_threshold": 5.0}


@pytest.mark.parametrize("name", ["drill_7mm_x", "long_drill_3mm_z", "cutting"])
def test_rerun_estimator_is_the_bench_run_with_other_settings(bench, name):
    """The comparison's shortcut: the estimator's columns recomputed on a run's plant columns are the
    bench's own run with those settings, every column and row (row 0 included), for both detectors,
    with the NC's cutting signal switching mid-run."""
    from dobguard.bench.scenarios import cutting_scenario

    sc = (cutting_scenario(400.0, "drill_7mm_x") if name == "cutting" else get_scenario(name)).with_seed(5)
    base = bench.run(sc, {"detector": 0})
    if name == "cutting":
        assert base["plant.cutting"].any() and not base["plant.cutting"].all()
    for settings in (GLR, {"detector": 0, "consecutive": 2}):
        want = bench.run(sc, settings)
        got = Bench.rerun_estimator(base, sc, settings)
        assert want["estimator.collision"].any()
        for column in COLUMNS:
            np.testing.assert_array_equal(got[column], want[column], err_msg=column)
    # and back: the first run's settings from the second's columns
    np.testing.assert_array_equal(Bench.rerun_estimator(want, sc, {"detector": 0}), base)


def test_rerun_estimator_refuses_a_plant_that_hears_the_estimator(bench):
    sc = get_scenario("obstacle_x_stop")
    r = bench.run(replace(sc, duration=0.01))
    with pytest.raises(ScenarioError, match="stop reaction"):
        Bench.rerun_estimator(r, sc)
    with pytest.raises(ScenarioError, match="steps every 8 samples"):
        Bench.rerun_estimator(r, replace(get_scenario("idle_x"), estimator_step=0.001))


def test_reuse_with_reset_is_exact_and_seeds_differ(bench):
    sc = get_scenario("idle_x")
    a, b, c = bench.run(sc), bench.run(sc), bench.run(sc.with_seed(9))
    np.testing.assert_array_equal(a["estimator.force_collision"], b["estimator.force_collision"])
    assert not np.array_equal(a["estimator.force_collision"], c["estimator.force_collision"])


def test_no_bias_during_acceleration(bench):
    """With a quiet plant matching the nominal model, the estimate during constant acceleration is
    the structural -Dan*a/g of the simple friction compensation (2.2 N at 5 m/s2), not an alignment error."""
    sc = replace(get_scenario("idle_x"), plant=dict(noise_force_std=0.0, ripple_amplitude=0.0, coulomb=104.0))
    r = bench.run(sc)
    acc = np.gradient(np.gradient(r["plant.position_reference"], H), H)
    const_acc = np.convolve(np.abs(acc - 5.0) < 1e-6, np.ones(160), "same") >= 160
    assert const_acc.sum() > 300
    f = r["estimator.force_collision"][const_acc]
    assert abs(f.mean() - (-667.0 * 5.0 / 1500.0)) < 3.0


def test_csv_has_model_names_and_booleans_as_integers(bench, tmp_path):
    r = bench.run(replace(get_scenario("drill_7mm_x"), duration=0.47))
    path = write_csv(r, tmp_path / "run.csv")
    lines = path.read_text().splitlines()
    assert lines[0].split(",") == list(COLUMNS)
    col = COLUMNS.index("estimator.collision")
    assert {line.split(",")[col] for line in lines[1:]} == {"0", "1"}
    back = read_csv(path)
    for name in COLUMNS:
        np.testing.assert_array_equal(back[name], r[name])


@pytest.mark.parametrize("arrow", [True, False])
def test_streamed_results_read_back_exactly_with_or_without_pyarrow(bench, tmp_path, arrow):
    """The csv-module writer (no pyarrow) and pyarrow's give the same file; floats round-trip."""
    from dobguard.bench.master import ResultWriter, read_result
    r = bench.run(replace(get_scenario("drill_7mm_x"), duration=0.05))
    writer = ResultWriter(tmp_path / "r.csv")
    writer.arrow = arrow
    writer.write(r[:200])
    writer.write(r[200:])
    writer.close()
    back = read_result(tmp_path / "r.csv")
    assert back.tobytes() == r.tobytes()


def test_a_streamed_run_without_detection_says_so(bench, tmp_path):
    summary = bench.run(replace(get_scenario("drill_7mm_x"), duration=0.05), out=tmp_path / "quiet.csv")
    assert summary.detection_time is None and summary.first_contact_time is None
    assert summary.peak_force_collision_true == 0.0
    assert summary.rows == 401 and summary.end_time == pytest.approx(0.05)


def test_parquet_results_have_no_dictionary_encoding(bench, tmp_path):
    import pyarrow.parquet as pq
    from dobguard.bench.master import read_result
    r = bench.run(replace(get_scenario("drill_7mm_x"), duration=0.02))
    summary = bench.run(replace(get_scenario("drill_7mm_x"), duration=0.02), out=tmp_path / "r.parquet")
    meta = pq.ParquetFile(summary.path).metadata
    encodings = {e for g in range(meta.num_row_groups) for c in range(meta.num_columns)
                 for e in meta.row_group(g).column(c).encodings}
    assert not any("DICTIONARY" in e for e in encodings)
    assert read_result(summary.path).tobytes() == r.tobytes()


def test_columns_keeps_only_those_and_time(bench):
    sc = replace(get_scenario("drill_7mm_x"), duration=0.02)
    full = bench.run(sc)
    part = bench.run(sc, columns=["estimator.collision", "plant.position"])
    assert part.dtype.names[0] == "time"
    assert set(part.dtype.names) == {"time", "plant.position", "estimator.collision"}
    for name in part.dtype.names:
        np.testing.assert_array_equal(part[name], full[name])


def test_an_fmu_error_mid_run_keeps_the_rows_computed_before_it(estimator_fmu, plant_fmu):
    """The FMU's error status is raised with the rows up to it (nothing computed is lost)."""
    from dobguard.fmi.fmurun import FmuError
    sc = replace(get_scenario("drill_7mm_x"), duration=0.02)
    with Bench(plant_fmu, estimator_fmu) as b:
        full = b.run(sc)
        step = b.estimator.raw_do_step
        b.estimator.raw_do_step = lambda c, t, h, flag: 3 if t >= 100 * H - 1e-12 else step(c, t, h, flag)
        with pytest.raises(FmuError, match="estimator") as info:
            b.run(sc)
    partial = info.value.partial
    assert partial.size == 101 and partial.tobytes() == full[:101].tobytes()
    with Bench(plant_fmu, estimator_fmu) as b:               # with columns=: only those, up to the error
        step = b.estimator.raw_do_step
        b.estimator.raw_do_step = lambda c, t, h, flag: 3 if t >= 100 * H - 1e-12 else step(c, t, h, flag)
        with pytest.raises(FmuError) as info:
            b.run(sc, columns=["estimator.collision"])
    assert set(info.value.partial.dtype.names) == {"time", "estimator.collision"}
    np.testing.assert_array_equal(info.value.partial["time"], full["time"][:101])


def test_the_build_of_given_fmus_is_what_the_caller_says(estimator_fmu, plant_fmu):
    with Bench(plant_fmu, estimator_fmu) as b:
        assert b.build is None
    with Bench(plant_fmu, estimator_fmu, build="python") as b:
        assert b.build == "python"


def test_ssp_is_schema_valid_and_runs_like_the_master(bench, tmp_path, estimator_fmu, plant_fmu):
    from fmpy.ssp.ssd import read_ssd

    from dobguard.bench.ssp import run_ssp, scenario_from_ssp, write_ssp
    ssp = write_ssp(tmp_path / "bench.ssp", plant_fmu, estimator_fmu)
    ssd = read_ssd(str(ssp))  # validates against the SSP 1.0 schema
    assert {e.name for e in ssd.system.elements} == {"plant", "estimator"}
    assert len(ssd.system.connections) == 4
    ref = bench.run(get_scenario("drill_7mm_x"))
    got = run_ssp(ssp)
    for name in COLUMNS:
        np.testing.assert_array_equal(got[name], ref[name])
    stop = scenario_from_ssp(ssp, "obstacle_x_stop")
    assert stop.stop_reaction and stop.plant["impact_type"] == 7
    with pytest.raises(ScenarioError, match="no parameter set 'nope'"):
        scenario_from_ssp(ssp, "nope")


@pytest.fixture(scope="module")
def container(tmp_path_factory, estimator_fmu, plant_fmu):
    from dobguard.bench.container import build_container
    return build_container(tmp_path_factory.mktemp("container") / "CollisionTestBench.fmu", plant_fmu, estimator_fmu)


def test_container_validates_and_equals_the_master(bench, container):
    assert validate_fmu(str(container)) == []
    ref = bench.run(get_scenario("drill_7mm_x"))
    res = simulate_fmu(str(container), output_interval=H)
    assert res["time"][-1] == pytest.approx(0.55)
    for name in COLUMNS:
        np.testing.assert_array_equal(np.asarray(res[name], float), np.asarray(ref[name], float), err_msg=name)


def test_container_with_the_stop_scenario_equals_the_master(bench, container):
    sc = get_scenario("obstacle_x_stop")
    starts = {f"plant.{k}": v for k, v in sc.plant_parameters().items() if not isinstance(v, str)}
    res = simulate_fmu(str(container), output_interval=H, start_values=starts)
    ref = bench.run(sc)
    for name in ("plant.force_collision_true", "plant.position_true", "plant.stopped", "estimator.collision"):
        np.testing.assert_array_equal(np.asarray(res[name], float), np.asarray(ref[name], float), err_msg=name)
    assert ref["plant.stopped"][-1]


def test_fmpy_simulate_from_the_shell(container, tmp_path):
    out = tmp_path / "out.csv"
    proc = subprocess.run([sys.executable, "-m", "fmpy", "simulate", str(container),
                           "--output-file", str(out)], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    rows = out.read_text().splitlines()
    header = [h.strip('"') for h in rows[0].split(",")]
    last = rows[-1].split(",")
    assert float(last[0]) == pytest.approx(0.55)
    assert last[header.index("estimator.collision")] in ("True", "1")


# ------------------------------------------------------------------ calibration
def test_orthant_probabilities_against_closed_forms():
    rho0 = np.array([1.0, 0.0, 0.0, 0.0])
    assert orthant_probability(3.0, rho0, 3) == pytest.approx(stats.norm.sf(3.0) ** 3, rel=1e-6)
    # method.md: AR(1) with rho_1 = exp(-g h) = 0.83: three successive > 5 sigma ~ 5e-9 per sample.
    rho = math.exp(-1500 * H) ** np.arange(5)
    assert orthant_probability(5.0, rho, 3) == pytest.approx(4.877e-9, rel=2e-3)  # converged value
    assert orthant_probability(5.0, 0.83 ** np.arange(5), 3) == pytest.approx(4.97e-9, rel=2e-3)
    # Fully correlated: as likely as one sample.
    assert orthant_probability(2.0, np.ones(4), 3) == pytest.approx(stats.norm.sf(2.0), rel=1e-3)


def test_count_detections_counts_runs_reaching_n():
    x = np.zeros(40)
    x[3:6] = 10       # run of 3 above: counts
    x[10:12] = 10     # run of 2: does not
    x[20:30] = -10    # run of 10 below: counts once
    assert count_detections(x, 5, -5, 3) == 2
    assert count_detections(x, 5, -5, 2) == 3


def test_false_alarm_prediction_matches_counts_on_an_ar_process():
    """A known Gaussian AR(2) process through the counting rule vs the orthant-probability prediction."""
    rng = np.random.default_rng(5)
    n = 2_000_000
    from scipy.signal import lfilter
    x = lfilter([1.0], [1.0, -1.6, 0.7], rng.normal(size=n))
    x = (x - x.mean()) / x.std()
    rho = np.array([np.corrcoef(x[:-k], x[k:])[0, 1] if k else 1.0 for k in range(5)])
    for k in (2.0, 2.5, 3.0):
        counted = count_detections(x, k, -k, 3)
        predicted = false_alarms_per_hour(k, k, rho, 3, H) * n * H / 3600
        assert abs(counted - predicted) < 4 * math.sqrt(predicted) + 2


@pytest.fixture(scope="module")
def replication(tmp_path_factory, estimator_fmu, plant_fmu):
    from dobguard.replication.paper import replicate
    out = tmp_path_factory.mktemp("replication")
    return replicate(out, seeds=range(1, 11), progress=False, plant_fmu=plant_fmu, estimator_fmu=estimator_fmu), out


@pytest.mark.parametrize("axis,threshold", [("x", 391.8), ("z", 653.8)])
def test_idle_thresholds_and_chi_square(replication, axis, threshold):
    rep, out = replication
    c = rep.calibrations[axis]
    assert abs(c["threshold"] - threshold) < 0.10 * threshold
    assert c["chi2_decimated"]["statistic"] < c["chi2_decimated"]["critical"]  # normal not rejected
    for key in ("chi2_all", "chi2_decimated"):  # reported as in Table 3: the 5 % critical value of its dof
        assert c[key]["critical"] == pytest.approx(stats.chi2.ppf(0.95, c[key]["dof"]), rel=1e-9, abs=0)
    assert c["chi2_all"]["dof"] > 20
    assert rep.idle_false_alarms[axis] == 0                                  # the figure's idle run
    # The autocorrelation-aware prediction is checked against alarms counted at lower thresholds.
    for check in c["check"]:
        if check["predicted"] > 5:
            assert abs(check["counted"] - check["predicted"]) < 4 * math.sqrt(check["predicted"]) + 2
            assert check["counted"] > 10 * check["independent"]  # independence is far off
    assert load_parameters(out / f"calibration_{axis}.json")["threshold"] == c["threshold"]


def test_paper_collision_results_over_seeds(replication):
    rep, _ = replication
    s7, s5, s3, sz = (rep.summary(n) for n in ("drill_7mm_x", "drill_5mm_x", "drill_3mm_x", "long_drill_3mm_z"))
    assert s7["detected"] == s7["runs"] == 10
    mean, lo, hi = s7["latency_ms"]
    assert abs(mean - 2.9) < 1.0 and 1.9 <= lo and hi <= 3.9        # the paper's 2.9 ms +- 1 ms
    assert s5["detected"] >= s5["runs"] // 2                          # near the threshold: most seeds
    assert s3["detected"] == 0
    assert sz["detected"] == sz["runs"] and sz["detections_per_run"] == 2.0  # exceeds twice


def test_stop_reaction_matches_braking_energy_balance(replication):
    rep, _ = replication
    free, stop, pred = rep.obstacle["obstacle_x"], rep.obstacle["obstacle_x_stop"], rep.obstacle["prediction"]
    assert stop["peak_force"] < 0.92 * free["peak_force"]
    assert stop["travel_after_contact"] < free["travel_after_contact"] - 1e-4
    assert stop["peak_force"] == pytest.approx(pred["braking_peak_force"], rel=0.02)
    assert stop["travel_after_contact"] == pytest.approx(pred["braking_travel"], rel=0.02)
    assert free["peak_force"] <= pred["pushing_peak_force"]
    assert abs(stop["final_force"]) < 100.0 < free["final_force"]  # category 1: no push after the stop


def test_figures_are_written(replication, tmp_path):
    from dobguard.replication.report import figures
    _, out = replication
    paths = figures(out, tmp_path)
    assert {p.name for p in paths} == {"fig4_idle.png", "fig5_histogram.png", "fig6_x_collisions.png",
                                       "fig7_z_collision.png", "fig8_zoom_7mm.png", "obstacle_stop.png"}
    assert all(p.stat().st_size > 10_000 for p in paths)


# ------------------------------------------------------------------ bad input
def test_bad_scenarios_give_clear_errors(bench, tmp_path):
    with pytest.raises(ScenarioError, match="unknown scenario 'drill_9mm_x'"):
        get_scenario("drill_9mm_x")
    with pytest.raises(ScenarioError, match="unknown impact preset 'drill_9mm'"):
        bench.run(Scenario("s", impact="drill_9mm"))
    with pytest.raises(ScenarioError, match="unknown axis preset 'y'"):
        bench.run(Scenario("s", axis="y"))
    with pytest.raises(ScenarioError, match=r"inconsistent step sizes: plant sample_time 0.00025 s, "
                                            r"estimator sample_time 0.000125 s"):
        bench.run(Scenario("s", plant={"sample_time": 0.00025}))
    with pytest.raises(ScenarioError, match="unknown estimator parameter\\(s\\) treshold"):
        bench.run(Scenario("s", estimator={"treshold": 1.0}))
    with pytest.raises(ScenarioError, match="not a positive multiple"):
        bench.run(Scenario("s", duration=0.0001))
    with pytest.raises(FileNotFoundError, match="FMU not found: .*missing.fmu"):
        Bench(tmp_path / "missing.fmu")


def test_cli_run_and_its_errors(tmp_path, capsys):
    assert cli(["run", "drill_7mm_x", "--csv", str(tmp_path / "r.csv")]) == 0
    out = capsys.readouterr().out
    assert "collision detected" in out and (tmp_path / "r.csv").exists()
    assert cli(["run", "no_such_scenario"]) == 2
    assert "unknown scenario 'no_such_scenario'" in capsys.readouterr().err


def test_calibrate_from_a_trace_file(tmp_path, capsys, bench):
    r = bench.run(get_scenario("idle_x"))
    trace = tmp_path / "trace.csv"
    with open(trace, "w") as fh:
        fh.write("time,current_ref,position\n")
        for t, i, z in zip(r["time"], r["plant.current_ref"], r["plant.position"]):
            fh.write(f"{float(t)!r},{float(i)!r},{float(z)!r}\n")
    assert cli(["calibrate", "--trace", str(trace), "--out", str(tmp_path / "cal.json")]) == 0
    assert "chi-square" in capsys.readouterr().out
    from_trace = load_parameters(tmp_path / "cal.json")
    assert 300 < from_trace["threshold"] < 500
    # the same idle run calibrated on the bench (the command's default path): the same thresholds
    assert cli(["calibrate", "--axis", "x", "--seeds", "1", "--out", str(tmp_path / "bench.json")]) == 0
    assert "chi-square" in capsys.readouterr().out
    on_bench = load_parameters(tmp_path / "bench.json")
    for name in ("threshold", "threshold_lower", "consecutive"):
        assert on_bench[name] == pytest.approx(from_trace[name], rel=1e-12), name
    bad = tmp_path / "bad.csv"
    bad.write_text("time,current_ref,position\n0,1,0\n0.000125,x,0\n")
    assert cli(["calibrate", "--trace", str(bad)]) == 2
    assert "bad.csv:3: column 'current_ref': not a number" in capsys.readouterr().err


def test_a_streamed_runs_summary_keeps_the_first_contact_and_detection_across_chunks(tmp_path):
    """A run longer than one chunk: a later chunk's contact or alarm must not replace the first ones
    (`dobguard run --out` prints the latency from them)."""
    from dobguard.bench.master import DTYPE, RunSummary

    def chunk(t0, contact_at, alarm_at):
        c = np.zeros(10, DTYPE)
        c["time"] = t0 + np.arange(10) * 0.001
        if contact_at is not None:
            c["plant.contact"][contact_at:] = True
        if alarm_at is not None:
            c["estimator.collision"][alarm_at:] = True
            c["estimator.detection_time"][alarm_at:] = c["time"][alarm_at]
        # the first chunk holds the run's peak (-100 N: the largest magnitude), the last a smaller one
        c["plant.force_collision_true"] = -(np.arange(10) + 1.0) * (10.0 if t0 == 0.0 else 1.0)
        return c

    s = RunSummary("x", tmp_path / "r.csv")
    s.update(chunk(0.0, 7, 9))
    s.update(chunk(1.0, 2, 3))   # a second contact and alarm, earlier in their chunk
    assert s.first_contact_time == pytest.approx(0.007) and s.detection_time == pytest.approx(0.009)
    assert s.rows == 20 and s.end_time == pytest.approx(1.009) and s.peak_force_collision_true == pytest.approx(100.0)


def test_the_master_clears_the_cutting_signal_when_the_cut_ends(bench):
    """The NC's cutting signal goes to the estimator when it changes, both ways: after the cut ends
    (0.5 s) detector 1's bank, muted while cutting, hears the residuals again.  Against the offline
    core fed the plant's own cutting output (row k of the bench = the estimate of sample k-1)."""
    glr = {"detector": 1, "glr_mean": -14.0, "glr_sigma": 5.0, "glr_threshold": 1e3, "velocity_deadband": 0.01}
    sc = get_scenario("cutting_200N_x")
    r = bench.run(sc, glr)
    n = sc.steps()
    core = BallScrewAxis(**sc.plant_parameters()).simulate(n)
    assert core["cutting"].any() and not core["cutting"][-1]  # the cut starts and ends inside the run
    est = CollisionEstimator(**{**sc.estimator_parameters(), **glr}).run(core["current_ref"], core["position"],
                                                                         cutting=core["cutting"])
    np.testing.assert_array_equal(r["estimator.glr_statistic"][1:], est.statistic[:-1])
    after = np.flatnonzero(core["cutting"])[-1] + 200  # past the pause, the bank's windows refilled
    assert np.abs(est.statistic[after:]).max() > 0.5  # the bank hears the residuals again
