"""RBD-FAST first-order indices and SALib's bootstrap of them, evaluated in blocks.

SALib's :func:`SALib.analyze.rbd_fast.analyze` bootstraps each index with a Python
loop of ``resamples`` periodograms per factor and output, and sorts every resample
again: on a 100,000-sample sweep of three factors and three outputs that is 9,000
periodograms of 50,000 points, about 55 s. :func:`bootstrap_half_widths` computes the
same half-widths from the same resamples (drawn by the same calls on the same seeded
generator) without the loop over outputs and without a periodogram:

- the resamples of one factor are the same for every output (SALib seeds each
  output's call alike), so each is drawn and sorted once and gathers all outputs;
- a factor enters as its ranks, a permutation, so two resampled points with equal
  ranks are the same point with equal outputs: sorting the ranks (not ``argsort``)
  gives SALib's reordered outputs whatever order the sort leaves ties in;
- the periodogram is summed only over harmonics ``1..M`` and over all, so it needs
  ``M`` Fourier coefficients (one matrix product with a basis already reordered by
  SALib's even/odd interleave) and Parseval's ``sum Pxx[1:] = sum (y - mean)^2``.

The point estimates are SALib's own functions; ``tests/test_rbd_fast.py`` checks the
half-widths against SALib's bootstrap.
"""

from __future__ import annotations

import numpy as np
from scipy.stats import norm

__all__ = ["analyze", "bootstrap_half_widths", "first_order"]

#: Bytes of the buffers of one block of resamples (indices and gathered outputs): about
#: 30 resamples at a time of 100,000 samples and three outputs, one beyond 1.5 million.
BLOCK_BYTES = 64 * 2**20


def first_order(ranks: np.ndarray, y: np.ndarray, harmonics: int) -> np.ndarray:
    """Bias-corrected RBD-FAST first-order indices, by SALib's functions.

    Parameters
    ----------
    ranks : (T, k) ndarray
        Each factor's ranks (a permutation of ``0 .. T-1`` per column).
    y : (T, m) ndarray
        Outputs.
    harmonics : int
        Harmonics summed (SALib's ``M``).

    Returns
    -------
    (m, k) ndarray
    """
    from SALib.analyze import rbd_fast

    t = y.shape[0]
    out = np.empty((y.shape[1], ranks.shape[1]))
    for i in range(ranks.shape[1]):
        for j in range(y.shape[1]):
            s1 = rbd_fast.compute_first_order(
                rbd_fast.permute_outputs(ranks[:, i], y[:, j]), harmonics
            )
            out[j, i] = rbd_fast.unskew_S1(s1, harmonics, t)
    return out


def analyze(
    ranks: np.ndarray, y: np.ndarray, harmonics: int, resamples: int, seed: int
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`first_order` and :func:`bootstrap_half_widths` (95 %), each (m, k)."""
    first = first_order(ranks, y, harmonics)
    return first, bootstrap_half_widths(ranks, y, harmonics, resamples, seed)


def _interleaved_basis(n: int, harmonics: int) -> np.ndarray:
    """(n, 2 M) cosines and sines of harmonics ``1..M`` at the positions SALib's
    ``permute_outputs`` moves each sorted point to (even ranks forward, odd backward)."""
    position = np.empty(n, dtype=np.int64)
    position[0::2] = np.arange((n + 1) // 2)
    position[1::2] = n - 1 - np.arange(n // 2)
    k = np.arange(1, harmonics + 1)
    angle = 2.0 * np.pi * ((position[:, None] * k[None, :]) % n) / n
    return np.concatenate([np.cos(angle), np.sin(angle)], axis=1)


def bootstrap_half_widths(
    ranks: np.ndarray,
    y: np.ndarray,
    harmonics: int,
    resamples: int,
    seed: int,
    conf_level: float = 0.95,
) -> np.ndarray:
    """SALib's RBD-FAST bootstrap half-widths of every factor and output at once.

    Parameters
    ----------
    ranks : (T, k) ndarray
        Each factor's ranks (a permutation of ``0 .. T-1`` per column, as float or int).
    y : (T, m) ndarray
        Outputs, finite.
    harmonics : int
        Harmonics summed (SALib's ``M``).
    resamples : int
        Bootstrap resamples per factor (half the points each, drawn with replacement).
    seed : int
        Seed of SALib's generator (``numpy.random.default_rng(seed)``).
    conf_level : float
        Confidence level of the half-widths.

    Returns
    -------
    (m, k) ndarray
        ``norm.ppf(0.5 + conf_level / 2)`` times the standard deviation (``ddof=1``) of
        the resampled indices, as :func:`SALib.analyze.rbd_fast.analyze` returns in
        ``S1_conf`` for each output called alone with this seed.
    """
    from SALib.analyze import rbd_fast

    t, k = ranks.shape
    m = y.shape[1]
    n = t // 2
    z = norm.ppf(0.5 + conf_level / 2.0)
    if 2 * harmonics >= n - 1:
        # the Nyquist bin would be among the harmonics: SALib's own loop (small samples)
        out = np.empty((m, k))
        for j in range(m):
            gen = np.random.default_rng(seed)  # SALib seeds each output's call alike
            for i in range(k):
                out[j, i] = rbd_fast.bootstrap(
                    ranks[:, i], y[:, j], harmonics, resamples, conf_level, gen
                )
        return out
    rng = np.random.default_rng(seed)
    # the last column sums the points: the variance from sums, the outputs centred first
    basis = np.concatenate([_interleaved_basis(n, harmonics), np.ones((n, 1))], axis=1)
    lamb = 2.0 * harmonics / n
    by_rank = np.empty((m, t))
    draws = np.empty((resamples, m))
    out = np.empty((m, k))
    # buffers reused block to block: fresh arrays of this size cost page faults
    block = int(np.clip(BLOCK_BYTES // (n * (8 * m + 20)), 1, resamples))
    picked = np.empty((block, n), dtype=np.int64)
    order = np.empty((block, n), dtype=np.int32)  # numpy sorts int32 fastest
    index = np.empty((block, n), dtype=np.intp)  # and gathers fastest by intp
    gathered = np.empty((m, block, n))
    for i in range(k):
        rank = ranks[:, i].astype(np.int32)
        by_rank[:, rank] = (y - y.mean(axis=0)).T
        for start in range(0, resamples, block):
            rows = min(block, resamples - start)
            for b in range(rows):
                picked[b] = rng.choice(t, replace=True, size=n)
            np.take(rank, picked[:rows], out=order[:rows])
            order[:rows].sort(axis=1)
            np.copyto(index[:rows], order[:rows])
            for j in range(m):
                np.take(by_rank[j], index[:rows], out=gathered[j, :rows])
            sorted_y = gathered[:, :rows].reshape(m * rows, n)
            coef = sorted_y @ basis  # (m B, 2 M + 1)
            d1 = 2.0 / n * np.einsum("ij,ij->i", coef[:, :-1], coef[:, :-1])
            v = np.einsum("ij,ij->i", sorted_y, sorted_y) - coef[:, -1] ** 2 / n
            s1 = (d1 / v).reshape(m, rows)
            draws[start : start + rows] = (s1 - lamb / (1.0 - lamb) * (1.0 - s1)).T
        out[:, i] = z * np.std(draws, axis=0, ddof=1)
    return out
