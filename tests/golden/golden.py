"""Golden results of ``make run``: load, compare and (deliberately) rewrite them.

``metrics.json`` holds every registered scenario's metrics as ``make run`` wrote them
on main before the simulator was rebuilt, machine keys (wall clock, engine) removed. A golden value
changes only in a commit that lists old -> new and why (``python tests/golden/golden.py
--update out/metrics.json``, or ``--rerun ID ...`` for some scenarios only, prints that
table).

Tolerances (issue "Blocks with ports ..."): floats agree to 1e-9 relative with an
absolute floor of 1e-12 in the quantity's own unit; booleans, integers, strings and
``null`` exactly. The noisy scenarios draw their noise from fixed seeds, so their
statistics are compared at the same tolerance as long as the random streams are
unchanged; a change of stream is a golden change and is listed like any other.

Keys renamed with their values unchanged (old -> new, and why): ``frame_sigma_m`` ->
``frame_noise_m`` in the noise runs of ``fig16``-``fig19``, ``fig25`` and ``ibvs-siso``
(issue 26: one name per quantity, the cell's ``camera.frame_noise_m``).

A few keys move by more than that from one x86-64 CPU to another (numpy, OpenBLAS and
glibc's libm pick their kernels by CPU, see ``dispatch.py``): :data:`KEY_TOLERANCES`
gives each its own absolute tolerance, 5-10x the largest departure measured over the
dispatch levels (``python tests/golden/dispatch.py --measure``), with the reason.
"""

from __future__ import annotations

import json
import math
import re
import sys
from pathlib import Path
from typing import Any

GOLDEN = Path(__file__).with_name("metrics.json")

#: Keys that describe this machine (its wall clock, which engine ran), not the model.
WALL_CLOCK_KEYS = frozenset({"elapsed_s", "hil_wall_time_s", "engine"})

RTOL = 1e-9
ATOL = 1e-12

# Why these keys move (measured 2026-12-25 on an AMD EPYC with AVX-512 at seven levels:
# numpy X86_V4 / X86_V3 / X86_V2 dispatch x OpenBLAS SkylakeX, Haswell, Zen, Sandybridge,
# Nehalem kernels x glibc hwcaps with and without AVX2/FMA; the golden file matches
# SkylakeX + X86_V4 bit for bit, every other scenario key stays within RTOL):
_OPENCV_LM = (
    "calibrateCamera's distortion differs by up to 2.5e-9 relative between BLAS kernels "
    "(converged: a tighter stopping rule changes nothing); solvePnP on identical corners "
    "and Tsai's hand-eye carry it to ~1e-8 m, which these small errors show as up to "
    "5e-5 relative"
)
_ISO_AP = (
    "AP and pose errors are mm-scale differences of positions about 1.5 m from the base, "
    "after closed loops and a least-squares calibration: spread <= 2.5e-13 m absolute"
)
_STAGE2 = (
    "stage-2 Jacobian figures at the pose reached after 8 and 16 image-based updates, "
    "which carry each update's last-bit differences: spread <= 1e-8 relative"
)
_CALIB_LSQ = "least-squares identification (LAPACK): spread 4.7e-12 absolute on ~2e-3"
_VS_LOOP = "closed 6-DOF loops of thousands of steps: spread <= 4e-8 relative"

#: (scenario, key pattern, absolute tolerance and largest measured departure, both in
#: the key's unit, reason). In a pattern ``[*]`` stands for any list index and ``*`` for
#: any text without a dot. Each tolerance is 5x the departure rounded up to one digit.
KEY_TOLERANCES: tuple[tuple[str, str, float, float, str], ...] = (
    ("camera-calibration", "baseline_error_mm", 2e-08, 2.87e-09, _OPENCV_LM),
    ("camera-calibration", "centre_error_px", 2e-09, 2.52e-10, _OPENCV_LM),
    ("camera-calibration", "focal_error_pct.fu", 2e-10, 2.99e-11, _OPENCV_LM),
    ("camera-calibration", "hand_eye_error_deg", 4e-06, 7.33e-07, _OPENCV_LM),
    ("camera-calibration", "hand_eye_error_mm", 5e-05, 8.75e-06, _OPENCV_LM),
    ("camera-calibration", "hand_eye_estimated_translation_m[*]", 6e-08, 1.06e-08, _OPENCV_LM),
    ("camera-calibration", "hand_eye_pnp_position_error_rms_mm", 3e-06, 4.12e-07, _OPENCV_LM),
    ("camera-calibration", "stereo_rms_px", 3e-10, 5.79e-11, _OPENCV_LM),
    ("camera-calibration", "stereo_rotation_error_deg", 8e-09, 1.57e-09, _OPENCV_LM),
    ("iso9283", "monte_carlo.camera_pose_error_mm.high", 3e-10, 4.84e-11, _ISO_AP),
    ("iso9283", "monte_carlo.camera_pose_error_mm.low", 6e-11, 1.2e-11, _ISO_AP),
    ("iso9283", "monte_carlo.camera_pose_error_mm.mean", 2e-10, 2.83e-11, _ISO_AP),
    ("iso9283", "monte_carlo.camera_pose_error_mm.mean_high", 3e-10, 4.15e-11, _ISO_AP),
    ("iso9283", "monte_carlo.camera_pose_error_mm.mean_low", 9e-11, 1.77e-11, _ISO_AP),
    ("iso9283", "table[*].AP_a_deg", 4e-11, 7.06e-12, _ISO_AP),
    ("iso9283", "table[*].AP_b_deg", 5e-11, 8.25e-12, _ISO_AP),
    ("iso9283", "table[*].AP_c_deg", 3e-10, 5.47e-11, _ISO_AP),
    ("iso9283", "table[*].AP_p_mm", 2e-09, 2.37e-10, _ISO_AP),
    ("iso9283", "table[*].AP_x_mm", 5e-10, 8.15e-11, _ISO_AP),
    ("iso9283", "table[*].AP_y_mm", 2e-09, 2.45e-10, _ISO_AP),
    ("iso9283", "table[*].AP_z_mm", 9e-10, 1.71e-10, _ISO_AP),
    ("pipeline", "budget.stage2_residual_camera_position_std_mm", 2e-10, 3.22e-11, _STAGE2),
    ("pipeline", "budget.stage2_residual_orientation_std_deg", 3e-11, 4.38e-12, _STAGE2),
    ("pipeline", "stage2_camera_pose_error_mm", 5e-11, 8.12e-12, _STAGE2),
    ("pipeline", "stage2_jacobian_cond_*", 5e-06, 9.16e-07, _STAGE2),
    ("pipeline", "stage2_jacobian_smallest_sv_*", 2e-06, 2.24e-07, _STAGE2),
    ("pipeline", "stage2_reference_error_px", 7e-12, 1.38e-12, _STAGE2),
    ("pipeline", "stage2_twist_jacobian_cond_*", 3e-06, 5.17e-07, _STAGE2),
    ("robot-calibration", "parameters[*].identified", 3e-11, 4.7e-12, _CALIB_LSQ),
    ("vs-6dof", "runs[*].final_error_deg", 2e-10, 2.87e-11, _VS_LOOP),
    ("vs-6dof", "runs[*].final_error_mm", 5e-10, 9.63e-11, _VS_LOOP),
    ("vs-6dof", "runs[*].peak_joint_speed_rad_s[*]", 6e-09, 1.08e-09, _VS_LOOP),
    ("vs-6dof", "runs[*].peak_torque_nm[*]", 3e-06, 4.38e-07, _VS_LOOP),
    ("vs-6dof", "runs[*].retreat_mm", 2e-08, 2.28e-09, _VS_LOOP),
    ("vs-6dof", "runs[*].rms_tail_orientation_error_deg", 6e-11, 1.12e-11, _VS_LOOP),
    ("vs-6dof", "runs[*].rms_tail_position_error_mm", 5e-10, 8.14e-11, _VS_LOOP),
    ("vs-6dof", "runs[*].straightness", 2e-10, 2.85e-11, _VS_LOOP),
    ("vs-6dof", "verdict.rotations.rot180.youla.final_error_deg", 6e-11, 1.2e-11, _VS_LOOP),
    ("vs-6dof", "verdict.rotations.rot180.youla.retreat_mm", 9e-09, 1.8e-09, _VS_LOOP),
    ("vs-6dof", "verdict.rotations.rot90.youla.final_error_deg", 2e-11, 3.57e-12, _VS_LOOP),
    ("vs-6dof", "verdict.rotations.rot90.youla.retreat_mm", 2e-08, 2.28e-09, _VS_LOOP),
)


def _pattern(scenario: str, key: str) -> re.Pattern[str]:
    body = re.escape(f"{scenario}.{key}").replace(r"\[\*\]", r"\[\d+\]")
    return re.compile(body.replace(r"\*", r"[^.]*") + r"\Z")


_KEY_PATTERNS = tuple((_pattern(s, k), atol) for s, k, atol, _, _ in KEY_TOLERANCES)


def absolute_tolerance(path: str) -> float:
    """The absolute tolerance of the key at ``path`` (``"scenario.key[i]..."``)."""
    for pattern, atol in _KEY_PATTERNS:
        if pattern.match(path):
            return atol
    return ATOL


def strip_wall_clock(value: Any) -> Any:
    """A copy of ``value`` without the wall-clock keys, at any depth."""
    if isinstance(value, dict):
        return {k: strip_wall_clock(v) for k, v in value.items() if k not in WALL_CLOCK_KEYS}
    if isinstance(value, list):
        return [strip_wall_clock(v) for v in value]
    return value


def differences(golden: Any, got: Any, path: str = "") -> list[str]:
    """Every place where ``got`` departs from ``golden``, as readable lines.

    ``path`` is where ``golden`` sits: the scenario id for one scenario's metrics (so
    that :data:`KEY_TOLERANCES` apply), ``""`` for the whole file.
    """
    if isinstance(golden, dict):
        if not isinstance(got, dict):
            return [f"{path}: expected an object, got {type(got).__name__}"]
        out = []
        for key in sorted(set(golden) | set(got)):
            where = f"{path}.{key}" if path else key
            if key not in got:
                out.append(f"{where}: missing")
            elif key not in golden:
                out.append(f"{where}: not in the golden results (new key)")
            else:
                out += differences(golden[key], got[key], where)
        return out
    if isinstance(golden, list):
        if not isinstance(got, list) or len(got) != len(golden):
            n = len(got) if isinstance(got, list) else type(got).__name__
            return [f"{path}: expected a list of {len(golden)}, got {n}"]
        out = []
        for i, (g, v) in enumerate(zip(golden, got, strict=True)):
            out += differences(g, v, f"{path}[{i}]")
        return out
    # bool before float: True == 1.0 must not pass as a number
    if isinstance(golden, bool) or golden is None or isinstance(golden, str):
        return (
            []
            if type(got) is type(golden) and got == golden
            else [f"{path}: {golden!r} -> {got!r}"]
        )
    if isinstance(golden, int) and isinstance(got, int) and not isinstance(got, bool):
        return [] if got == golden else [f"{path}: {golden} -> {got}"]
    if (
        isinstance(golden, int | float)
        and isinstance(got, int | float)
        and not isinstance(got, bool)
    ):
        if math.isclose(got, golden, rel_tol=RTOL, abs_tol=absolute_tolerance(path)):
            return []
        return [f"{path}: {golden!r} -> {got!r}"]
    return [f"{path}: {golden!r} -> {got!r}"]


def load() -> dict[str, Any]:
    """The golden metrics, by scenario id."""
    return json.loads(GOLDEN.read_text())


def update(metrics_file: Path) -> None:
    """Rewrite the golden file from a ``make run`` metrics file, printing old -> new."""
    new = strip_wall_clock(json.loads(Path(metrics_file).read_text()))
    old = load() if GOLDEN.exists() else {}
    for line in differences(old, new):
        print(line)
    GOLDEN.write_text(json.dumps(new, indent=1, sort_keys=True) + "\n")


def _merge(old: Any, new: Any, path: str) -> Any:
    """``new`` where it departs from ``old`` beyond the tolerance, else ``old`` (no churn)."""
    if isinstance(old, dict) and isinstance(new, dict):
        return {k: _merge(old[k], v, f"{path}.{k}") if k in old else v for k, v in new.items()}
    if isinstance(old, list) and isinstance(new, list) and len(old) == len(new):
        return [
            _merge(a, b, f"{path}[{i}]") for i, (a, b) in enumerate(zip(old, new, strict=True))
        ]
    return new if differences(old, new, path) else old


def update_scenarios(ids: list[str]) -> None:
    """Rerun the registered scenarios ``ids`` and rewrite only their entries, printing
    old -> new; values within the tolerance keep their golden digits."""
    from servocell import (
        reproduce,  # noqa: F401  registers the example sweep
        scenarios,
    )
    from servocell.io import to_jsonable

    golden = load()
    for sid in ids:
        new = strip_wall_clock(to_jsonable(scenarios.get(sid)().metrics, sid))
        for line in differences(golden.get(sid, {}), new, sid):
            print(line)
        golden[sid] = _merge(golden[sid], new, sid) if sid in golden else new
    GOLDEN.write_text(json.dumps(golden, indent=1, sort_keys=True) + "\n")


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] == "--update":
        update(Path(sys.argv[2]))
    elif len(sys.argv) >= 3 and sys.argv[1] == "--rerun":
        update_scenarios(sys.argv[2:])
    else:
        sys.exit(
            "usage: python tests/golden/golden.py --update out/metrics.json\n"
            "       python tests/golden/golden.py --rerun ID [ID ...]"
        )
