"""The estimated cost of a sweep (integration steps x samples, memory of one chunk).

Per-step costs (``SweepScenario.step_cost_s``) were measured with
:func:`servocell.sweep.run_chunk` on one core of a shared 2-core machine:
camera adjustment 1.5e-7 s (minimal realization) to 4.7e-7 s (full) per sample and
step, tool manipulation 4e-6 s (compiled, its Youla design per sample included), the
IRB 4600 joint loop 1.4e-6 s (compiled Figure 10 diagram, warm build cache: 4
samples of 4000 steps took 0.060 s of CPU, 32 samples 0.218 s); the registry rounds
them up. A step of one ``simulate`` call costs about 2e-5 s (camera), 9e-6 s
(joint) and 2.5e-4 s (tool, warm build cache: 4 samples of 4000 steps took 0.85-1.1
s, 256 of 2000 steps 3.0-3.4 s) whatever the batch. Against measured chunks the
estimate is 1.1-3.4 times the time taken (tool, camera, joint;
``tests/sweep/test_config.py`` checks the tool and the joint loop within 5x, in
CPU time).
"""

from __future__ import annotations

from servocell.cost import Cost
from servocell.sweep.config import SweepConfig
from servocell.sweep.registry import get_scenario


def sweep_cost(cfg: SweepConfig, chunk_size: int, *, allow_xacro: bool = False) -> Cost:
    """Estimate a sweep's CPU time and the memory of its largest chunk.

    Per sample ``horizon_s / dt_s`` steps at the scenario's measured
    ``step_cost_s``, plus ``call_step_cost_s`` per step of each ``simulate`` call
    (one per chunk, or the scenario's ``simulate_calls``); a chunk records
    ``horizon_s / output_dt_s + 1`` points of ``record_bytes`` per sample (and the
    noise of a noisy camera). ``allow_xacro``: as for
    :meth:`~servocell.sweep.scenario.SweepScenario.bind` (a ``cell`` sweep prices its
    samples' cells).
    """
    scenario = get_scenario(cfg.scenario).bind(cfg, allow_xacro=allow_xacro)
    if scenario.cost is not None:  # the scenario estimates itself (cell: userrun.run_cost)
        return scenario.cost(cfg, chunk_size)
    s = scenario.parse_settings(cfg.settings)
    horizon, dt = getattr(s, "horizon_s", None), getattr(s, "dt_s", None)
    steps = horizon / dt if horizon is not None and dt else 1.0
    points = horizon / getattr(s, "output_dt_s", dt) + 1 if horizon is not None and dt else 1.0
    per_sample = points * scenario.record_bytes
    if getattr(s, "camera", None) == "averaging":
        per_sample += 8.0 * horizon * s.frame_rate_hz
    runs = cfg.runs  # a designed sweep's runs, N (k + 2) or N (k + 1)
    batch = min(chunk_size, runs)
    chunks = -(-runs // batch)
    calls = chunks if scenario.simulate_calls is None else scenario.simulate_calls(cfg, batch)
    drivers = f"{cfg.runs_text()} x {steps:.3g} steps (settings.horizon_s / dt_s)"
    if calls > chunks:
        drivers += f", in {calls:.3g} simulations"
    return Cost(
        steps=runs * steps,
        seconds=steps * (runs * scenario.step_cost_s + calls * scenario.call_step_cost_s),
        memory_bytes=batch * per_sample,
        drivers=drivers,
        memory_field="--chunk-size",
    )
