"""The ISO 9283 study through stage 3: the camera loop against the robot alone, same cell."""

import numpy as np
import pytest

from servocell.iso9283 import cycle_plan, test_cube
from servocell.iso9283.robot_alone import default_encoder_resolution, run_robot_alone
from servocell.iso9283.visual_servoing import (
    cell_setup,
    joint_offset_robot,
    visual_servoing_study,
)
from servocell.pipeline.run import run_pipeline


@pytest.fixture(scope="module")
def cell():
    setup = cell_setup(run_pipeline())
    scene = setup.scene
    T = scene.tool_target
    cube = test_cube(T[:3, 3], 0.3, T[:3, :3], axes=scene.tool_base[:3, :3])
    d0 = np.deg2rad([0.5, -0.4, 0.3, -0.5, 0.4, -0.3])  # inside stage 3's +-0.5 deg
    sigma = np.full(6, 1.3e-5)
    res = default_encoder_resolution()
    plan = cycle_plan(cube, cycles=2, speed_fractions=(1.0,), stabilization_cycles=2)
    vs = visual_servoing_study(setup, plan, d0, sigma, res, 3)
    return setup, plan, d0, sigma, res, vs


def test_joint_offset_robot_is_the_nominal_robot_shifted_in_its_joints(cell):
    setup, _, d0, sigma, res, _ = cell
    ra = joint_offset_robot(setup.scene, d0, sigma, res)
    q = np.deg2rad([10.0, 20.0, -30.0, 40.0, 50.0, -60.0])
    np.testing.assert_allclose(ra.true_robot.fkine(q), setup.scene.tool_robot.fkine(q + d0))


def test_camera_loop_removes_the_joint_offset_the_robot_alone_keeps(cell):
    setup, plan, d0, sigma, res, vs = cell
    ra = run_robot_alone(joint_offset_robot(setup.scene, d0, sigma, res), plan, 3)
    ap_ra = np.array([pc.AP_p for pc in ra.characteristics])
    ap_vs = np.array([pc.AP_p for pc in vs.characteristics])
    assert np.all(ap_ra > 1e-3)  # a 0.5 deg joint offset: millimetres at the tool
    assert np.all(ap_vs < ap_ra / 100)
    assert np.all(np.isfinite(vs.stabilization_time_s[1.0]))


def test_visual_servoing_study_is_deterministic_under_its_seed(cell):
    setup, plan, d0, sigma, res, vs = cell
    again = visual_servoing_study(setup, plan, d0, sigma, res, 3)
    np.testing.assert_array_equal(again.positions, vs.positions)


def test_every_cycle_of_a_cell_runs_its_one_true_robot(cell, monkeypatch):
    """The link factors are the cell's, drawn once: ISO 9283 repeats one robot's cycles.

    (The one-cell study once drew new factors in every cycle.)"""
    import servocell.iso9283.visual_servoing as vs

    setup, plan, d0, sigma, res, _ = cell
    assert setup.scene.cell.disturbances.link_mass_error > 0  # the factors are not all 1
    seen = []
    batch = vs.run_stage3_batch

    def spy(*args, scales, **kw):
        seen.append(np.array(scales))
        return batch(*args, scales=scales, **kw)

    monkeypatch.setattr(vs, "run_stage3_batch", spy)
    visual_servoing_study(setup, plan, d0, sigma, res, 3)
    scales = np.concatenate(seen)
    assert scales.shape == (5 * plan.cycles, 2, 6)
    assert np.all(scales == scales[0]) and not np.all(scales[0] == 1.0)
