"""The cell's geometry as CasADi expressions of one run: what the measurement blocks compile.

Each function mirrors a numpy one (named in its docstring) and is tested against it:
forward kinematics and the geometric Jacobian of a DH or URDF robot, the stereo projection
and triangulation of a distortion-free camera (Eqs. 1-2), the rotation-vector pose
error, and a linearized (Gauss-Newton) rigid pose solve standing in for the
SVD-based Kabsch fit, which has no symbolic form.

The real lens: :func:`lens_features` projects through a camera given as a vector
``(fu, fv, u0, v0, skew, k1, k2, p1, p2, k3)`` (the per-run *true* camera, a block
parameter) with OpenCV's distortion in closed form, and :func:`undistort_features`
maps measured pixels back to the distortion-free pinhole of the *model* camera by a
fixed number of Newton steps on the distortion map (:data:`UNDISTORT_STEPS`). Both
are plain arithmetic, so the same code runs on numpy arrays and CasADi SX alike.

Signals are SX column vectors; 4 x 4 poses SX matrices; points ``(3, N)`` SX
matrices (one column per point), m.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from servocell.camera import StereoCamera
from servocell.robots.dh_math import has_dh_table
from servocell.robots.interface import Robot

__all__ = [
    "UNDISTORT_STEPS",
    "distort_normalized",
    "exp_rotation",
    "fkine_frames",
    "fold_radius2",
    "jacobian",
    "lens_features",
    "lens_in_view",
    "linearized_pose",
    "linearized_pose_numpy",
    "pose_error",
    "stereo_features",
    "stereo_in_view",
    "stereo_triangulate",
    "symbolic_camera",
    "undistort_features",
    "undistort_normalized",
    "undistort_steps",
]

#: Most Newton steps of :func:`undistort_normalized`. Measured against cv2.undistortPoints
#: to 1e-9 px on a grid over the whole 1280 x 1024, 120 deg image, inside the lens's first
#: fold (tests/imaging/test_symbolic_undistort.py): the cell's default lens (k1 = -0.08,
#: k2 = 0.012) needs 4-5 steps; k1 from -0.415 to +0.3 (with k2 = 0.012) at most 12, the
#: most at k1 = -0.155, whose image corners lie where the lens almost folds. A block
#: takes the steps its own lens needs (:func:`undistort_steps`), fewer for a mild lens
#: (a smaller compiled build).
UNDISTORT_STEPS = 12

# below this squared angle (rad^2) the rotation series replace sin(x)/x and friends
_SMALL = 1e-16


def _dh(theta, d: float, a: float, alpha: float, beta: float):
    ct, st = ca.cos(theta), ca.sin(theta)
    cal, sal = float(np.cos(alpha)), float(np.sin(alpha))
    T = ca.vertcat(
        ca.horzcat(ct, -st * cal, st * sal, a * ct),
        ca.horzcat(st, ct * cal, -ct * sal, a * st),
        ca.horzcat(0.0, sal, cal, d),
        ca.horzcat(0.0, 0.0, 0.0, 1.0),
    )
    if beta:
        cb, sb = float(np.cos(beta)), float(np.sin(beta))
        Ry = ca.DM([[cb, 0, sb, 0], [0, 1, 0, 0], [-sb, 0, cb, 0], [0, 0, 0, 1]])
        T = ca.mtimes(T, Ry)
    return T


def fkine_frames(robot: Robot, q) -> list:
    """Frames 0..n (each SX (4, 4)) in the world for joints ``q`` (n, 1) rad.

    As :meth:`servocell.robots.interface.Robot.fkine_all` (the last frame excludes the
    tool): a DH robot's DH frames, or a URDF robot's joint frames turned so that each
    z axis is its joint's axis, then its flange.
    """
    if not has_dh_table(robot):
        return _chain_frames(robot, q)
    T = ca.SX(ca.DM(np.asarray(robot.base, float)))
    frames = [T]
    for i, lk in enumerate(robot.links):
        T = ca.mtimes(T, _dh(q[i] + lk.offset, lk.d, lk.a, lk.alpha, lk.beta))
        frames.append(T)
    return frames


def _about(axis: np.ndarray, theta):
    """SX (4, 4) rotation by ``theta`` about the unit ``axis`` (Rodrigues)."""
    K = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    R = ca.DM(np.eye(3)) + ca.sin(theta) * ca.DM(K) + (1.0 - ca.cos(theta)) * ca.DM(K @ K)
    return ca.vertcat(ca.horzcat(R, ca.DM.zeros(3, 1)), ca.DM([[0.0, 0.0, 0.0, 1.0]]))


def _chain_frames(robot: Robot, q) -> list:
    """:func:`fkine_frames` of a robot given by its chain (a URDF robot's ``chain()``)."""
    from servocell.robots.urdf import rotation_z_to

    placements, axes, flange = robot.chain()
    T = ca.SX.eye(4)
    frames = []
    for i, (P, a) in enumerate(zip(placements, axes, strict=True)):
        T = ca.mtimes(ca.mtimes(T, ca.DM(P)), _about(a, q[i]))
        align = np.eye(4)
        align[:3, :3] = rotation_z_to(a)
        frames.append(ca.mtimes(T, ca.DM(align)))
    frames.append(ca.mtimes(T, ca.DM(flange)))
    return frames


def fkine(robot: Robot, q):
    """Tool pose SX (4, 4) in the world (:meth:`Robot.fkine`)."""
    return ca.mtimes(fkine_frames(robot, q)[-1], ca.DM(np.asarray(robot.tool, float)))


def jacobian(robot: Robot, q):
    """Geometric Jacobian SX (6, n) of the tool point (:meth:`Robot.jacobian`)."""
    frames = fkine_frames(robot, q)
    p = ca.mtimes(frames[-1], ca.DM(np.asarray(robot.tool, float)))[:3, 3]
    cols = []
    for F in frames[:-1]:
        z, o = F[:3, 2], F[:3, 3]
        cols.append(ca.vertcat(ca.cross(z, p - o), z))
    return ca.horzcat(*cols)


def _skew(w):
    return ca.vertcat(
        ca.horzcat(0.0, -w[2], w[1]),
        ca.horzcat(w[2], 0.0, -w[0]),
        ca.horzcat(-w[1], w[0], 0.0),
    )


def exp_rotation(w):
    """Rotation matrix SX (3, 3) of a rotation vector ``w`` (3, 1) rad (Rodrigues)."""
    th2 = ca.dot(w, w)
    small = th2 < _SMALL
    th = ca.sqrt(ca.if_else(small, 1.0, th2))
    a = ca.if_else(small, 1.0 - th2 / 6.0, ca.sin(th) / th)
    b = ca.if_else(small, 0.5 - th2 / 24.0, (1.0 - ca.cos(th)) / ca.if_else(small, 1.0, th2))
    K = _skew(w)
    return ca.SX.eye(3) + a * K + b * ca.mtimes(K, K)


def pose_error(T_a, T_b):
    """Error SX (6, 1) from pose ``T_a`` to ``T_b``: position (m) then rotation vector (rad).

    As :func:`servocell.robots.ikine.pose_error` for rotations below pi (the
    rotation-by-pi branch is not written: the loops' pose errors are small).
    """
    dp = T_b[:3, 3] - T_a[:3, 3]
    Rd = ca.mtimes(T_b[:3, :3], T_a[:3, :3].T)
    c = ca.fmin(ca.fmax((Rd[0, 0] + Rd[1, 1] + Rd[2, 2] - 1.0) / 2.0, -1.0), 1.0)
    v = ca.vertcat(Rd[2, 1] - Rd[1, 2], Rd[0, 2] - Rd[2, 0], Rd[1, 0] - Rd[0, 1]) / 2.0
    s2 = ca.dot(v, v)
    small = s2 < _SMALL
    s = ca.sqrt(ca.if_else(small, 1.0, s2))
    factor = ca.if_else(small, 1.0, ca.atan2(s, c) / s)
    return ca.vertcat(dp, factor * v)


def symbolic_camera(stereo: StereoCamera) -> bool:
    """Whether the stereo pair has a symbolic form here (no lens distortion)."""
    d = stereo.camera.distortion
    return d is None or not np.any(np.asarray(d) != 0.0)


def _intrinsics(stereo: StereoCamera):
    c = stereo.camera
    fu, fv, u0, v0, skew = c._intrinsics
    return float(fu), float(fv), float(u0), float(v0), float(skew)


def stereo_features(stereo: StereoCamera, pc):
    """Stereo features SX (4N, 1) px, per point (u_l, v_l, u_r, v_r), of points ``pc`` (3, N).

    As :func:`servocell.pipeline.sensing.features` (points in the stereo frame).
    A point at or behind a camera gets finite meaningless values (its depth is
    replaced by 1 m): callers gate them with :func:`stereo_in_view`.
    """
    fu, fv, u0, v0, skew = _intrinsics(stereo)
    half_b = 0.5 * float(stereo.baseline)
    out = []
    for i in range(pc.shape[1]):
        X, Y, Z = pc[0, i], pc[1, i], pc[2, i]
        Zs = ca.if_else(Z > 1e-9, Z, 1.0)
        y = Y / Zs
        v = fv * y + v0
        for xc in (X - half_b, X + half_b):  # left camera at +b/2, right at -b/2
            x = xc / Zs
            out += [fu * x + skew * y + u0, v]
    return ca.vertcat(*out)


def stereo_in_view(stereo: StereoCamera, pc):
    """SX 1 when every point ``pc`` (3, N) is in both images and angles of view, else 0.

    As :meth:`servocell.camera.StereoCamera.in_view` (all points).
    """
    cam = stereo.camera
    fu, fv, u0, v0, skew = _intrinsics(stereo)
    half_b = 0.5 * float(stereo.baseline)
    ok = ca.SX(1.0)
    tan_half = None if cam.angle_of_view is None else float(np.tan(cam.angle_of_view / 2.0))
    for i in range(pc.shape[1]):
        X, Y, Z = pc[0, i], pc[1, i], pc[2, i]
        Zs = ca.if_else(Z > 1e-9, Z, 1.0)
        for xc in (X - half_b, X + half_b):
            ok = ca.logic_and(ok, Z > 0.0)
            if tan_half is not None:
                # atan2(r, Z) <= half  <=>  r <= tan(half) Z for Z > 0 (half < 90 deg)
                ok = ca.logic_and(ok, ca.sqrt(xc**2 + Y**2) <= tan_half * Z)
            if cam.image_size is not None:
                w, h = (float(s) for s in cam.image_size)
                u = fu * xc / Zs + skew * Y / Zs + u0
                v = fv * Y / Zs + v0
                ok = ca.logic_and(ok, ca.logic_and(ca.logic_and(u >= 0.0, u <= w), v >= 0.0))
                ok = ca.logic_and(ok, v <= h)
    return ok


def stereo_triangulate(stereo: StereoCamera, feats):
    """Stereo-frame points SX (3, N) from features (4N, 1) px (Eqs. 1-2 inverted).

    As :meth:`servocell.camera.StereoCamera.triangulate`: ``Z = b fu / (u_r - u_l)``,
    ``Y`` and ``X`` from the mean of the two images. A non-positive disparity gives
    finite meaningless values (gate with :func:`stereo_in_view`).
    """
    fu, fv, u0, v0, skew = _intrinsics(stereo)
    b = float(stereo.baseline)
    cols = []
    for i in range(feats.shape[0] // 4):
        ul, vl, ur, vr = (feats[4 * i + k] for k in range(4))
        disp = ur - ul
        Z = b * fu / ca.if_else(disp > 1e-12, disp, 1.0)
        Y = ((vl + vr) / 2.0 - v0) * Z / fv
        X = (((ul + ur) / 2.0 - u0) * Z - skew * Y) / fu
        cols.append(ca.vertcat(X, Y, Z))
    return ca.horzcat(*cols)


def linearized_pose(model, measured, T0, iterations: int = 3):
    """Rigid pose SX (4, 4) best mapping ``model`` (N, 3) onto ``measured`` (3, N), from ``T0``.

    Gauss-Newton on ``sum_i |R m_i + t - p_i|^2`` with ``R = exp([w]) R``,
    ``t = t + v``: each iteration solves the (6, 6) normal equations of the
    residuals linearized at the current pose, rows ``[I, -[R m_i]x]``. The same
    least-squares problem as Kabsch; from a start within a few degrees (the model's
    estimate of the tool pose) three iterations leave a difference far below the
    measurement noise (measured in the tests and in the stage 3 docstring).

    Parameters
    ----------
    model : (N, 3) ndarray
        Points in the body frame, m (constants).
    measured : SX (3, N)
        The same points measured in the world, m.
    T0 : SX (4, 4)
        Start pose.
    iterations : int
    """
    m = np.asarray(model, float)
    R, t = T0[:3, :3], T0[:3, 3]
    for _ in range(iterations):
        JtJ = ca.SX.zeros(6, 6)
        Jtr = ca.SX.zeros(6, 1)
        for i in range(m.shape[0]):
            rm = ca.mtimes(R, ca.DM(m[i]))
            J = ca.horzcat(ca.SX.eye(3), -_skew(rm))
            r = measured[:, i] - (rm + t)
            JtJ += ca.mtimes(J.T, J)
            Jtr += ca.mtimes(J.T, r)
        xi = ca.solve(JtJ, Jtr)
        R = ca.mtimes(exp_rotation(xi[3:]), R)
        t = t + xi[:3]
    return ca.vertcat(ca.horzcat(R, t), ca.DM([[0.0, 0.0, 0.0, 1.0]]))


def linearized_pose_numpy(
    model: np.ndarray, measured: np.ndarray, T0: np.ndarray, iterations: int = 3
) -> np.ndarray:
    """:func:`linearized_pose` in numpy: ``model``, ``measured`` (N, 3), ``T0`` (4, 4)."""
    from scipy.spatial.transform import Rotation

    m, P = np.asarray(model, float), np.asarray(measured, float)
    R, t = np.array(T0[:3, :3], float), np.array(T0[:3, 3], float)
    for _ in range(iterations):
        rm = m @ R.T
        J = np.zeros((len(m), 3, 6))
        J[:, :, :3] = np.eye(3)
        J[:, 0, 4], J[:, 0, 5] = rm[:, 2], -rm[:, 1]
        J[:, 1, 3], J[:, 1, 5] = -rm[:, 2], rm[:, 0]
        J[:, 2, 3], J[:, 2, 4] = rm[:, 1], -rm[:, 0]
        J = J.reshape(-1, 6)
        r = (P - rm - t).ravel()
        xi = np.linalg.solve(J.T @ J, J.T @ r)
        R = Rotation.from_rotvec(xi[3:]).as_matrix() @ R
        t = t + xi[:3]
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    return T


def distort_normalized(x, y, k):
    """OpenCV's distortion of normalized coordinates ``(x, y)``: ``(x_d, y_d)``.

    ``k`` = ``(k1, k2, p1, p2, k3)`` (numbers or SX); ``x``, ``y`` numpy arrays or SX.
    As :func:`servocell.camera.distortion.distort`, the same operations.
    """
    k1, k2, p1, p2, k3 = (k[i] for i in range(5))
    r2 = x * x + y * y
    radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
    yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
    return xd, yd


def undistort_normalized(xd, yd, k, steps: int = UNDISTORT_STEPS):
    """Ideal normalized coordinates of distorted ones: ``steps`` Newton steps from ``(xd, yd)``.

    Each step solves the 2 x 2 linearization of :func:`distort_normalized` in closed
    form (the Jacobian of :func:`servocell.camera.distortion.distortion_jacobian`), a
    fixed count so it compiles; :func:`servocell.camera.distortion.undistort` is the
    iteration to convergence. Inside the lens's invertible region the steps converge
    quadratically (:data:`UNDISTORT_STEPS`).
    """
    k1, k2, p1, p2, k3 = (k[i] for i in range(5))
    x, y = xd, yd
    for _ in range(int(steps)):
        r2 = x * x + y * y
        radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
        dradial = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2)
        off = 2.0 * x * y * dradial + 2.0 * p1 * x + 2.0 * p2 * y
        a = radial + 2.0 * x * x * dradial + 2.0 * p1 * y + 6.0 * p2 * x
        d = radial + 2.0 * y * y * dradial + 6.0 * p1 * y + 2.0 * p2 * x
        fx = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x) - xd
        fy = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y - yd
        det = a * d - off * off
        x, y = x - (d * fx - off * fy) / det, y - (a * fy - off * fx) / det
    return x, y


def lens_features(camera, baseline: float, pc, *, symbolic: bool = True):
    """Stereo features (4N,) px of points ``pc`` (3, N) through a camera vector (10,).

    ``camera`` = ``(fu, fv, u0, v0, skew, k1, k2, p1, p2, k3)`` (numbers or SX); each
    camera of the pair distorts its own normalized coordinates (as
    :meth:`servocell.camera.StereoCamera.project`). ``symbolic``: ``pc`` is SX and the
    depth is guarded as in :func:`stereo_features`; else ``pc`` a numpy (3, N) of
    points in front.
    """
    fu, fv, u0, v0, skew = (camera[i] for i in range(5))
    k = [camera[5 + i] for i in range(5)]
    half_b = 0.5 * float(baseline)
    X, Y, Z = pc[0, :], pc[1, :], pc[2, :]
    if symbolic:
        Zs = ca.if_else(Z > 1e-9, Z, 1.0)
    else:
        Zs = Z
    y = Y / Zs
    cols = []
    for xc in (X - half_b, X + half_b):  # left camera at +b/2, right at -b/2
        xd, yd = distort_normalized(xc / Zs, y, k)
        cols += [fu * xd + skew * yd + u0, fv * yd + v0]
    if symbolic:
        return ca.vertcat(*[cols[j][i] for i in range(pc.shape[1]) for j in range(4)])
    return np.column_stack(cols).ravel()


def undistort_features(camera: np.ndarray, feats, steps: int = UNDISTORT_STEPS):
    """Distortion-free pixels (4N,) of measured features (4N,) px, with the model camera.

    ``camera`` (10,) numbers, the calibration (:func:`servocell.pipeline.scene.camera_vector`):
    each pixel goes to distorted normalized coordinates, :func:`undistort_normalized`,
    and back through the same pinhole without distortion. ``feats`` SX or numpy.
    """
    fu, fv, u0, v0, skew = (float(c) for c in camera[:5])
    k = [float(c) for c in camera[5:10]]
    if isinstance(feats, np.ndarray):
        f = feats.reshape(-1, 2)
        u, v = f[:, 0], f[:, 1]
    else:
        u = ca.vertcat(*[feats[2 * i] for i in range(feats.shape[0] // 2)])
        v = ca.vertcat(*[feats[2 * i + 1] for i in range(feats.shape[0] // 2)])
    yd = (v - v0) / fv
    xd = (u - u0 - skew * yd) / fu
    x, y = undistort_normalized(xd, yd, k, steps)
    uu, vv = fu * x + skew * y + u0, fv * y + v0
    if isinstance(feats, np.ndarray):
        return np.column_stack([uu, vv]).ravel()
    return ca.vertcat(*[ca.vertcat(uu[i], vv[i]) for i in range(uu.shape[0])])


def lens_in_view(stereo: StereoCamera, pc, feats):
    """SX 1 when every point ``pc`` (3, N) is in both angles of view and its features
    ``feats`` (4N,) (:func:`lens_features`, the distorted pixels) are in both images.

    As :meth:`servocell.camera.StereoCamera.in_view` of the true camera.
    """
    cam = stereo.camera
    half_b = 0.5 * float(stereo.baseline)
    ok = ca.SX(1.0)
    tan_half = None if cam.angle_of_view is None else float(np.tan(cam.angle_of_view / 2.0))
    for i in range(pc.shape[1]):
        X, Y, Z = pc[0, i], pc[1, i], pc[2, i]
        for j, xc in enumerate((X - half_b, X + half_b)):
            ok = ca.logic_and(ok, Z > 0.0)
            if tan_half is not None:
                ok = ca.logic_and(ok, ca.sqrt(xc**2 + Y**2) <= tan_half * Z)
            if cam.image_size is not None:
                w, h = (float(s) for s in cam.image_size)
                u, v = feats[4 * i + 2 * j], feats[4 * i + 2 * j + 1]
                ok = ca.logic_and(ok, ca.logic_and(ca.logic_and(u >= 0.0, u <= w), v >= 0.0))
                ok = ca.logic_and(ok, v <= h)
    return ok


def fold_radius2(k) -> float:
    """Squared ideal radius of a lens's first fold (its radial part): inf if none.

    Where ``d(r radial(r)) / dr = 1 + 3 k1 r^2 + 5 k2 r^4 + 7 k3 r^6`` first reaches 0:
    beyond it the image folds back (several rays, or none, per pixel).
    """
    k1, k2, _p1, _p2, k3 = (float(c) for c in k)
    roots = np.roots([7.0 * k3, 5.0 * k2, 3.0 * k1, 1.0])
    real = roots[(np.abs(roots.imag) < 1e-12) & (roots.real > 0.0)].real
    return float(real.min()) if real.size else math.inf


def undistort_steps(camera: np.ndarray, image_size, tol_px: float = 1e-9) -> int:
    """Newton steps :func:`undistort_features` needs for a camera (10,) over its image.

    One more than the fewest that reach ``tol_px`` against the converged inversion
    (:func:`servocell.camera.distortion.undistort`) on a 33 x 27 grid over the image,
    inside 95 % of the lens's fold radius; at most :data:`UNDISTORT_STEPS`; 0 without
    distortion.
    """
    from servocell.camera.distortion import undistort

    fu, fv, u0, v0, skew = (float(c) for c in camera[:5])
    k = np.asarray(camera[5:10], float)
    if not np.any(k):
        return 0
    w, h = (float(s) for s in image_size)
    u, v = np.meshgrid(np.linspace(0.0, w, 33), np.linspace(0.0, h, 27))
    yd = (v.ravel() - v0) / fv
    xd = (u.ravel() - u0 - skew * yd) / fu
    exact = undistort(np.column_stack([xd, yd]), k, outside="nan")
    keep = np.isfinite(exact[:, 0]) & (np.sum(exact**2, axis=1) < 0.95**2 * fold_radius2(k))
    if not np.any(keep):
        return UNDISTORT_STEPS
    xd, yd, exact = xd[keep], yd[keep], exact[keep]
    for steps in range(1, UNDISTORT_STEPS):
        x, y = undistort_normalized(xd, yd, k, steps)
        err = np.max(np.hypot((x - exact[:, 0]) * fu, (y - exact[:, 1]) * fv))
        if err < tol_px:
            return steps + 1
    return UNDISTORT_STEPS
