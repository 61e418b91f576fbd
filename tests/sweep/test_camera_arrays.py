"""The minimal camera loop of a chunk as arrays against each run alone through the diagram."""

from __future__ import annotations

import numpy as np
import pytest

from servocell import sim
from servocell.sweep.camera import CameraLoopParams, CameraSettings, camera_loop_diagram
from servocell.sweep.camera import evaluate as camera_evaluate
from servocell.sweep.camera_arrays import minimal_loop_arrays

B = 12
RNG = np.random.default_rng(7)
DT, OUT_DT, T = 1e-3, 2e-3, 0.6


def _columns():
    phi = np.deg2rad(RNG.uniform(-50, 50, B))
    wn, zeta = RNG.uniform(5, 20, B), RNG.uniform(0.3, 2.0, B)
    wn[3], zeta[3] = 3000.0, 2.0  # 2 zeta wn dt = 12: RK4 at this step diverges (frozen)
    fu = np.full(B, 2.8e-3)
    fu[5] *= 4.0  # a loop gain 4x the design's: fast, overshooting
    d, q_v0 = np.deg2rad(RNG.normal(0, 10, B)), RNG.normal(0, 0.05, B)
    view = np.full(B, np.deg2rad(120.0))
    view[7] = 1.8 * abs(phi + d + q_v0)[7]  # starts outside its (narrow) view
    return dict(
        phi=phi, d=d, q_v0=q_v0,
        target=RNG.normal(0, 1e-4, B), fu=fu, fu_design=np.full(B, 2.8e-3),
        tau_in_s=np.full(B, 0.01), tau_in_design_s=np.full(B, 0.01), wn=wn, zeta=zeta,
        angle_of_view=view,
    )  # fmt: skip


COLUMNS = _columns()


def _params(rows=slice(None)):
    return CameraLoopParams(**{k: v[rows] for k, v in COLUMNS.items()})


def _check_run(chunk, b: int, ref, r: int, tol: float) -> None:
    np.testing.assert_array_equal(chunk.t, ref.t)
    assert chunk.stable[b] == ref.stable[r]
    assert chunk.diverged_at[b] == ref.diverged_at[r]
    np.testing.assert_array_equal(chunk.outputs["in_view"][b], ref.outputs["in_view"][r])
    scale = max(abs(ref.outputs["u"][r, 0] - COLUMNS["target"][b]), 1e-6)
    err = np.max(np.abs(chunk.outputs["u"][b] - ref.outputs["u"][r])) / scale
    assert err <= tol, (b, err)


def test_each_run_of_the_chunk_equals_the_run_alone_through_the_diagram():
    p = _params()
    chunk = minimal_loop_arrays(p, T, DT, OUT_DT)
    assert not chunk.stable[3] and chunk.stable[[0, 1, 2, 4, 5, 6]].all()
    assert chunk.outputs["in_view"][7, 0] == 0.0  # the run that starts out of view
    # the same operations in the same order as the diagram's C code; only tan is
    # numpy's, not the C library's (measured: 1.8e-16 of the distance)
    for b in (0, 3, 7):  # a plain run, the diverging one, the one out of view: alone
        ref = sim.simulate(camera_loop_diagram(_params(slice(b, b + 1)), "minimal"), T, DT,
                           output_dt=OUT_DT)  # fmt: skip
        assert ref.engine in ("c", "interpreter")
        _check_run(chunk, b, ref, 0, 1e-14)
    # every run: the compiled engine runs each run of a batch on its own
    for engine in ("compiled", "numpy"):
        ref = sim.simulate(camera_loop_diagram(p, "minimal"), T, DT, output_dt=OUT_DT,
                           engine=engine)  # fmt: skip
        for b in range(B):
            _check_run(chunk, b, ref, b, 1e-14)


def test_a_run_does_not_depend_on_its_chunk_bit_for_bit():
    p = _params()
    whole = minimal_loop_arrays(p, T, DT, OUT_DT)
    for rows in (slice(0, 1), slice(2, 9), slice(11, 12)):
        part = _params(rows)
        sub = minimal_loop_arrays(part, T, DT, OUT_DT)
        for key in ("u", "in_view"):
            np.testing.assert_array_equal(sub.outputs[key], whole.outputs[key][rows])
        np.testing.assert_array_equal(sub.diverged_at, whole.diverged_at[rows])


def test_the_sweep_evaluates_the_minimal_loop_as_arrays_with_the_diagrams_metrics():
    p = _params()
    params = {
        "phi_deg": np.rad2deg(p.phi), "d_deg": np.rad2deg(p.d), "q_v0_deg": np.rad2deg(p.q_v0),
        "target_m": p.target, "fu_m": p.fu, "fu_design_m": p.fu_design,
        "tau_in_s": p.tau_in_s, "tau_in_design_s": p.tau_in_design_s, "wn_rad_s": p.wn,
        "zeta": p.zeta, "angle_of_view_deg": np.rad2deg(p.angle_of_view),
    }  # fmt: skip
    kw = dict(horizon_s=T, dt_s=DT, output_dt_s=OUT_DT)
    arrays = camera_evaluate(CameraSettings(realization="minimal", **kw), params, [])
    # the 6-state diagram (compiled): the same loop, its cancelled modes integrated too
    full = camera_evaluate(CameraSettings(realization="full", **kw), params, [])
    for key in ("stable", "left_view", "failed", "settled"):
        np.testing.assert_array_equal(arrays[key], full[key], err_msg=key)
    ok = arrays["stable"]
    for key in ("final_error_m", "overshoot_pct", "settling_time_s", "rise_time_s"):
        np.testing.assert_allclose(arrays[key][ok], full[key][ok], rtol=1e-6, atol=1e-9)
        assert np.isnan(arrays[key][~ok]).all()


def test_a_bad_grid_is_refused_naming_the_field():
    p = _params()
    with pytest.raises(Exception, match="output_dt"):
        minimal_loop_arrays(p, T, DT, 1.5e-3)
