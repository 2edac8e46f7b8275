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
``offset_error``        [m] tool length offset 1 entered this far off (negative: too short)
``feed_override``       factor on every programmed feed
``stop``                the estimators' alarm stops the machine (through the NC)
``stop_category``       the drives' stop: 1 torque off after braking, 2 hold position
``threshold_factor``    factor on each estimator's thresholds (the paper rule's, per axis preset)
``consecutive``         successive samples beyond a threshold that declare a collision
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

from .runner import StudyError, _cell, finished_ids, map_on_dask, point_id

AXES: dict[str, type] = {"program": str, "offset_error": float, "feed_override": float, "stop": bool,
                         "stop_category": int, "threshold_factor": float, "consecutive": int, "seed": int,
                         "rapid_line": int}
DEFAULTS: dict[str, Any] = {"program": "pocket_drill", "offset_error": 0.0, "feed_override": 1.0, "stop": False,
                            "stop_category": 2, "threshold_factor": 1.0, "consecutive": 3, "seed": 1, "rapid_line": 0}
OUTPUTS = ("crash", "first_detector", "latency", "false_alarm", "peak_force", "tool_broken", "holder_contact",
           "travel_after_crash", "wall_time")


def is_machine_study(path: str | Path) -> bool:
    """The study file says ``kind = "machine"`` in its ``[study]``."""
    try:
        return tomllib.loads(Path(path).read_text()).get("study", {}).get("kind") == "machine"
    except (OSError, tomllib.TOMLDecodeError):
        return False


@dataclass
class MachineStudy:
    """A grid over the machine's axes; ``duration`` [s] per run (0: each program's own end + 0.3 s)."""

    name: str
    axes: dict[str, list]
    duration: float = 0.0
    build: str | None = None

    @classmethod
    def from_toml(cls, path: str | Path) -> "MachineStudy":
        """Read and check a machine study file; :class:`StudyError` names the file and the key."""
        path = Path(path)
        try:
            data = tomllib.loads(path.read_text())
        except (OSError, tomllib.TOMLDecodeError) as exc:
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
        axes = {}
        for name, spec in dict(data.get("axes", {})).items():
            if name not in AXES:
                raise StudyError(f"{path}: unknown axis '{name}'; known: {', '.join(AXES)}")
            values = spec if isinstance(spec, list) else [spec]
            if isinstance(spec, dict):
                if set(spec) != {"start", "stop", "num"}:
                    raise StudyError(f"{path}: axis '{name}': a range is {{start, stop, num}}, got {sorted(spec)}")
                num = int(spec["num"])
                values = [spec["start"] + (spec["stop"] - spec["start"]) * i / (num - 1) if num > 1 else spec["start"]
                          for i in range(num)]
            axes[name] = [_coerce(path, name, v) for v in values]
        return cls(name=str(study.get("name", path.stem)), axes=axes, duration=float(duration), build=study.get("build"))

    def points(self) -> list[dict[str, Any]]:
        """The grid's points: every axis value (swept or default), with their ids."""
        names = list(self.axes)
        out = []
        for combo in itertools.product(*(self.axes[n] for n in names)):
            point = {**DEFAULTS, **dict(zip(names, combo))}
            point["id"] = point_id(point, self.duration)
            out.append(point)
        return out


def _coerce(path, name: str, value: Any) -> Any:
    typ = AXES[name]
    if typ is bool:
        if not isinstance(value, bool):
            raise StudyError(f"{path}: axis '{name}': {value!r} is not true/false")
        return value
    if typ is str:
        if not isinstance(value, str):
            raise StudyError(f"{path}: axis '{name}': {value!r} is not a string")
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(float(value)):
        raise StudyError(f"{path}: axis '{name}': {value!r} is not a finite number")
    if typ is int:
        if float(value) != int(value):
            raise StudyError(f"{path}: axis '{name}': {value!r} is not an integer")
        return int(value)
    return round(float(value), 12)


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


def evaluate_machine_point(point: Mapping[str, Any], duration: float, build: str | None = None) -> dict[str, Any]:
    """One machine run of a point (in a worker process: its bench loaded once); the row, or its error."""
    import tempfile

    from collision_estimator.variables import PRESETS

    from ..machine.bench import AXIS_PRESET, MachineBench
    from ..machine.planner import MachineLimits
    from ..machine.programs import Setup, crash_line, plan_program

    t0 = time.perf_counter()
    row: dict[str, Any] = dict(point)
    try:
        key = build or "default"
        if key not in _WORKER:
            _WORKER[key] = MachineBench(build=build)
        bench = _WORKER[key]
        program = program_path(point["program"])
        setup = Setup().with_offset_error(point["offset_error"]) if point["offset_error"] else Setup()
        wrong = (point["rapid_line"],) if point["rapid_line"] else ()
        table = plan_program(program, setup, MachineLimits(feed_override=point["feed_override"]), rapid_lines=wrong)
        run_time = duration or round((table.end_time + 0.3) / 0.000125) * 0.000125
        estimators = {}
        for a, preset in AXIS_PRESET.items():
            base = PRESETS[preset]
            estimators[a] = {"threshold": base["threshold"] * point["threshold_factor"],
                             "threshold_lower": base["threshold_lower"] * point["threshold_factor"],
                             "consecutive": point["consecutive"]}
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
                      workers: int | None = None, serial: bool = False, progress: bool = True) -> Path:
    """Run (or resume) a machine study; rows are appended to ``results`` as points finish."""
    from tqdm import tqdm

    for name in study.axes.get("program", [DEFAULTS["program"]]):
        program_path(name)  # a missing program is the study's error, before any run
    results = Path(results)
    results.parent.mkdir(parents=True, exist_ok=True)
    done = finished_ids(results)
    todo = [p for p in study.points() if p["id"] not in done]
    columns = ["id"] + list(DEFAULTS) + list(OUTPUTS) + ["error"]
    new = not results.exists()
    bar = tqdm(total=len(todo), unit="point", disable=not progress, leave=False)
    with open(results, "a", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=columns)
        if new:
            writer.writeheader()

        def write(row):
            writer.writerow({k: _cell(row.get(k)) for k in columns})
            fh.flush()
            bar.update(1)

        if serial or len(todo) <= 1:
            for p in todo:
                write(evaluate_machine_point(p, study.duration, study.build))
        else:
            map_on_dask(evaluate_machine_point, [(p, study.duration, study.build) for p in todo], write, scheduler,
                        workers)
    bar.close()
    return results


def read_machine_results(path: str | Path) -> list[dict[str, Any]]:
    """A machine study's rows, numbers parsed."""
    rows = []
    with open(path, newline="") as fh:
        for row in csv.DictReader(fh):
            parsed = {}
            for k, v in row.items():
                if k in ("id", "error", "program", "first_detector"):
                    parsed[k] = v
                elif v == "":
                    parsed[k] = None
                else:
                    parsed[k] = float(v)
            rows.append(parsed)
    return rows


def machine_report(results: str | Path, out_dir: str | Path | None = None) -> dict[str, Path]:
    """The study's summary (Markdown, per point without its seed) and, where the offset error varies, the
    figure of peak contact force against it with and without the stop."""
    from ..machine import crashes

    rows = read_machine_results(results)
    out = Path(out_dir) if out_dir is not None else Path(results).with_suffix("")
    out.mkdir(parents=True, exist_ok=True)
    ok = [dict(r, scenario=r["program"], stop=bool(r["stop"]), first_detector=r["first_detector"] or None,
               offset_error=r["offset_error"], tool_broken=bool(r["tool_broken"]), false_alarm=bool(r["false_alarm"]),
               holder_contact=bool(r["holder_contact"])) for r in rows if not r["error"]]
    summary = out / "summary.md"
    summary.write_text(crashes.markdown(crashes.summarize(ok)) + "\n"
                       + (f"\n{len(rows) - len(ok)} point(s) failed: see the error column\n" if len(ok) < len(rows)
                          else ""))
    files = {"summary": summary}
    if len({r["offset_error"] for r in ok}) > 1:
        files["figure"] = crashes.figure(ok, out / "peak_force_vs_offset_error.png")
    return files
