"""The camera measurement block and the camera loops built from blocks."""

import numpy as np
import pytest

from servocell import sim
from servocell.errors import InputError
from servocell.loops.camera_measurement import CameraMeasurement
from servocell.loops.camera_siso import (
    CameraArm,
    ModelLinearizationDesign,
    model_linearization_diagram,
)

DEG = np.pi / 180


def camera(cam, u, in_view=1.0, t_final=0.2, seed=(1, 2, 3), engine="auto"):
    d = sim.Diagram(
        [cam],
        inputs={"u": "camera.u", "in_view": "camera.in_view"},
        outputs={"y": "camera.y", "seen": "camera.seen"},
    )
    return sim.simulate(
        d, t_final, 1e-3, inputs={"u": u, "in_view": in_view}, seed=np.array(seed), engine=engine
    )


@pytest.mark.parametrize("averaging", ["block", "sliding"])
def test_means_of_a_ramp_and_both_engines(averaging):
    cam = CameraMeasurement(100.0, [1, 4, 16], 0.0, averaging=averaging)
    a = camera(cam, lambda t: np.full(1, t), engine="numpy")
    b = camera(cam, lambda t: np.full(1, t), engine="compiled")
    np.testing.assert_allclose(b.outputs["y"], a.outputs["y"], rtol=0, atol=1e-15)
    y, t = a.outputs["y"], a.t
    k = np.floor(t / 0.01 + 1e-9)  # frames taken so far - 1
    np.testing.assert_allclose(y[0], k * 0.01, atol=1e-15)  # M = 1: the last frame
    if averaging == "block":
        # M = 4: the mean of frames 4j..4j+3, published at frame 4j+3
        j = np.floor((k + 1) / 4)
        want = np.where(j >= 1, (4 * j - 4 + 1.5) * 0.01, 0.0)
    else:
        # M = 4: the mean of the last min(k + 1, 4) frames
        n = np.minimum(k + 1, 4)
        want = (k - (n - 1) / 2) * 0.01
    np.testing.assert_allclose(y[1], want, atol=1e-15)


def test_noise_std_falls_as_one_over_sqrt_m():
    cam = CameraMeasurement(100.0, [4] * 200, 1.0, averaging="block")
    y = camera(cam, 0.0, t_final=4.0, seed=np.arange(200)).outputs["y"]
    # one published mean per 4 frames (40 ms): samples at 40 ms apart are independent
    means = y[:, 43::40].ravel()
    assert abs(np.std(means) - 0.5) < 4 * 0.5 / np.sqrt(2 * means.size)


def test_a_frame_out_of_view_restarts_the_block():
    cam = CameraMeasurement(100.0, [4], 0.0)
    # out of view for frames 2..5: no mean until 4 frames in view again (frames 6..9)
    traj = camera(cam, 1.0, in_view=lambda t: float(not 0.015 < t < 0.055), seed=(1,))
    y, t = traj.outputs["y"][0], traj.t
    assert np.all(y[t < 0.09] == 1.0) or np.all(y[(t > 0.0) & (t < 0.09)] == 1.0)
    seen = traj.outputs["seen"][0]
    assert seen[30] == 0.0 and seen[70] == 1.0


def test_frames_and_sigma_are_checked():
    with pytest.raises(InputError, match=r"^camera\.frames"):
        CameraMeasurement(100.0, [0], 1.0)
    with pytest.raises(InputError, match=r"^camera\.frame_noise_m"):
        CameraMeasurement(100.0, [1], -1.0)
    with pytest.raises(InputError, match=r"^camera\.averaging"):
        CameraMeasurement(100.0, [1], 1.0, averaging="median")


@pytest.fixture(scope="module")
def loop():
    phi = np.array([20.0, -30.0, 50.0]) * DEG
    return ModelLinearizationDesign(
        CameraArm(phi, np.array([5.0, 0.0, -10.0]) * DEG), 10.0, np.array([0.7, 1.0, 0.3])
    )


def test_the_camera_loop_over_the_real_joint_1_equals_t_in_with_an_exact_model(loop):
    from servocell.loops.joint import single_joint_loop, youla_joint_controller
    from servocell.loops.robot_plant import JointFriction, RobotPlant
    from servocell.robots.models.irb4600 import irb4600_dynamics

    dyn = irb4600_dynamics()
    hold = np.deg2rad([0.0, 20.0, -10.0, 0.0, 30.0, 0.0])
    g = youla_joint_controller(0.01)
    t_in = sim.simulate(model_linearization_diagram(loop), 0.6, 5e-4, output_dt=1e-3)
    real = sim.simulate(
        model_linearization_diagram(loop, single_joint_loop(RobotPlant(dyn), dyn, g, 0, hold)),
        0.6,
        5e-4,
        output_dt=1e-3,
    )
    # feedback linearization with the exact model makes joint 1 exactly T_in
    scale = np.max(np.abs(t_in.outputs["u"]))
    np.testing.assert_allclose(real.outputs["u"], t_in.outputs["u"], rtol=0, atol=1e-10 * scale)
    friction = JointFriction(np.full(6, 60.0), np.full(6, 150.0))
    rough = sim.simulate(
        model_linearization_diagram(
            loop, single_joint_loop(RobotPlant(dyn, friction=friction), dyn, g, 0, hold)
        ),
        0.6,
        5e-4,
        output_dt=1e-3,
    )
    # friction the model does not know: a visible but small departure
    assert 1e-4 * scale < np.max(np.abs(rough.outputs["u"] - t_in.outputs["u"])) < 0.05 * scale
