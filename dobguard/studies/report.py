"""Figures and a Markdown report of a what-if study's results file (plots only; no simulation).

The report has a table for every axis the study varies (its levels, or quantile bins of a continuous
one: detection with its Wilson interval, latency, the measured alarms before contact, the predicted
false alarms per detector setting), the sensitivity of the outputs to the factors (Sobol' indices by
SALib for a Saltelli design, Morris' mu* for a Morris design, the correlation ratio otherwise), and the
detector settings' trade-off.  Each figure is drawn when the study varies what it needs: detection
probability and the latency map over collision size and feed rate; the detector settings side by
side; false alarms per hour over k and the consecutive count; latency over the cutoff; the
nominal-model mismatch's effect on the idle mean and the threshold; the stop reaction's travel and
peak force over the latency.  A machine study's results get the machine's report
(:func:`dobguard.studies.machine.machine_report`).

Which axes a study varies, and its design, come from the record beside its results
(``NAME.study.json``, :func:`dobguard.studies.runner.write_spec_record`); without it, from the columns.
"""

from __future__ import annotations

import math
from collections import defaultdict
from pathlib import Path

import numpy as np

from .runner import AXIS_TABLE, TABLE, read_results, read_spec_record

#: The axes that set the detector or what it meets, drawn side by side in the settings figure.
SETTING_AXES = ("detector", "budget", "cutting_level", "estimator_step", "adapt", "axis", "impact")


def _varies(rows, key):
    return bool(rows) and key in rows[0] and len({str(r[key]) for r in rows}) > 1


def _group(rows, keys, value, agg=np.nanmean):
    out = defaultdict(list)
    for r in rows:
        if r.get("error"):
            continue
        out[tuple(r[k] for k in keys)].append(r[value])
    return {k: float(agg(np.array(v, dtype=float))) if v else math.nan for k, v in out.items()}


def study_factors(rows: list[dict], record: dict | None) -> list[str]:
    """The axes a study varies: from its record (more than one value in the spec), else every axis
    column whose rows hold more than one value; in the table's order."""
    from .design import is_factor

    if record is not None:
        named = {n for n, v in record.get("axes", []) if is_factor(v)}
    else:
        named = {a.name for a in AXIS_TABLE if _varies(rows, a.name)}
    return [a.name for a in AXIS_TABLE if a.name in named]


def is_machine_results(results: str | Path) -> bool:
    """A machine study's results file (its record says so, or its columns are the machine's)."""
    import csv

    record = read_spec_record(results)
    if record is not None:
        return record.get("kind") == "machine"
    with open(results, newline="") as fh:
        header = next(csv.reader(fh), [])
    return "program" in header and "first_detector" in header


def study_report(results: str | Path, out_dir: str | Path | None = None) -> list[Path]:
    """Write the study's PNG figures and ``report.md`` next to the results (or into ``out_dir``);
    a machine study's results get :func:`dobguard.studies.machine.machine_report`.

    Raises
    ------
    dobguard.studies.design.StudyError
        Not a study's results file; no rows.
    """
    from .design import StudyError

    results = Path(results)
    if is_machine_results(results):
        from .machine import machine_report

        return list(machine_report(results, out_dir).values())
    from ..plotting import pyplot

    plt = pyplot()
    rows = read_results(results)
    if not rows:
        raise StudyError(f"{results}: no rows (the study wrote no point yet)")
    record = read_spec_record(results)
    out = Path(out_dir) if out_dir else results.with_suffix("")
    out.mkdir(parents=True, exist_ok=True)
    ok = [r for r in rows if not r.get("error")]
    factors = study_factors(ok or rows, record)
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

    have = set(ok[0]) if ok else set()  # the outputs the study kept

    settings = [a for a in SETTING_AXES if a in factors]
    if settings and {"detected", "latency", "false_alarm"} <= have:
        settings_figure(ok, settings, plt, save)
    if size and size in factors and ok and {"detected", "latency"} <= have:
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
        # each feed's points a little to the side of the others' (their intervals would hide each other)
        span = (max(r[size] for r in ok) - min(r[size] for r in ok)) * scale or 1.0
        for i, ((label, member), color) in enumerate(zip(feed_levels, plt.rcParams["axes.prop_cycle"].by_key()["color"])):
            sub = [r for r, m in zip(ok, member(feeds)) if m]
            agg = [a for a in aggregate(sub, size) if a["collision_runs"]]
            dodge = (i - (len(feed_levels) - 1) / 2) * 0.015 * span
            xs = [_centre(sub, size, a["level"]) * scale + dodge for a in agg]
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

    front = tradeoff(ok) if {"detected", "false_alarms_per_hour"} <= have else []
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
    if ("k" in factors or "consecutive" in factors) and "false_alarms_per_hour" in have:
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
    if "cutoff" in factors and {"detected", "latency"} <= have:
        det = [r for r in ok if r.get("detected") == 1.0]
        cut = sorted({r["cutoff"] for r in det})
        if cut:
            fig, ax = plt.subplots(figsize=(7, 4))
            lat = [np.array([r["latency"] for r in det if r["cutoff"] == c]) * 1e3 for c in cut]
            med = [float(np.median(v)) for v in lat]
            err = [[m - float(np.quantile(v, 0.25)) for m, v in zip(med, lat)],
                   [float(np.quantile(v, 0.75)) - m for m, v in zip(med, lat)]]
            ax.errorbar(cut, med, yerr=err, fmt="o-", capsize=3)
            for c, m, v in zip(cut, med, lat):
                ax.annotate(f"{v.size} runs", (c, m), xytext=(4, 4), textcoords="offset points", fontsize=6)
            ax.set_xlabel("cutoff g [rad/s]")
            ax.set_ylabel("detection latency [ms]: median, quartiles")
            ax.set_title("detection latency versus the estimator's cutoff (detected runs; the other factors "
                         "marginalized)", fontsize=9)
            save(fig, "latency_vs_cutoff")
    mism = [m for m in ("mass_mismatch", "damping_mismatch", "coulomb_mismatch") if m in factors]
    if mism and {"idle_mean", "threshold"} <= have:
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
    if "stop_reaction" in factors and {"detected", "latency", "travel_after_contact", "peak_true"} <= have:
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
    written.append(_markdown(rows, ok, factors, record, out, written))
    return written


def _setting_label(r, settings) -> str:
    return ", ".join(f"{a}={_level_text(a, r[a])}" for a in settings)


def _level_text(axis: str, value) -> str:
    if isinstance(value, str):
        return value
    a = TABLE.get(axis)
    scale = a.report_scale if a is not None else 1.0
    return f"{float(value) * scale:g}"


def settings_figure(ok, settings, plt, save) -> None:
    """Per combination of the detector settings the study varies: the detection rate (Wilson 95 %) and
    the share of runs with an alarm before their contact, beside the latency of the detected runs."""
    from .analysis import wilson_interval

    groups: dict[tuple, list[dict]] = {}
    for r in ok:
        groups.setdefault(tuple(r[a] for a in settings), []).append(r)
    keys = sorted(groups, key=lambda k: [str(v) for v in k])
    labels = ["\n".join(_level_text(a, groups[k][0][a]) for a in settings) for k in keys]
    fig, axes = plt.subplots(1, 2, figsize=(min(5 + 0.9 * len(keys), 15), 4.4))
    x = np.arange(len(keys))
    for name, key, color, dx in (("detected", "detected", "tab:blue", -0.1),
                                 ("alarm before contact", "false_alarm", "tab:red", 0.1)):
        vals = []
        for k in keys:
            v = [r[key] for r in groups[k] if r.get(key) is not None and not math.isnan(float(r[key]))]
            lo, hi = wilson_interval(int(sum(v)), len(v))
            p = sum(v) / len(v) if v else math.nan
            vals.append((p, p - lo, hi - p))
        p = np.array(vals)
        axes[0].errorbar(x + dx, p[:, 0], yerr=[p[:, 1], p[:, 2]], fmt="o", capsize=3, color=color, label=name)
    axes[0].set_ylim(-0.05, 1.3)
    axes[0].set_yticks([0, 0.2, 0.4, 0.6, 0.8, 1.0])
    axes[0].set_ylabel("share of runs (Wilson 95 %)")
    axes[0].legend(fontsize=7, loc="upper center", ncol=2)
    rng = np.random.default_rng(0)
    for i, k in enumerate(keys):
        lat = np.array([r["latency"] for r in groups[k] if r.get("detected") == 1.0]) * 1e3
        if lat.size:
            axes[1].plot(i + rng.uniform(-0.12, 0.12, lat.size), lat, ".", color="tab:blue", alpha=0.6)
            axes[1].plot([i - 0.25, i + 0.25], [np.median(lat)] * 2, "-", color="k", lw=2)
    axes[1].set_ylabel("detection latency [ms] (detected runs; bar: median)")
    what = " / ".join(TABLE[a].heading if a in TABLE else a for a in settings)
    for ax in axes:
        ax.set_xticks(x, labels, fontsize=7)
        ax.set_xlim(-0.5, len(keys) - 0.5)
        ax.set_xlabel(what, fontsize=8)
        ax.grid(True, axis="y", alpha=0.3)
    fig.suptitle("the detector settings side by side (" + ", ".join(settings) + "; the other factors marginalized)",
                 fontsize=9)
    save(fig, "settings")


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
    except ValueError:
        if not label.startswith(("[", "(")):  # a text level (a detector's name)
            return label
        lo, hi = label[1:-1].split(", ")  # a bin "[lo, hi)"
        return f"{label[0]}{float(lo) * scale:.3g}, {float(hi) * scale:.3g}{label[-1]}"


def _feed_label(label: str) -> str:
    return _scaled(label, 60.0) + " m/min"


def _heading(factor: str) -> str:
    a = TABLE.get(factor)
    return a.heading if a is not None else factor


def _false_alarms(a: dict) -> str:
    """One rate, or one per detector setting of the level (never their mean)."""
    pairs = a["false_alarms_by_setting"]
    if not pairs:
        return "-"
    if len(pairs) == 1:
        return f"{pairs[0][1]:.3g}"
    return "; ".join(f"{v:.3g} ({', '.join(f'{k}={_level_text(k, s[k])}' for k in s)})" for s, v in pairs)


#: What each output of a sensitivity table is, in its heading.
OUTPUT_TEXT = {"detected": "detected", "latency": "latency", "false_alarms_per_hour": "predicted false alarms (log10)",
               "false_alarm": "alarm before contact"}


def _markdown(rows, ok, factors, record, out, figures) -> Path:
    """Aggregated tables only: per varied axis, the sensitivity of the outputs, the trade-off."""
    from .analysis import aggregate, first_order_sensitivity, tradeoff

    mode = (record or {}).get("mode") or ("saltelli" if ok and str(ok[0].get("design_block", "")) in ("A", "B")
                                          or any(str(r.get("design_block", "")).startswith("AB:") for r in ok[:50])
                                          else "grid")
    name = (record or {}).get("name")
    lines = [f"# Study report{f': {name}' if name else ''} ({mode} design): {len(rows)} points, "
             f"{len(rows) - len(ok)} failed", ""]
    shown = [f for f in factors if f != "seed"]
    lines += ["Axes varied: " + (", ".join(f"`{f}`" for f in factors) or "none") + ".", ""]
    for f in shown:
        lines += [f"## {_heading(f)}", "", "| level | runs | detected (Wilson 95 %) | latency median [q1, q3] [ms] | "
                  "undetected | alarm before contact (Wilson 95 %) | predicted false alarms per hour (per detector "
                  "setting) |", "|---|---|---|---|---|---|---|"]
        for a in aggregate(ok, f):
            rate = ("-" if not a["collision_runs"] else
                    f"{a['detected']}/{a['collision_runs']} = {a['rate'] * 100:.0f} % "
                    f"[{a['rate_low'] * 100:.0f}, {a['rate_high'] * 100:.0f}]")
            lat = ("-" if math.isnan(a["latency_median"]) else
                   f"{a['latency_median'] * 1e3:.2f} [{a['latency_q1'] * 1e3:.2f}, {a['latency_q3'] * 1e3:.2f}]")
            alarms = ("-" if not a["alarm_runs"] else
                      f"{a['alarms']}/{a['alarm_runs']} [{a['alarms_low'] * 100:.0f}, {a['alarms_high'] * 100:.0f} %]")
            level = _scaled(a["level"], TABLE[f].report_scale if f in TABLE else 1.0)
            lines.append(f"| {level} | {a['runs']} | {rate} | {lat} | {a['undetected']} | {alarms} | "
                         f"{_false_alarms(a)} |")
        lines.append("")
    settings = [a for a in SETTING_AXES if a in factors]
    if len(settings) > 1 and ok and {"detected", "latency", "false_alarm"} <= set(ok[0]):
        lines += _settings_table(ok, settings)
    outputs = [o for o in ("detected", "latency", "false_alarms_per_hour") if ok and o in ok[0]]
    drift = {"drift_damping", "drift_coulomb", "drift_mass", "drift_noise", "damping_rate", "adapt"}
    if ok and "false_alarm" in ok[0] and (drift & set(factors) or _varies(ok, "false_alarm")):
        outputs.append("false_alarm")  # alarms raised before the contact: what a changed machine raises
    # The false-alarm rate spans decades: its sensitivity is of log10 of it (a variance of the
    # raw rate would be the few largest values').
    ranked = [{**r, "false_alarms_per_hour": math.log10(max(float(r["false_alarms_per_hour"]), 1e-300))}
              if "false_alarms_per_hour" in r else r for r in ok]
    if mode == "saltelli" and outputs:
        lines += _sobol_section(ranked, outputs, factors)
    elif mode == "morris" and outputs:
        lines += _morris_section(ranked, outputs, record)
    elif factors and outputs:
        sens = {o: first_order_sensitivity(ranked, [f for f in factors if f != "seed"] + (["seed"] if "seed" in
                                                                                          factors else []), o)
                for o in outputs}
        lines += ["## Sensitivity (first-order: share of the variance explained by the factor alone; false alarms "
                  "as log10)", "",
                  "| factor | " + " | ".join(OUTPUT_TEXT[o] for o in outputs) + " |", "|---|" + "---|" * len(outputs)]
        order = sorted(sens[outputs[0]], key=lambda f: -np.nan_to_num(sens[outputs[0]][f]))
        for f in order:
            lines.append(f"| {f} | " + " | ".join("constant" if math.isnan(sens[o][f]) else f"{sens[o][f]:.2f}"
                                                  for o in outputs) + " |")
        lines.append("")
    front = tradeoff(ok) if ok and {"detected", "false_alarms_per_hour"} <= set(ok[0]) else []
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


def _settings_table(ok, settings) -> list[str]:
    """Per combination of the detector settings the study varies: runs, detected, latency, alarms before
    contact, the predicted false alarms (the other factors marginalized)."""
    from .analysis import wilson_interval

    groups: dict[tuple, list[dict]] = {}
    for r in ok:
        groups.setdefault(tuple(r[a] for a in settings), []).append(r)
    lines = ["## The detector settings side by side (the other factors marginalized)", "",
             "| " + " | ".join(_heading(a) for a in settings) + " | runs | detected (Wilson 95 %) | latency median "
             "[q1, q3] [ms] | alarm before contact | predicted false alarms per hour |",
             "|" + "---|" * (len(settings) + 5)]
    for key in sorted(groups, key=lambda k: [str(v) for v in k]):
        rs = groups[key]
        det = [r["detected"] for r in rs if not math.isnan(float(r["detected"]))]
        k, n = int(sum(det)), len(det)
        lo, hi = wilson_interval(k, n)
        lat = np.array([r["latency"] for r in rs if r.get("detected") == 1.0]) * 1e3
        lat_text = (f"{np.median(lat):.2f} [{np.quantile(lat, 0.25):.2f}, {np.quantile(lat, 0.75):.2f}]"
                    if lat.size else "-")
        alarms = sum(bool(r["false_alarm"]) for r in rs if not math.isnan(float(r["false_alarm"])))
        fa = [float(r["false_alarms_per_hour"]) for r in rs if "false_alarms_per_hour" in r]
        lo_fa, hi_fa = (f"{min(fa):.3g}", f"{max(fa):.3g}") if fa else ("-", "-")
        fa_text = lo_fa if lo_fa == hi_fa else f"{lo_fa} to {hi_fa}"
        rate = f"{k}/{n} [{lo * 100:.0f}, {hi * 100:.0f} %]" if n else "-"
        lines.append("| " + " | ".join(_level_text(a, v) for a, v in zip(settings, key)) +
                     f" | {len(rs)} | {rate} | {lat_text} | {alarms}/{len(rs)} | {fa_text} |")
    return lines + [""]


def _index_lines(heading: str, res: dict, outputs, factors, rank_by: str, cell, used: str, kind: str,
                 more: str) -> list[str]:
    """A sensitivity table: a row per factor (ranked by ``rank_by`` of the first output that varies), a
    column per output (``cell(result, factor)``, or ``constant``), how many rows each used, and the
    design's too-small note (:func:`dobguard.studies.analysis.too_small`)."""
    from .analysis import too_small

    lines = [heading, "", "| factor | " + " | ".join(OUTPUT_TEXT[o] for o in outputs) + " |",
             "|---|" + "---|" * len(outputs)]
    key = next((o for o in outputs if not res[o]["constant"]), outputs[0])
    for f in sorted(factors, key=lambda f: -np.nan_to_num(res[key].get(f, {}).get(rank_by, math.nan))):
        cells = ["constant" if res[o]["constant"] else cell(res[o].get(f, {})) for o in outputs]
        lines.append(f"| {f} | " + " | ".join(cells) + " |")
    lines += ["", used, ""]
    notes = [f"{OUTPUT_TEXT[o]}: {n}" for o in outputs if not res[o]["constant"] for n in too_small(res[o], kind)]
    if notes:
        lines += [f"**The design is too small for these intervals** ({more}):", ""] + [f"- {n}" for n in notes] + [""]
    return lines


def _sobol_section(ranked, outputs, factors) -> list[str]:
    """Sobol' indices (SALib) of every output; a note where the design is too small for its intervals."""
    from .analysis import CONFIDENCE, sobol_analysis

    res = {o: sobol_analysis(ranked, o, factors) for o in outputs}
    design = next((r["factors"] for r in res.values() if r["factors"]), list(factors))

    def cell(s):
        if math.isnan(s.get("first", math.nan)):
            return "-"
        return (f"{s['first']:.2f} [{s['first'] - s['first_conf']:.2f}, {s['first'] + s['first_conf']:.2f}] / "
                f"{s['total']:.2f} [{s['total'] - s['total_conf']:.2f}, {s['total'] + s['total_conf']:.2f}]")

    used = ("Base rows used per output: " + ", ".join(f"{OUTPUT_TEXT[o]} {res[o]['base_rows']}" for o in outputs)
            + " (latency over the detected runs only: a base row with an undetected run is left out; "
            "constant: the output takes one value, so no factor moves it).")
    return _index_lines(f"## Sensitivity: Sobol' indices (Saltelli design, SALib; first order / total, "
                        f"{CONFIDENCE * 100:.0f} % bootstrap interval; predicted false alarms as log10)",
                        res, outputs, design, "total", cell, used, "sobol", "more base rows, `samples`, narrow them")


def _morris_section(ranked, outputs, record) -> list[str]:
    """Morris' mu* and sigma (SALib) of every output."""
    from .analysis import CONFIDENCE, morris_analysis

    if record is None:
        return ["## Sensitivity: Morris screening", "", "The study's record (NAME.study.json beside the results) is "
                "missing: the elementary effects need the design's ranges.", ""]
    axes = dict((n, v) for n, v in record["axes"])
    res = {o: morris_analysis(ranked, o, axes, TABLE) for o in outputs}

    def cell(s):
        if math.isnan(s.get("mu_star", math.nan)):
            return "-"
        return (f"{s['mu_star']:.3g} [{s['mu_star'] - s['mu_star_conf']:.3g}, {s['mu_star'] + s['mu_star_conf']:.3g}]"
                f", sigma {s['sigma']:.3g}")

    used = "Trajectories used per output: " + ", ".join(f"{OUTPUT_TEXT[o]} {res[o]['trajectories']}" for o in outputs)
    return _index_lines(f"## Sensitivity: Morris screening (SALib; mu* [{CONFIDENCE * 100:.0f} % bootstrap interval], "
                        "sigma; per unit of each factor's range; predicted false alarms as log10)", res, outputs,
                        next(iter(res.values()))["factors"], "mu_star", cell, used, "morris",
                        "more trajectories, `samples`")
