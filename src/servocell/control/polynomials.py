"""Polynomial helpers for transfer-function design (coefficients highest power first).

The pieces of :mod:`servocell.control.youla` that are about polynomials, not
about the Youla design: numerator and denominator of a SISO transfer function
with rounding residue trimmed, multiple roots found as clusters (``np.roots``
scatters a root of multiplicity m over ~eps**(1/m)), exact common factors
removed by deflation (polynomial division), and the closed right half-plane
test with a tolerance for poles on the imaginary axis. Arrays are numpy
coefficient vectors, as ``np.polyval`` takes them; frequencies in rad/s.
"""

from __future__ import annotations

import math
from typing import Any

import control as ct
import numpy as np
from numpy.typing import NDArray

from servocell.errors import InputError

Poly = NDArray[np.float64]

# --- numerical tolerances (all relative) -------------------------------------
# A root of multiplicity m computed by np.roots from rounded coefficients is
# scattered over a radius of about eps**(1/m) (6e-6 for m = 3, 1e-4 for m = 4)
# times its magnitude, so roots closer than this are grouped as one multiple
# root, represented by the cluster mean (which is accurate to ~eps).
CLUSTER_RTOL = 1e-3
# Two cluster means (from *different* polynomials) closer than this are the
# same root: a stable common factor that is cancelled to keep G minimal.
MATCH_RTOL = 1e-7
# A root r counts as unstable (closed right half-plane) when
# Re(r) >= -AXIS_RTOL * max(|r|, floor): poles on the imaginary axis that
# rounding pushed to Re = -1e-17 are still on the axis.
AXIS_RTOL = 1e-9
# Leading coefficients smaller than this fraction of the terms that cancel are
# rounding residue (e.g. of D_T - N_T, where T(inf) = 1 exactly) and are dropped.
LEAD_RTOL = 1e-12


def as_siso_tf(name: str, sys: Any) -> ct.TransferFunction:
    """Check ``sys`` is a continuous-time SISO LTI system; return it as a TF."""
    if isinstance(sys, ct.StateSpace):
        sys = ct.tf(sys)
    if not isinstance(sys, ct.TransferFunction):
        raise InputError(name, "a control.TransferFunction or control.StateSpace", type(sys))
    if sys.ninputs != 1 or sys.noutputs != 1:
        raise InputError(name, "a SISO system", f"{sys.noutputs}x{sys.ninputs}")
    if sys.dt not in (0, None):
        raise InputError(name, "a continuous-time system (dt = 0)", f"dt = {sys.dt}")
    return sys


def tf_polys(sys: ct.TransferFunction) -> tuple[Poly, Poly]:
    """Numerator and denominator of a SISO TF, leading zeros stripped."""
    num = np.trim_zeros(np.atleast_1d(np.asarray(sys.num[0][0], dtype=float)), "f")
    den = np.trim_zeros(np.atleast_1d(np.asarray(sys.den[0][0], dtype=float)), "f")
    if den.size == 0:
        raise InputError("transfer function", "a nonzero denominator", "0")
    if not (np.all(np.isfinite(num)) and np.all(np.isfinite(den))):
        raise InputError("transfer function", "finite coefficients", (num, den))
    if num.size == 0:
        return np.zeros(1), den
    return trim_residue(num, den), den


def trim_residue(num: Poly, den: Poly) -> Poly:
    """Drop leading numerator coefficients that are rounding residue.

    A state-space to transfer-function conversion leaves e.g. ``-3e-13 s^2``
    on top of ``3e4 s + 1e6`` over ``s^3 + 300 s^2 + ...``; kept, it would be a
    spurious zero near 1e17 rad/s. Each term is weighed at the frequency scale
    ``w0`` of the denominator (geometric mean of its nonzero root magnitudes)
    against the largest denominator term there.
    """
    nz = np.flatnonzero(den)
    lo = nz[-1]  # index of the lowest-order nonzero coefficient
    n_den = len(den) - 1
    order = n_den - lo  # number of nonzero roots
    w0 = abs(den[lo] / den[0]) ** (1.0 / order) if order > 0 else 1.0
    den_size = float(np.max(np.abs(den) * w0 ** np.arange(n_den, -1, -1)))
    powers = np.arange(len(num) - 1, -1, -1)
    k = 0
    while k < len(num) - 1 and abs(num[k]) * w0 ** powers[k] <= LEAD_RTOL * den_size:
        k += 1
    return num[k:]


def degree(p: Poly) -> int:
    """Degree of ``p`` (leading zeros ignored; -1 for the zero polynomial)."""
    return len(np.trim_zeros(p, "f")) - 1


def pad(p: Poly, n: int) -> Poly:
    """``p`` with leading zeros up to ``n`` coefficients."""
    return np.concatenate([np.zeros(max(n - len(p), 0)), p])


def trim_lead(p: Poly, size: Poly) -> Poly:
    """Drop leading coefficients that are rounding residue of a cancellation."""
    size = pad(size, len(p))[-len(p) :]
    k = 0
    while k < len(p) - 1 and abs(p[k]) <= LEAD_RTOL * size[k]:
        k += 1
    out = p[k:].copy()
    if len(out) == 1 and abs(out[0]) <= LEAD_RTOL * size[-1]:
        out[0] = 0.0
    return out


def frequency_scale(*polys: Poly) -> float:
    """Largest root magnitude of the problem (1 if none): the floor of tolerances."""
    mags = [abs(r) for p in polys if degree(p) > 0 for r in np.roots(p)]
    mags = [m for m in mags if m > 0]
    return max(mags) if mags else 1.0


def root_clusters(p: Poly, scale: float) -> list[tuple[complex, int]]:
    """Roots of ``p`` grouped into (mean, multiplicity) clusters.

    The absolute floor ``sqrt(eps) * scale`` groups roots that rounding
    scattered around 0 (a double integrator computed with noisy coefficients).
    """
    if degree(p) < 1:
        return []
    roots = list(np.roots(p))
    floor = math.sqrt(np.finfo(float).eps) * scale
    clusters: list[tuple[complex, int]] = []
    while roots:
        seed = roots.pop(0)
        members = [seed]
        keep = []
        for r in roots:
            if abs(r - seed) <= CLUSTER_RTOL * max(abs(seed), floor):
                members.append(r)
            else:
                keep.append(r)
        roots = keep
        c = complex(np.mean(members))
        if abs(c.imag) <= CLUSTER_RTOL * max(abs(c), floor):
            c = complex(c.real, 0.0)
        clusters.append((c, len(members)))
    return clusters


def upper_half(clusters: list[tuple[complex, int]]) -> list[tuple[complex, int]]:
    """One representative per real root or conjugate pair."""
    return [(r, m) for r, m in clusters if r.imag >= 0.0]


def real_factor(r: complex, m: int) -> Poly:
    """``(s - r)^m``, times ``(s - conj r)^m`` when ``r`` is complex: real coefficients."""
    base = np.array([1.0, -r.real]) if r.imag == 0.0 else np.array([1.0, -2 * r.real, abs(r) ** 2])
    out = np.ones(1)
    for _ in range(m):
        out = np.polymul(out, base)
    return out


def unstable_roots(p: Poly, scale: float) -> list[tuple[complex, int]]:
    """The closed-right-half-plane roots of ``p``: (root, multiplicity) clusters, one
    per real root or conjugate pair (:func:`root_clusters`, :func:`upper_half`,
    :func:`unstable`)."""
    return [(r, m) for r, m in upper_half(root_clusters(p, scale)) if unstable(r, scale)]


def roots_factor(roots: list[tuple[complex, int]]) -> Poly:
    """The product of the roots' :func:`real_factor`, in their order (``[1.0]`` for none)."""
    out = np.ones(1)
    for r, m in roots:
        out = np.polymul(out, real_factor(r, m))
    return out


def deflate(p: Poly, factor: Poly) -> Poly:
    """Quotient of ``p`` by an exact factor; the (rounding-size) remainder is dropped."""
    if len(factor) == 1:
        return p / factor[0]
    q, _ = np.polydiv(p, factor)
    return np.atleast_1d(q)


def unstable(r: complex, scale: float) -> bool:
    """True when the root ``r`` lies in the closed right half-plane (see ``AXIS_RTOL``)."""
    floor = math.sqrt(np.finfo(float).eps) * scale
    return r.real >= -AXIS_RTOL * max(abs(r), floor)


def derivative_at(p: Poly, k: int, s0: complex) -> complex:
    """``p^(k)(s0)``, the k-th derivative of ``p`` at ``s0``."""
    q = p
    for _ in range(k):
        q = np.polyder(q) if len(q) > 1 else np.zeros(1)
    return complex(np.polyval(q, s0))


def term_size(p: Poly, k: int, s0: complex) -> float:
    """Size of the terms summed in ``p^(k)(s0)``: the scale of its rounding error."""
    q = p
    for _ in range(k):
        q = np.polyder(q) if len(q) > 1 else np.zeros(1)
    return float(np.polyval(np.abs(q), abs(s0)))


def cancel_common(num: Poly, den: Poly) -> tuple[Poly, Poly]:
    """Remove the (stable or not) common factors of ``num`` and ``den``."""
    num = np.trim_zeros(np.asarray(num, dtype=float), "f")
    den = np.trim_zeros(np.asarray(den, dtype=float), "f")
    if num.size == 0:
        return np.zeros(1), np.ones(1)
    scale = frequency_scale(num, den)
    floor = math.sqrt(np.finfo(float).eps) * scale
    zeros = upper_half(root_clusters(num, scale))
    poles = dict(enumerate(upper_half(root_clusters(den, scale))))
    common = np.ones(1)
    for z, mz in zeros:
        for i, (p, mp) in poles.items():
            if abs(z - p) <= MATCH_RTOL * max(abs(z), abs(p), floor) and (
                (z.imag == 0.0) == (p.imag == 0.0)
            ):
                # Cancel with the mean of the two estimates.
                r = 0.5 * (z + p)
                if z.imag == 0.0:
                    r = complex(r.real, 0.0)
                common = np.polymul(common, real_factor(r, min(mz, mp)))
                del poles[i]
                break
    if len(common) == 1:
        return num, den
    return deflate(num, common), deflate(den, common)


def positive_lead(num: Poly, den: Poly) -> tuple[Poly, Poly]:
    """Sign convention: the denominator's leading coefficient is positive."""
    return (-num, -den) if den[0] < 0 else (num, den)


def fmt_complex(z: complex) -> str:
    z = complex(z)
    if z.imag == 0.0:
        return f"{z.real:.6g}"
    return f"{z.real:.6g}{z.imag:+.6g}j"
