"""Answers from a what-if study's rows: aggregated tables with uncertainty, a sensitivity ranking,
and the detector settings' trade-off front.  Plain functions over the rows of
:func:`dobguard.studies.runner.read_results`; :mod:`dobguard.studies.report` draws and writes them.

- :func:`aggregate`: per level of a factor (or per quantile bin of a continuous one): runs,
  detections with a Wilson 95 % interval, latency median and quartiles over the detected runs
  and the number undetected, the predicted false alarms per hour.
- :func:`first_order_sensitivity`: the share of an output's variance explained by each factor
  alone, the correlation ratio ``Var(E[Y | X_i]) / Var(Y)`` estimated over bins of X_i.  For the
  designs a study draws (grid, random, Latin hypercube, Sobol': independent factors) it estimates
  Sobol's first-order index; total-order indices need a Saltelli design and are not computed.
- :func:`tradeoff`: each detector setting (k, consecutive, cutoff) with its predicted false
  alarms per hour and its detection rate, and whether it lies on the Pareto front (no other
  setting detects more with fewer false alarms).
"""

from __future__ import annotations

import math
from typing import Any, Iterable, Sequence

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
    """(label, membership test) per level of ``factor``: its values, or quantile bins when it takes
    more than ``max_levels`` values (a continuous factor of a random or space-filling design)."""
    values = np.array([r[factor] for r in rows], dtype=float)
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


#: What sets a point's false-alarm rate besides the plant: a mean over rows of several of these
#: settings is no rate of any (292/h at k = 4 and 2.9/h at k = 5 average to 147/h).
SETTINGS = DETECTOR + ("detector", "budget", "estimator_step")


def detector_settings(rows: Sequence[dict]) -> list[str]:
    """The detector settings that vary over ``rows``."""
    return [k for k in SETTINGS if rows and k in rows[0] and len({str(r[k]) for r in rows}) > 1]


def aggregate(rows: Sequence[dict], factor: str, **level_options) -> list[dict[str, Any]]:
    """Per level (or bin) of ``factor``: runs, detection rate with its Wilson interval, latency
    median and quartiles [s] over the detected runs, undetected runs, and the mean predicted false
    alarms per hour of each detector setting in the level (``false_alarms_by_setting``: (setting,
    mean) pairs; ``false_alarms_per_hour`` is the mean only where the level holds one setting, NaN
    where it holds several).  Rows without a collision (no ``detected`` value) count only for the
    false alarms."""
    ok = _ok(rows)
    if not ok:
        return []
    settings = [k for k in detector_settings(ok) if k != factor]
    x = np.array([r[factor] for r in ok], dtype=float)
    det = np.array([r.get("detected", math.nan) for r in ok], dtype=float)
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
        for i in np.flatnonzero(m):
            groups.setdefault(tuple((s, ok[i][s]) for s in settings), []).append(fa[i])
        by_setting = [(dict(key), float(np.nanmean(v)) if not np.all(np.isnan(v)) else math.nan)
                      for key, v in sorted(groups.items(), key=lambda kv: str(kv[0]))]
        single = by_setting[0][1] if len(by_setting) == 1 else math.nan
        out.append({"level": label, "runs": int(m.sum()), "collision_runs": n, "detected": k,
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
        x = np.array([r[f] for r in subset], dtype=float)
        between = 0.0
        for _, member in levels(subset, f, max_levels=bins, bins=bins):
            m = member(x)
            if m.any():
                between += m.sum() * (y[m].mean() - y.mean()) ** 2
        out[f] = float(between / y.size / total)
    return out


def sobol_indices(rows: Sequence[dict], factors: Sequence[str], output: str, resamples: int = 200,
                  seed: int = 0) -> dict[str, dict[str, float]]:
    """Sobol' first-order and total indices of ``output`` from a Saltelli design's rows.

    First order S_i = mean(f(B) (f(AB_i) - f(A))) / V (Saltelli 2010, with f centred on the mean of
    A and B), total T_i = mean((f(A) - f(AB_i))^2) / (2 V) (Jansen 1999), V the variance over A and B.  Base rows with a
    failed or NaN run in any of their blocks are left out.  The 95 % intervals are percentiles of
    a bootstrap over the base rows.  ``factors`` in the study's axis order (AB_i is column i).
    """
    ok = _ok(rows)
    table: dict[int, dict[str, float]] = {}
    for r in ok:
        y = r.get(output)
        table.setdefault(int(r["saltelli_index"]), {})[r["saltelli_block"]] = \
            math.nan if y is None else float(y)
    need = ["A", "B"] + [f"AB{i}" for i in range(len(factors))]
    full = [v for _, v in sorted(table.items()) if all(b in v and not math.isnan(v[b]) for b in need)]
    if len(full) < 4:
        return {f: {"first": math.nan, "total": math.nan, "first_low": math.nan, "first_high": math.nan,
                    "total_low": math.nan, "total_high": math.nan} for f in factors}
    fa = np.array([v["A"] for v in full])
    fb = np.array([v["B"] for v in full])
    fab = np.array([[v[f"AB{i}"] for i in range(len(factors))] for v in full])

    def estimate(idx):
        # centred on the mean of A and B: the same expectation, far less variance when the
        # output's mean is large against its spread
        mean = np.concatenate([fa[idx], fb[idx]]).mean()
        a, b, ab = fa[idx] - mean, fb[idx] - mean, fab[idx] - mean
        var = np.var(np.concatenate([a, b]))
        if var == 0:
            return np.full(len(factors), math.nan), np.full(len(factors), math.nan)
        return (np.mean(b[:, None] * (ab - a[:, None]), axis=0) / var,
                0.5 * np.mean((a[:, None] - ab) ** 2, axis=0) / var)

    first, total = estimate(np.arange(len(full)))
    rng = np.random.default_rng(seed)
    boot = [estimate(rng.integers(0, len(full), len(full))) for _ in range(resamples)]
    bf, bt = np.array([b[0] for b in boot]), np.array([b[1] for b in boot])
    out = {}
    for i, f in enumerate(factors):
        fl, fh = np.nanpercentile(bf[:, i], [2.5, 97.5])
        tl, th = np.nanpercentile(bt[:, i], [2.5, 97.5])
        out[f] = {"first": float(first[i]), "total": float(total[i]), "first_low": float(fl), "first_high": float(fh),
                  "total_low": float(tl), "total_high": float(th)}
    return out


def saltelli_factors(rows: Sequence[dict], candidates: Sequence[str]) -> list[str]:
    """The factors of a Saltelli design's rows in design order: AB_i differs from A in factor i."""
    by = {}
    for r in rows:
        by.setdefault(int(r["saltelli_index"]), {})[r["saltelli_block"]] = r
    order: dict[int, str] = {}
    for blocks in by.values():
        a = blocks.get("A")
        for name, r in blocks.items():
            if a is None or not name.startswith("AB"):
                continue
            diff = [c for c in candidates if r[c] != a[c]]
            if len(diff) == 1:
                order[int(name[2:])] = diff[0]
    return [order[i] for i in sorted(order)]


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
