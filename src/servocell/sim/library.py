"""The first block library: LTI, gain, sum, static functions, saturation, switch, sources.

Every block here is batched: signals are ``(B, *shape)``. Robot blocks (the plant and
the feedback-linearizing interface of Eq. 23) live with the joint loop in
:mod:`servocell.loops.robot_plant` and :mod:`servocell.loops.joint`.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence

import control as ct
import numpy as np

from servocell._validate import as_array, positive
from servocell.errors import InputError
from servocell.geometry import quintic_blend
from servocell.sim.block import Block, Shape
from servocell.sim.lti import observable_form
from servocell.sim.xp import NUMPY


def port_shape(name: str, shape) -> Shape:
    """A port's shape, ``()`` or dimensions >= 1, checked (``name`` is the field in the error)."""
    try:
        shape = tuple(int(s) for s in np.atleast_1d(shape)) if shape != () else ()
    except (TypeError, ValueError):
        raise InputError(name, "a shape: () or (n,)", shape) from None
    if any(s < 1 for s in shape):
        raise InputError(name, "positive dimensions", shape)
    return shape


def realize(sys: ct.TransferFunction | ct.StateSpace) -> tuple[np.ndarray, ...]:
    """State-space matrices ``(A, B, C, D)`` of a python-control system.

    A SISO transfer function is realized in the observable canonical form of its
    monic denominator (the form :class:`servocell.sim.lti.LTIBlock` uses, so both
    simulators give the same numbers); a MIMO transfer function entry by entry
    (exact, not minimal); a state-space system as it is.
    """
    if isinstance(sys, ct.StateSpace):
        return tuple(np.array(m, dtype=float) for m in (sys.A, sys.B, sys.C, sys.D))
    if not isinstance(sys, ct.TransferFunction):
        raise InputError("sys", "a control.TransferFunction or control.StateSpace", sys)
    p, m = sys.noutputs, sys.ninputs
    blocks = [
        [observable_form(ct.tf(sys.num[i][j], sys.den[i][j])) for j in range(m)] for i in range(p)
    ]
    n = sum(b[0].shape[0] for row in blocks for b in row)
    A, B, C, D = np.zeros((n, n)), np.zeros((n, m)), np.zeros((p, n)), np.zeros((p, m))
    k = 0
    for i, row in enumerate(blocks):
        for j, (a, b, c, d) in enumerate(row):
            r = a.shape[0]
            A[k : k + r, k : k + r] = a
            B[k : k + r, j] = b
            C[i, k : k + r] = c
            D[i, j] = d
            k += r
    return A, B, C, D


class LTI(Block):
    """A linear time-invariant system from python-control, SISO or MIMO.

    Continuous (``sys.dt == 0``): ``xdot = A x + B u``, ``y = C x + D u``.
    Discrete (``sys.dt > 0``, the sample period in s): ``z+ = A z + B u``,
    ``y = C z + D u`` at the sample instants, held in between.

    Ports: ``u`` -> ``y``; scalar when the system has one input (output), else
    vectors of its inputs (outputs).

    A sequence of systems of one order (and one sample period) gives one
    realization per run: the matrices are then per-run parameters ``A``, ``B``,
    ``C``, ``D`` (C order), so a batch of designs (a Youla controller per camera
    angle, say) runs as one batch, and compiles once for the whole sweep.
    ``per_run=True`` makes one system's matrices per-run parameters as well
    (``simulate(..., params={"name.A": (B, n, n)})``). Without it a single
    system's matrices are constants of the build: the compiled code then skips
    their structural zeros (a block-diagonal controller per joint is mostly zeros),
    which a parameter cannot.

    Parameters
    ----------
    sys : control.TransferFunction or control.StateSpace, or a sequence of them
    name : str
    per_run : bool
        Declare the matrices as per-run parameters even for one system.
    """

    def __init__(
        self,
        sys: ct.TransferFunction | ct.StateSpace | Sequence[ct.TransferFunction | ct.StateSpace],
        *,
        name: str,
        per_run: bool = False,
    ) -> None:
        systems = list(sys) if isinstance(sys, list | tuple) else [sys]
        if not systems:
            raise InputError(f"{name}.sys", "at least one system", sys)
        mats = [realize(g) for g in systems]
        shapes = {tuple(m.shape for m in ms) for ms in mats}
        dts = {g.dt for g in systems}
        if len(shapes) != 1 or len(dts) != 1:
            raise InputError(
                f"{name}.sys",
                "systems of one order, size and sample period",
                f"{len(shapes)} shapes, sample periods {sorted(map(str, dts))}",
            )
        dt = systems[0].dt
        if dt is True:
            raise InputError(f"{name}.sys.dt", "a sample period in s (not True)", dt)
        self.sys = systems[0] if len(systems) == 1 else systems
        stacked = [np.stack([ms[i] for ms in mats]) for i in range(4)]
        self._setup(*stacked, period=None if not dt else float(dt), name=name, per_run=per_run)

    @classmethod
    def from_matrices(
        cls, A, B, C, D, *, name: str, period: float | None = None, per_run: bool = False
    ) -> LTI:
        """An LTI block from state-space matrices, one realization or one per run.

        Parameters
        ----------
        A, B, C, D : ndarray
            ``(n, n)``, ``(n, m)``, ``(p, n)``, ``(p, m)``, or with a leading run
            axis ``(R, ...)`` for one realization per run.
        name : str
        period : float, optional
            Sample period, s (a discrete block); continuous when None.
        per_run : bool
            Declare the matrices as per-run parameters even for one realization.
        """
        mats = [np.asarray(m, dtype=float) for m in (A, B, C, D)]
        if mats[0].ndim == 2:
            mats = [m[None] for m in mats]
        R = mats[0].shape[0]
        if any(m.ndim != 3 or m.shape[0] != R for m in mats):
            raise InputError(
                f"{name}.A", "matrices with one leading run axis", [m.shape for m in mats]
            )
        self = cls.__new__(cls)
        self.sys = None
        self._setup(*mats, period=period, name=name, per_run=per_run)
        return self

    def _setup(self, A, B, C, D, *, period: float | None, name: str, per_run: bool) -> None:
        """Declare the block for stacked realizations ``(R, ...)`` (R = 1: one system)."""
        n, m, p = A.shape[1], B.shape[2], C.shape[1]
        if A.shape[1:] != (n, n) or B.shape[1] != n or C.shape[2] != n or D.shape[1:] != (p, m):
            raise InputError(
                f"{name}",
                "consistent A (n, n), B (n, m), C (p, n), D (p, m)",
                [A.shape, B.shape, C.shape, D.shape],
            )
        self.A, self.B, self.C, self.D = A[0], B[0], C[0], D[0]
        self.varying = bool(per_run) or A.shape[0] > 1
        feedthrough = {"u"} if np.any(D != 0) else set()
        self._declare(
            name,
            {"u": () if m == 1 else (m,)},
            {"y": () if p == 1 else (p,)},
            nx=0 if period else n,
            nz=n if period else 0,
            period=period,
            feedthrough=feedthrough,
            params=dict(zip("ABCD", (A[0], B[0], C[0], D[0]), strict=True))
            if self.varying
            else None,
        )
        if A.shape[0] > 1:
            self.run_params = dict(zip("ABCD", (A, B, C, D), strict=True))
        # the constant matrices as the transposes of C-contiguous copies: numpy's
        # ``v @ M.T`` (NUMPY.matvec) then multiplies by those contiguous arrays
        self._const = {k: np.ascontiguousarray(getattr(self, k).T).T for k in "ABCD"}
        self._scalar_in, self._scalar_out = m == 1, p == 1

    symbolic = True

    def _prod(self, xp, p, key: str, v):
        """``M v`` for this run's (or every run's) matrix ``M``."""
        if self.varying:
            return xp.matvec(xp.matrix(p[key], getattr(self, key).shape), v)
        return xp.matvec(self._const[key], v)

    def _u(self, xp, u):
        v = u["u"]
        return xp.column(v) if self._scalar_in else v

    def output(self, t, x, z, u, p, xp=NUMPY):
        y = self._prod(xp, p, "C", z if self.period else x)
        if self.feedthrough:
            y = y + self._prod(xp, p, "D", self._u(xp, u))
        return {"y": xp.entry(y, 0) if self._scalar_out else y}

    def derivative(self, t, x, z, u, p, xp=NUMPY):
        return self._prod(xp, p, "A", x) + self._prod(xp, p, "B", self._u(xp, u))

    def update(self, t, x, z, u, p, xp=NUMPY):
        return self._prod(xp, p, "A", z) + self._prod(xp, p, "B", self._u(xp, u))

    def dc_state(self, u: float | np.ndarray) -> np.ndarray:
        """Equilibrium states (n,) for a constant input (A invertible; continuous only)."""
        u = np.broadcast_to(np.asarray(u, dtype=float), (self.B.shape[1],))
        return -np.linalg.solve(self.A, self.B @ u)


class Gain(Block):
    """``y = k u``: a scalar gain on a signal of any shape, or a matrix on a vector.

    ``k`` is a per-run parameter (``simulate(..., params={"name.k": (B, *k.shape)})``).

    Parameters
    ----------
    k : float or (p, m) array_like
    name : str
    shape : tuple, optional
        Shape of the signal for a scalar gain (default scalar).
    """

    def __init__(self, k, *, name: str, shape: Shape = ()) -> None:
        k = as_array(f"{name}.k", k)
        if k.ndim == 0:
            shape = port_shape(f"{name}.shape", shape)
            ins, outs = shape, shape
        elif k.ndim == 2:
            ins, outs = (k.shape[1],), (k.shape[0],)
        else:
            raise InputError(f"{name}.k", "a scalar or a (p, m) matrix", f"shape {k.shape}")
        self.k = k
        self._declare(name, {"u": ins}, {"y": outs}, params={"k": k})

    symbolic = True

    def output(self, t, x, z, u, p, xp=NUMPY):
        v = u["u"]
        if self.k.ndim == 0:
            return {"y": xp.expand(p["k"], v) * v}
        return {"y": xp.matvec(xp.matrix(p["k"], self.k.shape), v)}


class Sum(Block):
    """``y = sum_i sign_i in_i``: ports ``in0``, ``in1``, ... -> ``y``.

    Parameters
    ----------
    signs : str
        One ``+`` or ``-`` per input, e.g. ``"+-"`` for ``in0 - in1``.
    name : str
    shape : tuple, optional
        Shape of the signals (default scalar).
    """

    def __init__(self, signs: str, *, name: str, shape: Shape = ()) -> None:
        if not isinstance(signs, str) or not signs or set(signs) - {"+", "-"}:
            raise InputError(f"{name}.signs", "a string of '+' and '-', e.g. '+-'", signs)
        shape = port_shape(f"{name}.shape", shape)
        self.signs = signs
        self._declare(name, {f"in{i}": shape for i in range(len(signs))}, {"y": shape})

    symbolic = True

    def output(self, t, x, z, u, p, xp=NUMPY):
        y = None
        for i, s in enumerate(self.signs):
            v = u[f"in{i}"]
            if y is None:
                y = +v if s == "+" else -v  # +v: a new array, not the input's
            elif s == "+":
                y = y + v
            else:
                y = y - v
        return {"y": y}


class Constant(Block):
    """A constant source ``y = value`` (a per-run parameter ``value``).

    With ``per_run=True`` the first axis of ``value`` runs over the runs: one value
    per run, e.g. each run's camera bearing in a sweep.
    """

    def __init__(self, value, *, name: str, per_run: bool = False) -> None:
        value = as_array(f"{name}.value", value)
        if per_run:
            if value.ndim < 1 or value.shape[0] < 1:
                raise InputError(f"{name}.value", "an array with a leading run axis", value.shape)
            self._declare(name, {}, {"y": value.shape[1:]}, params={"value": value[0]})
            self.run_params = {"value": value}
        else:
            self._declare(name, {}, {"y": value.shape}, params={"value": value})

    symbolic = True

    def output(self, t, x, z, u, p, xp=NUMPY):
        return {"y": p["value"]}


class Step(Block):
    """A step source: ``initial`` before ``t_step``, ``value`` from it on.

    Parameters ``value``, ``initial`` and ``t_step`` (s) are per run (override them
    with ``simulate(..., params={"name.value": (B, *shape)})``).
    """

    def __init__(self, value, *, name: str, t_step: float = 0.0, initial=0.0) -> None:
        value = as_array(f"{name}.value", value)
        initial = np.broadcast_to(as_array(f"{name}.initial", initial), value.shape)
        if not np.isfinite(t_step) or t_step < 0:
            raise InputError(f"{name}.t_step", "a time >= 0 in s", t_step)
        self.t_step = float(t_step)
        self._declare(
            name,
            {},
            {"y": value.shape},
            params={"value": value, "initial": initial, "t_step": np.array(self.t_step)},
        )

    symbolic = True

    def output(self, t, x, z, u, p, xp=NUMPY):
        on = xp.expand(t >= p["t_step"], p["value"])
        return {"y": xp.where(on, p["value"], p["initial"])}


class Quintic(Block):
    """A rest-to-rest quintic move from ``start`` to ``target`` over ``duration`` s.

    ``y = start + (target - start) s^3 (10 - 15 s + 6 s^2)``, ``s = clip(t / duration)``:
    zero speed and acceleration at both ends. ``start``, ``target`` and ``duration``
    (s, > 0) are per run.
    """

    def __init__(self, start, target, duration: float, *, name: str) -> None:
        start, target = as_array(f"{name}.start", start), as_array(f"{name}.target", target)
        if start.shape != target.shape:
            raise InputError(f"{name}.target", f"the shape of start {start.shape}", target.shape)
        self.duration = positive(f"{name}.duration", duration)
        self._declare(
            name,
            {},
            {"y": start.shape},
            params={"start": start, "target": target, "duration": np.array(self.duration)},
        )

    symbolic = True

    def output(self, t, x, z, u, p, xp=NUMPY):
        s = xp.expand(xp.clip(t / p["duration"], 0.0, 1.0), p["start"])
        return {"y": p["start"] + (p["target"] - p["start"]) * quintic_blend(s)}


class Function(Block):
    """A static (memoryless) nonlinear function of its inputs, e.g. the camera projection.

    Parameters
    ----------
    fn : callable
        ``fn(**inputs) -> dict`` of outputs (or one array when there is one output);
        batched: each input arrives as ``(B, *shape)``. With ``time=True`` it is
        called as ``fn(t, **inputs)``.
    inputs, outputs : dict of str to tuple
        Port shapes.
    name : str
    units : dict of str to str, optional
    time : bool
        Pass the time (s) as the first argument.
    sym : callable, optional
        The same function on one run's CasADi SX column vectors (``ca.tan``,
        ``ca.sin``, ...), with the same arguments; given, the block compiles.
    xp : bool
        ``fn`` takes the array namespace as the keyword ``xp``
        (:mod:`servocell.sim.xp`: ``xp.tan``, ``xp.where``, ``xp.entry``, ...): the
        one definition serves both engines, and the block compiles.
    """

    def __init__(
        self,
        fn: Callable,
        *,
        inputs: Mapping[str, Shape],
        outputs: Mapping[str, Shape],
        name: str,
        units: Mapping[str, str] | None = None,
        time: bool = False,
        sym: Callable | None = None,
        xp: bool = False,
    ) -> None:
        if not callable(fn):
            raise InputError(f"{name}.fn", "a callable", fn)
        if sym is not None and not callable(sym):
            raise InputError(f"{name}.sym", "a callable or None", sym)
        self.fn, self.time, self.sym, self.takes_xp = fn, bool(time), sym, bool(xp)
        self.symbolic = sym is not None or self.takes_xp
        self._declare(
            name,
            {k: port_shape(f"{name}.{k}", s) for k, s in inputs.items()},
            {k: port_shape(f"{name}.{k}", s) for k, s in outputs.items()},
            units=units,
        )

    def output(self, t, x, z, u, p, xp=NUMPY):
        if self.takes_xp:
            fn, kw = self.fn, {"xp": xp}
        else:
            fn, kw = (self.sym if xp.symbolic else self.fn), {}
        y = fn(t, **u, **kw) if self.time else fn(**u, **kw)
        if not isinstance(y, Mapping):
            if len(self.outputs) != 1:
                raise InputError(f"{self.name}.fn", "a dict of outputs", type(y).__name__)
            y = {next(iter(self.outputs)): y}
        return {k: xp.asarray(y[k]) for k in self.outputs}


class Saturation(Block):
    """``y = clip(u, lower, upper)`` elementwise; ``lower`` and ``upper`` are per run.

    Infinite bounds are allowed as the defaults; a per-run value must be finite.
    """

    def __init__(self, lower, upper, *, name: str, shape: Shape = ()) -> None:
        shape = port_shape(f"{name}.shape", shape)
        self.lower = np.broadcast_to(as_array(f"{name}.lower", lower, finite=False), shape)
        self.upper = np.broadcast_to(as_array(f"{name}.upper", upper, finite=False), shape)
        if np.any(self.lower > self.upper):
            raise InputError(f"{name}.upper", "bounds >= lower", upper)
        self._declare(
            name, {"u": shape}, {"y": shape}, params={"lower": self.lower, "upper": self.upper}
        )

    symbolic = True

    def output(self, t, x, z, u, p, xp=NUMPY):
        return {"y": xp.clip(u["u"], p["lower"], p["upper"])}


class Switch(Block):
    """``y = in0`` where ``ctrl >= threshold``, else ``in1`` (per run and entry).

    Ports ``in0``, ``in1``, ``ctrl`` -> ``y``; ``ctrl`` is scalar per run or of the
    signals' shape. ``threshold`` is a per-run parameter.
    """

    def __init__(
        self, *, name: str, threshold: float = 0.5, shape: Shape = (), ctrl_shape: Shape = ()
    ) -> None:
        shape = port_shape(f"{name}.shape", shape)
        ctrl_shape = port_shape(f"{name}.ctrl_shape", ctrl_shape)
        if ctrl_shape not in ((), shape):
            raise InputError(f"{name}.ctrl_shape", f"() or {shape}", ctrl_shape)
        self.threshold = float(threshold)
        self._declare(
            name,
            {"in0": shape, "in1": shape, "ctrl": ctrl_shape},
            {"y": shape},
            params={"threshold": np.array(self.threshold)},
        )

    symbolic = True

    def output(self, t, x, z, u, p, xp=NUMPY):
        c = xp.expand(u["ctrl"], u["in0"])
        return {"y": xp.where(c >= xp.expand(p["threshold"], c), u["in0"], u["in1"])}


class ZeroOrderHold(Block):
    """Samples ``u`` every ``period`` s and holds it: ``y(t) = u(k period)``.

    ``period`` is not a per-run parameter: it is the block's sample schedule, which
    every run of a batch shares (the steps the engines update it at).
    """

    def __init__(self, period: float, *, name: str, shape: Shape = ()) -> None:
        shape = port_shape(f"{name}.shape", shape)
        self._declare(name, {"u": shape}, {"y": shape}, period=period)

    symbolic = True

    def output(self, t, x, z, u, p, xp=NUMPY):
        return {"y": u["u"]}

    def update(self, t, x, z, u, p, xp=NUMPY):
        return z


class WhiteNoise(Block):
    """Gaussian white noise, a new draw every ``period`` s, held in between.

    ``y = sigma * w`` with ``w`` standard normal from the run's own stream
    (``simulate(..., seed=...)``); ``sigma`` is a per-run parameter, ``period`` the
    sample schedule the runs share (as :class:`ZeroOrderHold`'s).
    """

    def __init__(self, sigma, period: float, *, name: str, shape: Shape = ()) -> None:
        shape = port_shape(f"{name}.shape", shape)
        sigma = np.broadcast_to(as_array(f"{name}.sigma", sigma), shape)
        if np.any(sigma < 0):
            raise InputError(f"{name}.sigma", "standard deviations >= 0", sigma)
        self.noise_shape = shape
        self._declare(name, {}, {"y": shape}, period=period, params={"sigma": sigma})

    symbolic = True

    def output(self, t, x, z, u, p, xp=NUMPY):
        return {"y": p["sigma"] * p["noise"]}

    def update(self, t, x, z, u, p, xp=NUMPY):
        return z
