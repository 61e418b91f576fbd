"""Block averaging of camera frames, shared by the sampled-data camera models.

A camera that averages ``M`` frames keeps, per run, a running sum and a frame
count; every ``M`` frames their mean is published and held until the next one.
"""

from __future__ import annotations

import numpy as np

from servocell.errors import InputError


def check_frames(frames: np.ndarray) -> np.ndarray:
    """Validate per-run frame counts ``M`` (whole numbers >= 1); returns them as floats."""
    frames = np.asarray(frames, dtype=float)
    if np.any(frames < 1) or np.any(frames != np.round(frames)):
        raise InputError("frames", "whole numbers >= 1", frames)
    return frames


def accumulate(
    total: np.ndarray,
    count: np.ndarray,
    held: np.ndarray,
    frame: np.ndarray,
    frames: np.ndarray,
    keep: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Add one frame to each run's block; publish the mean of full blocks.

    Parameters
    ----------
    total, count, held : (B,) ndarray
        Running sum, frames summed so far, last published mean.
    frame : (B,) ndarray
        This frame's measurement.
    frames : (B,) ndarray
        Block length ``M`` per run.
    keep : (B,) bool ndarray, optional
        Runs whose frame counts (e.g. the target is in view); the others restart
        their block.

    Returns
    -------
    total, count, held, published : (B,) ndarrays
        The new block state, and a mask of the runs that published a mean.
    """
    total, count = total + frame, count + 1.0
    if keep is not None:
        total, count = np.where(keep, total, 0.0), np.where(keep, count, 0.0)
    done = count >= frames
    held = np.where(done, total / np.maximum(count, 1.0), held)
    return np.where(done, 0.0, total), np.where(done, 0.0, count), held, done
