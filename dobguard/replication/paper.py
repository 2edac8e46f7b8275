"""The paper replication: calibrate from idle runs, run the collision tests, save the results.

Everything runs through the two-FMU bench (:class:`dobguard.bench.master.Bench`).
Results go to a folder (default ``dist/replication``): ``replication.json``
(the table and the calibrations), ``traces.npz`` (the runs the figures show)
and ``calibration_{x,z}.json`` / ``.ssv`` (start values for the FMU and the
master).  :mod:`dobguard.replication.report` plots from those files; it does not simulate.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from ..detection.calibration import (CALIBRATION_SEEDS, Calibration, calibrate, count_detections, idle_estimates,
                                     write_ssv)
from ..bench.master import Bench
from ..bench.scenarios import PAPER_SCENARIOS, Scenario

def default_out() -> Path:
    """``replication/`` under the working folder's dist/ (:data:`dobguard.fmi.builds.DIST`)."""
    from ..fmi.builds import DIST

    return DIST / "replication"
#: The paper's values (section 3, Tables 2-3).
PAPER = {
    "idle_x": {"mean": -14.7, "std": 81.3, "threshold": 391.8, "dof": 90, "chi2": 108.4, "critical": 113.1},
    "idle_z": {"mean": 10.8, "std": 128.6, "threshold": 653.8, "dof": 140, "chi2": 134.5, "critical": 168.6},
    "drill_7mm_x": {"detected": True, "latency_ms": 2.9},
    "drill_5mm_x": {"detected": True},
    "drill_3mm_x": {"detected": False},
    "long_drill_3mm_z": {"detected": True, "exceedances": 2},
}
COLLISIONS = ("drill_7mm_x", "drill_5mm_x", "drill_3mm_x", "long_drill_3mm_z")


@dataclass
class CollisionRun:
    """Scores of one collision run."""

    seed: int
    contact_time: float
    detected: bool
    latency: float         # s after the first contact (nan: not detected)
    detections: int        # separate detections (runs reaching `consecutive`)
    peak_estimated: float  # N, largest |F_col^| within 30 ms of contact
    peak_true: float       # N, largest |true impact force|


def score_collision(result: np.ndarray, calibration: dict[str, Any], seed: int) -> CollisionRun:
    """Detection, latency from the first contact, peaks, from a bench result."""
    contact = np.flatnonzero(result["plant.contact"])
    if contact.size == 0:
        raise ValueError("the run has no contact")
    k0 = int(contact[0])
    t_contact = float(result["time"][k0])
    alarm = np.flatnonzero(result["estimator.collision"])
    detected = bool(alarm.size)
    latency = float(result["estimator.detection_time"][alarm[0]]) - t_contact if detected else math.nan
    window = slice(k0, k0 + int(round(0.03 / 0.000125)))
    f_est = result["estimator.force_collision"]
    return CollisionRun(
        seed=seed, contact_time=t_contact, detected=detected, latency=latency,
        detections=count_detections(f_est[k0 - 8:], calibration["threshold"], calibration["threshold_lower"],
                                    calibration["consecutive"]),
        peak_estimated=float(np.max(np.abs(f_est[window]))),
        peak_true=float(np.max(np.abs(result["plant.force_collision_true"]))))


@dataclass
class Replication:
    """All numbers of a replication run."""

    seeds: list[int]
    calibrations: dict[str, dict]
    idle_false_alarms: dict[str, int]
    collisions: dict[str, list[dict]]
    obstacle: dict[str, dict]
    wall_time: float = 0.0
    paper: dict = field(default_factory=lambda: PAPER)

    def summary(self, name: str) -> dict[str, Any]:
        """Detection rate, latency statistics and peaks of one collision scenario over the seeds."""
        runs = self.collisions[name]
        lat = np.array([r["latency"] for r in runs if r["detected"]]) * 1e3
        return {
            "detected": sum(r["detected"] for r in runs), "runs": len(runs),
            "latency_ms": (float(lat.mean()), float(lat.min()), float(lat.max())) if lat.size else None,
            "detections_per_run": float(np.mean([r["detections"] for r in runs])),
            "peak_estimated": float(np.mean([r["peak_estimated"] for r in runs])),
            "peak_true": float(np.mean([r["peak_true"] for r in runs])),
        }


def obstacle_prediction(scenario: Scenario, free_run: np.ndarray, brake_index: int) -> dict[str, float]:
    """Energy balance of the obstacle impact from the instant the drive starts braking.

    Until braking starts the stop run equals the run without stop, so its state
    there (compression ``x_s``, velocity ``v_s``) is read from ``free_run``.
    From then on a constant drive force F acts over the rest of the compression:
    ``1/2 k x^2 + F x = 1/2 k x_s^2 + 1/2 Ma v_s^2 + F x_s``; F = braking current
    times kf plus Coulomb friction for the stop, or minus (current limit times kf
    minus friction) for a drive pushing at its limit.  Contact damping and the
    current lag are neglected.  Returns peak force ``k x`` and travel ``x``.
    """
    from ballscrew_axis import BallScrewAxis

    ax = BallScrewAxis(**scenario.plant_parameters())
    k, m = ax.p["obstacle_stiffness"], ax.mass_total
    x_s = float(free_run["plant.position_true"][brake_index]) - ax.p["contact_position"]
    v_s = float(free_run["plant.velocity_true"][brake_index])
    out = {"brake_time": float(free_run["time"][brake_index]), "compression_at_brake": x_s}
    for key, f in (("braking", ax.stop_current * ax.kf + ax.p["coulomb"]),
                   ("pushing", -(ax.p["current_limit"] * ax.kf - ax.p["coulomb"]))):
        energy = 0.5 * k * x_s * x_s + 0.5 * m * v_s * v_s + f * x_s
        x = (-f + math.sqrt(f * f + 2 * k * energy)) / k
        out[f"{key}_peak_force"], out[f"{key}_travel"] = k * x, x
    return out


def replicate(out_dir: str | Path | None = None, seeds: Iterable[int] = range(1, 11), progress: bool = True,
              plant_fmu: str | Path | None = None, estimator_fmu: str | Path | None = None,
              build: str | None = None) -> Replication:
    """Run the whole replication and write its files; returns the numbers.

    Parameters
    ----------
    out_dir : path, optional
        Result folder (default :func:`default_out`).
    seeds : iterable of int
        Noise seeds of the collision scenarios (the spread is reported over them).
    progress : bool
        Print a line per step.
    plant_fmu, estimator_fmu : path, optional
        The FMUs (default: those of ``build`` in ``dist/``, built if missing).
    build : str, optional
        ``"native"``, ``"fmi3"`` or ``"python"`` (default: native where a C
        compiler is found); every build gives the same numbers.
    """
    from ..fmi.builds import DIST
    from ..build import ensure_built

    seeds = list(seeds)
    if not seeds:  # before any work: the report needs every collision test
        raise ValueError("replicate needs at least one noise seed (--seeds N with N >= 1)")
    if plant_fmu is None and estimator_fmu is None:
        ensure_built(DIST, build)
    out = Path(out_dir) if out_dir is not None else default_out()
    out.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    traces: dict[str, np.ndarray] = {}
    say = print if progress else (lambda *a, **k: None)
    with Bench(plant_fmu, estimator_fmu, build) as bench:
        say(f"bench: {bench.plant.path.name} and {bench.estimator.path.name} ({bench.build or 'given'} build)")
        calibrations: dict[str, Calibration] = {}
        idle_alarms = {}
        for axis in ("x", "z"):
            say(f"calibrating {axis} from idle runs, seeds {list(CALIBRATION_SEEDS)} ...")
            cal = calibrate(idle_estimates(bench, axis, CALIBRATION_SEEDS, traces), axis=axis)
            calibrations[axis] = cal
            cal.save(out / f"calibration_{axis}.json")
            write_ssv(cal, out / f"calibration_{axis}.ssv")
            f_idle = traces[f"idle_{axis}"]["estimator.force_collision"]
            idle_alarms[axis] = count_detections(f_idle[40:], cal.threshold, cal.threshold_lower, cal.consecutive)
        collisions: dict[str, list[dict]] = {}
        say(f"collision tests: {', '.join(COLLISIONS)}, {len(seeds)} seeds each ...")
        with bench.runs_bar(len(COLLISIONS) * len(seeds), "collision tests", progress):
            for name in COLLISIONS:
                sc = PAPER_SCENARIOS[name]
                params = calibrations[sc.axis].parameters()
                runs = []
                for seed in seeds:
                    r = bench.run(sc.with_seed(seed), params)
                    if seed == seeds[0]:
                        traces[name] = r
                    runs.append(asdict(score_collision(r, params, seed)))
                collisions[name] = runs
        obstacle = {}
        runs = {}
        for name in ("obstacle_x", "obstacle_x_stop"):
            sc = PAPER_SCENARIOS[name]
            runs[name] = traces[name] = bench.run(sc, calibrations["x"].parameters())
        for name, r in runs.items():
            sc = PAPER_SCENARIOS[name]
            k0 = int(np.flatnonzero(r["plant.contact"])[0])
            alarm = np.flatnonzero(r["estimator.collision"])
            z_c = sc.plant_parameters()["contact_position"]
            obstacle[name] = {
                "stop_reaction": sc.stop_reaction,
                "detection_latency": float(r["estimator.detection_time"][alarm[0]] - r["time"][k0]) if alarm.size else None,
                "peak_force": float(r["plant.force_collision_true"].max()),
                "travel_after_contact": float(r["plant.position_true"].max() - z_c),
                "final_force": float(r["plant.force_collision_true"][-400:].mean()),
            }
        # The alarm is read at row a, the plant gets stop then, its drive brakes from row a + 1.
        a = int(np.flatnonzero(runs["obstacle_x_stop"]["estimator.collision"])[0])
        obstacle["prediction"] = obstacle_prediction(PAPER_SCENARIOS["obstacle_x_stop"], runs["obstacle_x"], a + 1)
    rep = Replication(seeds=seeds, calibrations={a: asdict(c) for a, c in calibrations.items()},
                      idle_false_alarms=idle_alarms, collisions=collisions, obstacle=obstacle,
                      wall_time=time.perf_counter() - t_start)
    (out / "replication.json").write_text(json.dumps(asdict(rep), indent=1, default=float))
    np.savez_compressed(out / "traces.npz", **traces)
    return rep


def load(out_dir: str | Path | None = None) -> tuple[Replication, dict[str, np.ndarray]]:
    """Read a replication folder written by :func:`replicate` (default :func:`default_out`)."""
    out = Path(out_dir) if out_dir is not None else default_out()
    data = json.loads((out / "replication.json").read_text())
    rep = Replication(**data)
    with np.load(out / "traces.npz") as z:
        traces = {k: z[k] for k in z.files}
    return rep, traces


def table(rep: Replication) -> str:
    """The replication table beside the paper's values (Markdown)."""
    lines = ["| test | paper | this replication |", "|---|---|---|"]
    for axis in ("x", "z"):
        c, p = rep.calibrations[axis], PAPER[f"idle_{axis}"]
        lines.append(f"| idle {axis}: mean / sigma | {p['mean']:+.1f} / {p['std']:.1f} N | "
                     f"{c['mean']:+.1f} / {c['std']:.1f} N ({c['samples']} samples, 4 seeds) |")
        lines.append(f"| idle {axis}: threshold mu + 5 sigma | {p['threshold']:.1f} N | {c['threshold']:.1f} N "
                     f"(lower mu - 5 sigma: {c['threshold_lower']:.1f} N) |")
        ca, cd = c["chi2_all"], c["chi2_decimated"]
        lines.append(f"| idle {axis}: chi-square dof / statistic / critical (0.05) | {p['dof']} / {p['chi2']} / "
                     f"{p['critical']} (passes) | all samples: {ca['dof']} / {ca['statistic']:.1f} / "
                     f"{ca['critical']:.1f} ({'passes' if ca['statistic'] < ca['critical'] else 'fails'}); "
                     f"1 in {c['decimation']}: {cd['dof']} / {cd['statistic']:.1f} / {cd['critical']:.1f} "
                     f"({'passes' if cd['statistic'] < cd['critical'] else 'fails'}) |")
        lines.append(f"| idle {axis}: false alarms at mu +- 5 sigma, 3 samples | once in 4.6e8 years "
                     f"(independent samples) | {c['false_alarms_per_hour']:.2g} per hour (measured "
                     f"autocorrelation rho_1 = {c['autocorrelation'][1]:.3f}); idle run of the figure: "
                     f"{rep.idle_false_alarms[axis]} |")
    labels = {"drill_7mm_x": "7 mm drill, x", "drill_5mm_x": "5 mm drill, x", "drill_3mm_x": "3 mm drill, x",
              "long_drill_3mm_z": "3 mm long drill, z"}
    for name in COLLISIONS:
        s, p = rep.summary(name), PAPER[name]
        paper = "detected" if p["detected"] else "not detected"
        if "latency_ms" in p:
            paper += f", {p['latency_ms']} ms"
        if "exceedances" in p:
            paper += ", exceeds twice"
        got = f"detected {s['detected']}/{s['runs']}"
        if s["latency_ms"]:
            m, lo, hi = s["latency_ms"]
            got += f", latency {m:.2f} ms [{lo:.2f}, {hi:.2f}]"
        if name == "long_drill_3mm_z":
            got += f", {s['detections_per_run']:.1f} detections a run"
        got += f"; peak estimate {s['peak_estimated']:.0f} N, true {s['peak_true']:.0f} N"
        lines.append(f"| {labels[name]} | {paper} | {got} |")
    pred = rep.obstacle["prediction"]
    for name, label, key in (("obstacle_x", "rigid obstacle (5e7 N/m), x, no stop", "pushing"),
                             ("obstacle_x_stop", "rigid obstacle (5e7 N/m), x, stop reaction", "braking")):
        o = rep.obstacle[name]
        what = "drive pushing at its limit: at most" if key == "pushing" else "energy balance with braking"
        lines.append(f"| {label} | - | detected {o['detection_latency'] * 1e3:.2f} ms after contact; peak "
                     f"{o['peak_force'] / 1e3:.1f} kN ({what} {pred[key + '_peak_force'] / 1e3:.1f} kN), travel "
                     f"{o['travel_after_contact'] * 1e3:.2f} mm ({pred[key + '_travel'] * 1e3:.2f} mm); "
                     f"mean force over the last 50 ms {o['final_force'] / 1e3:.1f} kN |")
    return "\n".join(lines)
