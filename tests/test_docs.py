"""The docs carry the variable tables generated from the one variable table; README and CI agree."""

from pathlib import Path

import pytest

from dobguard.fmi.docs import estimator_table, nc_table, plant_table, workspace_table

ROOT = Path(__file__).resolve().parent.parent


def test_the_fmu_page_has_the_generated_variable_tables():
    page = (ROOT / "docs" / "fmus.md").read_text()
    assert estimator_table() in page
    assert plant_table() in page
    machine = (ROOT / "docs" / "machine.md").read_text()
    assert nc_table() in machine and workspace_table() in machine


def test_every_link_of_the_guide_resolves():
    import re

    for doc in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        for target in re.findall(r"\]\(([^)#]+)\)", doc.read_text()):
            if "://" not in target:
                assert (doc.parent / target).exists(), f"{doc.name}: {target}"


def test_readme_and_ci_use_the_same_test_command():
    readme = (ROOT / "README.md").read_text()
    command = 'python -m pip install -e ".[test]" && python -m pytest'
    assert command in readme
    assert command in (ROOT / ".ci" / "run").read_text()


def test_every_python_name_the_guide_gives_exists():
    """`dobguard.bench.master.Bench`, `dobguard.detection.fastpath.FastIdle`, ...: each dotted name in
    the README and docs imports (the longest module prefix) and has the named attribute, so a layout
    change cannot leave a page pointing at a module that moved."""
    import importlib
    import re

    names = set()
    for doc in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        for code in re.findall(r"`([^`\n]+)`", doc.read_text()):
            names.update(re.findall(r"\b(dobguard(?:\.[A-Za-z_]\w*)+)", code))
    assert "dobguard.bench.master.Bench" in names
    for name in sorted(names):
        parts = name.split(".")
        for i in range(len(parts), 0, -1):
            try:
                obj = importlib.import_module(".".join(parts[:i]))
            except ModuleNotFoundError:
                continue
            for attr in parts[i:]:
                assert hasattr(obj, attr), f"the docs name {name}: {'.'.join(parts[:i])} has no {attr}"
                obj = getattr(obj, attr)
            break
        else:
            raise AssertionError(f"the docs name {name}, which does not import")


def test_the_docs_name_every_scenario_run_takes_and_run_says_the_same():
    """README's command table, `dobguard run --help` and the unknown-name error list the same names:
    every scenario get_scenario knows (they said 8, the error 18)."""
    import argparse

    from dobguard.bench.scenarios import SCENARIO_GROUPS, ScenarioError, get_scenario
    from dobguard.cli import build_parser

    names = [n for group in SCENARIO_GROUPS.values() for n in group]
    readme = (ROOT / "README.md").read_text()
    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    run_help = next(a.help for a in sub.choices["run"]._actions if a.dest == "scenario")
    with pytest.raises(ScenarioError) as exc:
        get_scenario("no-such-scenario")
    for name in names:
        assert f"`{name}`" in readme and name in run_help and name in str(exc.value), name


def test_the_docs_speak_to_a_reader_not_to_the_issue_tracker():
    """No 'issue 23', 'issue's targets': words that mean nothing to a reader of the docs."""
    import re

    for path in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        for n, line in enumerate(path.read_text().splitlines(), 1):
            assert not re.search(r"\bissues? \d+|\bissue's\b|the issue\b", line, re.I), f"{path.name}:{n}: {line}"


def test_the_small_studys_tables_in_the_docs_are_its_reports():
    """docs/bench.md quotes the small study's report: each quoted table row is a row of the committed
    report (docs/figures/study_small/report.md, written by `dobguard report`), so neither can move
    alone (the docs still said 147 false alarms per hour, the mean over two settings)."""
    bench = (ROOT / "docs" / "bench.md").read_text()
    report = set((ROOT / "docs" / "figures" / "study_small" / "report.md").read_text().splitlines())
    start = bench.index("From the small study's [report]")
    quoted = [line for line in bench[start:bench.index("![detection probability]", start)].splitlines()
              if line.startswith("| ") and not line.startswith("|---")]
    assert len(quoted) >= 10
    assert [line for line in quoted if line not in report] == []


def test_the_study_pages_carry_the_axis_tables_the_code_declares():
    """docs/bench.md and docs/machine.md carry the axes of a bench and of a machine study as their tables
    declare them (what a study file's check accepts), so neither can move alone."""
    from dobguard.studies import machine, runner
    from dobguard.studies.design import table_markdown

    assert table_markdown(runner.AXIS_TABLE) in (ROOT / "docs" / "bench.md").read_text()
    assert table_markdown(machine.AXIS_TABLE) in (ROOT / "docs" / "machine.md").read_text()
