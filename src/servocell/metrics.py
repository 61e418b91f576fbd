"""Step-response figures, with the definitions the whole project uses.

- distance: from the output at t = 0 (disturbance included) to the target;
- overshoot: the largest excursion past the target, in % of the distance;
- rise time: the first time 90 % of the distance is covered;
- settling time: the last time the output is outside a band of 2 % of the distance
  around the target; ``None`` (and ``settled: False``) when the run is still outside
  the band at the horizon.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from servocell._validate import as_array


def step_metrics(
    t: np.ndarray, y: np.ndarray, target: float, *, band: float = 0.02
) -> dict[str, Any]:
    """Overshoot, rise time, settling time and final error of one response.

    Parameters
    ----------
    t : (K,) ndarray, s
        Increasing sample times; ``t[0]`` is the start of the move.
    y : (K,) ndarray
        The output, any unit.
    target : float
        The target of the output, same unit as ``y``.
    band : float
        Settling band as a fraction of the distance.

    Returns
    -------
    dict
        ``overshoot_pct``, ``rise_time_s``, ``settling_time_s``, ``settled``,
        ``final_error`` (same unit as ``y``, signed as ``y[-1] - target``) and
        ``stable`` (False when ``y`` holds a non-finite value; the figures are then
        ``None``).
    """
    t = as_array("t", t, (None,))
    y = as_array("y", y, (t.size,), finite=False)
    if not np.all(np.isfinite(y)):
        return {
            "overshoot_pct": None,
            "rise_time_s": None,
            "settling_time_s": None,
            "settled": False,
            "final_error": None,
            "stable": False,
        }
    distance = target - y[0]
    final_error = float(y[-1] - target)
    if distance == 0.0:
        return {
            "overshoot_pct": 0.0,
            "rise_time_s": 0.0,
            "settling_time_s": 0.0,
            "settled": True,
            "final_error": final_error,
            "stable": True,
        }
    # progress: 0 at the start, 1 at the target, > 1 past it
    progress = (y - y[0]) / distance
    overshoot = max(0.0, float(np.max(progress)) - 1.0) * 100.0
    risen = np.nonzero(progress >= 0.9)[0]
    rise = None
    if risen.size:
        i = int(risen[0])
        rise = float(t[0]) if i == 0 else _crossing(t, progress, i - 1, 0.9)
    deviation = np.abs(progress - 1.0)
    outside = np.nonzero(deviation > band)[0]
    if outside.size == 0:
        settling, settled = float(t[0]), True
    elif outside[-1] == t.size - 1:
        settling, settled = None, False
    else:
        # the band is crossed between the last sample outside it and the next one
        settling, settled = _crossing(t, deviation, int(outside[-1]), band), True
    return {
        "overshoot_pct": overshoot,
        "rise_time_s": None if rise is None else rise - float(t[0]),
        "settling_time_s": None if settling is None else settling - float(t[0]),
        "settled": settled,
        "final_error": final_error,
        "stable": True,
    }


def _crossing(t: np.ndarray, x: np.ndarray, i: int, level: float) -> float:
    """Time at which ``x`` crosses ``level`` between samples ``i`` and ``i + 1`` (linear)."""
    x0, x1 = x[i], x[i + 1]
    w = 0.0 if x1 == x0 else float(np.clip((level - x0) / (x1 - x0), 0.0, 1.0))
    return float(t[i] + w * (t[i + 1] - t[i]))
