"""Image averaging: marker-centroid precision against the number of frames (Section 2.3).

Scenario ``image-averaging``. A 640x480 camera looks down at the four reference
markers and three tool fiducials (rendered through its distortion, with
vignetting). For each ``N`` in 1, 2, 4, ..., 64 and each of ``trials`` seeded
trials, ``N`` noisy 8-bit frames are drawn, averaged (:func:`mean_of_noisy_frames`,
the numbers of :func:`average_images` of the quantized frames, on the window crops:
the crops are the only pixels the centroid reads), and the four
reference markers' intensity-weighted centroids are measured in their windows (placed
by detection on the noise-free frame, as the averaged frame's own detection places
them at these sigmas). The scatter of the centroid across trials is compared with
the theory ``centroid_std(sigma_eff) / sqrt(N)`` (Eq. 9 carried through the linear
estimator), where ``sigma_eff = sqrt(sigma**2 + 1/12)`` includes the 8-bit rounding.

Also reported: the noise level estimated from one frame (ours and scikit-image's
wavelet estimator beside it) and the frames needed for a centroid precision
threshold given in pixels (Figure 6's third stage).

Second figure: the paper's Figure 2, two noise signals of equal standard deviation
and their average.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from servocell import transforms
from servocell.imaging import (
    QUANTIZATION_SIGMA,
    add_noise,
    centroid_std,
    estimate_noise_sigma,
    find_markers,
    images_required,
    mean_of_noisy_frames,
    reference_markers,
    render_markers,
    tool_fiducials,
    weighted_centroid,
)
from servocell.imaging.render import EXAMPLE_CAMERA
from servocell.scenarios.registry import ScenarioResult, register

PARAMS: dict[str, Any] = {
    "seed": 20261213,
    "sigma": 6.0,
    "trials": 200,
    "frames": [1, 2, 4, 8, 16, 32, 64],
    "threshold_px": 0.01,
    "height_m": 0.6,
    "marker_radius_m": 0.01,
}

#: The scenario's camera: 640x480, a moderate lens.
CAMERA = EXAMPLE_CAMERA


def _skimage_sigma(image: np.ndarray) -> float | None:
    try:
        from skimage.restoration import estimate_sigma

        return float(estimate_sigma(image))
    except ImportError:  # scikit-image (and PyWavelets) are dev dependencies
        return None


def _scene(height: float, radius: float):
    T_world_camera = transforms.homogeneous(
        transforms.rotx(np.pi) @ transforms.roty(0.15), [0.03, -0.02, height]
    )
    markers = reference_markers(radius=radius) + tool_fiducials(
        centre=(0.02, 0.01, 0.0), radius=0.6 * radius
    )
    return render_markers(CAMERA, transforms.invert(T_world_camera), markers)


@register(
    "image-averaging",
    "Marker-centroid precision against the number of averaged frames",
    PARAMS,
    paper="Section 2.3 (Eqs. 8-9), Figure 2; Section 4.2 (Figure 6, stages 2-3)",
)
def run(params: Mapping[str, Any]) -> ScenarioResult:
    """Run the averaging scenario; see the module docstring."""
    seed = int(params["seed"])
    sigma = float(params["sigma"])
    trials = int(params["trials"])
    frames = [int(n) for n in params["frames"]]
    rng = np.random.default_rng(seed)
    scene = _scene(float(params["height_m"]), float(params["marker_radius_m"]))
    clean = find_markers(scene.image, scene.centres, scene.names)
    refs = [k for k, name in enumerate(scene.names) if name.startswith("R")]

    # one frame: the noise level a camera would estimate before deciding N
    frame = add_noise(scene.image, sigma, rng)
    sigma_est = float(estimate_noise_sigma(frame))
    sigma_eff = float(np.hypot(sigma, QUANTIZATION_SIGMA))

    theory_1 = []
    crops, origins = [], []
    for k in refs:
        m = clean[k]
        h = m.half_window
        cu, cv = (int(np.rint(x)) for x in m.centroid)
        crops.append(scene.image[cv - h : cv + h + 1, cu - h : cu + h + 1].astype(np.float64))
        origins.append(np.array([cu, cv], float))
        contrast = m.signal / (np.pi * scene.radii_px[k] ** 2)
        offset = m.centroid - np.array([cu, cv])
        theory_1.append(
            centroid_std(
                sigma_eff,
                contrast,
                scene.radii_px[k],
                background=m.background,
                half_window=h,
                offset=offset,
            )
        )
    theory_1 = float(np.sqrt(np.mean(np.square(theory_1))))

    std_px, bias_px, per_marker = [], [], []
    chunk = 25
    for n in frames:
        errs = np.empty((len(refs), trials, 2))
        for j, (crop, origin, k) in enumerate(zip(crops, origins, refs, strict=True)):
            support = clean[k].support_radius
            for t0 in range(0, trials, chunk):
                t1 = min(trials, t0 + chunk)
                # the means of quantize(crop + sigma * noise, 8) per trial, the
                # noise drawn as one (trials, n, h, w) float32 normal draw
                avg = mean_of_noisy_frames(crop, sigma, n, t1 - t0, rng, bits=8)
                cen, _, _ = weighted_centroid(avg, support)
                errs[j, t0:t1] = cen + origin - scene.centroids[k]
        sd = errs.std(axis=1, ddof=1)  # (markers, 2)
        std_px.append(float(np.sqrt(np.mean(sd**2))))
        bias_px.append(float(np.sqrt(np.mean(errs.mean(axis=1) ** 2))))
        per_marker.append(sd.tolist())
    slope = float(np.polyfit(np.log(frames), np.log(std_px), 1)[0])
    theory = [float(theory_1 / np.sqrt(n)) for n in frames]

    metrics = {
        "seed": seed,
        "sigma": sigma,
        "sigma_with_quantization": sigma_eff,
        "bits": 8,
        "trials": trials,
        "frames": frames,
        "markers": [scene.names[k] for k in refs],
        "centroid_std_px": std_px,
        "centroid_std_theory_px": theory,
        "centroid_std_theory_single_frame_px": theory_1,
        "centroid_std_per_marker_px": per_marker,
        "centroid_bias_rms_px": bias_px,
        "centroid_std_slope": slope,
        "centroid_std_slope_theory": -0.5,
        "single_frame_sigma_estimate": sigma_est,
        "single_frame_sigma_estimate_skimage": _skimage_sigma(frame),
        "threshold_px": float(params["threshold_px"]),
        "images_required": images_required(
            theory_1 * sigma_est / sigma_eff, float(params["threshold_px"])
        ),
        "marker_radius_px": [float(scene.radii_px[k]) for k in refs],
        "half_window_px": [clean[k].half_window for k in refs],
    }
    return ScenarioResult(metrics=metrics, figures={"": _plot(metrics), "figure2": _figure2(rng)})


def _plot(m: dict[str, Any]) -> Figure:
    fig = Figure(figsize=(7.5, 4.6))
    ax = fig.add_subplot(1, 1, 1)
    n = np.array(m["frames"], float)
    ax.loglog(n, m["centroid_std_px"], "o", label=f"simulated ({m['trials']} trials per N)")
    ax.loglog(n, m["centroid_std_theory_px"], "k--", lw=1, label="theory sigma_c / sqrt(N)")
    ax.loglog(n, m["centroid_bias_rms_px"], "s", ms=4, mfc="none", label="bias (rms over markers)")
    ax.axhline(m["threshold_px"], color="C3", ls=":", lw=1, label="threshold")
    ax.set_xlabel("frames averaged N")
    ax.set_ylabel("centroid std (px)")
    ax.set_title(
        f"Reference-marker centroid: sigma {m['sigma']:g} grey levels (8-bit), "
        f"slope {m['centroid_std_slope']:.3f}, seed {m['seed']}",
        fontsize=9,
    )
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def _figure2(rng: np.random.Generator) -> Figure:
    """Paper Figure 2: two noise signals of equal std and their average."""
    t = np.arange(200)
    a, b = rng.standard_normal((2, t.size))
    a, b = a / a.std(), b / b.std()  # exactly equal standard deviations, as in the paper
    avg = (a + b) / 2.0
    fig = Figure(figsize=(7.5, 3.6))
    ax = fig.add_subplot(1, 1, 1)
    ax.plot(t, a, color="tab:blue", lw=0.9, label=f"signal 1 (std {a.std():.2f})")
    ax.plot(t, b, color="tab:red", lw=0.9, label=f"signal 2 (std {b.std():.2f})")
    ax.plot(t, avg, color="k", lw=1.4, label=f"average (std {avg.std():.2f}; 1/sqrt(2))")
    ax.set_xlabel("sample")
    ax.set_ylabel("noise")
    ax.set_title("Noise reduction by averaging (paper Figure 2)")
    ax.legend(fontsize=8, ncol=3, loc="upper center", bbox_to_anchor=(0.5, -0.18))
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    return fig
