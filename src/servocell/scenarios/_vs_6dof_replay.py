"""The 3-D replay (:mod:`servocell.replay`) of the ``vs-6dof`` runs, from their own outputs."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

__all__ = ["REPLAY_FRAMES", "replay_of"]


#: Frames of each law's run in the replay (48 runs: the file stays about 4 MB).
REPLAY_FRAMES = 60


def replay_of(env: Mapping[str, Any], results: Mapping[str, Any]) -> dict[str, Any]:
    """The 3-D replay (:mod:`servocell.replay`) of each law's runs.

    Every run: each law from the offset start of both stages, and from stage 2's
    pure rotations about the optical axis (``retreat_deg``, the retreat problem).

    Stage 2 moves the camera robot (its true joints, the model's plus the compliance;
    the true camera pose) with the tool robot parked at stage 3's start; stage 3 moves
    the tool robot (true joints) under the camera held at the stage's viewpoint. The
    markers' flags are the true (distorting) stereo pair's view; the run's own flag
    (``in_view``: every feature seen) is kept in stage 3. A run that diverged (a
    joint not finite) is left out.
    """
    from servocell import replay as rp

    scene = env["scene"]
    st2, st3 = results["stage2"][0], results["stage3"][0]
    park = np.asarray(st3["runs"][0]["q0"], float)
    clips = []
    for key, (stage, traj, _) in results.items():
        idx = rp.subsample(len(traj.t), REPLAY_FRAMES)
        t = traj.t[idx]
        for b, run in enumerate(stage["runs"]):
            q = traj.outputs["q_link"][b][idx] + stage["joint_error"]
            if not np.all(np.isfinite(q)):
                continue
            if key == "stage2":
                q_cam, q_tool = q, rp.held(park, len(t))
                T_cam = stage["measure_pose"](traj.outputs["q_link"][b][idx])
                final, flags, what = scene.tool_robot.fkine(park)[:3, 3], None, "eye-in-hand"
            else:
                q_cam, q_tool = rp.held(st2["q_goal"], len(t)), q
                T_cam = rp.held(st2["goal_pose"], len(t))
                final = stage["measure_pose"](traj.outputs["q_link"][b][-1])[:3, 3]
                flags = (traj.outputs["in_view"][b][idx] > 0.5).astype(int).tolist()
                what = "eye-to-hand"
            start = "" if run["start"] == "offset" else f" from {run['start']}"
            name = f"{key.replace('stage', 'stage ')}: {run['law']}{start}"
            clips.append(
                rp.make_clip(
                    scene,
                    name,
                    [(f"{name} ({what})", 0.0, float(t[-1]))],
                    t,
                    q_cam,
                    q_tool,
                    T_cam,
                    final,
                    tool_in_view=flags,
                    stereo=env["true_stereo"],
                )
            )
    return rp.scene_replay(scene, clips, st2["q_goal"], park)
