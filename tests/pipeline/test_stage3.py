"""Stage 3: feedforward + visual feedback brings the tool to its target."""

from __future__ import annotations

import math

import numpy as np
import pytest

from servocell import transforms as tr
from servocell.geometry import kabsch
from servocell.pipeline.budget import two_marker_case
from servocell.pipeline.scene import default_scene, viewpoint_pose
from servocell.pipeline.stage3 import pose_jacobian_rank, run_stage3

_DEG = math.pi / 180.0


@pytest.fixture(scope="module")
def cell():
    sc = default_scene()
    T = viewpoint_pose(sc.square_centre, sc.cell.pipeline.sphere_radius_m, 180 * _DEG, 45 * _DEG)
    return sc, T


@pytest.mark.parametrize(
    ("offset", "out_of_view"),
    [((0.0, 0.0, 0.3), True), ((0.03, 0.02, 0.04), False)],
)
def test_reaches_target_noise_free(cell, offset, out_of_view):
    sc, T = cell
    r = run_stage3(
        sc, T, T, 1, 2.0, np.random.default_rng(5), noise=False, start_offset=np.array(offset)
    )
    assert r.start_in_view is (not out_of_view)
    assert r.entered_view_s is not None
    assert r.position_error_m[0] > 0.01
    assert r.final_position_error_m < 1e-6
    assert r.final_orientation_error_deg < 1e-4


def test_out_of_view_start_default_is_0p3_m(cell):
    sc, _ = cell
    assert np.linalg.norm(sc.tool_start[:3, 3] - sc.tool_target[:3, 3]) == pytest.approx(0.3)


def test_noisy_reaches_goal_level(cell):
    sc, T = cell
    # numpy engine: M = 2 is a structure of its own (a compile)
    r = run_stage3(sc, T, T, 2, 4.0, np.random.default_rng(6), engine="numpy")
    assert not r.start_in_view
    assert r.final_position_error_m < sc.cell.goals.position_m
    assert np.radians(r.final_orientation_error_deg) < sc.cell.goals.orientation_rad
    # the blend ramps: never a jump from 0 to 1 in one frame
    w = r.blend
    assert (
        np.max(np.diff(w))
        <= (1.0 / sc.cell.camera.frame_rate_hz) / sc.cell.control.blend_time_s + 1e-9
    )


def test_without_feedback_the_disturbance_stays(cell):
    # feedforward alone leaves the joint-disturbance error: the feedback is needed
    sc, T = cell
    d = np.full(6, 0.5 * _DEG)
    q1 = sc.tool_robot.ikine(sc.tool_target, q_ref=np.zeros(6))[0]
    err = np.linalg.norm(sc.tool_robot.fkine(q1 + d)[:3, 3] - sc.tool_target[:3, 3])
    assert err > 1e-3
    r = run_stage3(sc, T, T, 1, 2.0, np.random.default_rng(7), noise=False, disturbance=d)
    assert r.final_position_error_m < 1e-3 * err


def test_two_markers_leave_roll_unobservable():
    sc = default_scene()
    m = sc.markers_in_tool
    assert pose_jacobian_rank(m[:2])[0] == 5
    assert pose_jacobian_rank(m)[0] == 6
    info = two_marker_case(sc)
    assert info["rank_two_markers"] == 5 and info["rank_three_markers"] == 6
    assert info["tool_point_distance_from_line_m"] > 0.0


def test_kabsch_recovers_pose():
    rng = np.random.default_rng(8)
    pts = rng.normal(size=(3, 3))
    T = tr.homogeneous(tr.rotz(0.3) @ tr.rotx(-0.2), [0.1, -0.2, 0.3])
    assert np.allclose(kabsch(pts, tr.apply(T, pts)), T, atol=1e-12)


def test_compiled_equals_numpy_and_linearized_fit_equals_kabsch(cell):
    sc, T = cell

    def run(**kw):  # the same draws every time
        return run_stage3(sc, T, T, 1, 3.0, np.random.default_rng(9), **kw)

    comp = run()
    lin = run(engine="numpy")
    svd = run(engine="numpy", pose_solver="kabsch")
    assert comp.engine in ("c", "interpreter") and lin.engine == svd.engine == "numpy"
    assert np.max(np.abs(comp.tool_positions - lin.tool_positions)) < 1e-10
    # the documented linearized pose solve against the SVD fit, noise included
    assert np.max(np.abs(lin.tool_positions - svd.tool_positions)) < 1e-9
    assert np.array_equal(comp.in_view, svd.in_view)


def test_stacked_kabsch_is_bit_identical_to_kabsch_per_measurement():
    from scipy.spatial.transform import Rotation

    from servocell.geometry import kabsch_stack

    rng = np.random.default_rng(7)
    pts = rng.normal(size=(4, 3)) * 0.05
    meas = []
    for _ in range(9):
        T = tr.homogeneous(Rotation.random(random_state=rng).as_matrix(), rng.normal(size=3))
        meas.append(tr.apply(T, pts) + rng.normal(size=(4, 3)) * 1e-4)
    meas.append(-meas[0])  # a mirrored measurement: the det(...) = -1 branch
    meas = np.array(meas)
    got = kabsch_stack(pts, meas)
    for k in range(len(meas)):
        assert np.array_equal(got[k], kabsch(pts, meas[k]))


def test_stacked_tool_poses_are_the_bits_of_one_set_at_a_time():
    # the budget's finite differences (2 x 12 feature vectors) go through one stacked
    # call; each pose must be what triangulating and fitting that set alone gives
    from servocell.pipeline.sensing import features, triangulate
    from servocell.pipeline.stage3 import tool_poses_from_features

    scene = default_scene()
    T_cam = viewpoint_pose(scene.square_centre, 0.6, math.radians(30.0), math.radians(50.0))
    f0 = features(scene, T_cam, tr.apply(scene.tool_target, scene.markers_in_tool))
    feats = f0 + np.random.default_rng(3).normal(0.0, 0.5, (24, f0.size))
    stacked = tool_poses_from_features(scene, T_cam, feats)
    for f, T in zip(feats, stacked, strict=True):
        alone = kabsch(scene.markers_in_tool, triangulate(scene, T_cam, f))
        assert np.array_equal(T, alone)
