"""The sweep's camera loop against the camera_siso diagrams, and the batched metrics."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from servocell import sim
from servocell.loops.camera_siso import (
    CameraArm,
    ModelLinearizationDesign,
    averaged_model_linearization_diagram,
    model_linearization_diagram,
)
from servocell.metrics import step_metrics
from servocell.sweep.camera import CameraLoopParams, camera_loop_diagram
from servocell.sweep.camera_loops import noise_seeds

B = 24
RNG = np.random.default_rng(0)
PHI = np.deg2rad(RNG.uniform(-50, 50, B))
D = np.deg2rad(RNG.normal(0, 10, B))
ZETA = RNG.choice([0.5, 1.0, 2.0], B)
OLD = np.load(Path(__file__).parents[1] / "loops" / "reference" / "camera_loops_old.npz")


def _params(**kw):
    base = dict(
        phi=PHI, d=D, q_v0=0.0, target=0.0, fu=2.8e-3, fu_design=2.8e-3, tau_in_s=0.01,
        tau_in_design_s=0.01, wn=10.0, zeta=ZETA, angle_of_view=np.deg2rad(120.0),
    )  # fmt: skip
    base.update(kw)
    return CameraLoopParams(**base)


def _run(diagram, t_final=1.0, **kw):
    return sim.simulate(diagram, t_final, 5e-4, output_dt=1e-3, **kw)


def _reference():
    design = ModelLinearizationDesign(CameraArm(PHI, D), 10.0, ZETA)
    return _run(model_linearization_diagram(design))


def test_full_and_minimal_loops_match_the_model_linearization_loop():
    ref = _reference()
    distance = np.abs(ref.outputs["u"][:, :1])
    for realization in ("full", "minimal"):
        traj = _run(camera_loop_diagram(_params(), realization))
        assert traj.engine in ("c", "interpreter")
        err = np.abs(traj.outputs["u"] - ref.outputs["u"]) / distance
        assert np.max(err) < 1e-9, realization
        np.testing.assert_array_equal(traj.outputs["in_view"], ref.outputs["in_view"])


def test_design_mismatch_changes_the_response_as_the_recorded_loop_class():
    ref = _reference()
    for kw in ({"fu": 2.8e-3 * 1.2}, {"tau_in_s": 0.015}):
        traj = _run(camera_loop_diagram(_params(**kw)))
        assert np.max(np.abs(traj.outputs["u"] - ref.outputs["u"])) > 1e-6
    # the deleted FullCameraLoop on three mismatched cells (tests/loops/reference/)
    cases = np.array([[1.2, 0.01, 1.0], [1.0, 0.015, 0.7], [0.8, 0.02, 2.0]])
    p = CameraLoopParams(
        np.array([20.0, -40.0, 50.0]) * np.pi / 180, np.array([0.0, 10.0, -5.0]) * np.pi / 180,
        0.0, 1e-4, 2.8e-3 * cases[:, 0], 2.8e-3, cases[:, 1], 0.01, 10.0, cases[:, 2],
        np.full(3, np.deg2rad(120)),
    )  # fmt: skip
    traj = sim.simulate(camera_loop_diagram(p), 2.0, 5e-4, output_dt=1e-2)
    scale = np.max(np.abs(OLD["sweep_u"]), axis=1, keepdims=True)
    assert np.max(np.abs(traj.outputs["u"] - OLD["sweep_u"]) / scale) < 1e-12


def test_averaging_loop_matches_camera_siso_without_noise():
    zeta = np.full(4, 1.0)
    phi, d = PHI[:4], D[:4]
    frames = np.array([1.0, 2.0, 4.0, 8.0])
    ml = ModelLinearizationDesign(CameraArm(phi, d), 10.0, zeta)
    theirs = averaged_model_linearization_diagram(ml, 100.0, frames, 0.0)
    t_ref = _run(theirs, 0.6, seed=np.arange(4))
    p = _params(phi=phi, d=d, zeta=zeta)
    seeds = noise_seeds([np.random.default_rng(i) for i in range(4)])
    mine = camera_loop_diagram(p, frame_rate=100.0, frames=frames, frame_noise_m=np.zeros(4))
    t_mine = _run(mine, 0.6, seed=seeds)
    scale = np.abs(t_ref.outputs["u"][:, :1])
    assert np.max(np.abs(t_mine.outputs["u"] - t_ref.outputs["u"]) / scale) < 1e-9
    np.testing.assert_allclose(t_mine.outputs["measured"], t_ref.outputs["measured"], atol=1e-15)


def test_averaging_noise_has_the_averaged_std_and_each_run_its_own_stream():
    n = 400
    p = CameraLoopParams(
        np.zeros(n), 0.0, 0.0, 0.0, 2.8e-3, 2.8e-3, 0.01, 0.01, 10.0, 1.0, np.deg2rad(120)
    )
    rngs = [np.random.default_rng(np.random.SeedSequence(1, spawn_key=(i,))) for i in range(n)]
    seeds = noise_seeds(rngs)
    diagram = camera_loop_diagram(p, "minimal", frame_rate=100.0, frames=4.0, frame_noise_m=1e-6)
    traj = sim.simulate(diagram, 0.01, 5e-4, output_dt=5e-4, seed=seeds)
    # the average before the start: std sigma / sqrt(M) (std of a 400-sample std: 3.5 %)
    assert 0.85 < np.std(traj.outputs["measured"][:, 0]) / 0.5e-6 < 1.15
    # a run's noise is its own: the same seed alone gives the same measurement
    alone = camera_loop_diagram(
        CameraLoopParams(0.0, 0.0, 0.0, 0.0, 2.8e-3, 2.8e-3, 0.01, 0.01, 10.0, 1.0, 2.0),
        "minimal",
        frame_rate=100.0,
        frames=4.0,
        frame_noise_m=1e-6,
    )
    one = sim.simulate(alone, 0.01, 5e-4, output_dt=5e-4, seed=seeds[7:8])
    np.testing.assert_array_equal(one.outputs["measured"][0], traj.outputs["measured"][7])


def test_batched_metrics_equal_single_run_metrics():
    ref = _reference()
    u = ref.outputs["u"]
    m = step_metrics(ref.t, u, np.zeros(B))
    # add an unsettled response and a flat one
    u2 = np.vstack([u, np.linspace(1.0, 0.5, ref.t.size), np.zeros(ref.t.size)])
    m2 = step_metrics(ref.t, u2, np.zeros(B + 2))
    for b in range(B + 2):
        r = step_metrics(ref.t, u2[b], 0.0)
        for key in ("overshoot_pct", "rise_time_s", "settling_time_s", "final_error"):
            v = m2[key][b]
            assert np.isnan(v) if r[key] is None else v == r[key], (b, key, v, r[key])
        assert bool(m2["settled"][b]) == r["settled"]
    np.testing.assert_array_equal(m["settling_time_s"], m2["settling_time_s"][:B])


def test_the_split_modules_are_the_registered_sweep():
    from servocell.sweep import camera, camera_loops, camera_settings
    from servocell.sweep.registry import get_scenario

    sc = get_scenario("camera-adjustment")
    assert sc is camera.CAMERA_ADJUSTMENT
    assert sc.settings is camera_settings.CameraSettings
    assert camera.camera_loop_diagram is camera_loops.camera_loop_diagram
