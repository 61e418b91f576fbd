"""ISO 9283 over drawn cells: the batch against single stage-3 runs, the intervals."""

import dataclasses

import numpy as np
import pytest

from servocell.errors import InputError
from servocell.iso9283 import cycle_plan, test_cube
from servocell.iso9283.monte_carlo import draw_cells, interval, visual_servoing_studies
from servocell.iso9283.robot_alone import default_encoder_resolution
from servocell.pipeline.scene import default_scene
from servocell.pipeline.stage3 import run_stage3_batch


@pytest.fixture(scope="module")
def mc():
    scene = default_scene()
    T = scene.tool_target
    cube = test_cube(T[:3, 3], 0.3, T[:3, :3], axes=scene.tool_base[:3, :3])
    plan = cycle_plan(cube, cycles=2, speed_fractions=(1.0,), stabilization_cycles=2)
    cells = draw_cells(scene, 5, 2)
    sigma, res = np.full(6, 1.3e-5), default_encoder_resolution()
    studies, measured = visual_servoing_studies(cells, plan, sigma, res, 11)
    return scene, plan, cells, sigma, res, studies, measured


def test_cells_differ_in_their_draws(mc):
    _, _, cells, *_ = mc
    assert not np.allclose(cells.d0[0], cells.d0[1])
    assert not np.allclose(cells.setups[0].T_camera_true, cells.setups[1].T_camera_true)
    assert np.all(np.abs(cells.d0) <= np.deg2rad(0.5))  # the scene's +-0.5 deg


def test_batched_run_equals_a_single_stage3_run_with_its_draws(mc):
    scene, plan, cells, sigma, res, studies, _ = mc
    # the documented draw order: joint draws (uniform, then normal) over
    # (pose, cell, cycle), then the runs' noise seeds
    C, n = 2, plan.cycles
    rng_joint, rng_seed = (np.random.default_rng(s) for s in np.random.SeedSequence(11).spawn(2))
    u = rng_joint.uniform(-0.5, 0.5, (5, C, n, 6))
    g = rng_joint.standard_normal((5, C, n, 6))
    seeds = rng_seed.integers(2**63 - 1, size=(5, C, n))
    k, i, c = 3, 1, 1
    s = cells.setups[i]
    (r,) = run_stage3_batch(
        dataclasses.replace(scene, tool_target=plan.cube.poses[k]),
        s.T_camera_model[None],
        s.T_camera_true[None],
        [s.M],
        [s.sigma_grey],
        (cells.d0[i] + u[k, i, c] * res + g[k, i, c] * sigma)[None],
        [seeds[k, i, c]],
        scales=cells.scales[i][None],
        settle_s=1.0,
    )
    np.testing.assert_allclose(studies[i].positions[k, c], r.final_tool_pose[:3, 3], atol=1e-9)


def test_camera_loop_reaches_the_poses_it_measures(mc):
    _, plan, _, _, _, studies, measured = mc
    assert measured.shape == (2, 5) and np.all(measured <= plan.cycles)
    for st, m in zip(studies, measured, strict=True):
        for pc, seen in zip(st.characteristics, m, strict=True):
            if seen == plan.cycles:
                assert pc.AP_p < 0.1e-3  # a +-0.5 deg joint offset is millimetres


def test_studies_are_deterministic_under_the_seed_on_any_threads_and_batches(mc):
    _, plan, cells, sigma, res, studies, measured = mc
    # the fixture ran on every available core, the 4 runs of a pose in one batch;
    # one thread and three, batches of 3 + 1 runs (across a cell) give the same bits
    for threads, batch_runs in ((1, 60), (3, 60), (1, 3)):
        again, m = visual_servoing_studies(
            cells, plan, sigma, res, 11, threads=threads, batch_runs=batch_runs
        )
        np.testing.assert_array_equal(m, measured)
        for a, b in zip(again, studies, strict=True):
            np.testing.assert_array_equal(a.positions, b.positions)
            np.testing.assert_array_equal(a.orientations, b.orientations)
            np.testing.assert_array_equal(a.stabilization_time_s[1.0], b.stabilization_time_s[1.0])


def test_interval_against_numpy_percentiles():
    v = np.arange(1.0, 11.0)
    out = interval(v, 0.8)
    assert out["low"] == pytest.approx(np.percentile(v, 10))
    assert out["high"] == pytest.approx(np.percentile(v, 90))
    assert out["mean"] == 5.5
    # bootstrap of the mean: within the data's spread, about the mean, narrower
    assert out["low"] < out["mean_low"] < 5.5 < out["mean_high"] < out["high"]
    # its width, against the normal theory's 2 * 1.2816 * sd / sqrt(n) (population sd)
    width = 2 * 1.2816 * v.std() / np.sqrt(v.size)
    assert out["mean_high"] - out["mean_low"] == pytest.approx(width, rel=0.1)
    const = interval(np.full(4, 2.0))
    assert const["mean_low"] == const["mean_high"] == 2.0


def test_bad_inputs_raise_input_error():
    with pytest.raises(InputError, match="level"):
        interval([1.0, 2.0], 1.5)
    with pytest.raises(InputError, match="cells"):
        draw_cells(default_scene(), 1, 0)
    with pytest.raises(InputError, match="threads"):
        draw_cells(default_scene(), 1, 1, threads=0)


def test_bad_batch_size_raises_input_error(mc):
    _, plan, cells, sigma, res, *_ = mc
    with pytest.raises(InputError, match="batch_runs"):
        visual_servoing_studies(cells, plan, sigma, res, 11, batch_runs=0)
