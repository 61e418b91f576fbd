"""Stage 1: the pattern search ends at the known optimum of a designed noise field."""

from __future__ import annotations

import concurrent.futures as cf
import math

import numpy as np
import pytest

from servocell.imaging import NoiseField, estimate_noise_sigma
from servocell.pipeline.scene import ClippedNoiseField, default_scene, viewpoint_pose
from servocell.pipeline.stage1 import (
    evaluate_viewpoint,
    evaluate_viewpoints,
    move_energy,
    noise_region,
    pattern_search,
    take_picture,
)
from servocell.robots.models.irb4600 import irb4600_dynamics

_DEG = math.pi / 180.0


def _known_optimum_scene(az_deg: float, el_deg: float):
    """Frames dominate the cost; the noise is lowest nearest a lamp at (az, el)."""
    sc = default_scene()
    d = np.array(
        [
            math.cos(el_deg * _DEG) * math.cos(az_deg * _DEG),
            math.cos(el_deg * _DEG) * math.sin(az_deg * _DEG),
            math.sin(el_deg * _DEG),
        ]
    )
    lamp = sc.square_centre + 0.45 * d
    field = NoiseField(
        read_sigma=1.0,
        lamp_position=tuple(lamp),
        lamp_reach=0.1,
        reference_distance=0.1,
        temperature_gradient=0.0,  # no height effect: the minimum is the nearest point
    )
    changes = {
        "goals.feature_threshold_px": 0.001,  # M ~ 25 at the optimum: nearly continuous in sigma
        "camera.energy_per_frame_j": 1e4,  # frames outweigh the move energy by far
        "pipeline.weight_time": 0.0,
        "pipeline.weight_energy": 1.0,
    }
    return sc.with_cell(**changes).replace(noise_field=ClippedNoiseField(field, 0.0, 1e6))


@pytest.mark.parametrize("picture", [True, False])
def test_search_ends_at_known_optimum(picture):
    sc = _known_optimum_scene(200.0, 55.0)
    r = pattern_search(sc, np.random.default_rng(0), picture=picture)
    assert abs(r.best.az_deg - 200.0) <= 2.5
    assert abs(r.best.el_deg - 55.0) <= 2.5
    # the search really moved: the start was not the optimum
    assert (r.visited[0].az_deg, r.visited[0].el_deg) != (r.best.az_deg, r.best.el_deg)
    # the chosen pose is the cheapest admissible one visited
    costs = [v.cost for v in r.visited if v.admissible]
    assert r.best.cost == min(costs)
    assert r.best.M >= 1 and r.duration_s > 0


def test_estimated_sigma_and_images_required():
    sc = default_scene()
    vp = evaluate_viewpoint(sc, 180.0, 45.0, np.random.default_rng(1))
    assert vp.admissible
    # the estimate includes 8-bit rounding: sqrt(sigma^2 + 1/12)
    expected = math.sqrt(vp.sigma_true**2 + 1.0 / 12.0)
    assert vp.sigma_est == pytest.approx(expected, rel=0.05)
    assert vp.time_s == pytest.approx(vp.move_s + vp.M / sc.cell.camera.frame_rate_hz)
    assert vp.cost == pytest.approx(
        sc.cell.pipeline.weight_time * vp.time_s + sc.cell.pipeline.weight_energy * vp.energy_j
    )


def test_inadmissible_viewpoints():
    sc = default_scene()
    lo, hi = np.degrees(sc.cell.pipeline.elevation_range_rad)
    assert not evaluate_viewpoint(sc, 180.0, hi + 5.0, np.random.default_rng(0)).admissible
    assert math.isinf(evaluate_viewpoint(sc, 180.0, lo - 5.0, np.random.default_rng(0)).cost)


def test_move_energy_is_positive_and_zero_for_no_move():
    dyn = irb4600_dynamics(2.0)
    q0 = np.zeros(6)
    q1 = np.array([0.3, 0.2, -0.1, 0.0, 0.4, 0.0])
    assert move_energy(dyn, q0, q1, 1.0) > 0.0
    assert move_energy(dyn, q0, q0, 1.0) == pytest.approx(0.0, abs=1e-9)


def test_the_threaded_search_is_the_serial_one():
    # pictures estimated in a worker thread while the next is drawn: the same draws in
    # the same order, so the same viewpoints, sigma estimates and costs, bit for bit
    sc = default_scene()
    views = [(180.0, 45.0), (190.0, 45.0), (180.0, 80.0), (170.0, 45.0), (180.0, 55.0)]
    one_by_one = [
        evaluate_viewpoint(sc, az, el, rng)
        for rng in [np.random.default_rng(3)]
        for az, el in views
    ]
    with cf.ThreadPoolExecutor(max_workers=1) as pool:
        batched = evaluate_viewpoints(sc, views, np.random.default_rng(3), pool=pool)
    assert [v.admissible for v in one_by_one] == [v.admissible for v in batched]
    assert not all(v.admissible for v in batched)  # an inadmissible one takes no picture
    for a, b in zip(one_by_one, batched, strict=True):
        assert (a.az_deg, a.el_deg, a.M) == (b.az_deg, b.el_deg, b.M)
        for name in ("sigma_true", "sigma_est", "cost", "energy_j", "time_s"):
            x, y = getattr(a, name), getattr(b, name)
            assert x == y or (math.isnan(x) and math.isnan(y)) or (x == y == math.inf), name
    # and each estimate is that of the public picture taken from the same stream
    rng = np.random.default_rng(3)
    for v in batched:
        if v.admissible:
            image, _ = take_picture(sc, v.T_camera, v.sigma_true, rng)
            assert estimate_noise_sigma(image) == v.sigma_est


def test_the_search_leaves_rng_where_a_serial_search_would():
    # the noise of the pictures to come is drawn ahead in a thread; the draws never
    # used are undone, so rng has advanced by exactly one block per picture taken
    sc = default_scene()
    rng = np.random.default_rng(5)
    res = pattern_search(sc, rng)
    pictures = [v for v in res.visited if v.admissible]
    assert len(pictures) > 4  # more pictures than the blocks drawn ahead
    serial = np.random.default_rng(5)
    for v in pictures:
        image, rendering = take_picture(sc, v.T_camera, v.sigma_true, serial)
        rows, cols = noise_region(rendering, sc.cell.pipeline.noise_margin_px)
        assert image.shape == (rows.stop - rows.start, cols.stop - cols.start)
        assert estimate_noise_sigma(image) == v.sigma_est
    assert rng.bit_generator.state == serial.bit_generator.state


def test_the_noise_region_holds_every_marker_with_its_margin():
    sc = default_scene()
    T = viewpoint_pose(sc.square_centre, sc.cell.pipeline.sphere_radius_m, 180 * _DEG, 45 * _DEG)
    _, rendering = take_picture(sc, T, 1.0, np.random.default_rng(0))
    h, w = rendering.image.shape
    for margin in (8, 128):
        rows, cols = noise_region(rendering, margin)
        for (u, v), r in zip(rendering.centres, rendering.radii_px, strict=True):
            assert cols.start <= max(0.0, u - r - margin) and min(w, u + r + margin) <= cols.stop
            assert rows.start <= max(0.0, v - r - margin) and min(h, v + r + margin) <= rows.stop
        assert 0 <= rows.start < rows.stop <= h and 0 <= cols.start < cols.stop <= w
    assert noise_region(rendering, 100_000) == (slice(0, h), slice(0, w))


def test_the_region_estimates_the_whole_frames_noise():
    # the region (default margin) against the whole frame on the same pictures'
    # statistics: no bias beyond 3 standard errors, and a larger spread (fewer pixels)
    sc = default_scene()
    T = viewpoint_pose(sc.square_centre, sc.cell.pipeline.sphere_radius_m, 180 * _DEG, 45 * _DEG)
    whole_sc = sc.with_cell(**{"pipeline.noise_margin_px": 100_000})
    sigma = sc.pixel_noise(T)
    region, whole = [], []
    for seed in range(16):
        img, _ = take_picture(sc, T, sigma, np.random.default_rng(seed))
        region.append(estimate_noise_sigma(img))
        img, _ = take_picture(whole_sc, T, sigma, np.random.default_rng(100 + seed))
        whole.append(estimate_noise_sigma(img))
    region, whole = np.array(region), np.array(whole)
    se = math.hypot(region.std(ddof=1), whole.std(ddof=1)) / math.sqrt(16)
    assert abs(region.mean() - whole.mean()) < 3.0 * se
    assert region.std(ddof=1) > whole.std(ddof=1)
    # and both are the read noise with the 8-bit rounding's (1 % is the estimator's
    # stated accuracy on marker images)
    assert whole.mean() == pytest.approx(math.sqrt(sigma**2 + 1 / 12), rel=0.01)


def test_a_scenes_viewpoints_are_located_once_and_every_search_gets_its_own():
    # the second search on one scene takes its viewpoints' IK from the scene; it must
    # find what a search on a fresh scene finds, and what it is given is its own
    def search(scene):
        return pattern_search(scene, np.random.default_rng(4), picture=False)

    sc = default_scene()
    first, again, fresh = search(sc), search(sc), search(default_scene())
    for a, b in ((first, again), (first, fresh)):
        assert [(v.az_deg, v.el_deg, v.cost) for v in a.visited] == [
            (v.az_deg, v.el_deg, v.cost) for v in b.visited
        ]
        assert np.array_equal(a.best.q, b.best.q)
    assert again.best is not first.best
    again.best.M = 99  # a search's viewpoints are its own to fill in
    assert first.best.M != 99 and search(sc).best.M == first.best.M
    with pytest.raises(ValueError):
        again.best.q[0] = 0.0  # the shared joints are read-only
    made = []
    assert sc.derived(("test", 1), lambda: made.append(1) or "x") == "x"
    assert sc.derived(("test", 1), lambda: made.append(1) or "y") == "x" and made == [1]
