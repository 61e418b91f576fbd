"""The camera's processing latency (``camera.latency_frames``) in the sampled measurement.

Checked independently of the code: on the open block (a step of the true feature
shows at the output exactly ``L`` frames later) and on a closed loop against
python-control (the sampled loop with a ``z^-L`` delay in its feedback path).
"""

import control as ct
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from servocell import sim
from servocell.errors import InputError
from servocell.loops.camera_measurement import CameraMeasurement
from servocell.sim.library import LTI, Constant, Gain, Sum

RATE = 100.0  # Hz: frames every 10 ms
DT = 1e-3


def _open(cam, u, t_final=0.2, engine="auto"):
    d = sim.Diagram(
        [cam],
        inputs={"u": "camera.u", "in_view": "camera.in_view"},
        outputs={"y": "camera.y", "seen": "camera.seen"},
    )
    return sim.simulate(
        d, t_final, DT, inputs={"u": u, "in_view": 1.0}, seed=np.array([1]), engine=engine
    )


@pytest.mark.parametrize("engine", ["numpy", "compiled"])
@pytest.mark.parametrize("latency", [0, 1, 2, 5])
def test_a_step_shows_exactly_latency_frames_later(latency, engine):
    step_frame = 3  # the true feature steps from 0 to 1 at frame 3 (t = 30 ms)
    cam = CameraMeasurement(RATE, 1, 0.0, latency=latency)
    traj = _open(cam, lambda t: np.full(1, float(t >= step_frame / RATE - 1e-12)), engine=engine)
    frames = np.round(traj.t * RATE, 9)
    at_frames = frames == np.round(frames)
    y = traj.outputs["y"][0]
    first = traj.t[at_frames][np.argmax(y[at_frames] > 0.5)]
    assert first == pytest.approx((step_frame + latency) / RATE, abs=1e-12)
    # held between frames: the output changes only at a frame instant
    changes = traj.t[1:][np.diff(y) != 0]
    assert np.allclose(changes * RATE, np.round(changes * RATE), atol=1e-9)


@settings(max_examples=15, deadline=None)
@given(
    latency=st.integers(0, 10),
    frames=st.sampled_from([1, 2, 4]),
    averaging=st.sampled_from(["block", "sliding"]),
)
def test_the_delayed_output_is_the_undelayed_one_shifted(latency, frames, averaging):
    """Any latency, M and averaging: y_L(frame k) = y_0(frame k - L), noise included."""
    kw = {"averaging": averaging}

    def y(lat):
        cam = CameraMeasurement(RATE, frames, 0.3, latency=lat, **kw)
        traj = _open(cam, lambda t: np.full(1, np.sin(20.0 * t)), t_final=0.3, engine="numpy")
        return traj.outputs["y"][0][:: round(1 / (RATE * DT))]

    y0, yl = y(0), y(latency)
    np.testing.assert_array_equal(yl[latency:], y0[: y0.size - latency])
    # until its first frame is out, the camera publishes the average taken before the start
    np.testing.assert_array_equal(yl[:latency], np.full(latency, yl[0]))


def test_latency_is_a_whole_number_of_frames():
    for bad in (-1, 1.5, True, "1"):
        with pytest.raises(InputError, match=r"^camera\.latency"):
            CameraMeasurement(RATE, 1, 0.0, latency=bad)


def _closed_loop(latency: int, gain: float, plant: ct.TransferFunction) -> sim.Diagram:
    """r = 1 -> (+ -) -> gain -> plant -> x, the camera (latency L) in the feedback path."""
    return sim.Diagram(
        [
            Constant(1.0, name="r"),
            Sum("+-", name="e"),
            Gain(gain, name="k"),
            LTI(plant, name="plant"),
            CameraMeasurement(RATE, 1, 0.0, latency=latency, name="camera"),
        ],
        [
            ("r.y", "e.in0"),
            ("camera.y", "e.in1"),
            ("e.y", "k.u"),
            ("k.y", "plant.u"),
            ("plant.y", "camera.u"),
        ],
        inputs={"in_view": "camera.in_view"},
        outputs={"x": "plant.y"},
    )


@pytest.mark.parametrize("latency", [0, 1, 3])
def test_closed_loop_matches_the_sampled_loop_with_a_z_delay(latency):
    """At the frames, the simulation is python-control's ``feedback(H, z^-L)``.

    The camera samples the plant output at each frame and holds the measurement
    (zero-order hold), so from the error to the sampled output the loop is
    ``H = c2d(k P, T, "zoh")``; the latency is ``z^-L`` in the feedback path.
    """
    T, k = 1.0 / RATE, 4.0
    plant = ct.tf([1.0], [0.05, 1.0, 0.0])
    dt = 1e-4  # RK4 on the plant between frames: exact to far below 1e-9 here
    traj = sim.simulate(
        _closed_loop(latency, k, plant), 1.0, dt, inputs={"in_view": 1.0}, seed=np.array([7])
    )
    H = ct.c2d(k * plant, T, "zoh")
    delay = ct.tf([1.0], [1.0] + [0.0] * latency, dt=T)
    n = round(1.0 / T)
    want = ct.step_response(ct.feedback(H, delay), T=np.arange(n + 1) * T).outputs
    got = traj.outputs["x"][0][:: round(T / dt)]
    assert np.max(np.abs(np.squeeze(want))) > 0.5  # the loop moves
    np.testing.assert_allclose(got, np.squeeze(want), rtol=0, atol=1e-9)
    if latency:
        # and the latency matters: the loop without it is another response
        undelayed = ct.step_response(ct.feedback(H, 1), T=np.arange(n + 1) * T).outputs
        assert np.max(np.abs(got - np.squeeze(undelayed))) > 1e-2


@pytest.mark.parametrize("latency", [1, 2])
def test_feedback_linearization_sees_the_image_latency_frames_late(latency):
    """Figure 14 with latency: the fed-back image is the true one, sampled, L frames late."""
    from servocell.loops.camera_siso import CameraArm, feedback_linearization_diagram

    arm = CameraArm(np.deg2rad([10.0]), np.deg2rad([2.0]))
    d = feedback_linearization_diagram(arm, 0.1, frame_rate=RATE, latency=latency)
    traj = sim.simulate(d, 0.15, DT, seed=np.array([3]))
    every = round(1 / (RATE * DT))
    # the frames until the point first leaves the view (the law, designed without
    # latency, loses it): a frame out of view is not taken, the last one is held
    seen = traj.outputs["in_view"][0][::every] == 1.0
    n = int(np.argmin(seen)) if not seen.all() else seen.size
    assert n > 5 + latency
    u, measured = (traj.outputs[k][0][::every][:n] for k in ("u", "measured"))
    np.testing.assert_array_equal(measured[latency:], u[:-latency])
    assert np.max(np.abs(np.diff(u))) > 1e-5  # the image moves


def test_feedback_linearization_latency_needs_a_frame_rate():
    from servocell.loops.camera_siso import CameraArm, feedback_linearization_diagram

    with pytest.raises(InputError, match=r"^frame_rate"):
        feedback_linearization_diagram(CameraArm(np.zeros(1), np.zeros(1)), 0.1, latency=1)


def test_tool_observer_is_slower_than_the_whole_measurement_latency():
    """The switching controller's observer bound counts the processing frames too."""
    from servocell.cell.stage_specs import ToolManipulationSpec
    from servocell.scenarios.tool_manipulation import COMMON, NOISE, _observer_time

    p = {**COMMON, **NOISE, "latency_frames": 3, "observer_time_s": 1e-3, "figures": []}
    s = ToolManipulationSpec.from_mapping(p)  # as the registered scenarios build theirs
    age = 4 / (2 * 50.0) + 3 / 50.0  # M = 4 at 50 Hz: 40 ms of averaging, 60 ms processing
    np.testing.assert_allclose(_observer_time(s, [4]), [4 * age])
    # without latency, the paper's bound: 4 x the averaging latency alone
    np.testing.assert_allclose(_observer_time(s.replace(latency_frames=0), [4]), [4 * 0.04])


# -- the 6-DOF stereo camera (vs_6dof) ---------------------------------------------------


def _stereo_camera_outputs(latency: int, frames: int = 2, sigma: float = 0.3) -> np.ndarray:
    """``s`` (K, 4N) at each frame of the stereo camera watching a turning tool."""
    from servocell.control.eye_to_hand import EyeToHand
    from servocell.loops.stereo_camera import StereoFeatureCamera
    from servocell.loops.stereo_geometry import true_pose_function
    from servocell.pipeline.scene import default_scene, viewpoint_pose

    scene = default_scene()
    robot = scene.tool_robot
    T_wc = viewpoint_pose(
        scene.square_centre, scene.cell.pipeline.sphere_radius_m, np.pi, np.deg2rad(45.0)
    )
    q0 = robot.ikine(scene.tool_target, q_ref=np.deg2rad([0, 0, 0, 0, 45, 0]))[0]
    cell = EyeToHand(robot, T_wc, np.eye(4))
    period = 0.02
    cam = StereoFeatureCamera(
        true_pose_function(cell),
        scene.stereo,
        scene.markers_in_tool,
        sigma,
        frames,
        period,
        latency_frames=latency,
    )
    d = sim.Diagram([cam], inputs={"q": "camera.q"}, outputs={"s": "camera.s"}, name="cam")
    traj = sim.simulate(
        d,
        0.3,
        period,
        inputs={"q": lambda t: q0 + np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.5 * t])},
        seed=5,
        engine="numpy",
    )
    return traj.outputs["s"][0]


@pytest.mark.parametrize("latency", [2, 5, 10])
def test_the_stereo_camera_delays_by_any_latency(latency):
    """Frame k's mean reaches the law at frame k + L; before frame L, the first frame's."""
    s0, sl = _stereo_camera_outputs(0), _stereo_camera_outputs(latency)
    np.testing.assert_array_equal(sl[latency:], s0[: s0.shape[0] - latency])
    np.testing.assert_array_equal(sl[:latency], np.broadcast_to(s0[0], sl[:latency].shape))
    assert np.max(np.abs(np.diff(s0, axis=0))) > 0  # the features move


def test_the_stereo_camera_refuses_a_latency_that_is_no_frame_count():
    for bad in (-1, 0.5, True):
        with pytest.raises(InputError, match=r"latency_frames"):
            _stereo_camera_outputs(bad)
