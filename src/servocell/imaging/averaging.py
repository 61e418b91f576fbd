"""Image averaging (paper Section 2.3, Eqs. 8-9) and what it buys in feature precision.

Averaging ``N`` frames of the same view keeps the image and divides the standard
deviation of uncorrelated zero-mean noise by ``sqrt(N)`` (Eq. 9; Eq. 8 should read
``var(z_i) = E(z_i**2) = sigma**2``). Any quantity linear in the pixels, such as the
intensity-weighted marker centroid of :mod:`servocell.imaging.features` to first
order, inherits the same law, so the number of frames needed for a given precision
is ``N = ceil((sigma / threshold)**2)`` with ``sigma`` and ``threshold`` standard
deviations of the same quantity (:func:`images_required`). :func:`centroid_std`
converts a pixel noise level into the standard deviation of a centroid, so the
threshold can be given in pixels of feature position
(:func:`images_required_for_centroid`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from servocell._validate import finite_float, positive
from servocell.errors import InputError

__all__ = [
    "average_images",
    "centroid_std",
    "images_required",
    "images_required_for_centroid",
]


def images_required(sigma: float, threshold: float) -> int:
    """Number of frames to average so the noise std falls to ``threshold`` (Eq. 9).

    ``N = ceil((sigma / threshold)**2)``, at least 1: the standard deviation of the
    mean of ``N`` frames is ``sigma / sqrt(N) <= threshold``.

    Parameters
    ----------
    sigma : float
        Standard deviation of the quantity in one frame (grey levels for pixel
        noise, px for a feature position, ...), >= 0.
    threshold : float
        Required standard deviation of the same quantity, same unit, > 0.

    Returns
    -------
    int
        Frames to average, >= 1.

    Raises
    ------
    InputError
        ``sigma`` negative or not finite (field ``sigma``); ``threshold`` <= 0 or not
        finite (field ``threshold``).
    """
    s = finite_float("sigma", sigma)
    if s < 0.0:
        raise InputError("sigma", "a standard deviation >= 0", sigma)
    t = positive("threshold", threshold)
    ratio2 = (s / t) ** 2
    # a ratio that is an exact square up to rounding (0.3 / 0.1) must not add a frame
    n = math.ceil(ratio2 * (1.0 - 4.0 * np.finfo(float).eps))
    return max(1, int(n))


def centroid_std(
    sigma: float,
    contrast: float,
    radius_px: float,
    *,
    background: float | None = None,
    half_window: int | None = None,
    support_radius: float | None = None,
    offset: Sequence[float] = (0.0, 0.0),
) -> float:
    """Standard deviation of one coordinate of a marker's centroid estimate, px.

    For the estimator of :func:`servocell.imaging.features.weighted_centroid`:
    ``cx = sum_in(x_i w_i) / S`` over the support disc, ``S = sum_in(w_i)``,
    ``w_i = I_i - (b + b_x x_i + b_y y_i)`` with the background plane fitted by
    least squares to the ring pixels, ``(b, b_x, b_y) = F I_ring`` (``F`` the (3,
    n_ring) pseudo-inverse). Linearizing in the pixel noise ``n_i`` (independent,
    std ``sigma``) around the noise-free centroid ``cx``::

        S d cx = sum_in (x_i - cx) n_i - c . F n_ring,
        c = (sum_in (x_i - cx), sum_in (x_i - cx) x_i, sum_in (x_i - cx) y_i),

    so ``var(cx) = sigma**2 (sum_in (x_i - cx)**2 + |F^T c|**2) / S**2`` with
    ``S = contrast * pi * radius**2``. For the plain centroid over a window with a
    known background this reduces to ``sigma**2 sum((x - cx)**2) / S**2``; the second
    term is the price of estimating the background plane.

    With flat-fielding (weights times ``b / B``, the default of
    :func:`~servocell.imaging.features.find_markers`), the noise of the fitted
    gradient also tilts the marker's own signal ``s_i``: ``d w_i`` gains
    ``-s_i (d b_x x_i + d b_y y_i) / b``, which adds
    ``(sum_in (x_i - cx) x_i s_i / b) = contrast pi r**4 / (4 b)`` to the ``b_x``
    entry of ``c``. Pass ``background = b`` to include it (it grows with the
    contrast-to-background ratio: a bright marker on a black background gains
    accuracy from flat-fielding but pays in precision). The scaling ``b / B``
    itself (within ~1 % of 1) and the error of ``S`` are of second order. The same
    value holds for ``v`` (swap ``x`` and ``y`` and the offset components).

    Parameters
    ----------
    sigma : float
        Pixel noise standard deviation, grey levels, >= 0.
    contrast : float
        Marker level minus background level, grey levels, > 0.
    radius_px : float
        Equivalent radius of the marker's image, px, > 0.
    background : float, optional
        Background level ``b``, grey levels, > 0, when the estimate is
        flat-fielded (``find_markers``' default); ``None`` for
        ``weighted_centroid(..., flat_field=False)``.
    half_window : int, optional
        Window half side, px; default ``half_window_for(radius_px)``.
    support_radius : float, optional
        Support disc radius, px; default ``support_radius_for(radius_px)``.
    offset : (2,) sequence of float
        Centroid minus window centre ``(du, dv)``, px (up to 0.5 when windows sit at
        integer pixels; its effect is a fraction of a percent).

    Returns
    -------
    float
        Standard deviation of ``u``, px.
    """
    from servocell.imaging.features import (
        half_window_for,
        support_radius_for,
        window_geometry,
    )

    s = finite_float("sigma", sigma)
    if s < 0.0:
        raise InputError("sigma", "a standard deviation >= 0", sigma)
    c = positive("contrast", contrast)
    r = positive("radius_px", radius_px)
    h = half_window_for(r) if half_window is None else int(half_window)
    if h < 1:
        raise InputError("half_window", "an integer >= 1", half_window)
    sup = (
        support_radius_for(r)
        if support_radius is None
        else positive("support_radius", support_radius)
    )
    x, y, inner, _ring, fit = window_geometry(h, sup)
    dx = x[inner] - float(offset[0])
    coupling = np.array([dx.sum(), (dx * x[inner]).sum(), (dx * y[inner]).sum()])
    if background is not None:
        coupling[1] += c * np.pi * r**4 / (4.0 * positive("background", background))
    ring_gain = coupling @ fit  # (n_ring,)
    S = c * np.pi * r * r
    return float(s * np.sqrt(np.sum(dx**2) + np.sum(ring_gain**2)) / S)


def images_required_for_centroid(
    sigma: float,
    threshold_px: float,
    contrast: float,
    radius_px: float,
    background: float | None = None,
) -> int:
    """Frames to average so a marker centroid's std falls to ``threshold_px``.

    ``images_required(centroid_std(sigma, contrast, radius_px, background=background),
    threshold_px)`` for
    the default window of :func:`servocell.imaging.features.find_markers`.

    Parameters
    ----------
    sigma : float
        Pixel noise std of one frame, grey levels.
    threshold_px : float
        Required std of each centroid coordinate, px, > 0.
    contrast, radius_px, background
        See :func:`centroid_std`.
    """
    return images_required(
        centroid_std(sigma, contrast, radius_px, background=background), threshold_px
    )


def average_images(stack: np.ndarray | Sequence[np.ndarray]) -> np.ndarray:
    """Pixel-wise mean of frames of the same view.

    Parameters
    ----------
    stack : (N, H, W) array_like, or a sequence of N (H, W) images
        Frames (any numeric dtype), N >= 1.

    Returns
    -------
    (H, W) ndarray of float64
        The mean, in the frames' grey levels, not re-quantized (re-rounding would
        put back the quantization noise the averaging removed).
    """
    arr = np.asarray(stack)
    if arr.ndim != 3 or arr.shape[0] < 1:
        raise InputError("stack", "an (N, H, W) stack with N >= 1", f"shape {arr.shape}")
    if not np.issubdtype(arr.dtype, np.number):
        raise InputError("stack", "numeric frames", arr.dtype)
    out = arr.mean(axis=0, dtype=np.float64)
    if not np.all(np.isfinite(out)):
        raise InputError("stack", "finite grey levels", "NaN or inf")
    return out
