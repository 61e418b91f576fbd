"""Kinematic calibration of the IRB 4600 from noisy position measurements (Section 2.2).

Scenario ``robot-calibration``: a "true" robot whose DH parameters (and Hayati's
``beta2``) differ from nominal by a seeded draw (about 1 mm and 0.1 deg); its flange
positions are measured at random configurations with Gaussian noise; the errors are
identified (Hayati model, unidentifiable parameters fixed) and the corrected model
is checked at held-out configurations against the true, noise-free positions. A
plain-DH fit of the same data is reported beside it.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from servocell.robots import calibration as cal
from servocell.robots.models.irb4600 import irb4600
from servocell.scenarios.registry import ScenarioResult, register

PARAMS: dict[str, Any] = {
    "seed": 20261213,
    "poses": 60,
    "validation_poses": 200,
    "noise_m": 1e-4,
    "length_error_m": 1e-3,
    "angle_error_deg": 0.1,
    "margin_deg": 3.0,
}


def _true_equivalent(nominal, true, q, free_names) -> dict[str, float]:
    """The identified parameters' values that best reproduce the true robot (1st order).

    Dependent parameters (``d2`` with ``d3``; ``offset5`` with ``a5``; ``alpha5`` with
    ``d5``) cannot be told apart, so the identified value of the kept one is compared
    with this projection of the true errors, not with its own true error alone.
    """
    names = cal.parameter_names(nominal.n)
    P0 = cal.parameter_table(nominal)
    dp = (cal.parameter_table(true) - P0).ravel()
    J_all = cal._jacobian(nominal, q, np.zeros(3), P0, range(P0.size))
    free = [names.index(n) for n in free_names]
    x, *_ = np.linalg.lstsq(J_all[:, free], J_all @ dp, rcond=None)
    return dict(zip(free_names, x.tolist(), strict=True))


@register(
    "robot-calibration",
    "Kinematic calibration of the IRB 4600 from noisy position measurements",
    PARAMS,
    paper="Section 2.2 (modeling, measurement, identification, correction); our own example",
)
def run(params: Mapping[str, Any]) -> ScenarioResult:
    """Run the calibration scenario; see the module docstring."""
    seed = int(params["seed"])
    noise = float(params["noise_m"])
    rng = np.random.default_rng(seed)
    nominal = irb4600()
    true = cal.perturbed(
        nominal, rng, float(params["length_error_m"]), np.deg2rad(float(params["angle_error_deg"]))
    )
    margin = np.deg2rad(float(params["margin_deg"]))
    q = cal.random_configurations(nominal, int(params["poses"]), rng, margin)
    q_val = cal.random_configurations(nominal, int(params["validation_poses"]), rng, margin)
    measured = cal.measure(true, q, noise, rng)

    res = cal.calibrate(nominal, q, measured)
    plain = cal.calibrate(nominal, q, measured, hayati=False)
    ident = res.identifiability

    p_true = cal.tool_positions(true, q_val)
    err_before = np.linalg.norm(cal.tool_positions(nominal, q_val) - p_true, axis=1)
    err_after = np.linalg.norm(cal.tool_positions(res.robot, q_val) - p_true, axis=1)
    err_plain = np.linalg.norm(cal.tool_positions(plain.robot, q_val) - p_true, axis=1)

    def rms(e):
        return float(np.sqrt(np.mean(e**2)))

    equiv = _true_equivalent(nominal, true, q, ident.identifiable)
    names = cal.parameter_names(nominal.n)
    dtrue = (cal.parameter_table(true) - cal.parameter_table(nominal)).ravel()
    rows = []
    # every DH parameter, plus beta where the model has one (d2 is fixed by Hayati)
    for name in (n for n in names if not n.startswith("beta") or n in ident.names):
        k = names.index(name)
        param = name.rstrip("0123456789")
        row = {
            "joint": k // 5 + 1,
            "parameter": param,
            "unit": "m" if param in ("d", "a") else "rad",
            "true": float(dtrue[k]),
            "identified": float(res.errors.flat[k]),
            "identifiable": name in ident.identifiable,
        }
        if name in equiv:
            row["true_equivalent"] = equiv[name]
        rows.append(row)

    metrics = {
        "seed": seed,
        "poses": len(q),
        "validation_poses": len(q_val),
        "measurement_noise_m": noise,
        "measurement_noise_3d_rms_m": float(np.sqrt(3.0) * noise),
        "rms_error_before_m": rms(err_before),
        "rms_error_after_m": rms(err_after),
        "rms_error_predicted_m": res.predicted_rms_m(q_val, noise),
        "max_error_after_m": float(err_after.max()),
        "rms_error_after_plain_dh_m": rms(err_plain),
        "fit_residual_rms_m": res.residual_rms_m,
        "jacobian_rank": ident.rank,
        "jacobian_columns": len(ident.names),
        "condition_number": ident.condition_number,
        "plain_dh_jacobian_rank": plain.identifiability.rank,
        "identified_parameters": list(ident.identifiable),
        # unidentifiable from positions, plus d of each Hayati link
        "fixed_parameters": [
            n for n in names if not n.startswith("beta") and n not in ident.identifiable
        ],
        "parameters": rows,
    }

    fig = Figure(figsize=(7.5, 4.6))
    ax = fig.add_subplot(1, 1, 1)
    idx = np.arange(1, len(q_val) + 1)
    ax.semilogy(idx, err_before, "o", ms=3, label="nominal model (before)")
    ax.semilogy(idx, err_plain, "^", ms=3, label="plain-DH fit")
    ax.semilogy(idx, err_after, "s", ms=3, label="Hayati fit (after)")
    ax.axhline(np.sqrt(3.0) * noise, color="k", ls="--", lw=1, label="noise, 3-D rms")
    ax.axhline(noise, color="k", ls=":", lw=1, label="noise, per axis")
    ax.set_xlabel("held-out pose")
    ax.set_ylabel("position error to true robot (m)")
    ax.set_title(
        f"IRB 4600 calibration: {len(q)} poses, noise {noise * 1e3:.2f} mm/axis, seed {seed}"
    )
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.15), ncol=3)
    fig.tight_layout()
    return ScenarioResult(metrics=metrics, figures={"": fig})
