"""The measurement blocks: sliding mean, latency, numpy and compiled forms agree."""

from __future__ import annotations

import math

import numpy as np
import pytest

from servocell import sim
from servocell import transforms as tr
from servocell.errors import InputError
from servocell.pipeline.measurement import ReferenceImageError, ToolPoseError
from servocell.pipeline.scene import default_scene, viewpoint_pose
from servocell.pipeline.sensing import features
from servocell.pipeline.stage2 import image_jacobian

_DEG = math.pi / 180.0


@pytest.fixture(scope="module")
def cell():
    sc = default_scene()
    T = viewpoint_pose(sc.square_centre, sc.cell.pipeline.sphere_radius_m, 180 * _DEG, 45 * _DEG)
    q_v = sc.camera_robot.ikine(T @ tr.invert(sc.T_flange_camera), q_ref=sc.camera_home)[0]
    return sc, q_v


def _camera_alone(sc, q_v, frames, engine, frames_max=3, sigma=0.05, delta_deg=0.05):
    period = 1.0 / sc.cell.camera.frame_rate_hz
    block = ReferenceImageError(
        sc.camera_robot, sc.stereo, 4, np.arange(16), frames_max, period, name="camera"
    )
    diagram = sim.Diagram(
        [sim.Constant(q_v, name="q"), block], [("q.y", "camera.q")], outputs={"e": "camera.e"}
    )
    p_ref = features(sc, sc.camera_robot.fkine(q_v) @ sc.T_flange_camera, sc.reference_points)
    delta = np.array([1.0, -1.0, 0.5, -0.5, 1.0, 0.8]) * delta_deg * _DEG
    traj = sim.simulate(
        diagram,
        0.2,
        period,
        params={
            "camera.delta": delta,
            "camera.mounting": sc.T_flange_camera,
            "camera.points": sc.reference_points,
            "camera.p_ref": p_ref,
            "camera.J_pinv": np.linalg.pinv(image_jacobian(sc, q_v)),
            "camera.centroid_noise_px": np.full(16, sigma),
            "camera.frames": np.asarray(frames, float),
        },
        seed=np.array([7] * np.size(frames)),
        engine=engine,
    )
    return traj, delta


def test_sliding_mean_and_one_frame_latency(cell):
    sc, q_v = cell
    traj, delta = _camera_alone(sc, q_v, [1.0, 3.0], "numpy")
    e1, e3 = traj.outputs["e"][0], traj.outputs["e"][1]
    # latency: nothing before the first frame has been processed
    assert np.all(e1[0] == 0.0) and np.all(e3[0] == 0.0)
    # the error is affine in the features and the true features are constant, so with
    # the same draws the 3-frame sliding mean is the mean of three 1-frame errors
    for k in range(3, len(traj.t)):
        assert np.allclose(e3[k], e1[k - 2 : k + 1].mean(axis=0), atol=1e-12)
    # the first frames average what there is (1, then 2 frames)
    assert np.allclose(e3[1], e1[1]) and np.allclose(e3[2], e1[1:3].mean(axis=0))
    # noise-free it is the linearized joint error, e = -delta + O(delta^2): a
    # quarter of the joint error leaves a sixteenth of the residual
    res = []
    for d in (0.05, 0.0125):
        quiet, delta = _camera_alone(sc, q_v, [1.0], "numpy", sigma=0.0, delta_deg=d)
        res.append(np.linalg.norm(quiet.outputs["e"][0, -1] + delta))
    assert res[1] < 0.01 * np.linalg.norm(delta)
    assert res[0] / res[1] == pytest.approx(16.0, rel=0.1)


def test_reference_block_compiled_equals_numpy(cell):
    sc, q_v = cell
    a, _ = _camera_alone(sc, q_v, [1.0, 3.0], "numpy")
    b, _ = _camera_alone(sc, q_v, [1.0, 3.0], "compiled")
    assert b.engine in ("c", "interpreter")
    assert np.allclose(a.outputs["e"], b.outputs["e"], rtol=0, atol=1e-12)


def test_bad_inputs_raise_input_error(cell):
    sc, _ = cell
    with pytest.raises(InputError, match="frames_max"):
        ReferenceImageError(sc.camera_robot, sc.stereo, 4, np.arange(16), 0, 0.02)
    with pytest.raises(InputError, match="pose_solver"):
        ToolPoseError(
            sc.tool_robot, sc.stereo, sc.markers_in_tool, 1, 0.02, 0.05, pose_solver="svd"
        )


def test_kabsch_variant_is_numpy_only(cell):
    sc, _ = cell
    lin = ToolPoseError(sc.tool_robot, sc.stereo, sc.markers_in_tool, 1, 0.02, 0.05)
    svd = ToolPoseError(
        sc.tool_robot, sc.stereo, sc.markers_in_tool, 1, 0.02, 0.05, pose_solver="kabsch"
    )
    assert lin.symbolic and not svd.symbolic


def test_tool_block_numpy_update_equals_its_symbolic_update(cell):
    """ToolPoseError keeps two implementations (numpy geometry run by run; the CasADi
    expressions of pipeline.symbolic_geometry): frame by frame they must agree, in view
    (window filling, blend ramp), out of view (window emptied) and back in view.
    Measured: at most 4.6e-15 relative; far from the model's estimate (a 1.5 rad error
    while in view) the two Gauss-Newton fits differ by up to 2e-10 (ill-conditioned),
    a state the loop does not reach, so not asserted."""
    import casadi as ca

    from servocell.pipeline.stage3 import tool_move

    sc, _ = cell
    T = viewpoint_pose(sc.square_centre, sc.cell.pipeline.sphere_radius_m, 180 * _DEG, 45 * _DEG)
    _, q1, _ = tool_move(sc)
    period = 1.0 / sc.cell.camera.frame_rate_hz
    lens = (-0.08, 0.012, 0.0005, -0.0003, 0.0)
    block = ToolPoseError(
        sc.tool_robot, sc.stereo, sc.markers_in_tool, 3, period, 0.05, lens=lens, latency_frames=2
    )
    rng = np.random.default_rng(4)
    T_model = T.copy()
    T_model[:3, 3] += [1e-3, -2e-3, 5e-4]
    p = {
        "d": rng.normal(0.0, 1e-3, 6),
        "camera_true": T,
        "camera_model": T_model,
        "centroid_noise_px": np.full(block.size, 0.05),
        "frames": np.array(2.0),
        "camera": block.params["camera"],
    }
    p = {k: np.asarray(v, float)[None] for k, v in p.items()}
    t, z_sym = ca.SX.sym("t"), ca.SX.sym("z", block.nz)
    u_sym = {k: ca.SX.sym(k, 6) for k in ("q", "q_ref")}
    p_sym = {k: ca.SX.sym(k, v[0].size) for k, v in p.items()}
    p_sym["noise"] = ca.SX.sym("noise", block.size)
    f = ca.Function(
        "f", [t, z_sym, *u_sym.values(), *p_sym.values()],
        [block.sym_update(t, None, z_sym, u_sym, p_sym)],
    )  # fmt: skip
    z = np.zeros((1, block.nz))
    W = block.size * block.frames_max
    seen = []
    for k in range(14):
        q = q1 + rng.normal(0.0, 2e-3, 6)
        if 8 <= k < 11:
            q[4] += 1.5  # the markers leave the view
        pk = {**p, "noise": rng.standard_normal((1, block.size))}
        want = block.update(k * period, None, z, {"q": q[None], "q_ref": q1[None]}, pk)[0]
        got = np.asarray(f(k * period, z[0], q, q1, *(pk[n][0].ravel() for n in p_sym))).ravel()
        err = np.abs(got - want) / np.maximum(1.0, np.abs(want))
        assert err.max() <= 1e-12, (k, err.max())
        seen.append(want[W + 2])
        z = want[None]
    assert seen == [1.0] * 8 + [0.0] * 3 + [1.0] * 3  # every branch was taken


def test_a_longer_window_gives_the_same_means(cell):
    # the stages hold windows of window_frames(M) frames (one build for nearby M):
    # the compiled sum over a longer window adds exact zeros, so every sample is
    # the same bits as with a window of M frames
    from servocell.pipeline.cascade import window_frames

    sc, q_v = cell
    assert [window_frames(m) for m in (1, 3, 8, 9, 17)] == [8, 8, 8, 16, 24]
    exact, _ = _camera_alone(sc, q_v, [1.0, 3.0], "compiled", frames_max=3)
    longer, _ = _camera_alone(sc, q_v, [1.0, 3.0], "compiled", frames_max=window_frames(3))
    assert np.array_equal(exact.outputs["e"], longer.outputs["e"])
