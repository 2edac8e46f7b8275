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

from .studies import read_results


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
    from .report import _plt

    plt = _plt()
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

    def save(fig, name):
        fig.tight_layout()
        path = out / f"{name}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)

    if size:
        feeds = sorted({r["feed_rate"] for r in ok})
        ks = sorted({r["k"] for r in ok})
        fig, ax = plt.subplots(figsize=(7, 4))
        for k in ks:
            for f in feeds:
                sub = [r for r in ok if r["feed_rate"] == f and r["k"] == k]
                p = _group(sub, [size], "detected")
                xs = sorted(p)
                ax.plot([x[0] * scale for x in xs], [p[x] for x in xs], "o-",
                        label=f"{f * 60:.0f} m/min, k = {k:g}")
        ax.set_xlabel(size_label)
        ax.set_ylabel("detection probability over seeds")
        ax.set_ylim(-0.05, 1.05)
        ax.legend(fontsize=7)
        ax.set_title("detection probability versus collision size", fontsize=9)
        save(fig, "detection_probability")
        if len(feeds) > 1:
            sizes = sorted({r[size] for r in ok})
            lat = _group([r for r in ok if r["detected"] == 1.0], ["feed_rate", size], "latency")
            grid = np.array([[lat.get((f, s), math.nan) * 1e3 for s in sizes] for f in feeds])
            fig, ax = plt.subplots(figsize=(7, 4))
            im = ax.imshow(grid, origin="lower", aspect="auto", cmap="viridis")
            ax.set_xticks(range(len(sizes)), [f"{s * scale:g}" for s in sizes])
            ax.set_yticks(range(len(feeds)), [f"{f * 60:.0f}" for f in feeds])
            for i in range(len(feeds)):
                for j in range(len(sizes)):
                    if not math.isnan(grid[i, j]):
                        ax.text(j, i, f"{grid[i, j]:.1f}", ha="center", va="center", color="w", fontsize=8)
            ax.set_xlabel(size_label)
            ax.set_ylabel("feed rate [m/min]")
            fig.colorbar(im, label="mean detection latency [ms] (detected runs)")
            ax.set_title("detection latency map", fontsize=9)
            save(fig, "latency_map")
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
        fig, axes = plt.subplots(1, 2, figsize=(9, 3.6))
        for m in mism:
            mean = _group(ok, [m], "idle_mean")
            thr = _group(ok, [m], "threshold")
            xs = sorted(mean)
            axes[0].plot([x[0] * 100 for x in xs], [mean[x] for x in xs], "o-", label=m)
            axes[1].plot([x[0] * 100 for x in xs], [thr[x] for x in xs], "o-", label=m)
        axes[0].set_ylabel("idle mean of F_col^ [N]")
        axes[1].set_ylabel("threshold mu + k sigma [N]")
        for ax in axes:
            ax.set_xlabel("nominal parameter error [%]")
            ax.legend(fontsize=7)
        save(fig, "mismatch")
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


def _markdown(rows, ok, size, scale, out, figures) -> Path:
    lines = [f"# Study report: {len(rows)} points, {len(rows) - len(ok)} failed", ""]
    if size:
        keys = [k for k in ("feed_rate", size, "k", "consecutive") if k == size or _varies(rows, k)]
        det = _group(ok, keys, "detected")
        lat = _group([r for r in ok if r["detected"] == 1.0], keys, "latency")
        n = _group(ok, keys, "detected", agg=len)
        lines += ["| " + " | ".join(keys) + " | runs | detected | mean latency [ms] |",
                  "|" + "---|" * (len(keys) + 3)]
        for key in sorted(det):
            cells = [f"{v * 60:.0f} m/min" if k == "feed_rate" else f"{v * scale:g}" if k == size else f"{v:g}"
                     for k, v in zip(keys, key)]
            la = lat.get(key, math.nan)
            lines.append("| " + " | ".join(cells) + f" | {n[key]:.0f} | {det[key] * 100:.0f} % | "
                         + ("-" if math.isnan(la) else f"{la * 1e3:.2f}") + " |")
    failed = [r for r in rows if r.get("error")]
    if failed:
        lines += ["", "Failed points:", ""] + [f"- `{r['id']}`: {r['error']}" for r in failed[:20]]
    lines += [""] + [f"![{p.stem}]({p.name})" for p in figures]
    path = out / "report.md"
    path.write_text("\n".join(lines) + "\n")
    return path
