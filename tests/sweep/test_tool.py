"""The tool-manipulation sweep: the same numbers as the loop run directly, any grouping."""

import numpy as np

from servocell import sim
from servocell.loops.tool_siso import ToolCell, tool_loop
from servocell.metrics import step_metrics
from servocell.sweep import parse_sweep
from servocell.sweep.registry import get_scenario
from servocell.sweep.runner import run_chunk

D2R = np.pi / 180.0


def _cfg(samples=6):
    return parse_sweep(
        {
            "scenario": "tool-manipulation",
            "samples": samples,
            "seed": 3,
            "settings": {"horizon_s": 1.0, "controller": "feedback_only"},
            "parameters": {
                "d_deg": {"distribution": "uniform", "low": -10.0, "high": 20.0},
                "zeta": {"distribution": "uniform", "low": 0.7, "high": 1.5},
                "q_v_deg": {"distribution": "samples", "values": [-65.0, -5.0]},
            },
        }
    )


def test_chunks_match_direct_runs_and_each_other():
    cfg = _cfg()
    text = cfg.model_dump_json()
    whole = run_chunk(text, 0, 6)
    parts = [run_chunk(text, i, i + 1) for i in range(6)]
    for key in ("final_error_deg", "settling_time_s", "overshoot_pct"):
        joined = np.concatenate([p[key] for p in parts])
        np.testing.assert_array_equal(whole[key], joined)
    # sample 0 against the loop itself
    d, z, qv = (whole[k][0] for k in ("d_deg", "zeta", "q_v_deg"))
    loop = tool_loop(ToolCell(qv * D2R, np.array([d * D2R]), 50 * D2R), 10.0, z, "feedback_only")
    traj = sim.simulate(loop, 1.0, 5e-4, output_dt=1e-3)
    m = step_metrics(traj.t, traj.outputs["q_mf"][0], 50 * D2R)
    assert whole["final_error_deg"][0] == m["final_error"] / D2R
    assert get_scenario("tool-manipulation").name == "tool-manipulation"
