"""Record the hand-written tool loop's numbers (``ToolLoop``, before its removal).

Run once with the source tree that still has ``servocell.loops.tool_siso.ToolLoop``
(commit c02e085, before the tool loops became diagrams)::

    git archive c02e085 src | tar -x -C /tmp/old
    PYTHONPATH=/tmp/old/src python tests/loops/reference/make_tool_reference.py

It writes ``tool_reference.json``: for the paper's two scenarios (Section 7.3) and
each controller, the tool angle ``q_mf``, the joint reference ``q_R``, the fed-back
feature ``u`` and the blend weight ``w`` every 10 ms over 1 s (RK4, dt = 0.5 ms),
from the loop class the diagrams replace; and under ``averaged`` the same from
``AveragedToolLoop`` (a noise-free camera at 50 Hz averaging M = 4 frames, block
means) in Scenario 2. ``tests/loops/test_tool_siso.py`` compares the diagrams
with them.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from servocell.loops.tool_siso import AveragedToolLoop, ToolCell, ToolLoop
from servocell.sim.integrate import simulate

D2R = np.pi / 180.0
CONTROLLERS = ("feedforward_feedback", "feedback_only", "feedforward_only", "switching")
CASES = {"scenario1": (-5.0, -10.0), "scenario2": (-65.0, 15.0)}
ZETA, WN, TARGET_DEG, HORIZON, DT, EVERY = 1.0, 10.0, 50.0, 1.0, 5e-4, 1e-2


def main() -> None:
    out: dict = {
        "source": "servocell.loops.tool_siso.ToolLoop (hand-written loop, removed after this)",
        "settings": {
            "zeta": ZETA,
            "wn_rad_s": WN,
            "target_deg": TARGET_DEG,
            "horizon_s": HORIZON,
            "dt_s": DT,
            "output_dt_s": EVERY,
            "blend_time_s": 0.05,
            "observer_time_s": 0.005,
        },
        "cases": {},
    }
    for name, (q_v, d) in CASES.items():
        n = len(CONTROLLERS)
        cell = ToolCell(q_v * D2R, np.full(n, d * D2R), TARGET_DEG * D2R)
        loop = ToolLoop(cell, WN, np.full(n, ZETA), CONTROLLERS)
        traj = simulate(loop, loop.initial_state(), HORIZON, DT, output_dt=EVERY)
        out["cases"][name] = {
            "q_v_deg": q_v,
            "d_deg": d,
            "t": traj.t.tolist(),
            "runs": {
                c: {k: traj.outputs[k][b].tolist() for k in ("q_mf", "q_R", "u", "w")}
                for b, c in enumerate(CONTROLLERS)
            },
        }
    q_v, d = CASES["scenario2"]
    n = len(CONTROLLERS)
    cell = ToolCell(q_v * D2R, np.full(n, d * D2R), TARGET_DEG * D2R)
    loop = ToolLoop(cell, WN, np.full(n, ZETA), CONTROLLERS, observer_time=0.04)
    cam = AveragedToolLoop(loop, 50.0, np.full(n, 4.0), 0.0)
    x0, z0 = cam.initial_state()
    traj = simulate(cam, x0, HORIZON, DT, output_dt=EVERY, z0=z0)
    out["averaged"] = {
        "case": "scenario2",
        "frame_rate_hz": 50.0,
        "frames": 4,
        "observer_time_s": 0.04,
        "t": traj.t.tolist(),
        "runs": {
            c: {k: traj.outputs[k][b].tolist() for k in ("q_mf", "q_R", "u", "w")}
            for b, c in enumerate(CONTROLLERS)
        },
    }
    path = Path(__file__).with_name("tool_reference.json")
    path.write_text(json.dumps(out, indent=1) + "\n")
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
