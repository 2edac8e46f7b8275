"""Fast path for long idle runs (part of issue 5): agreement with the FMU bench, and counted
false alarms against the autocorrelation-aware prediction and the paper's independence claim."""

import numpy as np
import pytest

from dobguard.detection.calibration import autocorrelation
from dobguard.detection.fastpath import FastIdle, false_alarm_study
from dobguard.bench.master import Bench
from dobguard.bench.scenarios import Scenario

LONG_IDLE = dict(end_position=3.0)  # 3.6 s of straight cruise at 50 m/min


@pytest.fixture(scope="module")
def bench_idle(estimator_fmu, plant_fmu):
    """F_col^ of the FMU bench in cruise, 4 seeds (about 100 k samples)."""
    segments = []
    with Bench(plant_fmu, estimator_fmu) as bench:
        for seed in range(1, 5):
            r = bench.run(Scenario("idle_long", duration=3.6, seed=seed, plant=LONG_IDLE))
            v = np.gradient(r["plant.position_reference"], 0.000125)
            cruise = np.flatnonzero(v > 0.8333 * 0.9999)
            segments.append(r["estimator.force_collision"][cruise[0] + 400: cruise[-1]])
    return segments


def test_fast_path_has_the_bench_statistics(bench_idle):
    f = np.concatenate(bench_idle)
    rho_bench = np.mean([autocorrelation(s, 4) for s in bench_idle], axis=0)
    st = FastIdle(plant=LONG_IDLE, seed=3).run(0.02, chunk=1 << 16)
    assert st.samples > 500_000
    assert st.std == pytest.approx(f.std(), rel=0.04)          # sigma within 4 %
    assert abs(st.mean - f.mean()) < 4.0                       # mean within 4 N (of -14 N)
    np.testing.assert_allclose(st.autocorrelation()[1:5], rho_bench[1:], atol=0.005)


def test_counted_false_alarms_match_the_prediction_not_independence():
    res = false_alarm_study(0.1, factors=(2.0, 2.5, 3.0), seed=4)
    for row in res["rows"]:
        expected = row["predicted_per_hour"] * res["hours"]
        assert abs(row["counted"] - expected) < 4 * np.sqrt(expected) + 3, row
        assert row["counted_per_hour"] > 30 * row["independent_per_hour"]


def test_fast_path_refuses_what_it_does_not_model():
    with pytest.raises(ValueError, match="rigid axis only"):
        FastIdle(plant={"two_mass": True})
