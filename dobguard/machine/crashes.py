"""The machine's crash scenarios and the tool-offset sweep: what the monitor sees, with and without the stop.

``crash_table`` runs every shipped crash scenario (``dobguard/data/machine/crash_*.nc``: a rapid into
the workpiece in +x, +y, -y, a diagonal and -z, and into the fixture's clamp in -x) over seeds, with
the stop and without; ``offset_sweep`` runs the shipped part program with its tool length offset
entered short by each error.  Both return plain rows (one per run); :func:`figure` plots the sweep.
"""

from __future__ import annotations

import json
import math
import tempfile
from pathlib import Path
from typing import Iterable, Mapping, Sequence

from .bench import MachineBench
from .programs import EXAMPLES_DIR, Setup, crash_line, crash_scenarios, plan_program

#: Each crash scenario runs this long after its program's end [s] (the stop's braking, the aftermath)
AFTER = 0.3


def _rows_of(bench: MachineBench, name: str, table_path: Path, duration: float, seeds, stops, extra: dict,
             line: int | None, estimators: Mapping[str, Mapping] | None) -> list[dict]:
    rows = []
    for stop in stops:
        for seed in seeds:
            run = bench.run(table_path, duration, seed=seed, stop=stop, crash_line=line, estimators=estimators)
            rows.append({"scenario": name, **extra, "seed": seed, "stop": stop, **run.summary()})
    return rows


def crash_table(seeds: Iterable[int] = range(1, 11), stops: Sequence[bool] = (False, True),
                build: str | None = None, names: Sequence[str] | None = None,
                estimators: Mapping[str, Mapping] | None = None) -> list[dict]:
    """Every crash scenario (or ``names``) for each seed, without and with the stop: one row a run
    (:meth:`dobguard.machine.bench.MachineRun.summary` plus scenario, seed, stop); ``estimators`` each
    axis's estimator start values (:meth:`MachineBench.run`'s; the commands give the monitor's)."""
    seeds = list(seeds)
    scenarios = crash_scenarios()
    rows: list[dict] = []
    with MachineBench(build=build) as bench, tempfile.TemporaryDirectory(prefix="dobguard_crash_") as tmp:
        for name in names or list(scenarios):
            program = scenarios[name]
            table = plan_program(program)
            path = Path(tmp) / f"{name}.path"
            table.write(path)
            duration = round((table.end_time + AFTER) / 0.000125) * 0.000125
            rows += _rows_of(bench, name, path, duration, seeds, stops, {}, crash_line(program), estimators)
    return rows


#: The sweep's offset errors [m]: 0 to 39 mm short by 3 mm (a 3 mm grid misses the 20 mm where the
#: tip would run along the workpiece's top exactly)
OFFSET_ERRORS = tuple(round(-0.003 * k, 6) for k in range(0, 14))


def offset_sweep(errors: Iterable[float] = OFFSET_ERRORS, seeds: Iterable[int] = (1,),
                 stops: Sequence[bool] = (False, True), duration: float = 4.0, build: str | None = None,
                 program: str | Path | None = None, estimators: Mapping[str, Mapping] | None = None) -> list[dict]:
    """The part program (default: the shipped pocket and drilling program) with tool offset 1 entered
    ``error`` off [m] (negative: too short, so the tool goes that much deeper), its first ``duration``
    seconds (the approach, the plunge and the first cuts)."""
    program = Path(program) if program is not None else EXAMPLES_DIR / "pocket_drill.nc"
    seeds = list(seeds)
    rows: list[dict] = []
    with MachineBench(build=build) as bench, tempfile.TemporaryDirectory(prefix="dobguard_offset_") as tmp:
        for error in errors:
            table = plan_program(program, Setup().with_offset_error(error) if error else Setup())
            path = Path(tmp) / "program.path"
            table.write(path)
            rows += _rows_of(bench, program.stem, path, duration, seeds, stops,
                             {"offset_error": float(error)}, None, estimators)
    return rows


def summarize(rows: list[dict]) -> list[dict]:
    """Per scenario (and offset error) and stop: runs, detections by the first detector, latency range,
    peak force range, tool broken, travel after the crash (medians and ranges over the seeds)."""
    import numpy as np

    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault((r["scenario"], r.get("offset_error"), r["stop"]), []).append(r)
    out = []
    for (name, error, stop), rs in groups.items():
        lat = [r["latency"] for r in rs if r["latency"] is not None]
        firsts = {}
        for r in rs:
            firsts[r["first_detector"] or "none"] = firsts.get(r["first_detector"] or "none", 0) + 1
        stat = lambda xs: (float(np.median(xs)), float(min(xs)), float(max(xs))) if xs else None  # noqa: E731
        out.append({"scenario": name, "offset_error": error, "stop": stop, "runs": len(rs), "first_detector": firsts,
                    "false_alarms": sum(r["false_alarm"] for r in rs), "latency": stat(lat),
                    "peak_force": stat([r["peak_force"] for r in rs]),
                    "tool_broken": sum(r["tool_broken"] for r in rs),
                    "holder_contact": sum(r["holder_contact"] for r in rs),
                    "travel_after_crash": stat([r["travel_after_crash"] for r in rs if r["crash"] is not None])})
    return out


def markdown(summary: list[dict]) -> str:
    """The summary as a Markdown table."""
    def rng(x, scale=1.0, fmt="{:.3g}"):
        if x is None:
            return "-"
        med, lo, hi = (v * scale for v in x)
        return f"{fmt.format(med)} [{fmt.format(lo)}, {fmt.format(hi)}]"

    lines = ["| scenario | stop | first detector (runs) | latency ms | peak force N | tool broken | travel after crash mm |",
             "|---|---|---|---|---|---|---|"]
    for s in summary:
        name = s["scenario"] + ("" if s["offset_error"] is None else f", offset {s['offset_error'] * 1000:+.0f} mm")
        first = ", ".join(f"{k} {v}" for k, v in sorted(s["first_detector"].items()))
        lines.append(f"| {name} | {'on' if s['stop'] else 'off'} | {first} | {rng(s['latency'], 1000)} | "
                     f"{rng(s['peak_force'], 1.0, '{:.0f}')} | {s['tool_broken']}/{s['runs']} | "
                     f"{rng(s['travel_after_crash'], 1000)} |")
    return "\n".join(lines)


def figure(sweep: list[dict], path: str | Path) -> Path:
    """Peak contact force against the offset error, with and without the stop (a PNG)."""
    from ..plotting import pyplot

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    for stop, style in ((False, "o-"), (True, "s--")):
        pts = sorted((r["offset_error"] * 1000, r["peak_force"] / 1000, r["tool_broken"]) for r in sweep
                     if r["stop"] == stop)
        ax.plot([p[0] for p in pts], [p[1] for p in pts], style, label=f"stop {'on' if stop else 'off'}")
        broken = [p for p in pts if p[2]]
        ax.plot([p[0] for p in broken], [p[1] for p in broken], "x", color="k", ms=9,
                label="tool broken" if not stop else None)
    ax.set_xlabel("tool length offset error [mm] (negative: entered too short)")
    ax.set_ylabel("peak contact force [kN]")
    ax.set_title("pocket_drill.nc: peak contact force vs offset error")
    ax.grid(True, alpha=0.3)
    ax.legend()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def write(rows: list[dict], sweep: list[dict], folder: str | Path) -> dict[str, Path]:
    """The runs (``crashes.json``), the summary (``crashes.md``) and the sweep's figure into ``folder``."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    clean = lambda x: None if isinstance(x, float) and not math.isfinite(x) else x  # noqa: E731
    (folder / "crashes.json").write_text(json.dumps({"crashes": rows, "offset_sweep": sweep}, indent=1,
                                                    default=clean))
    md = markdown(summarize(rows)) + "\n\n" + markdown(summarize(sweep)) + "\n"
    (folder / "crashes.md").write_text(md)
    return {"runs": folder / "crashes.json", "summary": folder / "crashes.md",
            "figure": figure(sweep, folder / "offset_sweep.png")}
