"""Step-response figures, with the definitions the whole project uses.

- distance: from the output at t = 0 (disturbance included) to the target;
- overshoot: the largest excursion past the target, in % of the distance;
- rise time: the first time 90 % of the distance is covered;
- settling time: the last time the output is outside a band of 2 % of the distance
  around the target; ``None`` (and ``settled: False``) when the run is still outside
  the band at the horizon;
- peak, peak time, undershoot, settling min and max, steady state: as
  ``control.step_info`` defines them (see :func:`step_metrics`).

Both times are interpolated between samples by default. ``rise_limits=(0.1, 0.9),
interpolate=False`` gives python-control's conventions instead (10-90 % rise time,
times of samples): then every figure equals ``control.step_info(y, T=t)``'s for a
response that starts at 0 (tested on several systems).

One function, :func:`step_metrics`, serves one run (``y`` of shape (K,)) and a batch
(``y`` of shape (B, K)); the single run is the batch of one row, so the two give the
same numbers bit for bit.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from servocell._validate import as_array, positive
from servocell.errors import InputError

_FIGURES = (
    "overshoot_pct",
    "rise_time_s",
    "settling_time_s",
    "final_error",
    "undershoot_pct",
    "peak",
    "peak_time_s",
    "settling_min",
    "settling_max",
    "steady_state",
)


def step_metrics(
    t: np.ndarray,
    y: np.ndarray,
    target: float | np.ndarray | None = None,
    *,
    band: float = 0.02,
    rise_limits: tuple[float, float] = (0.0, 0.9),
    interpolate: bool = True,
) -> dict[str, Any]:
    """Step-response figures of one response or a batch (python-control's ``step_info`` too).

    Parameters
    ----------
    t : (K,) ndarray, s
        Increasing sample times; ``t[0]`` is the start of the move.
    y : (K,) or (B, K) ndarray
        The output of one run, or of ``B`` runs sampled at the same times; any unit.
    target : float or (B,) ndarray, optional
        The target of the output, same unit as ``y``; one per run, or one for all.
        Default: each run's last sample (``control.step_info``'s default for data).
    band : float
        Settling band as a fraction of the distance (``SettlingTimeThreshold``).
    rise_limits : (float, float)
        Fractions of the distance between which the rise time is measured
        (``RiseTimeLimits``); the default ``(0, 0.9)`` is the project's "time to
        90 %", python-control's is ``(0.1, 0.9)``.
    interpolate : bool
        Times where the response crosses a level, linear between samples (default);
        False: times of samples, as python-control (the first sample at or past a
        rise level; the sample after the last one at or outside the band).

    Returns
    -------
    dict
        ``overshoot_pct``, ``rise_time_s``, ``settling_time_s``, ``settled``,
        ``final_error`` (same unit as ``y``, signed as ``y[-1] - target``) and
        ``stable`` (False when ``y`` holds a non-finite value); and, as
        ``control.step_info`` defines them: ``undershoot_pct`` (the largest
        excursion opposite to the move, % of the distance), ``peak`` and
        ``peak_time_s`` (the output at its largest excursion along the move, signed:
        python-control reports its magnitude), ``settling_min``, ``settling_max``
        (the least and largest output from the upper rise level on, the steady
        state included) and ``steady_state`` (the target). Times are from ``t[0]``.
        Distances are from ``y[0]``, where python-control measures from 0: the two
        agree for a response that starts at 0.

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
    if target is None:  # each run's last sample (a diverged run's is masked anyway)
        target = np.where(np.isfinite(y[:, -1]), y[:, -1], 0.0)
    target = as_array("target", target)
    if target.ndim == 0:
        target = np.full(y.shape[0], float(target))
    elif target.shape != (y.shape[0],):
        raise InputError(
            "target", f"a number or an array of shape ({y.shape[0]},)", f"shape {target.shape}"
        )
    band = positive("band", band)
    try:
        lo, hi = (float(v) for v in rise_limits)
    except (TypeError, ValueError):
        raise InputError("rise_limits", "two fractions (low, high)", rise_limits) from None
    if not 0.0 <= lo < hi <= 1.0:
        raise InputError("rise_limits", "fractions 0 <= low < high <= 1", rise_limits)
    m = _batch(t, y, target, band, (lo, hi), bool(interpolate))
    if not single:
        return m
    out: dict[str, Any] = {k: None if np.isnan(m[k][0]) else float(m[k][0]) for k in _FIGURES}
    out["settled"] = bool(m["settled"][0])
    out["stable"] = bool(m["stable"][0])
    return out


def _batch(
    t: np.ndarray,
    y: np.ndarray,
    target: np.ndarray,
    band: float,
    rise_limits: tuple[float, float],
    interpolate: bool,
) -> dict[str, np.ndarray]:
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

    def reached(level: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """First sample at or past ``level``, whether there is one, and its time."""
        risen = progress >= level
        first = np.argmax(risen, axis=1)
        if not interpolate:
            return first, risen.any(axis=1), t[first]
        at = np.where(first == 0, t[0], crossing(progress, np.clip(first - 1, 0, top), level))
        return first, risen.any(axis=1), at

    lo, hi = rise_limits
    _, any_lo, t_lo = reached(lo)
    first_hi, any_hi, t_hi = reached(hi)
    rise = np.where(any_lo & any_hi, t_hi - t_lo, np.nan)
    deviation = np.abs(progress - 1.0)
    outside = deviation > band if interpolate else deviation >= band
    any_out = outside.any(axis=1)
    last = K - 1 - np.argmax(outside[:, ::-1], axis=1)
    # the band is crossed between the last sample outside it and the next one
    settled = ~any_out | (last < K - 1)
    if interpolate:
        settle = crossing(deviation, np.clip(last, 0, top), band)
    else:
        settle = t[np.minimum(last + 1, K - 1)]
    settle = np.where(any_out, settle, t[0])
    settle = np.where(settled, settle - t[0], np.nan)
    # the figures python-control's step_info defines besides those
    i_peak = np.argmax(progress, axis=1)
    after = np.arange(K)[None, :] >= first_hi[:, None]
    with np.errstate(invalid="ignore"):
        s_min = np.minimum(np.min(np.where(after, y, np.inf), axis=1), target)
        s_max = np.maximum(np.max(np.where(after, y, -np.inf), axis=1), target)
    # + 0.0: a response that never goes below its start reports 0, not -0
    undershoot = np.maximum(0.0, -np.min(progress, axis=1)) * 100.0 + 0.0

    def figure(v: np.ndarray) -> np.ndarray:
        return np.where(stable, np.where(zero, 0.0, v), np.nan)

    return {
        "overshoot_pct": figure(overshoot),
        "rise_time_s": figure(rise),
        "settling_time_s": figure(settle),
        "settled": np.where(zero, True, settled) & stable,
        "final_error": np.where(stable, final_error, np.nan),
        "undershoot_pct": figure(undershoot),
        "peak": np.where(stable, y[rows, i_peak], np.nan),
        "peak_time_s": figure(t[i_peak] - t[0]),
        "settling_min": np.where(stable & any_hi, s_min, np.nan),
        "settling_max": np.where(stable & any_hi, s_max, np.nan),
        "steady_state": np.where(stable, target, np.nan),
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


def run_step_figures(
    t: np.ndarray, y: np.ndarray, target: float, run_stable: bool
) -> tuple[dict[str, Any], Any, bool]:
    """One run's step figures as a scenario's metrics report them: None unless stable.

    The run is stable when the simulation kept it bounded (``run_stable``) and
    :func:`step_metrics` finds its output finite; an unstable run's figures are None
    (JSON null), and it is never settled.

    Parameters
    ----------
    t : (K,) ndarray, s
        Sample times.
    y : (K,) ndarray
        The run's output, any unit.
    target : float
        The output's target, the unit of ``y``.
    run_stable : bool
        The simulator's verdict for the run (``Trajectory.stable[b]``).

    Returns
    -------
    figures : dict
        ``overshoot_pct``, ``settling_time_s``, ``settled``, ``rise_time_s``, in the
        order the scenarios' metrics list them.
    final_error : float or None
        ``y[-1] - target``, the unit of ``y`` (the caller converts it), None unless stable.
    stable : bool
    """
    m = step_metrics(t, y, target)
    stable = bool(run_stable) and m["stable"]
    figures = {
        "overshoot_pct": m["overshoot_pct"] if stable else None,
        "settling_time_s": m["settling_time_s"] if stable else None,
        "settled": m["settled"] and stable,
        "rise_time_s": m["rise_time_s"] if stable else None,
    }
    return figures, m["final_error"] if stable else None, stable
