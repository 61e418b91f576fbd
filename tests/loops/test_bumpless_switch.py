"""The bumpless switch from a model estimate to the measurement, against its closed form."""

import numpy as np
import pytest

from servocell import sim
from servocell.errors import InputError
from servocell.loops.bumpless_switch import BumplessSwitch

DT = 2e-4


def _run(switch, engine):
    d = sim.Diagram(
        [switch],
        inputs={k: f"switch.{k}" for k in ("u", "estimate", "in_view")},
        outputs={k: f"switch.{k}" for k in ("y", "m", "w")},
    )
    # the feature comes into view at 0.1 s and leaves it at 0.3 s
    return sim.simulate(
        d,
        0.4,
        DT,
        inputs={
            "u": 2.0,
            "estimate": lambda t: np.full(1, 1.0 + t),
            "in_view": lambda t: np.full(1, float(0.1 <= t < 0.3)),
        },
        engine=engine,
    )


@pytest.mark.parametrize("engine", ["numpy", "compiled"])
def test_the_weight_ramps_in_view_and_falls_out_of_view(engine):
    blend, fall = 0.05, 1e-3
    traj = _run(BumplessSwitch(blend, 0.0, fall_time=fall), engine)
    w, y, m = (traj.outputs[k][0] for k in ("w", "y", "m"))
    t = traj.t
    seen = (t >= 0.1) & (t < 0.3)
    # w: 0, a ramp of slope 1/blend from 0.1 s clipped at 1, then exp(-(t - 0.3)/fall)
    want = np.where(t < 0.1, 0.0, np.clip((t - 0.1) / blend, 0.0, 1.0))
    # RK4's last stage sees the flag one step early: measured 1/6 of a step's ramp
    ramp = t < 0.3
    np.testing.assert_allclose(w[ramp], want[ramp], rtol=0, atol=0.17 * DT / blend)
    after = t >= 0.3 + 2 * DT
    w_end = np.exp(-(t[after] - 0.3) / fall)
    # the same early stage, then RK4 at dt = fall / 5: measured 0.11 of dt / fall
    np.testing.assert_allclose(w[after], w_end, rtol=0, atol=0.15 * DT / fall)
    estimate = 1.0 + t
    np.testing.assert_allclose(m, np.where(seen, 2.0, estimate), atol=1e-15)
    # y blends the measurement in: continuous where the flag switches on
    np.testing.assert_allclose(y, w * m + (1 - w) * estimate, atol=1e-15)
    k = int(np.argmax(seen))
    assert abs(y[k] - y[k - 1]) < 5 * DT / blend * abs(2.0 - estimate[k])
    assert np.max(np.abs(np.diff(y[seen]))) < 5 * DT / blend


def test_a_feature_in_view_from_the_start_is_measured_from_the_start():
    traj = _run(BumplessSwitch(0.05, 1.0), "numpy")
    # w0 = 1 and out of view for the first 0.1 s: the weight falls, y is the estimate
    np.testing.assert_allclose(traj.outputs["y"][0, traj.t < 0.1], 1.0 + traj.t[traj.t < 0.1])
    assert traj.outputs["w"][0, 0] == 1.0


def test_bad_arguments_name_the_field():
    with pytest.raises(InputError, match=r"switch\.blend_time"):
        BumplessSwitch(0.0)
    with pytest.raises(InputError, match=r"switch\.w0"):
        BumplessSwitch(0.05, 1.5)
    with pytest.raises(InputError, match=r"switch\.fall_time"):
        BumplessSwitch(0.05, fall_time=-1.0)
    with pytest.raises(InputError, match="one value or 3"):
        BumplessSwitch([0.05, 0.05], [0.0, 0.0, 1.0])


def test_the_sampled_weight_is_the_switch_read_at_each_frame():
    # the per-frame law of the pipeline's sensor path against the continuous switch
    # sampled at 20 ms frames: the same ramp (k frames in view: k * period / blend),
    # 0 out of view (the continuous weight is exp(-20) ~ 2e-9 a frame after leaving)
    import casadi as ca

    from servocell.loops.bumpless_switch import sampled_weight

    period, blend = 0.02, 0.05
    traj = _run(BumplessSwitch(blend, 0.0, fall_time=1e-3), "numpy")
    frames = np.arange(0.0, 0.4, period)
    seen = (frames >= 0.1 - 1e-12) & (frames < 0.3 - 1e-12)
    w, count, got = 0.0, 0.0, []
    for visible in seen:
        w = sampled_weight(w, count, bool(visible), period / blend)
        count = count + 1.0 if visible else 0.0
        got.append(w)
    idx = np.round(frames / DT).astype(int)
    cont = traj.outputs["w"][0, idx]
    # the frame that loses the feature: the sampled weight drops at once, the
    # continuous one has dropped a frame later
    lost = int(np.argmax(frames >= 0.3 - 1e-12))
    assert got[lost] == 0.0 and cont[lost + 1] < 1e-8
    keep = np.arange(len(frames)) != lost
    # elsewhere RK4's early look at the flag (see above): measured 1/6 of a step's ramp
    np.testing.assert_allclose(np.array(got)[keep], cont[keep], rtol=0, atol=0.17 * DT / blend)
    assert max(got) == 1.0 and got[int(np.argmax(seen))] == 0.0
    # the symbolic form is the same function
    a, c, v = ca.SX.sym("w"), ca.SX.sym("c"), ca.SX.sym("v")
    f = ca.Function("w", [a, c, v], [sampled_weight(a, c, v, 0.4, symbolic=True)])
    for args in [(0.3, 0.0, 1.0), (0.3, 2.0, 1.0), (0.9, 2.0, 1.0), (0.5, 2.0, 0.0)]:
        assert float(f(*args)) == sampled_weight(*args[:2], bool(args[2]), 0.4)
