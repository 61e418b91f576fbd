"""Reference runs of the hand-written camera loop classes, recorded before their deletion.

Run once on commit c02e085 (the classes ``FeedbackLinearizationLoop``, ``IBVSLoop``,
``AveragedIBVSLoop``, ``AveragedModelLinearizationLoop`` and
``sweep.camera_loops.FullCameraLoop`` still existed)::

    git archive c02e085 src | tar -x -C /tmp/old
    PYTHONPATH=/tmp/old/src python tests/loops/reference/camera_loops_old.py

It writes ``camera_loops_old.npz`` beside it: the outputs every 10 ms (and the
stability flags) of the runs below, which the tests of the diagrams that replace the
classes compare against where no analytic reference exists.
"""

from pathlib import Path

import numpy as np

from servocell.loops.camera_siso import (
    AveragedModelLinearizationLoop,
    CameraArm,
    FeedbackLinearizationLoop,
    ModelLinearizationLoop,
)
from servocell.loops.ibvs_siso import AveragedIBVSLoop, IBVSLoop
from servocell.sim.integrate import simulate
from servocell.sweep.camera_loops import CameraLoopParams, FullCameraLoop

D2R = np.pi / 180.0
DT, T, EVERY = 5e-4, 2.0, 20  # 10 ms output

#: (phi, d) in deg of the feedback-linearization runs: fig17, fig18, fig19's cases
FL_CASES = np.array([[60.0, 0.0], [0.0, 5.0], [20.0, -60.0]])
#: IBVS runs: (phi deg, d deg, gain 1/s, interaction)
IBVS_CASES = [
    (20.0, 0.0, 10.0, "current"),
    (20.0, -10.0, 100.0, "desired"),
    (-30.0, 5.0, 40.0, "mean"),
    (20.0, 0.0, 190.0, "current"),
]
IBVS_FRAMES = np.array([1.0, 4.0, 16.0])
#: sweep loop with a design mismatch: (fu factor, tau_in_s true, zeta)
SWEEP_CASES = np.array([[1.2, 0.01, 1.0], [1.0, 0.015, 0.7], [0.8, 0.02, 2.0]])


def main() -> None:
    out: dict[str, np.ndarray] = {}
    arm = CameraArm(FL_CASES[:, 0] * D2R, FL_CASES[:, 1] * D2R)
    fl = FeedbackLinearizationLoop(arm, 0.1)
    tr = simulate(fl, fl.initial_state(), T, DT, output_dt=DT * EVERY)
    out |= {"fl_t": tr.t, "fl_u": tr.outputs["u"], "fl_q_R": tr.outputs["q_R"]}
    out |= {"fl_stable": tr.stable, "fl_diverged_at": tr.diverged_at}

    phi, d, gain, choice = zip(*IBVS_CASES, strict=True)
    arm = CameraArm(np.array(phi) * D2R, np.array(d) * D2R)
    ib = IBVSLoop(arm, np.array(gain), 1e-4, tuple(choice))
    tr = simulate(ib, ib.initial_state(), T, DT, output_dt=DT * EVERY)
    for k in ("u", "q_R", "q_R_rate", "joint_speed"):
        out[f"ibvs_{k}"] = tr.outputs[k]
    out["ibvs_stable"] = tr.stable

    n = IBVS_FRAMES.size
    cam = AveragedIBVSLoop(
        IBVSLoop(CameraArm(np.full(n, 20 * D2R), np.zeros(n)), 10.0), 100.0, IBVS_FRAMES, 0.0
    )
    x0, z0 = cam.initial_state()
    tr = simulate(cam, x0, 1.0, DT, output_dt=DT * EVERY, z0=z0)
    for k in ("u", "measured", "joint_speed"):
        out[f"avg_ibvs_{k}"] = tr.outputs[k]

    arm = CameraArm(np.array([20.0, -30.0, 50.0]) * D2R, np.array([5.0, 0.0, -10.0]) * D2R)
    ml = ModelLinearizationLoop(arm, 10.0, np.array([0.7, 1.0, 0.3]))
    cam = AveragedModelLinearizationLoop(ml, 100.0, IBVS_FRAMES, 0.0)
    x0, z0 = cam.initial_state()
    tr = simulate(cam, x0, 1.0, DT, output_dt=DT * EVERY, z0=z0)
    for k in ("u", "measured"):
        out[f"avg_ml_{k}"] = tr.outputs[k]

    m = len(SWEEP_CASES)
    p = CameraLoopParams(
        phi=np.array([20.0, -40.0, 50.0]) * D2R,
        d=np.array([0.0, 10.0, -5.0]) * D2R,
        q_v0=0.0,
        target=1e-4,
        fu=2.8e-3 * SWEEP_CASES[:, 0],
        fu_design=2.8e-3,
        tau_in_s=SWEEP_CASES[:, 1],
        tau_in_design_s=0.01,
        wn=10.0,
        zeta=SWEEP_CASES[:, 2],
        angle_of_view=np.full(m, 120 * D2R),
    )
    full = FullCameraLoop(p)
    tr = simulate(full, full.initial_state(), T, DT, output_dt=DT * EVERY)
    out["sweep_u"] = tr.outputs["u"]
    np.savez_compressed(Path(__file__).with_name("camera_loops_old.npz"), **out)


if __name__ == "__main__":
    main()
