"""dobguard verify-budget: the budget counted over idle hours on seeds the calibration never used.

References: the exact Poisson interval's published values (Garwood 1936; the 95 % table of any
statistics handbook), the idle counts of budget.idle_counts run directly on each task's seed, and
the resumed run against the uninterrupted one.
"""

import json

import pytest

from dobguard.studies import verify
from dobguard.detection.budget import BudgetCalibration, TailModel, idle_counts


@pytest.mark.parametrize("count, lower, upper", [(0, 0.0, 3.689), (1, 0.02532, 5.572), (10, 4.7954, 18.390),
                                                 (100, 81.364, 121.63)])
def test_the_poisson_interval_is_the_exact_one(count, lower, upper):
    lo, hi = verify.poisson_interval(count)
    # the table gives four or five digits
    assert lo == pytest.approx(lower, rel=5e-4, abs=1e-9) and hi == pytest.approx(upper, rel=5e-4)


def calibration(threshold=3.4):
    """A detector-1 calibration whose low threshold raises alarms within minutes (x axis)."""
    tail = TailModel(c0=21.0, c1=1.0, levels=[3.5, 4.0, 4.5], counts=[4000, 900, 150], hours=1.0)
    return BudgetCalibration(
        axis="x", budget=1e-3, sample_time=0.000125, order=1, glr_mean=-14.7, glr_sigma=45.0,
        whitening=[0.9] + [0.0] * 15, velocity_deadband=0.02, glr_threshold=threshold, whiteness=[0.0] * 10,
        tail=tail, paper_rule={"mean": -14.7, "std": 81.0, "k": 2.0, "consecutive": 3, "threshold": 150.0,
                               "threshold_lower": -180.0})


def test_each_task_is_an_independent_idle_run_on_its_own_seed(tmp_path):
    cal = calibration()
    cal.save(tmp_path / "budget_x.json")
    res = verify.verify_budget(["x"], hours=0.01, task_hours=0.005, out_dir=tmp_path / "out",
                               calibrations=tmp_path, serial=True, progress=False)["x"]
    rows = [json.loads(line) for line in (tmp_path / "out" / "verify_x.jsonl").read_text().splitlines()]
    assert [r["seed"] for r in rows] == [verify.SEED_BASE, verify.SEED_BASE + 1]
    for r in rows:  # the task's counts are idle_counts' on its seed, with the calibration's parameters
        c = idle_counts("x", cal.glr_parameters(), 0.005, verify.levels_for(cal), r["seed"],
                        rules={"p": (150.0, -180.0, 3)})
        assert (r["counts"], r["detections"], r["paper_budget"]) == (c.counts, c.detections, c.rule_counts["p"])
    assert res["detector_1"]["counted"] == sum(r["detections"] for r in rows) > 0
    assert res["paper_budget"]["counted"] == sum(r["paper_budget"] for r in rows) > 0
    assert res["hours"] == pytest.approx(sum(r["hours"] for r in rows))
    lo, hi = res["detector_1"]["per_hour_95"]
    assert lo < res["detector_1"]["per_hour"] < hi
    # the levels from 5 sigma up to the threshold: here only the threshold (3.4 < 5)
    assert [e["level"] for e in res["levels"]] == [3.4]
    assert (tmp_path / "out" / "verify_budget.md").read_text().count("| x |") == 3


def test_the_levels_run_from_five_sigma_to_the_threshold():
    assert verify.levels_for(calibration(6.1)) == [5.0, 5.25, 5.5, 5.75, 6.0, 6.1]
    assert verify.levels_for(calibration(6.0)) == [5.0, 5.25, 5.5, 5.75, 6.0]


def test_a_stopped_run_resumes_and_a_longer_one_adds_tasks(tmp_path, monkeypatch):
    calibration().save(tmp_path / "budget_x.json")
    kw = dict(task_hours=0.002, out_dir=tmp_path / "out", calibrations=tmp_path, serial=True, progress=False)
    whole = verify.verify_budget(["x"], hours=0.006, **{**kw, "out_dir": tmp_path / "whole"})["x"]
    ran = []
    real = verify._task

    def task(*args):
        ran.append(args[-1])
        if len(ran) == 2:
            raise KeyboardInterrupt  # the second task is interrupted
        return real(*args)

    monkeypatch.setattr(verify, "_task", task)
    with pytest.raises(KeyboardInterrupt):
        verify.verify_budget(["x"], hours=0.006, **kw)
    monkeypatch.setattr(verify, "_task", lambda *a: ran.append(a[-1]) or real(*a))
    again = verify.verify_budget(["x"], hours=0.006, **kw)["x"]
    base = verify.SEED_BASE
    assert ran == [base, base + 1, base + 1, base + 2]  # the finished task is not run again
    assert again == whole
    more = verify.verify_budget(["x"], hours=0.008, **kw)["x"]
    assert ran[-1] == base + 3 and more["tasks"] == 4


def test_an_axis_without_a_calibration_is_calibrated_first(tmp_path, monkeypatch):
    made = []

    def fake(axis, budget, progress=False):
        made.append((axis, budget))
        return calibration()

    monkeypatch.setattr(verify, "calibrate_budget", fake)
    verify.verify_budget(["x"], hours=0.002, task_hours=0.002, out_dir=tmp_path, serial=True, progress=False,
                         budget=2e-3)
    assert made == [("x", 2e-3)] and (tmp_path / "budget_x.json").is_file()
    verify.verify_budget(["x"], hours=0.002, task_hours=0.002, out_dir=tmp_path, serial=True, progress=False)
    assert len(made) == 1  # the calibration written there is used from then on


def test_the_summary_keeps_the_axes_counted_before(tmp_path):
    calibration().save(tmp_path / "budget_x.json")
    z = calibration()
    z.axis = "z"
    z.save(tmp_path / "budget_z.json")
    kw = dict(task_hours=0.002, out_dir=tmp_path / "out", calibrations=tmp_path, serial=True, progress=False)
    verify.verify_budget(["x"], hours=0.004, **kw)
    verify.verify_budget(["z"], hours=0.002, **kw)
    every = json.loads((tmp_path / "out" / "verify_budget.json").read_text())
    assert every["x"]["tasks"] == 2 and every["z"]["tasks"] == 1
    md = (tmp_path / "out" / "verify_budget.md").read_text()
    assert "| x |" in md and "| z |" in md


def test_the_command_takes_an_existing_results_folder_and_refuses_a_file(tmp_path, capsys):
    """--out of verify-budget (as of replicate) is a folder: one that exists is where a stopped run
    resumes; a file there is refused before any work, naming it."""
    from dobguard.cli import main

    calibration().save(tmp_path / "budget_x.json")
    out = tmp_path / "out"
    out.mkdir()
    args = ["verify-budget", "--axis", "x", "--hours", "0.002", "--task-hours", "0.002", "--serial",
            "--calibrations", str(tmp_path)]
    assert main([*args, "--out", str(out)]) == 0 and (out / "verify_x.jsonl").is_file()
    assert main([*args, "--out", str(tmp_path / "budget_x.json")]) == 2
    assert "is a file: give a folder for --out" in capsys.readouterr().err
