"""What-if studies of the three-axis machine: sweeps of a part program's crash on the machine bench.

A machine study is a TOML file whose ``[study]`` has ``kind = "machine"``; each point is one run of
:class:`dobguard.machine.bench.MachineBench` (the NC, three drives with an estimator each, the
workspace, the stop), on Dask worker processes (each loading the eight FMUs once) or serially.  Rows are
appended to a tidy CSV as points finish; a rerun skips the points already there; a point that raises is
recorded with its error.

Axes (``[axes]``; a list of values, or ``{start, stop, num}`` for a linear range):

======================  ===================================================================
``program``             a shipped program (``dobguard/data/machine/NAME.nc``: ``pocket_drill``,
                        ``crash_x_plus``, ...) or a path to one
``offset_error``        [m] a tool length offset entered this far off (negative: too short)
``offset_tool``         the tool (``H`` number) whose offset is off; 0: the tool that cuts first
``feed_override``       factor on every programmed feed
``stop``                the estimators' alarm stops the machine (through the NC)
``stop_category``       the drives' stop: 1 torque off after braking, 2 hold position
``detector``            what watches each axis: ``glr`` detector 1 at the budget (default), ``paper``
                        the paper's rule at the budget, ``preset`` the paper's rule at 5 sigma
``budget``              [1/h] false alarms per hour of idle feeding the calibration sets
``adapt``               the estimators adapt their nominal model
``threshold_factor``    factor on each estimator's thresholds (the detector's)
``consecutive``         successive samples beyond the paper rule's thresholds that declare a collision
``rapid_line``          the program line whose ``G1`` runs as a rapid ``G0`` (a wrong program line;
                        0: none); the crash is then scored from that line on
``seed``                noise seed of axis x (y, z: +1000, +2000)
======================  ===================================================================

Outputs: ``crash`` (time of the first contact the program does not mean, or of its marked crash
line's first contact), ``first_detector``, ``latency``, ``false_alarm``, ``peak_force``,
``tool_broken``, ``holder_contact``, ``travel_after_crash``, ``wall_time``.
"""

from __future__ import annotations

import csv
import itertools
import math
import time
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

from ..detection.monitor import DETECTORS, Monitor
from ..machine.setup import Setup
from .design import Axis, StudyError, above, axis_values, check_name, described, digest, point_id
from .runner import _cell, check_results_file, finished_ids, write_spec_record


def _program_check(name: str) -> str | None:
    try:
        program_path(name)
    except StudyError as exc:
        return str(exc).split(": ", 1)[-1]
    return None


#: Every axis a machine study may sweep (the docs' table is read off it).
#: The tools of the default set-up (an offset_tool names one of them)
_SETUP_TOOLS = tuple(sorted(Setup().tool_offsets))
AXIS_TABLE: tuple[Axis, ...] = (
    Axis("program", str, "pocket_drill", "", "a shipped program (`dobguard/data/machine/NAME.nc`: `pocket_drill`, "
         "`crash_x_plus`, ...) or a path to one", check=described(lambda v: _program_check(v), "(a shipped program's name, or a path)")),
    Axis("offset_error", float, 0.0, "m", "a tool length offset (`offset_tool`'s) entered this far off (negative: "
         "too short)",
         check=described(lambda v: None if -0.1 <= v <= 0.1 else "is not within +-0.1 m (the tools are 75-100 mm long)",
                         "-0.1 to 0.1"),
         report_unit="mm", report_scale=1e3, decimals=12),
    Axis("offset_tool", int, 0, "", "the tool (its `H` number) whose length offset is off; 0: the tool that cuts "
         "first in the program", check=described(lambda v: None if v == 0 or v in _SETUP_TOOLS else
                                                 f"is not 0 or a tool of the set-up ({', '.join(map(str, _SETUP_TOOLS))})",
                                                 "0, or a tool of the set-up")),
    Axis("feed_override", float, 1.0, "", "factor on every programmed feed", check=above(0.0)),
    Axis("stop", bool, False, "", "the estimators' alarm stops the machine (through the NC)", report_unit="0/1"),
    Axis("stop_category", int, 2, "", "the drives' stop: 1 torque off after braking, 2 hold position",
         check=described(lambda v: None if v in (1, 2) else "is not 1 or 2", "1 or 2")),
    Axis("detector", str, "glr", "", "what watches each axis: `glr` detector 1 at the budget, `paper` the paper's "
         "rule at the budget, `preset` the paper's rule at 5 sigma (each axis calibrated for itself, cached)",
         choices=DETECTORS),
    Axis("budget", float, 1e-3, "1/h", "false alarms per hour of idle feeding the calibration sets (`glr`, `paper`)",
         check=described(lambda v: None if 0.0 < v <= 1e3 else "is not in (0, 1000]", "(0, 1000]")),
    Axis("adapt", bool, False, "", "the estimators adapt their nominal model (`adapt = 1`)", report_unit="0/1"),
    Axis("threshold_factor", float, 1.0, "", "factor on each estimator's thresholds (the detector's: detector 1's "
         "and the paper rule's)", check=above(0.0)),
    Axis("consecutive", int, 3, "samples", "successive samples beyond the paper rule's thresholds that declare a "
         "collision (its budget's k was set for 3)", check=above(1, inclusive=True)),
    Axis("seed", int, 1, "", "noise seed of axis x (y, z: +1000, +2000)",
         check=described(lambda v: None if 0 <= v <= 2**31 - 2001 else "is not in [0, 2147481647]",
                         "0 to 2147481647")),
    Axis("rapid_line", int, 0, "", "the program line whose `G1` runs as a rapid `G0` (a wrong program line; 0: "
         "none); the crash is then scored from that line on", check=above(0, inclusive=True)),
)
TABLE: dict[str, Axis] = {a.name: a for a in AXIS_TABLE}
AXES: dict[str, type] = {a.name: a.type for a in AXIS_TABLE}
DEFAULTS: dict[str, Any] = {a.name: a.default for a in AXIS_TABLE}
OUTPUTS = ("crash", "first_detector", "latency", "false_alarm", "peak_force", "tool_broken", "holder_contact",
           "travel_after_crash", "wall_time")
#: Seconds of work per simulated second of a machine run (eight FMUs, the C loop; measured).
COST_PER_SECOND = 0.05


def is_machine_study(path: str | Path) -> bool:
    """The study file says ``kind = "machine"`` in its ``[study]``."""
    try:
        return tomllib.loads(Path(path).read_text()).get("study", {}).get("kind") == "machine"
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
        return False


@dataclass
class MachineStudy:
    """A grid over the machine's axes; ``duration`` [s] per run (0: each program's own end + 0.3 s)."""

    name: str
    axes: dict[str, list]
    duration: float = 0.0
    build: str | None = None
    source: str | None = None

    @classmethod
    def from_toml(cls, path: str | Path) -> "MachineStudy":
        """Read and check a machine study file; :class:`StudyError` names the file, the key or axis and the value."""
        path = Path(path)
        try:
            data = tomllib.loads(path.read_text())
        except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
            raise StudyError(f"{path}: {exc}") from None
        unknown = set(data) - {"study", "axes"}
        if unknown:
            raise StudyError(f"{path}: unknown section(s) {', '.join(sorted(unknown))}; expected [study] and [axes]")
        study = dict(data.get("study", {}))
        bad = set(study) - {"kind", "name", "duration", "build"}
        if bad:
            raise StudyError(f"{path}: unknown [study] key(s) {', '.join(sorted(bad))}; known: build, duration, kind, "
                             "name")
        duration = study.get("duration", 0.0)
        if isinstance(duration, bool) or not isinstance(duration, (int, float)) or not duration >= 0:
            raise StudyError(f"{path}: [study] duration must be a number >= 0, got {duration!r}")
        study_obj = cls(name=study.get("name", path.stem), axes=dict(data.get("axes", {})), duration=float(duration),
                        build=study.get("build"), source=str(path))
        study_obj.validate()
        study_obj.axes = study_obj._checked()  # each axis as its list of values
        return study_obj

    def validate(self) -> None:
        """Check the name, the duration and every axis value; :class:`StudyError` naming the file."""
        try:
            self._checked()
        except StudyError as exc:
            raise StudyError(f"{self.source}: {exc}" if self.source else str(exc)) from None

    def _checked(self) -> dict[str, list]:
        from ..bench.scenarios import ScenarioError, samples_per_step

        check_name(self.name)
        if self.duration:
            try:
                samples_per_step(self.duration, name="[study] duration")
            except ScenarioError as exc:
                raise StudyError(f"{exc}: a run is a whole number of samples") from None
        checked = {}
        for name, spec in self.axes.items():
            if name not in TABLE:
                raise StudyError(f"unknown axis '{name}'; known: {', '.join(TABLE)}")
            if isinstance(spec, dict) and set(spec) == {"min", "max"}:
                raise StudyError(f"axis '{name}': a machine study is a grid: give a list or {{start, stop, num}}")
            values = spec if isinstance(spec, (list, dict)) else [spec]
            checked[name] = axis_values(name, values, TABLE[name], "grid")
        return checked

    def data(self) -> dict[str, Any]:
        """What the study's results depend on (its digest's content)."""
        return {"kind": "machine", "name": self.name, "mode": "grid", "duration": float(self.duration),
                "axes": [[n, v] for n, v in self._checked().items()], "outputs": list(OUTPUTS)}

    @property
    def tag(self) -> str:
        """``NAME:DIGEST``, the ``study`` column of every row."""
        return f"{self.name}:{digest(self.data())}"

    def points(self) -> list[dict[str, Any]]:
        """The grid's points: every axis value (swept or default), with their ids."""
        checked = self._checked()
        names = list(checked)
        out = []
        for combo in itertools.product(*(checked[n] for n in names)):
            point = {**DEFAULTS, **dict(zip(names, combo))}
            point["id"] = point_id(point, self.duration)
            out.append(point)
        return out


def _columns() -> list[str]:
    return ["id", "study"] + list(DEFAULTS) + list(OUTPUTS) + ["error"]


def program_path(name: str) -> Path:
    """A program axis value: a shipped program's name, or a path to a ``.nc`` file."""
    from ..machine.programs import EXAMPLES_DIR

    shipped = EXAMPLES_DIR / f"{name}.nc"
    path = shipped if shipped.is_file() else Path(name)
    if not path.is_file():
        known = ", ".join(sorted(p.stem for p in EXAMPLES_DIR.glob("*.nc")))
        raise StudyError(f"program {name!r} is neither a shipped program ({known}) nor a file")
    return path


_WORKER: dict[str, Any] = {}


def _monitor(point: Mapping[str, Any]) -> Monitor:
    return Monitor(detector=point["detector"], budget=point["budget"], adapt=bool(point["adapt"]))


def evaluate_machine_point(point: Mapping[str, Any], duration: float, build: str | None = None) -> dict[str, Any]:
    """One machine run of a point (in a worker process: its bench loaded once); the row, or its error."""
    import tempfile

    from collision_estimator.variables import PRESETS

    from ..machine.bench import AXIS_PRESET, MachineBench
    from ..machine.planner import MachineLimits
    from ..machine.programs import crash_line, offset_setup, plan_program

    t0 = time.perf_counter()
    row: dict[str, Any] = dict(point)
    try:
        key = build or "default"
        if key not in _WORKER:
            _WORKER[key] = MachineBench(build=build)
        bench = _WORKER[key]
        program = program_path(point["program"])
        setup = offset_setup(program, point["offset_error"], point["offset_tool"])
        wrong = (point["rapid_line"],) if point["rapid_line"] else ()
        table = plan_program(program, setup, MachineLimits(feed_override=point["feed_override"]), rapid_lines=wrong)
        run_time = duration or round((table.end_time + 0.3) / 0.000125) * 0.000125
        monitor = _monitor(point)
        watch = monitor.estimators()
        factor = point["threshold_factor"]
        estimators = {}
        for a, preset in AXIS_PRESET.items():
            base = {**PRESETS[preset], **watch[a]}
            estimators[a] = {**watch[a], "threshold": base["threshold"] * factor,
                             "threshold_lower": base["threshold_lower"] * factor, "consecutive": point["consecutive"]}
            if monitor.detector == "glr":
                estimators[a]["glr_threshold"] = base["glr_threshold"] * factor
        with tempfile.TemporaryDirectory(prefix="dobguard_mstudy_") as tmp:
            path = Path(tmp) / "program.path"
            table.write(path)
            run = bench.run(path, run_time, seed=point["seed"], stop=point["stop"], estimators=estimators,
                            stop_category=point["stop_category"],
                            crash_line=point["rapid_line"] or crash_line(program))
        s = run.summary()
        row.update({k: s[k] for k in OUTPUTS if k in s})
        row["error"] = ""
    except Exception as exc:  # noqa: BLE001 - a failed point is a row with its error; the study goes on
        row.update({k: None for k in OUTPUTS})
        row["error"] = f"{type(exc).__name__}: {exc}"
    row["wall_time"] = time.perf_counter() - t0
    return row


def run_machine_study(study: MachineStudy, results: str | Path, scheduler: str | None = None,
                      workers: int | None = None, serial: bool | None = None, progress: bool = True) -> Path:
    """Run (or resume) a machine study; rows are appended to ``results`` as points finish.

    ``serial`` None (default): in this process where the runs' work is small (Dask's start would cost more
    than it saves), else on Dask; True / False: in this process / on Dask.  A results file of another study
    is refused (:func:`dobguard.studies.runner.check_results_file`); ``NAME.study.json`` beside it records
    the study.

    Raises
    ------
    StudyError
        A bad study, another study's results file.
    """
    from tqdm import tqdm

    from .execution import map_on_dask
    from .runner import DASK_ABOVE_SECONDS, _results_lock

    study.validate()
    results = Path(results)
    columns = _columns()
    tag = study.tag
    check_results_file(results, tag, columns)
    results.parent.mkdir(parents=True, exist_ok=True)
    with _results_lock(results):
        check_results_file(results, tag, columns)
        done = finished_ids(results)
        todo = [p for p in study.points() if p["id"] not in done]
        write_spec_record(results, study.data(), tag)
        for key in sorted({(p["detector"], p["budget"], p["adapt"]) for p in todo}):
            # each monitor's calibrations here, once, before any worker would race to write them
            Monitor(key[0], key[1], bool(key[2])).estimators(progress=progress)
        if serial is None:
            seconds = sum(COST_PER_SECOND * (study.duration or 12.0) for _ in todo)
            serial = scheduler is None and workers is None and seconds <= DASK_ABOVE_SECONDS
        new = not results.exists() or results.stat().st_size == 0
        bar = tqdm(total=len(todo), unit="point", disable=not progress, leave=False)
        with open(results, "w" if new else "a", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=columns, extrasaction="ignore")
            if new:
                writer.writeheader()

            def write(row):
                writer.writerow({k: _cell(tag if k == "study" else row.get(k)) for k in columns})
                fh.flush()
                bar.update(1)

            try:
                if serial or len(todo) <= 1:
                    for p in todo:
                        write(evaluate_machine_point(p, study.duration, study.build))
                else:
                    map_on_dask(evaluate_machine_point, [(p, study.duration, study.build) for p in todo], write,
                                scheduler, workers)
            finally:
                bar.close()
    return results


def read_machine_results(path: str | Path) -> list[dict[str, Any]]:
    """A machine study's rows, numbers parsed."""
    rows = []
    with open(path, newline="") as fh:
        for row in csv.DictReader(fh):
            parsed = {}
            for k, v in row.items():
                if k in ("id", "error", "first_detector", "study") or (k in TABLE and TABLE[k].type is str):
                    parsed[k] = v
                elif v == "":
                    parsed[k] = None
                else:
                    parsed[k] = float(v)
            rows.append(parsed)
    return rows


def machine_factors(rows: list[dict], record: Mapping[str, Any] | None) -> list[str]:
    """The machine axes a study varies (from its record, else its rows), in the table's order."""
    from .design import is_factor

    if record is not None:
        named = {n for n, v in record.get("axes", []) if is_factor(v)}
    else:
        named = {a.name for a in AXIS_TABLE if rows and a.name in rows[0] and len({str(r[a.name]) for r in rows}) > 1}
    return [a.name for a in AXIS_TABLE if a.name in named]


def summary_table(ok: list[dict], factors: list[str]) -> str:
    """Per combination of the varied axes but the seed (and the program, always): runs, the first detector,
    latency, peak force, tool broken, holder contact and travel after the crash (medians [min, max] over
    the seeds), the false alarms."""
    import numpy as np

    keys = ["program"] + [f for f in factors if f not in ("program", "seed")]
    groups: dict[tuple, list[dict]] = {}
    for r in ok:
        groups.setdefault(tuple(r[k] for k in keys), []).append(r)

    def stat(xs, scale=1.0, fmt="{:.3g}"):
        xs = [x * scale for x in xs if x is not None and not (isinstance(x, float) and math.isnan(x))]
        if not xs:
            return "-"
        return f"{fmt.format(float(np.median(xs)))} [{fmt.format(min(xs))}, {fmt.format(max(xs))}]"

    def level(k, v):
        a = TABLE[k]
        if a.type is bool:
            return "on" if v else "off"
        if a.type is str:
            return str(v)
        return f"{float(v) * a.report_scale:g}"

    head = [TABLE[k].heading if k != "program" else "program" for k in keys]
    lines = ["| " + " | ".join(head) + " | runs | first detector (runs) | latency ms | peak force N | tool broken | "
             "holder contact | alarm before the crash | travel after crash mm |",
             "|" + "---|" * (len(keys) + 8)]
    for key in sorted(groups, key=lambda k: [str(v) if isinstance(v, str) else float(v) for v in k]):
        rs = groups[key]
        firsts: dict[str, int] = {}
        for r in rs:
            firsts[r["first_detector"] or "none"] = firsts.get(r["first_detector"] or "none", 0) + 1
        first = ", ".join(f"{k} {v}" for k, v in sorted(firsts.items()))
        lines.append("| " + " | ".join(level(k, v) for k, v in zip(keys, key)) + f" | {len(rs)} | {first} | "
                     f"{stat([r['latency'] for r in rs], 1e3)} | {stat([r['peak_force'] for r in rs], 1.0, '{:.0f}')} | "
                     f"{sum(bool(r['tool_broken']) for r in rs)}/{len(rs)} | "
                     f"{sum(bool(r['holder_contact']) for r in rs)}/{len(rs)} | "
                     f"{sum(bool(r['false_alarm']) for r in rs)}/{len(rs)} | "
                     f"{stat([r['travel_after_crash'] for r in rs if r['crash'] is not None], 1e3)} |")
    return "\n".join(lines)


def offset_figure(ok: list[dict], path: Path) -> Path:
    """Peak contact force against the offset error, with and without the stop: the median over the seeds
    joined in the offset's order, the range of the seeds as a band, every run a dot, a broken tool marked."""
    import numpy as np

    from ..plotting import pyplot

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7.0, 4.2))
    programs = sorted({r["program"] for r in ok})
    for stop, color, marker in ((False, "tab:blue", "o"), (True, "tab:orange", "s")):
        sub = [r for r in ok if bool(r["stop"]) == stop]
        if not sub:
            continue
        xs = sorted({r["offset_error"] for r in sub})
        forces = [[r["peak_force"] / 1000 for r in sub if r["offset_error"] == x] for x in xs]
        med = [float(np.median(f)) for f in forces]
        x_mm = [x * 1000 for x in xs]
        ax.fill_between(x_mm, [min(f) for f in forces], [max(f) for f in forces], color=color, alpha=0.15, lw=0)
        ax.plot(x_mm, med, "-", color=color, lw=1.5, label=f"stop {'on' if stop else 'off'}: median over the seeds")
        ax.plot([r["offset_error"] * 1000 for r in sub], [r["peak_force"] / 1000 for r in sub], marker, color=color,
                ms=4, alpha=0.7, mfc="none")
        broken = [r for r in sub if r["tool_broken"]]
        if broken:
            labelled = any(line.get_label() == "tool broken" for line in ax.get_lines())
            ax.plot([r["offset_error"] * 1000 for r in broken], [r["peak_force"] / 1000 for r in broken], "x",
                    color="k", ms=6, mew=1.0, zorder=5, label=None if labelled else "tool broken")
    ax.set_xlabel("tool length offset error [mm] (negative: entered too short)")
    ax.set_ylabel("peak contact force [kN]")
    ax.set_title(f"{', '.join(programs)}: peak contact force versus the offset error (band: the seeds' range)",
                 fontsize=9)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def machine_report(results: str | Path, out_dir: str | Path | None = None) -> dict[str, Path]:
    """The study's summary (``summary.md``: a row per combination of the varied axes but the seed, every
    varied axis named) and, where the offset error varies, the figure of peak contact force against it
    with and without the stop."""
    from .runner import read_spec_record

    rows = read_machine_results(results)
    if not rows:
        raise StudyError(f"{results}: no rows (the study wrote no point yet)")
    record = read_spec_record(results)
    out = Path(out_dir) if out_dir is not None else Path(results).with_suffix("")
    out.mkdir(parents=True, exist_ok=True)
    ok = [r for r in rows if not r["error"]]
    factors = machine_factors(ok or rows, record)
    name = (record or {}).get("name")
    text = [f"# Machine study report{f': {name}' if name else ''}: {len(rows)} points, {len(rows) - len(ok)} failed",
            "", "Axes varied: " + (", ".join(f"`{f}`" for f in factors) or "none") + " (the seeds' medians [min, "
            "max] per row).", "", summary_table(ok, factors), ""]
    if len(ok) < len(rows):
        text.append(f"{len(rows) - len(ok)} point(s) failed: see the error column")
    summary = out / "summary.md"
    files = {"summary": summary}
    if len({r["offset_error"] for r in ok}) > 1:
        files["figure"] = offset_figure(ok, out / "peak_force_vs_offset_error.png")
        text.append(f"![peak force versus offset error]({files['figure'].name})")
    summary.write_text("\n".join(text) + "\n")
    return files
