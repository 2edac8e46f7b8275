"""The machine's collision monitor: each axis's estimator calibrated for that axis, at a false-alarm budget.

A machine runs one estimator per axis.  By default each is detector 1 (the whitened GLR bank) at one
false alarm per 1000 hours of idle feeding, calibrated for its own axis by
:func:`dobguard.detection.budget.calibrate_budget` from idle runs of that axis's drive (x and y are built
alike, so they differ only in the calibration's seeds; z carries gravity), the adaptation off.  The
other choices (:class:`Monitor`):

==========  ======================================================================================
detector    ``glr``: detector 1 at the budget (the default; the paper's rule at the budget while cutting)
            ``paper``: the paper's rule (mu +- k sigma, 3 samples) with k set for the budget
            ``preset``: the axis preset's paper rule at 5 sigma (the paper's own; about 1,700 times
            the budget on this machine), with no calibration
budget      false alarms per hour of idle feeding (default 0.001)
adapt       the adaptation (``adapt = 1``: the nominal model follows friction, mass and noise drift)
==========  ======================================================================================

Calibrations are cached like the FMUs: ``dist/monitor/budget_AXIS_BUDGET_ADAPT.json`` with a stamp of
the sources it came from (the estimator, the plant, the calibration code); the package ships the
default ones (``dobguard/data/machine/monitor/``), copied where current, so a machine without a
compiler or time to spare starts at once.  A stale or missing one is calibrated (about 6 s per axis).
``python -m dobguard.detection.monitor`` rewrites the shipped ones.  The machine bench itself
(:mod:`dobguard.machine`, a lower layer) takes the estimators' start values it is given; the commands,
the crash table and the machine studies give it these.
"""

from __future__ import annotations

import hashlib
import math
import os
import shutil
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

from ..machine.wiring import AXES

#: The machine's detector choices (the module docstring has their meaning)
DETECTORS = ("glr", "paper", "preset")
#: Each machine axis's calibration seeds (``calibrate_budget`` uses seed .. seed + 3): apart from every
#: run's seeds a study draws (1 up) and from those of an independent count (70000 up)
CALIBRATION_SEED = {"x": 800001, "y": 810001, "z": 820001}
#: The budgets the package ships calibrations of, with the adaptation off and on
SHIPPED_BUDGETS = (1e-3,)
SHIPPED = Path(__file__).resolve().parent.parent / "data" / "machine" / "monitor"


class MonitorError(ValueError):
    """A monitor choice is impossible; the message names it."""


@dataclass(frozen=True)
class Monitor:
    """What watches each axis: the detector, its budget, the adaptation (the module docstring).

    Parameters
    ----------
    detector : str
        ``"glr"`` (default), ``"paper"`` or ``"preset"``.
    budget : float
        False alarms per hour of idle feeding that the calibration sets (``glr``, ``paper``).
    adapt : bool
        The estimators adapt their nominal model (``adapt = 1``).

    Raises
    ------
    MonitorError
    """

    detector: str = "glr"
    budget: float = 1e-3
    adapt: bool = False

    def __post_init__(self) -> None:
        if self.detector not in DETECTORS:
            raise MonitorError(f"detector {self.detector!r} is not one of {', '.join(DETECTORS)}")
        if not (isinstance(self.budget, (int, float)) and math.isfinite(self.budget) and 0.0 < self.budget <= 1e3):
            raise MonitorError(f"budget {self.budget!r} is not a number of false alarms per hour in (0, 1000]")

    def describe(self) -> str:
        """One line for a run's title."""
        if self.detector == "preset":
            what = "the paper's rule at 5 sigma (preset)"
        else:
            what = (f"{'detector 1' if self.detector == 'glr' else 'the paper rule'} at {self.budget:g} false "
                    f"alarms per hour")
        return what + (", adaptive" if self.adapt else "")

    def estimators(self, cache_dir: Path | None = None, progress: bool = False) -> dict[str, dict[str, Any]]:
        """Axis -> the estimator's start values (over its axis preset) for this monitor."""
        out: dict[str, dict[str, Any]] = {}
        for a in AXES:
            if self.detector == "preset":
                out[a] = {"adapt": 1} if self.adapt else {}
                continue
            bc = calibration(a, self.budget, self.adapt, cache_dir, progress)
            out[a] = bc.glr_parameters() if self.detector == "glr" else bc.paper_parameters()
        return out


@lru_cache(maxsize=1)
def sources_digest() -> str:
    """SHA-256 over what a calibration comes from: the estimator's and the plant's packages (their Python
    and C), the detection code; a change of any makes a cached calibration stale (read once a process)."""
    import ballscrew_axis
    import collision_estimator

    from .. import detection

    files = []
    for pkg in (collision_estimator, ballscrew_axis, detection):
        root = Path(pkg.__file__).parent
        files += [(f"{root.name}/{f.relative_to(root)}", f) for f in sorted(root.rglob("*"))
                  if f.is_file() and f.suffix in (".py", ".c", ".h", ".csv") and "__pycache__" not in f.parts
                  and f != Path(__file__)]  # this module's part is its choices, below
    from ..machine.bench import AXIS_PRESET

    # and this module's choices: each axis's preset and seeds
    digest = hashlib.sha256(repr(sorted((a, AXIS_PRESET[a], CALIBRATION_SEED[a]) for a in AXES)).encode() + b"\0")
    for rel, f in files:
        digest.update(rel.encode() + b"\0" + f.read_bytes() + b"\0")
    return digest.hexdigest()


def _name(axis: str, budget: float, adapt: bool) -> str:
    return f"budget_{axis}_{budget:g}_{'adapt' if adapt else 'fixed'}.json"


def _current(path: Path, digest: str) -> bool:
    stamp = path.with_suffix(".sources")
    return path.is_file() and stamp.is_file() and stamp.read_text().strip() == digest


def calibrate_axis(axis: str, budget: float, adapt: bool, progress: bool = False):
    """A fresh calibration of machine axis ``axis`` (its preset, its seeds): a
    :class:`dobguard.detection.budget.BudgetCalibration`."""
    from .budget import calibrate_budget
    from ..machine.bench import AXIS_PRESET

    return calibrate_budget(AXIS_PRESET[axis], budget, seed=CALIBRATION_SEED[axis],
                            estimator={"adapt": 1} if adapt else {}, progress=progress)


def calibration(axis: str, budget: float = 1e-3, adapt: bool = False, cache_dir: Path | None = None,
                progress: bool = False):
    """Machine axis ``axis``'s calibration at ``budget``: the cached one where current, else the package's
    where current (copied into the cache), else calibrated now and cached.

    Returns
    -------
    dobguard.detection.budget.BudgetCalibration
    """
    from .budget import BudgetCalibration
    from ..fmi.builds import DIST

    if axis not in AXES:
        raise MonitorError(f"axis {axis!r} is not one of {', '.join(AXES)}")
    cache = Path(cache_dir) if cache_dir is not None else DIST / "monitor"
    name = _name(axis, budget, adapt)
    path, digest = cache / name, sources_digest()
    if not _current(path, digest):
        cache.mkdir(parents=True, exist_ok=True)
        # written beside and renamed into place (the file, then its stamp): two processes that calibrate at
        # once each write whole files, and a reader never meets half of one
        part = cache / f"{name}.{os.getpid()}.part"
        if _current(SHIPPED / name, digest):
            shutil.copyfile(SHIPPED / name, part)
        else:
            if progress:
                print(f"calibrating the {axis} axis's estimator at {budget:g} false alarms per hour"
                      f"{' (adaptive)' if adapt else ''} ...", flush=True)
            calibrate_axis(axis, budget, adapt).save(part)
        os.replace(part, path)
        part.write_text(digest + "\n")
        os.replace(part, path.with_suffix(".sources"))
    return BudgetCalibration.load(path)


def write_shipped(folder: Path = SHIPPED) -> list[Path]:
    """Calibrate every axis at :data:`SHIPPED_BUDGETS`, the adaptation off and on, into ``folder`` (the
    package's by default), each with its stamp."""
    folder.mkdir(parents=True, exist_ok=True)
    digest = sources_digest()
    out = []
    for budget in SHIPPED_BUDGETS:
        for adapt in (False, True):
            for a in AXES:
                path = calibrate_axis(a, budget, adapt, progress=True).save(folder / _name(a, budget, adapt))
                path.with_suffix(".sources").write_text(digest + "\n")
                out.append(path)
    return out


if __name__ == "__main__":  # python -m dobguard.detection.monitor: the shipped calibrations, anew
    for p in write_shipped():
        print(p)
