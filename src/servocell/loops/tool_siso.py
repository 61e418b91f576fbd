"""The SISO tool-manipulation loops of Section 7 (Figures 8, 20-22).

A static camera at angle ``q_v`` watches the tip of a tool of length ``L_t`` on a
one-link arm at distance ``L`` (Figure 21). The tip is at
``(L - L_t cos q_mf, L_t sin q_mf)`` and its image coordinate is (Eqs. 72-73)::

    u_T = fu (Q + tan q_v) / (1 - Q tan q_v) = fu tan(beta + q_v),
    Q = tan(beta) = L_t sin q_mf / (L - L_t cos q_mf)

with ``q_mf = q_m + d_qm + q_m0`` (Eqs. 70-71). The tip is in view while
``|beta + q_v| <= alpha / 2``.

Blocks (Figure 8 and 22)::

    target ─► inverse kinematics ─────── q_ff ──┐
    u_bar ─► (+) ─► G_out (Eq. 74) ── q_fb ───(+)─ q_R ─► T_in ─► q_m ─► (+ d) ─► camera ─► u_T
              ▲ -                                                │
              └── feature: measured u_T in view, model estimate (Eq. 77) from q_m
                  out of view, blended over ``blend_time`` when the tool comes into
                  view (bumpless)

Controllers (``controller`` per run):

- ``"feedforward_feedback"``: ``q_R = q_ff + q_fb`` all the time (the paper's design);
- ``"feedback_only"``: ``q_R = q_fb``;
- ``"feedforward_only"``: ``q_R = q_ff`` (open loop: what the inverse kinematics
  alone achieves);
- ``"switching"`` (the paper's proposed future work, our design): feedforward alone
  while the tool is out of view, so nothing acts on the biased model estimate; once
  the tool is seen, (a) the joint disturbance is estimated from the image,
  ``d_hat = q_image(u_T) - q_m`` (Eq. 72 inverted), tracked by a first-order filter
  of time constant ``observer_time`` and subtracted from the feedforward target,
  and (b) the feedback error is faded in with the blend weight. Both hand-overs are
  continuous, so the switch is bumpless, and the feedforward stops driving the
  tool towards ``target + d``. Its feedforward also passes through the prefilter
  ``1/(3 tau_in s + 1)``, which cancels the zero of T_in: a step through T_in alone
  overshoots by 24.9 %, through both it does not overshoot at all. Its feedback
  is two-degree-of-freedom: it acts on the difference between the feature the
  model predicts for the feedforward move (a copy of T_in driven by the prefiltered
  feedforward, plus ``d_hat``) and the measured feature, so with a right model the
  feedback only corrects what the feedforward gets wrong, instead of pulling
  towards the final target during the move.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import control as ct
import numpy as np
from scipy.optimize import brentq

from servocell._validate import positive
from servocell.control import youla
from servocell.errors import InputError
from servocell.loops.averaging import accumulate, check_frames
from servocell.loops.camera_siso import _per_run
from servocell.sim.lti import LTIBlock

CONTROLLERS = ("feedforward_feedback", "feedback_only", "switching", "feedforward_only")


def tool_bearing(q_mf: np.ndarray, L: float, L_t: float) -> np.ndarray:
    """Bearing ``beta`` (rad) of the tool tip from the camera's X axis (Eq. 73: Q = tan beta)."""
    return np.arctan2(L_t * np.sin(q_mf), L - L_t * np.cos(q_mf))


def tool_feature(q_mf: np.ndarray, q_v: float, fu: float, L: float, L_t: float) -> np.ndarray:
    """Image coordinate of the tool tip, Eq. 72 (same unit as ``fu``)."""
    return fu * np.tan(tool_bearing(q_mf, L, L_t) + q_v)


def tool_tip_x(q_mf: np.ndarray, L: float, L_t: float) -> np.ndarray:
    """X coordinate of the tool tip in the inertial frame, m (the paper's P_TX)."""
    return L - L_t * np.cos(q_mf)


def tool_angle_from_image(
    u: np.ndarray, q_v: float, fu: float, L: float, L_t: float, near: np.ndarray
) -> np.ndarray:
    """Invert Eq. 72: the tool angle (rad) whose tip projects to ``u``.

    The viewing ray at bearing ``beta = atan(u / fu) - q_v`` meets the tip's circle
    (centre (L, 0), radius L_t) in up to two points; the one whose angle is closest
    to ``near`` (rad) is returned. Where the ray misses the circle, the tangent
    point is used.
    """
    beta = np.arctan(u / fu) - q_v
    disc = np.sqrt(np.maximum(L_t**2 - (L * np.sin(beta)) ** 2, 0.0))
    best = None
    for r in (L * np.cos(beta) - disc, L * np.cos(beta) + disc):
        q = np.arctan2(r * np.sin(beta), L - r * np.cos(beta))
        if best is None:
            best = q
        else:
            closer = np.abs(np.angle(np.exp(1j * (q - near)))) < np.abs(
                np.angle(np.exp(1j * (best - near)))
            )
            best = np.where(closer, q, best)
    return best


def tool_ik(tip_xy: np.ndarray, L: float) -> np.ndarray:
    """Inverse kinematics of the tool arm: joint angle (rad) that puts the tip at ``tip_xy``."""
    tip_xy = np.asarray(tip_xy, dtype=float)
    return np.arctan2(tip_xy[..., 1], L - tip_xy[..., 0])


def visible_intervals(
    q_v: float, angle_of_view: float, L: float, L_t: float, *, samples: int = 7201
) -> list[tuple[float, float]]:
    """Intervals of the tool angle ``q_mf`` in [-pi, pi] with the tip in view, rad.

    The edges are found to machine precision by root finding on
    ``|beta(q) + q_v| - alpha/2`` between the samples of a dense grid.
    """
    half = positive("angle_of_view", angle_of_view) / 2

    def margin(q: float) -> float:
        return half - abs(float(tool_bearing(np.array(q), L, L_t)) + q_v)

    grid = np.linspace(-np.pi, np.pi, samples)
    inside = np.array([margin(q) >= 0 for q in grid])
    if inside.all():
        return [(-np.pi, np.pi)]
    edges = []
    for i in np.nonzero(inside[1:] != inside[:-1])[0]:
        edges.append(brentq(margin, grid[i], grid[i + 1], xtol=1e-14))
    # pair the edges into [enter, leave] intervals, wrapping at +-pi
    intervals = []
    start = -np.pi if inside[0] else None
    for e in edges:
        if start is None:
            start = e
        else:
            intervals.append((start, e))
            start = None
    if start is not None:
        intervals.append((start, np.pi))
    return intervals


@dataclass(frozen=True, eq=False)
class ToolCell:
    """Camera, tool arm and inner loop of the SISO tool-manipulation setup (Figure 21).

    Attributes
    ----------
    q_v : float, rad
        Camera angle (fixed during tool manipulation).
    d : (B,) ndarray, rad
        Constant joint disturbance ``d_qm``.
    target : float, rad
        Target tool angle ``q_mf``.
    fu, L, L_t, tau_in, angle_of_view, q_m0
        Focal length (m), base distance (m), tool length (m), inner-loop time
        constant (s), full angle of view (rad), initial tool angle (rad).
    batch_exact : bool
        Every run's numbers independent of the batch it runs in, to the last bit
        (see ``LTIBlock.batch_exact``); the uncertainty sweeps set it.
    """

    q_v: float
    d: np.ndarray
    target: float
    fu: float = 2.8e-3
    L: float = 1.0
    L_t: float = 0.135
    tau_in: float = 0.01
    angle_of_view: float = np.deg2rad(120.0)
    q_m0: float = 0.0
    batch_exact: bool = False
    inner: LTIBlock = field(init=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "d", _per_run("d", self.d))
        for name in ("fu", "L", "L_t", "tau_in", "angle_of_view"):
            object.__setattr__(self, name, positive(name, getattr(self, name)))
        if self.L_t >= self.L:
            raise InputError("L_t", f"a tool shorter than L = {self.L} m", self.L_t)
        inner = LTIBlock.from_tf(youla.inner_loop(self.tau_in))
        inner = dataclasses.replace(inner, batch_exact=self.batch_exact)
        object.__setattr__(self, "inner", inner)

    @property
    def batch(self) -> int:
        """Number of runs."""
        return self.d.size

    def feature(self, q_mf: np.ndarray) -> np.ndarray:
        """Image coordinate of the tip for tool angles ``q_mf`` (Eq. 72)."""
        return tool_feature(q_mf, self.q_v, self.fu, self.L, self.L_t)

    def in_view(self, q_mf: np.ndarray) -> np.ndarray:
        """True where the tip is inside the angle of view."""
        return np.abs(tool_bearing(q_mf, self.L, self.L_t) + self.q_v) <= self.angle_of_view / 2

    @property
    def feature_target(self) -> float:
        """Image coordinate of the tip at the target, ``u_bar``."""
        return float(self.feature(np.array(self.target)))

    @property
    def feedforward(self) -> float:
        """Joint reference from the inverse kinematics of the target tip position, rad."""
        tip = np.array([tool_tip_x(self.target, self.L, self.L_t), self.L_t * np.sin(self.target)])
        return float(tool_ik(tip, self.L)) - self.q_m0

    def linearization_gain(self) -> float:
        """C1 of Eq. 75 (corrected), the slope of u_T at q_mf = 0."""
        return youla.tool_linearization_gain(self.fu, self.L, self.L_t, self.q_v)


def tool_controller(C1: float, tau_in: float, wn: float, zeta: float) -> ct.TransferFunction:
    """G_out of Eq. 74: the Youla design on the plant linearized at q_mf = 0."""
    return youla.controller(
        youla.camera_linearized_plant(C1, tau_in), youla.t_second_order(wn, zeta)
    )


@dataclass(frozen=True, eq=False)
class ToolLoop:
    """The tool-manipulation loop of Figures 8 and 22, batched over runs.

    States per run: inner loop (3), outer controller (3), blend weight ``w`` (1),
    disturbance estimate ``d_hat`` and prefiltered feedforward ``p`` (1 each), and the
    model copy of the inner loop (3); the last five are used by the switching
    controller only.

    Attributes
    ----------
    cell : ToolCell
    wn : float, rad/s
    zeta : (B,) ndarray
    controller : sequence of str, one of ``CONTROLLERS`` per run
    blend_time : float, s
        Time over which the measured feature replaces the estimate after the tool
        comes into view (and over which the switching controller fades in).
    observer_time : float or (B,) ndarray, s
        Time constant of the switching controller's disturbance estimate; it must
        exceed the measurement latency (a stale measurement of a moving tool
        estimates the wrong disturbance).

    """

    cell: ToolCell
    wn: float
    zeta: np.ndarray
    controller: tuple[str, ...]
    blend_time: float = 0.05
    observer_time: np.ndarray | float = 0.005
    outer: LTIBlock = field(init=False, repr=False)
    _ff: np.ndarray = field(init=False, repr=False)
    _switching: np.ndarray = field(init=False, repr=False)
    _open: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        B = self.cell.batch
        zeta = _per_run("zeta", self.zeta, B)
        object.__setattr__(self, "zeta", zeta)
        ctrl = tuple(self.controller)
        if len(ctrl) == 1:
            ctrl = ctrl * B
        if len(ctrl) != B or any(c not in CONTROLLERS for c in ctrl):
            raise InputError("controller", f"{B} names among {CONTROLLERS}", self.controller)
        object.__setattr__(self, "controller", ctrl)
        object.__setattr__(self, "blend_time", positive("blend_time", self.blend_time))
        obs = _per_run("observer_time", self.observer_time, B)
        if np.any(obs <= 0):
            raise InputError("observer_time", "positive times, s", self.observer_time)
        object.__setattr__(self, "observer_time", obs)
        C1 = self.cell.linearization_gain()
        designs = {z: tool_controller(C1, self.cell.tau_in, self.wn, z) for z in set(zeta)}
        outer = LTIBlock.from_tf([designs[z] for z in zeta])
        exact = self.cell.batch_exact
        object.__setattr__(self, "outer", dataclasses.replace(outer, batch_exact=exact))
        ff = np.array([c != "feedback_only" for c in ctrl], dtype=float) * self.cell.feedforward
        object.__setattr__(self, "_ff", ff)
        object.__setattr__(self, "_switching", np.array([c == "switching" for c in ctrl]))
        object.__setattr__(self, "_open", np.array([c == "feedforward_only" for c in ctrl]))

    @property
    def _iw(self) -> int:
        # index of the blend weight; d_hat, the prefilter and the model copy follow it
        return self.cell.inner.n + self.outer.n

    @property
    def nx(self) -> int:
        """States per run."""
        return 2 * self.cell.inner.n + self.outer.n + 3

    def initial_state(self) -> np.ndarray:
        """At rest at q_m = 0; the blend weight starts at 1 if the tool is already in view."""
        x = np.zeros((self.cell.batch, self.nx))
        x[:, self._iw] = self.cell.in_view(self.cell.d + self.cell.q_m0).astype(float)
        return x

    def _signals(self, x: np.ndarray, held: np.ndarray | None = None):
        cell = self.cell
        n = cell.inner.n
        xi, xc = x[:, :n], x[:, n : n + self.outer.n]
        iw = self._iw
        w, d_hat, pre = np.clip(x[:, iw], 0.0, 1.0), x[:, iw + 1], x[:, iw + 2]
        xmodel = x[:, iw + 3 :]
        q_m = cell.inner.output(xi, np.zeros(xi.shape[0]))  # T_in is strictly proper
        q_mf = q_m + cell.d + cell.q_m0
        visible = cell.in_view(q_mf)
        estimate = cell.feature(q_m + cell.q_m0)  # Eq. 77: the model, without d
        seen = cell.feature(q_mf) if held is None else held
        measured = np.where(visible, seen, estimate)
        feature = w * measured + (1.0 - w) * estimate
        # 2-DOF switching: compare with the feature the model predicts for the move
        q_model = cell.inner.output(xmodel, np.zeros(xmodel.shape[0]))
        predicted = cell.feature(q_model + d_hat + cell.q_m0)
        e = np.where(self._switching, w * (predicted - measured), cell.feature_target - feature)
        e = np.where(self._open, 0.0, e)
        q_R = np.where(self._switching, pre, self._ff) + self.outer.output(xc, e)
        return xi, xc, w, d_hat, pre, q_m, q_mf, visible, measured, feature, e, q_R

    def derivatives(self, t: float, x: np.ndarray, held: np.ndarray | None = None) -> np.ndarray:
        """State derivatives (B, nx); ``held`` (B,) replaces the camera's measurement."""
        xi, xc, w, d_hat, pre, q_m, _q_mf, visible, measured, _f, e, q_R = self._signals(x, held)
        cell = self.cell
        # the weight ramps up at 1/blend_time while the tip is seen; it drops to 0
        # within ~1 ms when the tip is lost (there is nothing to blend with then)
        w_raw = x[:, self._iw]
        dw = np.where(visible, np.where(w_raw < 1.0, 1.0 / self.blend_time, 0.0), -w_raw / 1e-3)
        q_seen = tool_angle_from_image(
            measured, cell.q_v, cell.fu, cell.L, cell.L_t, near=q_m + d_hat + cell.q_m0
        )
        d_meas = q_seen - cell.q_m0 - q_m
        dd = np.where(self._switching & visible, w * (d_meas - d_hat) / self.observer_time, 0.0)
        dp = np.where(self._switching, (self._ff - d_hat - pre) / (3.0 * cell.tau_in), 0.0)
        return np.concatenate(
            [
                cell.inner.derivatives(xi, q_R),
                self.outer.derivatives(xc, e),
                dw[:, None],
                dd[:, None],
                dp[:, None],
                cell.inner.derivatives(x[:, self._iw + 3 :], pre),
            ],
            axis=1,
        )

    def outputs(
        self, t: float, x: np.ndarray, held: np.ndarray | None = None
    ) -> dict[str, np.ndarray]:
        """Outputs ``q_mf`` and ``q_R`` (rad), ``p_tx`` (m), fed-back ``u``, ``in_view``, ``w``."""
        _xi, _xc, w, _d, _p, _q_m, q_mf, visible, _meas, feature, _e, q_R = self._signals(x, held)
        return {
            "q_mf": q_mf,
            "p_tx": tool_tip_x(q_mf, self.cell.L, self.cell.L_t),
            "u": feature,
            "q_R": q_R,
            "in_view": visible.astype(float),
            "w": w,
        }


@dataclass(frozen=True, eq=False)
class AveragedToolLoop:
    """The tool loop seen by a noisy camera that averages ``M`` frames (sampled-data).

    Frames at ``frame_rate`` Hz carry white feature noise of std ``frame_sigma``;
    every ``M`` frames in view, their mean becomes the measurement, held until the
    next mean (std ``frame_sigma / sqrt(M)``, latency about ``M / (2 frame_rate)``).
    Frames taken while the tool is out of view are discarded. Discrete states per
    run: ``[running sum, frames summed, held measurement]``.
    """

    loop: ToolLoop
    frame_rate: float
    frames: np.ndarray
    frame_sigma: float
    seed: int = 0
    _rng: np.random.Generator = field(init=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "frame_rate", positive("frame_rate", self.frame_rate))
        frames = check_frames(_per_run("frames", self.frames, self.loop.cell.batch))
        object.__setattr__(self, "frames", frames)
        object.__setattr__(self, "_rng", np.random.default_rng(self.seed))

    nz = 3

    @property
    def nx(self) -> int:
        """Continuous states per run."""
        return self.loop.nx

    @property
    def period(self) -> float:
        """One camera frame, s."""
        return 1.0 / self.frame_rate

    def initial_state(self) -> tuple[np.ndarray, np.ndarray]:
        """Continuous and discrete initial states (the held value starts at the model's)."""
        x0 = self.loop.initial_state()
        cell = self.loop.cell
        held = cell.feature(cell.d + cell.q_m0)
        return x0, np.stack([np.zeros_like(held), np.zeros_like(held), held], axis=1)

    def update(self, t: float, x: np.ndarray, z: np.ndarray) -> np.ndarray:
        """Take a frame; publish the average every M frames in view."""
        cell = self.loop.cell
        q_mf = cell.inner.output(x[:, : cell.inner.n], np.zeros(x.shape[0])) + cell.d + cell.q_m0
        visible = cell.in_view(q_mf)
        frame = cell.feature(q_mf) + self.frame_sigma * self._rng.normal(size=q_mf.shape)
        total, count, held, _ = accumulate(
            z[:, 0], z[:, 1], z[:, 2], frame, self.frames, keep=visible
        )
        return np.stack([total, count, held], axis=1)

    def derivatives(self, t: float, x: np.ndarray, z: np.ndarray) -> np.ndarray:
        """Continuous derivatives with the held measurement."""
        return self.loop.derivatives(t, x, held=z[:, 2])

    def outputs(self, t: float, x: np.ndarray, z: np.ndarray) -> dict[str, np.ndarray]:
        """As :meth:`ToolLoop.outputs`, with the held measurement."""
        return self.loop.outputs(t, x, held=z[:, 2])
