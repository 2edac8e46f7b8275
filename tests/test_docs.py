"""The README carries the variable table generated from the one variable table."""

from pathlib import Path

from dobguard.docs import estimator_table, plant_table

ROOT = Path(__file__).resolve().parent.parent


def test_readme_has_the_generated_variable_tables():
    readme = (ROOT / "README.md").read_text()
    assert estimator_table() in readme
    assert plant_table() in readme


def test_readme_and_ci_use_the_same_test_command():
    readme = (ROOT / "README.md").read_text()
    command = 'python -m pip install -e ".[test]" && python -m pytest'
    assert command in readme
    assert command in (ROOT / ".ci" / "run").read_text()
