"""Sensitivity of a sweep's metrics to its uncertain parameters.

Three estimators, all written here:

- :func:`standardized_regression_coefficients` (SRC): the linear-regression slopes
  of the standardized metric on the standardized parameters; ``SRC_i^2`` is the
  share of variance a linear model assigns to parameter ``i`` (meaningful when
  ``r2`` is near 1).
- :func:`first_order_indices_given_data`: variance-based first-order indices
  ``S_i = Var(E[Y | X_i]) / Var(Y)`` estimated from plain Monte Carlo samples by
  the correlation ratio over equal-count bins of ``X_i`` (with the degrees-of-freedom
  correction of the adjusted R^2). This is what a sweep's independent samples allow.
- :func:`sobol_indices`: first-order (Saltelli 2010) and total (Jansen 1999)
  indices from the A/B/AB_i design, for a function one can call on designed points.

All three are checked on the Ishigami function (``S1 = 0.3139``, ``S2 = 0.4424``,
``S3 = 0`` for a = 7, b = 0.1).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from servocell.errors import InputError


def ishigami(x: np.ndarray, a: float = 7.0, b: float = 0.1) -> np.ndarray:
    """Ishigami function ``sin x1 + a sin^2 x2 + b x3^4 sin x1``, x (N, 3) -> (N,)."""
    x = np.asarray(x, dtype=float)
    return np.sin(x[:, 0]) + a * np.sin(x[:, 1]) ** 2 + b * x[:, 2] ** 4 * np.sin(x[:, 0])


def ishigami_indices(a: float = 7.0, b: float = 0.1) -> tuple[np.ndarray, np.ndarray]:
    """Analytical first-order and total indices of :func:`ishigami`, each (3,)."""
    pi = np.pi
    v1 = 0.5 * (1 + b * pi**4 / 5) ** 2
    v2 = a**2 / 8
    v13 = b**2 * pi**8 * (1 / 18 - 1 / 50)
    v = v1 + v2 + v13
    first = np.array([v1, v2, 0.0]) / v
    total = np.array([v1 + v13, v2, v13]) / v
    return first, total


def _check_xy(X: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    X = np.asarray(X, dtype=float)
    y = np.asarray(y, dtype=float)
    if X.ndim != 2 or y.shape != (X.shape[0],):
        raise InputError("X, y", "arrays of shapes (N, k) and (N,)", f"{X.shape}, {y.shape}")
    return X, y


def standardized_regression_coefficients(X: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, float]:
    """SRC of ``y`` on the columns of ``X``.

    Parameters
    ----------
    X : (N, k) ndarray
        Parameter values (any units).
    y : (N,) ndarray
        Metric values.

    Returns
    -------
    src : (k,) ndarray
        ``b_i std(X_i) / std(y)``; 0 for a constant column.
    r2 : float
        Coefficient of determination of the linear fit.
    """
    X, y = _check_xy(X, y)
    sx, sy = X.std(axis=0), y.std()
    if X.shape[0] < 3 or sy == 0.0:
        return np.zeros(X.shape[1]), 0.0
    use = sx > 0
    Z = (X[:, use] - X[:, use].mean(axis=0)) / sx[use]
    zy = (y - y.mean()) / sy
    coef, *_ = np.linalg.lstsq(Z, zy, rcond=None)
    src = np.zeros(X.shape[1])
    src[use] = coef
    resid = zy - Z @ coef
    r2 = float(1.0 - resid @ resid / (zy @ zy))
    return src, r2


def first_order_indices_given_data(
    X: np.ndarray, y: np.ndarray, bins: int | None = None
) -> np.ndarray:
    """First-order indices from independent samples (correlation ratio over bins).

    Parameters
    ----------
    X : (N, k) ndarray
    y : (N,) ndarray
    bins : int, optional
        Equal-count bins per parameter (default ``clip(sqrt(N) / 2, 2, 50)``).

    Returns
    -------
    (k,) ndarray
        ``S_i`` in [0, 1]; 0 for a constant column.
    """
    X, y = _check_xy(X, y)
    N, k = X.shape
    out = np.zeros(k)
    vy = y.var()
    if N < 4 or vy == 0.0:
        return out
    m = int(np.clip(np.sqrt(N) / 2, 2, 50)) if bins is None else int(bins)
    for i in range(k):
        col = X[:, i]
        if np.all(col == col[0]):
            continue
        order = np.argsort(col, kind="stable")
        groups = np.array_split(y[order], m)
        means = np.array([g.mean() for g in groups])
        sizes = np.array([g.size for g in groups], dtype=float)
        eta2 = float(np.sum(sizes * (means - y.mean()) ** 2) / (N * vy))
        adjusted = 1.0 - (1.0 - eta2) * (N - 1) / (N - m)  # remove the bins' own noise
        out[i] = float(np.clip(adjusted, 0.0, 1.0))
    return out


def sobol_indices(
    func: Callable[[np.ndarray], np.ndarray],
    sample: Callable[[np.random.Generator, int], np.ndarray],
    n: int,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray]:
    """First-order (Saltelli 2010) and total (Jansen) Sobol indices.

    Parameters
    ----------
    func : callable
        ``func(X (M, k)) -> (M,)``.
    sample : callable
        ``sample(rng, n) -> (n, k)`` independent draws of the inputs.
    n : int
        Base sample size; ``func`` is called on ``n (k + 2)`` points.
    rng : numpy.random.Generator

    Returns
    -------
    first, total : (k,) ndarray
        ``S_i = mean(f(B) (f(AB_i) - f(A))) / V`` and
        ``ST_i = mean((f(A) - f(AB_i))^2) / (2 V)``, ``V`` the variance of f(A), f(B).
    """
    A, Bm = sample(rng, n), sample(rng, n)
    k = A.shape[1]
    fA, fB = func(A), func(Bm)
    V = np.var(np.concatenate([fA, fB]))
    first, total = np.zeros(k), np.zeros(k)
    for i in range(k):
        ABi = A.copy()
        ABi[:, i] = Bm[:, i]
        fABi = func(ABi)
        first[i] = np.mean(fB * (fABi - fA)) / V
        total[i] = 0.5 * np.mean((fA - fABi) ** 2) / V
    return first, total
