"""Variance-based sensitivity (Sobol') and Morris screening of any model, computed by SALib.

>>> import numpy as np
>>> from servocell.sensitivity import sobol
>>> r = sobol(lambda x: x[:, 0] + 2 * x[:, 1], {"a": (0, 1), "b": (0, 1)}, 1024)
>>> round(r.first["b"], 1), r.n_runs
(0.8, 4096)

- :func:`sobol`: first-order and total indices (Saltelli's design, the estimators of
  Saltelli 2010 and Jansen 1999 as SALib implements them) with 95 % bootstrap
  half-widths; :func:`sobol_design` and :func:`analyze_sobol` are its two halves, for
  a caller that runs the design itself (a sweep).
- :func:`first_order_from_samples`: first-order indices of given independent samples
  (RBD-FAST / EASI with its bias correction, as SALib computes it), for a plain Monte
  Carlo sweep that has no design.
- :func:`morris`: elementary effects (``mu*``, ``sigma``) for screening many factors
  on few runs; :func:`morris_design`, :func:`analyze_morris` likewise.

Each factor is a uniform ``(low, high)`` or a frozen :mod:`scipy.stats` distribution
(anything with a ``ppf``): SALib samples the unit hypercube and each column is mapped
through the factor's inverse CDF, so the indices are those of the given distributions.
An output that does not vary is reported ``constant`` with its indices NaN: a share of
zero variance is undefined, never 1 or 0.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

import numpy as np

from servocell import rbd_fast
from servocell.errors import InputError

__all__ = [
    "Design",
    "FirstOrderResult",
    "MorrisResult",
    "SobolResult",
    "analyze_morris",
    "analyze_sobol",
    "first_order_from_samples",
    "is_constant",
    "morris",
    "morris_design",
    "sobol",
    "sobol_design",
]

#: Bootstrap resamples of SALib's confidence intervals.
RESAMPLES = 1000
#: A column whose spread is at most this share of its largest magnitude does not vary
#: (rounding differences of one value are not a variance to share out).
CONSTANT_RTOL = 1e-12
# inverse CDFs at 0 or 1 are infinite for unbounded distributions
_UNIT_EPS = 1e-12

Bounds = Mapping[str, Any]


def is_constant(y: np.ndarray) -> bool:
    """True when the finite values of ``y`` (any shape) do not vary.

    Equal to within :data:`CONSTANT_RTOL` of the largest magnitude (or exactly equal).
    """
    y = np.asarray(y, dtype=float)
    y = y[np.isfinite(y)]
    if y.size < 2:
        return True
    spread = float(np.max(y) - np.min(y))
    return spread <= CONSTANT_RTOL * float(np.max(np.abs(y)))


class _Quantiles:
    """A distribution's inverse CDF on the open unit interval (its ends are infinite for
    an unbounded one)."""

    def __init__(self, ppf: Callable[[np.ndarray], np.ndarray]) -> None:
        self.ppf = ppf

    def __call__(self, u: np.ndarray) -> np.ndarray:
        return self.ppf(np.clip(u, _UNIT_EPS, 1.0 - _UNIT_EPS))


def _factors(bounds: Bounds) -> tuple[tuple[str, ...], list[Callable[[np.ndarray], np.ndarray]]]:
    """The factor names and each one's map from the unit interval to its values."""
    if not isinstance(bounds, Mapping) or not bounds:
        raise InputError(
            "bounds", "a non-empty dict name -> (low, high) or frozen scipy.stats distribution",
            bounds,
        )  # fmt: skip
    names, maps = [], []
    for name, b in bounds.items():
        if not isinstance(name, str) or not name:
            raise InputError("bounds", "factor names that are non-empty strings", name)
        if callable(getattr(b, "ppf", None)):
            maps.append(_Quantiles(b.ppf))
        else:
            try:
                low, high = (float(v) for v in b)
            except (TypeError, ValueError):
                raise InputError(
                    f"bounds[{name!r}]",
                    "a (low, high) pair of numbers or a frozen scipy.stats distribution",
                    b,
                ) from None
            if not (math.isfinite(low) and math.isfinite(high) and low < high):
                raise InputError(f"bounds[{name!r}]", "finite low < high", b)
            maps.append(lambda u, lo=low, hi=high: lo + u * (hi - lo))
        names.append(name)
    return tuple(names), maps


def _problem(names: tuple[str, ...]) -> dict[str, Any]:
    # SALib samples and analyses on the unit hypercube; the factors' maps do the rest
    return {"num_vars": len(names), "names": list(names), "bounds": [[0.0, 1.0]] * len(names)}


@dataclass(frozen=True)
class Design:
    """Designed inputs of a sensitivity study.

    Attributes
    ----------
    method : str
        ``"sobol"`` or ``"morris"``.
    names : tuple of str
        Factor names, in column order.
    unit : (M, k) ndarray
        The design on the unit hypercube (quantiles of each factor).
    values : (M, k) ndarray
        The factors' values (each column through its factor's inverse CDF).
    n : int
        Base size (Sobol': ``M = n (k + 2)``) or trajectories (Morris: ``M = n (k + 1)``).
    levels : int
        Morris grid levels (0 for Sobol').
    """

    method: str
    names: tuple[str, ...]
    unit: np.ndarray
    values: np.ndarray
    n: int
    levels: int = 0

    @property
    def group(self) -> int:
        """Rows per base sample (``k + 2``) or per trajectory (``k + 1``)."""
        k = len(self.names)
        return k + 2 if self.method == "sobol" else k + 1


def _check_count(name: str, n: Any, *, power_of_two: bool) -> int:
    ok = isinstance(n, (int, np.integer)) and not isinstance(n, bool) and n >= 2
    if ok and power_of_two:
        ok = int(n) & (int(n) - 1) == 0
    if not ok:
        what = "a power of 2, at least 2 (the Sobol' sequence's balance)" if power_of_two else (
            "a whole number >= 2"
        )  # fmt: skip
        raise InputError(name, what, n)
    return int(n)


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.flags.writeable = False
    return a


def _design(method: str, names, maps, unit: np.ndarray, n: int, levels: int = 0) -> Design:
    cols = []
    for j, m in enumerate(maps):
        u = unit[:, j]
        if levels and isinstance(m, _Quantiles):
            # a Morris grid's ends are a distribution's 0 and 1 quantiles (infinite for a
            # normal): take the centres of `levels` equal-probability bins instead
            u = (u * (levels - 1) + 0.5) / levels
        cols.append(np.asarray(m(u), dtype=float))
    values = np.column_stack(cols)
    for j, name in enumerate(names):
        if not np.all(np.isfinite(values[:, j])):
            raise InputError(f"bounds[{name!r}]", "a distribution with finite quantiles", "NaN")
    return Design(method, names, _frozen(unit), _frozen(values), n, levels)


def sobol_design(bounds: Bounds, n: int, *, seed: int = 0) -> Design:
    """Saltelli's design for first-order and total indices: ``n (k + 2)`` points.

    Parameters
    ----------
    bounds : dict of str to (low, high) or frozen scipy.stats distribution
        The ``k`` factors, in column order.
    n : int
        Base sample size, a power of 2.
    seed : int
        Seed of the scrambled Sobol' sequence.

    Returns
    -------
    Design
        Rows in SALib's order (per base sample: A, AB_1..AB_k, B).
    """
    from SALib.sample import sobol as sobol_sample

    names, maps = _factors(bounds)
    n = _check_count("n", n, power_of_two=True)
    unit = sobol_sample.sample(_problem(names), n, calc_second_order=False, seed=int(seed))
    return _design("sobol", names, maps, unit, n)


def morris_design(bounds: Bounds, r: int, *, levels: int = 4, seed: int = 0) -> Design:
    """Morris trajectories: ``r (k + 1)`` points on a ``levels`` grid.

    A uniform ``(low, high)`` factor takes ``low + u (high - low)`` on SALib's grid
    ``u = 0, 1 / (levels - 1), ..., 1`` (its ends included); a distribution takes the
    quantiles at the centres of ``levels`` equal-probability bins, ``(i + 1/2) / levels``
    (a normal's 0 and 1 quantiles are infinite).

    Parameters
    ----------
    bounds : dict of str to (low, high) or frozen scipy.stats distribution
    r : int
        Number of trajectories (>= 2).
    levels : int
        Grid levels per factor (even, >= 2).
    seed : int
    """
    from SALib.sample import morris as morris_sample

    names, maps = _factors(bounds)
    r = _check_count("r", r, power_of_two=False)
    if not isinstance(levels, int) or isinstance(levels, bool) or levels < 2 or levels % 2:
        raise InputError("levels", "an even whole number >= 2", levels)
    unit = morris_sample.sample(_problem(names), r, num_levels=levels, seed=int(seed))
    return _design("morris", names, maps, unit, r, levels)


def _outputs(y: Any, rows: int, field: str = "model") -> np.ndarray:
    """``y`` as (rows, m), finite."""
    y = np.asarray(y, dtype=float)
    if y.ndim == 1:
        y = y[:, None]
    if y.ndim != 2 or y.shape[0] != rows:
        raise InputError(field, f"outputs of shape ({rows},) or ({rows}, m)", f"shape {y.shape}")
    bad = int(np.count_nonzero(~np.isfinite(y)))
    if bad:
        raise InputError(field, "finite outputs", f"{bad} NaN or infinite values")
    return y


def _per_factor(names, values: np.ndarray, scalar: bool) -> Mapping[str, Any]:
    """name -> float (one output) or read-only (m,) array; ``values`` is (m, k)."""
    if scalar:
        return MappingProxyType({p: float(values[0, i]) for i, p in enumerate(names)})
    return MappingProxyType({p: _frozen(values[:, i]) for i, p in enumerate(names)})


def _wide(value: np.ndarray, conf: np.ndarray) -> np.ndarray:
    # the 95 % interval [S - c, S + c] is wider than the estimate itself
    with np.errstate(invalid="ignore"):
        return np.isfinite(value) & (2.0 * conf > np.abs(value))


def _listed(kind: str, names, wide: np.ndarray, scalar: bool) -> list[str]:
    out = []
    for j, row in enumerate(wide):
        for i, p in enumerate(names):
            if row[i]:
                out.append(f"{kind} {p}" if scalar else f"{kind} {p} (output {j})")
    return out


def _ranked(names: tuple[str, ...], index: Mapping[str, Any], output: int) -> list[str]:
    v = np.array([np.atleast_1d(index[p])[output] for p in names])
    return [names[i] for i in np.argsort(-np.nan_to_num(v, nan=-np.inf), kind="stable")]


@dataclass(frozen=True)
class SobolResult:
    """First-order and total Sobol' indices of each factor.

    For a model with one output each index is a float; with ``m`` outputs, an (m,)
    array (one per output column). A constant output has NaN indices.

    Attributes
    ----------
    names : tuple of str
    first, total : mapping of str to float or (m,) ndarray
        ``S_i = V(E[Y | X_i]) / V(Y)`` and ``ST_i = E(V(Y | X_~i)) / V(Y)``.
    first_conf, total_conf : mapping of str to float or (m,) ndarray
        95 % bootstrap half-widths (SALib, :data:`RESAMPLES` resamples).
    constant : bool or (m,) ndarray of bool
        True where the output does not vary (:func:`is_constant`).
    n : int
        Base samples analysed.
    n_runs : int
        Model evaluations, ``n (k + 2)``.
    unreliable : tuple of str
        The estimates whose 95 % interval is wider than their value (``"first x3"``,
        ``"total x1 (output 2)"``): their size, even their sign, is not resolved.
    """

    names: tuple[str, ...]
    first: Mapping[str, Any]
    total: Mapping[str, Any]
    first_conf: Mapping[str, Any]
    total_conf: Mapping[str, Any]
    constant: Any
    n: int
    n_runs: int
    unreliable: tuple[str, ...]

    def ranking(self, output: int = 0) -> list[str]:
        """Factor names by decreasing total index of output ``output`` (NaN last)."""
        return _ranked(self.names, self.total, output)


@dataclass(frozen=True)
class MorrisResult:
    """Morris elementary effects of each factor (per unit of its quantile range).

    Attributes
    ----------
    names : tuple of str
    mu_star, mu_star_conf, mu, sigma : mapping of str to float or (m,) ndarray
        Mean absolute elementary effect (output units per full quantile range of the
        factor), its 95 % bootstrap half-width, the mean effect and the effects'
        standard deviation (interaction or non-linearity); NaN for a constant output.
    constant : bool or (m,) ndarray of bool
    n : int
        Trajectories analysed.
    n_runs : int
        Model evaluations, ``n (k + 1)``.
    unreliable : tuple of str
        The ``mu*`` whose 95 % interval is wider than their value.
    """

    names: tuple[str, ...]
    mu_star: Mapping[str, Any]
    mu_star_conf: Mapping[str, Any]
    mu: Mapping[str, Any]
    sigma: Mapping[str, Any]
    constant: Any
    n: int
    n_runs: int
    unreliable: tuple[str, ...]

    def ranking(self, output: int = 0) -> list[str]:
        """Factor names by decreasing ``mu*`` of output ``output`` (NaN last)."""
        return _ranked(self.names, self.mu_star, output)


def _undefined(y: np.ndarray, k: int, keys: tuple[str, ...]) -> tuple[dict, np.ndarray]:
    """Key -> (m, k) NaN arrays (indices undefined), and which output columns are constant."""
    constant = np.array([is_constant(y[:, j]) for j in range(y.shape[1])])
    return {key: np.full((y.shape[1], k), np.nan) for key in keys}, constant


def _analyze_columns(
    y: np.ndarray, k: int, keys: tuple[str, ...], one: Callable[[np.ndarray], dict]
) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """SALib's ``one(column)`` on each non-constant output column: key -> (m, k) arrays."""
    out, constant = _undefined(y, k, keys)
    for j in range(y.shape[1]):
        if constant[j]:
            continue
        with warnings.catch_warnings():
            # SALib warns on indices outside [0, 1]: sampling error, shown by the intervals
            warnings.simplefilter("ignore", RuntimeWarning)
            res = one(y[:, j])
        for key in keys:
            out[key][j] = np.asarray(res[key], dtype=float)
    return out, constant


def analyze_sobol(
    names: tuple[str, ...] | list[str], y: Any, *, seed: int = 0, field: str = "model"
) -> SobolResult:
    """Sobol' indices from outputs on a :func:`sobol_design` (or whole groups of it).

    Parameters
    ----------
    names : sequence of str
        The ``k`` factors.
    y : (n (k + 2),) or (n (k + 2), m) array_like
        Outputs in the design's row order; any whole base samples of it (groups of
        ``k + 2`` rows) may be left out, the others keep their order.
    seed : int
        Seed of the bootstrap.
    field : str
        Name of ``y`` in error messages.
    """
    from SALib.analyze import sobol as sobol_analyze

    names = tuple(names)
    k = len(names)
    y = np.asarray(y, dtype=float)
    rows = y.shape[0] if y.ndim else 0
    if rows % (k + 2) or rows < 2 * (k + 2):
        raise InputError(field, f"at least 2 whole groups of k + 2 = {k + 2} rows", rows)
    y = _outputs(y, rows, field)
    problem = _problem(names)

    def one(col: np.ndarray) -> dict:
        return sobol_analyze.analyze(
            problem, col, calc_second_order=False, num_resamples=RESAMPLES, seed=int(seed)
        )

    res, constant = _analyze_columns(y, k, ("S1", "S1_conf", "ST", "ST_conf"), one)
    scalar = y.shape[1] == 1
    unreliable = _listed("first", names, _wide(res["S1"], res["S1_conf"]), scalar) + _listed(
        "total", names, _wide(res["ST"], res["ST_conf"]), scalar
    )
    return SobolResult(
        names=names,
        first=_per_factor(names, res["S1"], scalar),
        total=_per_factor(names, res["ST"], scalar),
        first_conf=_per_factor(names, res["S1_conf"], scalar),
        total_conf=_per_factor(names, res["ST_conf"], scalar),
        constant=bool(constant[0]) if scalar else _frozen(constant).astype(bool),
        n=rows // (k + 2),
        n_runs=rows,
        unreliable=tuple(unreliable),
    )


def analyze_morris(
    design: Design, y: Any, *, rows: np.ndarray | None = None, seed: int = 0, field: str = "model"
) -> MorrisResult:
    """Elementary effects from outputs on a :func:`morris_design`.

    Parameters
    ----------
    design : Design
        The Morris design.
    y : (M,) or (M, m) array_like
        Outputs of the rows ``rows`` of the design (default all), whole trajectories.
    rows : (M,) ndarray of int, optional
        Which design rows ``y`` holds (whole trajectories of ``k + 1`` rows, in order).
    seed : int
        Seed of the bootstrap.
    """
    from SALib.analyze import morris as morris_analyze

    names, k = design.names, len(design.names)
    unit = design.unit if rows is None else design.unit[np.asarray(rows, dtype=int)]
    y = np.asarray(y, dtype=float)
    n_rows = y.shape[0] if y.ndim else 0
    if n_rows != unit.shape[0] or n_rows % (k + 1) or n_rows < 2 * (k + 1):
        raise InputError(field, f"at least 2 whole trajectories of k + 1 = {k + 1} rows", n_rows)
    y = _outputs(y, n_rows, field)
    problem = _problem(names)

    def one(col: np.ndarray) -> dict:
        return morris_analyze.analyze(
            problem, unit, col, num_resamples=RESAMPLES, num_levels=design.levels, seed=int(seed)
        )

    res, constant = _analyze_columns(y, k, ("mu_star", "mu_star_conf", "mu", "sigma"), one)
    scalar = y.shape[1] == 1
    return MorrisResult(
        names=names,
        mu_star=_per_factor(names, res["mu_star"], scalar),
        mu_star_conf=_per_factor(names, res["mu_star_conf"], scalar),
        mu=_per_factor(names, res["mu"], scalar),
        sigma=_per_factor(names, res["sigma"], scalar),
        constant=bool(constant[0]) if scalar else _frozen(constant).astype(bool),
        n=n_rows // (k + 1),
        n_runs=n_rows,
        unreliable=tuple(
            _listed("mu_star", names, _wide(res["mu_star"], res["mu_star_conf"]), scalar)
        ),
    )


@dataclass(frozen=True)
class FirstOrderResult:
    """First-order indices of given samples (no design).

    Attributes
    ----------
    names : tuple of str
    first, first_conf : mapping of str to float or (m,) ndarray
        ``S_i`` and its 95 % bootstrap half-width (SALib: resamples of half the
        samples, so it is wider than that of all of them); 0 and 0 for a factor that
        does not vary; NaN for a constant output.
    constant : bool or (m,) ndarray of bool
    n : int
        Samples analysed.
    harmonics : int
        RBD-FAST's interference parameter ``M`` (harmonics summed).
    unreliable : tuple of str
        The estimates whose 95 % interval is wider than their value.
    """

    names: tuple[str, ...]
    first: Mapping[str, Any]
    first_conf: Mapping[str, Any]
    constant: Any
    n: int
    harmonics: int
    unreliable: tuple[str, ...]

    def ranking(self, output: int = 0) -> list[str]:
        """Factor names by decreasing first-order index of output ``output`` (NaN last)."""
        return _ranked(self.names, self.first, output)

    def output(self, j: int) -> FirstOrderResult:
        """Output ``j`` alone: the result of its column given alone (same seed)."""
        first = np.array([[np.atleast_1d(self.first[p])[j] for p in self.names]])
        conf = np.array([[np.atleast_1d(self.first_conf[p])[j] for p in self.names]])
        return FirstOrderResult(
            names=self.names,
            first=_per_factor(self.names, first, True),
            first_conf=_per_factor(self.names, conf, True),
            constant=bool(np.atleast_1d(self.constant)[j]),
            n=self.n,
            harmonics=self.harmonics,
            unreliable=tuple(_listed("first", self.names, _wide(first, conf), True)),
        )


def first_order_from_samples(
    names: tuple[str, ...] | list[str],
    x: Any,
    y: Any,
    *,
    harmonics: int | None = None,
    seed: int = 0,
    field: str = "y",
) -> FirstOrderResult:
    """First-order indices ``S_i`` of independent samples, by RBD-FAST (SALib).

    Parameters
    ----------
    names : sequence of str
        The ``k`` factors.
    x : (M, k) array_like
        The factors' values (any distribution, drawn independently).
    y : (M,) or (M, m) array_like
        The outputs, finite.
    harmonics : int, optional
        Harmonics summed (default ``clip(M // 20, 1, 10)``: SALib's 10 needs hundreds
        of samples, its bias correction ``2 M / N`` grows with it).
    seed : int
        Seed of the bootstrap.
    field : str
        Name of ``y`` in error messages.
    """
    names = tuple(names)
    x = np.asarray(x, dtype=float)
    if x.ndim != 2 or x.shape[1] != len(names) or x.shape[0] < 8:
        raise InputError("x", f"an (M, {len(names)}) array with M >= 8", f"shape {x.shape}")
    y = _outputs(y, x.shape[0], field)
    n = x.shape[0]
    m_h = int(np.clip(n // 20, 1, 10)) if harmonics is None else int(harmonics)
    if not 1 <= m_h < n // 2:
        raise InputError("harmonics", f"a whole number in [1, {n // 2})", harmonics)
    varies = np.array([not is_constant(x[:, i]) for i in range(len(names))])

    # RBD-FAST reads a factor only through the order of its values (numpy's argsort).
    # A factor drawn from a few values (a "samples" parameter) ties, and numpy's SIMD
    # sorts order ties differently on different CPUs: the factors go in as their ranks,
    # ties ordered by sample, so the indices are the same on every machine.
    ranks = np.argsort(np.argsort(x[:, varies], 0, kind="stable"), 0, kind="stable").astype(float)
    # SALib's indices; its bootstrap in blocks over all outputs (servocell.rbd_fast)
    res, constant = _undefined(y, len(names), ("S1", "S1_conf"))
    for key in res:
        res[key][~constant] = 0.0  # a factor that does not vary explains nothing
    if (~constant).any() and varies.any():
        got = rbd_fast.analyze(ranks, y[:, ~constant], m_h, RESAMPLES, int(seed))
        for key, value in zip(res, got, strict=True):
            res[key][np.ix_(~constant, varies)] = value
    scalar = y.shape[1] == 1
    return FirstOrderResult(
        names=names,
        first=_per_factor(names, res["S1"], scalar),
        first_conf=_per_factor(names, res["S1_conf"], scalar),
        constant=bool(constant[0]) if scalar else _frozen(constant).astype(bool),
        n=n,
        harmonics=m_h,
        unreliable=tuple(_listed("first", names, _wide(res["S1"], res["S1_conf"]), scalar)),
    )


def _call(model: Callable[[np.ndarray], Any], design: Design) -> np.ndarray:
    if not callable(model):
        raise InputError("model", "a function (M, k) array -> (M,) or (M, m) values", model)
    return _outputs(model(design.values.copy()), design.values.shape[0])


def sobol(
    model: Callable[[np.ndarray], Any], bounds: Bounds, n: int, *, seed: int = 0
) -> SobolResult:
    """First-order and total Sobol' indices of ``model``, with 95 % bootstrap half-widths.

    Parameters
    ----------
    model : callable
        ``model(X)``, X an (M, k) array of factor values (columns in ``bounds``'
        order), returning (M,) or (M, m) finite values. Called once, with
        ``M = n (k + 2)``.
    bounds : dict of str to (low, high) or frozen scipy.stats distribution
        Each factor uniform on ``[low, high]``, or distributed as given.
    n : int
        Base sample size, a power of 2.
    seed : int
        Seed of the design and of the bootstrap.

    Returns
    -------
    SobolResult

    Raises
    ------
    InputError
        Naming ``n``, ``bounds`` (or one factor's entry) or ``model``.
    """
    design = sobol_design(bounds, n, seed=seed)
    return analyze_sobol(design.names, _call(model, design), seed=seed)


def morris(
    model: Callable[[np.ndarray], Any], bounds: Bounds, r: int, *, levels: int = 4, seed: int = 0
) -> MorrisResult:
    """Morris screening of ``model``: ``r`` trajectories, ``r (k + 1)`` evaluations.

    Parameters
    ----------
    model : callable
        As for :func:`sobol`.
    bounds : dict of str to (low, high) or frozen scipy.stats distribution
    r : int
        Trajectories (>= 2; 10-50 is usual).
    levels : int
        Grid levels per factor (even).
    seed : int

    Returns
    -------
    MorrisResult
    """
    design = morris_design(bounds, r, levels=levels, seed=seed)
    return analyze_morris(design, _call(model, design), seed=seed)
