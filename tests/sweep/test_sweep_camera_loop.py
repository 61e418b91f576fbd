"""The sweep's camera loops against the camera_siso diagrams, and the batched metrics."""

from __future__ import annotations

import numpy as np

from servocell import sim
from servocell.loops.camera_siso import (
    CameraArm,
    ModelLinearizationDesign,
    averaged_model_linearization_diagram,
    model_linearization_diagram,
)
from servocell.metrics import step_metrics
from servocell.sim.integrate import simulate
from servocell.sweep.camera import (
    AveragingCameraLoop,
    CameraLoopParams,
    FullCameraLoop,
    MinimalCameraLoop,
)

B = 24
RNG = np.random.default_rng(0)
PHI = np.deg2rad(RNG.uniform(-50, 50, B))
D = np.deg2rad(RNG.normal(0, 10, B))
ZETA = RNG.choice([0.5, 1.0, 2.0], B)


def _params(**kw):
    base = dict(
        phi=PHI, d=D, q_v0=0.0, target=0.0, fu=2.8e-3, fu_design=2.8e-3, tau_in=0.01,
        tau_in_design=0.01, wn=10.0, zeta=ZETA, angle_of_view=np.deg2rad(120.0),
    )  # fmt: skip
    base.update(kw)
    return CameraLoopParams(**base)


def _reference():
    design = ModelLinearizationDesign(CameraArm(PHI, D), 10.0, ZETA)
    return sim.simulate(model_linearization_diagram(design), 1.0, 5e-4, output_dt=1e-3)


def test_full_and_minimal_loops_match_the_model_linearization_loop():
    ref = _reference()
    distance = np.abs(ref.outputs["u"][:, :1])
    for cls in (FullCameraLoop, MinimalCameraLoop):
        loop = cls(_params())
        traj = simulate(loop, loop.initial_state(), 1.0, 5e-4, output_dt=1e-3)
        err = np.abs(traj.outputs["u"] - ref.outputs["u"]) / distance
        assert np.max(err) < 1e-9, cls.__name__
        np.testing.assert_array_equal(traj.outputs["in_view"], ref.outputs["in_view"])


def test_design_mismatch_changes_the_response():
    ref = _reference()
    for kw in ({"fu": 2.8e-3 * 1.2}, {"tau_in": 0.015}):
        loop = FullCameraLoop(_params(**kw))
        traj = simulate(loop, loop.initial_state(), 1.0, 5e-4, output_dt=1e-3)
        assert np.max(np.abs(traj.outputs["u"] - ref.outputs["u"])) > 1e-6


def test_averaging_loop_matches_camera_siso_without_noise():
    zeta = np.full(4, 1.0)
    phi, d = PHI[:4], D[:4]
    frames = np.array([1.0, 2.0, 4.0, 8.0])
    ml = ModelLinearizationDesign(CameraArm(phi, d), 10.0, zeta)
    theirs = averaged_model_linearization_diagram(ml, 100.0, frames, 0.0)
    t_ref = sim.simulate(theirs, 0.6, 5e-4, output_dt=1e-3, seed=np.arange(4))
    p = _params(phi=phi, d=d, zeta=zeta)
    rngs = [np.random.default_rng(i) for i in range(4)]
    mine = AveragingCameraLoop(FullCameraLoop(p), 100.0, frames, np.zeros(4), rngs, 0.6)
    x0, z0 = mine.initial_state()
    t_mine = simulate(mine, x0, 0.6, 5e-4, output_dt=1e-3, z0=z0)
    scale = np.abs(t_ref.outputs["u"][:, :1])
    assert np.max(np.abs(t_mine.outputs["u"] - t_ref.outputs["u"]) / scale) < 1e-9
    np.testing.assert_allclose(t_mine.outputs["measured"], t_ref.outputs["measured"], atol=1e-15)


def test_averaging_noise_has_the_averaged_std():
    n = 400
    p = CameraLoopParams(
        np.zeros(n), 0.0, 0.0, 0.0, 2.8e-3, 2.8e-3, 0.01, 0.01, 10.0, 1.0, np.deg2rad(120)
    )
    rngs = [np.random.default_rng(np.random.SeedSequence(1, spawn_key=(i,))) for i in range(n)]
    cam = AveragingCameraLoop(MinimalCameraLoop(p), 100.0, np.full(n, 4.0), 1e-6, rngs, 0.1)
    _x0, z0 = cam.initial_state()
    # the average before the start: std sigma / sqrt(M)
    assert 0.85 < np.std(z0[:, 2]) / 0.5e-6 < 1.15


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
    assert camera.FullCameraLoop is camera_loops.FullCameraLoop
