"""A vs_6dof law that diverges is a result: the run is reported unstable, the stage goes on.

At 50 Hz with 16 frames averaged (a feature delay of 8.5 frames, 0.17 s), IBVS with
the desired interaction matrix and the adaptive gain, started 180 deg about the
optical axis, drives the camera straight at the target until the markers pass
behind it (0.46 s). Before, that run raised ``points: expected points in front of
the camera`` after config.toml and manifest.json were written (and the preflight
later refused the timing with an empirical bound).
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from typer.testing import CliRunner

from servocell.cli import app

runner = CliRunner()

#: the law and start that diverge with this camera (the other 47 runs stay stable)
DIVERGING = {"stage": 2, "start": "rot180", "law": "ibvs-desired-adaptive"}


def _strict(text: str):
    """JSON with NaN and infinities refused (Python's parser accepts them by default)."""

    def refuse(name: str):
        raise ValueError(f"{name} in JSON")

    return json.loads(text, parse_constant=refuse)


def _no_nan(value) -> bool:
    if isinstance(value, float):
        return math.isfinite(value)
    if isinstance(value, dict):
        return all(_no_nan(v) for v in value.values())
    if isinstance(value, list):
        return all(_no_nan(v) for v in value)
    return True


@pytest.fixture(scope="module")
def unstable_run(tmp_path_factory):
    """``servocell run`` of a vs_6dof cell at 50 Hz, M = 16, the shortest horizon."""
    tmp = tmp_path_factory.mktemp("vs-unstable")
    cfg = tmp / "cell.toml"
    cfg.write_text(
        'name = "m16"\nstages = ["vs_6dof"]\n'
        "[camera]\nframe_rate_hz = 50.0\nframes_averaged = 16\n"
        "[vs_6dof]\nhorizon_s = 0.5\n"
    )
    out = tmp / "out"
    result = runner.invoke(app, ["run", str(cfg), "--out", str(out), "--jobs", "1"])
    return result, out


def test_the_run_completes_with_the_diverged_law_flagged(unstable_run):
    result, out = unstable_run
    # it ran: a law's instability is its result, not an input error (exit 0, as a
    # goal not met exits), and no traceback
    assert result.exit_code == 0, result.output
    assert result.exception is None
    metrics = _strict((out / "metrics.json").read_text())["m16-vs-6dof"]
    runs = metrics["runs"]
    assert len(runs) == 48  # every law of both stages and the rotations ran
    bad = [r for r in runs if r["stable"] is False]
    assert [{k: r[k] for k in DIVERGING} for r in bad] == [DIVERGING]
    (r,) = bad
    assert 0.0 < r["diverged_at_s"] < 0.5
    assert r["unstable_reason"] == "the markers passed behind the camera"
    # what needs the whole horizon is null, not the frozen state's numbers
    assert r["final_error_mm"] is None and r["rms_tail_position_error_mm"] is None
    assert r["settled"] is False and r["settling_time_s"] is None
    assert metrics["verdict"]["unstable"] == [
        {**DIVERGING, "diverged_at_s": r["diverged_at_s"], "unstable_reason": r["unstable_reason"]}
    ]
    assert _no_nan(metrics)


def test_the_report_and_the_terminal_name_the_unstable_law(unstable_run):
    result, out = unstable_run
    text = " ".join(result.output.split())
    assert "m16-vs-6dof: goal NOT met: every law's run stable" in text
    assert "law ibvs-desired-adaptive, stage 2, start rot180 at 0.46 s" in text
    assert "warning: m16-vs-6dof: unstable in 1 of the 48 rows of runs" in text
    page = (out / "report.html").read_text(encoding="utf-8")
    assert '<td class="unmet">not met</td>' in page
    assert "unstable in 1 of the 48 rows of runs: law ibvs-desired-adaptive" in page
    for name in ("stage2", "stage3", "stage2-image", "stage3-image"):
        assert (out / f"m16-vs-6dof-{name}.png").read_bytes()[:4] == b"\x89PNG"


def test_a_run_behind_the_camera_gets_no_image_and_the_others_do():
    from servocell.loops.stereo_camera import StereoFeatureCamera
    from servocell.loops.stereo_geometry import stereo_features
    from servocell.loops.vs_laws import VSLawBlock
    from servocell.pipeline.scene import default_scene

    st = default_scene().stereo
    points = np.array([[0.05, 0.05, 0.0], [-0.05, 0.05, 0.0], [0.0, -0.05, 0.0]])
    # the target 0.5 m in front of the rig (run 0), 0.5 m behind it (run 1)
    poses = {0.0: 0.5, 1.0: -0.5}

    def true_pose(q):
        T = np.eye(4)
        T[2, 3] = poses[float(q[0])]
        return T

    cam = StereoFeatureCamera(true_pose, st, points, 0.0, 4, 0.02, latency_frames=0)
    z = np.zeros((2, cam.nz))
    q = np.array([[0.0] * 6, [1.0] * 6])
    out = cam.output(0.0, None, z, {"q": q}, {"noise": np.zeros((2, cam.nf))})
    front = stereo_features(st, points + np.array([0.0, 0.0, 0.5]))
    np.testing.assert_array_equal(out["s"][0], front)
    assert np.all(np.isnan(out["s"][1])) and list(out["in_view"]) == [1.0, 0.0]

    class Law:  # a twist law that would fail on NaN features
        kind = "twist"

        def command(self, t, s, q, e1_initial=None):
            assert np.all(np.isfinite(s))
            return np.ones(6)

    law = VSLawBlock([Law(), Law()], cam.nf, 0.02)
    cmd = law.output(0.0, None, np.zeros((2, 7)), {"s": out["s"], "q": q}, {})
    assert list(cmd["twist"][0]) == [1.0] * 6 and np.all(np.isnan(cmd["twist"][1]))


# --- a batch whose every run diverged is not simulated further ---------------------------

_PERIOD = 0.004


class _Tripping:
    """A discrete PI (numpy only) whose integral turns NaN from sample ``trip`` on;
    counts its updates."""

    @staticmethod
    def block():
        from servocell.sim.block import Block

        class Tripping(Block):
            updates = 0

            def __init__(self):
                self._declare(
                    "pi", {"e": ()}, {"y": ()}, nz=2, period=_PERIOD, params={"trip": 1e9}
                )

            def output(self, t, x, z, u, p):
                return {"y": 2.0 * u["e"] + z[:, 0]}

            def update(self, t, x, z, u, p):
                type(self).updates += 1
                z = z.copy()
                z[:, 0] += _PERIOD * u["e"]
                z[:, 1] += 1.0
                z[z[:, 1] >= p["trip"], 0] = np.nan
                return z

        return Tripping()


@pytest.mark.parametrize("engine", ["numpy", "hybrid"])
def test_a_batch_whose_runs_all_diverged_stops_stepping(engine):
    import control as ct

    from servocell import sim

    def run(trips):
        pi = _Tripping.block()
        loop = sim.Diagram(
            [sim.Sum("+-", name="err"), pi, sim.LTI(ct.tf([1.0], [1.0, 1.0, 0.0]), name="plant")],
            [("err.y", "pi.e"), ("pi.y", "plant.u"), ("plant.y", "err.in1")],
            inputs={"r": "err.in0"},
            outputs={"y": "plant.y", "u": "pi.y"},
        )
        traj = sim.simulate(
            loop, 1.2, 1e-3, inputs={"r": 1.0}, params={"pi.trip": trips}, engine=engine
        )
        return traj, type(pi).updates

    dead, updates = run([10.0, 20.0])
    assert list(dead.stable) == [False, False]
    assert dead.diverged_at[1] == pytest.approx(19 * _PERIOD, abs=1e-12)
    # the updates up to the last divergence (t = 0 and 19 samples), none of the
    # remaining 280 samples of the 1.2 s horizon
    assert updates == 20
    # and the same records as when a live run keeps the batch stepping
    mixed, _ = run([10.0, 20.0, 1e9])
    for k in dead.outputs:
        np.testing.assert_array_equal(dead.outputs[k], mixed.outputs[k][:2])
    np.testing.assert_array_equal(dead.x, mixed.x[:2])
