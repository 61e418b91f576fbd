"""Step-response figures, with the definitions the whole project uses.

- distance: from the output at t = 0 (disturbance included) to the target;
- overshoot: the largest excursion past the target, in % of the distance;
- rise time: the first time 90 % of the distance is covered;
- settling time: the last time the output is outside a band of 2 % of the distance
  around the target; ``None`` (and ``settled: False``) when the run is still outside
  the band at the horizon.

One function, :func:`step_metrics`, serves one run (``y`` of shape (K,)) and a batch
(``y`` of shape (B, K)); the single run is the batch of one row, so the two give the
same numbers bit for bit.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from servocell._validate import as_array, positive
from servocell.errors import InputError

_FIGURES = ("overshoot_pct", "rise_time_s", "settling_time_s", "final_error")


def step_metrics(
    t: np.ndarray, y: np.ndarray, target: float | np.ndarray, *, band: float = 0.02
) -> dict[str, Any]:
    """Overshoot, rise time, settling time and final error of one response or a batch.

    Parameters
    ----------
    t : (K,) ndarray, s
        Increasing sample times; ``t[0]`` is the start of the move.
    y : (K,) or (B, K) ndarray
        The output of one run, or of ``B`` runs sampled at the same times; any unit.
    target : float or (B,) ndarray
        The target of the output, same unit as ``y``; one per run, or one for all.
    band : float
        Settling band as a fraction of the distance.

    Returns
    -------
    dict
        ``overshoot_pct``, ``rise_time_s``, ``settling_time_s``, ``settled``,
        ``final_error`` (same unit as ``y``, signed as ``y[-1] - target``) and
        ``stable`` (False when ``y`` holds a non-finite value).

        For a (K,) ``y``: Python floats and bools; a figure that does not exist
        (never risen, not settled, unstable) is ``None``.

        For a (B, K) ``y``: (B,) ndarrays, float for the figures (NaN where the
        single run gives ``None``) and bool for ``settled`` and ``stable``.

    Raises
    ------
    InputError
        When the shapes do not match, ``t`` is empty, ``target`` or ``t`` is not
        finite, or ``band`` is not positive.
    """
    t = as_array("t", t, (None,))
    if t.size == 0:
        raise InputError("t", "at least one sample", "an empty array")
    single = np.ndim(y) == 1
    y = as_array("y", y, (t.size,) if single else (None, t.size), finite=False)
    if single:
        y = y[None, :]
    target = as_array("target", target)
    if target.ndim == 0:
        target = np.full(y.shape[0], float(target))
    elif target.shape != (y.shape[0],):
        raise InputError(
            "target", f"a number or an array of shape ({y.shape[0]},)", f"shape {target.shape}"
        )
    band = positive("band", band)
    m = _batch(t, y, target, band)
    if not single:
        return m
    out: dict[str, Any] = {k: None if np.isnan(m[k][0]) else float(m[k][0]) for k in _FIGURES}
    out["settled"] = bool(m["settled"][0])
    out["stable"] = bool(m["stable"][0])
    return out


def _batch(t: np.ndarray, y: np.ndarray, target: np.ndarray, band: float) -> dict[str, np.ndarray]:
    """:func:`step_metrics` on checked (K,) ``t``, (B, K) ``y`` and (B,) ``target``."""
    B, K = y.shape
    stable = np.isfinite(y).all(axis=1)
    if not stable.all():
        # unstable rows are computed on zeros (no warnings) and masked below
        y = np.where(stable[:, None], y, 0.0)
    y0 = y[:, 0]
    distance = target - y0
    final_error = y[:, -1] - target
    zero = distance == 0.0
    safe = np.where(zero, 1.0, distance)
    # progress: 0 at the start, 1 at the target, > 1 past it
    progress = (y - y0[:, None]) / safe[:, None]
    overshoot = np.maximum(0.0, np.max(progress, axis=1) - 1.0) * 100.0
    rows = np.arange(B)
    top = max(K - 2, 0)  # a single sample has no interval: i + 1 stays at i

    def crossing(x: np.ndarray, i: np.ndarray, level: float) -> np.ndarray:
        """Time ``x`` crosses ``level`` between samples ``i`` and ``i + 1`` (linear)."""
        j = np.minimum(i + 1, K - 1)
        x0, x1 = x[rows, i], x[rows, j]
        same = x1 == x0
        w = np.clip((level - x0) / np.where(same, 1.0, x1 - x0), 0.0, 1.0)
        w = np.where(same, 0.0, w)
        return t[i] + w * (t[j] - t[i])

    risen = progress >= 0.9
    any_risen = risen.any(axis=1)
    first = np.argmax(risen, axis=1)
    rise = np.where(first == 0, t[0], crossing(progress, np.clip(first - 1, 0, top), 0.9))
    rise = np.where(any_risen, rise - t[0], np.nan)
    deviation = np.abs(progress - 1.0)
    outside = deviation > band
    any_out = outside.any(axis=1)
    last = K - 1 - np.argmax(outside[:, ::-1], axis=1)
    # the band is crossed between the last sample outside it and the next one
    settled = ~any_out | (last < K - 1)
    settle = crossing(deviation, np.clip(last, 0, top), band)
    settle = np.where(any_out, settle, t[0])
    settle = np.where(settled, settle - t[0], np.nan)

    def figure(v: np.ndarray) -> np.ndarray:
        return np.where(stable, np.where(zero, 0.0, v), np.nan)

    return {
        "overshoot_pct": figure(overshoot),
        "rise_time_s": figure(rise),
        "settling_time_s": figure(settle),
        "settled": np.where(zero, True, settled) & stable,
        "final_error": np.where(stable, final_error, np.nan),
        "stable": stable,
    }


def tail_rms(t: np.ndarray, error: np.ndarray, fraction: float = 0.2) -> float:
    """RMS of ``error`` over the last ``fraction`` of the horizon ``t[0] .. t[-1]``.

    What a settled loop holds at the end of its run (its noise floor); well above
    its goal, the loop oscillates or has not settled by the end of the horizon.

    Parameters
    ----------
    t : (K,) array_like, s
        Sample times, increasing.
    error : (K,) array_like
        The error at each sample (any unit; the RMS has it).
    fraction : float
        Of the horizon, in (0, 1].
    """
    t, error = np.asarray(t, float), np.asarray(error, float)
    tail = t >= t[-1] - fraction * (t[-1] - t[0]) - 1e-12
    return float(np.sqrt(np.mean(np.square(error[tail]))))
