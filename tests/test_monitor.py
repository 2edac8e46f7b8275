"""The machine's monitor: each axis's estimator calibrated for its axis at the budget, cached like the FMUs.

References: the calibration function itself (a fresh calibration of an axis gives the shipped file's
thresholds), the axis presets (x and y built alike, z with gravity), the CLI's and the study's choices
reaching the estimators' start values."""

import json
from pathlib import Path

import pytest

from collision_estimator.variables import PRESETS
from dobguard.detection.budget import BudgetCalibration
from dobguard.detection import monitor as mon
from dobguard.machine.bench import start_values
from dobguard.detection.monitor import SHIPPED, Monitor, MonitorError


def test_the_machine_runs_detector_1_at_the_budget_each_axis_calibrated_for_itself(tmp_path):
    values = start_values("pocket_drill.path", estimators=Monitor().estimators(cache_dir=tmp_path))
    cal = {a: mon.calibration(a, cache_dir=tmp_path) for a in "xyz"}
    for a in "xyz":
        est = values[f"estimator_{a}"]
        assert est["detector"] == 1 and est["glr_threshold"] == cal[a].glr_threshold
        assert cal[a].budget == 1e-3 and cal[a].runs["whitening"]["seed"] == mon.CALIBRATION_SEED[a]
        assert est["threshold"] == cal[a].paper_rule["threshold"]  # the paper rule at the budget while cutting
    assert cal["x"].axis == cal["y"].axis == "x" and cal["z"].axis == "z"
    # x and y are the same drive calibrated on other seeds: near, not equal; z carries gravity
    assert cal["x"].glr_sigma != cal["y"].glr_sigma
    assert cal["x"].glr_sigma == pytest.approx(cal["y"].glr_sigma, rel=0.05)
    assert abs(cal["z"].glr_mean) < 200.0  # gravity is in the nominal model, not in the mean
    # the budget's thresholds are beyond the preset's 5 sigma: 6.4 sigma for the paper rule
    for a, preset in (("x", "x"), ("z", "z")):
        assert values[f"estimator_{a}"]["threshold"] > PRESETS[preset]["threshold"]


def test_the_preset_monitor_is_the_paper_rule_at_5_sigma_without_a_calibration(monkeypatch):
    monkeypatch.setattr(mon, "calibration", lambda *a, **k: pytest.fail("the preset needs no calibration"))
    values = start_values("pocket_drill.path", estimators=Monitor(detector="preset").estimators())
    for a, preset in (("x", "x"), ("y", "x"), ("z", "z")):
        est = values[f"estimator_{a}"]
        assert est["detector"] == 0 and est["threshold"] == PRESETS[preset]["threshold"]
    assert start_values("pocket_drill.path", estimators=Monitor("preset", adapt=True).estimators())[
        "estimator_z"]["adapt"] == 1
    # the bench's own default, the preset (the commands and studies give the monitor's)
    assert start_values("pocket_drill.path")["estimator_x"]["threshold"] == PRESETS["x"]["threshold"]


def test_the_paper_rule_at_the_budget_and_the_adaptive_detector(tmp_path, monkeypatch):
    import dobguard.fmi.builds as builds

    monkeypatch.setattr(builds, "DIST", tmp_path)
    paper = start_values("pocket_drill.path", estimators=Monitor("paper").estimators())["estimator_z"]
    cal = mon.calibration("z")
    assert paper["detector"] == 0 and paper["threshold"] == cal.paper_rule["threshold"]
    assert cal.paper_rule["k"] == pytest.approx(6.4, abs=0.1)  # the README's 6.4 sigma at 1 per 1000 h
    adaptive = start_values("pocket_drill.path", estimators=Monitor(adapt=True).estimators())["estimator_x"]
    assert adaptive["adapt"] == 1 and adaptive["detector"] == 1
    assert adaptive["glr_threshold"] == mon.calibration("x", adapt=True).glr_threshold


@pytest.mark.parametrize("kwargs, words", [
    ({"detector": "cusum"}, "detector 'cusum' is not one of glr, paper, preset"),
    ({"budget": 0.0}, "budget 0.0 is not a number of false alarms per hour"),
    ({"budget": float("nan")}, "budget nan"),
])
def test_an_impossible_monitor_is_refused_naming_it(kwargs, words):
    with pytest.raises(MonitorError, match=words):
        Monitor(**kwargs)


def test_the_shipped_calibrations_are_current_and_what_a_calibration_gives():
    """Every shipped file carries the present sources' stamp (a change of the estimator, the plant or the
    calibration code needs ``python -m dobguard.detection.monitor``), and calibrating z afresh gives its
    thresholds (at 1e-3: the AR fit's last bits are BLAS's, and a count at a level may move by one)."""
    digest = mon.sources_digest()
    names = sorted(p.name for p in SHIPPED.glob("*.json"))
    assert names == sorted(mon._name(a, b, ad) for a in "xyz" for b in mon.SHIPPED_BUDGETS for ad in (False, True))
    for name in names:
        assert (SHIPPED / name).with_suffix(".sources").read_text().strip() == digest, name
    shipped = BudgetCalibration.load(SHIPPED / mon._name("z", 1e-3, False))
    fresh = mon.calibrate_axis("z", 1e-3, False)
    assert fresh.glr_threshold == pytest.approx(shipped.glr_threshold, rel=1e-3)
    assert fresh.paper_rule["threshold"] == pytest.approx(shipped.paper_rule["threshold"], rel=1e-3)
    # the AR coefficients themselves are ill-conditioned (they sum to about 1: a change in the idle data's
    # last bits moves each by 1e-3, seen between Python 3.11 and 3.12); the innovation's scale is not
    assert fresh.glr_sigma == pytest.approx(shipped.glr_sigma, rel=1e-3)


def test_a_stale_calibration_is_made_anew_and_a_current_one_is_read(tmp_path, monkeypatch):
    calls = []
    real = mon.calibrate_axis
    shipped = BudgetCalibration.load(SHIPPED / mon._name("x", 1e-3, False))

    def counted(axis, budget, adapt, progress=False):
        calls.append((axis, budget, adapt))
        return shipped if budget == 1e-3 else real(axis, budget, adapt)

    monkeypatch.setattr(mon, "calibrate_axis", counted)
    mon.calibration("x", cache_dir=tmp_path)
    assert calls == []  # the package's current file, copied
    assert (tmp_path / mon._name("x", 1e-3, False)).with_suffix(".sources").read_text().strip() == mon.sources_digest()
    monkeypatch.setattr(mon, "sources_digest", lambda: "another source")
    mon.calibration("x", cache_dir=tmp_path)  # stale here and in the package: calibrated
    assert calls == [("x", 1e-3, False)]
    mon.calibration("x", cache_dir=tmp_path)
    assert calls == [("x", 1e-3, False)]  # now current
    other = mon.calibration("x", budget=0.01, cache_dir=tmp_path)
    assert calls[-1] == ("x", 0.01, False) and other.budget == 0.01
    # a looser budget, a lower threshold
    assert other.glr_threshold < shipped.glr_threshold
    data = json.loads((tmp_path / mon._name("x", 0.01, False)).read_text())
    assert data["parameters"]["glr_threshold"] == other.glr_threshold


def test_a_calibration_is_written_beside_and_renamed_into_place(tmp_path, monkeypatch):
    """Two processes calibrating at once (two `dobguard machine` in a fresh folder) each write whole files:
    the calibration is saved under a name of its own and renamed, so the cached name never holds half."""
    shipped = BudgetCalibration.load(SHIPPED / mon._name("z", 1e-3, False))
    final = tmp_path / mon._name("z", 0.5, False)
    saved = []

    class Fresh:
        def save(self, path):
            assert Path(path) != final and not final.exists()  # not yet where a reader looks
            saved.append(Path(path))
            return shipped.save(path)

    monkeypatch.setattr(mon, "calibrate_axis", lambda *a, **k: Fresh())
    got = mon.calibration("z", budget=0.5, cache_dir=tmp_path)
    assert saved and got.glr_threshold == shipped.glr_threshold
    assert sorted(p.name for p in tmp_path.iterdir()) == [final.name, final.with_suffix(".sources").name]


def test_the_adaptive_calibration_is_of_the_adaptive_estimator(monkeypatch):
    """``--adapt`` calibrates the estimator that adapts (its model carries ``adapt = 1``): the shipped
    files and a fresh calibration alike; its threshold is not the fixed estimator's."""
    for a in "xyz":
        adaptive = BudgetCalibration.load(SHIPPED / mon._name(a, 1e-3, True))
        fixed = BudgetCalibration.load(SHIPPED / mon._name(a, 1e-3, False))
        assert adaptive.model == {"adapt": 1} and fixed.model == {}
        assert adaptive.glr_threshold != fixed.glr_threshold
    seen = []
    import dobguard.detection.budget as budget

    monkeypatch.setattr(budget, "calibrate_budget", lambda axis, b, **kw: seen.append((axis, b, kw["estimator"])))
    mon.calibrate_axis("z", 0.5, True)
    mon.calibrate_axis("y", 0.5, False)
    assert seen == [("z", 0.5, {"adapt": 1}), ("x", 0.5, {})]  # y is built as x: its preset
