"""The ``camera-adjustment`` sweep: parameters, metrics, and the evaluator it registers.

The sweep runs the SISO camera-adjustment loop of paper Section 6 (Figures 12 and
15) with every quantity per run and the controller's design model separated from
the true cell; the loop (a diagram) is in :mod:`servocell.sweep.camera_loops` (its
minimal realization of a whole chunk as arrays in :mod:`servocell.sweep.camera_arrays`), the
``[settings]`` model in :mod:`servocell.sweep.camera_settings` (both re-exported
here). Importing this module registers the scenario (:data:`CAMERA_ADJUSTMENT`);
:data:`servocell.sweep.registry.BUILTIN` imports it on first use.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from servocell import sim
from servocell.errors import InputError
from servocell.metrics import step_metrics
from servocell.sim.trajectory import Trajectory
from servocell.sweep.camera_arrays import minimal_loop_arrays
from servocell.sweep.camera_loops import CameraLoopParams, camera_loop_diagram, noise_seeds
from servocell.sweep.camera_settings import CameraSettings
from servocell.sweep.registry import ParameterSpec, SweepScenario, register_sweep

__all__ = [
    "CAMERA_ADJUSTMENT",
    "METRICS",
    "PARAMETERS",
    "CameraLoopParams",
    "CameraSettings",
    "camera_loop_diagram",
    "evaluate",
    "loop_params",
    "simulate_chunk",
]

_DEG = np.pi / 180.0


PARAMETERS: dict[str, ParameterSpec] = {
    "phi_deg": ParameterSpec(
        20.0, "deg", -90, 90, True, True, description="bearing of the reference point (Eq. 40)"
    ),
    "d_deg": ParameterSpec(0.0, "deg", description="constant joint disturbance d_qv"),
    "q_v0_deg": ParameterSpec(0.0, "deg", description="initial joint angle"),
    "target_m": ParameterSpec(0.0, "m", description="target image coordinate u_bar"),
    "fu_m": ParameterSpec(2.8e-3, "m", 0, open_low=True, description="true focal length"),
    "fu_design_m": ParameterSpec(
        2.8e-3, "m", 0, open_low=True, description="focal length the controller is designed with"
    ),
    "tau_in_s": ParameterSpec(
        0.01, "s", 0, open_low=True, description="true inner-loop time constant"
    ),
    "tau_in_design_s": ParameterSpec(
        0.01, "s", 0, open_low=True, description="inner-loop time constant of the design"
    ),
    "wn_rad_s": ParameterSpec(10.0, "rad/s", 0, open_low=True, description="outer-loop wn"),
    "zeta": ParameterSpec(1.0, "-", 0, open_low=True, description="outer-loop damping ratio"),
    "angle_of_view_deg": ParameterSpec(
        120.0, "deg", 0, 180, True, True, description="full angle of view"
    ),
    "frame_noise_m": ParameterSpec(0.0, "m", 0, description="per-frame feature noise std"),
    "frames": ParameterSpec(1.0, "-", 1, 100_000, integer=True, description="frames averaged, M"),
}

METRICS = {
    "final_error_m": "u(T) - u_bar at the horizon, m (signed)",
    "abs_final_error_m": "|u(T) - u_bar|, m",
    "settling_time_s": "last time outside the 2 % band, s (NaN: not settled or failed)",
    "rise_time_s": "first time 90 % of the distance is covered, s",
    "overshoot_pct": "largest excursion past the target, % of the distance",
    "settled": "inside the band at the horizon",
    "stable": "did not diverge",
    "left_view": "the point left the angle of view (or the run diverged)",
    "failed": "unstable or out of view",
}


def _check(cfg: Any, settings: CameraSettings) -> None:
    if settings.camera == "ideal":
        for name in ("frame_noise_m", "frames"):
            if name in cfg.parameters or cfg.nominal.get(name, PARAMETERS[name].nominal) != (
                PARAMETERS[name].nominal
            ):
                raise InputError(
                    "settings.camera",
                    f"'averaging' when {name} is swept or set (an ideal camera has no noise)",
                    "ideal",
                )
    # the time grid itself is checked for every scenario (registry.check_time_grid)
    if settings.camera == "averaging":
        steps = 1.0 / settings.frame_rate_hz / settings.dt_s
        if not np.isclose(round(steps), steps, rtol=1e-9) or round(steps) < 1:
            raise InputError(
                "settings.frame_rate_hz", "a frame period that is a multiple of dt_s", steps
            )
    if settings.realization == "minimal" and _taus_may_differ(cfg):
        raise InputError(
            "settings.realization",
            "'full' or 'auto' when tau_in_s may differ from tau_in_design_s",
            "minimal",
        )


def _taus_may_differ(cfg: Any) -> bool:
    if "tau_in_s" in cfg.parameters or "tau_in_design_s" in cfg.parameters:
        return True
    nom = {k: cfg.nominal.get(k, PARAMETERS[k].nominal) for k in ("tau_in_s", "tau_in_design_s")}
    return nom["tau_in_s"] != nom["tau_in_design_s"]


def _prepare(cfg: Any, settings: CameraSettings) -> CameraSettings:
    if settings.realization != "auto":
        return settings
    real = "full" if _taus_may_differ(cfg) else "minimal"
    return settings.model_copy(update={"realization": real})


def loop_params(params: Mapping[str, np.ndarray]) -> CameraLoopParams:
    """:class:`CameraLoopParams` from the sweep's parameter columns (deg -> rad)."""
    return CameraLoopParams(
        phi=params["phi_deg"] * _DEG,
        d=params["d_deg"] * _DEG,
        q_v0=params["q_v0_deg"] * _DEG,
        target=params["target_m"],
        fu=params["fu_m"],
        fu_design=params["fu_design_m"],
        tau_in_s=params["tau_in_s"],
        tau_in_design_s=params["tau_in_design_s"],
        wn=params["wn_rad_s"],
        zeta=params["zeta"],
        angle_of_view=params["angle_of_view_deg"] * _DEG,
    )


def simulate_chunk(
    settings: CameraSettings,
    params: Mapping[str, np.ndarray],
    rngs: Sequence[np.random.Generator],
) -> Trajectory:
    """The chunk's samples through the camera loop, every run at once.

    The minimal realization with the ideal camera runs as arrays across the chunk
    (:func:`servocell.sweep.camera_arrays.minimal_loop_arrays`: the diagram's
    operations, each run's numbers those of the run alone to 1e-14 of the distance);
    every other loop is one ``simulate`` call of :func:`camera_loop_diagram`.
    Outputs ``u`` (m) and ``in_view`` (and ``measured`` with the averaging camera),
    each (B, K); with the averaging camera each run's noise stream is seeded by a
    draw of that run's own generator.
    """
    p = loop_params(params)
    realization = settings.realization
    if realization == "auto":
        realization = "minimal" if bool(np.all(p.tau_in_s == p.tau_in_design_s)) else "full"
    if realization == "minimal" and settings.camera == "ideal":
        # the whole chunk as arrays: several times faster than the diagram's C code run
        # by run, and the same numbers to rounding (see camera_arrays)
        return minimal_loop_arrays(p, settings.horizon_s, settings.dt_s, settings.output_dt_s)
    if settings.camera == "averaging":
        diagram = camera_loop_diagram(
            p,
            realization,
            frame_rate=settings.frame_rate_hz,
            frames=params["frames"],
            frame_noise_m=params["frame_noise_m"],
        )
        seed = noise_seeds(rngs)
    else:
        diagram, seed = camera_loop_diagram(p, realization), None
    return sim.simulate(
        diagram, settings.horizon_s, settings.dt_s, output_dt=settings.output_dt_s, seed=seed
    )


# rows of the metrics' blocks: their (rows, K) temporaries stay in the cache (measured on
# 4096 samples of 2001 points: 64 rows 16-18 us per sample, 256 rows 56-59 us; same numbers)
_METRIC_ROWS = 64


def evaluate(
    settings: CameraSettings,
    params: Mapping[str, np.ndarray],
    rngs: Sequence[np.random.Generator],
) -> dict[str, np.ndarray]:
    """Simulate a chunk and measure every metric of :data:`METRICS`, each (B,).

    Figures of unstable runs are NaN (never written to JSON); ``left_view`` is True for
    them, as in :func:`servocell.scenarios.camera_adjustment.camera_run_metrics`.
    """
    traj = simulate_chunk(settings, params, rngs)
    p = loop_params(params)
    stable = traj.stable.copy()
    valid = traj.t[None, :] < traj.diverged_at[:, None]
    B = p.batch
    m: dict[str, np.ndarray] = {}
    left = np.zeros(B, dtype=bool)
    # metrics on blocks of rows: the (rows, K) temporaries stay small
    for a in range(0, B, _METRIC_ROWS):
        b = min(a + _METRIC_ROWS, B)
        outside = traj.outputs["in_view"][a:b] < 0.5
        left[a:b] = np.any(outside & valid[a:b], axis=1)
        part = step_metrics(traj.t, traj.outputs["u"][a:b], p.target[a:b], band=settings.band)
        for key, v in part.items():
            m.setdefault(key, np.empty(B, dtype=v.dtype))[a:b] = v
    left |= ~stable

    def figure(v: np.ndarray) -> np.ndarray:
        return np.where(stable, v, np.nan)

    return {
        "final_error_m": figure(m["final_error"]),
        "abs_final_error_m": figure(np.abs(m["final_error"])),
        "settling_time_s": figure(m["settling_time_s"]),
        "rise_time_s": figure(m["rise_time_s"]),
        "overshoot_pct": figure(m["overshoot_pct"]),
        "settled": m["settled"] & stable,
        "stable": stable,
        "left_view": left,
        "failed": left | ~stable,
    }


CAMERA_ADJUSTMENT = register_sweep(
    SweepScenario(
        name="camera-adjustment",
        description="SISO camera adjustment, model-linearization design (Section 6, Figure 15)",
        parameters=PARAMETERS,
        metrics=METRICS,
        bool_metrics=frozenset({"settled", "stable", "left_view", "failed"}),
        default_metrics=(
            "final_error_m",
            "settling_time_s",
            "overshoot_pct",
            "stable",
            "left_view",
        ),
        settings=CameraSettings,
        evaluate=evaluate,
        step_cost_s=5e-7,  # measured: see servocell.sweep.cost
        call_step_cost_s=2e-5,
        record_bytes=64.0,
        check_extra=_check,
        prepare=_prepare,
    )
)
