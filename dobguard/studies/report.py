"""Figures and a Markdown report of a what-if study's results file (plots only; no simulation).

Each figure is drawn when the study varies what it needs: detection probability
and the latency map over collision size and feed rate; false alarms per hour over
k and the consecutive count; latency over the cutoff; the nominal-model
mismatch's effect on the idle mean and the threshold; the stop reaction's travel
and peak force over the latency.
"""

from __future__ import annotations

import math
from collections import defaultdict
from pathlib import Path

import numpy as np

from .runner import read_results


def _varies(rows, key):
    return key in rows[0] and len({r[key] for r in rows}) > 1


def _group(rows, keys, value, agg=np.nanmean):
    out = defaultdict(list)
    for r in rows:
        if r.get("error"):
            continue
        out[tuple(r[k] for k in keys)].append(r[value])
    return {k: float(agg(np.array(v, dtype=float))) if v else math.nan for k, v in out.items()}


def study_report(results: str | Path, out_dir: str | Path | None = None) -> list[Path]:
    """Write the study's PNG figures and ``report.md`` next to the results (or into ``out_dir``)."""
    from ..plotting import pyplot

    plt = pyplot()
    results = Path(results)
    rows = read_results(results)
    if not rows:
        raise ValueError(f"{results}: no rows")
    out = Path(out_dir) if out_dir else results.with_suffix("")
    out.mkdir(parents=True, exist_ok=True)
    ok = [r for r in rows if not r.get("error")]
    written: list[Path] = []
    size = "drill_diameter" if "drill_diameter" in rows[0] else "peak_force" if "peak_force" in rows[0] else None
    scale = 1e3 if size == "drill_diameter" else 1.0
    size_label = "drill diameter [mm]" if size == "drill_diameter" else "peak force [N]"

    def save(fig, name, rect=None):
        fig.tight_layout(rect=rect)
        path = out / f"{name}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)

    if size and ok:
        from .analysis import aggregate, levels

        feed_levels = levels(ok, "feed_rate", max_levels=4, bins=3)
        feeds = np.array([r["feed_rate"] for r in ok])
        from .analysis import logistic_fit

        with_size = [r for r in ok if r.get("detected") is not None and not math.isnan(float(r["detected"]))]
        fit = None
        if len({r[size] for r in with_size}) >= 3 and len(with_size) >= 20:
            fit = logistic_fit(with_size, [size, "feed_rate"] if _varies(with_size, "feed_rate") else [size])
        fig, ax = plt.subplots(figsize=(7, 4))
        grid_x = np.linspace(min(r[size] for r in ok), max(r[size] for r in ok), 100)
        for (label, member), color in zip(feed_levels, plt.rcParams["axes.prop_cycle"].by_key()["color"]):
            sub = [r for r, m in zip(ok, member(feeds)) if m]
            agg = [a for a in aggregate(sub, size) if a["collision_runs"]]
            xs = [_centre(sub, size, a["level"]) * scale for a in agg]
            rate = np.array([a["rate"] for a in agg])
            err = np.array([[a["rate"] - a["rate_low"] for a in agg], [a["rate_high"] - a["rate"] for a in agg]])
            ax.errorbar(xs, rate, yerr=err, fmt="o", capsize=3, color=color, label=f"feed {_feed_label(label)}")
            if fit is not None:
                f_c = float(np.mean([r["feed_rate"] for r in sub]))
                cols = [grid_x] + ([np.full_like(grid_x, f_c)] if "feed_rate" in fit else [])
                p, lo, hi = fit["predict"](np.column_stack(cols))
                ax.plot(grid_x * scale, p, "-", color=color, lw=1)
                ax.fill_between(grid_x * scale, lo, hi, color=color, alpha=0.15)
        ax.set_xlabel(size_label)
        ax.set_ylabel("detection rate (Wilson 95 %); logistic fit, 95 % band")
        ax.set_ylim(-0.05, 1.05)
        ax.legend(fontsize=7)
        ax.set_title("detection rate versus collision size; the other factors marginalized", fontsize=9)
        save(fig, "detection_probability")
        size_levels = levels(ok, size, max_levels=8, bins=5)
        if len(feed_levels) > 1:
            sizes = np.array([r[size] for r in ok])
            lat = np.array([r.get("latency", math.nan) if r.get("detected") == 1.0 else math.nan for r in ok])
            grid = np.full((len(feed_levels), len(size_levels)), math.nan)
            for i, (_, fm) in enumerate(feed_levels):
                for j, (_, sm) in enumerate(size_levels):
                    sel = fm(feeds) & sm(sizes) & ~np.isnan(lat)
                    if sel.any():
                        grid[i, j] = float(np.median(lat[sel])) * 1e3
            fig, ax = plt.subplots(figsize=(7, 4))
            im = ax.imshow(grid, origin="lower", aspect="auto", cmap="viridis")
            ax.set_xticks(range(len(size_levels)), [_scaled(lab, scale) for lab, _ in size_levels], fontsize=7)
            ax.set_yticks(range(len(feed_levels)), [_feed_label(lab) for lab, _ in feed_levels], fontsize=7)
            for i in range(grid.shape[0]):
                for j in range(grid.shape[1]):
                    if not math.isnan(grid[i, j]):
                        ax.text(j, i, f"{grid[i, j]:.1f}", ha="center", va="center", color="w", fontsize=8)
            ax.set_xlabel(size_label)
            ax.set_ylabel("feed rate [m/min]")
            fig.colorbar(im, label="median detection latency [ms] (detected runs)")
            ax.set_title("detection latency map; the other factors marginalized", fontsize=9)
            save(fig, "latency_map")
        from .analysis import tradeoff

        front = tradeoff(ok)
        if len(front) > 1:
            fig, ax = plt.subplots(figsize=(7, 4))
            fa = np.array([f["false_alarms_per_hour"] for f in front])
            rate = np.array([f["rate"] for f in front])
            on = np.array([f["pareto"] for f in front])
            ax.semilogx(fa[~on], rate[~on], "o", color="tab:gray", ms=4, label="detector settings")
            order = np.argsort(fa[on])
            ax.semilogx(fa[on][order], rate[on][order], "o-", color="tab:red", label="Pareto front")
            positive = fa[fa > 0]
            mid = float(np.sqrt(positive.min() * positive.max())) if positive.size else 1.0
            for f in (f for f in front if f["pareto"]):
                # labels point inwards: right of the left half's points, left of the right half's
                right = f["false_alarms_per_hour"] > mid
                ax.annotate(", ".join(f"{k}={f[k]:g}" for k in ("k", "consecutive", "cutoff") if k in f),
                            (f["false_alarms_per_hour"], f["rate"]), fontsize=6, xytext=(-3, 5) if right else (3, -9),
                            textcoords="offset points", ha="right" if right else "left")
            if positive.size:
                ax.set_xlim(positive.min() / 3, positive.max() * 3)
            ax.set_xlabel("predicted false alarms per hour of idle feeding")
            ax.set_ylabel("detection rate of the study's collisions")
            ax.set_ylim(-0.05, 1.08)
            ax.legend(fontsize=7)
            ax.set_title("trade-off of the detector settings (k, consecutive, cutoff)", fontsize=9)
            save(fig, "tradeoff")
    if _varies(rows, "k") or _varies(rows, "consecutive"):
        fig, ax = plt.subplots(figsize=(7, 4))
        fa = _group(ok, ["consecutive", "k"], "false_alarms_per_hour")
        for n in sorted({key[0] for key in fa}):
            xs = sorted(k for (m, k) in fa if m == n)
            ax.semilogy(xs, [fa[(n, k)] for k in xs], "o-", label=f"{n:g} successive samples")
        ax.set_xlabel("threshold factor k (mu +- k sigma)")
        ax.set_ylabel("false alarms per hour of idle feeding")
        ax.legend(fontsize=7)
        ax.set_title("false alarms (autocorrelation-aware prediction) versus k and N", fontsize=9)
        save(fig, "false_alarms")
    if _varies(rows, "cutoff"):
        lat = _group([r for r in ok if r["detected"] == 1.0], ["cutoff"], "latency")
        xs = sorted(lat)
        fig, ax = plt.subplots(figsize=(7, 4))
        ax.plot([x[0] for x in xs], [lat[x] * 1e3 for x in xs], "o-")
        ax.set_xlabel("cutoff g [rad/s]")
        ax.set_ylabel("mean detection latency [ms]")
        save(fig, "latency_vs_cutoff")
    mism = [m for m in ("mass_mismatch", "damping_mismatch", "coulomb_mismatch") if _varies(rows, m)]
    if mism:
        # each point a dot (the other factors vary too: joining them would draw a tangle); the line
        # is the mean per level, or per quantile bin of a continuous factor, at the bin's centre
        fig, axes = plt.subplots(1, 2, figsize=(9, 4.0))
        colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
        for m, color in zip(mism, colors):
            x = np.array([r[m] for r in ok], dtype=float) * 100
            for ax, key in zip(axes, ("idle_mean", "threshold")):
                y = np.array([r.get(key, math.nan) for r in ok], dtype=float)
                ax.scatter(x, y, s=6, alpha=0.3, color=color, linewidths=0)
                centres, means = binned_means(ok, m, key)
                ax.plot([c * 100 for c in centres], means, "o-", color=color, lw=1.5, ms=4,
                        label=f"{m}: mean per bin")
        axes[0].set_ylabel("idle mean of F_col^ [N]")
        axes[1].set_ylabel("threshold mu + k sigma [N]")
        for ax in axes:
            ax.set_xlabel("nominal parameter error [%]")
        handles, labels = axes[0].get_legend_handles_labels()
        fig.legend(handles, labels, loc="lower center", ncol=len(mism), fontsize=7, frameon=False)
        save(fig, "mismatch", rect=(0, 0.07, 1, 1))  # the legend below the axes, over no data
    if _varies(rows, "stop_reaction"):
        fig, axes = plt.subplots(1, 2, figsize=(9, 3.6))
        for flag, label in ((0.0, "no stop"), (1.0, "stop reaction")):
            sub = [r for r in ok if r["stop_reaction"] == flag and r["detected"] == 1.0]
            axes[0].plot([r["latency"] * 1e3 for r in sub], [r["travel_after_contact"] * 1e3 for r in sub], ".",
                         label=label)
            axes[1].plot([r["latency"] * 1e3 for r in sub], [r["peak_true"] for r in sub], ".", label=label)
        axes[0].set_ylabel("travel after contact [mm]")
        axes[1].set_ylabel("peak impact force [N]")
        for ax in axes:
            ax.set_xlabel("detection latency [ms]")
            ax.legend(fontsize=7)
        save(fig, "stop_reaction")
    written.append(_markdown(rows, ok, size, scale, out, written))
    return written


def binned_means(rows, factor: str, key: str, bins: int = 8) -> tuple[list[float], list[float]]:
    """(centre, mean of ``key``) per level of ``factor``, or per quantile bin where it takes more than
    ``bins`` values, in increasing order: what a line through a random design's points may join."""
    from .analysis import levels

    x = np.array([r[factor] for r in rows], dtype=float)
    y = np.array([r.get(key, math.nan) for r in rows], dtype=float)
    centres, means = [], []
    for _, member in levels(rows, factor, max_levels=bins, bins=bins):
        sel = member(x) & ~np.isnan(y)
        if sel.any():
            centres.append(float(x[sel].mean()))
            means.append(float(y[sel].mean()))
    return centres, means


def _centre(rows, factor, label):
    """Mean of ``factor`` over the rows of one level or bin (its plotting position)."""
    from .analysis import levels

    x = np.array([r[factor] for r in rows], dtype=float)
    member = dict(levels(rows, factor, max_levels=8, bins=5))[label]
    return float(x[member(x)].mean())


def _scaled(label: str, scale: float) -> str:
    try:
        return f"{float(label) * scale:g}"
    except ValueError:  # a bin "[lo, hi)"
        lo, hi = label[1:-1].split(", ")
        return f"{label[0]}{float(lo) * scale:.3g}, {float(hi) * scale:.3g}{label[-1]}"


def _feed_label(label: str) -> str:
    return _scaled(label, 60.0) + " m/min"


#: How the report writes each factor: its unit and the scale from the study's own unit.
FACTOR_UNITS = {"feed_rate": ("m/min", 60.0), "drill_diameter": ("mm", 1e3), "peak_force": ("N", 1.0),
                "k": ("sigma", 1.0), "consecutive": ("samples", 1.0), "cutoff": ("rad/s", 1.0),
                "mass_mismatch": ("relative error", 1.0), "damping_mismatch": ("relative error", 1.0),
                "coulomb_mismatch": ("relative error", 1.0), "noise_level": ("x nominal", 1.0),
                "stop_reaction": ("0/1", 1.0), "cutting_level": ("N", 1.0), "estimator_step": ("ms", 1e3),
                "budget": ("per h", 1.0), "adapt": ("0/1", 1.0), "drift_damping": ("relative change", 1.0),
                "drift_coulomb": ("relative change", 1.0), "drift_mass": ("relative change", 1.0),
                "drift_noise": ("relative change", 1.0), "damping_rate": ("N/(m/s)/s", 1.0)}


def _heading(factor: str) -> str:
    unit = FACTOR_UNITS.get(factor, ("", 1.0))[0]
    return f"{factor} [{unit}]" if unit else factor


def _false_alarms(a: dict) -> str:
    """One rate, or one per detector setting of the level (never their mean)."""
    pairs = a["false_alarms_by_setting"]
    if len(pairs) == 1:
        return f"{pairs[0][1]:.3g}"
    return "; ".join(f"{v:.3g} ({', '.join(f'{k}={s[k]:g}' if isinstance(s[k], (int, float)) else f'{k}={s[k]}' for k in s)})"
                     for s, v in pairs)


def _markdown(rows, ok, size, scale, out, figures) -> Path:
    """Aggregated tables only: per factor level or bin, the sensitivity ranking and the trade-off."""
    from .analysis import aggregate, first_order_sensitivity, tradeoff

    lines = [f"# Study report: {len(rows)} points, {len(rows) - len(ok)} failed", ""]
    factors = [k for k in ("feed_rate", "drill_diameter", "peak_force", "k", "consecutive", "cutoff",
                           "mass_mismatch", "damping_mismatch", "coulomb_mismatch", "noise_level", "stop_reaction",
                           "adapt", "drift_damping", "drift_coulomb", "drift_mass", "drift_noise", "damping_rate",
                           "seed") if ok and k in ok[0] and _varies(ok, k)]
    for f in factors:
        if f == "seed":
            continue
        lines += [f"## {_heading(f)}", "", "| level | runs | detected (Wilson 95 %) | latency median [q1, q3] [ms] | "
                  "undetected | false alarms per hour (per detector setting) |", "|---|---|---|---|---|---|"]
        for a in aggregate(ok, f):
            rate = ("-" if not a["collision_runs"] else
                    f"{a['detected']}/{a['collision_runs']} = {a['rate'] * 100:.0f} % "
                    f"[{a['rate_low'] * 100:.0f}, {a['rate_high'] * 100:.0f}]")
            lat = ("-" if math.isnan(a["latency_median"]) else
                   f"{a['latency_median'] * 1e3:.2f} [{a['latency_q1'] * 1e3:.2f}, {a['latency_q3'] * 1e3:.2f}]")
            level = _scaled(a["level"], FACTOR_UNITS.get(f, ("", 1.0))[1])
            lines.append(f"| {level} | {a['runs']} | {rate} | {lat} | {a['undetected']} | {_false_alarms(a)} |")
        lines.append("")
    outputs = [o for o in ("detected", "latency", "false_alarms_per_hour") if ok and o in ok[0]]
    if ok and "false_alarm" in ok[0] and any(_varies(ok, d) for d in ("drift_damping", "drift_coulomb", "drift_mass",
                                                                       "drift_noise", "damping_rate", "adapt")):
        outputs.append("false_alarm")  # the machine changed after the calibration: the alarms it raised
    # The false-alarm rate spans decades: its sensitivity is of log10 of it (a variance of the
    # raw rate would be the few largest values').
    ranked = [{**r, "false_alarms_per_hour": math.log10(max(float(r["false_alarms_per_hour"]), 1e-300))}
              if "false_alarms_per_hour" in r else r for r in ok]
    if ok and "saltelli_block" in ok[0] and outputs:
        from .analysis import saltelli_factors, sobol_indices

        design = saltelli_factors(ranked, factors)
        lines += ["## Sensitivity: Sobol' indices (Saltelli design; first order / total, 95 % bootstrap; "
                  "false alarms as log10)", "",
                  "| factor | " + " | ".join(outputs) + " |", "|---|" + "---|" * len(outputs)]
        idx = {o: sobol_indices(ranked, design, o) for o in outputs}
        for f in sorted(design, key=lambda f: -np.nan_to_num(idx[outputs[0]][f]["total"])):
            cells = [f"{idx[o][f]['first']:.2f} [{idx[o][f]['first_low']:.2f}, {idx[o][f]['first_high']:.2f}] / "
                     f"{idx[o][f]['total']:.2f} [{idx[o][f]['total_low']:.2f}, {idx[o][f]['total_high']:.2f}]"
                     for o in outputs]
            lines.append(f"| {f} | " + " | ".join(cells) + " |")
        lines += ["", "(latency over the detected runs only: base rows with an undetected block are left out)", ""]
    elif factors and outputs:
        sens = {o: first_order_sensitivity(ranked, [f for f in factors if f != "seed"] + (["seed"] if "seed" in
                                                                                          factors else []), o)
                for o in outputs}
        lines += ["## Sensitivity (first-order: share of the variance explained by the factor alone; false alarms "
                  "as log10)", "",
                  "| factor | " + " | ".join(outputs) + " |", "|---|" + "---|" * len(outputs)]
        order = sorted(sens[outputs[0]], key=lambda f: -np.nan_to_num(sens[outputs[0]][f]))
        for f in order:
            lines.append(f"| {f} | " + " | ".join(f"{sens[o][f]:.2f}" for o in outputs) + " |")
        lines.append("")
    front = tradeoff(ok)
    if len(front) > 1:
        keys = [k for k in ("k", "consecutive", "cutoff") if k in front[0]]
        lines += ["## Trade-off of the detector settings (Pareto front marked)", "",
                  "| " + " | ".join(keys) + " | false alarms per hour | detected (Wilson 95 %) | front |",
                  "|" + "---|" * (len(keys) + 3)]
        for f in sorted(front, key=lambda f: f["false_alarms_per_hour"]):
            rate = ("-" if not f["collision_runs"] else
                    f"{f['rate'] * 100:.0f} % [{f['rate_low'] * 100:.0f}, {f['rate_high'] * 100:.0f}]")
            lines.append("| " + " | ".join(f"{f[k]:g}" for k in keys) + f" | {f['false_alarms_per_hour']:.3g} | "
                         f"{rate} | {'yes' if f['pareto'] else ''} |")
        lines.append("")
    failed = [r for r in rows if r.get("error")]
    if failed:
        lines += ["", "Failed points:", ""] + [f"- `{r['id']}`: {r['error']}" for r in failed[:20]]
    lines += [""] + [f"![{p.stem}]({p.name})" for p in figures]
    path = out / "report.md"
    path.write_text("\n".join(lines) + "\n")
    return path
