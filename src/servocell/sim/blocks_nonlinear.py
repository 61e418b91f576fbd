"""Nonlinear and memory blocks: dead zone, quantizer, limited integrator, rate limiter,
backlash and transport delay.

Each block's math is written once with the array namespace ``xp``
(:mod:`servocell.sim.xp`), so it runs on the numpy engine and compiles. Every
numeric setting that does not fix the number of states is a per-run parameter
(``simulate(..., params={"dz.upper": (B,) values})``); the ones that do (a delay's
length in samples, a block's period) are fixed when the block is built.

The memory blocks that need the previous output (:class:`RateLimiter`,
:class:`Backlash`) and the buffered :class:`TransportDelay` are discrete: they act
at their sample instants ``t = k period`` and hold their output in between, as
their Simulink counterparts do at each major step. Give them ``period = dt`` to act
at every step of the simulation.
"""

from __future__ import annotations

import control as ct
import numpy as np

from servocell._validate import as_array, positive, whole
from servocell.errors import InputError
from servocell.sim.block import Block, Shape
from servocell.sim.library import LTI, port_shape
from servocell.sim.xp import NUMPY

__all__ = [
    "Backlash",
    "DeadZone",
    "Integrator",
    "Quantizer",
    "RateLimiter",
    "TransportDelay",
    "block_shape",
    "per_entry",
    "to_signal",
    "to_states",
]


def block_shape(name: str, shape) -> Shape:
    """A signal shape, ``()`` or ``(n,)``, checked (``name`` is the field in the error)."""
    shape = port_shape(name, shape)
    if len(shape) > 1:
        raise InputError(name, "a shape () or (n,) with n >= 1", shape)
    return shape


def per_entry(name: str, value, shape: Shape, *, finite: bool = True) -> np.ndarray:
    """``value`` broadcast to the signal shape (one setting per entry), as a float array."""
    v = as_array(name, value, finite=finite)
    try:
        return np.array(np.broadcast_to(v, shape), dtype=float)
    except ValueError:
        raise InputError(
            name, f"a number or an array of shape {shape}", f"shape {v.shape}"
        ) from None


def to_states(xp, v, scalar: bool):
    """A signal as a per-run state vector: ``(B,)`` -> ``(B, 1)`` for a scalar port."""
    return xp.column(v) if scalar else v


def to_signal(xp, s, scalar: bool):
    """A per-run state vector as a signal: ``(B, 1)`` -> ``(B,)`` for a scalar port."""
    return xp.entry(s, 0) if scalar else s


def _not_below(name: str, lower: np.ndarray, upper: np.ndarray, what: str) -> None:
    if np.any(upper < lower):
        raise InputError(name, f"values >= {what} ({lower.tolist()})", upper.tolist())


def _first_sample(t, period: float):
    """True at the block's first sample ``t = 0`` (half a period: robust to rounding)."""
    return t < 0.5 * period


class DeadZone(Block):
    """Zero output inside ``[lower, upper]``, the input less the edge outside it.

    ``y = u - upper`` for ``u > upper``, ``u - lower`` for ``u < lower``, else 0
    (Simulink's Dead Zone). ``lower`` and ``upper`` are per-run parameters, one per
    entry of the signal.

    Parameters
    ----------
    lower, upper : float or (n,) array_like
        Start and end of the dead zone, the signal's unit; ``lower <= upper``.
    name : str
    shape : tuple, optional
        ``()`` (default) or ``(n,)``.
    """

    def __init__(self, lower, upper, *, name: str, shape: Shape = ()) -> None:
        shape = block_shape(f"{name}.shape", shape)
        lo = per_entry(f"{name}.lower", lower, shape)
        hi = per_entry(f"{name}.upper", upper, shape)
        _not_below(f"{name}.upper", lo, hi, "lower")
        self._declare(name, {"u": shape}, {"y": shape}, params={"lower": lo, "upper": hi})

    symbolic = True

    def output(self, t, x, z, u, p, xp=NUMPY):
        v, lo, hi = u["u"], p["lower"], p["upper"]
        return {"y": xp.where(v > hi, v - hi, xp.where(v < lo, v - lo, 0.0 * v))}


class Quantizer(Block):
    """``y = quantum * round(u / quantum)``: a signal read at a finite resolution.

    ``mode="round"`` rounds to the nearest level, halves away from zero (Simulink's
    Quantizer); ``mode="floor"`` takes the level at or below (an incremental
    encoder's count times its resolution). ``quantum`` is a per-run parameter.

    Parameters
    ----------
    quantum : float or (n,) array_like
        The resolution (> 0), the signal's unit: for an encoder of ``c`` counts per
        revolution, ``2 pi / c`` rad.
    name : str
    shape : tuple, optional
    mode : {"round", "floor"}
    """

    def __init__(self, quantum, *, name: str, shape: Shape = (), mode: str = "round") -> None:
        shape = block_shape(f"{name}.shape", shape)
        q = per_entry(f"{name}.quantum", quantum, shape)
        if np.any(q <= 0):
            raise InputError(f"{name}.quantum", "a resolution > 0", q.tolist())
        if mode not in ("round", "floor"):
            raise InputError(f"{name}.mode", "'round' or 'floor'", mode)
        self.mode = mode
        self._declare(name, {"u": shape}, {"y": shape}, params={"quantum": q})

    symbolic = True

    def output(self, t, x, z, u, p, xp=NUMPY):
        q = p["quantum"]
        s = u["u"] / q
        if self.mode == "floor":
            level = xp.floor(s)
        else:
            # half away from zero, written with floor alone (both namespaces have it)
            level = xp.where(s >= 0.0, xp.floor(s + 0.5), -xp.floor(0.5 - s))
        return {"y": q * level}


class Integrator(Block):
    """``y = integral of u``, optionally held within ``[lower, upper]`` (Simulink's Integrator).

    The state stops at a limit while the input pushes into it and leaves it as soon
    as the input turns: ``xdot = u``, except ``min(u, 0)`` at or above ``upper`` and
    ``max(u, 0)`` at or below ``lower``; ``y = clip(x, lower, upper)``. With a fixed
    step the state meets a limit within one step, so it may pass it by up to
    ``|u| dt`` in that step (the output is clipped exactly); it then leaves the
    limit up to that much later.

    Parameters ``initial``, ``lower``, ``upper`` are per run (``lower`` and
    ``upper`` may be infinite by default, but a per-run override must be finite).

    Parameters
    ----------
    lower, upper : float or (n,) array_like
        Limits, the output's unit (``-inf``, ``inf``: none).
    name : str
    initial : float or (n,) array_like
        Initial state.
    shape : tuple, optional
    """

    def __init__(
        self, lower=-np.inf, upper=np.inf, *, name: str, initial=0.0, shape: Shape = ()
    ) -> None:
        shape = block_shape(f"{name}.shape", shape)
        lo = per_entry(f"{name}.lower", lower, shape, finite=False)
        hi = per_entry(f"{name}.upper", upper, shape, finite=False)
        if np.any(np.isnan(lo)) or np.any(np.isnan(hi)):
            raise InputError(f"{name}.lower", "limits that are numbers (inf allowed)", [lo, hi])
        _not_below(f"{name}.upper", lo, hi, "lower")
        x0 = per_entry(f"{name}.initial", initial, shape)
        self._scalar, self._n = shape == (), int(np.prod(shape, dtype=int))
        self._declare(
            name,
            {"u": shape},
            {"y": shape},
            nx=self._n,
            feedthrough=set(),
            params={"lower": lo, "upper": hi, "initial": x0},
        )

    symbolic = True

    def initial_state(self, p):
        x0 = np.asarray(p["initial"], dtype=float)
        return x0.reshape(x0.shape[0], self._n)

    def output(self, t, x, z, u, p, xp=NUMPY):
        return {"y": xp.clip(to_signal(xp, x, self._scalar), p["lower"], p["upper"])}

    def derivative(self, t, x, z, u, p, xp=NUMPY):
        s, v = to_signal(xp, x, self._scalar), u["u"]
        rate = xp.where(s >= p["upper"], xp.minimum(v, 0.0), v)
        rate = xp.where(s <= p["lower"], xp.maximum(rate, 0.0), rate)
        return to_states(xp, rate, self._scalar)


class _PreviousOutput(Block):
    """A discrete block whose output at a sample depends on its previous output.

    ``z`` holds the previous output; the first sample (``t = 0``) starts from the
    per-run parameter ``initial`` (``z`` starts at zeros, so the block reads
    ``initial`` there rather than offsetting ``z``: what it stores is exactly its
    output).
    """

    def _setup(self, name: str, shape: Shape, period: float, initial, params: dict) -> None:
        period = positive(f"{name}.period", period)
        self._scalar = shape == ()
        n = int(np.prod(shape, dtype=int))
        params = {**params, "initial": per_entry(f"{name}.initial", initial, shape)}
        self._declare(name, {"u": shape}, {"y": shape}, nz=n, period=period, params=params)

    def _previous(self, t, z, p, xp):
        return xp.where(
            _first_sample(t, self.period), p["initial"], to_signal(xp, z, self._scalar)
        )

    def _next(self, t, prev, v, p, xp):
        raise NotImplementedError

    def output(self, t, x, z, u, p, xp=NUMPY):
        return {"y": self._next(t, self._previous(t, z, p, xp), u["u"], p, xp)}

    def update(self, t, x, z, u, p, xp=NUMPY):
        y = self.output(t, x, z, u, p, xp)["y"]
        return to_states(xp, y, self._scalar)

    symbolic = True


class RateLimiter(_PreviousOutput):
    """The output follows the input at a bounded rate, sample by sample.

    ``y_k = y_{k-1} + clip(u_k - y_{k-1}, -falling T, rising T)`` at ``t = k T``
    (``T`` the period), from ``y_{-1} = initial``: Simulink's discrete Rate Limiter,
    whose output at ``t = 0`` is already limited from its initial condition. A step
    of height ``h`` at ``t = 0`` gives the ramp ``min(h, rising (t + T))`` at every
    sample. ``rising``, ``falling`` and ``initial`` are per run.

    Parameters
    ----------
    rising, falling : float or (n,) array_like
        Largest rise and fall rates, > 0, the signal's unit per s.
    period : float
        Sample period ``T``, s (a multiple of the simulation's ``dt``).
    name : str
    initial : float or (n,) array_like
        The output before the first sample (Simulink's initial condition).
    shape : tuple, optional
    """

    def __init__(
        self, rising, falling=None, *, period: float, name: str, initial=0.0, shape: Shape = ()
    ) -> None:
        shape = block_shape(f"{name}.shape", shape)
        up = per_entry(f"{name}.rising", rising, shape)
        down = per_entry(f"{name}.falling", rising if falling is None else falling, shape)
        for field, v in (("rising", up), ("falling", down)):
            if np.any(v <= 0):
                raise InputError(f"{name}.{field}", "rates > 0 (per s)", v.tolist())
        self._setup(name, shape, period, initial, {"rising": up, "falling": down})

    def _next(self, t, prev, v, p, xp):
        T = self.period
        return prev + xp.clip(v - prev, -p["falling"] * T, p["rising"] * T)


class Backlash(_PreviousOutput):
    """Play of total width ``width``: the output moves only when the input pushes it.

    ``y_k = clip(y_{k-1}, u_k - width / 2, u_k + width / 2)`` at each sample
    ``t = k T``, from ``y_{-1} = initial`` (Simulink's Backlash; gear backlash
    between a motor angle ``u`` and a link angle ``y``). The play operator does not
    depend on the rate, so at the samples this is the continuous backlash of the
    sampled input whenever the input turns at sample instants. ``width`` and
    ``initial`` are per run.

    Parameters
    ----------
    width : float or (n,) array_like
        Total play, >= 0, the signal's unit.
    period : float
        Sample period, s.
    name : str
    initial : float or (n,) array_like
        The output before the first sample.
    shape : tuple, optional
    """

    def __init__(self, width, *, period: float, name: str, initial=0.0, shape: Shape = ()) -> None:
        shape = block_shape(f"{name}.shape", shape)
        w = per_entry(f"{name}.width", width, shape)
        if np.any(w < 0):
            raise InputError(f"{name}.width", "a play width >= 0", w.tolist())
        self._setup(name, shape, period, initial, {"width": w})

    def _next(self, t, prev, v, p, xp):
        half = 0.5 * p["width"]
        return xp.clip(prev, v - half, v + half)


class TransportDelay(Block):
    """``y(t) = u(t - delay)``: a pure delay, exact at the samples, or its Pade form.

    Buffered (default): a discrete block of period ``period`` holding the last
    ``m = delay / period`` samples; at every sample ``t = k period``,
    ``y = u((k - m) period)`` exactly (``initial`` before ``t = delay``), held in
    between. Give ``period = dt``: a delayed step or ramp then equals the shifted
    input at every step. With ``m >= 1`` the output does not depend on the current
    input, so the block breaks algebraic loops.

    ``pade=n``: the continuous ``n``-th order Pade approximation of ``exp(-delay s)``
    (``control.pade(delay, n)``), an LTI block (``initial`` is not used).

    Parameters
    ----------
    delay : float
        The delay, s (>= 0; a multiple of ``period`` when buffered).
    name : str
    period : float, optional
        Sample period of the buffer, s (required unless ``pade`` is given).
    pade : int, optional
        Order of the Pade approximation instead of the buffer.
    initial : float or (n,) array_like
        Output before ``t = delay`` (buffered; a per-run parameter).
    shape : tuple, optional
    """

    def __init__(
        self,
        delay: float,
        *,
        name: str,
        period: float | None = None,
        pade: int | None = None,
        initial=0.0,
        shape: Shape = (),
    ) -> None:
        try:
            delay = float(delay)
        except (TypeError, ValueError):
            raise InputError(f"{name}.delay", "a delay >= 0 in s", delay) from None
        if not np.isfinite(delay) or delay < 0:
            raise InputError(f"{name}.delay", "a delay >= 0 in s", delay)
        shape = block_shape(f"{name}.shape", shape)
        self.delay, self.pade, self._lti = delay, pade, None
        self._scalar, self._n = shape == (), int(np.prod(shape, dtype=int))
        if pade is not None:
            whole(f"{name}.pade", pade, 1, "an order >= 1")
            if shape != ():
                raise InputError(f"{name}.shape", "() with pade (one Pade filter)", shape)
            if delay == 0:
                raise InputError(f"{name}.delay", "a delay > 0 with pade", delay)
            num, den = ct.pade(delay, int(pade))
            self._lti = LTI(ct.tf(num, den), name=name)
            lti = self._lti
            self._declare(name, {"u": ()}, {"y": ()}, nx=lti.nx, feedthrough=lti.feedthrough)
            return
        if period is None:
            raise InputError(f"{name}.period", "a sample period in s (or pade=n)", period)
        period = positive(f"{name}.period", period)
        m = round(delay / period)
        if not np.isclose(m * period, delay, rtol=1e-9, atol=1e-15):
            raise InputError(f"{name}.delay", f"a multiple of period = {period} s", delay)
        self.samples = int(m)
        self._declare(
            name,
            {"u": shape},
            {"y": shape},
            nz=self.samples * self._n,
            period=period,
            feedthrough={"u"} if self.samples == 0 else set(),
            params={"initial": per_entry(f"{name}.initial", initial, shape)},
        )

    symbolic = True

    def output(self, t, x, z, u, p, xp=NUMPY):
        if self._lti is not None:
            return self._lti.output(t, x, z, u, p, xp)
        if self.samples == 0:
            return {"y": u["u"]}
        # z holds the last m samples, oldest first; before t = delay it holds zeros
        # that were never an input, and the output is ``initial`` instead
        oldest = to_signal(xp, xp.part(z, 0, self._n), self._scalar)
        filled = t > self.delay - 0.5 * self.period
        return {"y": xp.where(filled, oldest, p["initial"])}

    def derivative(self, t, x, z, u, p, xp=NUMPY):
        return self._lti.derivative(t, x, z, u, p, xp)

    def update(self, t, x, z, u, p, xp=NUMPY):
        n, sc = self._n, self._scalar
        # + 0 z: the input shaped like the buffer (a constant one may be one row)
        v = u["u"] + 0.0 * to_signal(xp, xp.part(z, 0, n), sc)
        if self.samples == 1:  # (CasADi slices a 1 x 1 column past its end as 1 x 0)
            return to_states(xp, v, sc)
        return xp.concat([xp.part(z, n, None), to_states(xp, v, sc)])
