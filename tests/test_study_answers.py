"""What-if studies whose answers are right (issue 40): sensitivity by SALib on the factors' own names, a
table for every axis a study varies, a spec refused before it runs, one results file per study, and the
work of a study shared and batched (each configuration calibrated once, the same rows)."""

import csv
import dataclasses
import math
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from dobguard.studies.design import StudyError
from dobguard.studies.runner import StudySpec, read_results, run_study
from dobguard.studies.report import study_report

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = ROOT / "dobguard" / "data" / "studies"

# The Ishigami function (a = 7, b = 0.1) on three axes scaled to [-pi, pi]: first-order indices
# 0.314, 0.442, 0; total 0.558, 0.442, 0.244 (Sobol' & Levitan 1999; the third factor acts only
# through its interaction with the first, which only the total index sees).
ISHIGAMI = {"feed_rate": (0.314, 0.558), "k": (0.442, 0.442), "cutoff": (0.0, 0.244)}
RANGES = {"feed_rate": (0.1, 0.7), "k": (1.0, 7.0), "cutoff": (1000.0, 3000.0)}


def _x(point, name):
    lo, hi = RANGES[name]
    return -math.pi + 2 * math.pi * (point[name] - lo) / (hi - lo)


def ishigami(point):
    x1, x2, x3 = (_x(point, n) for n in ("feed_rate", "k", "cutoff"))
    return {"latency": math.sin(x1) + 7 * math.sin(x2) ** 2 + 0.1 * x3 ** 4 * math.sin(x1), "detected": 1.0}


def _axes(fixed_first=True):
    """As drift.toml has them: axes with one value (constants) before and between the varied ones."""
    varied = {n: {"min": lo, "max": hi} for n, (lo, hi) in RANGES.items()}
    fixed = {"detector": ["glr"], "budget": [0.001], "drill_diameter": [0.007]}
    if fixed_first:
        return {**fixed, "feed_rate": varied["feed_rate"], "adapt": [False], "k": varied["k"],
                "cutoff": varied["cutoff"]}
    return {**varied, **fixed}


def _table(text: str, heading: str) -> dict[str, list[str]]:
    """The rows of the Markdown table under ``heading``: first cell -> the other cells."""
    lines = text.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("## ") and heading in line)
    rows = {}
    for line in lines[start + 1:]:
        if line.startswith("## "):
            break
        if line.startswith("| ") and not line.startswith("|---"):
            cells = [c.strip() for c in line.strip("|").split("|")]
            rows[cells[0]] = cells[1:]
    return rows


def _interval(cell: str) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """``S1 [lo, hi] / ST [lo, hi]`` -> ((S1, lo, hi), (ST, lo, hi))."""
    nums = [float(x) for x in re.findall(r"-?\d+\.\d+", cell)]
    return tuple(nums[:3]), tuple(nums[3:6])


@pytest.mark.parametrize("fixed_first", [True, False])
def test_sobol_indices_land_on_the_factors_names_within_salibs_intervals(tmp_path, fixed_first):
    """The Ishigami function through the study's own design, results file and report, with axes of
    one value among the varied ones (what put drift.toml's indices on the wrong names: the design's
    column i counted the constant axes, the report's did not).  Each analytic index lies in the
    interval the report prints on its factor's row; the constants are no factors (no rows, no runs)."""
    spec = StudySpec(name="ishigami", axes=_axes(fixed_first), mode="saltelli", samples=512, sample_seed=3,
                     outputs=("detected", "latency"))
    assert spec.factors() == ["feed_rate", "k", "cutoff"]
    assert len(spec.points()) == 512 * (3 + 2)
    out = run_study(spec, tmp_path / "ishigami.csv", evaluate=ishigami, progress=False)
    study_report(out)
    text = (tmp_path / "ishigami" / "report.md").read_text()
    table = _table(text, "Sobol' indices")
    assert set(table) == {"factor", *ISHIGAMI}  # the header row and the three factors, nothing else
    col = table["factor"].index("latency")
    for name, (first, total) in ISHIGAMI.items():
        (s1, lo1, hi1), (st, lot, hit) = _interval(table[name][col])
        assert lo1 <= first <= hi1, (name, s1, lo1, hi1)
        assert lot <= total <= hit, (name, st, lot, hit)
    assert table["feed_rate"][table["factor"].index("detected")] == "constant"
    assert "too small" not in text


def test_the_runs_are_paired_by_their_block_names_as_salib_orders_them():
    """The analysis hands SALib the outputs in its own order (A, AB_1..AB_d, B per base row) whatever
    order the results file holds them in (points finish in any order on Dask): the indices equal
    SALib's on the design's order, bit for bit."""
    from SALib.analyze import sobol

    from dobguard.studies.analysis import sobol_analysis

    spec = StudySpec(name="i", axes=_axes(), mode="saltelli", samples=64, sample_seed=5)
    rows = [{**p, **ishigami(p), "error": ""} for p in spec.points()]
    y = np.array([r["latency"] for r in rows])
    problem = {"num_vars": 3, "names": ["feed_rate", "k", "cutoff"], "bounds": [[0.0, 1.0]] * 3}
    direct = sobol.analyze(problem, y, calc_second_order=False, num_resamples=200, conf_level=0.95, seed=1)
    shuffled = [rows[i] for i in np.random.default_rng(0).permutation(len(rows))]
    ours = sobol_analysis(shuffled, "latency")
    assert sorted(ours["factors"]) == ["cutoff", "feed_rate", "k"] and ours["base_rows"] == 64
    for i, f in enumerate(["feed_rate", "k", "cutoff"]):
        assert ours[f]["first"] == direct["S1"][i] and ours[f]["total"] == direct["ST"][i]
        assert ours[f]["first_conf"] == direct["S1_conf"][i] and ours[f]["total_conf"] == direct["ST_conf"][i]


def test_a_design_too_small_for_its_intervals_is_said(tmp_path):
    """Four base rows give intervals wider than the indices and indices outside [0, 1]: the report says
    the design is too small, naming the output and the factor."""
    spec = StudySpec(name="tiny", axes=_axes(), mode="saltelli", samples=4, sample_seed=3,
                     outputs=("detected", "latency"))
    study_report(run_study(spec, tmp_path / "tiny.csv", evaluate=ishigami, progress=False))
    text = (tmp_path / "tiny" / "report.md").read_text()
    assert "**The design is too small for these intervals**" in text
    assert re.search(r"- latency: (feed_rate|k|cutoff): (first|total)-order index", text)


def test_morris_screening_ranks_a_known_linear_function(tmp_path):
    """Morris by SALib through the same path: y = 3 k + 0 cutoff + feed_rate^2 on unit ranges; mu* is
    the mean absolute elementary effect per unit of a factor's range: 3 for k exactly, 0 for the
    cutoff, and feed_rate's in between (its effect varies: sigma > 0)."""
    axes = {"detector": ["paper"], "k": {"min": 1.0, "max": 2.0}, "cutoff": {"min": 1000.0, "max": 2000.0},
            "feed_rate": {"min": 0.1, "max": 0.6}}
    spec = StudySpec(name="morris", axes=axes, mode="morris", samples=20, sample_seed=2, outputs=("latency",))
    assert len(spec.points()) == 20 * (3 + 1)

    def f(p):
        u = (p["feed_rate"] - 0.1) / 0.5
        return {"latency": 3.0 * p["k"] + 0.0 * p["cutoff"] + u * u}

    study_report(run_study(spec, tmp_path / "m.csv", evaluate=f, progress=False))
    text = (tmp_path / "m" / "report.md").read_text()
    table = _table(text, "Morris screening")
    mu = {name: float(cells[0].split()[0]) for name, cells in table.items() if name != "factor"}
    assert mu["k"] == pytest.approx(3.0, abs=1e-9) and mu["cutoff"] == 0.0 and 0.3 < mu["feed_rate"] < 2.0
    assert list(mu) == ["k", "feed_rate", "cutoff"]  # ranked by mu*
    sigma = {name: float(cells[0].split("sigma ")[1]) for name, cells in table.items() if name != "factor"}
    assert sigma["k"] < 1e-12 and sigma["feed_rate"] > 0.1


# ------------------------------------------------------------------ every example, reduced
@pytest.fixture(scope="module")
def dist(tmp_path_factory, native_plant, native_estimator):
    """A dist folder with the native bench FMUs (what a study loads with build = native)."""
    folder = tmp_path_factory.mktemp("dist")
    (folder / "native").mkdir()
    shutil.copy(native_plant[2], folder / "native" / "BallScrewAxis.fmu")
    shutil.copy(native_estimator[2], folder / "native" / "CollisionEstimator.fmu")
    return folder


def reduced(spec: StudySpec, fmu_dir) -> StudySpec:
    """A shipped study at a reduced size: at most two levels an axis (the varied ones stay varied),
    four samples of a sampled design."""
    axes = {}
    for n, v in spec.axes.items():
        axes[n] = v[:2] if isinstance(v, list) else ({**v, "num": min(v["num"], 2)} if "num" in v else v)
    return dataclasses.replace(spec, axes=axes, samples=min(spec.samples, 4), fmu_dir=str(fmu_dir), build="native")


@pytest.mark.parametrize("name", ["small", "tradeoff", "detectors", "drift", "sensitivity", "full"])
def test_every_example_study_reports_each_axis_it_varies(tmp_path, dist, name):
    """Each shipped bench study at a reduced size: its report has a table for every axis it varies but
    the seed (detectors.toml gave one row, `seed | nan`, before), and its sensitivity section names
    every factor (the seed too); nothing is reported of the axes it holds at one value."""
    spec = reduced(StudySpec.from_toml(EXAMPLES / f"{name}.toml"), dist)
    out = run_study(spec, tmp_path / f"{name}.csv", serial=True, progress=False)
    rows = read_results(out)
    assert rows and all(r["error"] == "" for r in rows), [r["error"] for r in rows if r["error"]][:3]
    study_report(out)
    text = (tmp_path / name / "report.md").read_text()
    factors = [n for n, v in spec.axes.items() if isinstance(v, dict) or len(v) > 1]
    assert factors
    from dobguard.studies.runner import TABLE

    for f in factors:
        if f != "seed":
            assert f"## {TABLE[f].heading}" in text, f
    sensitivity = _table(text, "Sensitivity")
    assert set(sensitivity) - {"factor"} == set(factors)
    constants = [n for n in spec.axes if n not in factors]
    for c in constants:
        assert f"## {TABLE[c].heading}" not in text and c not in sensitivity
    assert f"Axes varied: {', '.join(f'`{f}`' for f in [a for a in TABLE if a in factors])}." in text
    if name == "tradeoff":  # its question: the settings' Pareto front (one drill size: no size figure)
        assert (tmp_path / name / "tradeoff.png").exists() and "## Trade-off of the detector settings" in text
        assert not (tmp_path / name / "detection_probability.png").exists()
    if name == "detectors":  # the question of detectors.toml: each detector setting side by side
        assert (tmp_path / name / "settings.png").exists() and not (tmp_path / name / "detection_probability.png").exists()
        det = _table(text, "## detector")
        assert set(det) == {"level", "glr", "paper"}


def test_the_machine_example_study_gets_the_machine_report(tmp_path, monkeypatch):
    """machine_offset.toml at a reduced size, and `dobguard report` of its CSV: the machine's report
    (it was `KeyError: 'feed_rate'`, exit 1), every varied axis a column of its summary."""
    from conftest import native_or_skip

    import dobguard.fmi.builds as builds
    from dobguard.cli import main
    from dobguard.machine.bench import machine_fmus
    from dobguard.studies.machine import MachineStudy, run_machine_study

    dest = tmp_path / "dist"
    native_or_skip(lambda: machine_fmus("native", dest))
    monkeypatch.setattr(builds, "DIST", dest)
    study = MachineStudy.from_toml(EXAMPLES / "machine_offset.toml")
    study = dataclasses.replace(study, axes={"program": ["pocket_drill"], "offset_error": [0.0, -0.021],
                                             "stop": [False, True], "seed": [1]}, build="native")
    out = run_machine_study(study, tmp_path / "mo.csv", serial=True, progress=False)
    assert main(["report", str(out)]) == 0
    summary = (tmp_path / "mo" / "summary.md").read_text()
    assert "Axes varied: `offset_error`, `stop` (" in summary
    header = next(line for line in summary.splitlines() if line.startswith("| program"))
    assert "offset_error [mm]" in header and "stop [0/1]" in header
    assert sum(1 for line in summary.splitlines() if line.startswith("| pocket_drill")) == 4
    assert (tmp_path / "mo" / "peak_force_vs_offset_error.png").exists()


# ------------------------------------------------------------------ refused before it runs
BAD = [
    ('detector = ["GLR"]', "axis 'detector': 'GLR' is not one of 'paper', 'glr'"),
    ('[study]duration = 0.5501', "[study] duration 0.5501 s is not a positive whole multiple of the sample time"),
    ("estimator_step = [0.0003]", "axis 'estimator_step': 0.0003 is not a positive whole multiple of the sample time"),
    ("k = [0.0, -1.0]", "axis 'k': 0.0 is not > 0"),
    ('impact = ["drill_9mm"]', "axis 'impact': 'drill_9mm' is not one of 'none', 'drill_7mm_x'"),
    ('detector = ["glr"]\nbudget = [0.0]', "axis 'budget': 0.0 with detector 'glr': detector 1 needs a budget > 0"),
    ('[study]kind = "machin"', "[study] kind 'machin' is not 'bench' (the default) or 'machine'"),
    ('[study]name = "../../escaped"', "[study] name '../../escaped' is not a plain file name"),
]


@pytest.mark.parametrize("line,message", BAD)
def test_a_bad_spec_is_refused_before_anything_runs_naming_file_axis_and_value(tmp_path, monkeypatch, capsys,
                                                                             line, message):
    """Each of these passed the check and then failed every point (exit 1), named an internal hash, ran
    at another budget, or wrote outside dist/studies/: now exit 2 before any work, one line naming the
    file, the key or axis and the value, and nothing written."""
    from dobguard.cli import main

    study, axes = ("", line) if not line.startswith("[study]") else (line[len("[study]"):], "")
    if "impact" in axes:
        body = f"[study]\nname = \"t\"\n{study}\n[axes]\n{axes}\n"
    else:
        body = f"[study]\nname = \"t\"\n{study}\n[axes]\ndrill_diameter = [0.007]\n{axes}\n"
    if "name =" in study:
        body = body.replace('name = "t"\n', "")
    spec = tmp_path / "bad.toml"
    spec.write_text(body)
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr("dobguard.fmi.builds.DIST", tmp_path / "dist")
    assert main(["study", str(spec)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"dobguard study: error: {spec}: ") and message in err, err
    assert len(err.strip().splitlines()) == 1
    assert not (tmp_path / "dist").exists() and not (tmp_path.parent / "escaped.csv").exists()


# ------------------------------------------------------------------ one results file, one study
def test_a_results_file_takes_no_other_studys_points(tmp_path, dist, capsys):
    """small.toml --out a finished file of another study said "resuming" and merged both (342 rows, exit 0):
    every row now names its study (name and digest) and another study's file is refused, naming both;
    the same name with changed axes is another study; a file that names no study is refused too."""
    from dobguard.cli import main

    out = tmp_path / "same.csv"
    a = tmp_path / "a.toml"
    a.write_text(f'[study]\nname = "a"\nbuild = "native"\nfmu_dir = "{dist}"\n[axes]\ndrill_diameter = [0.007]\n'
                 'k = [4.0, 5.0]\n')
    assert main(["study", str(a), "--out", str(out), "--serial"]) == 0
    rows = out.read_text()
    tag = StudySpec.from_toml(a).tag
    assert all(r["study"] == tag for r in csv.DictReader(open(out)))
    b = tmp_path / "b.toml"
    b.write_text(f'[study]\nname = "b"\nbuild = "native"\nfmu_dir = "{dist}"\n[axes]\ndrill_diameter = [0.007]\n'
                 'k = [4.0, 6.0]\n')
    capsys.readouterr()
    assert main(["study", str(b), "--out", str(out), "--serial"]) == 2
    err = capsys.readouterr().err
    assert f"holds the results of study 'a' ({tag}, 2 rows), another study; this is study 'b' (b:" in err
    a.write_text(a.read_text().replace("k = [4.0, 5.0]", "k = [4.0, 6.0]"))  # a, changed
    assert main(["study", str(a), "--out", str(out), "--serial"]) == 2
    assert "the same name with other axes or settings: the spec changed since" in capsys.readouterr().err
    assert out.read_text() == rows  # nothing appended
    old = tmp_path / "old.csv"  # as dobguard wrote results before: no study column
    old.write_text("id,seed,error\n0123456789abcdef,1,\n")
    assert main(["study", str(b), "--out", str(old), "--serial"]) == 2
    assert "holds rows that name no study" in capsys.readouterr().err


# ------------------------------------------------------------------ the work shared and batched
def test_the_shared_work_gives_the_rows_of_points_run_one_by_one(tmp_path, dist):
    """The study's plan (each configuration's calibrations once, its points in batches on one bench
    loaded once) gives every row of each point run alone with its own calibrations."""
    from dobguard.studies import runner

    spec = StudySpec(name="mixed", axes={"drill_diameter": [0.007], "detector": ["paper", "glr"], "budget": [0.01],
                                         "k": [4.0, 5.0]}, fmu_dir=str(dist), build="native")
    before = runner.STATS["prepared"]
    out = run_study(spec, tmp_path / "m.csv", serial=True, progress=False)
    assert runner.STATS["prepared"] - before == 1  # one configuration: one seed, one nominal model
    got = {r["id"]: r for r in read_results(out)}
    points = spec.points()
    assert len(got) == len(points) == 4
    for p in points:
        alone = runner.evaluate_point(p, spec.duration, str(dist), "native")
        for key, value in alone.items():
            if key in ("wall_time", "study"):
                continue
            mine = got[p["id"]][key]
            if isinstance(value, bool):
                value = float(value)
            if isinstance(value, float) and math.isnan(value):
                assert math.isnan(mine), key
            elif isinstance(value, (int, float)):
                assert float(mine) == float(value), key
            else:
                assert str(mine) == str(value), key


def test_each_configuration_is_calibrated_once_on_dask(tmp_path, dist):
    """On two Dask workers each configuration's calibration runs once in the whole study (it ran in
    every worker that got one of its points), and the rows are those of the serial run."""
    from distributed import Client, LocalCluster

    from dobguard.studies import runner

    spec = StudySpec(name="d", axes={"drill_diameter": [0.006, 0.007], "k": [4.0, 5.0], "seed": [1, 2, 3]},
                     fmu_dir=str(dist), build="native")
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster, \
            Client(cluster) as client:
        out = run_study(spec, tmp_path / "dask.csv", scheduler=cluster.scheduler_address, progress=False)
        prepared = sum(client.run(lambda: __import__("dobguard.studies.runner").studies.runner.STATS["prepared"])
                       .values())
    assert prepared == 3  # the seeds: three configurations, twelve points
    serial = run_study(spec, tmp_path / "serial.csv", serial=True, progress=False)
    a = {r["id"]: r for r in read_results(out)}
    b = {r["id"]: r for r in read_results(serial)}
    assert a.keys() == b.keys() and len(a) == 12
    for i in a:
        for key in a[i]:
            if key != "wall_time":
                x, y = a[i][key], b[i][key]
                assert (isinstance(x, float) and math.isnan(x) and math.isnan(y)) or x == y, key


def test_a_study_runs_where_it_is_cheapest():
    """Serial where Dask's start would cost more than it saves (the small example: a few seconds of
    work), Dask where the work is long (the trade-off: 300 orthant predictions), judged from what the
    points share, not from a clock."""
    from dobguard.studies.runner import choose_serial

    small = StudySpec.from_toml(EXAMPLES / "small.toml")
    tradeoff = StudySpec.from_toml(EXAMPLES / "tradeoff.toml")
    serial, seconds = choose_serial(small.points(), small.duration)
    assert serial and seconds < 5
    serial, seconds = choose_serial(tradeoff.points(), tradeoff.duration)
    assert not serial and seconds > 15


def test_a_dask_study_ends_without_a_traceback(tmp_path, dist):
    """A study on Dask's local cluster, from the command line: its output holds no traceback (the
    closing cluster's cut comms were logged as CommClosedError tracebacks after a successful study)."""
    spec = tmp_path / "s.toml"
    spec.write_text(f'[study]\nname = "s"\nbuild = "native"\nfmu_dir = "{dist}"\n[axes]\n'
                    'drill_diameter = [0.006, 0.007]\nseed = [1, 2]\n')
    proc = subprocess.run([sys.executable, "-m", "dobguard.cli", "study", str(spec), "--out", str(tmp_path / "s.csv"),
                           "--workers", "2"], capture_output=True, text=True, cwd=tmp_path, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    text = proc.stdout + proc.stderr
    assert "4 points in" in text and "Traceback" not in text and "CommClosedError" not in text


def test_a_plan_prepares_each_configuration_once_in_this_process():
    """Serially, a preparation runs where its first task needs it and is kept while later tasks use it
    (a configuration's calibrations once, whatever number of batches its points fill); results in the
    tasks' order."""
    from dobguard.studies.execution import Plan, run_plan

    prepared, results = [], []

    def prepare(name):
        prepared.append(name)
        return name.upper()

    plan = Plan(prepare=prepare, run=lambda ready, k: (ready, k), preparations=[("a",), ("b",)],
                tasks=[(0, (1,)), (0, (2,)), (1, (3,)), (0, (4,)), (1, (5,))])
    run_plan(plan, results.append, serial=True)
    assert prepared == ["a", "b"]
    assert results == [("A", 1), ("A", 2), ("B", 3), ("A", 4), ("B", 5)]
