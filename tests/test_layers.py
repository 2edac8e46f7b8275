"""The package's layers (docs/development.md, "Layers"): every import, including function-local and
type-checking ones, goes to the same or a lower layer, never sideways into another package of the
same layer, and no modules import each other in a circle."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = {"dobguard": ROOT / "dobguard", "collision_estimator": ROOT / "fmu_src" / "collision_estimator",
            "ballscrew_axis": ROOT / "plant_models" / "ballscrew_axis", "nc_program": ROOT / "plant_models" / "nc_program",
            "machine_workspace": ROOT / "plant_models" / "machine_workspace"}

#: Lowest first.  A module belongs to the longest prefix listed; units of one layer may not import each other.
LAYERS = (
    ("collision_estimator", "ballscrew_axis", "nc_program", "machine_workspace"),  # the cores: no FMI, no dobguard
    ("dobguard", "dobguard.plotting"),                       # the version; headless matplotlib
    ("dobguard.fmi",),                                       # single FMUs: build, load, run, dist paths
    ("dobguard.bench",),                                     # scenarios, wiring, master, SSP, container
    ("dobguard.machine",),                                   # the three-axis machine: G-code, its plan
    ("dobguard.build",),                                     # the whole bench built: FMUs + SSP + container
    ("dobguard.detection", "dobguard.traces"),               # calibration, budget, detectors; traces, replay
    ("dobguard.studies", "dobguard.replication"),            # studies; the paper replication, examples
    ("dobguard.cli",),                                       # the command line
)
#: Modules that run inside an FMU only, beside their core (they import pythonfmu and the shared base).
WRAPPERS = {"collision_estimator.fmu_wrapper", "ballscrew_axis.fmu_wrapper", "nc_program.fmu_wrapper",
            "machine_workspace.fmu_wrapper"}


def _modules() -> dict[str, Path]:
    out = {}
    for top, folder in PACKAGES.items():
        for f in sorted(folder.rglob("*.py")):
            rel = f.relative_to(folder).with_suffix("").parts
            name = ".".join((top,) + (rel[:-1] if rel[-1] == "__init__" else rel))
            out[name] = f
    return out


MODULES = _modules()


def _is_package(name: str) -> bool:
    return MODULES[name].name == "__init__.py"


def _resolve(importer: str, node: ast.ImportFrom) -> str:
    if node.level == 0:
        return node.module or ""
    base = importer.split(".")
    base = base if _is_package(importer) else base[:-1]
    base = base[: len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def _known(name: str) -> str | None:
    """The project module ``name`` names, or the nearest project package above it."""
    while name:
        if name in MODULES:
            return name
        name = name.rpartition(".")[0]
    return None


def imports(importer: str) -> set[str]:
    """Project modules ``importer`` imports anywhere in its body (with the packages they sit in)."""
    tree = ast.parse(MODULES[importer].read_text(encoding="utf-8"))
    targets: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            mod = _resolve(importer, node)
            names = [mod] + [f"{mod}.{a.name}" for a in node.names]  # `from pkg import module`
        else:
            continue
        for name in names:
            known = _known(name)
            while known:  # importing a.b.c runs a/__init__ and a/b/__init__ first
                targets.add(known)
                known = _known(known.rpartition(".")[0]) if "." in known else None
    targets.discard(importer)
    return targets


def layer_of(module: str) -> tuple[int, str]:
    best = None
    for i, units in enumerate(LAYERS):
        for unit in units:
            if (module == unit or module.startswith(unit + ".")) and (best is None or len(unit) > len(best[1])):
                best = (i, unit)
    assert best is not None, f"{module} is in no layer: add it to LAYERS and to docs/development.md"
    return best


GRAPH = {m: imports(m) for m in MODULES}


def _ancestors(module: str) -> set[str]:
    parts = module.split(".")
    return {".".join(parts[:i]) for i in range(1, len(parts))}


@pytest.mark.parametrize("module", sorted(MODULES))
def test_imports_go_down_the_layers(module):
    level, unit = layer_of(module)
    wrong = []
    for target in sorted(GRAPH[module]):
        if target in _ancestors(module):
            continue  # a module's own packages (run first by Python, docstrings only here)
        t_level, t_unit = layer_of(target)
        if t_level > level or (t_level == level and t_unit != unit and not unit.startswith(t_unit + ".")
                               and target != "dobguard"):
            wrong.append(f"{target} ({t_unit}, layer {t_level})")
    assert not wrong, f"{module} ({unit}, layer {level}) imports above or beside itself: {', '.join(wrong)}"


def test_the_cores_know_nothing_of_fmi_or_dobguard():
    for module in MODULES:
        if module.split(".")[0] in ("collision_estimator", "ballscrew_axis") and module not in WRAPPERS:
            source = MODULES[module].read_text(encoding="utf-8")
            tree = ast.parse(source)
            for node in ast.walk(tree):
                names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                         else [node.module or ""] if isinstance(node, ast.ImportFrom) and node.level == 0 else [])
                for name in names:
                    assert name.split(".")[0] not in ("dobguard", "pythonfmu", "fmpy", "dobguard_fmi_slave"), (
                        f"{module} imports {name}")


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []
    counter = [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_no_import_circle():
    # a package's __init__ runs before its modules: that edge is Python's, not a circle of ours
    graph = {m: {t for t in targets if t not in _ancestors(m)} for m, targets in GRAPH.items()}
    assert _cycles(graph) == []


def test_the_circle_finder_finds_a_planted_circle():
    graph = {m: set(t) for m, t in GRAPH.items()}
    graph["dobguard.fmi.fmurun"].add("dobguard.bench.master")  # bench.master imports fmi.fmurun
    # the planted edge closes a circle through both (and whatever else links them)
    assert any({"dobguard.bench.master", "dobguard.fmi.fmurun"} <= set(c) for c in _cycles(graph))
    assert "dobguard.fmi.fmurun" in GRAPH["dobguard.bench.master"]


def test_function_local_imports_are_seen():
    # dobguard.bench.master imports the dist paths inside Bench.__init__ only
    assert "dobguard.fmi.builds" in GRAPH["dobguard.bench.master"]
    assert "dobguard.bench.scenarios" in GRAPH["dobguard.bench.master"]


def test_every_module_is_in_a_layer_the_docs_name():
    doc = (ROOT / "docs" / "development.md").read_text(encoding="utf-8")
    for units in LAYERS:
        for unit in units:
            assert f"`{unit}`" in doc or f"`{unit.replace('.', '/')}" in doc, f"docs/development.md does not name {unit}"
    for module in MODULES:
        layer_of(module)
