r"""The detectors side by side at a false-alarm budget, with a known-onset oracle beside them.

Every paper collision test runs through the two-FMU bench over the seeds for

- ``paper_5sigma``: the paper's rule, mu +- 5 sigma, 3 successive samples
  (calibrated from the bench's idle runs as in :mod:`dobguard.replication.paper`);
- ``paper_budget``: the same rule with k set for the budget (Gaussian-orthant
  prediction with the measured autocorrelation, :func:`dobguard.detection.budget.paper_rule_at_budget`);
- ``glr_budget``: detector 1, the whitened GLR bank, calibrated to the budget
  (:func:`dobguard.detection.budget.calibrate_budget`);
- ``oracle``: a bound no detector of onset and shape unknown can beat by much:
  it knows the contact sample and the expected response of the estimate to
  this collision (the same scenario without the random force and with a 32-bit
  encoder, minus the same move without the collision), and runs the exact
  matched filter on the whitened residual from the contact on,
  ``T_k = sum_{j=k0..k} s_j r_j / sqrt(sum s_j^2)`` (r: the detector's whitened
  residual, white with unit variance on idle data; s: the whitened expected
  response; both in innovation sigmas).  Its threshold spends the same budget as if such a test
  ran at every sample: the standard-normal level exceeded with probability
  ``budget * h / 1 h`` (6.5 sigma at 1 per 1000 h).

Moves without collisions (full strokes with start and stop, reversals, on x and
z; 10 seeds each) count alarms of each detector.  False alarms per hour are
predicted (each detector's own method) and counted on the budget calibration's
independent check run (hours of idle cruise on the fast path).  The latency
against the budget comes from the same bench runs: the GLR statistic and
F_col^ are outputs, so each detector's first detection is found again at the
thresholds of other budgets (the same rule as the estimator's; checked against
the FMU's own alarm at the calibrated budget).
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from .budget import DEFAULT_BUDGET, BudgetCalibration, calibrate_budget, directional, paper_k
from ..bench.scenarios import CUTTING_LEVELS, MOTION_SCENARIOS, PAPER_SCENARIOS, cutting_scenario

DETECTORS = ("paper_5sigma", "paper_budget", "glr_budget", "oracle")
LABELS = {"paper_5sigma": "paper rule, 5 sigma", "paper_budget": "paper rule at the budget",
          "glr_budget": "GLR bank at the budget", "oracle": "known-onset oracle"}
COLLISIONS = ("drill_7mm_x", "drill_5mm_x", "drill_3mm_x", "long_drill_3mm_z")
MOTIONS = ("idle_x", "reversals_x", "idle_z", "reversals_z")
#: Budgets of the latency figure [alarms per hour].
SWEEP = (1e-1, 1e-2, 1e-3, 1e-4, 1e-5)
#: The 5 mm target counts detections within this time of the contact [s].
WITHIN = 0.007


def default_out() -> Path:
    """``detectors/`` under the working folder's dist/ (:data:`dobguard.fmi.builds.DIST`)."""
    from ..fmi.builds import DIST

    return DIST / "detectors"


def first_rule_detection(force: np.ndarray, upper: float, lower: float, consecutive: int, settle: int) -> int:
    """Row of the paper rule's first detection (-1: none): ``consecutive`` successive beyond a threshold."""
    f = np.asarray(force, dtype=float)
    for_idx = []
    for beyond in (f > upper, f < lower):
        beyond = beyond.copy()
        beyond[:settle] = False
        b = np.concatenate(([0], beyond.astype(np.int8), [0]))
        starts, ends = np.flatnonzero(np.diff(b) == 1), np.flatnonzero(np.diff(b) == -1)
        ok = ends - starts >= consecutive
        if ok.any():
            for_idx.append(int(starts[ok][0]) + consecutive - 1)
    return min(for_idx) if for_idx else -1


def first_glr_detection(statistic: np.ndarray, velocity: np.ndarray, deadband: float, threshold: float,
                        settle: int) -> int:
    """Row of detector 1's first detection (-1: none), one-sided by the direction of motion."""
    beyond = directional(statistic, velocity, deadband) > threshold
    beyond[:settle] = False
    k = np.flatnonzero(beyond)
    return int(k[0]) if k.size else -1


@dataclass
class Comparison:
    """All numbers of :func:`compare`."""

    seeds: list[int]
    budget: float
    calibrations: dict[str, dict]          # axis -> {"paper_5sigma": ..., "budget": BudgetCalibration as dict}
    runs: dict[str, dict[str, list[dict]]]  # scenario -> detector -> per-seed {seed, detected, latency, early}
    motions: dict[str, dict[str, int]]      # scenario -> detector -> runs with an alarm (of motion_seeds)
    motion_seeds: list[int]
    false_alarms: dict[str, dict[str, dict]]  # axis -> detector -> {predicted_per_hour, counted, hours}
    sweep: dict[str, dict[str, list]]       # scenario -> detector -> [median latency ms per SWEEP budget]
    #: cutting level [N] -> detector -> {"alarms": runs with an alarm from cutting alone, "drill": per-seed
    #: runs of the 7 mm drill during that cut}
    cutting: dict = field(default_factory=dict)
    wall_time: float = 0.0

    def summary(self, scenario: str, detector: str) -> dict[str, Any]:
        """Detection rate, latency median and range [ms], detections within 7 ms, early alarms."""
        runs = self.runs[scenario][detector]
        lat = np.array([r["latency"] for r in runs if r["detected"]]) * 1e3
        return {"detected": sum(r["detected"] for r in runs), "runs": len(runs),
                "within_7ms": int(np.sum(lat <= WITHIN * 1e3 + 1e-9)),
                "early": sum(r["early"] for r in runs),
                "latency_ms": (float(np.median(lat)), float(lat.min()), float(lat.max())) if lat.size else None}


def _latency(row: int, result: np.ndarray, k0: int, h: float) -> tuple[bool, float, bool]:
    # Estimator outputs of row i belong to the sample at time[i] - h (one-sample delay).
    if row < 0:
        return False, math.nan, False
    t_det = float(result["time"][row]) - h
    t_contact = float(result["time"][k0])
    if t_det < t_contact:
        return False, math.nan, True
    return True, t_det - t_contact, False


def _oracle(noisy: np.ndarray, clean_hit: np.ndarray, clean_move: np.ndarray, bc: BudgetCalibration,
            level: float) -> int:
    """Row of the oracle's detection (-1: none); see the module docstring."""
    from scipy.signal import lfilter

    a = np.r_[1.0, -np.asarray(bc.whitening)]
    k0 = int(np.flatnonzero(noisy["plant.contact"])[0])
    c0 = int(np.flatnonzero(clean_hit["plant.contact"])[0])
    r = lfilter(a, [1.0], noisy["estimator.force_collision"] - bc.glr_mean) / bc.glr_sigma
    sig = lfilter(a, [1.0], clean_hit["estimator.force_collision"] - clean_move["estimator.force_collision"]) \
        / bc.glr_sigma
    n = min(r.size - k0, sig.size - c0)
    s = sig[c0:c0 + n]
    num = np.cumsum(s * r[k0:k0 + n])
    den = np.sqrt(np.cumsum(s * s))
    t = num / np.maximum(den, 1e-300)
    k = np.flatnonzero(t > level)
    return k0 + int(k[0]) if k.size else -1


def compare(out_dir: str | Path | None = None, seeds: Iterable[int] = range(1, 21), budget: float = DEFAULT_BUDGET,
            hours: float = 1.0, motion_seeds: Iterable[int] = range(1, 11), build: str | None = None,
            progress: bool = True) -> Comparison:
    """Run the detector comparison and write ``detectors.json`` (and the budget calibrations).

    Parameters
    ----------
    out_dir : path, optional
        Result folder (default :func:`default_out`).
    seeds : iterable of int
        Noise seeds of each collision test.
    budget : float
        False alarms per hour (default one per 1000 h).
    hours : float
        Idle hours of the budget's tail fit (its check runs twice as long).
    motion_seeds : iterable of int
        Seeds of the moves without collision.
    build : str, optional
        FMU build of the bench (default: native where a C compiler is found).
    progress : bool
        Print a line per step.
    """
    from scipy.stats import norm

    from ..fmi.builds import DIST
    from ..build import ensure_built
    from .calibration import calibrate, write_ssv
    from ..bench.master import Bench
    from .calibration import CALIBRATION_SEEDS, idle_estimates

    seeds, motion_seeds = list(seeds), list(motion_seeds)
    if not seeds:
        raise ValueError("the comparison needs at least one noise seed")
    ensure_built(DIST, build)
    out = Path(out_dir) if out_dir is not None else default_out()
    out.mkdir(parents=True, exist_ok=True)
    say = print if progress else (lambda *a, **k: None)
    t_start = time.perf_counter()
    h = 0.000125
    settle = int(round(0.005 / h)) + 1  # settle_time's samples, in bench rows (one-sample delay)
    oracle_level = float(norm.isf(budget * h / 3600.0))
    calibrations: dict[str, dict] = {}
    params: dict[str, dict[str, dict]] = {}
    bcs: dict[str, BudgetCalibration] = {}
    false_alarms: dict[str, dict[str, dict]] = {}
    with Bench(None, None, build) as bench:
        for axis in ("x", "z"):
            say(f"{axis}: the paper's calibration from bench idle runs, seeds {list(CALIBRATION_SEEDS)} ...")
            cal5 = calibrate(idle_estimates(bench, axis, CALIBRATION_SEEDS, {}), axis=axis)
            say(f"{axis}: calibration to {budget:g} false alarms per hour ...")
            bc = calibrate_budget(axis, budget, fit_hours=hours, check_hours=2 * hours, progress=progress,
                                  paper_thresholds={"paper_5sigma": (cal5.threshold, cal5.threshold_lower,
                                                                     cal5.consecutive)})
            bc.save(out / f"budget_{axis}.json")
            write_ssv(bc, out / f"budget_{axis}.ssv")
            bcs[axis] = bc
            calibrations[axis] = {"paper_5sigma": {k: getattr(cal5, k) for k in
                                                   ("mean", "std", "threshold", "threshold_lower", "consecutive",
                                                    "false_alarms_per_hour")},
                                  "budget": asdict(bc)}
            params[axis] = {"paper_5sigma": {**cal5.parameters(), "detector": 0},
                            "paper_budget": bc.paper_parameters(), "glr_budget": bc.parameters()}
            chk = bc.runs["check"]
            false_alarms[axis] = {
                "paper_5sigma": {"predicted_per_hour": cal5.false_alarms_per_hour,
                                 "counted": chk["paper_counts"]["paper_5sigma"], "hours": chk["hours"]},
                "paper_budget": {"predicted_per_hour": budget, "counted": chk["paper_counts"]["paper_budget"],
                                 "hours": chk["hours"]},
                "glr_budget": {"predicted_per_hour": bc.tail.rate(bc.glr_threshold), "counted": chk["glr_count"],
                               "hours": chk["hours"]},
                "oracle": {"predicted_per_hour": budget, "counted": None, "hours": None}}
        # every bench run of the comparison, on one bar
        # one bench run per scenario and seed (detector 1 at the budget); the paper rule's estimates on
        # the same plant run from the estimator's core (Bench.rerun_estimator: the bench's bits, tested)
        total = (len(COLLISIONS) * (2 + len(seeds)) + len(motion_seeds) * len(MOTIONS)
                 + 2 * len(motion_seeds) * len(CUTTING_LEVELS))

        def detectors_run(sc, axis_params: dict[str, dict]) -> dict[str, np.ndarray]:
            r = bench.run(sc, axis_params["glr_budget"])
            return {det: r if det == "glr_budget" else Bench.rerun_estimator(r, sc, axis_params[det])
                    for det in ("paper_5sigma", "paper_budget", "glr_budget")}

        with bench.runs_bar(total, "detector comparison", progress):
            runs: dict[str, dict[str, list[dict]]] = {}
            sweep: dict[str, dict[str, list]] = {}
            for name in COLLISIONS:
                sc = PAPER_SCENARIOS[name]
                axis = sc.axis
                bc = bcs[axis]
                say(f"{name}: {len(seeds)} seeds x 3 detectors + the oracle ...")
                # noise-free and quantization-free: the expected response alone
                quiet = {"noise_force_std": 0.0, "encoder_bits": 32}
                clean_hit = bench.run(sc.__class__(**{**asdict(sc), "plant": {**sc.plant, **quiet}}), params[axis]["glr_budget"])
                clean_move = bench.run(sc.__class__(**{**asdict(sc), "impact": None, "plant": {**sc.plant, **quiet}}),
                                       params[axis]["glr_budget"])
                per: dict[str, list[dict]] = {d: [] for d in DETECTORS}
                sweep_rows: dict[str, list[list[float]]] = {d: [] for d in DETECTORS}
                levels = {"glr_budget": [bc.tail.level(b) for b in SWEEP],
                          "paper_budget": [_paper_k(bc, b) for b in SWEEP],
                          "oracle": [float(norm.isf(b * h / 3600.0)) for b in SWEEP]}
                for seed in seeds:
                    results = detectors_run(sc.with_seed(seed), params[axis])
                    for det, r in results.items():
                        k0 = int(np.flatnonzero(r["plant.contact"])[0])
                        alarm = np.flatnonzero(r["estimator.collision"])
                        detected, latency, early = _latency(int(alarm[0]) if alarm.size else -1, r, k0, h)
                        per[det].append({"seed": seed, "detected": detected, "latency": latency, "early": early})
                    r = results["glr_budget"]
                    k0 = int(np.flatnonzero(r["plant.contact"])[0])
                    row = _oracle(r, clean_hit, clean_move, bc, oracle_level)
                    detected, latency, early = _latency(row, r, k0, h)
                    per["oracle"].append({"seed": seed, "detected": detected, "latency": latency, "early": early})
                    # the latency at other budgets, from the same runs
                    pr = bc.paper_rule
                    f = results["paper_budget"]["estimator.force_collision"]
                    sweep_rows["paper_budget"].append([
                        _latency(first_rule_detection(f, pr["mean"] + k * pr["std"], pr["mean"] - k * pr["std"], 3, settle),
                                 r, k0, h)[1] for k in levels["paper_budget"]])
                    sweep_rows["glr_budget"].append([
                        _latency(first_glr_detection(r["estimator.glr_statistic"], r["estimator.velocity"],
                                                     bc.velocity_deadband, u, settle), r, k0, h)[1]
                        for u in levels["glr_budget"]])
                    sweep_rows["oracle"].append([_latency(_oracle(r, clean_hit, clean_move, bc, u), r, k0, h)[1]
                                                 for u in levels["oracle"]])
                runs[name] = per
                sweep[name] = {d: [float(np.nanmedian(col)) if np.isfinite(col).any() else None
                                   for col in np.array(rows, dtype=float).T] for d, rows in sweep_rows.items() if rows}
            motions: dict[str, dict[str, int]] = {}
            for name in MOTIONS:
                sc = PAPER_SCENARIOS.get(name) or MOTION_SCENARIOS[name]
                say(f"{name}: {len(motion_seeds)} seeds x 3 detectors ...")
                alarms = [{det: bool(r["estimator.collision"].any())
                           for det, r in detectors_run(sc.with_seed(s), params[sc.axis]).items()} for s in motion_seeds]
                motions[name] = {det: sum(a[det] for a in alarms) for det in ("paper_5sigma", "paper_budget", "glr_budget")}
            cutting: dict = {}
            for mean in CUTTING_LEVELS:
                say(f"cutting {mean:g} N: {len(motion_seeds)} seeds x 3 detectors, alone and with the 7 mm drill ...")
                row = {}
                alone_runs = [detectors_run(cutting_scenario(mean).with_seed(s), params["x"]) for s in motion_seeds]
                drill_runs = [detectors_run(cutting_scenario(mean, "drill_7mm_x").with_seed(s), params["x"])
                              for s in motion_seeds]
                for det in ("paper_5sigma", "paper_budget", "glr_budget"):
                    alone = sum(bool(runs_s[det]["estimator.collision"].any()) for runs_s in alone_runs)
                    drill = []
                    for s, runs_s in zip(motion_seeds, drill_runs):
                        r = runs_s[det]
                        k0 = int(np.flatnonzero(r["plant.contact"])[0])
                        alarm = np.flatnonzero(r["estimator.collision"])
                        detected, latency, early = _latency(int(alarm[0]) if alarm.size else -1, r, k0, h)
                        drill.append({"seed": s, "detected": detected, "latency": latency, "early": early})
                    row[det] = {"alarms": alone, "drill": drill}
                cutting[f"{mean:g}"] = row
    comp = Comparison(seeds=seeds, budget=budget, calibrations=calibrations, runs=runs, motions=motions,
                      motion_seeds=motion_seeds, false_alarms=false_alarms, sweep=sweep, cutting=cutting,
                      wall_time=time.perf_counter() - t_start)
    (out / "detectors.json").write_text(json.dumps(asdict(comp), indent=1, default=float))
    return comp


def _paper_k(bc: BudgetCalibration, budget: float) -> float:
    pr = bc.paper_rule
    return paper_k(pr["autocorrelation"], pr["consecutive"], budget, bc.sample_time)


def load(out_dir: str | Path | None = None) -> Comparison:
    """Read ``detectors.json`` written by :func:`compare`."""
    out = Path(out_dir) if out_dir is not None else default_out()
    return Comparison(**json.loads((out / "detectors.json").read_text()))


def table(comp: Comparison) -> str:
    """The side-by-side table (Markdown)."""
    lines = [f"| test | {' | '.join(LABELS[d] for d in DETECTORS)} |", "|---|" + "---|" * len(DETECTORS)]
    names = {"drill_7mm_x": "7 mm drill, x", "drill_5mm_x": "5 mm drill, x", "drill_3mm_x": "3 mm drill, x",
             "long_drill_3mm_z": "3 mm long drill, z (first hit)"}
    for name in COLLISIONS:
        cells = []
        for det in DETECTORS:
            s = comp.summary(name, det)
            cell = f"{s['detected']}/{s['runs']}"
            if s["latency_ms"]:
                m, lo, hi = s["latency_ms"]
                cell += f", {m:.2f} ms [{lo:.2f}, {hi:.2f}]"
            if name == "drill_5mm_x":
                cell += f"; {s['within_7ms']} within 7 ms"
            if s["early"]:
                cell += f"; {s['early']} alarms before contact"
            cells.append(cell)
        lines.append(f"| {names[name]} | {' | '.join(cells)} |")
    for name in MOTIONS:
        cells = [f"{comp.motions[name][d]} of {len(comp.motion_seeds)} runs alarm" for d in DETECTORS[:3]] + ["-"]
        lines.append(f"| no collision: {name} | {' | '.join(cells)} |")
    for mean, row in comp.cutting.items():
        cells = []
        for det in DETECTORS[:3]:
            lat = np.array([r["latency"] for r in row[det]["drill"] if r["detected"]]) * 1e3
            n = len(row[det]["drill"])
            cell = f"{row[det]['alarms']} of {n} cuts alarm; 7 mm drill {lat.size}/{n}"
            if lat.size:
                cell += f", {np.median(lat):.2f} ms [{lat.min():.2f}, {lat.max():.2f}]"
            early = sum(r["early"] for r in row[det]["drill"])
            if early:
                cell += f"; {early} alarms before contact"
            cells.append(cell)
        lines.append(f"| cutting {mean} N (teeth +-{float(mean) / 2:g} N), x | {' | '.join(cells)} | - |")
    for axis in ("x", "z"):
        cells = []
        for det in DETECTORS:
            fa = comp.false_alarms[axis][det]
            cell = f"predicted {fa['predicted_per_hour']:.2g}/h"
            if fa["counted"] is not None:
                cell += f"; counted {fa['counted']} in {fa['hours']:.1f} h"
            cells.append(cell)
        lines.append(f"| idle {axis}: false alarms | {' | '.join(cells)} |")
    return "\n".join(lines)


def figure(comp: Comparison, png: str | Path) -> Path:
    """Median latency against the budget for the 7 mm drill and the z long drill, per detector."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4), sharey=False)
    for ax, name in zip(axes, ("drill_7mm_x", "long_drill_3mm_z")):
        for det, style in (("paper_budget", "s-"), ("glr_budget", "o-"), ("oracle", "^--")):
            y = comp.sweep[name].get(det)
            if y is None:
                continue
            ax.semilogx(SWEEP, [np.nan if v is None else v * 1e3 for v in y], style, label=LABELS[det])
        ax.axvline(comp.budget, color="0.6", lw=0.8)
        ax.invert_xaxis()
        ax.set_xlabel("false-alarm budget [alarms per hour]")
        ax.set_ylabel("median latency after contact [ms]")
        ax.set_title(f"{name}: {len(comp.seeds)} seeds", fontsize=9)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    png = Path(png)
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=110)
    plt.close(fig)
    return png
