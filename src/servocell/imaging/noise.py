"""Camera noise: a seeded sensor model and a single-image noise-level estimator.

Sensor model (:func:`add_noise`): per-pixel Gaussian read noise of standard
deviation ``sigma`` grey levels, optional signal-dependent shot noise (variance
``shot_gain * signal``, the Gaussian limit of Poisson photon counts), then optional
quantization to 8 or 16 bits with clipping. The read-noise level may vary with the
camera pose through a smooth :class:`NoiseField` (paper Section 4.2: light level and
temperature change as the camera moves).

Estimator (:func:`estimate_noise_sigma`): Immerkær's Laplacian-difference estimator
restricted to pixels away from edges (see its docstring for the choice and
references).

Grey levels are on the 8-bit scale throughout (0..255) unless an integer image of
another depth is passed in, in which case results are in that image's units.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from servocell._validate import as_array, finite_float, positive
from servocell.errors import InputError

__all__ = [
    "QUANTIZATION_SIGMA",
    "NoiseField",
    "add_noise",
    "apply_noise",
    "estimate_noise_sigma",
    "laplacian_noise_sigma",
    "quantize",
]

#: Standard deviation of the rounding error of a quantizer of unit step, sqrt(1/12):
#: what 8-bit quantization adds (in quadrature) to the noise, in grey levels, once
#: sigma is large enough (>~ 0.5) for the rounding errors to be uniform.
QUANTIZATION_SIGMA = float(np.sqrt(1.0 / 12.0))

# Immerkær's mask: the difference of two Laplacians, outer([1, -2, 1], [1, -2, 1]);
# its response to white noise of std sigma has std 6 sigma (sum of squares 36).
_IMMERKAER = np.array([[1.0, -2.0, 1.0], [-2.0, 4.0, -2.0], [1.0, -2.0, 1.0]], np.float32)


@dataclass(frozen=True)
class NoiseField:
    """Smooth read-noise level as a function of the camera position (Section 4.2).

    Two physical causes, both smooth in space:

    - light: a lamp at ``lamp_position`` gives an illuminance falling as
      ``1 / (1 + d**2 / lamp_reach**2)`` with the distance ``d``; the camera's
      auto-gain compensates by ``gain = E_ref / E``, amplifying the read noise;
    - temperature: it rises by ``temperature_gradient`` K/m along world ``+z``
      (warm air under the ceiling) from ``reference_height``; the dark-current noise
      variance doubles every ``doubling_K`` kelvin and is ``dark_fraction`` of the
      read-noise variance at the reference.

    ``sigma(p) = read_sigma * gain(p) * sqrt((1 + dark_fraction * 2**(dT / doubling_K))
    / (1 + dark_fraction))``, so ``sigma = read_sigma`` at the lamp distance
    ``reference_distance`` and the reference height.

    Parameters
    ----------
    read_sigma : float
        Noise level at the reference conditions, grey levels (8-bit scale).
    lamp_position : (3,) tuple of float
        Lamp position, world frame, m.
    lamp_reach : float
        Distance at which the illuminance has halved, m.
    reference_distance : float
        Lamp distance of the reference conditions, m.
    temperature_gradient : float
        K per m of height.
    reference_height : float
        World z of the reference conditions, m.
    dark_fraction : float
        Dark-noise variance over read-noise variance at the reference.
    doubling_K : float
        Temperature rise that doubles the dark-noise variance, K.
    """

    read_sigma: float = 2.0
    lamp_position: tuple[float, float, float] = (1.5, 0.0, 2.5)
    lamp_reach: float = 1.0
    reference_distance: float = 1.0
    temperature_gradient: float = 3.0
    reference_height: float = 1.0
    dark_fraction: float = 0.3
    doubling_K: float = 6.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "read_sigma", positive("read_sigma", self.read_sigma))
        lamp = as_array("lamp_position", self.lamp_position, (3,))
        object.__setattr__(self, "lamp_position", tuple(float(x) for x in lamp))
        for name in ("lamp_reach", "doubling_K"):
            object.__setattr__(self, name, positive(name, getattr(self, name)))
        for name in ("reference_distance", "temperature_gradient", "reference_height"):
            object.__setattr__(self, name, finite_float(name, getattr(self, name)))
        frac = finite_float("dark_fraction", self.dark_fraction)
        if frac < 0.0:
            raise InputError("dark_fraction", "a value >= 0", self.dark_fraction)
        object.__setattr__(self, "dark_fraction", frac)

    def sigma(self, pose: np.ndarray) -> np.ndarray | float:
        """Noise level, grey levels, at camera pose(s).

        Parameters
        ----------
        pose : (4, 4) or (..., 4, 4) array_like, or (..., 3) positions
            Camera pose(s) ``T_world_camera`` (only the position matters), or the
            camera position(s) in the world frame, m.

        Returns
        -------
        float or (...,) ndarray
            Read-noise standard deviation, grey levels (8-bit scale).
        """
        arr = as_array("pose", pose)
        if arr.shape[-2:] == (4, 4):
            p = arr[..., :3, 3]
        elif arr.shape[-1:] == (3,):
            p = arr
        else:
            raise InputError("pose", "(..., 4, 4) poses or (..., 3) positions", arr.shape)
        d2 = np.sum((p - np.asarray(self.lamp_position)) ** 2, axis=-1)
        reach2 = self.lamp_reach**2
        gain = (1.0 + d2 / reach2) / (1.0 + self.reference_distance**2 / reach2)
        dT = self.temperature_gradient * (p[..., 2] - self.reference_height)
        dark = (1.0 + self.dark_fraction * 2.0 ** (dT / self.doubling_K)) / (
            1.0 + self.dark_fraction
        )
        out = self.read_sigma * gain * np.sqrt(dark)
        return float(out) if np.ndim(out) == 0 else out


def quantize(image: np.ndarray, bits: int = 8) -> np.ndarray:
    """Round and clip an 8-bit-scale float image to integers of ``bits`` depth.

    Parameters
    ----------
    image : ndarray
        Grey levels on the 8-bit scale (0..255), any shape.
    bits : {8, 16}
        Output depth. 16 bits maps 255 to 65535 (factor 257), so one 8-bit grey
        level is 257 16-bit steps.

    Returns
    -------
    ndarray of uint8 or uint16
    """
    if bits == 8:
        return np.clip(np.rint(image), 0, 255).astype(np.uint8)
    if bits == 16:
        return np.clip(np.rint(np.asarray(image) * 257.0), 0, 65535).astype(np.uint16)
    raise InputError("bits", "8 or 16", bits)


def add_noise(
    image: np.ndarray,
    sigma: float | np.ndarray,
    rng: np.random.Generator | int | None,
    *,
    shot_gain: float = 0.0,
    bits: int | None = 8,
    size: int | Sequence[int] | None = None,
) -> np.ndarray:
    """Noisy camera frame(s) of a noise-free image.

    Parameters
    ----------
    image : (H, W) array_like
        Noise-free grey levels, 8-bit scale.
    sigma : float or (H, W) array_like
        Read-noise standard deviation, grey levels (e.g. ``NoiseField.sigma(pose)``;
        an array gives spatially varying noise), >= 0.
    rng : numpy.random.Generator or int or None
        Random source, or a seed for ``numpy.random.default_rng``.
    shot_gain : float
        Shot-noise variance per grey level of signal: the total variance is
        ``sigma**2 + shot_gain * image`` (a Poisson count of ``image / shot_gain``
        electrons, seen in grey levels, in its Gaussian limit). 0: no shot noise.
    bits : {8, 16} or None
        Quantize (with clipping) to uint8 / uint16 (see :func:`quantize`); ``None``
        returns float32 grey levels, unclipped: noise without quantization.
    size : int or tuple of int, optional
        Number of frames (leading dimensions): ``size=N`` returns (N, H, W).

    Returns
    -------
    ndarray
        (H, W) or (*size, H, W): uint8, uint16 or float32.
    """
    raw = np.asarray(image)
    if raw.dtype == np.float32:
        # the renderer's own type: checked as is, no float64 copy of a 1.3 Mpx frame
        # (float32 -> float64 -> float32 is exact, so the result is the same)
        img = raw
        if not np.all(np.isfinite(img)):
            raise InputError("image", "a numeric array of finite values", "NaN or inf")
    else:
        img = as_array("image", image)
    if img.ndim != 2:
        raise InputError("image", "a 2-D (H, W) image", f"shape {img.shape}")
    sig = as_array("sigma", sigma)
    if np.any(sig < 0.0):
        raise InputError("sigma", "a standard deviation >= 0", sigma)
    gain = finite_float("shot_gain", shot_gain)
    if gain < 0.0:
        raise InputError("shot_gain", "a value >= 0", shot_gain)
    gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    lead = () if size is None else ((int(size),) if np.ndim(size) == 0 else tuple(size))
    draws = gen.standard_normal((*lead, *img.shape), dtype=np.float32)
    return apply_noise(img, sig, draws, shot_gain=gain, bits=bits)


def apply_noise(
    image: np.ndarray,
    sigma: float | np.ndarray,
    draws: np.ndarray,
    *,
    shot_gain: float = 0.0,
    bits: int | None = 8,
) -> np.ndarray:
    """The frame(s) :func:`add_noise` makes from these standard-normal ``draws``.

    ``add_noise(image, sigma, rng)`` is ``apply_noise(image, sigma,
    rng.standard_normal(image.shape, dtype=np.float32))``: drawing apart from the
    arithmetic lets a caller take the draws in stream order and do the rest
    elsewhere (another thread). Only shapes and the draws' type are checked (the
    values are :func:`add_noise`'s to check); ``draws`` is overwritten, and with
    ``bits=None`` it is the array returned.

    Parameters
    ----------
    image : (H, W) ndarray
        Noise-free grey levels, 8-bit scale.
    sigma : float or (H, W) ndarray
        Read-noise standard deviation, grey levels, >= 0.
    draws : (..., H, W) ndarray of float32
        Standard-normal draws, one per pixel of each frame (consumed: scaled in place).
    shot_gain : float
        As in :func:`add_noise`.
    bits : {8, 16} or None
        As in :func:`add_noise`.

    Returns
    -------
    ndarray
        The shape of ``draws``: uint8, uint16 or float32.
    """
    img = np.asarray(image)
    sig = np.asarray(sigma, dtype=float)
    # cheap checks only (the arithmetic is the hot path; add_noise checks the values)
    if draws.dtype != np.float32 or draws.shape[draws.ndim - img.ndim :] != img.shape:
        raise InputError(
            "draws", f"float32 draws of shape (..., {img.shape})", f"{draws.dtype} {draws.shape}"
        )
    if sig.ndim and sig.shape != img.shape:
        raise InputError("sigma", f"a number or an array of shape {img.shape}", sig.shape)
    if shot_gain == 0.0 and sig.ndim == 0:
        # one read-noise level, no shot noise: sqrt(sigma^2 + 0 * image) is sigma^2's
        # root in every pixel, so a scalar gives the same products as the full map
        std = np.sqrt(sig**2 + 0.0).astype(np.float32)
    else:
        std = np.sqrt(sig**2 + shot_gain * np.clip(img.astype(float), 0.0, None)).astype(
            np.float32
        )
    # in place, the same float32 products and sums as img + std * draws
    draws *= std
    draws += img.astype(np.float32, copy=False)
    if bits is None:
        return draws
    if bits == 8:
        np.rint(draws, out=draws)
        np.clip(draws, 0, 255, out=draws)
        return draws.astype(np.uint8)
    return quantize(draws, bits)


def laplacian_noise_sigma(image: np.ndarray, mask: np.ndarray | None = None) -> float:
    """Immerkær's estimator over all interior pixels (or those in ``mask``).

    ``sigma = sqrt(pi / 2) / 6 * mean(|I * N|)`` with ``N`` the 3x3 difference of
    Laplacians (J. Immerkær, "Fast noise variance estimation", *Computer Vision and
    Image Understanding* 64(2):300-302, 1996). Unbiased for white Gaussian noise on
    an image whose mixed fourth derivative is zero; biased upwards by edges and
    corners. Exposed for comparison; use :func:`estimate_noise_sigma`.

    Parameters
    ----------
    image : (H, W) array_like
        Grey levels.
    mask : (H - 2, W - 2) array_like of bool, optional
        Interior pixels to use.

    Returns
    -------
    float
        Noise standard deviation, in the image's grey levels.
    """
    resp = _immerkaer_response(_as_image(image))
    a = np.abs(resp) if mask is None else np.abs(resp[np.asarray(mask, bool)])
    if a.size == 0:
        raise InputError("mask", "at least one selected pixel", "none")
    return float(np.sqrt(np.pi / 2.0) / 6.0 * np.mean(a, dtype=np.float64))


def _as_image(image: np.ndarray) -> np.ndarray:
    arr = np.asarray(image)
    if arr.ndim != 2 or min(arr.shape) < 8:
        raise InputError("image", "a 2-D image of at least 8 x 8 pixels", f"shape {arr.shape}")
    img = arr.astype(np.float32, copy=False)
    if arr.dtype.kind not in "iub" and not np.all(np.isfinite(img)):  # integers are finite
        raise InputError("image", "finite grey levels", "NaN or inf")
    return img


def _immerkaer_response(img: np.ndarray) -> np.ndarray:
    return cv2.filter2D(img, cv2.CV_32F, _IMMERKAER)[1:-1, 1:-1]


def _gradient_kernels(smoothing_px: float) -> tuple[np.ndarray, np.ndarray, float]:
    """Gaussian and Gaussian-derivative 1-D kernels and the gradient's noise gain."""
    half = int(np.ceil(3.0 * smoothing_px))
    k = np.arange(-half, half + 1, dtype=np.float64)
    g = np.exp(-0.5 * (k / smoothing_px) ** 2)
    g /= g.sum()
    dg = k * g
    dg /= np.sum(k * dg)  # unit response to a ramp of slope 1 grey level / px
    # each gradient component of white noise of unit std has std sqrt(sum dg^2 sum g^2);
    # the two components are uncorrelated (odd times even kernel sums to zero)
    gain = float(np.sqrt(np.sum(dg**2) * np.sum(g**2)))
    return g.astype(np.float32), dg.astype(np.float32), gain


def estimate_noise_sigma(
    image: np.ndarray,
    *,
    edge_threshold: float = 5.0,
    smoothing_px: float = 1.5,
    margin_px: int = 2,
    return_mask: bool = False,
) -> float | tuple[float, np.ndarray]:
    """Noise standard deviation from a single image, robust to sharp edges.

    The estimator is Immerkær's fast noise-variance estimator (J. Immerkær, "Fast
    noise variance estimation", *Computer Vision and Image Understanding*
    64(2):300-302, 1996): the image is filtered with the difference of two
    Laplacians ``N = [[1, -2, 1], [-2, 4, -2], [1, -2, 1]]``, which cancels any
    locally bilinear (and any purely horizontal or vertical) signal, and
    ``sigma = sqrt(pi / 2) / 6 * mean(|I * N|)``. Alone it is biased upwards by
    edges, corners and curved contours, which a marker image is made of. As in the
    adaptive-edge variant of S.-C. Tai and S.-M. Yang ("A fast method for image
    noise estimation using Laplacian operator and adaptive edge detection", Proc.
    3rd ISCCSP, 2008, pp. 1077-1081), the mean is taken only over pixels away from
    edges. Where Tai and Yang exclude a fixed fraction (10 %) of the pixels with the
    largest Sobel gradient, which also removes the noisiest pixels of flat regions
    and biases the estimate low, the threshold here is *calibrated to the noise*:

    1. a first estimate ``sigma0 = 1.4826 * median(|I * N|) / 6`` (the median is
       barely moved by the few percent of edge pixels);
    2. edge pixels are those whose Gaussian-derivative gradient (scale
       ``smoothing_px``) exceeds ``edge_threshold`` times its own noise standard
       deviation for ``sigma0`` (a 5-sigma test: about 4e-6 false alarms per pixel
       of a flat region, so flat regions are kept whole and unbiased);
    3. the edge mask is dilated by ``margin_px`` plus the mask's 1-px reach, and
       Immerkær's mean is taken over the pixels left; steps 2-3 are repeated once
       with that estimate.

    The smoothed gradient is odd and ``N`` even about a pixel, so in flat regions
    the selection is statistically independent of the values being averaged. Smooth
    shading (vignetting) is not detected as edge and is cancelled by ``N``.
    Accuracy on rendered marker images with constant noise: within about 1 % for
    sigma from 0.5 to 20 grey levels (see ``tests/imaging``). On an 8-bit image the
    estimate includes the rounding noise: ``sqrt(sigma**2 + 1/12)`` for sigma
    above about 0.5 (:data:`QUANTIZATION_SIGMA`; +15 % at sigma = 0.5, +4 % at 1,
    +1 % at 2), and clipping at 0 or 255 removes noise where the signal is within
    about 2 sigma of either end (-2.6 % at sigma = 20 on a background of 40).

    Parameters
    ----------
    image : (H, W) array_like
        Grey levels (float, uint8 or uint16), H, W >= 8.
    edge_threshold : float
        Edge test, in standard deviations of the gradient noise.
    smoothing_px : float
        Scale of the Gaussian-derivative gradient, px.
    margin_px : int
        Extra dilation of the edge mask, px.
    return_mask : bool
        Also return the (H, W) boolean mask of pixels used.

    Returns
    -------
    float
        Noise standard deviation, in the image's grey levels. (With
        ``return_mask``: ``(sigma, mask)``.)
    """
    img = _as_image(image)
    k_edge = positive("edge_threshold", edge_threshold)
    smooth = positive("smoothing_px", smoothing_px)
    margin = int(margin_px)
    if margin < 0:
        raise InputError("margin_px", "an integer >= 0", margin_px)
    absr = np.abs(_immerkaer_response(img))
    c = float(np.sqrt(np.pi / 2.0) / 6.0)
    # the median of a subsample is as good a first guess and 10x cheaper
    sigma = 1.4826 / 6.0 * float(np.median(absr[::3, ::3]))
    g, dg, gain = _gradient_kernels(smooth)
    gx = cv2.sepFilter2D(img, cv2.CV_32F, dg, g, borderType=cv2.BORDER_REFLECT)
    gy = cv2.sepFilter2D(img, cv2.CV_32F, g, dg, borderType=cv2.BORDER_REFLECT)
    # gx * gx + gy * gy in place (the same float32 roundings, no 5 MB temporaries),
    # then the interior only
    np.multiply(gx, gx, out=gx)
    np.multiply(gy, gy, out=gy)
    mag2 = np.add(gx, gy, out=gx)[1:-1, 1:-1]
    size = 2 * (margin + 1) + 1
    kernel = np.ones((size, size), np.uint8)
    keep = np.ones(absr.shape, bool)
    for _ in range(2):
        thr = k_edge * gain * sigma
        edges = (mag2 > thr * thr).view(np.uint8)  # bool as 0/1 bytes, not copied
        keep = cv2.dilate(edges, kernel) == 0
        if not np.any(keep):  # all edges (or a noise-free image): keep the robust guess
            break
        sigma = c * float(np.mean(absr[keep], dtype=np.float64))
    if return_mask:
        full = np.zeros(img.shape, bool)
        full[1:-1, 1:-1] = keep
        return float(sigma), full
    return float(sigma)
