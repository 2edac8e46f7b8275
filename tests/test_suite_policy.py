"""How the suite treats a broken native build: a failure where a C compiler exists, a skip only
where none does (issue 28: a planted C error had skipped 131 tests and left the suite green)."""

import pytest
from conftest import native_or_skip

from dobguard.fmi.nativebuild import NativeBuildError


def _broken():
    raise NativeBuildError("core.c:12: error: expected ';'")


def test_a_native_build_error_fails_where_a_compiler_exists(monkeypatch):
    monkeypatch.setattr("dobguard.fmi.nativebuild.compiler", lambda: "/usr/bin/cc")
    with pytest.raises(pytest.fail.Exception, match="(?s)native build failed .*expected ';'"):
        native_or_skip(_broken)


def test_no_compiler_skips_with_one_reason(monkeypatch):
    def none():
        raise NativeBuildError("no C compiler found")

    monkeypatch.setattr("dobguard.fmi.nativebuild.compiler", none)
    with pytest.raises(pytest.skip.Exception, match="no C compiler on this machine"):
        native_or_skip(_broken)


def test_a_good_build_passes_through():
    assert native_or_skip(lambda: {2: "a.fmu"}) == {2: "a.fmu"}


def test_a_planted_c_error_fails_the_real_build(tmp_path):
    """The real build of the estimator with a syntax error planted in a copy of its C core: the
    compiler's message comes back as NativeBuildError, which the fixtures turn into a failure here."""
    import dataclasses
    import shutil

    from dobguard.fmi import nativebuild

    try:
        nativebuild.compiler()
    except NativeBuildError:
        pytest.skip("no C compiler on this machine")
    model = nativebuild.estimator_model()
    src = tmp_path / "core"
    shutil.copytree(model.core_dir, src, ignore=shutil.ignore_patterns("__pycache__"))
    core = src / "core.c"
    text = core.read_text()
    assert "return " in text
    core.write_text(text.replace("return ", "return return ", 1))  # planted: a C syntax error
    broken = dataclasses.replace(model, core_dir=src)
    with pytest.raises(NativeBuildError):
        nativebuild.build_native(broken, 2, tmp_path / "dist")
    with pytest.raises(pytest.fail.Exception, match="native build failed"):
        native_or_skip(lambda: nativebuild.build_native(broken, 2, tmp_path / "dist"))
