"""Numeric multistart inverse kinematics (servocell.robots.ik_solutions).

Reference: ikine_numeric run start by start (the serial search the lockstep batch
replaces); the lockstep must give the same bits, start by start.
"""

import numpy as np
import pytest

from servocell.errors import UnreachablePoseError
from servocell.robots import calibration as cal
from servocell.robots import ik_solutions as iks
from servocell.robots import ikine_multistart, irb4600
from servocell.robots.ikine import ikine_numeric


@pytest.fixture(scope="module")
def off_nominal():
    """An IRB 4600 off nominal by a seeded draw: no closed form, the numeric search."""
    robot = cal.perturbed(irb4600(), np.random.default_rng(3), 1e-3, np.radians(0.1))
    assert iks.ikine_all(robot, robot.fkine(np.zeros(6))).method == "numeric-multistart"
    return robot


def _serial(robot, T, starts):
    out = []
    for q0 in starts:
        try:
            out.append(ikine_numeric(robot, T, q0=q0, tol=1e-10, max_iter=100))
        except UnreachablePoseError:
            out.append(None)
    return out


@pytest.mark.parametrize("k", [0, 1])
def test_lockstep_gives_the_serial_starts_bit_for_bit(off_nominal, k):
    rng = np.random.default_rng(k)
    q = off_nominal.qlim.mean(axis=1) + rng.uniform(-0.5, 0.5, 6)
    T = off_nominal.fkine(q)
    q_ref = q + rng.normal(0.0, 0.05, 6)
    starts = iks._starts(off_nominal, 24, q_ref, 0)
    serial = _serial(off_nominal, T, starts)
    found, ok = iks._dls_lockstep(off_nominal, T, starts, 1e-10, 100)
    assert [s is not None for s in serial] == ok.tolist()
    assert 0 < ok.sum() < 24  # both kinds of start occur: the test sees both paths
    for s, f, good in zip(serial, found, ok, strict=True):
        if good:
            assert np.array_equal(s, f)
    # the serial search's answer: distinct solutions in start order, nearest q_ref first
    distinct = []
    for q_s in serial:
        if q_s is not None and not any(np.max(np.abs(q_s - d)) < 1e-6 for d in distinct):
            distinct.append(q_s)
    distinct = np.array(distinct)
    order = np.argsort(np.linalg.norm(distinct - q_ref, axis=1), kind="stable")
    sols = ikine_multistart(off_nominal, T, q_ref=q_ref)
    assert np.array_equal(sols, distinct[order])
    assert np.max(np.abs(off_nominal.fkine(sols[0]) - T)) < 1e-9
