"""Answers from a what-if study's rows: aggregated tables with uncertainty, a sensitivity ranking,
and the detector settings' trade-off front.  Plain functions over the rows of
:func:`dobguard.studies.runner.read_results`; :mod:`dobguard.studies.report` draws and writes them.

- :func:`aggregate`: per level of a factor (or per quantile bin of a continuous one): runs,
  detections with a Wilson 95 % interval, latency median and quartiles over the detected runs
  and the number undetected, the predicted false alarms per hour.
- :func:`first_order_sensitivity`: the share of an output's variance explained by each factor
  alone, the correlation ratio ``Var(E[Y | X_i]) / Var(Y)`` estimated over bins of X_i.  For the
  designs a study draws (grid, random, Latin hypercube, Sobol': independent factors) it estimates
  Sobol's first-order index (SALib's estimators need their own designs).
- :func:`sobol_analysis`: Sobol' first-order and total indices with bootstrap intervals from a
  Saltelli design, by SALib (``SALib.analyze.sobol``); :func:`morris_analysis`: Morris screening
  (``SALib.analyze.morris``); :func:`too_small`: where a design is too small for its intervals.
- :func:`tradeoff`: each detector setting (k, consecutive, cutoff) with its predicted false
  alarms per hour and its detection rate, and whether it lies on the Pareto front (no other
  setting detects more with fewer false alarms).
"""

from __future__ import annotations

import math
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

#: Factors whose values set the detector (the trade-off's settings).
DETECTOR = ("k", "consecutive", "cutoff")


def wilson_interval(successes: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (95 % by default); (nan, nan) for n = 0."""
    if n == 0:
        return math.nan, math.nan
    p = successes / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    # the interval holds p exactly (rounding could leave 1 - 1e-16 above a rate of 1)
    return max(0.0, min(p, centre - half)), min(1.0, max(p, centre + half))


def _ok(rows: Iterable[dict]) -> list[dict]:
    return [r for r in rows if not r.get("error")]


def levels(rows: Sequence[dict], factor: str, max_levels: int = 8, bins: int = 5) -> list[tuple[str, Any]]:
    """(label, membership test) per level of ``factor``: its values (text ones too: a detector's name),
    or quantile bins when a numeric factor takes more than ``max_levels`` values (a continuous factor
    of a random or space-filling design).  The test takes the factor's column as an array."""
    raw = [r[factor] for r in rows]
    if any(isinstance(v, str) for v in raw):
        return [(str(v), (lambda x, v=v: np.asarray(x) == v)) for v in sorted({str(v) for v in raw})]
    values = np.array(raw, dtype=float)
    uniq = np.unique(values)
    if uniq.size <= max_levels:
        return [(f"{v:g}", (lambda x, v=v: x == v)) for v in uniq]
    edges = np.unique(np.quantile(values, np.linspace(0, 1, bins + 1)))
    out = []
    for i in range(edges.size - 1):
        lo, hi = edges[i], edges[i + 1]
        last = i == edges.size - 2
        out.append((f"[{lo:.4g}, {hi:.4g}{']' if last else ')'}",
                    (lambda x, lo=lo, hi=hi, last=last: (x >= lo) & ((x <= hi) if last else (x < hi)))))
    return out


def column(rows: Sequence[dict], factor: str) -> np.ndarray:
    """A factor's column as an array: text (object) for a text factor, else float."""
    raw = [r[factor] for r in rows]
    if any(isinstance(v, str) for v in raw):
        return np.array([str(v) for v in raw], dtype=object)
    return np.array(raw, dtype=float)


#: What sets a point's false-alarm rate besides the plant: a mean over rows of several of these
#: settings is no rate of any (292/h at k = 4 and 2.9/h at k = 5 average to 147/h).
SETTINGS = DETECTOR + ("detector", "budget", "estimator_step", "axis", "adapt")


def detector_settings(rows: Sequence[dict]) -> list[str]:
    """The detector settings that vary over ``rows``."""
    return [k for k in SETTINGS if rows and k in rows[0] and len({str(r[k]) for r in rows}) > 1]


def aggregate(rows: Sequence[dict], factor: str, **level_options) -> list[dict[str, Any]]:
    """Per level (or bin) of ``factor``: runs, detection rate with its Wilson interval, latency
    median and quartiles [s] over the detected runs, undetected runs, and the mean predicted false
    alarms per hour of each detector setting in the level (``false_alarms_by_setting``: (setting,
    mean) pairs; ``false_alarms_per_hour`` is the mean only where the level holds one setting, NaN
    where it holds several), and the runs that raised an alarm before their contact (or, without one,
    at all: ``alarms``, with its Wilson interval ``alarms_low``, ``alarms_high``; the measured false
    alarms).  Rows without a collision (no ``detected`` value) count only for the false alarms."""
    ok = _ok(rows)
    if not ok:
        return []
    settings = [k for k in detector_settings(ok) if k != factor]
    x = column(ok, factor)
    det = np.array([r.get("detected", math.nan) for r in ok], dtype=float)
    alarm = np.array([r.get("false_alarm", math.nan) for r in ok], dtype=float)
    lat = np.array([r.get("latency", math.nan) for r in ok], dtype=float)
    fa = np.array([r.get("false_alarms_per_hour", math.nan) for r in ok], dtype=float)
    out = []
    for label, member in levels(ok, factor, **level_options):
        m = member(x)
        has = m & ~np.isnan(det)
        n, k = int(has.sum()), int(np.nansum(det[has]))
        lo, hi = wilson_interval(k, n)
        lats = lat[has & (det == 1.0)]
        q = np.quantile(lats, [0.25, 0.5, 0.75]) if lats.size else [math.nan] * 3
        groups: dict[tuple, list[float]] = {}
        for i in np.flatnonzero(m & ~np.isnan(fa)):  # (a study that kept no prediction: none)
            groups.setdefault(tuple((s, ok[i][s]) for s in settings), []).append(fa[i])
        by_setting = [(dict(key), float(np.nanmean(v)) if not np.all(np.isnan(v)) else math.nan)
                      for key, v in sorted(groups.items(), key=lambda kv: str(kv[0]))]
        single = by_setting[0][1] if len(by_setting) == 1 else math.nan  # (none: NaN as well)
        scored = m & ~np.isnan(alarm)
        n_alarm, k_alarm = int(scored.sum()), int(np.nansum(alarm[scored]))
        a_lo, a_hi = wilson_interval(k_alarm, n_alarm)
        out.append({"level": label, "runs": int(m.sum()), "collision_runs": n, "detected": k,
                    "alarm_runs": n_alarm, "alarms": k_alarm, "alarms_low": a_lo, "alarms_high": a_hi,
                    "rate": k / n if n else math.nan, "rate_low": lo, "rate_high": hi,
                    "latency_q1": float(q[0]), "latency_median": float(q[1]), "latency_q3": float(q[2]),
                    "undetected": n - k, "false_alarms_per_hour": single, "false_alarms_by_setting": by_setting})
    return out


def first_order_sensitivity(rows: Sequence[dict], factors: Sequence[str], output: str,
                            bins: int = 8) -> dict[str, float]:
    """The correlation ratio of ``output`` on each factor (see the module docstring), in [0, 1].

    Each factor is cut into its levels or ``bins`` quantile bins; the estimate is the variance of
    the bin means (weighted by their counts) over the total variance.  NaN outputs are left out
    (e.g. the latency of undetected runs).
    """
    ok = _ok(rows)
    y_all = np.array([r.get(output, math.nan) for r in ok], dtype=float)
    keep = ~np.isnan(y_all)
    y = y_all[keep]
    out = {}
    if y.size < 2 or np.var(y) == 0:
        return {f: math.nan for f in factors}
    total = float(np.var(y))
    subset = [r for r, k in zip(ok, keep) if k]
    for f in factors:
        x = column(subset, f)
        between = 0.0
        for _, member in levels(subset, f, max_levels=bins, bins=bins):
            m = member(x)
            if m.any():
                between += m.sum() * (y[m].mean() - y.mean()) ** 2
        out[f] = float(between / y.size / total)
    return out


#: A Sobol' index's interval [index - conf, index + conf] (SALib's bootstrap, 95 %).
CONFIDENCE = 0.95


def sobol_analysis(rows: Sequence[dict], output: str, factors: Sequence[str] | None = None,
                   resamples: int = 200, seed: int = 1) -> dict[str, Any]:
    """Sobol' first-order and total indices of ``output`` from a Saltelli design's rows, by SALib
    (``SALib.analyze.sobol``, Saltelli 2010 and Jansen 1999 estimators, bootstrap intervals).

    The runs are paired by their design record (``design_index``: the base row; ``design_block``:
    ``A``, ``B``, ``AB:<factor>``), so each index belongs to the factor named in its block, whatever
    the rows' order.  ``factors``: the design's factors (default: those its blocks name, in the order
    the rows first name them).  Base rows with a failed or NaN run in any block are left out (the
    latency of an undetected run).

    Returns
    -------
    dict
        ``factors`` (the design's, in its order), ``base_rows`` (complete ones used), ``constant``
        (the output has no variance: no indices), and per factor ``first``, ``first_conf``, ``total``,
        ``total_conf`` (the interval's half-width at :data:`CONFIDENCE`).
    """
    import warnings

    ok = _ok(rows)
    table: dict[int, dict[str, float]] = {}
    order: list[str] = []
    for r in ok:
        block = r.get("design_block")
        if not isinstance(block, str) or r.get("design_index") is None:
            continue
        if block.startswith("AB:") and block[3:] not in order:
            order.append(block[3:])
        y = r.get(output)
        table.setdefault(int(r["design_index"]), {})[block] = math.nan if y is None else float(y)
    names = list(factors) if factors is not None else order
    need = ["A"] + [f"AB:{f}" for f in names] + ["B"]
    full = [v for _, v in sorted(table.items()) if all(b in v and not math.isnan(v[b]) for b in need)]
    out: dict[str, Any] = {"factors": names, "base_rows": len(full), "constant": False}
    nan = {"first": math.nan, "first_conf": math.nan, "total": math.nan, "total_conf": math.nan}
    if len(full) < 2:
        return {**out, **{f: dict(nan) for f in names}}
    y = np.array([[v[b] for b in need] for v in full]).ravel()  # SALib's order: A, AB_1..AB_d, B per row
    if np.ptp(y) == 0.0:
        return {**out, "constant": True, **{f: dict(nan) for f in names}}
    from SALib.analyze import sobol

    problem = {"num_vars": len(names), "names": names, "bounds": [[0.0, 1.0]] * len(names)}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # a bootstrap resample of a 0/1 output with no variance
        s = sobol.analyze(problem, y, calc_second_order=False, num_resamples=resamples, conf_level=CONFIDENCE,
                          seed=seed)
    for i, f in enumerate(names):
        out[f] = {"first": float(s["S1"][i]), "first_conf": float(s["S1_conf"][i]), "total": float(s["ST"][i]),
                  "total_conf": float(s["ST_conf"][i])}
    return out


def morris_analysis(rows: Sequence[dict], output: str, axes: Mapping[str, Any], table: Mapping[str, Any],
                    resamples: int = 200, seed: int = 1) -> dict[str, Any]:
    """Morris screening of ``output`` from a Morris design's rows, by SALib (``SALib.analyze.morris``):
    per factor mu* (the mean absolute elementary effect, in the output's units per unit of the factor's
    range), its bootstrap interval, and sigma (the effects' spread: interactions or non-linearity).

    ``axes``: the study's checked axes (the record beside its results), to put each run back in the
    design's unit cube; ``table``: the axes' declarations.  Trajectories with a failed or NaN run are
    left out.
    """
    from .design import MORRIS_LEVELS, is_factor, to_unit

    factors = [n for n, v in axes.items() if is_factor(v)]
    ok = _ok(rows)
    trajectories: dict[int, list[dict]] = {}  # runs of one trajectory, put back in their order below
    for r in ok:
        if r.get("design_index") is not None and isinstance(r.get("design_block"), str):
            trajectories.setdefault(int(r["design_index"]), []).append(r)
    x, y = [], []
    d = len(factors)
    for _, runs in sorted(trajectories.items()):
        if len(runs) != d + 1 or any(r.get(output) is None or math.isnan(float(r[output])) for r in runs):
            continue
        runs = sorted(runs, key=lambda r: int(str(r["design_block"]).split(":")[0]))
        x += [[to_unit(table[f], axes[f], r[f]) for f in factors] for r in runs]
        y += [float(r[output]) for r in runs]
    out: dict[str, Any] = {"factors": factors, "trajectories": len(y) // (d + 1) if d else 0, "constant": False}
    nan = {"mu_star": math.nan, "mu_star_conf": math.nan, "sigma": math.nan}
    if out["trajectories"] < 2:
        return {**out, **{f: dict(nan) for f in factors}}
    if np.ptp(y) == 0.0:
        return {**out, "constant": True, **{f: dict(nan) for f in factors}}
    from SALib.analyze import morris

    problem = {"num_vars": d, "names": factors, "bounds": [[0.0, 1.0]] * d}
    s = morris.analyze(problem, np.array(x), np.array(y), num_resamples=resamples, conf_level=CONFIDENCE,
                       num_levels=MORRIS_LEVELS, seed=seed)
    for i, f in enumerate(factors):
        out[f] = {"mu_star": float(s["mu_star"][i]), "mu_star_conf": float(s["mu_star_conf"][i]),
                  "sigma": float(s["sigma"][i])}
    return out


def too_small(result: Mapping[str, Any], kind: str = "sobol") -> list[str]:
    """Why a design is too small for its intervals, per factor: an index outside [0, 1] beyond its
    interval, or an interval wider than the index itself (for the factors whose index is not near
    zero).  Empty where the intervals can be read."""
    notes = []
    for f in result.get("factors", []):
        s = result.get(f, {})
        if kind == "morris":
            m, c = s.get("mu_star", math.nan), s.get("mu_star_conf", math.nan)
            if not math.isnan(m) and m > 0 and 2 * c > m:
                notes.append(f"{f}: mu* {m:.3g} with an interval {2 * c:.3g} wide")
            continue
        for which in ("first", "total"):
            v, c = s.get(which, math.nan), s.get(f"{which}_conf", math.nan)
            if math.isnan(v):
                continue
            if v > 1.0 + c or v < -c:
                notes.append(f"{f}: {which}-order index {v:.2f} (+- {c:.2f}) outside [0, 1]")
            elif abs(v) >= 0.05 and 2 * c > abs(v):
                notes.append(f"{f}: {which}-order index {v:.2f} with an interval {2 * c:.2f} wide")
    return notes


def tradeoff(rows: Sequence[dict], settings: Sequence[str] = DETECTOR) -> list[dict[str, Any]]:
    """Each detector setting present in the rows: predicted false alarms per hour (mean), detection
    rate with its Wilson interval over the collision runs, and ``pareto`` (not dominated: no other
    setting has at least the rate with at most the false alarms, and is better in one)."""
    ok = _ok(rows)
    keys = [s for s in settings if ok and s in ok[0]]
    groups: dict[tuple, list[dict]] = {}
    for r in ok:
        groups.setdefault(tuple(r[k] for k in keys), []).append(r)
    out = []
    for key, grp in sorted(groups.items()):
        det = [r["detected"] for r in grp if r.get("detected") is not None and not math.isnan(float(r["detected"]))]
        n, k = len(det), int(sum(det))
        lo, hi = wilson_interval(k, n)
        fa = float(np.nanmean([r["false_alarms_per_hour"] for r in grp]))
        out.append({**dict(zip(keys, key)), "false_alarms_per_hour": fa, "collision_runs": n, "detected": k,
                    "rate": k / n if n else math.nan, "rate_low": lo, "rate_high": hi})
    for a in out:
        a["pareto"] = not any((b["rate"] >= a["rate"] and b["false_alarms_per_hour"] <= a["false_alarms_per_hour"]
                               and (b["rate"] > a["rate"] or b["false_alarms_per_hour"] < a["false_alarms_per_hour"]))
                              for b in out if b is not a and not math.isnan(b["rate"])) and not math.isnan(a["rate"])
    return out


def logistic_fit(rows: Sequence[dict], factors: Sequence[str], output: str = "detected") -> dict[str, Any]:
    """Maximum-likelihood logistic regression of a 0/1 output on ``factors`` (standardized inside).

    Returns the coefficients on the original scale (``intercept`` and one per factor), their
    covariance (inverse of the observed information), and ``predict(X) -> (p, low, high)``: the
    probability with a 95 % band from the delta method on the linear predictor.  Rows without the
    output (no collision, or failed) are left out.
    """
    from scipy.optimize import minimize

    ok = [r for r in _ok(rows) if r.get(output) is not None and not math.isnan(float(r[output]))]
    x = np.array([[float(r[f]) for f in factors] for r in ok])
    y = np.array([float(r[output]) for r in ok])
    mu, sd = x.mean(axis=0), x.std(axis=0)
    sd[sd == 0] = 1.0
    z = np.column_stack([np.ones(len(y)), (x - mu) / sd])

    def nll(beta):
        eta = z @ beta
        return float(np.sum(np.logaddexp(0.0, eta) - y * eta))

    def grad(beta):
        p = 1.0 / (1.0 + np.exp(-(z @ beta)))
        return z.T @ (p - y)

    # a weak ridge keeps a separable design (every run detected above a size) finite
    ridge = 1e-3
    res = minimize(lambda b: nll(b) + 0.5 * ridge * b[1:] @ b[1:], np.zeros(z.shape[1]),
                   jac=lambda b: grad(b) + ridge * np.r_[0.0, b[1:]], method="BFGS")
    beta = res.x
    p = 1.0 / (1.0 + np.exp(-(z @ beta)))
    info = (z * (p * (1 - p))[:, None]).T @ z + ridge * np.diag(np.r_[0.0, np.ones(len(factors))])
    cov_z = np.linalg.inv(info)

    def predict(xnew):
        xnew = np.atleast_2d(np.asarray(xnew, dtype=float))
        zn = np.column_stack([np.ones(len(xnew)), (xnew - mu) / sd])
        eta = zn @ beta
        se = np.sqrt(np.einsum("ij,jk,ik->i", zn, cov_z, zn))
        f = lambda e: 1.0 / (1.0 + np.exp(-e))  # noqa: E731
        return f(eta), f(eta - 1.959963984540054 * se), f(eta + 1.959963984540054 * se)

    slopes = beta[1:] / sd
    return {"intercept": float(beta[0] - np.sum(beta[1:] * mu / sd)),
            **{f: float(s) for f, s in zip(factors, slopes)}, "runs": len(y), "predict": predict,
            "converged": bool(res.success)}
