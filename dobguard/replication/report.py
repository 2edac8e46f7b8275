"""Figures of the paper replication, plotted from the files :func:`dobguard.replication.paper.replicate` wrote.

Only plots: no simulation here.  Figures (PNG): ``fig4_idle``, ``fig5_histogram``,
``fig6_x_collisions``, ``fig7_z_collision``, ``fig8_zoom_7mm`` (as the paper's
Figs. 4-8) and ``obstacle_stop``.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from ..plotting import pyplot
from .paper import default_out, load

H = 0.000125
#: The PNG text key holding the SHA-256 of the :data:`INPUTS_FILE` written beside the figure.
DIGEST_KEY = "dobguard-inputs"


#: The file beside the figures that holds what they were drawn from (see :func:`figure_inputs`).
INPUTS_FILE = "figure_inputs.json"
#: Samples of each trace column kept in :func:`figure_inputs` (evenly spaced, both ends included).
TRACE_SAMPLES = 16
#: Relative tolerance of :func:`inputs_differences`: far above the last bits that the BLAS kernel,
#: its thread count or the libm of another machine move, far below anything a figure can show.
INPUTS_RTOL = 1e-9


def figure_inputs(rep, traces: dict) -> dict:
    """What the replication figures are drawn from, in a form compared at a tolerance.

    The plotting code (SHA-256 of this module: exact), every number of the replication
    but the wall time, and for each trace column its length, minimum, maximum, mean,
    root mean square and :data:`TRACE_SAMPLES` evenly spaced samples.  Compare two with
    :func:`inputs_differences`: the last bits of the calibration's autocorrelation depend
    on the BLAS kernel and its thread count (``np.dot``), so no exact digest of the numbers
    can pass on every machine.

    Parameters
    ----------
    rep : Replication
        As :func:`dobguard.replication.paper.load` returns it.
    traces : dict of str to structured array
        The runs the figures show.

    Returns
    -------
    dict
        JSON-serializable.
    """
    import dataclasses
    import hashlib

    numbers = {k: v for k, v in dataclasses.asdict(rep).items() if k != "wall_time"}
    summary = {}
    for name in sorted(traces):
        arr = traces[name]
        cols = {}
        for col in arr.dtype.names:
            x = np.asarray(arr[col], dtype=float)
            idx = np.unique(np.linspace(0, x.size - 1, TRACE_SAMPLES).round().astype(int)) if x.size else []
            cols[col] = {"n": int(x.size), "min": float(x.min()) if x.size else None,
                         "max": float(x.max()) if x.size else None, "mean": float(x.mean()) if x.size else None,
                         "rms": float(np.sqrt(np.mean(x * x))) if x.size else None,
                         "samples": [float(x[i]) for i in idx]}
        summary[name] = cols
    return {"code": hashlib.sha256(Path(__file__).read_bytes()).hexdigest(),
            "numbers": json.loads(json.dumps(numbers, default=float)), "traces": summary}


def inputs_differences(expected: dict, actual: dict, rtol: float = INPUTS_RTOL) -> list[str]:
    """Where two :func:`figure_inputs` differ: a list of ``path: expected != actual`` lines.

    Strings, integers, Booleans and the structure compare exactly; floats within ``rtol``
    relative to the larger of the two, or to the largest magnitude of their trace column
    (a value crossing zero is not a relative change), and NaN equals NaN.
    """
    out: list[str] = []

    def close(a: float, b: float, scale: float) -> bool:
        if math.isnan(a) or math.isnan(b):
            return math.isnan(a) and math.isnan(b)
        return abs(a - b) <= rtol * max(abs(a), abs(b), scale)

    def walk(a, b, path: str, scale: float) -> None:
        if isinstance(a, dict) and isinstance(b, dict):
            if sorted(a) != sorted(b):
                out.append(f"{path}: keys {sorted(set(a) ^ set(b))} in one only")
                return
            if "samples" in a and "min" in a and a["n"] and b["n"]:  # a trace column's scale
                scale = max(abs(a["min"]), abs(a["max"]), abs(b["min"]), abs(b["max"]))
            for k in a:
                walk(a[k], b[k], f"{path}/{k}", scale)
        elif isinstance(a, list) and isinstance(b, list):
            if len(a) != len(b):
                out.append(f"{path}: {len(a)} entries != {len(b)}")
                return
            for i, (u, v) in enumerate(zip(a, b)):
                walk(u, v, f"{path}[{i}]", scale)
        elif isinstance(a, float) and isinstance(b, (int, float)) and not isinstance(b, bool) \
                or isinstance(b, float) and isinstance(a, (int, float)) and not isinstance(a, bool):
            if not close(float(a), float(b), scale):
                out.append(f"{path}: {a!r} != {b!r}")
        elif type(a) is not type(b) or a != b:
            out.append(f"{path}: {a!r} != {b!r}")

    walk(expected, actual, "", 0.0)
    return out


def _inputs_text(inputs: dict) -> str:
    return json.dumps(inputs, indent=0, sort_keys=True) + "\n"


def figure_digest(png: str | Path) -> str | None:
    """The digest of the inputs file a figure was written with (None for a PNG without one)."""
    from PIL import Image

    with Image.open(png) as im:
        return im.text.get(DIGEST_KEY) if hasattr(im, "text") else None


def inputs_file_digest(path: str | Path) -> str:
    """SHA-256 of an inputs file (:data:`INPUTS_FILE`) as written: what its figures carry."""
    import hashlib

    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _thresholds(ax, cal, label=True):
    ax.axhline(cal["threshold"], color="tab:red", lw=1, ls="--",
               label=f"mu + 5 sigma = {cal['threshold']:.1f} N" if label else None)
    ax.axhline(cal["threshold_lower"], color="tab:red", lw=1, ls=":",
               label=f"mu - 5 sigma = {cal['threshold_lower']:.1f} N" if label else None)


def figures(out_dir: str | Path | None = None, fig_dir: str | Path | None = None) -> list[Path]:
    """Write the replication figures; returns their paths.

    Parameters
    ----------
    out_dir : path, optional
        A folder written by :func:`dobguard.replication.paper.replicate` (default: ``./dist/replication``).
    fig_dir : path, optional
        Where to write the PNGs (default ``out_dir/figures``).
    """
    from scipy import stats

    plt = pyplot()
    out_dir = Path(out_dir) if out_dir is not None else default_out()
    rep, traces = load(out_dir)
    fig_dir = Path(fig_dir) if fig_dir else Path(out_dir) / "figures"
    fig_dir.mkdir(parents=True, exist_ok=True)
    cal = rep.calibrations
    written = []
    inputs = fig_dir / INPUTS_FILE  # what every figure here is drawn from, compared at a tolerance
    inputs.write_text(_inputs_text(figure_inputs(rep, traces)))
    digest = inputs_file_digest(inputs)

    def save(fig, name):
        path = fig_dir / f"{name}.png"
        fig.tight_layout()
        fig.savefig(path, dpi=110, metadata={DIGEST_KEY: digest, "Software": "dobguard.replication.report"})
        plt.close(fig)
        written.append(path)

    # Fig. 4: idle estimates with the thresholds.
    fig, axes = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True)
    for ax, axis in zip(axes, ("x", "z")):
        r = traces[f"idle_{axis}"]
        ax.plot(r["time"], r["estimator.force_collision"], lw=0.6, color="tab:blue", label="estimated F_col")
        _thresholds(ax, cal[axis])
        ax.set_ylabel("force [N]")
        ax.set_title(f"({'a' if axis == 'x' else 'b'}) idling at 50 m/min, {axis} axis")
        ax.legend(loc="upper right", fontsize=7)
        ax.set_ylim(-1.6 * abs(cal[axis]["threshold_lower"]), 1.6 * cal[axis]["threshold"])
    axes[-1].set_xlabel("time [s]")
    save(fig, "fig4_idle")

    # Fig. 5: histogram with the normal fit.
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.6))
    for ax, axis in zip(axes, ("x", "z")):
        c = cal[axis]
        counts, edges = np.array(c["histogram_counts"]), np.array(c["histogram_edges"])
        width = np.diff(edges)
        ax.bar(edges[:-1], counts / (counts.sum() * width), width=width, align="edge", color="tab:gray",
               alpha=0.6, label="estimated F_col (idle)")
        x = np.linspace(edges[0], edges[-1], 400)
        ax.plot(x, stats.norm.pdf(x, c["mean"], c["std"]), "k", lw=1.2, label="normal fit")
        cd = c["chi2_decimated"]
        ax.set_title(f"({'a' if axis == 'x' else 'b'}) {axis}: mu = {c['mean']:.1f} N, sigma = {c['std']:.1f} N\n"
                     f"chi2 (1 in {c['decimation']}) {cd['statistic']:.1f} < {cd['critical']:.1f}, "
                     f"dof {cd['dof']}", fontsize=8)
        ax.set_xlabel("force [N]")
        ax.legend(fontsize=7)
    axes[0].set_ylabel("probability density [1/N]")
    save(fig, "fig5_histogram")

    # Fig. 6: x collisions.
    fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    for ax, name, label in zip(axes, ("drill_7mm_x", "drill_5mm_x", "drill_3mm_x"),
                               ("(a) 7 mm drill", "(b) 5 mm drill", "(c) 3 mm drill")):
        r = traces[name]
        t0 = r["time"][np.flatnonzero(r["plant.contact"])[0]]
        t = (r["time"] - t0) * 1e3
        ax.plot(t, r["estimator.force_collision"], lw=0.8, label="estimated F_col")
        ax.plot(t, r["plant.force_collision_true"], lw=0.8, color="tab:orange", label="true impact force")
        _thresholds(ax, cal["x"], label=name == "drill_7mm_x")
        s = rep.summary(name)
        shown = "detected" if r["estimator.collision"].any() else "not detected"
        ax.set_title(f"{label}: detected in {s['detected']}/{s['runs']} seeds; shown: seed {rep.seeds[0]} "
                     f"({shown})", fontsize=9)
        ax.set_ylabel("force [N]")
        ax.set_xlim(-40, 40)
        ax.legend(loc="upper left", fontsize=7)
    axes[-1].set_xlabel("time after first contact [ms]")
    save(fig, "fig6_x_collisions")

    # Fig. 7: z collision.
    fig, ax = plt.subplots(figsize=(8, 3.4))
    r = traces["long_drill_3mm_z"]
    t0 = r["time"][np.flatnonzero(r["plant.contact"])[0]]
    t = (r["time"] - t0) * 1e3
    ax.plot(t, r["estimator.force_collision"], lw=0.8, label="estimated F_col")
    ax.plot(t, r["plant.force_collision_true"], lw=0.8, color="tab:orange", label="true impact force")
    _thresholds(ax, cal["z"])
    ax.set_xlim(-40, 40)
    ax.set_xlabel("time after first contact [ms]")
    ax.set_ylabel("force [N]")
    ax.set_title("3 mm long drill, z axis feeding down (forces against the motion are negative)", fontsize=9)
    # beside the axes: inside, any corner covers a threshold line or the estimate
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7, borderaxespad=0.0)
    fig.set_size_inches(9.6, 3.4)
    save(fig, "fig7_z_collision")

    # Fig. 8: zoom on the 7 mm detection.
    fig, ax = plt.subplots(figsize=(8, 3.6))
    r = traces["drill_7mm_x"]
    k0 = int(np.flatnonzero(r["plant.contact"])[0])
    t0 = r["time"][k0]
    t = (r["time"] - t0) * 1e3
    ax.plot(t, r["estimator.force_collision"], ".-", lw=0.8, ms=3, label="estimated F_col (FMU output)")
    ax.plot(t, r["plant.force_collision_true"], lw=0.8, color="tab:orange", label="true impact force")
    _thresholds(ax, cal["x"])
    alarm = np.flatnonzero(r["estimator.collision"])
    if alarm.size:
        t_det = (r["estimator.detection_time"][alarm[0]] - t0) * 1e3
        ax.axvline(0, color="k", lw=0.8)
        ax.axvline(t_det, color="tab:green", lw=1.2, label=f"detection, {t_det:.3f} ms after contact")
    ax.set_xlim(-2, 8)
    ax.set_ylim(1.15 * cal["x"]["threshold_lower"], 1500)  # both thresholds in view, as in the legend
    ax.set_xlabel("time after first contact [ms]")
    ax.set_ylabel("force [N]")
    ax.set_title("7 mm drill, x axis: detection (paper: 2.9 ms)", fontsize=9)
    ax.legend(loc="upper left", fontsize=7)
    save(fig, "fig8_zoom_7mm")

    # Obstacle with and without the stop reaction: the impact, the rebound, and what the drive does
    # next (without the stop it drives back into the obstacle at its current limit; with the
    # torque-off stop the axis coasts back against friction alone).
    window = [-2.0, 0.0]
    fig, axes = plt.subplots(3, 1, figsize=(8, 6.6), sharex=True)
    in_view = []
    for name, label in (("obstacle_x", "no stop"), ("obstacle_x_stop", "stop reaction (category 1: torque off)")):
        r = traces[name]
        contact = np.flatnonzero(r["plant.contact"])
        t0 = r["time"][contact[0]]
        t = (r["time"] - t0) * 1e3
        axes[0].plot(t, r["plant.force_collision_true"] / 1e3, lw=1, label=label)
        axes[1].plot(t, (r["plant.position_true"] - 0.3) * 1e3, lw=1, label=label)
        axes[2].plot(t, r["plant.current_ref"], lw=1, label=label)
        window[1] = max(window[1], float(t[-1]))  # to the end of the run
        in_view.append((r["plant.position_true"][t >= window[0]] - 0.3) * 1e3)
        again = contact[np.flatnonzero(np.diff(contact) > 1)[:1] + 1]  # the first contact after a release
        if again.size:
            t_again = (r["time"][again[0]] - t0) * 1e3
            axes[0].annotate(f"contact again at {t_again:.0f} ms", (t_again, 0.0), xytext=(t_again - 30, 50),
                             fontsize=7, arrowprops={"arrowstyle": "->", "lw": 0.6})
    axes[0].set_ylabel("impact force [kN]")
    axes[1].set_ylabel("position - contact [mm]")
    axes[2].set_ylabel("current reference [A]")
    axes[2].set_xlabel("time after first contact [ms]")
    axes[0].set_title("rigid obstacle (5e7 N/m) at 50 m/min, x axis: the impact is over in 7 ms; then the "
                      "drive pushes again, or, stopped, lets the axis coast", fontsize=8)
    for ax in axes:
        ax.set_xlim(*window)
    axes[2].legend(fontsize=7, loc="center right")  # one legend, where no line runs
    # y limits from what is in the time window (autoscaling would span the whole 300 mm approach)
    lo, hi = min(v.min() for v in in_view), max(v.max() for v in in_view)
    axes[1].set_ylim(lo - 0.1 * (hi - lo), hi + 0.1 * (hi - lo))
    save(fig, "obstacle_stop")
    return written
