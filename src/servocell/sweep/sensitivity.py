"""The sensitivity part of a sweep's summary: each numeric metric against the swept parameters.

The indices are SALib's (:mod:`servocell.sensitivity`), by the sweep's ``method``:

- ``monte-carlo``: first-order indices of the independent samples by RBD-FAST, with
  95 % bootstrap half-widths, and the standardized regression coefficients (SRC,
  written here: ``SRC_i^2`` is the share of variance a linear model gives parameter
  ``i``, meaningful when ``r2`` is near 1);
- ``sobol``: first-order and total indices of Saltelli's design with their 95 %
  half-widths; a base sample with a missing or non-finite run is left out whole (the
  number left out is written);
- ``morris``: ``mu*`` (with its half-width), ``mu`` and ``sigma`` of the elementary
  effects, per full quantile range of each parameter; whole trajectories likewise.

A metric that does not vary is ``"constant": true`` with no indices (``null``), never
an index of 1 or 0. ``unreliable`` lists the estimates whose 95 % interval is wider
than their value. Per metric (``summary.json``)::

    {"method": words, "design": "monte-carlo" | "sobol" | "morris", "n": runs used,
     "constant": bool, "ranking": [names], "unreliable": ["first zeta", ...],
     # monte-carlo: "first", "first_conf", "src", "r2", "harmonics"
     # sobol: "first", "first_conf", "total", "total_conf", "base_samples", "left_out"
     # morris: "mu_star", "mu_star_conf", "mu", "sigma", "trajectories", "left_out"}
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from servocell.errors import InputError
from servocell.sensitivity import (
    analyze_morris,
    analyze_sobol,
    first_order_from_samples,
    is_constant,
)

#: Fewest finite values of a metric for given-data indices (Monte Carlo).
MIN_SAMPLES = 10

_METHODS = {
    "monte-carlo": "first-order indices by RBD-FAST on the independent samples (SALib), 95 % "
    "bootstrap half-widths; SRC by linear regression on standardized values",
    "sobol": "first-order and total Sobol' indices of Saltelli's design (SALib: Saltelli "
    "2010, Jansen 1999), 95 % bootstrap half-widths",
    "morris": "Morris elementary effects (SALib): mu* per full quantile range of each "
    "parameter, 95 % bootstrap half-width; sigma shows interaction or non-linearity",
}


#: The indices each design writes per parameter (attributes of its SALib result).
_INDICES = {
    "monte-carlo": ("first", "first_conf"),
    "sobol": ("first", "first_conf", "total", "total_conf"),
    "morris": ("mu_star", "mu_star_conf", "mu", "sigma"),
}


def standardized_regression_coefficients(
    X: np.ndarray, y: np.ndarray
) -> tuple[np.ndarray, float] | None:
    """SRC of ``y`` on the columns of ``X``.

    Parameters
    ----------
    X : (N, k) ndarray
        Parameter values (any units).
    y : (N,) ndarray
        Metric values.

    Returns
    -------
    (src, r2) or None
        ``src`` (k,): ``b_i std(X_i) / std(y)``, 0 for a constant column; ``r2`` the
        coefficient of determination of the linear fit. None when ``y`` does not vary
        (no variance to share) or ``N < 3``.
    """
    X = np.asarray(X, dtype=float)
    y = np.asarray(y, dtype=float)
    if X.ndim != 2 or y.shape != (X.shape[0],):
        raise InputError("X, y", "arrays of shapes (N, k) and (N,)", f"{X.shape}, {y.shape}")
    if X.shape[0] < 3 or is_constant(y):
        return None
    sx, sy = X.std(axis=0), y.std()
    use = np.array([not is_constant(X[:, i]) for i in range(X.shape[1])])
    Z = (X[:, use] - X[:, use].mean(axis=0)) / sx[use]
    zy = (y - y.mean()) / sy
    coef, *_ = np.linalg.lstsq(Z, zy, rcond=None)
    src = np.zeros(X.shape[1])
    src[use] = coef
    resid = zy - Z @ coef
    r2 = float(1.0 - resid @ resid / (zy @ zy))
    return src, r2


def _json(v: Any) -> float | None:
    v = float(v)
    return v if math.isfinite(v) else None


def _by_name(names: list[str], index: Mapping[str, Any] | np.ndarray) -> dict[str, Any]:
    if isinstance(index, np.ndarray):
        return {p: _json(v) for p, v in zip(names, index, strict=True)}
    return {p: _json(index[p]) for p in names}


def _whole_groups(y: np.ndarray, samples: np.ndarray, runs: int, group: int) -> np.ndarray:
    """Rows (indices into ``y``) of the design groups whose every run is present and finite."""
    present = np.zeros(runs, dtype=bool)
    finite = np.isfinite(y)
    present[samples[finite]] = True
    whole = present.reshape(-1, group).all(axis=1)
    keep = np.repeat(whole, group)
    pos = np.full(runs, -1)
    pos[samples] = np.arange(samples.size)
    return pos[keep]


def _first_orders(cfg, names: list[str], X: np.ndarray, ys: dict[str, np.ndarray]) -> dict:
    """A Monte Carlo sweep's RBD-FAST result of each metric with enough finite values.

    One call per set of finite rows: the metrics of a call share its bootstrap
    resamples, as separate calls with the same seed would draw them.
    """
    groups: dict[bytes, list[str]] = {}
    for metric, y in ys.items():
        ok = np.isfinite(y)
        if ok.sum() >= MIN_SAMPLES:
            groups.setdefault(ok.tobytes(), []).append(metric)
    out = {}
    for metrics in groups.values():
        ok = np.isfinite(ys[metrics[0]])
        y = np.column_stack([ys[m][ok] for m in metrics])
        r = first_order_from_samples(names, X[ok], y, seed=cfg.seed)
        out.update({m: r.output(j) for j, m in enumerate(metrics)})
    return out


def _metric(cfg, specs, names: list[str], X: np.ndarray, y: np.ndarray, samples, first=None):
    """One metric's entry (None when too few values for the method).

    ``first`` is its :func:`_first_orders` result in a Monte Carlo sweep.
    """
    method = cfg.method
    out: dict[str, Any] = {"method": _METHODS[method], "design": method}
    if method == "monte-carlo":
        if first is None:
            return None
        ok = np.isfinite(y)
        r = first
        reg = standardized_regression_coefficients(X[ok], y[ok])
        src = np.full(len(names), np.nan) if reg is None else reg[0]
        out.update(
            src=_by_name(names, src), r2=None if reg is None else reg[1], harmonics=r.harmonics
        )
    else:
        from servocell.sweep.designs import design_of

        group = len(names) + (2 if method == "sobol" else 1)
        rows = _whole_groups(y, samples, cfg.runs, group)
        if rows.size < 2 * group:
            return None
        if method == "sobol":
            r = analyze_sobol(names, y[rows], seed=cfg.seed, field=f"metric of {cfg.name}")
        else:
            r = analyze_morris(design_of(cfg, specs), y[rows], rows=samples[rows], seed=cfg.seed)
        count = "base_samples" if method == "sobol" else "trajectories"
        out.update({count: r.n, "left_out": cfg.samples - r.n})
    out["n"] = r.n_runs if method != "monte-carlo" else r.n
    out.update({key: _by_name(names, getattr(r, key)) for key in _INDICES[method]})
    out["constant"] = bool(r.constant)
    out["ranking"] = [] if r.constant else r.ranking()
    out["unreliable"] = list(r.unreliable)
    if r.constant:  # the value it keeps, for the reader
        out["value"] = _json(y[np.isfinite(y)][0])
    return out


def sweep_sensitivity(cfg, scenario, columns: Mapping[str, np.ndarray]) -> dict[str, Any]:
    """The ``sensitivity`` table of a sweep's summary: metric -> entry (see the module)."""
    names = [p for p in sorted(cfg.parameters) if p in columns]
    if not names or "sample" not in columns:
        return {}
    X = np.column_stack([np.asarray(columns[p], dtype=float) for p in names])
    samples = np.asarray(columns["sample"], dtype=np.int64)
    ys = {
        metric: np.asarray(columns[metric], dtype=float)
        for metric in scenario.metric_names(cfg)
        if metric not in scenario.bool_metrics and metric in columns
    }
    first = _first_orders(cfg, names, X, ys) if cfg.method == "monte-carlo" else {}
    out: dict[str, Any] = {}
    for metric, y in ys.items():
        entry = _metric(cfg, scenario.parameters, names, X, y, samples, first.get(metric))
        if entry is not None:
            out[metric] = entry
    return out
