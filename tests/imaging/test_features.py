"""Rendering truth, marker centroids, identification errors and PnP."""

import time

import numpy as np
import pytest
from scipy.optimize import brentq

from imaging.imaging_scenes import CAMERA, IDEAL, looking_down, marker_scene, markers
from servocell import transforms
from servocell.errors import InputError
from servocell.imaging import (
    Marker,
    MarkerNotFoundError,
    add_noise,
    estimate_pose,
    find_markers,
    render_markers,
    weighted_centroid,
)


def test_fronto_parallel_disc_centroid_is_projected_centre():
    # a disc parallel to the image plane images as an exact circle (no distortion):
    # its area centroid is the projected centre and its radius f r / Z
    T = looking_down(0.0, 0.0, 0.5)
    disc = [Marker((0.05, 0.03, 0.0), 0.01, "D", normal=(0.0, 0.0, 1.0))]
    r = render_markers(IDEAL, T, disc, vignetting=0.0)
    assert np.allclose(r.centroids, r.centres, atol=2e-3)
    assert r.radii_px[0] == pytest.approx(600 * 0.01 / 0.5, rel=2e-3)
    # total coverage equals the disc's area in px^2
    cover = (r.image - 40.0) / 160.0
    assert cover.sum() == pytest.approx(np.pi * 12.0**2, rel=2e-3)


def test_render_is_fast_and_faithful():
    scene = marker_scene()  # warms the per-camera ray cache
    t0 = time.perf_counter()
    scene = marker_scene()
    elapsed = time.perf_counter() - t0
    assert elapsed < 0.5  # typically ~10 ms on one core; loose for busy CI machines
    assert scene.image.shape == (480, 640) and scene.image.dtype == np.float32
    assert scene.visible.all()
    # perspective and distortion move the area centroid off the projected centre a little
    assert np.all(np.linalg.norm(scene.centroids - scene.centres, axis=1) < 0.1)


@pytest.mark.parametrize("vignetting", [0.0, 0.25])
@pytest.mark.parametrize("blur_px", [0.0, 0.7])
def test_noise_free_centroids_match_rendered_truth(vignetting, blur_px):
    # the plane-fitted, flat-fielded estimator finds the area centroid of each
    # marker's image to a few thousandths of a pixel, shading and lens blur included
    scene = marker_scene(vignetting=vignetting, blur_px=blur_px)
    ms = find_markers(scene.image, scene.centres, scene.names)
    c = np.array([m.centroid for m in ms])
    assert np.max(np.abs(c - scene.centroids)) < 5e-3
    assert [m.name for m in ms] == list(scene.names)


def test_flat_field_removes_the_shading_bias():
    # without flat-fielding, the brighter side of a vignetted marker pulls its centroid
    scene = marker_scene()
    ms = find_markers(scene.image, scene.centres, scene.names)
    worst = int(np.argmax(np.linalg.norm(scene.centres - (322.0, 238.0), axis=1)))
    m = ms[worst]
    h = m.half_window
    cu, cv = np.rint(m.centroid).astype(int)
    crop = scene.image[cv - h : cv + h + 1, cu - h : cu + h + 1]
    plain, _, _ = weighted_centroid(crop, m.support_radius, flat_field=False)
    flat, _, _ = weighted_centroid(crop, m.support_radius)
    truth = scene.centroids[worst] - (cu, cv)
    assert np.linalg.norm(flat - truth) < 5e-3
    assert np.linalg.norm(plain - truth) > 3 * np.linalg.norm(flat - truth)


def test_noisy_centroid_error_and_scatter():
    scene = marker_scene()
    errs = np.array(
        [
            [m.centroid for m in find_markers(add_noise(scene.image, 8.0, s), scene.centres)]
            for s in range(60)
        ]
    )
    errs -= scene.centroids
    assert np.all(np.abs(errs.mean(axis=0)) < 0.08)  # bias (vignetting) + mean of noise
    assert np.all(errs.std(axis=0) < 0.12)


def test_identification_follows_predictions():
    scene = marker_scene()
    order = [3, 0, 6, 1]
    ms = find_markers(scene.image, scene.centres[order], [scene.names[k] for k in order])
    assert [m.name for m in ms] == [scene.names[k] for k in order]
    assert np.allclose([m.centroid for m in ms], scene.centroids[order], atol=0.06)


def test_missing_marker_raises():
    scene = marker_scene()
    image = scene.image.copy()
    u, v = np.rint(scene.centres[2]).astype(int)
    image[v - 15 : v + 16, u - 15 : u + 16] = 40.0  # erase R3
    with pytest.raises(MarkerNotFoundError, match="R3") as info:
        find_markers(image, scene.centres, scene.names)
    assert info.value.name == "R3"
    assert np.allclose(info.value.predicted, scene.centres[2])


def test_marker_outside_image_raises():
    scene = marker_scene()
    pred = scene.centres.copy()
    pred[1] = (700.0, 100.0)
    with pytest.raises(MarkerNotFoundError, match="outside the image"):
        find_markers(scene.image, pred, scene.names)


def test_marker_cut_by_border_raises():
    # the camera moved so R1 straddles the left border of the image
    mk = markers()
    centre = np.array(mk[0].centre)

    def u_of_r1(x):
        return CAMERA.project(transforms.apply(looking_down(x, 0.0, 0.6), centre)[None])[0, 0]

    x = brentq(lambda x: u_of_r1(x) - 1.0, 0.0, 0.4)  # R1's centre at u = 1 px
    r2 = render_markers(CAMERA, looking_down(x, 0.0, 0.6), mk)
    assert not r2.visible[0] and not r2.visible[3]  # R1 and R4 share a column
    with pytest.raises(MarkerNotFoundError, match="R1"):
        find_markers(r2.image, np.clip(r2.centres, 1, 638), r2.names)


def test_pnp_pose_from_four_reference_points():
    mk = markers()
    world = np.array([m.centre for m in mk[:4]])
    for k, (x, y, h, tilt) in enumerate([(0.03, -0.02, 0.6, 0.15), (-0.05, 0.04, 0.8, -0.2)]):
        T = looking_down(x, y, h, tilt)
        scene = render_markers(CAMERA, T, mk)
        image = add_noise(scene.image, 2.0, k)
        ms = find_markers(image, scene.centres, scene.names)
        uv = np.array([m.centroid for m in ms[:4]])
        T_est = estimate_pose(uv, world, CAMERA)
        dp = np.linalg.norm(T_est[:3, 3] - T[:3, 3])
        dr = transforms.rotation_angle(T_est[:3, :3], T[:3, :3])
        print(f"PnP pose error: {dp * 1e3:.3f} mm, {np.degrees(dr):.4f} deg")
        assert dp < 1e-3  # m
        assert np.degrees(dr) < 0.1
        # the truth itself (projected centres) gives the pose essentially exactly
        T_exact = estimate_pose(scene.centres[:4], world, CAMERA)
        assert np.linalg.norm(T_exact[:3, 3] - T[:3, 3]) < 1e-6  # OpenCV LM stopping


def test_pnp_errors():
    with pytest.raises(InputError, match="image_points"):
        estimate_pose(np.zeros((3, 2)), np.zeros((3, 3)), CAMERA)
    with pytest.raises(InputError, match="camera"):
        estimate_pose(np.zeros((4, 2)), np.zeros((4, 3)), CAMERA.to_metres(1e-5))
