"""``loops.cascade_loop.camera_loop``: the SISO camera loop every camera diagram is."""

from __future__ import annotations

import numpy as np
import pytest

from servocell import sim
from servocell.errors import InputError
from servocell.loops.cascade_loop import camera_loop, renamed
from servocell.sim.library import Gain

TAU = 0.05  # s


def _loop(k: float, c: float, target, **kw):
    camera = renamed(Gain(c, name="g"), {"q": "u"}, {"y": "y"}, name="camera")
    return camera_loop(Gain(k, name="outer"), camera, target, tau_in_s=TAU, name="loop", **kw)


def test_closes_the_loop_to_its_analytic_steady_state():
    # e = u* - c q, q_R = k e and T_in(0) = 1: q -> k u* / (1 + k c).
    k, c, target = 1.5, 2.0, np.array([1.0, -0.5])
    loop = _loop(k, c, target, outputs={"u": "y"})
    traj = sim.simulate(loop, 3.0, 1e-3)
    q_end = traj.outputs["q"][:, -1]
    np.testing.assert_allclose(q_end, k * target / (1.0 + k * c), rtol=1e-7)
    np.testing.assert_array_equal(traj.outputs["u"], c * traj.outputs["q"])
    assert "y" not in traj.outputs  # renamed, not doubled
    assert "joint_speed" not in traj.outputs


def test_joint_speed_is_the_inner_loops_rate():
    loop = _loop(1.0, 1.0, [1.0], outputs={}, rate=True, joint_speed=True)
    traj = sim.simulate(loop, 1.0, 1e-4)
    q, rate = traj.outputs["q"][0], traj.outputs["joint_speed"][0]
    assert np.max(np.abs(rate)) > 1.0  # the move is not trivial
    # against the numerical derivative of q (second order, interior points)
    fd = (q[2:] - q[:-2]) / (2e-4)
    np.testing.assert_allclose(rate[1:-1], fd, atol=1e-5 * np.max(np.abs(rate)))
    # without a rate the flag adds nothing
    assert (
        "joint_speed"
        not in sim.simulate(
            _loop(1.0, 1.0, [1.0], outputs={}, joint_speed=True), 0.1, 1e-3
        ).outputs
    )


def test_an_unknown_output_is_refused_by_name():
    with pytest.raises(InputError, match=r"loop\.camera_nothing"):
        _loop(1.0, 1.0, [1.0], outputs={"u": "camera_nothing"})
