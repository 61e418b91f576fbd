"""The symbolic cell geometry against its numpy references (DHRobot, StereoCamera, Kabsch)."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from servocell import transforms as tr
from servocell.geometry import kabsch
from servocell.pipeline import symbolic_geometry as sg
from servocell.pipeline.scene import default_scene, viewpoint_pose
from servocell.pipeline.sensing import features, seen, triangulate
from servocell.robots.ikine import pose_error

_DEG = math.pi / 180.0


@pytest.fixture(scope="module")
def scene():
    return default_scene()


def _fn(inputs, outputs):
    return ca.Function("f", inputs, outputs)


def test_fkine_and_jacobian_match_dh_robot(scene):
    robot = scene.tool_robot
    q = ca.SX.sym("q", 6)
    f = _fn([q], [sg.fkine(robot, q), sg.jacobian(robot, q)])
    rng = np.random.default_rng(0)
    for qv in rng.uniform(-2.0, 2.0, (20, 6)):
        T, J = (np.array(v) for v in f(qv))
        assert np.allclose(T, robot.fkine(qv), atol=1e-13)
        assert np.allclose(J, robot.jacobian(qv), atol=1e-13)


def test_stereo_features_view_and_triangulation_match_numpy(scene):
    T_wc = viewpoint_pose(
        scene.square_centre, scene.cell.pipeline.sphere_radius_m, 180 * _DEG, 45 * _DEG
    )
    pc = ca.SX.sym("pc", 3, 4)
    f = _fn([pc], [sg.stereo_features(scene.stereo, pc), sg.stereo_in_view(scene.stereo, pc)])
    feats = ca.SX.sym("f", 16)
    tri = _fn([feats], [sg.stereo_triangulate(scene.stereo, feats)])
    rng = np.random.default_rng(1)
    n_in = n_out = 0
    for _ in range(200):
        # points around the work plane, some leaving the view
        pts = scene.square_centre + rng.normal(0.0, 0.25, (4, 3))
        pcs = tr.apply(tr.invert(T_wc), pts)
        feat_sym, vis_sym = (np.array(v).ravel() for v in f(pcs.T))
        vis = seen(scene, T_wc, pts)
        assert bool(vis_sym[0]) is vis
        if vis:
            n_in += 1
            ref = features(scene, T_wc, pts)
            assert np.allclose(feat_sym, ref, rtol=0, atol=1e-9)
            back = np.array(tri(ref)).T
            assert np.allclose(back, tr.apply(tr.invert(T_wc), triangulate(scene, T_wc, ref)))
        else:
            n_out += 1
    assert n_in > 20 and n_out > 20  # both branches exercised


def test_pose_error_matches_numpy():
    a, b = ca.SX.sym("a", 4, 4), ca.SX.sym("b", 4, 4)
    f = _fn([a, b], [sg.pose_error(a, b)])
    rng = np.random.default_rng(2)
    for angle in (0.0, 1e-9, 1e-4, 0.3, 2.5):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        Ta = tr.homogeneous(tr.rotz(0.4) @ tr.rotx(-0.2), rng.normal(size=3))
        Tb = tr.homogeneous(Rotation.from_rotvec(angle * axis).as_matrix() @ Ta[:3, :3], [0, 1, 2])
        assert np.allclose(np.array(f(Ta, Tb)).ravel(), pose_error(Ta, Tb), atol=1e-12)


def test_linearized_pose_equals_kabsch_from_a_disturbed_start(scene):
    # the stage 3 situation: start at the model's estimate, a few degrees and
    # centimetres off; the Gauss-Newton fit reaches the Kabsch least-squares pose
    m = scene.markers_in_tool
    rng = np.random.default_rng(3)
    P = ca.SX.sym("P", 3, 3)
    T0 = ca.SX.sym("T0", 4, 4)
    f = _fn([P, T0], [sg.linearized_pose(m, P, T0)])
    worst = 0.0
    noise_m = 2e-5  # marker noise of the order stage 3 sees (budget: ~0.02 mm)
    for _ in range(50):
        T_true = tr.homogeneous(
            tr.rotz(rng.uniform(-3, 3)) @ tr.rotx(rng.uniform(-3, 3)), rng.normal(size=3)
        )
        meas = tr.apply(T_true, m) + rng.normal(0.0, noise_m, (3, 3))
        dR = Rotation.from_rotvec(rng.normal(0.0, 2.0 * _DEG, 3)).as_matrix()
        start = tr.homogeneous(dR @ T_true[:3, :3], T_true[:3, 3] + rng.normal(0.0, 0.02, 3))
        ref = kabsch(m, meas)
        T_sym = np.array(f(meas.T, start))
        T_np = sg.linearized_pose_numpy(m, meas, start)
        assert np.allclose(T_np, T_sym, atol=1e-12)
        worst = max(worst, np.abs(T_sym - ref).max())
    # three iterations: the fit differs from Kabsch by far less than the noise
    assert worst < 1e-3 * noise_m
