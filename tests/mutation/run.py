"""Mutation testing of dobguard's Python modules with cosmic-ray (issue 15).

Outside CI (it takes long). From the checkout::

    python tests/mutation/run.py                    # every group, 2 workers
    python tests/mutation/run.py estimator --workers 2
    python tests/mutation/run.py --report           # only re-read the sessions

Each group (``GROUPS`` below) is one cosmic-ray session: its modules, the operators
kept (``EXCLUDED_OPERATORS``), and a test command that runs the group's tests
fastest first with ``-x``, so a killed mutant costs one failing test. The work happens in
scratch copies of the checkout under ``dist/mutation/`` (tracked and untracked, not
ignored, files), one per cosmic-ray http worker, imported through ``PYTHONPATH`` so the
editable install is never mutated. Survivors are compared with ``equivalent.toml``
beside this file (source line, mutated line and the reason the mutant cannot change
any behaviour); the score is ``killed / (mutants run - equivalent)``. The report goes
to ``dist/mutation/report.md`` and names every survivor with its diff.

The same can be done by hand with cosmic-ray's own commands: ``cosmic-ray init
CONFIG SESSION``, ``cr-filter-operators CONFIG SESSION``, ``cr-filter-pragma SESSION``,
``cosmic-ray exec CONFIG SESSION``, ``cr-report SESSION``; ``run.py --print-config GROUP``
prints the configuration it uses.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import socket
import subprocess
import sys
import time
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
HERE = Path(__file__).resolve().parent

# The operators kept are the single-token bugs a developer writes: the "other" arithmetic
# operator (+/-, * and /), a comparison's boundary or negation, a dropped unary minus or
# `not`, a number off by one, an added `not`, and/or swapped, a loop that never runs, an
# exception clause that no longer matches. Excluded: replacements by bitwise, shift,
# power, modulo and floor-division operators, `is` comparisons of numbers, and
# type-breaking unary swaps (`-x` -> `~x`, `not x`), which mostly raise TypeError at once
# and would inflate the score.
EXCLUDED_OPERATORS = [
    r"core/ReplaceBinaryOperator_\w+_(BitOr|BitAnd|BitXor|LShift|RShift|Pow|FloorDiv|Mod)$",
    r"core/ReplaceBinaryOperator_(Add_Mul|Add_Div|Sub_Mul|Sub_Div|Mul_Add|Mul_Sub|Div_Add|Div_Sub)$",
    r"core/ReplaceBinaryOperator_(Pow_Add|Pow_Sub|Pow_Div)$",
    r"core/ReplaceComparisonOperator_(Lt|LtE|Gt|GtE|Eq|NotEq)_(Is|IsNot)$",
    r"core/ReplaceComparisonOperator_(Lt_Gt|Lt_Eq|Lt_NotEq|LtE_GtE|LtE_Eq|LtE_NotEq)$",
    r"core/ReplaceComparisonOperator_(Gt_Lt|Gt_Eq|Gt_NotEq|GtE_LtE|GtE_Eq|GtE_NotEq)$",
    r"core/ReplaceComparisonOperator_(Eq_Lt|Eq_LtE|Eq_Gt|Eq_GtE|NotEq_Lt|NotEq_LtE|NotEq_Gt|NotEq_GtE)$",
    r"core/ReplaceUnaryOperator_(USub_UAdd|USub_Invert|USub_Not|Invert_\w+)$",
    r"core/VariableReplacer$",
    r"core/VariableInserter$",
]

# The committed figures' digest test is left out: it kills any mutant that moves a number of
# the replication, by comparing bytes rather than behaviour, and it is the slowest test.
PYTEST = ("python -m pytest -x -q -p no:cacheprovider -p no:randomly "
          "--deselect tests/test_user_errors.py::test_the_committed_figures_are_current")

# Each group's tests, fastest and most pointed first. The native tests are left out on
# purpose for the Python modules: a Python mutant must be caught by an independent
# reference (closed forms, scipy, the paper's numbers, invariants), not only because the
# C twin disagrees with it.
GROUPS = {
    "estimator": {
        "modules": ["fmu_src/collision_estimator/core.py"],
        "tests": ["tests/test_glr.py", "tests/test_estimator_reference.py", "tests/test_detection.py",
                  "tests/test_gaps.py", "tests/test_estimator_fmu.py", "tests/test_fastpath.py"],
    },
    "budget": {
        "modules": ["dobguard/detection/budget.py"],
        "tests": ["tests/test_glr.py"],
    },
    "plant": {
        "modules": ["plant_models/ballscrew_axis/core.py"],
        "tests": ["tests/test_plant.py", "tests/test_gaps.py", "tests/test_plant_fmu.py",
                  "tests/test_bench.py", "tests/test_user_errors.py"],
    },
    "calibration": {
        "modules": ["dobguard/detection/calibration.py"],
        "tests": ["tests/test_gaps.py", "tests/test_fastpath.py", "tests/test_user_errors.py",
                  "tests/test_bench.py"],
    },
    "traces": {
        "modules": ["dobguard/traces/reader.py"],
        "tests": ["tests/test_replay.py", "tests/test_user_errors.py"],
        # 25 s of 3 M-row files for every survivor: run by CI, not for each mutant
        "deselect": ["tests/test_replay.py::test_huge_trace_has_bounded_memory"],
    },
    "master": {
        "modules": ["dobguard/bench/master.py"],
        "tests": ["tests/test_bench.py", "tests/test_fastpath.py", "tests/test_replay.py",
                  "tests/test_user_errors.py"],
        "deselect": ["tests/test_replay.py::test_huge_trace_has_bounded_memory"],
    },
}


# The C twins (mutated with universalmutator's C rules), each judged by the native tests
# with the Python core as the oracle: every native test compares the C build with it.
C_GROUPS = {
    "estimator-c": {
        "modules": ["fmu_src/collision_estimator/core.c"],
        "model": "CollisionEstimator",
        "tests": ["tests/test_native_estimator.py"],
    },
    "plant-c": {
        "modules": ["plant_models/ballscrew_axis/core.c"],
        "model": "BallScrewAxis",
        "tests": ["tests/test_native_plant.py", "tests/test_native_bench.py"],
    },
}


def test_command(group: str) -> str:
    """The shell command cosmic-ray runs for each mutant of ``group``."""
    spec = GROUPS.get(group) or C_GROUPS[group]
    deselect = "".join(f" --deselect {t}" for t in spec.get("deselect", ()))
    return f"{PYTEST}{deselect} {' '.join(spec['tests'])}"


def config_text(group: str, ports: list[int], timeout: float) -> str:
    """The cosmic-ray configuration (TOML) of ``group`` for workers on ``ports``."""
    spec = GROUPS[group]
    urls = ", ".join(f'"http://127.0.0.1:{p}"' for p in ports)
    excluded = ",\n    ".join(json.dumps(e) for e in EXCLUDED_OPERATORS)
    return (
        "[cosmic-ray]\n"
        f"module-path = {json.dumps(spec['modules'])}\n"
        f"timeout = {timeout}\n"
        "excluded-modules = []\n"
        f"test-command = {json.dumps(test_command(group))}\n\n"
        "[cosmic-ray.distributor]\n"
        'name = "http"\n\n'
        "[cosmic-ray.distributor.http]\n"
        f"worker-urls = [{urls}]\n\n"
        "[cosmic-ray.filters.operators-filter]\n"
        f"exclude-operators = [\n    {excluded},\n]\n"
    )


def _project_files() -> list[str]:
    out = subprocess.run(["git", "ls-files", "--cached", "--others", "--exclude-standard", "-z"],
                         cwd=ROOT, check=True, capture_output=True).stdout
    return [p for p in out.decode().split("\0") if p and (ROOT / p).is_file()]


def make_copy(dest: Path) -> None:
    """A fresh scratch copy of the checkout's files at ``dest``."""
    if dest.exists():
        shutil.rmtree(dest)
    for rel in _project_files():
        target = dest / rel
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / rel, target)


def worker_env(copy: Path) -> dict:
    """Environment of a worker: the copy's sources first on the path, its own dist/."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(str(copy / p) for p in (".", "fmu_src", "plant_models"))
    env["DOBGUARD_DIST"] = str(copy / "dist")
    env["MPLBACKEND"] = "Agg"
    env["PYTHONDONTWRITEBYTECODE"] = "1"
    # BLAS threads are left as they are: the committed figures' digests were made with the
    # machine's default (one BLAS thread gives other last bits).
    return env


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait_port(port: int, proc: subprocess.Popen, seconds: float = 60.0) -> None:
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"cosmic-ray worker on port {port} exited ({proc.returncode})")
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.2)
    raise RuntimeError(f"cosmic-ray worker on port {port} did not start")


def _check_imports(copy: Path) -> None:
    code = ("import collision_estimator.core as e, ballscrew_axis.core as p, dobguard.bench.master as m;"
            "print(e.__file__, p.__file__, m.__file__)")
    out = subprocess.run([sys.executable, "-c", code], cwd=copy, env=worker_env(copy),
                         check=True, capture_output=True, text=True).stdout.split()
    for path in out:
        if not Path(path).resolve().is_relative_to(copy.resolve()):
            raise RuntimeError(f"the scratch copy does not shadow the installed package: {path}")


def _prepare_copies(group: str, out: Path, workers: int) -> list[Path]:
    """Fresh scratch copies for the workers, checked to be the ones imported and to pass
    unmutated (or every mutant would count as killed)."""
    copies = [out / "work" / group / f"w{i}" for i in range(workers)]
    for copy in copies:
        make_copy(copy)
    _check_imports(copies[0])
    base = subprocess.run(test_command(group), shell=True, cwd=copies[0], env=worker_env(copies[0]),
                          capture_output=True, text=True)
    if base.returncode != 0:
        raise RuntimeError(f"baseline of {group} fails:\n{base.stdout[-3000:]}{base.stderr[-2000:]}")
    return copies


def run_group(group: str, out: Path, workers: int, timeout: float, sample: float = 1.0,
              seed: int = 0, previous: Path | None = None) -> Path:
    """Run one group's session to completion; return its session file.

    ``sample`` < 1 runs that fraction of the mutants, drawn with ``seed`` (mutant
    sampling: the score of the sample estimates the whole's, see :func:`write_report`).
    ``previous``, a past session of the same group, lends its kills to mutants whose
    source line and mutation are unchanged, so only its survivors run again.
    """
    copies = _prepare_copies(group, out, workers)
    ports = [_free_port() for _ in copies]
    config = out / f"{group}.toml"
    session = out / f"{group}.sqlite"
    config.write_text(config_text(group, ports, timeout))
    if session.exists():
        if previous is not None and previous.resolve() == session.resolve():
            for suffix in (".sqlite", ".src"):
                old, prev = session.with_suffix(suffix), session.with_suffix(".prev" + suffix)
                if prev.exists():
                    shutil.rmtree(prev) if prev.is_dir() else prev.unlink()
                if old.exists():
                    old.rename(prev)
            previous = session.with_suffix(".prev.sqlite")
        else:
            session.unlink()
    env0 = worker_env(copies[0])
    subprocess.run(["cosmic-ray", "init", str(config), str(session)], cwd=copies[0], env=env0, check=True)
    _keep_sources(session, copies[0], GROUPS[group]["modules"])
    subprocess.run(["cr-filter-operators", str(session), str(config)], cwd=copies[0], env=env0, check=True)
    subprocess.run(["cr-filter-pragma", str(session)], cwd=copies[0], env=env0, check=True)
    _skip_annotations(session, copies[0])
    _sample(session, sample, seed, copies[0])
    if previous is not None:
        reused = _reuse_kills(session, previous, copies[0])
        print(f"{group}: {reused} kills reused from {previous.name}", flush=True)
    procs = []
    try:
        for copy, port in zip(copies, ports):
            log = open(out / f"worker-{port}.log", "w")
            procs.append(subprocess.Popen(["cosmic-ray", "http-worker", "--port", str(port)],
                                          cwd=copy, env=worker_env(copy), stdout=log, stderr=log))
        for proc, port in zip(procs, ports):
            _wait_port(port, proc)
        subprocess.run(["cosmic-ray", "exec", str(config), str(session)], cwd=copies[0], env=env0,
                       check=True)
    finally:
        for proc in procs:
            proc.terminate()
        for proc in procs:
            proc.wait(timeout=30)
    return session


def _pending(con) -> list[tuple]:
    return con.execute(
        "select m.job_id, m.module_path, m.operator_name, m.occurrence, m.start_pos_row, "
        "m.start_pos_col, m.end_pos_row, m.end_pos_col from mutation_specs m "
        "left join work_results r on r.job_id = m.job_id where r.job_id is null "
        "order by m.module_path, m.operator_name, m.occurrence").fetchall()


def _skip(con, job_ids, why: str) -> None:
    con.executemany("insert into work_results (job_id, worker_outcome, output) values (?, 'SKIPPED', ?)",
                    [(j, why) for j in job_ids])
    con.commit()


def _drawn(seed: int, key, fraction: float) -> bool:
    """Whether the mutant of ``key`` is in the ``fraction`` sample of ``seed`` (by a hash, so
    the same mutants are drawn on every run)."""
    import hashlib
    digest = hashlib.sha256(repr((seed, key)).encode()).digest()
    return int.from_bytes(digest[:8], "big") / 2.0**64 < fraction


def _sample(session: Path, fraction: float, seed: int, copy: Path) -> None:
    """Mark all but a random ``fraction`` of the pending mutants as skipped.

    A mutant is drawn by a hash of its source span and operator, so the same mutants are
    drawn again after unrelated edits of the module (and by ``--rerun``).
    """
    if fraction >= 1.0:
        return
    import sqlite3
    con = sqlite3.connect(session)
    skipped = [row[0] for row in _pending(con) if not _drawn(seed, _mutation_key(copy, row), fraction)]
    _skip(con, skipped, f"not in the {fraction:g} sample")
    con.close()


def _annotation_spans(source: str) -> list[tuple[tuple[int, int], tuple[int, int]]]:
    """(start, end) positions of every annotation, if the module postpones them (PEP 563)."""
    import ast
    tree = ast.parse(source)
    postponed = any(isinstance(n, ast.ImportFrom) and n.module == "__future__"
                    and any(a.name == "annotations" for a in n.names) for n in tree.body)
    if not postponed:
        return []
    spans = []
    for node in ast.walk(tree):
        found = []
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and node.returns is not None:
            found.append(node.returns)
        elif isinstance(node, ast.arg) and node.annotation is not None:
            found.append(node.annotation)
        elif isinstance(node, ast.AnnAssign):
            found.append(node.annotation)
        spans += [((a.lineno, a.col_offset), (a.end_lineno, a.end_col_offset)) for a in found]
    return spans


def _skip_annotations(session: Path, copy: Path) -> None:
    """Skip mutants inside annotations: with ``from __future__ import annotations`` they are
    never evaluated, so every such mutant is equivalent."""
    import sqlite3
    con = sqlite3.connect(session)
    spans = {}
    skipped = []
    for row in _pending(con):
        module, r0, c0 = row[1], row[4], row[5]
        if module not in spans:
            spans[module] = _annotation_spans((copy / module).read_text())
        if any(a <= (r0, c0) < b for a, b in spans[module]):
            skipped.append(row[0])
    _skip(con, skipped, "in an annotation (never evaluated: from __future__ import annotations)")
    con.close()


def _mutation_key(copy: Path, row: tuple) -> tuple:
    # Source text and columns of the mutated span: the same mutation of an unchanged line
    # has the same key even when lines above it were added or removed.
    _, module, operator, _, r0, c0, r1, c1 = row
    lines = (copy / module).read_text().splitlines()
    span = "\n".join(lines[r0 - 1:r1])
    return module, operator, span, c0, c1


def _reuse_kills(session: Path, previous: Path, copy: Path) -> int:
    """Copy the previous session's kills (and its survivors listed as equivalent) onto the same
    mutations in ``session``."""
    import sqlite3
    from collections import defaultdict
    old = sqlite3.connect(previous)
    prev_copy = old.execute("select m.job_id, m.module_path, m.operator_name, m.occurrence, "
                            "m.start_pos_row, m.start_pos_col, m.end_pos_row, m.end_pos_col, "
                            "r.worker_outcome, r.test_outcome, r.output, r.diff "
                            "from mutation_specs m join work_results r on r.job_id = m.job_id").fetchall()
    old.close()
    src = previous.with_suffix(".src")   # the sources the previous session mutated
    kills = defaultdict(list)
    equivalent = {(e["module"], e["operator"], e["line"], e["mutated"]) for e in load_equivalent()}
    for row in prev_copy:
        worker, test = row[8], row[9]
        if worker == "SKIPPED":
            continue
        # Kills stand; so do survivors listed as equivalent (no test can kill those).
        if test not in ("KILLED", "INCOMPETENT") and \
                (row[1], row[2], *_changed_lines(row[11] or "")) not in equivalent:
            continue
        kills[_mutation_key(src, row[:8])].append(row[8:])
    con = sqlite3.connect(session)
    reused = 0
    for row in _pending(con):
        found = kills.get(_mutation_key(copy, row))
        if found:
            worker, test, output, diff = found.pop(0)
            con.execute("insert into work_results (job_id, worker_outcome, test_outcome, output, diff) "
                        "values (?, ?, ?, ?, ?)", (row[0], worker, test, output, diff))
            reused += 1
    con.commit()
    con.close()
    return reused


def _keep_sources(session: Path, copy: Path, modules: list[str]) -> None:
    dest = session.with_suffix(".src")
    for module in modules:
        (dest / module).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(copy / module, dest / module)


# ---------------------------------------------------------------------------------------
# C twins

_TCE = """
import hashlib, sys, tempfile
from pathlib import Path
from dobguard.fmi.nativebuild import MODELS, NativeBuildError, compile_shared, sources
model = MODELS[sys.argv[1]]()
with tempfile.TemporaryDirectory() as tmp:
    src = Path(tmp) / "src"
    sources(model, 2).write(src)
    try:
        lib = compile_shared(src, Path(tmp) / "m.so", 2)
    except NativeBuildError as exc:
        print("stillborn", str(exc).splitlines()[-1] if str(exc) else "")
        sys.exit(0)
    print("built", hashlib.sha256(lib.read_bytes()).hexdigest())
"""


def _binary_digest(copy: Path, model: str) -> tuple[str, str]:
    """('built', sha256 of the FMI 2 library) or ('stillborn', compiler message) for ``copy``."""
    out = subprocess.run([sys.executable, "-c", _TCE, model], cwd=copy, env=worker_env(copy),
                         capture_output=True, text=True)
    if out.returncode != 0:
        raise RuntimeError(f"the TCE build failed to run:\n{out.stderr[-2000:]}")
    kind, _, rest = out.stdout.strip().partition(" ")
    return kind, rest


def _c_mutants(copy: Path, module: str, folder: Path) -> list[Path]:
    if folder.exists():
        shutil.rmtree(folder)
    folder.mkdir(parents=True)
    subprocess.run(["mutate", str(copy / module), "c", "--noCheck", "--mutantDir", str(folder)],
                   check=True, capture_output=True)
    return sorted(folder.glob("*.mutant.*.c"), key=lambda p: int(p.name.split(".")[-2]))


def _unified(module: str, original: str, mutated: str) -> str:
    import difflib
    return "".join(difflib.unified_diff(original.splitlines(True), mutated.splitlines(True),
                                        f"a/{module}", f"b/{module}", n=2))


def run_c_group(group: str, out: Path, workers: int, timeout: float, sample: float = 1.0,
                seed: int = 0, previous: Path | None = None) -> Path:
    """Mutate a C twin: trivially-compiler-equivalent mutants (same library bytes as the
    original, Papadakis et al. 2015) and ones that do not compile are set aside; the rest
    run the group's native tests. Results go to ``out/group.jsonl``."""
    import hashlib
    from concurrent.futures import ThreadPoolExecutor

    spec = C_GROUPS[group]
    module = spec["modules"][0]
    copies = _prepare_copies(group, out, workers)
    kind, original_digest = _binary_digest(copies[0], spec["model"])
    assert kind == "built", original_digest
    original = (copies[0] / module).read_text()
    mutants = _c_mutants(copies[0], module, out / f"{group}-mutants")
    results_path = out / f"{group}.jsonl"
    known = {}
    if previous is not None and previous.exists():
        for line in previous.read_text().splitlines():
            r = json.loads(line)
            if r["test"] == "killed":
                known[r["diff_key"]] = r
    todo = []
    for path in mutants:
        text = path.read_text()
        diff = _unified(module, original, text)
        body = "".join(l for l in diff.splitlines(True)[2:] if l[:1] in "+-")
        key = hashlib.sha256(body.encode()).hexdigest()
        todo.append(dict(name=path.name, text=text, diff=diff, diff_key=key, drawn=_drawn(seed, key, sample)))
    lock = __import__("threading").Lock()
    results = []

    def judge(item, copy):
        r = dict(module=module, operator="universalmutator", name=item["name"], diff=item["diff"],
                 diff_key=item["diff_key"])
        r["line"], r["mutated"] = _changed_lines(item["diff"])
        r["row"] = next((int(l.split()[1].split(",")[0][1:]) for l in item["diff"].splitlines()
                         if l.startswith("@@")), 0)
        if not item["drawn"]:
            return dict(r, worker="skipped", test=None, output=f"not in the {sample:g} sample")
        if item["diff_key"] in known:
            return dict(known[item["diff_key"]], name=item["name"])
        target = copy / module
        target.write_text(item["text"])
        try:
            kind, digest = _binary_digest(copy, spec["model"])
            if kind == "stillborn":
                return dict(r, worker="stillborn", test=None, output=digest)
            if digest == original_digest:
                return dict(r, worker="normal", test="equivalent-tce", output="same library bytes")
            try:
                proc = subprocess.run(test_command(group), shell=True, cwd=copy, env=worker_env(copy),
                                      capture_output=True, text=True, timeout=timeout)
                test = "killed" if proc.returncode != 0 else "survived"
                output = proc.stdout[-1500:]
            except subprocess.TimeoutExpired:
                test, output = "killed", "timeout"
            return dict(r, worker="normal", test=test, output=output)
        finally:
            target.write_text(original)

    def worker(i):
        while True:
            with lock:
                if not todo:
                    return
                item = todo.pop(0)
            r = judge(item, copies[i])
            with lock:
                results.append(r)
                with open(results_path, "a") as fh:
                    fh.write(json.dumps(r) + "\n")

    results_path.unlink(missing_ok=True)   # the previous results were read above
    with ThreadPoolExecutor(workers) as pool:
        list(pool.map(worker, range(workers)))
    return results_path


def c_results(path: Path) -> list[dict]:
    """The judged mutants of a C group's results file."""
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


# ---------------------------------------------------------------------------------------
# Results

def _changed_lines(diff: str) -> tuple[str, str]:
    old = [l[1:].strip() for l in diff.splitlines() if l.startswith("-") and not l.startswith("---")]
    new = [l[1:].strip() for l in diff.splitlines() if l.startswith("+") and not l.startswith("+++")]
    return " / ".join(old), " / ".join(new)


def load_equivalent(path: Path = HERE / "equivalent.toml") -> list[dict]:
    """The mutants judged equivalent, each with module, operator, line, mutated, reason."""
    if not path.exists():
        return []
    entries = tomllib.loads(path.read_text())["equivalent"]
    for entry in entries:
        missing = {"module", "operator", "line", "mutated", "reason"} - entry.keys()
        if missing:
            raise ValueError(f"{path.name}: an entry lacks {sorted(missing)}: {entry}")
    return entries


def session_results(session: Path) -> list[dict]:
    """Every mutant of a session: module, operator, line, outcome, diff."""
    import sqlite3
    con = sqlite3.connect(session)
    rows = con.execute(
        "select m.job_id, m.module_path, m.operator_name, m.occurrence, m.start_pos_row, "
        "r.worker_outcome, r.test_outcome, r.diff, r.output "
        "from mutation_specs m left join work_results r on r.job_id = m.job_id").fetchall()
    con.close()
    results = []
    for job, module, op, occ, row, worker, test, diff, output in rows:
        line, mutated = _changed_lines(diff or "")
        results.append(dict(job=job, module=module, operator=op, occurrence=occ, row=row,
                            worker=worker, test=test, diff=diff or "", output=output or "",
                            line=line, mutated=mutated))
    return results


def classify(results: list[dict], equivalent: list[dict]) -> dict:
    """Counts and survivors of one session, with equivalents taken out."""
    keys = {(e["module"], e["operator"], e["line"], e["mutated"]) for e in equivalent}
    counts = dict(mutants=0, skipped=0, killed=0, timeout=0, incompetent=0, equivalent=0, survived=0,
                  pending=0, errors=0)
    survivors = []
    for r in results:
        r["worker"] = (r["worker"] or "").lower() or None
        r["test"] = (r["test"] or "").lower() or None
        if r["worker"] is None:
            counts["pending"] += 1
            continue
        if r["worker"] == "skipped":
            counts["skipped"] += 1
            if (r["output"] or "").startswith("not in the"):
                counts["not_sampled"] = counts.get("not_sampled", 0) + 1
            continue
        if r["worker"] == "stillborn":
            counts["stillborn"] = counts.get("stillborn", 0) + 1   # does not compile: not a mutant
            continue
        if r["test"] == "equivalent-tce":
            counts["mutants"] += 1
            counts["equivalent"] += 1
            continue
        if r["worker"] in ("exception", "no-test"):
            counts["errors"] += 1   # cosmic-ray could not apply or run it: reported, not scored
            survivors.append(r)
            continue
        counts["mutants"] += 1
        if r["worker"] == "abnormal" or r["test"] == "incompetent":
            counts["incompetent"] += 1   # the mutant cannot even be imported: killed at once
            counts["killed"] += 1
        elif r["test"] == "killed":
            counts["killed"] += 1
            if "timeout" in r["output"].lower():
                counts["timeout"] += 1
        elif (r["module"], r["operator"], r["line"], r["mutated"]) in keys:
            counts["equivalent"] += 1
        else:
            counts["survived"] += 1
            survivors.append(r)
    considered = counts["mutants"] - counts["equivalent"]
    counts["score"] = counts["killed"] / considered if considered else float("nan")
    return dict(counts=counts, survivors=survivors)


def write_report(out: Path, groups: list[str]) -> str:
    """The markdown report of the groups' sessions (also written to out/report.md)."""
    equivalent = load_equivalent()
    lines = ["| group | module | mutants run (sample) | killed | equivalent | survived | score |",
             "|---|---|---:|---:|---:|---:|---:|"]
    details = []
    total = dict(mutants=0, killed=0, equivalent=0, survived=0)
    for group in groups:
        session = out / (f"{group}.jsonl" if group in C_GROUPS else f"{group}.sqlite")
        if not session.exists():
            continue
        results = c_results(session) if group in C_GROUPS else session_results(session)
        c = classify(results, equivalent)
        n = c["counts"]
        for k in total:
            total[k] += n[k]
        pending = f", {n['pending']} pending" if n["pending"] else ""
        drawn = n["mutants"] + n.get("not_sampled", 0) + n.get("stillborn", 0)
        share = f"{n['mutants']} ({100 * (n['mutants'] + n.get('stillborn', 0)) / drawn:.0f} %{pending})" \
            if drawn else "0"
        modules = ", ".join(f"`{m}`" for m in (GROUPS.get(group) or C_GROUPS[group])["modules"])
        lines.append(f"| {group} | {modules} | {share} | {n['killed']} | {n['equivalent']} | "
                     f"{n['survived']} | {100 * n['score']:.1f} % |")
        for r in c["survivors"]:
            details.append(f"### {group}: {r['module']}:{r['row']} {r['operator']}\n\n"
                           f"```diff\n{r['diff'].strip()}\n```\n")
    considered = total["mutants"] - total["equivalent"]
    if considered:
        lines.append(f"| all | | {total['mutants']} | {total['killed']} | {total['equivalent']} | "
                     f"{total['survived']} | {100 * total['killed'] / considered:.1f} % |")
    text = "\n".join(lines) + "\n\n## Survivors\n\n" + ("\n".join(details) or "none\n")
    (out / "report.md").write_text(text)
    return text


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("groups", nargs="*", choices=[[], *GROUPS, *C_GROUPS],
                        help="groups to run (default: all)")
    parser.add_argument("--workers", type=int, default=2, help="cosmic-ray http workers (default 2)")
    parser.add_argument("--timeout", type=float, default=300.0,
                        help="seconds before a mutant's test run counts as killed by timeout")
    parser.add_argument("--out", type=Path, default=ROOT / "dist" / "mutation", help="session folder")
    parser.add_argument("--sample", type=float, default=1.0,
                        help="fraction of the mutants to run, drawn at random (default 1: all)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the sample (default 0)")
    parser.add_argument("--rerun", action="store_true",
                        help="reuse the last session's kills: run only its survivors and new mutants")
    parser.add_argument("--report", action="store_true", help="only write the report of past sessions")
    parser.add_argument("--print-config", metavar="GROUP", choices=list(GROUPS),
                        help="print a group's cosmic-ray configuration and exit")
    args = parser.parse_args(argv)
    groups = args.groups or [*GROUPS, *C_GROUPS]
    if args.print_config:
        print(config_text(args.print_config, [9876 + i for i in range(args.workers)], args.timeout))
        return 0
    args.out.mkdir(parents=True, exist_ok=True)
    if not args.report:
        for group in groups:
            started = time.monotonic()
            if group in C_GROUPS:
                previous = args.out / f"{group}.jsonl"
                if args.rerun and previous.exists():
                    previous = previous.rename(previous.with_suffix(".prev.jsonl"))
                run_c_group(group, args.out, args.workers, args.timeout, args.sample, args.seed,
                            previous if args.rerun else None)
                print(f"{group}: {time.monotonic() - started:.0f} s", flush=True)
                continue
            previous = args.out / f"{group}.sqlite" if args.rerun else None
            run_group(group, args.out, args.workers, args.timeout, args.sample, args.seed,
                      previous if previous is not None and previous.exists() else None)
            print(f"{group}: {time.monotonic() - started:.0f} s", flush=True)
    print(write_report(args.out, groups))
    return 0


if __name__ == "__main__":
    sys.exit(main())
