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
    "window_second_moment",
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


def window_second_moment(half_window: int, offset: Sequence[float] = (0.0, 0.0)) -> float:
    """``sum((x - cx)**2)`` over a square window of ``(2 h + 1)**2`` pixels, px**2.

    ``x`` runs over the pixel columns ``-h .. h`` of the window and ``cx`` is the
    centroid's position relative to the window centre (``offset[0]``); by symmetry
    the same holds for rows with ``offset[1]``, so the value returned is for ``u``.

    Parameters
    ----------
    half_window : int
        ``h``, px (window side ``2 h + 1``).
    offset : (2,) sequence of float
        Centroid minus window centre, px.
    """
    h = int(half_window)
    if h < 1:
        raise InputError("half_window", "an integer >= 1", half_window)
    x = np.arange(-h, h + 1, dtype=float)
    side = 2 * h + 1
    return float(side * np.sum((x - float(offset[0])) ** 2))


def centroid_std(
    sigma: float,
    contrast: float,
    radius_px: float,
    half_window: int,
    *,
    offset: Sequence[float] = (0.0, 0.0),
    background_pixels: int | None = None,
) -> float:
    """Standard deviation of one coordinate of an intensity-weighted centroid, px.

    For the estimator of :func:`servocell.imaging.features.weighted_centroid`:
    ``cx = sum(x_i w_i) / sum(w_i)`` with ``w_i = I_i - b`` over a square window of
    ``(2 h + 1)**2`` pixels and ``b`` the mean of its ``n_b`` border pixels.
    Linearizing in the pixel noise ``n_i`` (independent, std ``sigma``)::

        d cx = sum(a_i n_i) / S,   a_i = (x_i - cx) - [i on border] D / n_b,
        D = sum(x_i - cx),          S = sum(w_i) = contrast * pi * radius**2,

    so ``var(cx) = sigma**2 sum(a_i**2) / S**2``. For a window centred on the
    marker ``D = 0`` and this is ``sigma**2 sum((x_i - cx)**2) / S**2``; an offset
    ``e`` of the window centre adds ``D**2 / n_b`` to ``sum(a_i**2)``, about
    ``1.5 e**2 / h`` relatively (under 1 % on average for integer-placed windows).
    The error of the denominator ``S`` is of second order and neglected.

    Parameters
    ----------
    sigma : float
        Pixel noise standard deviation, grey levels, >= 0.
    contrast : float
        Marker level minus background level, grey levels, > 0 (the sum of weights
        ``S`` is ``contrast * pi * radius_px**2``).
    radius_px : float
        Equivalent radius of the marker's image, px, > 0.
    half_window : int
        Half side ``h`` of the estimation window, px.
    offset : (2,) sequence of float
        Centroid minus window centre, px (0 for the centred formula).
    background_pixels : int, optional
        ``n_b``; default the window border, ``8 h``.

    Returns
    -------
    float
        Standard deviation of ``u`` (the same for ``v`` at the same offset), px.
    """
    s = finite_float("sigma", sigma)
    if s < 0.0:
        raise InputError("sigma", "a standard deviation >= 0", sigma)
    c = positive("contrast", contrast)
    r = positive("radius_px", radius_px)
    h = int(half_window)
    if h < 1:
        raise InputError("half_window", "an integer >= 1", half_window)
    nb = 8 * h if background_pixels is None else int(background_pixels)
    side = 2 * h + 1
    D = -side * side * float(offset[0])  # sum(x_i - cx), x measured from the window centre
    moment = window_second_moment(h, offset) + D * D / nb
    S = c * np.pi * r * r
    return float(s * np.sqrt(moment) / S)


def images_required_for_centroid(
    sigma: float, threshold_px: float, contrast: float, radius_px: float, half_window: int
) -> int:
    """Frames to average so a marker centroid's std falls to ``threshold_px``.

    ``images_required(centroid_std(sigma, contrast, radius_px, half_window),
    threshold_px)``.

    Parameters
    ----------
    sigma : float
        Pixel noise std of one frame, grey levels.
    threshold_px : float
        Required std of each centroid coordinate, px, > 0.
    contrast, radius_px, half_window
        See :func:`centroid_std`.
    """
    return images_required(centroid_std(sigma, contrast, radius_px, half_window), threshold_px)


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
