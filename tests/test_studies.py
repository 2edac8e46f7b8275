"""What-if studies (issue 5, in part): spec validation, serial and Dask runs, resume, failures."""

import math
from pathlib import Path

import numpy as np
import pytest

from dobguard.studies.runner import StudyError, StudySpec, read_results, run_study

SMALL = {"drill_diameter": [0.005, 0.007], "feed_rate": [0.5, 0.8333333333333334], "seed": [1]}


def spec(axes=None, fmu_dir=None, **kw):
    s = StudySpec(name="t", axes=dict(axes or SMALL), fmu_dir=fmu_dir, **kw)
    s.validate()
    return s


@pytest.fixture(scope="module")
def fmu_dir(estimator_fmu, plant_fmu):
    # Both FMUs in one folder, as the study runner expects.
    import shutil
    folder = estimator_fmu.parent / "both"
    folder.mkdir(exist_ok=True)
    shutil.copy(estimator_fmu, folder / "CollisionEstimator.fmu")
    shutil.copy(plant_fmu, folder / "BallScrewAxis.fmu")
    return str(folder)


def same(a, b):
    for key in a:
        if key == "wall_time":
            continue
        x, y = a[key], b[key]
        if key == "false_alarms_per_hour":  # Genz's QMC sums differ in the last digits between processes
            assert x == pytest.approx(y, rel=1e-9)
        elif isinstance(x, float) and math.isnan(x):
            assert math.isnan(y)
        else:
            assert x == y, key


def test_local_cluster_equals_serial(tmp_path, fmu_dir):
    s = spec(fmu_dir=fmu_dir)
    run_study(s, tmp_path / "serial.csv", serial=True, progress=False)
    run_study(s, tmp_path / "dask.csv", workers=2, progress=False)  # a real distributed.LocalCluster
    a = {r["id"]: r for r in read_results(tmp_path / "serial.csv")}
    b = {r["id"]: r for r in read_results(tmp_path / "dask.csv")}
    assert a.keys() == b.keys() and len(a) == 4
    for i in a:
        same(a[i], b[i])
    assert all(r["error"] == "" for r in a.values())
    # The physics shows: the 7 mm drill is detected at both feeds.
    assert all(r["detected"] == 1.0 for r in a.values() if r["drill_diameter"] == 0.007)


def test_resume_neither_redoes_nor_loses_points(tmp_path, fmu_dir):
    s = spec(fmu_dir=fmu_dir)
    out = tmp_path / "r.csv"
    run_study(s, out, serial=True, limit=2, progress=False)
    first = read_results(out)
    assert len(first) == 2
    run_study(s, out, serial=True, progress=False)
    rows = read_results(out)
    assert len(rows) == 4 and len({r["id"] for r in rows}) == 4
    for a, b in zip(first, rows[:2]):  # the first two rows are the same rows, untouched
        assert a["id"] == b["id"] and a["wall_time"] == b["wall_time"]
    run_study(s, out, serial=True, progress=False)  # nothing left to do
    assert len(read_results(out)) == 4


def test_a_failing_point_is_recorded_and_the_study_goes_on(tmp_path, fmu_dir, monkeypatch):
    """Every value is checked before the run (a cutoff above 1/h is refused up front, below); a point
    that still fails at run time (here: an FMU step refused, planted) is a row with its error."""
    from conftest import refuse_points

    with pytest.raises(StudyError, match="axis 'cutoff': 9000.0 is not in"):
        spec({"drill_diameter": [0.007], "cutoff": [1500.0, 9000.0]}, fmu_dir=fmu_dir)
    refuse_points(monkeypatch, "cutoff", 3000.0, "refused")
    s = spec({"drill_diameter": [0.007], "cutoff": [1500.0, 3000.0]}, fmu_dir=fmu_dir)
    out = run_study(s, tmp_path / "f.csv", serial=True, progress=False)
    rows = {r["cutoff"]: r for r in read_results(out)}
    assert rows[1500.0]["error"] == "" and rows[1500.0]["detected"] == 1.0
    assert "FmuError" in rows[3000.0]["error"] and "fmi2DoStep (plant)" in rows[3000.0]["error"]


@pytest.mark.parametrize("axes,match", [
    ({"feedrate": [0.5]}, "unknown axis 'feedrate'"),
    ({"feed_rate": []}, "axis 'feed_rate': empty list"),
    ({"feed_rate": {"start": 0.1, "stop": 0.5, "num": 0}}, "axis 'feed_rate': num must be a whole number >= 1"),
    ({"seed": [1.5]}, "axis 'seed': 1.5 is not an integer"),
    ({"k": ["five"]}, "axis 'k': 'five' is not a number"),
    ({"stop_reaction": [1]}, "axis 'stop_reaction': 1 is not true/false"),
    ({"feed_rate": {"min": 0.1, "max": 0.5}}, "needs a sampled mode"),
    ({"drill_diameter": [0.005], "peak_force": [500.0]}, "not both"),
])
def test_bad_specs_fail_before_any_work(axes, match):
    with pytest.raises(StudyError, match=match):
        spec(axes)


def test_study_files_ship_and_validate(tmp_path):
    from pathlib import Path
    root = Path(__file__).resolve().parent.parent / "dobguard" / "data" / "studies"
    small, full = StudySpec.from_toml(root / "small.toml"), StudySpec.from_toml(root / "full.toml")
    assert len(small.points()) == 48 and len(full.points()) == 2000
    assert len(StudySpec.from_toml(root / "sensitivity.toml").points()) == 128 * (6 + 2)
    # drift: its fixed axes (detector, budget, drill) are constants, not factors of the design
    assert len(StudySpec.from_toml(root / "drift.toml").points()) == 16 * (6 + 2)
    assert len(StudySpec.from_toml(root / "tradeoff.toml").points()) == 300
    bad = tmp_path / "bad.toml"
    bad.write_text("[study]\nname = 'x'\ncolour = 'red'\n[axes]\nk = [5.0]\n")
    with pytest.raises(StudyError, match="unknown \\[study\\] key\\(s\\) colour"):
        StudySpec.from_toml(bad)


def test_study_report_plots_from_results(tmp_path, fmu_dir, monkeypatch):
    import matplotlib.figure

    from dobguard.studies.report import study_report
    s = spec({"drill_diameter": [0.005, 0.007], "feed_rate": [0.5, 0.8333333333333334], "k": [4.0, 5.0],
              "seed": [1]}, fmu_dir=fmu_dir)
    out = run_study(s, tmp_path / "s.csv", serial=True, progress=False)
    seen, original = {}, matplotlib.figure.Figure.savefig

    def savefig(self, fname, *args, **kwargs):
        seen[Path(str(fname)).stem] = self
        self.canvas.draw()
        return original(self, fname, *args, **kwargs)

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", savefig)
    paths = study_report(out, tmp_path / "report")
    # the trade-off's setting labels inside its axes (the k=4 one ran off the right edge)
    ax = seen["tradeoff"].axes[0]
    assert len(ax.texts) >= 2
    for text in ax.texts:
        extent, frame = text.get_window_extent(), ax.get_window_extent()
        assert frame.x0 <= extent.x0 and extent.x1 <= frame.x1 and extent.y1 <= frame.y1, text.get_text()
    names = {p.name for p in paths}
    assert {"detection_probability.png", "latency_map.png", "false_alarms.png", "report.md"} <= names
    assert "tradeoff.png" in names
    text = (tmp_path / "report" / "report.md").read_text()
    rows = read_results(out)
    # aggregated tables only, with the values of the rows: per drill diameter, 4 runs each
    for d in (0.005, 0.007):
        sub = [r for r in rows if r["drill_diameter"] == d]
        k = int(sum(r["detected"] for r in sub))
        assert f"| {d * 1e3:g} | 4 | {k}/4 = {k * 25:.0f} % [" in text  # drills in mm
    assert "## Sensitivity" in text and "## Trade-off of the detector settings" in text
    assert text.count("\n| ") < 40  # no row per point


def test_a_study_on_the_native_build_equals_the_pythonfmu_one(tmp_path, fmu_dir, native_plant, native_estimator):
    """`build` in the study: the FMUs of that build in the study's folder; the same rows either way."""
    import shutil
    from pathlib import Path

    (Path(fmu_dir) / "native").mkdir(exist_ok=True)
    shutil.copy(native_plant[2], Path(fmu_dir) / "native" / "BallScrewAxis.fmu")
    shutil.copy(native_estimator[2], Path(fmu_dir) / "native" / "CollisionEstimator.fmu")
    rows = {}
    for build in ("python", "native"):
        run_study(spec(fmu_dir=fmu_dir, build=build), tmp_path / f"{build}.csv", serial=True, progress=False)
        rows[build] = {r["id"]: r for r in read_results(tmp_path / f"{build}.csv")}
    assert rows["python"].keys() == rows["native"].keys() and len(rows["native"]) == 4
    for i in rows["python"]:
        same(rows["python"][i], rows["native"][i])
    with pytest.raises(StudyError, match="build 'c' is not one of native, fmi3, python"):
        run_study(spec(fmu_dir=fmu_dir, build="c"), tmp_path / "x.csv", serial=True, progress=False)


def test_the_corners_of_every_factor_range_fail_no_point(tmp_path, native_plant, native_estimator):
    """Issue 14: no study point may fail on a numerical corner of our own code.  Eight corners of
    the full study's factor ranges (each factor at its minimum or maximum, mixed so every factor
    takes both ends), evaluated on the native bench: zero errors, every row complete."""
    import shutil
    import tomllib
    from pathlib import Path

    from dobguard.studies.runner import DEFAULTS, evaluate_point, point_id

    axes = tomllib.loads((Path(__file__).resolve().parent.parent / "dobguard" / "data" / "studies" / "full.toml")
                         .read_text())["axes"]
    ends = {name: ((v["min"], v["max"]) if isinstance(v, dict) else (min(v), max(v))) for name, v in axes.items()}
    folder = tmp_path / "fmus"
    (folder / "native").mkdir(parents=True)
    shutil.copy(native_plant[2], folder / "native" / "BallScrewAxis.fmu")
    shutil.copy(native_estimator[2], folder / "native" / "CollisionEstimator.fmu")
    names = sorted(ends)
    for r in range(8):
        point = {**DEFAULTS, **{n: ends[n][(r >> (i % 3)) & 1] for i, n in enumerate(names)}}
        point["consecutive"], point["seed"] = int(point["consecutive"]), int(point["seed"])
        point["id"] = point_id(point, 0.55)
        row = evaluate_point(point, 0.55, str(folder), "native")
        assert row["error"] == "", (point, row["error"])
        assert math.isfinite(row["false_alarms_per_hour"]) and row["false_alarms_per_hour"] >= 0


@pytest.mark.parametrize("mode", ["lhs", "sobol"])
def test_space_filling_designs_cover_every_axis(mode):
    """Latin hypercube: each of n equal bins of a range holds exactly one point; Sobol' (n = 2^m):
    every half and quarter of a range holds its share; listed levels all appear, equally often;
    the same seed gives the same points (and ids), so a study resumes."""
    axes = {"feed_rate": {"min": 0.2, "max": 0.8}, "k": [3.5, 4.0, 4.5, 5.0], "seed": {"min": 1, "max": 1000}}
    s = StudySpec(name="d", axes=axes, mode=mode, samples=32, sample_seed=7)
    s.validate()
    pts = s.points()
    assert len(pts) == 32
    f = np.array([p["feed_rate"] for p in pts])
    assert f.min() >= 0.2 and f.max() < 0.8
    bins = np.floor((f - 0.2) / 0.6 * (32 if mode == "lhs" else 4)).astype(int)
    counts = np.bincount(bins, minlength=32 if mode == "lhs" else 4)
    assert np.all(counts == (1 if mode == "lhs" else 8))
    assert sorted(np.unique([p["k"] for p in pts], return_counts=True)[1].tolist()) == [8, 8, 8, 8]
    assert all(isinstance(p["seed"], int) and 1 <= p["seed"] <= 1000 for p in pts)
    assert [p["id"] for p in s.points()] == [p["id"] for p in pts]
    other = StudySpec(name="d", axes=axes, mode=mode, samples=32, sample_seed=8).points()
    assert [p["id"] for p in other] != [p["id"] for p in pts]


def test_a_sampled_design_needs_samples_and_a_grid_no_ranges():
    with pytest.raises(StudyError, match=r"a lhs study needs \[study\] samples >= 1"):
        StudySpec(name="d", axes={"k": [4.0]}, mode="lhs").validate()
    with pytest.raises(StudyError, match="needs a sampled mode"):
        StudySpec(name="d", axes={"feed_rate": {"min": 0.2, "max": 0.8}}).validate()
    with pytest.raises(StudyError, match="mode must be one of 'grid', 'random', 'lhs', 'sobol', 'saltelli'"):
        StudySpec(name="d", axes={"k": [4.0]}, mode="taguchi", samples=4).validate()


@pytest.mark.parametrize("factors", [
    dict(feed_rate=0.5166806802635225, k=5.0, consecutive=2, mass_mismatch=-0.15, damping_mismatch=0.3,
         coulomb_mismatch=0.3, stop_reaction=False, seed=681, drill_diameter=0.0042463654378322255),
    dict(feed_rate=0.8136930291055591, k=3.5, consecutive=4, mass_mismatch=-0.15, damping_mismatch=-0.3,
         coulomb_mismatch=-0.3, stop_reaction=True, seed=864, drill_diameter=0.004701119243925547),
])
def test_the_full_studys_failing_points_now_run(native_plant, native_estimator, tmp_path, factors):
    """Two of the 4 points of dobguard/data/studies/full.toml that failed with scipy's 'The input matrix
    must be symmetric positive semidefinite' (cutoff 1000 rad/s, noise 1.5): their estimated
    autocorrelation gives an indefinite Toeplitz matrix, and the point now completes."""
    import shutil

    from scipy.linalg import toeplitz

    from dobguard.studies import runner as studies
    from dobguard.studies.runner import DEFAULTS, evaluate_point, point_id

    point = {**DEFAULTS, "cutoff": 1000.0, "noise_level": 1.5, **factors}
    point["id"] = point_id(point, 0.55)
    plant, est = studies.configuration(point)
    rho = studies.prepare([point])["rho"]
    n = point["consecutive"]
    assert min(np.linalg.eigvalsh(toeplitz(rho[:m])).min() for m in (n, n + 1)) < 0  # the corner it hit
    folder = tmp_path / "fmus"
    (folder / "native").mkdir(parents=True)
    shutil.copy(native_plant[2], folder / "native" / "BallScrewAxis.fmu")
    shutil.copy(native_estimator[2], folder / "native" / "CollisionEstimator.fmu")
    row = evaluate_point(point, 0.55, str(folder), "native")
    assert row["error"] == "" and math.isfinite(row["false_alarms_per_hour"]) and row["false_alarms_per_hour"] > 0


def test_wilson_aggregates_sensitivity_and_the_pareto_front_on_known_rows():
    """The analysis functions against closed forms and constructed data."""
    from dobguard.studies.analysis import aggregate, first_order_sensitivity, tradeoff, wilson_interval

    lo, hi = wilson_interval(0, 10)
    assert lo == 0.0 and hi == pytest.approx(0.27754, abs=1e-5)           # the textbook 0/10
    for n in range(1, 200):  # the interval holds the rate, at 0 % and 100 % too
        for k in (0, n // 3, n):
            lo, hi = wilson_interval(k, n)
            assert lo <= k / n <= hi
    lo, hi = wilson_interval(7, 10)
    assert (lo, hi) == (pytest.approx(0.39678, abs=1e-5), pytest.approx(0.89221, abs=1e-5))
    rng = np.random.default_rng(2)
    rows = []
    for i in range(400):
        x1, x2 = rng.uniform(), rng.uniform()
        det = float(x1 > 0.5)
        rows.append({"x1": x1, "x2": x2, "k": [4.0, 5.0][i % 2], "consecutive": 3, "cutoff": 1500.0,
                     "detected": det, "latency": 0.002 + 0.001 * x2 if det else math.nan,
                     "false_alarms_per_hour": [3.0, 0.5][i % 2], "y": 10 * x1 + 0.1 * rng.standard_normal(),
                     "error": ""})
    agg = aggregate(rows, "x1")
    assert len(agg) == 5 and sum(a["runs"] for a in agg) == 400
    assert agg[0]["rate"] == 0.0 and agg[-1]["rate"] == 1.0 and agg[-1]["undetected"] == 0
    assert agg[-1]["latency_median"] == pytest.approx(np.median([r["latency"] for r in rows if r["x1"] >= 0.8
                                                                 and r["detected"]]), rel=0.2)
    s = first_order_sensitivity(rows, ["x1", "x2"], "y")
    assert s["x1"] > 0.95 and s["x2"] < 0.05
    front = {f["k"]: f for f in tradeoff(rows)}
    assert front[5.0]["false_alarms_per_hour"] == 0.5 and front[4.0]["false_alarms_per_hour"] == 3.0
    # equal detection, fewer false alarms: only k = 5 is on the front
    assert front[5.0]["pareto"] and not front[4.0]["pareto"]


def test_the_logistic_fit_recovers_known_coefficients_and_brackets_them():
    """Detections drawn from a known logistic model in size and feed: the fit recovers the
    coefficients, and the 95 % band holds the true probability."""
    from dobguard.studies.analysis import logistic_fit

    rng = np.random.default_rng(11)
    size, feed = rng.uniform(0.003, 0.008, 4000), rng.uniform(0.2, 0.83, 4000)
    eta = -12.0 + 2500.0 * size - 3.0 * feed
    det = (rng.uniform(size=4000) < 1 / (1 + np.exp(-eta))).astype(float)
    rows = [{"drill_diameter": s, "feed_rate": f, "detected": d, "error": ""} for s, f, d in zip(size, feed, det)]
    fit = logistic_fit(rows, ["drill_diameter", "feed_rate"])
    assert fit["converged"] and fit["runs"] == 4000
    assert fit["drill_diameter"] == pytest.approx(2500.0, rel=0.1)
    assert fit["feed_rate"] == pytest.approx(-3.0, abs=0.8) and fit["intercept"] == pytest.approx(-12.0, abs=1.5)
    p, lo, hi = fit["predict"]([[0.005, 0.5], [0.007, 0.8]])
    truth = 1 / (1 + np.exp(-(-12.0 + 2500.0 * np.array([0.005, 0.007]) - 3.0 * np.array([0.5, 0.8]))))
    assert np.all(lo <= truth) and np.all(truth <= hi) and np.all(lo < p) and np.all(p < hi)


def test_a_study_sweeps_the_detector_the_budget_and_the_cutting_level(tmp_path, native_plant, native_estimator):
    """The 7 mm drill for both detectors at a budget, in a 400 N cut: detected, thresholds from the
    budget (paper: k from the orthant prediction; detector 1: its own tail fit), no alarm before contact."""
    import shutil

    from dobguard.studies.runner import DEFAULTS, evaluate_point, point_id

    folder = tmp_path / "fmus"
    (folder / "native").mkdir(parents=True)
    shutil.copy(native_plant[2], folder / "native" / "BallScrewAxis.fmu")
    shutil.copy(native_estimator[2], folder / "native" / "CollisionEstimator.fmu")
    rows = {}
    for detector in ("paper", "glr"):
        point = {**DEFAULTS, "drill_diameter": 0.007, "detector": detector, "budget": 0.01, "cutting_level": 400.0}
        point["id"] = point_id(point, 0.55)
        rows[detector] = row = evaluate_point(point, 0.55, str(folder), "native")
        assert row["error"] == "" and row["detected"] and not row["false_alarm"], row
        assert row["false_alarms_per_hour"] == pytest.approx(0.01, rel=1e-3)
    assert 400 < rows["paper"]["threshold"] < 520          # mu + k sigma with k ~ 5.8 (N)
    assert 6.0 < rows["glr"]["threshold"] < 7.5             # innovation sigmas
    assert StudySpec.from_toml(Path(__file__).resolve().parent.parent / "dobguard" / "data" / "studies"
                               / "detectors.toml").points()
    with pytest.raises(StudyError, match="axis 'detector': 'cusum' is not one of 'paper', 'glr'"):
        spec({"detector": ["cusum"], "drill_diameter": [0.007]})


def test_estimator_step_is_a_study_axis(tmp_path, native_plant, native_estimator):
    """`estimator_step`: the point's estimator stepped by a host at that step, its calibration run
    the same way; the 7 mm drill detected at 0.125 and 1 ms, later at 1 ms by more than the hold's
    delay; a step that is not a multiple is refused before the study runs, naming the axis and the step."""
    import shutil
    from pathlib import Path

    folder = tmp_path / "fmus"
    (folder / "native").mkdir(parents=True)
    shutil.copy(native_plant[2], folder / "native" / "BallScrewAxis.fmu")
    shutil.copy(native_estimator[2], folder / "native" / "CollisionEstimator.fmu")
    with pytest.raises(StudyError, match="axis 'estimator_step': 0.0003 is not a positive whole multiple"):
        StudySpec(name="step", axes={"drill_diameter": [0.007], "estimator_step": [0.000125, 0.0003]}).validate()
    s = StudySpec(name="step", axes={"drill_diameter": [0.007], "estimator_step": [0.000125, 0.001]},
                  fmu_dir=str(folder), build="native")
    s.validate()
    rows = {r["estimator_step"]: r for r in read_results(run_study(s, tmp_path / "s.csv", serial=True,
                                                                   progress=False))}
    assert rows[0.000125]["detected"] and rows[0.001]["detected"]
    assert rows[0.001]["latency"] > rows[0.000125]["latency"] + 0.0005


def test_the_report_gives_false_alarms_per_detector_setting_and_units_in_every_header(tmp_path):
    """A drill-size level over two thresholds (292/h at k = 4, 2.92/h at k = 5) is reported as both
    rates, never their mean (147/h, no setting's rate); every factor's heading names its unit and its
    levels are in it (feeds in m/min, drills in mm)."""
    from dobguard.studies.analysis import aggregate
    from dobguard.studies.report import _markdown

    rows = []
    for k, fa in ((4.0, 292.0), (5.0, 2.92)):
        for d in (0.003, 0.005, 0.007):
            for feed in (0.5, 50.0 / 60.0):
                for seed in range(3):
                    rows.append({"id": f"{k}{d}{feed}{seed}", "k": k, "consecutive": 3, "cutoff": 1500.0,
                                 "drill_diameter": d, "feed_rate": feed, "seed": seed, "detected": 1.0,
                                 "latency": 0.003, "false_alarms_per_hour": fa, "error": ""})
    by_size = {a["level"]: a for a in aggregate(rows, "drill_diameter")}
    assert [s for s, _ in by_size["0.003"]["false_alarms_by_setting"]] == [{"k": 4.0}, {"k": 5.0}]
    assert [v for _, v in by_size["0.003"]["false_alarms_by_setting"]] == [292.0, 2.92]
    assert math.isnan(by_size["0.003"]["false_alarms_per_hour"])
    by_k = {a["level"]: a for a in aggregate(rows, "k")}
    assert by_k["4"]["false_alarms_per_hour"] == 292.0  # one setting per level: its rate
    text = _markdown(rows, rows, ["feed_rate", "drill_diameter", "k", "seed"], None, tmp_path, []).read_text()
    assert "## drill_diameter [mm]" in text and "## feed_rate [m/min]" in text and "## k [sigma]" in text
    size_rows = [line for line in text.splitlines() if line.startswith("| 3 |")]
    assert size_rows and "292 (k=4); 2.92 (k=5)" in size_rows[0] and "147" not in text
    assert any(line.startswith("| 30 |") for line in text.splitlines())  # 0.5 m/s
    assert any(line.startswith("| 50 |") for line in text.splitlines())  # 0.8333 m/s


def test_a_study_row_says_what_hit_the_axis():
    """The impact column of a drill or pulse point names it (it said 'none', the idle preset)."""
    from dobguard.studies.runner import DEFAULTS, evaluate_point

    bad = {**DEFAULTS, "drill_diameter": 0.007, "id": "x", "axis": "no-such-axis"}  # fails at once
    assert evaluate_point(bad, 0.1)["impact"] == "drill"
    assert evaluate_point({**DEFAULTS, "peak_force": 500.0, "id": "y", "axis": "w"}, 0.1)["impact"] == "half_sine"
    assert evaluate_point({**DEFAULTS, "id": "z", "axis": "w"}, 0.1)["impact"] == "none"


def test_the_mismatch_figure_joins_bin_means_in_order_not_the_random_points():
    """A random design's points joined in the order of x drew a tangle (the other factors vary
    too): the line now goes through at most 8 bin means, increasing in x, each the mean of its bin."""
    from dobguard.studies.report import binned_means

    rng = np.random.default_rng(3)
    rows = [{"mass_mismatch": float(m), "idle_mean": float(-100 * m + 20 * rng.standard_normal())}
            for m in rng.uniform(-0.15, 0.15, 300)]
    centres, means = binned_means(rows, "mass_mismatch", "idle_mean")
    assert 2 <= len(centres) <= 8 and all(a < b for a, b in zip(centres, centres[1:]))
    x = np.array([r["mass_mismatch"] for r in rows])
    y = np.array([r["idle_mean"] for r in rows])
    first = x <= np.quantile(x, 1 / 8)
    assert centres[0] == pytest.approx(x[first].mean()) and means[0] == pytest.approx(y[first].mean())
    assert means[0] > means[-1] + 15  # the trend shows through the noise: slope -100 N per unit


def test_a_point_no_fmu_accepts_is_refused_before_any_run(tmp_path, fmu_dir):
    """A drill of -5 mm (the plant's tool_diameter has a declared range) or a missing fmu_dir made
    every point fail and the study exit 0: now the study refuses before it starts, naming why: the
    axis's own range, or the FMU parameter a point would set and the axis that sets it."""
    out = tmp_path / "s.csv"
    with pytest.raises(StudyError, match=r"axis 'drill_diameter': -0.005 is not in \(0, 1\]"):
        run_study(spec({"drill_diameter": [0.007, -0.005]}, fmu_dir=fmu_dir), out, serial=True, progress=False)
    with pytest.raises(StudyError, match=r"the point with noise_level = 100000.0.*plant parameter 'noise_force_std' "
                                         r"\(set by axis 'noise_level'\) = 13000000.0 is outside its declared range"):
        run_study(spec({"noise_level": [1.0, 1e5]}, fmu_dir=fmu_dir), out, serial=True, progress=False)
    assert not out.exists()
    with pytest.raises(StudyError, match="fmu_dir '/no/such/folder' is not a folder"):
        run_study(spec(fmu_dir="/no/such/folder"), out, serial=True, progress=False)
    assert not out.exists()


def test_ctrl_c_in_a_dask_study_is_one_line_and_the_study_resumes(tmp_path, native_plant, native_estimator):
    """Ctrl-C at a terminal reaches the whole process group: the workers printed five tracebacks.
    Now: one line, exit 130, the finished points kept, and the same command resumes."""
    import os
    import signal
    import subprocess
    import sys
    import time

    import shutil

    fmu_dir = tmp_path / "fmus"  # the native FMUs under the pythonfmu names the study loads
    fmu_dir.mkdir()
    shutil.copy(native_plant[2], fmu_dir / "BallScrewAxis.fmu")
    shutil.copy(native_estimator[2], fmu_dir / "CollisionEstimator.fmu")
    toml = tmp_path / "s.toml"
    toml.write_text(f'[study]\nname = "ctrl_c"\nduration = 0.1\nfmu_dir = "{fmu_dir}"\n[axes]\n'
                    'drill_diameter = [0.005, 0.006, 0.007]\nseed = {start = 1, stop = 40, num = 40}\n')
    out = tmp_path / "s.csv"
    cmd = [sys.executable, "-m", "dobguard.cli", "study", str(toml), "--workers", "2", "--out", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    deadline = time.time() + 120
    while time.time() < deadline and (not out.exists() or len(out.read_text().splitlines()) < 3):
        time.sleep(0.2)
    os.killpg(proc.pid, signal.SIGINT)  # what a terminal's Ctrl-C does: every process of the group
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err[-3000:]
    assert "interrupted; the points finished so far are in its results file" in err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err[-3000:]
    kept = read_results(out)
    assert 1 <= len(kept) < 120 and all(r["error"] == "" for r in kept)
    again = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stderr[-3000:]
    assert f"resuming, {len(kept)} of 120 points" in again.stdout and len(read_results(out)) == 120


def test_latency_quartiles_are_over_the_detected_runs_of_a_level():
    """A level with undetected runs (latency NaN): the quartiles are the detected runs' (with the
    undetected ones in, they were NaN and the report showed none)."""
    from dobguard.studies.analysis import aggregate

    rng = np.random.default_rng(8)
    rows = []
    for i in range(60):
        det = float(i % 3 != 0)  # a third undetected at every level
        rows.append({"id": str(i), "level_x": float(i % 2), "detected": det, "error": "",
                     "latency": float(0.002 + 0.004 * rng.uniform()) if det else math.nan,
                     "false_alarms_per_hour": 1.0})
    for a in aggregate(rows, "level_x"):
        lats = [r["latency"] for r in rows if r["level_x"] == float(a["level"]) and r["detected"] == 1.0]
        assert a["undetected"] == 10 and a["detected"] == 20
        assert a["latency_median"] == pytest.approx(float(np.median(lats)))
        assert a["latency_q1"] == pytest.approx(float(np.quantile(lats, 0.25)))
        assert a["latency_q3"] == pytest.approx(float(np.quantile(lats, 0.75)))


def test_equal_detector_settings_both_stay_on_the_pareto_front():
    """Dominated means another setting is at least as good in both and better in one: two settings
    with the same rate and false alarms do not knock each other off the front."""
    from dobguard.studies.analysis import tradeoff

    rows = []
    for k, fa, hits in ((4.0, 3.0, 9), (4.5, 3.0, 9), (5.0, 3.0, 5), (6.0, 0.1, 2)):
        for i in range(10):
            rows.append({"k": k, "consecutive": 3, "cutoff": 1500.0, "detected": float(i < hits),
                         "false_alarms_per_hour": fa, "error": ""})
    front = {f["k"]: f["pareto"] for f in tradeoff(rows)}
    assert front == {4.0: True, 4.5: True, 5.0: False, 6.0: True}


def test_quantile_bins_hold_each_value_once():
    """A continuous factor's bins are [lo, hi) but the last [lo, hi]: the quantile edges are values
    of the rows themselves, and a bin closed on both sides counted an edge's rows twice."""
    from dobguard.studies.analysis import levels

    rng = np.random.default_rng(9)
    rows = [{"x": float(v)} for v in rng.uniform(0, 1, 101)]
    x = np.array([r["x"] for r in rows])
    bins = levels(rows, "x", max_levels=8, bins=5)
    assert len(bins) == 5
    counts = np.sum([member(x) for _, member in bins], axis=0)
    assert counts.min() == 1 and counts.max() == 1  # every row in exactly one bin


def test_a_machine_changed_after_its_calibration_is_a_study_axis(tmp_path, native_plant, native_estimator):
    """``drift_damping``: the plant's viscous friction 30 % above the machine the calibrations were made
    on; detector 1 with the fixed model alarms before the 7 mm drill's contact, with the adaptation it does
    not and detects the drill; the report ranks the measured false alarm."""
    import shutil

    from dobguard.studies.runner import DEFAULTS, drifted_plant, evaluate_point, point_id

    folder = tmp_path / "fmus"
    (folder / "native").mkdir(parents=True)
    shutil.copy(native_plant[2], folder / "native" / "BallScrewAxis.fmu")
    shutil.copy(native_estimator[2], folder / "native" / "CollisionEstimator.fmu")
    rows = {}
    for adapt in (False, True):
        point = {**DEFAULTS, "drill_diameter": 0.007, "detector": "glr", "budget": 0.001, "drift_damping": 0.3,
                 "adapt": adapt}
        point["id"] = point_id(point, 0.55)
        rows[adapt] = evaluate_point(point, 0.55, str(folder), "native")
        assert rows[adapt]["error"] == "", rows[adapt]
    assert rows[False]["false_alarm"] and not rows[False]["detected"]
    assert rows[True]["detected"] and not rows[True]["false_alarm"]
    point = {**DEFAULTS, "drift_mass": -0.1, "drift_noise": 0.2, "damping_rate": 5.0}
    assert drifted_plant(point, {"mass_stage": 55.0}) == pytest.approx(
        {"mass_stage": 49.5, "screw_inertia": 0.9 * DEFAULTS_PLANT()["screw_inertia"],
         "noise_force_std": 1.2 * DEFAULTS_PLANT()["noise_force_std"], "damping_rate": 5.0})
    spec = StudySpec.from_toml(Path(__file__).resolve().parent.parent / "dobguard" / "data" / "studies" / "drift.toml")
    assert len(spec.points()) == 16 * (len(spec.factors()) + 2) and len(spec.factors()) == 6


def DEFAULTS_PLANT():
    from ballscrew_axis.variables import DEFAULTS

    return DEFAULTS
