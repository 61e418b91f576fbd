"""Tests of the point-feature IBVS module against references independent of its algebra.

References: central finite differences of ``PinholeCamera.project`` under a camera
motion built with ``scipy.linalg.expm`` (not the module's ``se3_exp``), the paper's
Eq. 17 typed in entry by entry, the closed form on the optical axis, the metric/pixel
scaling of the camera, ``numpy.linalg.lstsq``, and the closed-loop kinematics of the
exponential error decay.
"""

from __future__ import annotations

import dataclasses
import json
import pathlib

import numpy as np
import pytest
import scipy.linalg
from hypothesis import given, settings
from hypothesis import strategies as st

from servocell.camera.models import PinholeCamera
from servocell.control import ibvs, kinematic_loop
from servocell.errors import InputError
from servocell.transforms import apply, homogeneous, invert, rotation_angle, rotx, roty, rotz

PX = PinholeCamera(fu=800.0, fv=780.0, u0=320.0, v0=240.0, unit="px")
PX_SKEW = PinholeCamera(fu=800.0, fv=780.0, u0=320.0, v0=240.0, skew=4.0, unit="px")
METRIC = PinholeCamera(fu=2.8e-3, fv=2.8e-3, unit="m", pixel_pitch=2e-6)
METRIC_OFFSET = PinholeCamera(fu=2.8e-3, fv=2.9e-3, u0=1.1e-3, v0=0.8e-3, unit="m")

# A square of side 0.2 m, 0.5 m in front of the desired camera pose.
SQUARE = np.array([[-0.1, -0.1, 0.0], [0.1, -0.1, 0.0], [0.1, 0.1, 0.0], [-0.1, 0.1, 0.0]])
T_GOAL = homogeneous(np.eye(3), [0.0, 0.0, -0.5])


def _twist_matrix(xi: np.ndarray) -> np.ndarray:
    v, w = xi[:3], xi[3:]
    return np.array(
        [
            [0.0, -w[2], w[1], v[0]],
            [w[2], 0.0, -w[0], v[1]],
            [-w[1], w[0], 0.0, v[2]],
            [0.0, 0.0, 0.0, 0.0],
        ]
    )


def _fd_image_velocity(camera, P, xi, h):
    """(s(h) - s(-h)) / 2h: the camera moves by expm(h [xi]) from the identity, P static."""

    def s(t):
        T = scipy.linalg.expm(t * _twist_matrix(xi))  # pose of the moved camera
        return camera.project(apply(invert(T), P)).ravel()

    return (s(h) - s(-h)) / (2.0 * h)


def _random_points(rng, n):
    Z = rng.uniform(0.3, 3.0, n)
    xy = rng.uniform(-0.6, 0.6, (n, 2))
    return np.column_stack([xy * Z[:, None], Z])


def _goal_controller(camera, depth, gain=0.5):
    pc = apply(invert(T_GOAL), SQUARE)
    return ibvs.IBVSController(camera, camera.project(pc), pc[:, 2], gain, depth)


# --------------------------------------------------------------------- the matrix


@pytest.mark.parametrize("camera", [PX, PX_SKEW, METRIC, METRIC_OFFSET], ids=lambda c: c.unit)
def test_matches_finite_differences_of_projection(camera):
    rng = np.random.default_rng(7)
    worst = 0.0
    for _ in range(20):
        P = _random_points(rng, 5)
        xi = rng.normal(size=6) * np.array([0.2, 0.2, 0.2, 0.5, 0.5, 0.5])
        L = ibvs.interaction_matrix(camera.project(P), P[:, 2], camera)
        assert L.shape == (10, 6)
        fd = _fd_image_velocity(camera, P, xi, 1e-4)
        rel = np.linalg.norm(fd - L @ xi) / np.linalg.norm(fd)
        worst = max(worst, rel)
    assert worst < 1e-7, worst  # measured: 1.2e-8 (the O(h^2) truncation)


def test_each_column_matches_finite_differences():
    # Unit twists isolate the columns: catches a swapped or sign-flipped column that a
    # random combination could only reveal in aggregate.
    rng = np.random.default_rng(3)
    P = _random_points(rng, 4)
    L = ibvs.interaction_matrix(PX.project(P), P[:, 2], PX)
    for j in range(6):
        fd = _fd_image_velocity(PX, P, np.eye(6)[j], 1e-5)
        np.testing.assert_allclose(L[:, j], fd, rtol=1e-6, atol=1e-6 * np.abs(fd).max())


def test_paper_eq17_written_out_is_minus_L():
    rng = np.random.default_rng(11)
    cam = METRIC_OFFSET
    P = _random_points(rng, 3)
    uv = cam.project(P)
    fu, fv, u0, v0 = cam.fu, cam.fv, cam.u0, cam.v0
    rows = []
    for (u, v), Z in zip(uv, P[:, 2], strict=True):
        du, dv = u - u0, v - v0
        # Eq. 17 exactly as printed in the paper.
        rows.append([fu / Z, 0.0, -du / Z, -du * dv / fv, (fu**2 + du**2) / fu, -fu * dv / fv])
        rows.append([0.0, fv / Z, -dv / Z, -(fv**2 + dv**2) / fv, du * dv / fu, fv * du / fu])
    eq17 = np.array(rows)
    np.testing.assert_allclose(ibvs.paper_interaction_matrix(uv, P[:, 2], cam), eq17, rtol=1e-12)
    np.testing.assert_allclose(ibvs.interaction_matrix(uv, P[:, 2], cam), -eq17, rtol=1e-12)


def test_paper_matrix_maps_relative_point_velocity():
    # The paper's V_c is the point's velocity relative to the camera (P_dot = v + w x P).
    # A camera moving with twist xi sees a static point move with -xi: so L_e (-xi)
    # must equal the measured image velocity.
    rng = np.random.default_rng(5)
    P = _random_points(rng, 4)
    xi = rng.normal(size=6) * 0.3
    fd = _fd_image_velocity(PX, P, xi, 1e-4)
    L_e = ibvs.paper_interaction_matrix(PX.project(P), P[:, 2], PX)
    np.testing.assert_allclose(L_e @ (-xi), fd, rtol=1e-6, atol=1e-6 * np.abs(fd).max())


@pytest.mark.parametrize("camera", [PX, PX_SKEW, METRIC])
def test_point_on_optical_axis(camera):
    Z = 1.7
    L = ibvs.interaction_matrix([[camera.u0, camera.v0]], [Z], camera)
    fu, fv, sk = camera.fu, camera.fv, camera.skew
    # x = y = 0: only the 1/Z translation terms and the pure-rotation terms survive.
    expected = np.array([[-fu / Z, -sk / Z, 0.0, sk, -fu, 0.0], [0.0, -fv / Z, 0.0, fv, 0.0, 0.0]])
    np.testing.assert_allclose(L, expected, rtol=1e-14, atol=1e-18)


def test_pixel_matrix_is_metric_matrix_over_pitch():
    rng = np.random.default_rng(2)
    P = _random_points(rng, 6)
    px = METRIC.to_pixels()
    L_m = ibvs.interaction_matrix(METRIC.project(P), P[:, 2], METRIC)
    L_px = ibvs.interaction_matrix(px.project(P), P[:, 2], px)
    np.testing.assert_allclose(L_px, L_m / METRIC.pixel_pitch, rtol=1e-12)


def test_normalized_matrix_is_unit_camera():
    rng = np.random.default_rng(4)
    P = _random_points(rng, 5)
    xy = P[:, :2] / P[:, 2:]
    unit = PinholeCamera(1.0, 1.0)
    np.testing.assert_allclose(
        ibvs.normalized_interaction_matrix(xy, P[:, 2]),
        ibvs.interaction_matrix(xy, P[:, 2], unit),
        rtol=1e-15,
    )


def test_scalar_depth_broadcasts():
    uv = [[100.0, 50.0], [400.0, 300.0]]
    np.testing.assert_array_equal(
        ibvs.interaction_matrix(uv, 2.0, PX), ibvs.interaction_matrix(uv, [2.0, 2.0], PX)
    )


@settings(max_examples=60, deadline=None)
@given(
    xy=st.lists(
        st.tuples(st.floats(-0.8, 0.8), st.floats(-0.8, 0.8), st.floats(0.2, 5.0)),
        min_size=1,
        max_size=6,
    ),
    fu=st.floats(100.0, 2000.0),
    fv=st.floats(100.0, 2000.0),
    skew=st.floats(-5.0, 5.0),
    xi=st.lists(st.floats(-1.0, 1.0), min_size=6, max_size=6),
)
def test_property_random_points_depths(xy, fu, fv, skew, xi):
    cam = PinholeCamera(fu, fv, 320.0, 240.0, skew, unit="px")
    arr = np.array(xy)
    P = np.column_stack([arr[:, :2] * arr[:, 2:], arr[:, 2]])
    xi = np.array(xi)
    uv = cam.project(P)
    L = ibvs.interaction_matrix(uv, P[:, 2], cam)
    assert L.shape == (2 * len(xy), 6)
    np.testing.assert_array_equal(ibvs.paper_interaction_matrix(uv, P[:, 2], cam), -L)
    # Doubling the depths halves the translation columns and leaves rotation alone.
    L2 = ibvs.interaction_matrix(uv, 2.0 * P[:, 2], cam)
    np.testing.assert_allclose(L2[:, :3], L[:, :3] / 2.0, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(L2[:, 3:], L[:, 3:], rtol=1e-12, atol=1e-12)
    fd = _fd_image_velocity(cam, P, xi, 1e-4)
    scale = np.linalg.norm(L, axis=1).max() * max(np.linalg.norm(xi), 1e-3)
    assert np.linalg.norm(fd - L @ xi) <= 1e-6 * scale


# ------------------------------------------------------------------------ the law


def test_velocity_is_minus_gain_least_squares():
    rng = np.random.default_rng(8)
    P = _random_points(rng, 4)
    L = ibvs.interaction_matrix(PX.project(P), P[:, 2], PX)
    e = rng.normal(size=8)
    ref = -0.7 * np.linalg.lstsq(L, e, rcond=None)[0]
    np.testing.assert_allclose(ibvs.velocity(L, e, 0.7), ref, rtol=1e-10)


def test_velocity_equals_paper_eq13_up_to_convention():
    # Eq. 13: V_c = k L_e^+ (s* - s), with L_e = -L and V_c = -(camera twist).
    rng = np.random.default_rng(9)
    P = _random_points(rng, 4)
    uv = PX.project(P)
    s_star = uv + rng.normal(size=uv.shape) * 5.0
    k = 1.3
    L_e = ibvs.paper_interaction_matrix(uv, P[:, 2], PX)
    V_c = k * np.linalg.pinv(L_e) @ (s_star - uv).ravel()
    L = ibvs.interaction_matrix(uv, P[:, 2], PX)
    np.testing.assert_allclose(ibvs.velocity(L, (uv - s_star).ravel(), k), -V_c, rtol=1e-12)


def test_law_imposes_exponential_decay_instantaneously():
    # e_dot = L v_c = -gain L L^+ e = -gain e when e is in the range of L (here: e
    # produced by a small camera displacement), measured by finite differences.
    rng = np.random.default_rng(10)
    P = _random_points(rng, 4)
    uv = PX.project(P)
    L = ibvs.interaction_matrix(uv, P[:, 2], PX)
    e = L @ (rng.normal(size=6) * 1e-3)
    v_c = ibvs.velocity(L, e, 0.8)
    np.testing.assert_allclose(_fd_image_velocity(PX, P, v_c, 1e-5), -0.8 * e, rtol=1e-6)


def test_se3_exp_matches_expm():
    rng = np.random.default_rng(12)
    for scale in (1e-9, 1e-5, 1e-4, 1e-3, 0.5, 3.0):
        xi = rng.normal(size=6) * scale
        np.testing.assert_allclose(
            kinematic_loop.se3_exp(xi),
            scipy.linalg.expm(_twist_matrix(xi)),
            rtol=1e-12,
            atol=1e-14,
        )


def test_controller_twist_per_depth_choice():
    rng = np.random.default_rng(13)
    ctl = {d: _goal_controller(PX, d) for d in ("current", "desired", "mean")}
    s_star, z_star = ctl["desired"].desired_features, ctl["desired"].desired_depth
    s = s_star + rng.normal(size=s_star.shape) * 3.0
    Z = z_star * 1.2
    L_now = ibvs.interaction_matrix(s, Z, PX)
    L_star = ibvs.interaction_matrix(s_star, z_star, PX)
    e = (s - s_star).ravel()
    expected = {
        "current": L_now,
        "desired": L_star,
        "mean": 0.5 * (L_now + L_star),
    }
    for d, L in expected.items():
        np.testing.assert_allclose(ctl[d].twist(s, Z), -0.5 * np.linalg.pinv(L) @ e, rtol=1e-12)
    # At the goal the command is zero.
    np.testing.assert_allclose(ctl["mean"].twist(s_star, z_star), 0.0, atol=1e-12)
    # "desired" does not need the current depths.
    np.testing.assert_allclose(
        ctl["desired"].twist(s), -0.5 * np.linalg.pinv(L_star) @ e, rtol=1e-12
    )


def test_controller_is_frozen():
    ctl = _goal_controller(PX, "desired")
    with pytest.raises(dataclasses.FrozenInstanceError):
        ctl.gain = 2.0  # type: ignore[misc]
    with pytest.raises(ValueError):
        ctl.desired_features[0, 0] = 0.0
    assert np.linalg.matrix_rank(ctl.desired_interaction) == 6


# ------------------------------------------------------------------ the simulation


def _perturbed(rot, trans):
    return T_GOAL @ homogeneous(rotz(rot[2]) @ roty(rot[1]) @ rotx(rot[0]), trans)


@pytest.mark.parametrize("camera", [PX, METRIC])
@pytest.mark.parametrize("depth", ["current", "desired", "mean"])
def test_simulation_converges_to_goal_pose(camera, depth):
    ctl = _goal_controller(camera, depth, gain=0.5)
    T0 = _perturbed((0.15, -0.1, 0.5), [0.05, -0.03, -0.1])
    out = ibvs.simulate_ibvs(ctl, SQUARE, T0, dt=0.05, steps=600)
    assert bool(out["completed"])
    assert out["t"].shape == (601,)
    assert out["T_world_camera"].shape == (601, 4, 4)
    assert out["features"].shape == (601, 4, 2)
    assert out["error"].shape == (601, 8)
    assert out["twist"].shape == (601, 6)
    # 30 s at gain 0.5: the error has shrunk by about exp(-15) = 3e-7.
    assert out["error_norm"][-1] < 1e-5 * out["error_norm"][0]
    T_end = out["T_world_camera"][-1]
    assert np.linalg.norm(T_end[:3, 3] - T_GOAL[:3, 3]) < 1e-6
    assert rotation_angle(T_end[:3, :3], T_GOAL[:3, :3]) < 1e-6
    # The recorded depths are those of the points seen from the recorded poses.
    pc = apply(invert(T_end), SQUARE)
    np.testing.assert_allclose(out["depth"][-1], pc[:, 2], rtol=1e-12)


@pytest.mark.parametrize("depth", ["current", "desired", "mean"])
def test_small_error_decays_at_predicted_rate(depth):
    gain, dt = 0.8, 0.02
    ctl = _goal_controller(PX, depth, gain=gain)
    T0 = _perturbed((1e-4, -2e-4, 3e-4), [2e-5, -1e-5, 3e-5])
    out = ibvs.simulate_ibvs(ctl, SQUARE, T0, dt=dt, steps=200)
    # A twist held over dt contracts a small error by (1 - gain dt) per step.
    predicted = -np.log1p(-gain * dt) / dt
    slope, _ = np.polyfit(out["t"], np.log(out["error_norm"]), 1)
    assert -slope == pytest.approx(predicted, rel=1e-4)
    assert predicted == pytest.approx(gain, rel=0.01)
    # Log-linear: no curvature beyond the small-error nonlinearity.
    ratio = out["error_norm"][1:] / out["error_norm"][:-1]
    np.testing.assert_allclose(ratio, 1.0 - gain * dt, rtol=1e-5)


def test_simulation_stops_when_a_point_goes_behind():
    # A camera placed beyond the target plane sees nothing in front of it.
    ctl = _goal_controller(PX, "desired")
    T0 = homogeneous(np.eye(3), [0.0, 0.0, 0.2])
    out = ibvs.simulate_ibvs(ctl, SQUARE, T0, dt=0.05, steps=10)
    assert not bool(out["completed"])
    assert out["t"].shape == (0,)


# ------------------------------------------------------------------------ bad input


@pytest.mark.parametrize(
    ("call", "field"),
    [
        (lambda: ibvs.interaction_matrix([[1.0, 2.0]], [-1.0], PX), "depth"),
        (lambda: ibvs.interaction_matrix([[1.0, 2.0]], [0.0], PX), "depth"),
        (lambda: ibvs.interaction_matrix([[1.0, 2.0]], -2.0, PX), "depth"),
        (lambda: ibvs.interaction_matrix([[1.0, 2.0]], [1.0, 2.0], PX), "depth"),
        (lambda: ibvs.interaction_matrix([[1.0, np.nan]], [1.0], PX), "points"),
        (lambda: ibvs.interaction_matrix([1.0, 2.0], [1.0], PX), "points"),
        (lambda: ibvs.interaction_matrix(np.zeros((2, 3)), [1.0, 1.0], PX), "points"),
        (lambda: ibvs.interaction_matrix(np.zeros((0, 2)), [], PX), "points"),
        (lambda: ibvs.interaction_matrix([[1.0, 2.0]], [1.0], "cam"), "camera"),
        (
            lambda: ibvs.interaction_matrix(
                [[1.0, 2.0]], [1.0], dataclasses.replace(PX, distortion=(0.1, 0, 0, 0))
            ),
            "camera",
        ),
        (lambda: ibvs.velocity(np.eye(6), np.ones(6), 0.0), "gain"),
        (lambda: ibvs.velocity(np.eye(6), np.ones(6), -1.0), "gain"),
        (lambda: ibvs.velocity(np.eye(6), np.ones(5), 1.0), "error"),
        (lambda: ibvs.velocity(np.eye(5), np.ones(5), 1.0), "L"),
        (lambda: ibvs.IBVSController(PX, np.zeros((4, 2)), np.ones(4), 0.0), "gain"),
        (lambda: ibvs.IBVSController(PX, np.zeros((4, 2)), -np.ones(4), 1.0), "desired_depth"),
        (lambda: ibvs.IBVSController(PX, np.zeros((4, 2)), np.ones(3), 1.0), "desired_depth"),
        (lambda: ibvs.IBVSController(PX, np.zeros((4, 3)), np.ones(4), 1.0), "desired_features"),
        (lambda: ibvs.IBVSController(PX, np.zeros((4, 2)), np.ones(4), 1.0, "max"), "depth"),
        (lambda: _goal_controller(PX, "current").twist(np.zeros((4, 2))), "Z_current"),
        (lambda: _goal_controller(PX, "mean").twist(np.zeros((4, 2)), -np.ones(4)), "Z_current"),
        (lambda: _goal_controller(PX, "desired").twist(np.zeros((3, 2))), "s"),
        (lambda: ibvs.simulate_ibvs(_goal_controller(PX, "mean"), SQUARE, T_GOAL, 0.0, 5), "dt"),
        (
            lambda: ibvs.simulate_ibvs(_goal_controller(PX, "mean"), SQUARE, T_GOAL, 0.1, 0),
            "steps",
        ),
        (
            lambda: ibvs.simulate_ibvs(_goal_controller(PX, "mean"), SQUARE[:3], T_GOAL, 0.1, 5),
            "points_world",
        ),
        (
            lambda: ibvs.simulate_ibvs(_goal_controller(PX, "mean"), SQUARE, 2 * T_GOAL, 0.1, 5),
            "T_world_camera0",
        ),
        (lambda: ibvs.simulate_ibvs("ctl", SQUARE, T_GOAL, 0.1, 5), "controller"),
    ],
)
def test_bad_input_names_the_field(call, field):
    with pytest.raises(InputError) as info:
        call()
    assert info.value.field == field
    assert str(info.value).startswith(f"{field}: expected")


# ------------------------------------------- gains, smooth start, retreat, MVTB

REF = pathlib.Path(__file__).with_name("reference") / "mvtb_reference.json"


def _mvtb():
    return json.loads(REF.read_text())


def _mvtb_camera(d):
    c = d["camera"]
    return PinholeCamera(c["fu"], c["fv"], c["u0"], c["v0"], c["skew"], unit="px")


def test_adaptive_gain_in_the_controller():
    lam = ibvs.AdaptiveGain(gain_zero=2.0, gain_inf=0.3, slope_zero=5.0)
    ctl = _goal_controller(PX, "current", gain=lam)
    rng = np.random.default_rng(21)
    s = ctl.desired_features + rng.normal(size=(4, 2)) * 4.0
    Z = ctl.desired_depth * 1.1
    e1 = np.linalg.pinv(ibvs.interaction_matrix(s, Z, PX)) @ (s - ctl.desired_features).ravel()
    np.testing.assert_allclose(ctl.e1(s, Z), e1, rtol=1e-12)
    x = np.abs(e1).max()
    np.testing.assert_allclose(ctl.twist(s, Z), -lam(x) * e1, rtol=1e-12)
    # Closed loop: converges, and the near-goal rate is gain_zero's.
    T0 = _perturbed((0.1, -0.05, 0.3), [0.03, -0.02, -0.05])
    out = ibvs.simulate_ibvs(ctl, SQUARE, T0, dt=0.01, steps=800)
    tail = out["error_norm"][-200:]
    rate = -np.polyfit(out["t"][-200:], np.log(tail), 1)[0]
    assert rate == pytest.approx(-np.log1p(-2.0 * 0.01) / 0.01, rel=1e-3)


def test_smooth_start_in_the_simulation():
    ctl = _goal_controller(PX, "desired", gain=1.0)
    smooth = ibvs.IBVSController(
        PX, ctl.desired_features, ctl.desired_depth, 1.0, "desired", smooth_start_mu=4.0
    )
    T0 = _perturbed((0.1, -0.05, 0.3), [0.03, -0.02, -0.05])
    plain = ibvs.simulate_ibvs(ctl, SQUARE, T0, dt=0.01, steps=1200)
    out = ibvs.simulate_ibvs(smooth, SQUARE, T0, dt=0.01, steps=1200)
    np.testing.assert_array_equal(out["twist"][0], 0.0)  # no velocity step at t = 0
    # With the constant L(s*, Z*), e1 = L^+ e and the twist is exactly
    # -lambda e1(t) + lambda e1(0) exp(-mu t).
    Lp = np.linalg.pinv(ctl.desired_interaction)
    e1 = out["error"] @ Lp.T
    expected = -e1 + e1[0] * np.exp(-4.0 * out["t"])[:, None]
    np.testing.assert_allclose(out["twist"], expected, atol=1e-14)
    assert np.abs(plain["twist"][0]).max() > 0.05
    assert out["error_norm"][-1] < 1e-4 * out["error_norm"][0]
    with pytest.raises(InputError) as info:
        smooth.twist(ctl.desired_features, None, t=0.5)
    assert info.value.field == "e1_initial"


def test_interaction_matrix_matches_mvtb_visjac_p():
    for case in _mvtb()["visjac_p"]:
        cam = _mvtb_camera(case)
        L = ibvs.interaction_matrix(case["uv"], case["Z"], cam)
        np.testing.assert_allclose(L, np.array(case["L"]), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("run", ["ibvs_general", "ibvs_rz90", "ibvs_rz180"])
def test_law_matches_mvtb_ibvs_step_by_step(run):
    # MVTB's IBVS (true depths) is our "current" law with dt = 1: feed it MVTB's own
    # camera poses and compare the images and the commanded twists at every step.
    d = _mvtb()[run]
    cam = _mvtb_camera(d)
    P = np.array(d["points_world"])
    ctl = ibvs.IBVSController(
        cam, np.array(d["desired_uv"]), apply(np.eye(4), P)[:, 2], d["lmbda"], "current"
    )
    T = np.array(d["T_world_camera"])
    # rz180 escapes to 1e10 m by step 15 (then only round-off is left to compare).
    n = 12 if run == "ibvs_rz180" else len(d["velocity"])
    for k in range(n):
        pc = apply(invert(T[k]), P)
        s = cam.project(pc)
        np.testing.assert_allclose(s, np.array(d["uv"][k]), rtol=1e-12, atol=1e-9)
        xi = ctl.twist(s, pc[:, 2])
        ref = np.array(d["velocity"][k])
        np.testing.assert_allclose(xi, ref, rtol=1e-9, atol=1e-9 * np.abs(ref).max())


def test_retreat_at_180deg_equals_mvtb_and_goes_to_infinity():
    # A pure rotation of pi about the optical axis: the "current" law commands a pure
    # retreat along the optical axis (Chaumette 1998) and no rotation. For a pure
    # translation se3_exp and MVTB's first-order update coincide, so the trajectories
    # must agree step by step.
    d = _mvtb()["ibvs_rz180"]
    cam = _mvtb_camera(d)
    P = np.array(d["points_world"])
    T_mvtb = np.array(d["T_world_camera"])
    ctl = ibvs.IBVSController(cam, np.array(d["desired_uv"]), P[:, 2], d["lmbda"], "current")
    out = ibvs.simulate_ibvs(ctl, P, T_mvtb[0], dt=1.0, steps=12)
    z = out["T_world_camera"][:, 2, 3]
    np.testing.assert_allclose(z, T_mvtb[:13, 2, 3], rtol=1e-9)
    assert np.abs(out["twist"][:, 3:]).max() < 1e-9 * np.abs(out["twist"][:, 2]).max()
    # Away faster and faster: s must pass through the image centre, i.e. Z = inf, to
    # follow e_dot = -lambda e, which it reaches in finite time (ln 2 / lambda = 8.7 s
    # in continuous time; MVTB's run is at 2.3e10 m after 80 steps).
    assert np.all(np.diff(z, 2) < 0.0) and z[-1] < -400.0


def test_retreat_at_90deg_and_its_absence_in_the_desired_law():
    # 90 deg about the optical axis: "current" retreats then comes back; MVTB's run
    # (first-order pose update) retreats by about the same amount.
    d = _mvtb()["ibvs_rz90"]
    cam = _mvtb_camera(d)
    P = np.array(d["points_world"])
    T0 = np.array(d["T_world_camera"])[0]
    retreat = {}
    for depth in ("current", "mean", "desired"):
        ctl = ibvs.IBVSController(cam, np.array(d["desired_uv"]), P[:, 2], 0.08, depth)
        out = ibvs.simulate_ibvs(ctl, P, T0, dt=1.0, steps=150)
        T_end = out["T_world_camera"][-1]
        assert np.linalg.norm(T_end[:3, 3]) < 1e-3
        retreat[depth] = -out["T_world_camera"][:, 2, 3].min()
    mvtb_retreat = -np.array(d["T_world_camera"])[:, 2, 3].min()
    assert retreat["current"] == pytest.approx(mvtb_retreat, rel=0.05)
    assert retreat["current"] > 0.5  # of a 3 m stand-off
    # L(s*, Z*) moves the camera forward instead (Chaumette 1998), the mean
    # matrix turns it in place (pure rotation about the optical axis).
    assert retreat["desired"] < 1e-9
    assert retreat["mean"] < 1e-6
