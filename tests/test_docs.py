"""The README carries the variable table generated from the one variable table."""

from pathlib import Path

from dobguard.docs import estimator_table

ROOT = Path(__file__).resolve().parent.parent


def test_readme_has_the_generated_estimator_table():
    assert estimator_table() in (ROOT / "README.md").read_text()


def test_readme_and_ci_use_the_same_test_command():
    readme = (ROOT / "README.md").read_text()
    command = 'python -m pip install -e ".[test]" && python -m pytest'
    assert command in readme
    assert command in (ROOT / ".ci" / "run").read_text()
