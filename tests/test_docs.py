"""The docs carry the variable tables generated from the one variable table; README and CI agree."""

from pathlib import Path

from dobguard.docs import estimator_table, plant_table

ROOT = Path(__file__).resolve().parent.parent


def test_the_fmu_page_has_the_generated_variable_tables():
    page = (ROOT / "docs" / "fmus.md").read_text()
    assert estimator_table() in page
    assert plant_table() in page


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
