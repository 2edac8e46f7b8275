"""Importable examples: each returns its results; the CLI prints them, the tests check them."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .synthetic import explaining_current, half_sine_pulse, quantize, trapezoidal_move


@dataclass
class DemoResult:
    """Outcome of :func:`estimator_demo`."""

    trace: np.ndarray              # structured array from the FMU run
    contact_time: float            # onset of the injected force [s]
    detection_time: float          # first detection [s], nan if none
    peak_force_true: float         # injected peak [N]
    peak_force_estimated: float    # max of force_collision [N]
    idle_std: float                # std of force_collision before the collision [N]
    max_abs_core_difference: float  # FMU vs core vectorized path [N]

    @property
    def latency(self) -> float:
        """Detection latency from the contact onset [s] (nan if not detected)."""
        return self.detection_time - self.contact_time


def estimator_demo(fmu_path: str | Path | None = None, seed: int = 1, peak_force: float = 1500.0,
                   duration: float = 0.4) -> DemoResult:
    """x axis at 50 m/min hit by a 3 ms half-sine force, estimated through the FMU.

    The input signals are synthetic (until the plant FMU exists): the current
    that explains a trapezoidal 50 m/min move of the paper's x axis exactly
    (torque constant 0.8 N.m/A), plus white current noise scaled so that the
    estimator's second-order low-pass leaves the paper's idle sigma of
    81.3 N, with 20-bit encoder quantization.

    Parameters
    ----------
    fmu_path : path, optional
        ``CollisionEstimator.fmu`` (default: ``dist/``, built if missing).
    seed : int
        Noise seed.
    peak_force : float
        Peak of the injected collision force [N].
    duration : float
        Simulated time [s].

    Returns
    -------
    DemoResult
    """
    from collision_estimator import DEFAULTS, CollisionEstimator

    from ..fmi.builds import DIST, build
    from ..fmi.fmurun import FmuInstance, run_estimator_fmu

    p = DEFAULTS
    h = p["sample_time"]
    n = int(round(duration / h))
    motion = trapezoidal_move(n, h, feed=50.0 / 60.0, accel=5.0, z0=0.05, t_start=0.01)
    contact = 0.3
    force = half_sine_pulse(motion.time, contact, 0.003, peak_force)
    current = explaining_current(motion, p["torque_constant"], p["lead"], p["mass_total"],
                                 p["mass_stage"], p["damping"], p["coulomb"], p["gravity"], force)
    # White noise of variance q gives q * sum(impulse response^2) after LPF^2.
    est = CollisionEstimator()
    impulse = np.zeros(400)
    impulse[1] = 1.0  # sample 0 primes the filters at rest
    resp = CollisionEstimator().run(impulse, np.zeros(400)).force_disturbance / est.coef.thrust_gain
    noise_std = 81.3 / (est.coef.thrust_gain * float(np.sqrt(np.sum(resp ** 2))))
    rng = np.random.default_rng(seed)
    current = current + rng.normal(0.0, noise_std, n)
    position = quantize(motion.position, p["lead"])

    path = Path(fmu_path) if fmu_path else DIST / "CollisionEstimator.fmu"
    if not path.exists():
        build("CollisionEstimator", path.parent)
    fmu = FmuInstance(path, "demo")
    try:
        trace = run_estimator_fmu(fmu, current, position)
    finally:
        fmu.close()
    core = est.run(current, position)
    hit = np.flatnonzero(trace["collision"])
    idle = (motion.time > 0.15) & (motion.time < contact)
    return DemoResult(
        trace=trace, contact_time=contact,
        detection_time=float(trace["time"][hit[0]]) if hit.size else float("nan"),
        peak_force_true=peak_force, peak_force_estimated=float(trace["force_collision"].max()),
        idle_std=float(trace["force_collision"][idle].std()),
        max_abs_core_difference=float(np.max(np.abs(trace["force_collision"] - core.force_collision))))


#: How the shipped example trace was generated (recorded beside it as JSON).
EXAMPLE_TRACE = {
    "plant": dict(reciprocate=True, start_position=0.0, end_position=0.16, dwell_time=0.02, feed_rate=50.0 / 60.0,
                  return_feed_rate=0.25, seed=7, impact_type=6, tool_diameter=0.007, tool_overhang=0.045,
                  tool_strength=3.5e9, contact_position=0.12, contact_side=1),
    "duration": 3.0,
    "columns": {"time": "ms", "current": "percent of 10 A rated", "position": "encoder counts, 2**20 per rev"},
}


def make_example_trace(path: str | Path) -> Path:
    """Write the example servo trace: x axis reciprocating, a 7 mm drill hit on the first pass.

    Columns as a CNC's trace tool might export them: ``t_ms`` [ms], ``iq_pct``
    [% of 10 A], ``enc_counts`` [2**20 counts/rev, 16 mm lead].  The plant's
    true parameters are the x preset's (Ma 227 kg, Da 667, Ca 89.3 N).
    """
    import json

    from ballscrew_axis import BallScrewAxis

    ax = BallScrewAxis(**EXAMPLE_TRACE["plant"])
    n = int(round(EXAMPLE_TRACE["duration"] / ax.h))
    r = ax.simulate(n)
    path = Path(path)
    counts = np.rint(r["position"] * ax.counts_per_meter).astype(np.int64)
    with open(path, "w") as fh:
        fh.write("t_ms,iq_pct,enc_counts\n")
        for k in range(n + 1):
            fh.write(f"{k * 0.125:.3f},{r['current_ref'][k] * 10.0:.6f},{counts[k]}\n")
    truth = dict(EXAMPLE_TRACE, true_parameters={"mass_total": ax.mass_total, "damping": ax.p["damping"],
                                                 "coulomb": ax.p["coulomb"], "force_gravity": ax.force_gravity})
    path.with_suffix(".json").write_text(json.dumps(truth, indent=1))
    (path.parent / (path.stem + ".toml")).write_text(
        f'path = "{path.name}"\ntime_column = "t_ms"\ntime_unit = "ms"\ncurrent_column = "iq_pct"\n'
        'current_unit = "%"\nrated_current = 10.0\nposition_column = "enc_counts"\n'
        'position_unit = "counts"\ncounts_per_rev = 1048576\nlead = 0.016\n')
    return path
