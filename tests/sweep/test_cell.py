"""The ``cell`` sweep: any cell field by its dotted file path, one stage per sample.

The reference for each sample is the same cell built independently (the base file
loaded, the sampled values set with ``Cell.replace``) and run through userrun's
runner; the sweep must give exactly its numbers.
"""

from __future__ import annotations

import numpy as np
import pytest

from servocell.config import load_cell
from servocell.errors import InputError
from servocell.sweep.config import parse_sweep
from servocell.sweep.runner import load_results, run_sweep
from servocell.userrun import scenarios_for

# a camera adjustment of two runs (one damping + the feedback-linearized one) over
# 0.2 s, a two-damping sweep and one noise run: about 0.6 s a sample
TINY_CELL = """
name = "tiny"
seed = 5
stages = ["camera_adjustment"]
[camera]
principal_point_px = [640.0, 512.0]
[camera_adjustment]
zetas = [1.0]
zeta_sweep = [0.7, 1.0]
horizon_s = 0.2
noise_study_frames = [1]
"""

METRICS = [
    "runs.0.final_error_m",
    "runs.1.overshoot_pct",
    "noise_runs.0.steady_std_m",
    "noise_runs.0.frame_noise_m",
]


@pytest.fixture
def tiny_cell(tmp_path):
    path = tmp_path / "tiny.toml"
    path.write_text(TINY_CELL)
    return path


def _sweep(cell_path, **extra):
    data = {
        "name": "cell-sweep",
        "scenario": "cell",
        "samples": 6,
        "seed": 3,
        "metrics": METRICS,
        "settings": {"cell": str(cell_path), "stage": "camera_adjustment"},
        "parameters": {
            "camera.frame_noise_m": {"distribution": "uniform", "low": 5e-7, "high": 4e-6},
            "control.wn_rad_s": {"distribution": "uniform", "low": 6.0, "high": 14.0},
        },
    }
    data.update(extra)
    return parse_sweep(data)


def _direct(cell):
    (scenario,) = scenarios_for(cell)
    m = scenario.run(scenario.params).metrics
    noise = m["noise_runs"][0]
    runs = m["runs"]
    return [
        runs[0]["final_error_m"],
        runs[1]["overshoot_pct"],
        noise["steady_std_m"],
        noise["frame_noise_m"],
    ]


def test_cell_sweep_matches_direct_runs_and_writes_report(tiny_cell, tmp_path):
    settings = {"cell": str(tiny_cell), "stage": "camera_adjustment", "seed_per_sample": False}
    cfg = _sweep(tiny_cell, settings=settings)
    out = tmp_path / "out"
    report = run_sweep(cfg, out, workers=1, chunk_size=4)
    assert report.failed_chunks == [] and report.summary["completed"] == 6
    res = load_results(out)
    noise, wn = res["camera.frame_noise_m"], res["control.wn_rad_s"]
    assert np.all((noise >= 5e-7) & (noise < 4e-6)) and np.all((wn >= 6) & (wn < 14))
    assert len(set(noise)) == 6
    base = load_cell(tiny_cell)
    for i in range(6):
        cell = base.replace(**{"camera.frame_noise_m": noise[i], "control.wn_rad_s": wn[i]})
        got = [res[m][i] for m in METRICS]
        assert got == _direct(cell)  # exact: the same cell through the same runner
    # the sampled camera noise is the one the stage's noise study used
    assert np.array_equal(res["noise_runs.0.frame_noise_m"], noise)
    from servocell.report import write_report

    page = write_report(out)
    assert page.is_file() and "camera.frame_noise_m" in page.read_text()


def test_refused_sample_fails_alone_with_its_message(tiny_cell, tmp_path):
    cfg = _sweep(
        tiny_cell,
        samples=2,
        metrics=["runs.0.final_error_m"],
        parameters={
            "camera.principal_point_px.0": {
                "distribution": "samples",
                "values": [600.0, 5000.0],  # 5000 px is outside the 1280 px wide image
                "pick": "cycle",
            }
        },
    )
    out = tmp_path / "out"
    report = run_sweep(cfg, out, workers=1, retries=0)
    assert [(f["start"], f["stop"]) for f in report.failed_chunks] == [(1, 2)]
    assert "camera.principal_point_px" in report.failed_chunks[0]["error"]
    res = load_results(out)
    assert list(res["sample"]) == [0] and res["camera.principal_point_px.0"][0] == 600.0
    ref = load_cell(tiny_cell).replace(**{"camera.principal_point_px": (600.0, 512.0)})
    assert res["runs.0.final_error_m"][0] == _direct(ref)[0]
    # an edited base cell is another sweep: --resume refuses to mix their samples
    tiny_cell.write_text(TINY_CELL.replace("horizon_s = 0.2", "horizon_s = 0.3"))
    with pytest.raises(InputError) as err:
        run_sweep(cfg, out, workers=1, resume=True)
    assert err.value.field == "--resume"


def test_unknown_metric_is_refused_after_one_run_of_the_base_cell(
    tiny_cell, tmp_path, monkeypatch
):
    from servocell.sweep import cell as cell_sweep

    runs = []
    real = cell_sweep.run_sample
    monkeypatch.setattr(cell_sweep, "run_sample", lambda c: runs.append(c) or real(c))
    cfg = _sweep(tiny_cell, samples=3, seed=11, metrics=["runs.0.final_eror_m"])
    with pytest.raises(InputError, match=r"close matches: runs\.0\.final_error_m") as err:
        run_sweep(cfg, tmp_path / "out", workers=1, chunk_size=1, retries=0)
    assert err.value.field == "metrics[0]"
    assert len(runs) == 1  # the base cell, before any sample
    assert not (tmp_path / "out" / "index.json").exists()


def test_seed_per_sample_draws_distinct_seeds(tiny_cell):
    from servocell.sweep.cell import sample_cells

    cfg = _sweep(tiny_cell)  # seed_per_sample defaults to true
    cells = sample_cells(cfg, [0, 1, 2])
    assert len({c.seed for c in cells}) == 3
    assert [c.seed for c in sample_cells(cfg, [2, 0])] == [cells[2].seed, cells[0].seed]


@pytest.mark.parametrize(
    ("path", "value", "where", "si"),
    [
        ("tool_robot.markers_m.2.1", 0.05, lambda c: c.tool_robot.markers_m[2][1], 0.05),
        ("tool_robot.base_xyz_m.0", 2.4, lambda c: c.tool_robot.base_xyz_m[0], 2.4),
        ("hand_eye.error_mm", 0.5, lambda c: c.hand_eye.error_m, 0.5e-3),
        ("camera_adjustment.phi_deg", 30.0, lambda c: c.camera_adjustment.phi_rad, np.pi / 6),
        ("disturbances.link_mass_error", 0.3, lambda c: c.disturbances.link_mass_error, 0.3),
        ("camera.resolution_px.0", 1600.0, lambda c: c.camera.resolution_px[0], 1600),
    ],
)
def test_fields_and_elements_reach_the_cell_in_si(tiny_cell, path, value, where, si):
    from servocell.sweep.cell import sample_cells

    cfg = _sweep(tiny_cell, parameters={path: {"distribution": "samples", "values": [value]}})
    (cell,) = sample_cells(cfg, [0])
    assert where(cell) == pytest.approx(si, rel=1e-12)
    assert type(where(cell)) is type(si)  # whole-number fields stay integers
    others = load_cell(tiny_cell)
    assert cell.tool_robot.markers_m[0] == others.tool_robot.markers_m[0]  # the rest unchanged


@pytest.mark.parametrize(
    ("path", "expected"),
    [
        ("camera.frame_noize_m", "close matches: camera.frame_noise_m"),
        ("camera.frame_noise_mm", "close matches: camera.frame_noise_m"),
        ("tool_robot.base_xyz_m", "one element of the vector tool_robot.base_xyz_m"),
        ("tool_robot.base_xyz_m.3", "an index 0..2"),
        ("tool_robot.model", "a numeric field"),
    ],
)
def test_bad_paths_refused(tiny_cell, path, expected):
    dist = {"distribution": "uniform", "low": 1.0, "high": 2.0}
    with pytest.raises(InputError) as err:
        _sweep(tiny_cell, parameters={path: dist})
    assert err.value.field == f"parameters.{path}"
    assert expected in str(err.value)


def test_ranges_stage_and_cell_file_checked_up_front(tiny_cell, tmp_path):
    below = {"distribution": "uniform", "low": -1e-6, "high": 1e-6}
    with pytest.raises(InputError) as err:
        _sweep(tiny_cell, parameters={"camera.frame_noise_m": below})
    assert err.value.field == "parameters.camera.frame_noise_m" and "domain" in str(err.value)
    with pytest.raises(InputError) as err:
        _sweep(tiny_cell, nominal={"camera.frame_nois_m": 1e-6})
    assert err.value.field == "nominal.camera.frame_nois_m"
    with pytest.raises(InputError) as err:
        _sweep(tiny_cell, settings={"cell": str(tiny_cell), "stage": "camera"})
    assert err.value.field == "settings.stage"
    with pytest.raises(InputError) as err:
        _sweep(tiny_cell, settings={"cell": str(tmp_path / "none.toml"), "stage": "pipeline"})
    assert err.value.field == "settings.cell"


def test_cost_cap_applies(tiny_cell, tmp_path):
    cfg = _sweep(tiny_cell, samples=100_000)
    with pytest.raises(InputError) as err:
        run_sweep(cfg, tmp_path / "out", workers=1, max_hours=0.01)
    assert err.value.field == "--max-hours"
    assert not (tmp_path / "out").exists()
