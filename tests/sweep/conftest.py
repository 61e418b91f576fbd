"""Shared small sweeps for the sweep tests (short horizon, few samples: fast)."""

from __future__ import annotations

import pytest

SMALL = {
    "name": "small",
    "scenario": "camera-adjustment",
    "samples": 60,
    "seed": 123,
    "metrics": ["final_error_m", "settling_time_s", "overshoot_pct", "stable", "left_view"],
    "settings": {"horizon_s": 1.0, "dt_s": 1e-3, "output_dt_s": 2e-3},
    "parameters": {
        "phi_deg": {"distribution": "uniform", "low": -55.0, "high": 55.0},
        "d_deg": {"distribution": "normal", "mean": 0.0, "std": 15.0},
        "fu_m": {"distribution": "normal", "mean": 2.8e-3, "std": 1e-4, "low": 2e-3},
        "zeta": {"distribution": "samples", "values": [0.5, 1.0, 2.0]},
    },
}

NOISY = {
    "name": "noisy",
    "scenario": "camera-adjustment",
    "samples": 24,
    "seed": 5,
    "settings": {
        "horizon_s": 0.6,
        "dt_s": 1e-3,
        "output_dt_s": 2e-3,
        "camera": "averaging",
        "frame_rate_hz": 100.0,
    },
    "parameters": {
        "frame_noise_m": {"distribution": "uniform", "low": 1e-6, "high": 3e-6},
        "frames": {"distribution": "uniform", "low": 1, "high": 4},
        "tau_in_s": {"distribution": "uniform", "low": 0.008, "high": 0.012},
    },
}


@pytest.fixture
def small_cfg():
    from servocell.sweep import parse_sweep

    return parse_sweep(SMALL)


@pytest.fixture
def noisy_cfg():
    from servocell.sweep import parse_sweep

    return parse_sweep(NOISY)
