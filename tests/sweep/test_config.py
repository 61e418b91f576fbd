"""Sweep files: every error names the field, what was expected and what was given."""

from __future__ import annotations

import copy
import hashlib
import json

import pytest
from typer.testing import CliRunner

from servocell.cli import app
from servocell.errors import InputError
from servocell.sweep import load_sweep, parse_sweep
from sweep.conftest import SMALL


def _bad(**changes):
    data = copy.deepcopy(SMALL)
    for path, value in changes.items():
        node = data
        keys = path.split("__")
        for k in keys[:-1]:
            node = node.setdefault(k, {})
        if value is None:
            node.pop(keys[-1])
        else:
            node[keys[-1]] = value
    return data


@pytest.mark.parametrize(
    ("changes", "field", "fragment"),
    [
        ({"samples": 0}, "samples", "greater than or equal to 1"),
        ({"samples": None}, "samples", "required"),
        ({"seed": "x"}, "seed", "integer"),
        ({"parameters__zeta__std": 0.1}, "parameters.zeta.std", "no such field"),
        ({"parameters__d_deg__std": -1.0}, "parameters.d_deg.std", "greater than or equal"),
        ({"parameters__zeta__distribution": "beta"}, "parameters.zeta", "'normal'"),
        ({"parameters__phi_deg__low": 60.0}, "parameters.phi_deg", "low < high"),
        ({"parameters__phi_deg__high": 95.0}, "parameters.phi_deg", "domain (-90, 90)"),
        (
            {"parameters__wobble": {"distribution": "uniform", "low": 0, "high": 1}},
            "parameters.wobble",
            "a parameter of camera-adjustment",
        ),
        ({"parameters__zeta__values": []}, "parameters.zeta.values", "at least 1"),
        (
            {"parameters__wn_rad_s": {"distribution": "normal", "mean": 10.0, "std": 1.0}},
            "parameters.wn_rad_s",
            "truncate the normal",
        ),
        (
            {"parameters__frames": {"distribution": "normal", "mean": 4.0, "std": 1.0}},
            "parameters.frames.distribution",
            "whole-number",
        ),
        ({"metrics": ["final_error_m", "speed"]}, "metrics[1]", "names among"),
        ({"scenario": "fig99"}, "scenario", "one of camera-adjustment"),
        ({"settings__dt_s": -1.0}, "settings.dt_s", "greater than 0"),
        ({"settings__dt_s": 3e-4}, "settings.dt_s", "divides horizon_s"),
        # a subnormal step: the step count overflows (found by the hostile-input test)
        ({"settings__dt_s": 5e-324}, "settings.dt_s", "a step of at least"),
        ({"settings__camera": "pinhole"}, "settings.camera", "'ideal' or 'averaging'"),
        ({"settings__colour": 1}, "settings.colour", "no such field"),
        ({"nominal__frame_noise_m": 1e-6}, "settings.camera", "'averaging'"),
        ({"nominal__zeta": -1.0}, "nominal.zeta", "a value in (0, inf)"),
        # a name retired by the one-name rule: the message names its new name
        (
            {"parameters__frame_sigma_m": {"distribution": "uniform", "low": 0, "high": 1e-6}},
            "parameters.frame_sigma_m",
            "(renamed to frame_noise_m)",
        ),
        ({"nominal__frame_sigma_m": 1e-6}, "nominal.frame_sigma_m", "(renamed to frame_noise_m)"),
    ],
)
def test_errors_name_the_field(changes, field, fragment):
    with pytest.raises(InputError) as info:
        parse_sweep(_bad(**changes))
    err = info.value
    assert err.field == field
    assert fragment in str(err), str(err)
    assert str(err).startswith(f"{field}: expected ")


def test_examples_are_valid():
    from pathlib import Path

    files = sorted(Path(__file__).resolve().parents[2].glob("examples/*sweep*.toml"))
    assert files
    for f in files:
        assert load_sweep(f).samples >= 1


def test_cli_exits_2_with_the_field_and_writes_nothing(tmp_path):
    bad = tmp_path / "bad_sweep.toml"
    bad.write_text(
        'scenario = "camera-adjustment"\nsamples = 10\n'
        '[parameters.zeta]\ndistribution = "normal"\nmean = 1.0\nstd = -0.1\n'
    )
    out = tmp_path / "out"
    result = CliRunner().invoke(app, ["sweep", str(bad), "--out", str(out)])
    assert result.exit_code == 2
    text = result.output
    assert "parameters.zeta.std: expected" in text and "-0.1" in text
    assert "Traceback" not in text
    assert not out.exists()


def test_cli_rejects_bad_toml_and_missing_file(tmp_path):
    bad = tmp_path / "broken_sweep.toml"
    bad.write_text("samples = = 3\n")
    runner = CliRunner()
    r = runner.invoke(app, ["sweep", str(bad), "--out", str(tmp_path / "o")])
    assert r.exit_code == 2 and "SWEEP.toml: expected valid TOML" in r.output
    r = runner.invoke(app, ["sweep", str(tmp_path / "nope.toml"), "--out", str(tmp_path / "o")])
    assert r.exit_code == 2 and "SWEEP.toml: expected a readable TOML file" in r.output
    ok = tmp_path / "ok_sweep.toml"
    ok.write_text("samples = 4\n[settings]\nhorizon_s = 0.2\ndt_s = 1e-3\noutput_dt_s = 2e-3\n")
    r = runner.invoke(app, ["sweep", str(ok), "--out", str(tmp_path / "o"), "--workers", "0"])
    assert r.exit_code == 2 and "--workers: expected a whole number >= 1" in r.output
    assert not (tmp_path / "o").exists()


def test_cli_runs_a_sweep(tmp_path):
    ok = tmp_path / "tiny_sweep.toml"
    ok.write_text(
        "samples = 12\nseed = 3\n[settings]\nhorizon_s = 0.4\ndt_s = 1e-3\noutput_dt_s = 2e-3\n"
        '[parameters.phi_deg]\ndistribution = "uniform"\nlow = 5\nhigh = 30\n'
    )
    out = tmp_path / "o"
    r = CliRunner().invoke(
        app,
        ["sweep", str(ok), "--out", str(out), "--workers", "1", "--quiet", "--chunk-size", "5"],
    )
    assert r.exit_code == 0, r.output
    assert (out / "summary.json").exists() and (out / "tiny_sweep-distributions.png").exists()
    assert r.output == ""
    manifest = json.loads((out / "manifest.json").read_text())
    sweep = manifest["sweep"]
    assert sweep["scenario"] == "camera-adjustment" and sweep["seeds"] == {"seed": 3}
    assert sweep["config"]["sha256"] == hashlib.sha256(ok.read_bytes()).hexdigest()
    assert sweep["config_digest"] == load_sweep(ok).digest() and sweep["samples"] == 12
    assert "tiny_sweep-distributions.png" in sweep["figures"]
    assert sweep["parameters"]["phi_deg"]["unit"] == "deg"


# -- hostile values (issue 17) ----------------------------------------------------------


@pytest.mark.parametrize(
    ("changes", "field", "fragment"),
    [
        ({"parameters__d_deg__mean": float("inf")}, "parameters.d_deg.mean", "finite"),
        ({"parameters__phi_deg__low": float("nan")}, "parameters.phi_deg.low", "finite"),
        ({"parameters__zeta__values": [1.0, float("inf")]}, "parameters.zeta.values.1", "finite"),
        ({"nominal__wn_rad_s": float("inf")}, "nominal.wn_rad_s", "finite"),
        ({"settings__horizon_s": float("inf")}, "settings.horizon_s", "finite"),
        ({"samples": True}, "samples", "valid integer"),
        ({"samples": 7.0}, "samples", "valid integer"),
        ({"seed": "7"}, "seed", "valid integer"),
        ({"parameters__d_deg__std": True}, "parameters.d_deg.std", "valid number"),
        ({"settings__dt_s": "0.001"}, "settings.dt_s", "valid number"),
        ({"name": "n" * 300}, "name", "at most 100"),
        ({"nominal__zeta": 1.0}, "nominal.zeta", "not also swept"),
    ],
)
def test_hostile_values_are_refused_naming_the_field(changes, field, fragment):
    with pytest.raises(InputError) as info:
        parse_sweep(_bad(**changes))
    assert info.value.field == field, str(info.value)
    assert fragment in str(info.value), str(info.value)


@pytest.mark.parametrize("scenario", ["tool-manipulation", "fig11-mismatch"])
@pytest.mark.parametrize(
    ("settings", "field"),
    [({"dt_s": 3e-4}, "settings.dt_s"), ({"output_dt_s": 7e-4}, "settings.output_dt_s")],
)
def test_every_scenario_checks_its_time_grid(scenario, settings, field):
    data = {"scenario": scenario, "samples": 4, "settings": settings}
    with pytest.raises(InputError) as info:
        parse_sweep(data)
    assert info.value.field == field, str(info.value)


def test_joint_sweep_checks_joint_limits_and_tool_sweep_the_tool_length():
    with pytest.raises(InputError, match=r"^settings.q_target_deg: expected angles inside"):
        parse_sweep(
            {"scenario": "fig11-mismatch", "samples": 2,
             "settings": {"q_target_deg": [1e6, 0, 0, 0, 0, 0]}}
        )  # fmt: skip
    with pytest.raises(InputError, match=r"^settings.L_t_m: expected a tool shorter"):
        parse_sweep({"scenario": "tool-manipulation", "samples": 2, "settings": {"L_t_m": 2.0}})
    with pytest.raises(InputError, match=r"^parameters.mass_factor: expected a distribution"):
        parse_sweep(
            {"scenario": "fig11-mismatch", "samples": 2,
             "parameters": {"mass_factor": {"distribution": "samples", "values": [1e24]}}}
        )  # fmt: skip


def test_a_retired_settings_name_is_refused_naming_its_new_name():
    with pytest.raises(InputError) as info:
        parse_sweep({"scenario": "fig11-mismatch", "samples": 2, "settings": {"tau_s": 0.01}})
    assert info.value.field == "settings.tau_s"
    assert str(info.value).startswith(
        "settings.tau_s: expected no such field (renamed to tau_in_s)"
    )


def test_a_huge_sweep_is_refused_with_its_estimate_unless_the_cap_is_raised(tmp_path):
    from servocell.sweep.cost import sweep_cost

    path = tmp_path / "big.toml"
    path.write_text(
        'scenario = "camera-adjustment"\nsamples = 100000000\n'
        '[parameters.zeta]\ndistribution = "uniform"\nlow = 0.5\nhigh = 2.0\n'
    )
    result = CliRunner().invoke(app, ["sweep", str(path), "--out", str(tmp_path / "o")])
    assert result.exit_code == 2, result.output
    text = " ".join(result.output.split())
    assert "--max-hours: expected a run estimated within the cap of 2 h" in text
    assert "samples = 100000000" in text and "Traceback" not in text
    assert not (tmp_path / "o").exists()
    cost = sweep_cost(load_sweep(path), 4096)
    assert 20 < cost.seconds / 3600 < 100  # about the 60 h the issue measured
    # a raised cap is accepted (checked without running it)
    from servocell.cost import check_cost

    check_cost(cost, max_hours=100.0)


@pytest.mark.parametrize(
    ("scenario", "settings", "parameters"),
    [
        # one simulation
        ("tool-manipulation", {"horizon_s": 0.5},
         {"zeta": {"distribution": "uniform", "low": 0.5, "high": 2.0}}),
        # per run too
        ("tool-manipulation", {"horizon_s": 0.5},
         {"q_v_deg": {"distribution": "uniform", "low": -70.0, "high": -60.0}}),
        # the compiled Figure 10 diagram, each run's link masses
        ("fig11-mismatch", {},
         {"mass_factor": {"distribution": "uniform", "low": 0.8, "high": 1.2}}),
    ],
    ids=["tool-batched", "tool-geometry-per-sample", "joint"],
)  # fmt: skip
def test_the_sweep_estimate_is_within_a_factor_of_a_few(scenario, settings, parameters):
    import time

    from servocell.sweep import run_chunk
    from servocell.sweep.cost import sweep_cost

    cfg = parse_sweep({"scenario": scenario, "samples": 4, "settings": settings,
                       "parameters": parameters})  # fmt: skip
    run_chunk(cfg.model_dump_json(), 0, 4)  # imports and the build cache out of the timing
    # this process's CPU time: what the estimate is of, and not inflated by whatever else
    # the machine runs meanwhile (another test worker: wall time was 6x the estimate)
    t0 = time.process_time()
    run_chunk(cfg.model_dump_json(), 0, 4)
    measured = time.process_time() - t0
    estimate = sweep_cost(cfg, 4).seconds
    assert 0.2 < estimate / measured < 5.0, (estimate, measured)
