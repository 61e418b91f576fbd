"""Closed loops of the paper's block diagrams, each a simulator block.

- :func:`cascade` (:mod:`servocell.loops.cascade_loop`): the paper's cascade (outer
  controller, inner loop, measurement) as a diagram; :func:`camera_loop` the one
  every SISO camera loop is (per-run target, renamed outputs).
- :mod:`servocell.loops.joint`: the inner joint loop of Figure 10 (feedback
  linearization plus Youla joint controllers) on a true robot that may differ from
  the nominal model (:mod:`servocell.loops.robot_plant`).
- :mod:`servocell.loops.vs_6dof`: 6-DOF visual servoing on the dynamic cell, the laws
  (:mod:`servocell.loops.vs_laws`) and the stereo camera
  (:mod:`servocell.loops.stereo_camera`) as blocks at the frame rate.
"""

from servocell.loops.cascade_loop import camera_loop, cascade, designed_inner_loop, renamed

__all__ = ["camera_loop", "cascade", "designed_inner_loop", "renamed"]
