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

from servocell._validate import finite_float, positive, whole
from servocell.errors import InputError

__all__ = [
    "average_images",
    "centroid_std",
    "images_required",
    "images_required_for_centroid",
    "mean_of_noisy_frames",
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


#: Largest noise block drawn and reduced at once (values): a few hundred kB, so the
#: temporaries stay in cache and are reused instead of freshly mapped each draw.
_BLOCK_VALUES = 1 << 16


def mean_of_noisy_frames(
    image: np.ndarray,
    sigma: float,
    frames: int,
    trials: int,
    rng: np.random.Generator,
    *,
    bits: int = 8,
) -> np.ndarray:
    """Means of ``frames`` quantized noisy frames of one view, for ``trials`` trials.

    The same numbers, bit for bit, and the same draws from ``rng`` as::

        noise = rng.standard_normal((trials, frames, H, W), dtype=np.float32)
        stack = quantize(image + sigma * noise, bits)
        means = np.stack([average_images(s) for s in stack])

    computed in cache-sized blocks without the ``(trials, frames, H, W)``
    temporaries: a quantized frame holds whole grey levels, so the sum over the
    frames is exact in float64 whatever its order, and one division by ``frames``
    gives :func:`average_images`' mean.

    Parameters
    ----------
    image : (H, W) array_like
        Noise-free grey levels, 8-bit scale (added in float64, the noise in float32
        scaled by ``sigma`` first, as in the expression above).
    sigma : float
        Read-noise standard deviation, grey levels, >= 0.
    frames : int
        Frames averaged per trial, >= 1.
    trials : int
        Independent trials, >= 1.
    rng : numpy.random.Generator
        Random source (``trials * frames * H * W`` float32 standard normals drawn).
    bits : {8, 16}
        Quantization depth (see :func:`~servocell.imaging.noise.quantize`).

    Returns
    -------
    (trials, H, W) ndarray of float64
        Each trial's mean frame, in quantized grey levels (8-bit: 0..255; 16-bit:
        0..65535).
    """
    img = np.asarray(image, dtype=np.float64)
    if img.ndim != 2 or not np.all(np.isfinite(img)):
        raise InputError("image", "a finite 2-D (H, W) image", f"shape {img.shape}")
    s = finite_float("sigma", sigma)
    if s < 0.0:
        raise InputError("sigma", "a standard deviation >= 0", sigma)
    for name, v in (("frames", frames), ("trials", trials)):
        whole(name, v, 1, "a whole number >= 1")
    if not isinstance(rng, np.random.Generator):
        raise InputError("rng", "a numpy.random.Generator", rng)
    if bits == 8:
        scale, top = None, 255.0
    elif bits == 16:
        scale, top = 257.0, 65535.0
    else:
        raise InputError("bits", "8 or 16", bits)
    n, T = int(frames), int(trials)
    per_trial = n * img.size
    block = max(1, min(T, _BLOCK_VALUES // per_trial))
    noise = np.empty((block, n, *img.shape), np.float32)
    level = np.empty((block, n, *img.shape), np.float64)
    out = np.empty((T, *img.shape), np.float64)
    for t0 in range(0, T, block):
        k = min(block, T - t0)
        z, x = noise[:k], level[:k]
        # consecutive draws continue one stream: the values of one (T, n, H, W) draw
        rng.standard_normal(dtype=np.float32, out=z)
        np.multiply(z, s, out=z)  # sigma * noise in float32, as the expression
        np.add(img, z, out=x)  # then added to the float64 image
        if scale is not None:
            np.multiply(x, scale, out=x)
        np.rint(x, out=x)
        np.clip(x, 0.0, top, out=x)
        np.sum(x, axis=1, out=out[t0 : t0 + k])
    out /= n
    return out
