"""Semantic mutants: the bugs a developer writes that single-token operators do not make.

Beside cosmic-ray's operators (``run.py``), ``semantic.toml`` lists realistic bugs by hand: a wrong
slice, a reused seed, an overlapping check window, a latency off by one sample, a reciprocal
ratio, a state not reset, a unit slip.  Each entry names the module, the exact text it changes
(found exactly once), the new text, and why the change is a bug.  Each mutant is applied in a
scratch copy of the checkout (``run.make_copy``) and judged by its group's tests, fastest first,
``-x``; killed means the tests fail.  Outside CI (minutes per mutant).  From the checkout::

    python tests/mutation/semantic.py                 # every mutant, 2 copies in parallel
    python tests/mutation/semantic.py --module budget # one module's
    python tests/mutation/semantic.py --list          # the catalogue, not run

The report (``dist/mutation/semantic.md``) gives the kill rate per module and names every
survivor; docs/development.md carries the latest figures.
"""
from __future__ import annotations

import argparse
import concurrent.futures
import subprocess
import sys
import time
import tomllib
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from run import PYTEST, ROOT, make_copy, worker_env  # noqa: E402

CATALOGUE = Path(__file__).resolve().parent / "semantic.toml"

#: The tests that judge each module's mutants, most pointed first.
TESTS = {
    "budget": ["tests/test_semantics.py", "tests/test_glr.py", "tests/test_user_errors.py"],
    "detectors": ["tests/test_semantics.py", "tests/test_glr.py"],
    "master": ["tests/test_bench.py", "tests/test_host_step.py", "tests/test_fastpath.py", "tests/test_replay.py",
               "tests/test_user_errors.py"],
    "analysis": ["tests/test_study_answers.py", "tests/test_studies.py"],
    "monitor": ["tests/test_monitor.py", "tests/test_machine.py"],
    "setup": ["tests/test_part_programs.py", "tests/test_gcode.py", "tests/test_machine.py"],
    "design": ["tests/test_study_answers.py", "tests/test_studies.py"],
    "execution": ["tests/test_study_answers.py", "tests/test_studies.py"],
}
MODULES = {"budget": "dobguard/detection/budget.py", "detectors": "dobguard/detection/detectors.py",
           "master": "dobguard/bench/master.py", "analysis": "dobguard/studies/analysis.py",
           "monitor": "dobguard/detection/monitor.py", "setup": "dobguard/machine/setup.py",
           "design": "dobguard/studies/design.py", "execution": "dobguard/studies/execution.py"}


def catalogue() -> list[dict]:
    """The mutants of ``semantic.toml``, each checked to match its module exactly once."""
    entries = tomllib.loads(CATALOGUE.read_text())["mutant"]
    for i, m in enumerate(entries):
        m["id"] = f"{m['module']}-{i:02d}"
        text = (ROOT / MODULES[m["module"]]).read_text()
        n = text.count(m["old"])
        if n != 1:
            raise SystemExit(f"{m['id']}: the text to change occurs {n} times in {MODULES[m['module']]}: {m['old']!r}")
    return entries


def judge(mutant: dict, copy: Path, timeout: float, exclude: tuple = ()) -> dict:
    """Apply ``mutant`` in ``copy``, run its tests (less ``exclude``), restore; the verdict and the time."""
    path = copy / MODULES[mutant["module"]]
    original = path.read_text()
    path.write_text(original.replace(mutant["old"], mutant["new"], 1))
    started = time.monotonic()
    deselect = " --deselect tests/test_replay.py::test_huge_trace_has_bounded_memory"
    tests = [t for t in TESTS[mutant["module"]] if t not in exclude]
    cmd = f"{PYTEST}{deselect} {' '.join(tests)}"
    try:
        proc = subprocess.run(cmd, shell=True, cwd=copy, env=worker_env(copy), capture_output=True, text=True,
                              timeout=timeout)
        verdict = "survived" if proc.returncode == 0 else "killed"
        tail = proc.stdout.strip().splitlines()[-1:] if proc.stdout.strip() else []
    except subprocess.TimeoutExpired:
        verdict, tail = "killed (timeout)", []
    finally:
        path.write_text(original)
    return {**mutant, "verdict": verdict, "seconds": time.monotonic() - started, "last": tail[0] if tail else ""}


def report(results: list[dict]) -> str:
    lines = ["# Semantic mutants", "", "| module | mutants | killed | rate |", "|---|---|---|---|"]
    for module in MODULES:
        rows = [r for r in results if r["module"] == module]
        if rows:
            killed = sum(r["verdict"].startswith("killed") for r in rows)
            lines.append(f"| {MODULES[module]} | {len(rows)} | {killed} | {100 * killed / len(rows):.0f} % |")
    survivors = [r for r in results if r["verdict"] == "survived"]
    lines += ["", f"Survivors ({len(survivors)}):", ""]
    lines += [f"- `{r['id']}`: {r['why']}\n  `{r['old']}` -> `{r['new']}`" for r in survivors]
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--module", choices=list(MODULES), action="append", help="only these modules' mutants")
    parser.add_argument("--workers", type=int, default=2, help="scratch copies judged in parallel (default 2)")
    parser.add_argument("--timeout", type=float, default=900.0, help="seconds before a run counts as killed")
    parser.add_argument("--out", type=Path, default=ROOT / "dist" / "mutation", help="report folder")
    parser.add_argument("--list", action="store_true", help="print the catalogue and exit")
    parser.add_argument("--only", action="append", help="only these mutant ids (as --list prints them)")
    parser.add_argument("--exclude", action="append", default=[],
                        help="a test file left out (to measure what it adds: the 'before')")
    parser.add_argument("--name", default="semantic", help="report name (default semantic: semantic.md)")
    args = parser.parse_args(argv)
    mutants = [m for m in catalogue() if (not args.module or m["module"] in args.module)
               and (not args.only or m["id"] in args.only)]
    if args.list:
        for m in mutants:
            print(f"{m['id']}: {m['why']}")
        return 0
    args.out.mkdir(parents=True, exist_ok=True)
    copies = [args.out / f"{args.name}-copy-{i}" for i in range(args.workers)]
    for c in copies:
        make_copy(c)
    results: list[dict] = []
    with concurrent.futures.ThreadPoolExecutor(args.workers) as pool:
        pending = list(mutants)
        running = {}
        while pending or running:
            while pending and len(running) < len(copies):
                copy = next(c for c in copies if c not in running.values())
                m = pending.pop(0)
                running[pool.submit(judge, m, copy, args.timeout, tuple(args.exclude))] = copy
            done, _ = concurrent.futures.wait(running, return_when=concurrent.futures.FIRST_COMPLETED)
            for fut in done:
                running.pop(fut)
                r = fut.result()
                results.append(r)
                print(f"{r['id']}: {r['verdict']} ({r['seconds']:.0f} s) {r['last']}", flush=True)
    results.sort(key=lambda r: r["id"])
    text = report(results)
    (args.out / f"{args.name}.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
