"""The wheel and the sdist are complete: every file the commands need, every file of the project."""

import subprocess
import sys
import tarfile
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
#: The installed packages and where they live in the checkout.
PACKAGES = {"dobguard": ROOT / "dobguard", "collision_estimator": ROOT / "fmu_src" / "collision_estimator",
            "ballscrew_axis": ROOT / "plant_models" / "ballscrew_axis", "nc_program": ROOT / "plant_models" / "nc_program",
            "machine_workspace": ROOT / "plant_models" / "machine_workspace"}


def _tracked():
    proc = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True)
    if proc.returncode != 0:
        pytest.skip("not a git checkout")
    return [n for n in proc.stdout.splitlines() if (ROOT / n).is_file()]


@pytest.fixture(scope="module")
def sdist(tmp_path_factory):
    """The sdist of a clean copy of the tracked files (no build left-overs such as an old SOURCES.txt)."""
    import shutil

    pytest.importorskip("setuptools")
    tree = tmp_path_factory.mktemp("tree")
    for name in _tracked():
        (tree / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / name, tree / name)
    out = tmp_path_factory.mktemp("sdist")
    proc = subprocess.run([sys.executable, "-c", f"from setuptools import build_meta as b; print(b.build_sdist({str(out)!r}))"],
                          cwd=tree, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return out / proc.stdout.split()[-1]


@pytest.fixture(scope="module")
def wheel_from_sdist(sdist, tmp_path_factory):
    """The wheel pip builds from the sdist (what an index user gets; setuptools from the registry)."""
    out = tmp_path_factory.mktemp("wheel")
    proc = subprocess.run([sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps",
                           "--wheel-dir", str(out), str(sdist)], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return next(out.glob("dobguard-*.whl"))


def test_the_sdist_holds_every_tracked_file(sdist):
    with tarfile.open(sdist) as tar:
        names = {n.split("/", 1)[1] for n in tar.getnames() if "/" in n}
    missing = [n for n in _tracked() if n not in names and n not in (".gitignore",)]
    assert not missing, missing


def test_the_wheel_holds_every_file_of_the_packages(wheel_from_sdist):
    with zipfile.ZipFile(wheel_from_sdist) as z:
        names = set(z.namelist())
        meta = z.read(next(n for n in names if n.endswith("METADATA"))).decode()
        entry = z.read(next(n for n in names if n.endswith("entry_points.txt"))).decode()
    tracked = set(_tracked())
    for package, folder in PACKAGES.items():
        rel = folder.relative_to(ROOT)
        for f in folder.rglob("*"):
            if f.is_file() and str(f.relative_to(ROOT)) in tracked:
                assert f"{package}/{f.relative_to(folder)}" in names, f
    # the FMU wrappers, the C twins and the FMI layer, by name
    for needed in ("collision_estimator/fmu_wrapper.py", "ballscrew_axis/fmu_wrapper.py", "ballscrew_axis/core.c",
                   "dobguard/fmi/native/fmu_core.c", "ballscrew_axis/profiles/double_hit.csv"):
        assert needed in names
    from dobguard import __version__

    assert f"Version: {__version__}" in meta and "Requires-Python: >=3.11" in meta
    assert "dobguard = dobguard.cli:main" in entry


def test_the_readmes_shipped_examples_resolve_from_any_folder(tmp_path, monkeypatch, capsys):
    """`dobguard replay --spec dobguard/data/example_trace_x.toml` from a folder without that path."""
    from dobguard.cli import main as cli
    from dobguard.cli import shipped

    monkeypatch.chdir(tmp_path)
    assert shipped(Path("dobguard/data/example_trace_x.toml")).is_file()
    assert shipped(Path("dobguard/data/no_such.toml")) == Path("dobguard/data/no_such.toml")
    assert cli(["replay", "--spec", "dobguard/data/example_trace_x.toml", "--out", str(tmp_path / "r.csv")]) == 0
    assert "detection at t = 0.250375 s" in capsys.readouterr().out
    assert cli(["replay", "--spec", "dobguard/data/no_such.toml"]) == 2
    assert "no_such.toml" in capsys.readouterr().err


def test_two_builds_writing_one_fmu_at_once_each_leave_a_whole_archive(tmp_path, monkeypatch):
    """Two commands that build on demand in one fresh folder write the same FMU at once (seen: one
    ended with "No such file or directory: '.../CollisionEstimator.fmu.part'", the other had renamed the
    shared part away).  Both writers are held mid-archive together; each renames its own whole file into
    place, and the FMU is a valid archive of what both wrote."""
    import threading
    import zipfile

    from dobguard.fmi import fmubuild

    both_writing = threading.Barrier(2, timeout=10)
    real = zipfile.ZipFile.writestr
    seen = set()

    def writestr(self, info, data, *args, **kwargs):
        if self.filename not in seen:
            seen.add(self.filename)
            both_writing.wait()  # the two writers overlap here, each with its part open
        return real(self, info, data, *args, **kwargs)

    monkeypatch.setattr(zipfile.ZipFile, "writestr", writestr)
    dest = tmp_path / "Model.fmu"
    entries = {"modelDescription.xml": b"<fmiModelDescription/>", "resources/a.txt": b"a" * 1000}
    errors = []

    def write():
        try:
            fmubuild.write_zip(dest, entries)
        except Exception as exc:  # noqa: BLE001 - the test reports it
            errors.append(exc)

    threads = [threading.Thread(target=write) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == []
    with zipfile.ZipFile(dest) as z:
        assert {n: z.read(n) for n in z.namelist()} == entries
    assert sorted(p.name for p in tmp_path.iterdir()) == ["Model.fmu"]  # no part left behind
