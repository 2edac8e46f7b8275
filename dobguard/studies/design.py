"""Study axes and designs, for both kinds of study (the bench's and the machine's).

An axis is declared once, in a table of :class:`Axis` (name, type, default, unit, what it is, which
values it accepts); the study files' check, the defaults, the report's units and the docs' tables are
read off it.  A study's ``[axes]`` give each axis a list of values, a linear range ``{start, stop,
num}`` or, for a sampled design, a range ``{min, max}``.

The **factors** of a design are the axes that take more than one value; an axis with one value is a
constant of the study, not a factor (a Saltelli design over it would spend runs on an index that is
zero by construction).  The designs:

- ``grid``: every combination of the listed levels;
- ``random``: ``samples`` points, each factor drawn uniformly (a range) or among its levels;
- ``lhs`` / ``sobol``: a Latin hypercube or a scrambled Sobol' sequence (``scipy.stats.qmc``) in the
  unit cube of the factors;
- ``saltelli``: Saltelli's design for Sobol' first-order and total indices (SALib's
  ``SALib.sample.sobol``, without second-order terms): ``samples`` base rows, ``samples * (d + 2)``
  runs for d factors;
- ``morris``: Morris' elementary-effects screening (SALib's ``SALib.sample.morris``): ``samples``
  trajectories of ``d + 1`` runs on a 4-level grid, a cheap first look at many axes.

Every point of a sampled design comes from a point ``u`` of the unit cube of the factors: a range is
scaled linearly (an integer axis rounded), a list of levels is cut into equal parts, so every level has
its share.  The Saltelli and Morris designs record, per run, its base row or trajectory
(``design_index``) and its place in it (``design_block``: ``A``, ``B`` or ``AB:<factor>`` for Saltelli;
for Morris the step and the factor it moves, ``2:feed_rate``, ``0:start`` for a trajectory's first
point), so an analysis pairs runs by the factor's *name*, never by a column position that a constant
axis could shift.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import re
from dataclasses import dataclass
from typing import Any, Callable, Mapping, Sequence

import numpy as np


class StudyError(ValueError):
    """A study specification is wrong; raised before any point runs."""


#: The designs a study may ask for.
MODES = ("grid", "random", "lhs", "sobol", "saltelli", "morris")
#: Designs from a unit-cube sample (``samples`` needed, ranges ``{min, max}`` allowed).
SAMPLED = ("random", "lhs", "sobol", "saltelli", "morris")
#: Levels of the Morris grid (SALib's default, p = 4: steps of 2/3).
MORRIS_LEVELS = 4
#: Study names: a plain file name (the results go to ``dist/studies/NAME.csv``).
NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,99}")


@dataclass(frozen=True)
class Axis:
    """One axis a study may sweep.

    Attributes
    ----------
    name : str
    type : type
        ``float``, ``int``, ``bool`` or ``str``.
    default : object
        Its value where a study does not sweep it.
    unit : str
        The unit of its values in the study file (``""``: none).
    description : str
        What it is (the docs' table).
    check : callable, optional
        ``check(value) -> str | None``: why a value is refused (None: accepted), after the type's check.
    report_unit, report_scale : str, float
        How a report writes its levels: ``value * report_scale`` in ``report_unit`` (default: as given).
    choices : tuple, optional
        The values a ``str`` axis accepts (a callable giving them, where they come from elsewhere).
    decimals : int, optional
        A float value rounded to this many decimals (a range's ``-0.003``, not ``-0.0030000000000000005``).
    """

    name: str
    type: type
    default: Any
    unit: str
    description: str
    check: Callable[[Any], str | None] | None = None
    report_unit: str | None = None
    report_scale: float = 1.0
    choices: Any = None
    decimals: int | None = None

    def allowed(self) -> tuple | None:
        """The values a ``str`` axis accepts, or None (any)."""
        return tuple(self.choices()) if callable(self.choices) else self.choices

    def coerce(self, value: Any) -> Any:
        """``value`` as this axis' type, checked.

        Raises
        ------
        StudyError
            Naming the axis and the value, and what it accepts.
        """
        where = f"axis '{self.name}'"
        if self.type is bool:
            if not isinstance(value, bool):
                raise StudyError(f"{where}: {value!r} is not true/false")
            return value
        if self.type is str:
            if not isinstance(value, str):
                raise StudyError(f"{where}: {value!r} is not a string")
            allowed = self.allowed()
            if allowed is not None and value not in allowed:
                raise StudyError(f"{where}: {value!r} is not one of {', '.join(map(repr, allowed))}")
            why = self.check(value) if self.check is not None else None
            if why:
                raise StudyError(f"{where}: {why}")
            return value
        if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
            raise StudyError(f"{where}: {value!r} is not a number")
        if not math.isfinite(float(value)):
            raise StudyError(f"{where}: {value!r} is not finite")
        if self.type is int:
            if float(value) != int(value):
                raise StudyError(f"{where}: {value!r} is not an integer")
            value = int(value)
        else:
            value = float(value) if self.decimals is None else round(float(value), self.decimals)
        if self.check is not None:
            why = self.check(value)
            if why:
                raise StudyError(f"{where}: {value!r} {why}")
        return value

    @property
    def heading(self) -> str:
        """``name [unit]`` as a report writes it."""
        unit = self.report_unit if self.report_unit is not None else self.unit
        return f"{self.name} [{unit}]" if unit else self.name


def described(check: Callable[[Any], str | None], text: str) -> Callable[[Any], str | None]:
    """``check`` with the text the docs' table gives for what it accepts."""
    check.text = text
    return check


def above(lo: float, inclusive: bool = False, what: str = "") -> Callable[[float], str | None]:
    """A check: the value is > ``lo`` (>= with ``inclusive``)."""
    def check(v):
        ok = v >= lo if inclusive else v > lo
        return None if ok else f"is not {'>=' if inclusive else '>'} {lo:g}{what}"
    return described(check, f"{'>=' if inclusive else '>'} {lo:g}")


def within(lo: float, hi: float, what: str = "") -> Callable[[float], str | None]:
    """A check: lo < value <= hi."""
    def check(v):
        return None if lo < v <= hi else f"is not in ({lo:g}, {hi:g}]{what}"
    return described(check, f"({lo:g}, {hi:.4g}]")


def table_markdown(table: Sequence[Axis]) -> str:
    """The axes as a Markdown table (the docs carry it): name, the values it accepts and their unit,
    its default (where the study does not sweep it), what it is."""
    lines = ["| axis | accepts | default | what it is |", "|---|---|---|---|"]
    for a in table:
        allowed = a.allowed()
        if allowed:
            kind = ", ".join(f"`{c}`" for c in allowed)
        else:
            kind = {bool: "true / false", int: "whole number", float: "number", str: "text"}[a.type]
            text = getattr(a.check, "text", None)
            if text:
                kind += f" {text}"
        unit = f" [{a.unit}]" if a.unit else ""
        if a.default is None:
            default = "not set"
        elif isinstance(a.default, float):
            default = f"`{a.default:.6g}`"
        else:
            default = f"`{json.dumps(a.default)}`"
        lines.append(f"| `{a.name}` | {kind}{unit} | {default} | {a.description} |")
    return "\n".join(lines)


# ------------------------------------------------------------------ the axes of a study file
def axis_values(name: str, spec: Any, axis: Axis, mode: str) -> list | dict:
    """The checked values of one axis as a study file gives them: a list (of levels) or, in a sampled
    design, a range ``{"min": .., "max": ..}``.

    Raises
    ------
    StudyError
        Naming the axis and what is wrong.
    """
    if isinstance(spec, dict):
        keys = set(spec)
        if keys == {"min", "max"}:
            if mode not in SAMPLED:
                raise StudyError(f"axis '{name}': {{min, max}} needs a sampled mode ({', '.join(SAMPLED)}), "
                                 f"not {mode}")
            if axis.type not in (int, float):
                raise StudyError(f"axis '{name}': a {{min, max}} range needs a numeric axis")
            lo, hi = axis.coerce(spec["min"]), axis.coerce(spec["max"])
            if not lo < hi:
                raise StudyError(f"axis '{name}': empty range min {lo!r} >= max {hi!r}")
            return {"min": lo, "max": hi}
        if keys != {"start", "stop", "num"}:
            raise StudyError(f"axis '{name}': a range is {{start, stop, num}} or {{min, max}}, got {sorted(keys)}")
        num = spec["num"]
        if isinstance(num, bool) or not isinstance(num, int) or num < 1:
            raise StudyError(f"axis '{name}': num must be a whole number >= 1, got {num!r}")
        start, stop = (axis.coerce(spec[k]) if axis.type in (int, float) else spec[k] for k in ("start", "stop"))
        if axis.type not in (int, float):
            raise StudyError(f"axis '{name}': a {{start, stop, num}} range needs a numeric axis")
        spec = [float(v) for v in np.linspace(start, stop, num)]
    if not isinstance(spec, list):
        raise StudyError(f"axis '{name}': give a list of values ([{spec!r}] for one) or a range {{start, stop, num}}, "
                         f"got {spec!r}")
    if not spec:
        raise StudyError(f"axis '{name}': empty list of values")
    values = [axis.coerce(v) for v in spec]
    if len(set(map(repr, values))) < len(values):
        raise StudyError(f"axis '{name}': a value is listed twice ({values!r})")
    return values


def is_factor(values: list | dict) -> bool:
    """An axis a design varies: a range, or more than one level."""
    return isinstance(values, dict) or len(values) > 1


def from_unit(axis: Axis, values: list | dict, u: float) -> Any:
    """The value of an axis at the unit coordinate ``u`` in [0, 1]: a range scaled (an integer axis
    rounded), a list of levels cut into equal parts."""
    if isinstance(values, dict):
        x = values["min"] + u * (values["max"] - values["min"])
        return int(round(x)) if axis.type is int else float(x)
    return values[min(int(u * len(values)), len(values) - 1)]


def to_unit(axis: Axis, values: list | dict, value: Any) -> float:
    """The unit coordinate of a value (the inverse of :func:`from_unit`; a level at its part's
    lower edge, where the Morris grid puts it)."""
    if isinstance(values, dict):
        return (float(value) - values["min"]) / (values["max"] - values["min"])
    return values.index(value) / len(values)


def design(axes: Mapping[str, list | dict], table: Mapping[str, Axis], mode: str, samples: int = 0,
           seed: int = 0) -> list[tuple[dict, dict]]:
    """The points of a design over checked ``axes`` (as :func:`axis_values` gives them): per run, the
    factors' and constants' values, and its design record (``design_index``, ``design_block``; empty for
    the designs that need none).

    Raises
    ------
    StudyError
        A design that needs factors has none, or too few samples.
    """
    names = list(axes)
    factors = [n for n in names if is_factor(axes[n])]
    constants = {n: axes[n][0] for n in names if not is_factor(axes[n])}
    if mode == "grid":
        lists = [axes[n] for n in factors]
        return [({**constants, **dict(zip(factors, combo))}, {}) for combo in itertools.product(*lists)]
    if samples < 1:
        raise StudyError(f"a {mode} study needs samples >= 1")
    if not factors:
        raise StudyError(f"a {mode} study needs at least one axis with more than one value (a factor); "
                         f"every axis has one value")
    d = len(factors)

    def point(u_row) -> dict:
        return {**constants, **{n: from_unit(table[n], axes[n], float(u)) for n, u in zip(factors, u_row)}}

    if mode == "random":
        rng = np.random.default_rng(seed)
        out = []
        for _ in range(samples):
            p = dict(constants)
            for n in names:  # drawn in the file's order, every axis (today's designs: the same draws)
                v = axes[n]
                if isinstance(v, dict):
                    x = rng.uniform(v["min"], v["max"])
                    p[n] = int(round(x)) if table[n].type is int else float(x)
                else:
                    p[n] = v[int(rng.integers(len(v)))]
            out.append((p, {}))
        return out
    import warnings

    from scipy.stats import qmc

    if mode in ("lhs", "sobol"):
        if mode == "lhs":
            u = qmc.LatinHypercube(d=d, seed=seed).random(samples)
        else:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", UserWarning)  # balance needs a power of 2; said in the docs
                u = qmc.Sobol(d=d, scramble=True, seed=seed).random(samples)
        return [(point(row), {}) for row in u]
    problem = {"num_vars": d, "names": factors, "bounds": [[0.0, 1.0]] * d}
    if mode == "saltelli":
        from SALib.sample import sobol as sobol_sample

        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # a base size not a power of 2: said in the docs
            u = sobol_sample.sample(problem, samples, calc_second_order=False, scramble=True, seed=seed)
        blocks = ["A"] + [f"AB:{f}" for f in factors] + ["B"]  # SALib's order of a base row's runs
        return [(point(row), {"design_index": i // (d + 2), "design_block": blocks[i % (d + 2)]})
                for i, row in enumerate(u)]
    if mode == "morris":
        from SALib.sample import morris as morris_sample

        u = morris_sample.sample(problem, samples, num_levels=MORRIS_LEVELS, seed=seed)
        out = []
        for i, row in enumerate(u):
            j, step = divmod(i, d + 1)
            if step == 0:
                block = "0:start"
            else:
                moved = [f for f, a, b in zip(factors, u[i - 1], row) if a != b]
                block = f"{step}:{moved[0]}"
            out.append((point(row), {"design_index": j, "design_block": block}))
        return out
    raise StudyError(f"mode must be one of {', '.join(map(repr, MODES))}, got {mode!r}")


def digest(data: Mapping[str, Any]) -> str:
    """A stable 16-hex digest of a study's defining content (what its results depend on)."""
    text = json.dumps(data, sort_keys=True, separators=(",", ":"), default=repr)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def point_id(point: Mapping[str, Any], duration: float) -> str:
    """Stable id of a point (its axis values and duration): what resume compares."""
    key = json.dumps({k: point[k] for k in sorted(point) if k != "id"} | {"_duration": duration}, sort_keys=True)
    return hashlib.sha1(key.encode()).hexdigest()[:16]


def check_name(name: Any) -> str:
    """A study's name as a plain file name.

    Raises
    ------
    StudyError
        A name with a folder in it, or other than letters, digits, ``_``, ``-`` and ``.``.
    """
    if not isinstance(name, str) or not NAME.fullmatch(name) or ".." in name:
        raise StudyError(f"[study] name {name!r} is not a plain file name (letters, digits, '_', '-', '.', no "
                         f"folder): the results go to dist/studies/NAME.csv")
    return name
