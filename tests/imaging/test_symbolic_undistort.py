"""The compiled measurement's lens: closed-form distortion and fixed-step undistortion.

:func:`servocell.pipeline.symbolic_geometry.undistort_features` runs a fixed number of
Newton steps (:data:`~servocell.pipeline.symbolic_geometry.UNDISTORT_STEPS`) so that
it compiles; checked here against ``cv2.undistortPoints`` (iterated to convergence)
to 1e-9 px on a grid across the image, in CasADi and in numpy, with the number of
steps the cell's range of lenses needs.
"""

from __future__ import annotations

import casadi as ca
import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from servocell.camera import PinholeCamera, StereoCamera
from servocell.camera.distortion import distort
from servocell.pipeline import symbolic_geometry as sg

# the cell's default camera in pixels: fu = 369.5 px, 1280 x 1024, 120 deg
FU = 640.0 / np.tan(np.radians(60.0))
U0, V0 = 640.0, 512.0
K = np.array([[FU, 0.0, U0], [0.0, FU, V0], [0.0, 0.0, 1.0]])
MODEL = np.array([FU, FU, U0, V0, 0.0])

LENSES = {
    "cell default": (-0.08, 0.012, 0.0, 0.0, 0.0),
    "tangential": (-0.2, 0.08, 0.001, -0.0005, 0.0),
    "pincushion": (0.1, 0.0, 0.0, 0.0, 0.0),
    "strong barrel": (-0.415, 0.0, 0.0, 0.0, 0.0),
    "strong barrel, k2": (-0.415, 0.2, 0.001, -0.001, 0.0),
}


def _grid(n_u: int = 65, n_v: int = 53) -> np.ndarray:
    u, v = np.meshgrid(np.linspace(0.0, 1280.0, n_u), np.linspace(0.0, 1024.0, n_v))
    return np.column_stack([u.ravel(), v.ravel()])


def _cv2(px: np.ndarray, k) -> np.ndarray:
    """cv2.undistortPoints iterated far past convergence, back in pixels of K."""
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 1000, 1e-300)
    out = cv2.undistortPoints(px[:, None, :], K, np.asarray(k, float), R=None, P=K, criteria=crit)
    return out.reshape(-1, 2)


def _imaged(px: np.ndarray, k, ideal_px: np.ndarray) -> np.ndarray:
    """Mask of grid pixels that are images of a ray: cv2's answer distorts back to the
    pixel (to 1e-9 px) and lies inside the lens's first fold, at most 95 % of its radius
    (beyond it the image is folded: several rays, or none, per pixel)."""
    xy = (ideal_px - [U0, V0]) / FU
    back = distort(xy, k) * FU + [U0, V0]
    r2 = np.sum(xy * xy, axis=1)
    return (np.max(np.abs(back - px), axis=1) < 1e-9) & (r2 < 0.95**2 * sg.fold_radius2(k))


def _symbolic(model: np.ndarray, n: int) -> ca.Function:
    f = ca.SX.sym("f", 2 * n)
    return ca.Function("undistort", [f], [sg.undistort_features(model, f)])


@pytest.mark.parametrize("name", sorted(LENSES))
def test_symbolic_undistortion_matches_cv2_across_the_image(name):
    k = LENSES[name]
    px = _grid()
    ref = _cv2(px, k)
    ok = _imaged(px, k, ref)
    assert ok.sum() > 0.1 * len(px)  # the strong barrel images a disc of 220 px radius
    model = np.concatenate([MODEL, k])
    # numpy (the blocks' numpy engine) and CasADi (the compiled one): the same steps
    mine = sg.undistort_features(model, px[ok].ravel()).reshape(-1, 2)
    assert np.max(np.abs(mine - ref[ok])) < 1e-9
    sym = np.asarray(_symbolic(model, int(ok.sum()))(px[ok].ravel())).reshape(-1, 2)
    assert np.max(np.abs(sym - ref[ok])) < 1e-9


def _steps_needed(k, tol_px: float = 1e-9) -> int:
    px = _grid(33, 27)
    ref = _cv2(px, k)
    ok = _imaged(px, k, ref)
    xd = (px[ok] - [U0, V0]) / FU
    for steps in range(1, 30):
        x, y = sg.undistort_normalized(xd[:, 0], xd[:, 1], k, steps)
        if np.max(np.abs(np.column_stack([x, y]) * FU + [U0, V0] - ref[ok])) < tol_px:
            return steps
    return 30


def test_the_fixed_step_count_covers_the_cells_lenses():
    """Radial k1 from -0.415 (strong barrel) to +0.3 with the cell default's k2."""
    needed = {k1: _steps_needed((k1, 0.012, 0.0, 0.0, 0.0)) for k1 in np.linspace(-0.415, 0.3, 12)}
    assert max(needed.values()) <= sg.UNDISTORT_STEPS, needed
    # the default lens: 4-5 steps (the margin is for stronger ones)
    assert _steps_needed(LENSES["cell default"]) <= 5
    # a block takes its own lens's count, one above what the grid needs
    for k in (LENSES["cell default"], LENSES["strong barrel"], (-0.155, 0.012, 0, 0, 0)):
        model = np.concatenate([MODEL, k])
        assert sg.undistort_steps(model, (1280, 1024)) == min(
            _steps_needed(k) + 1, sg.UNDISTORT_STEPS
        )
    assert sg.undistort_steps(np.concatenate([MODEL, np.zeros(5)]), (1280, 1024)) == 0


@settings(max_examples=40, deadline=None)
@given(
    k=st.tuples(
        st.floats(-0.3, 0.3),
        st.floats(-0.05, 0.05),
        st.floats(-2e-3, 2e-3),
        st.floats(-2e-3, 2e-3),
        st.floats(-0.01, 0.01),
    ),
    uv=st.tuples(st.floats(400.0, 880.0), st.floats(300.0, 724.0)),
)
def test_undistort_inverts_the_closed_form_distortion(k, uv):
    """Near the image centre (where the markers are) undistort(distort(x)) = x."""
    x = (np.array(uv) - [U0, V0]) / FU
    xd, yd = sg.distort_normalized(x[0], x[1], k)
    back = sg.undistort_normalized(xd, yd, k)
    assert np.hypot(back[0] - x[0], back[1] - x[1]) * FU < 1e-9


def test_symbolic_lens_projection_equals_the_stereo_camera():
    k = LENSES["tangential"]
    cam = PinholeCamera(FU, FU * 1.01, U0 + 3.0, V0 - 2.0, 0.5, distortion=k, unit="px")
    stereo = StereoCamera(cam, 0.12)
    rng = np.random.default_rng(4)
    pts = np.column_stack([rng.uniform(-0.1, 0.1, (6, 2)), rng.uniform(0.2, 0.6, 6)])
    left, right = stereo.project(pts)
    want = np.column_stack([left, right]).ravel()
    vec = np.concatenate([[cam.fu, cam.fv, cam.u0, cam.v0, cam.skew], k])
    got_np = sg.lens_features(vec, 0.12, pts.T, symbolic=False)
    pc = ca.SX.sym("pc", 3, 6)
    camera = ca.SX.sym("camera", 10)
    fn = ca.Function("f", [pc, camera], [sg.lens_features(camera, 0.12, pc)])
    got_sx = np.asarray(fn(pts.T, vec)).ravel()
    assert np.max(np.abs(got_np - want)) < 1e-9
    assert np.max(np.abs(got_sx - want)) < 1e-9
