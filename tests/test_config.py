"""User configurations: schema, clear errors, fuzzing, and the examples end to end."""

import hashlib
import json
import math
import string
import tomllib
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from servocell.cli import app
from servocell.config import STAGES, ConfigError, load_config, parse_config

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
runner = CliRunner()


@pytest.mark.parametrize("name", ["paper_cell.toml", "fast_noisy_camera.toml"])
def test_examples_run_end_to_end(name, tmp_path):
    cfg = load_config(EXAMPLES / name)
    result = runner.invoke(app, ["run", str(EXAMPLES / name), "--out", str(tmp_path), "--quiet"])
    assert result.exit_code == 0, result.output
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert set(metrics) == {f"{cfg.name}-{s.replace('_', '-')}" for s in cfg.stages}
    for sid, entry in metrics.items():
        if sid.endswith("-pipeline"):  # not a time response: stage figures instead of runs
            assert entry["stage3_tool_position_error_m"] >= 0.0
        else:
            assert entry["runs"] and all("stable" in r for r in entry["runs"])
    assert (tmp_path / "report.html").exists()
    assert all(p.stat().st_size > 1000 for p in tmp_path.glob("*.png"))
    # the folder describes itself: every stage, from this file (by its hash), no ledger
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    digest = hashlib.sha256((EXAMPLES / name).read_bytes()).hexdigest()
    assert list(manifest["scenarios"]) == list(metrics)
    for entry in manifest["scenarios"].values():
        assert entry["source"] == "config" and entry["config"]["sha256"] == digest
        assert entry["seeds"] == {"seed": cfg.seed} and entry["title"].startswith(cfg.name)
        assert all((tmp_path / f).is_file() for f in entry["figures"]) and entry["figures"]
    page = (tmp_path / "report.html").read_text()
    assert 'id="claims"' not in page and digest[:12] in page


def test_the_camera_setting_reaches_the_simulation(tmp_path):
    """A changed field changes the result: fu enters the camera model."""
    base = {
        "stages": ["camera_adjustment"],
        "camera_adjustment": {"zetas": [1.0], "zeta_sweep": [1.0]},
    }
    from servocell.userrun import scenarios_for

    (a,) = scenarios_for(parse_config(base))
    (b,) = scenarios_for(parse_config({**base, "camera": {"fu_m": 4e-3}}))
    import matplotlib.pyplot as plt

    ra, rbr = a(), b()
    plt.close("all")  # the scenarios' figures are not needed here
    ua = ra.metrics["runs"][0]["final_error_m"]
    rb = rbr.metrics["runs"][0]
    assert a.params["fu_m"] == 2.8e-3 and b.params["fu_m"] == 4e-3
    assert rb["stable"] and ua != rb["final_error_m"]


@pytest.mark.parametrize(
    ("text", "field"),
    [
        ('stages = ["joint_loop"]\n[camera]\nfu_m = -1.0\n', "camera.fu_m"),
        ('stages = ["teleport"]\n', "stages.0"),
        ("seed = 1\n", "stages"),
        ('stages = ["joint_loop"]\ncolour = "red"\n', "colour"),
        ('stages = ["tool_manipulation"]\n[tool_manipulation]\nL_t_m = 3.0\n', "L_t_m"),
        (
            'stages = ["joint_loop"]\n[joint_loop]\nq_target_deg = [1, 2]\n',
            "joint_loop.q_target_deg",
        ),
        ("stages = [\n", "CONFIG"),
    ],
)
def test_invalid_fields_exit_2_name_the_field_and_write_nothing(text, field, tmp_path):
    path = tmp_path / "cell.toml"
    path.write_text(text)
    out = tmp_path / "out"
    result = runner.invoke(app, ["run", str(path), "--out", str(out)])
    assert result.exit_code == 2
    assert field in result.output and "expected" in result.output and "got" in result.output
    assert "Traceback" not in result.output
    assert not out.exists()


def test_schema_prints_json_with_every_section():
    from servocell.cell import SECTIONS

    result = runner.invoke(app, ["schema", "--json"])
    assert result.exit_code == 0
    schema = json.loads(result.output)
    assert set(schema["properties"]) == {"name", "seed", "stages", *SECTIONS}


json_values = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(-(10**20), 10**20)
    | st.floats(allow_nan=True, allow_infinity=True)
    | st.text(max_size=12),
    lambda children: (
        st.lists(children, max_size=4) | st.dictionaries(st.text(max_size=8), children, max_size=4)
    ),
    max_leaves=12,
)
field_names = st.sampled_from(
    [
        "stages",
        "seed",
        "name",
        "camera",
        "joint_loop",
        "camera_adjustment",
        "tool_manipulation",
        "fu_m",
        "zetas",
        "x",
    ]
)
configs = st.dictionaries(field_names, json_values, max_size=6) | st.fixed_dictionaries(
    {
        "stages": st.lists(st.sampled_from(["joint_loop", "tool_manipulation", "y"]), max_size=3),
        "camera": st.dictionaries(
            st.sampled_from(["fu_m", "angle_of_view_deg", "frame_rate_hz", "resolution_px", "z"]),
            json_values,
            max_size=4,
        ),
        "tool_manipulation": st.dictionaries(
            st.sampled_from(["L_m", "L_t_m", "zetas", "controllers"]), json_values, max_size=3
        ),
    }
)


@settings(max_examples=3000, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(configs)
def test_loader_fuzz_raises_only_config_errors(data):
    try:
        cfg = parse_config(data)
    except ConfigError as exc:
        assert ": expected " in str(exc) and ", got " in str(exc)
    else:
        assert cfg.stages


@settings(max_examples=500, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.text(alphabet=string.printable, max_size=200))
def test_toml_text_fuzz(text):
    import tempfile

    with tempfile.NamedTemporaryFile("w", suffix=".toml", delete=False) as fh:
        fh.write(text)
    try:
        cfg = load_config(fh.name)
    except ConfigError as exc:  # anything else (a traceback) fails the test
        assert ": expected " in str(exc)
    else:
        assert cfg.stages
    finally:
        Path(fh.name).unlink()


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    argv=st.lists(
        st.sampled_from(
            [
                "run",
                "schema",
                "sweep",
                "report",
                "--out",
                "--quiet",
                "--bogus",
                "x.toml",
                "",
                "-",
                "--",
            ]
        )
        | st.text(alphabet=string.ascii_letters + "-_./", max_size=10),
        max_size=5,
    )
)
def test_cli_argument_fuzz_never_tracebacks(argv, tmp_path_factory):
    if argv[:1] == ["reproduce"]:
        return
    import os

    cwd, here = tmp_path_factory.mktemp("fuzz"), os.getcwd()
    os.chdir(cwd)  # relative paths in argv land in a scratch folder
    try:
        result = runner.invoke(app, argv)
    finally:
        os.chdir(here)
    assert result.exit_code in (0, 2), (argv, result.output)
    assert result.exception is None or isinstance(result.exception, SystemExit), (
        argv,
        repr(result.exception),
    )


def test_every_stage_dispatches_with_the_configured_parameters(monkeypatch):
    from servocell import userrun
    from servocell.scenarios import (
        camera_adjustment,
        iso9283,
        joint_loop_robot,
        pipeline,
        tool_manipulation,
        vs_6dof,
    )
    from servocell.scenarios.registry import ScenarioResult

    seen = {}

    def fake(stage):
        def run(p, *rest, scene=None, replay=False, figures=True, **titles):
            seen[stage] = p.as_record() if hasattr(p, "as_record") else dict(p)
            seen[stage + "_scene"] = scene if scene is not None else (rest[0] if rest else None)
            seen[stage + "_replay"] = replay
            seen[stage + "_figures"] = figures
            return ScenarioResult({"ok": True})

        return run

    monkeypatch.setattr(joint_loop_robot, "run_joint_loop", fake("joint_loop"))
    monkeypatch.setattr(pipeline, "run_on", fake("pipeline"))
    monkeypatch.setattr(iso9283, "run_on", fake("iso9283"))
    monkeypatch.setattr(camera_adjustment, "run_case", fake("camera_adjustment"))
    monkeypatch.setattr(tool_manipulation, "run_tool", fake("tool_manipulation"))
    monkeypatch.setattr(vs_6dof, "compare_laws", fake("vs_6dof"))
    cfg = parse_config(
        {
            "stages": list(STAGES),
            "vs_6dof": {"stage3_offset_mm": [10.0, 0.0, -5.0]},
            "seed": 5,
            "control": {"tau_in_s": 0.02, "wn_rad_s": 12.0},
            "camera": {"fu_m": 3e-3, "frames_averaged": 8, "frame_rate_hz": 30.0},
            "tool_manipulation": {"q_v_deg": -30.0},
            "stereo": {"baseline_m": 0.2},
            "goals": {"iso_ap_mm": 0.2},
        }
    )
    for sc in userrun.scenarios_for(cfg):
        assert sc().metrics == {"ok": True}
    assert seen["joint_loop"]["tau_in_s"] == 0.02 and seen["joint_loop"]["model"] == "irb4600"
    assert seen["camera_adjustment"]["fu_m"] == 3e-3 and seen["camera_adjustment"]["seed"] == 5
    assert seen["camera_adjustment"]["tau_in_s"] == 0.02
    assert seen["camera_adjustment"]["frame_rate_hz"] == 30.0
    assert seen["tool_manipulation"]["q_v_rad"] == pytest.approx(math.radians(-30.0), rel=1e-15)
    assert seen["tool_manipulation"]["wn_rad_s"] == 12.0
    assert seen["vs_6dof"]["frames_averaged"] == 8 and seen["vs_6dof"]["seed"] == 5
    assert seen["vs_6dof"]["stage3_offset_m"] == list(cfg.vs_6dof.stage3_offset_m)
    assert cfg.vs_6dof.stage3_offset_m == pytest.approx((0.01, 0.0, -0.005))
    assert seen["iso9283"]["iso_ap_m"] == cfg.goals.iso_ap_m == pytest.approx(2e-4)
    # the 6-DOF stages run on the cell's scene: its camera, rig, loop and frame rate,
    # recording their 3-D replay
    assert seen["pipeline_figures"] is True  # a user's run draws them (a sweep's does not)
    for stage in ("pipeline", "vs_6dof", "iso9283"):
        assert seen[stage + "_replay"] is True
        scene = seen[stage + "_scene"]
        assert scene.stereo.baseline == 0.2 and scene.cell.camera.frame_rate_hz == 30.0
        assert scene.cell.control.tau_in_s == 0.02 and scene.cell.control.wn_rad_s == 12.0
        assert scene.stereo.camera.fu == pytest.approx(3e-3 / scene.stereo.camera.pixel_pitch)


def test_the_vs_6dof_stage_runs_and_refuses_bad_fields(tmp_path):
    cfg = tmp_path / "vs.toml"
    cfg.write_text('name = "vs"\nstages = ["vs_6dof"]\n[vs_6dof]\nhorizon_s = 0.5\n')
    result = runner.invoke(app, ["run", str(cfg), "--out", str(tmp_path / "out")])
    assert result.exit_code == 0, result.output
    metrics = json.loads((tmp_path / "out" / "metrics.json").read_text())["vs-vs-6dof"]
    assert metrics["horizon_s"] == 0.5 and len(metrics["runs"]) > 10
    for text, field in (
        ("[vs_6dof]\nhorizon_s = 0.505\n", "vs_6dof.horizon_s"),
        ("[camera]\nframes_averaged = 4.0\n", "camera.frames_averaged"),
        ("[vs_6dof]\nstage2_offset_mm = [1.0, 2.0]\n", "vs_6dof.stage2_offset_mm"),
        ("[vs_6dof]\nstage3_rotation_deg = [0.0, 0.0, 200.0]\n", "vs_6dof.stage3_rotation_deg"),
    ):
        bad = tmp_path / "bad.toml"
        bad.write_text('name = "vs"\nstages = ["vs_6dof"]\n' + text)
        r = runner.invoke(app, ["run", str(bad), "--out", str(tmp_path / "bad")])
        assert r.exit_code == 2 and field in " ".join(r.output.split()), (text, r.output)
        assert not (tmp_path / "bad").exists()


# -- strict types, ranges, cross-field checks (issue 17) ------------------------------


@pytest.mark.parametrize(
    ("text", "field", "fragment"),
    [
        ("[camera]\nframe_noise_m = true\n", "camera.frame_noise_m", "valid number"),
        ('[camera]\nfu_m = "0.0028"\n', "camera.fu_m", "valid number"),
        ("seed = 7.0\n", "seed", "valid integer"),
        ("seed = true\n", "seed", "valid integer"),
        ("[camera]\nresolution_px = [1280.0, 4]\n", "camera.resolution_px.0", "integer"),
        ("[camera]\nfu_m = 1e308\n", "camera.fu_m", "less than or equal to 1"),
        ("[camera]\nfu_m = 1e30\n", "camera.fu_m", "less than or equal to 1"),
        ("[camera]\nfu_m = inf\n", "camera.fu_m", "finite"),
        ("[control]\nwn_rad_s = 1e308\n", "control.wn_rad_s", "less than or equal to 1000"),
        ("[goals]\nfeature_threshold_px = 1e-9\n", "goals.feature_threshold_px", "0.001"),
        ("[pipeline]\nframe_rate_hz = 50.0\n", "pipeline.frame_rate_hz", "no such field"),
        ("[camera]\nframe_rate_hz = 1e9\n", "camera.frame_rate_hz", "2000"),
        ("[tool_manipulation]\nL_t_m = 3.0\n", "tool_manipulation.L_t_m", "shorter than L_m"),
        (
            "[control]\ntau_in_s = 0.5\n[camera_adjustment]\ntau_out_s = 0.2\n",
            "camera_adjustment.tau_out_s",
            "slower than the inner one",
        ),
        (
            "[camera]\npixel_pitch_m = 5e-6\nangle_of_view_deg = 90.0\n",
            "camera.angle_of_view_deg",
            "unset when camera.pixel_pitch_m is set",
        ),
        (
            "[camera]\nprincipal_point_px = [2000.0, 10.0]\n",
            "camera.principal_point_px",
            "inside the 1280 x 1024 image",
        ),
        (
            "[reference]\npoints_m = [[0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0]]\n",
            "reference.points_m",
            "not on one line",
        ),
        ("[vs_6dof]\nhorizon_s = 0.505\n", "vs_6dof.horizon_s", "multiple of 0.01"),
    ],
)
def test_lax_and_meaningless_values_are_refused_naming_the_field(text, field, fragment):
    data = tomllib.loads('stages = ["joint_loop"]\n' + text)
    with pytest.raises(ConfigError) as info:
        parse_config(data)
    assert info.value.field == field, str(info.value)
    assert fragment in str(info.value), str(info.value)


def test_a_bom_at_the_start_of_a_config_is_accepted(tmp_path):
    path = tmp_path / "c.toml"
    path.write_bytes('\ufeffstages = ["joint_loop"]\n'.encode())
    assert load_config(path).stages == ("joint_loop",)


@pytest.mark.parametrize(
    ("data", "field", "moved"),
    [
        ({"tool": {"L_m": 1.0}}, "tool", "tool_manipulation"),
        ({"pipeline": {"baseline_m": 0.2}}, "pipeline.baseline_m", "stereo.baseline_m"),
        ({"joint_loop": {"robot": "ur5"}}, "joint_loop.robot", "tool_robot.model"),
    ],
)
def test_a_key_of_the_old_layout_says_where_it_moved(data, field, moved):
    from servocell.config.file import MOVED

    with pytest.raises(ConfigError) as info:
        parse_config({"stages": ["pipeline"], **data})
    assert info.value.field == field and f"it moved to {moved}" in str(info.value)
    # every new place exists in the schema
    from servocell.config.fields import fields

    paths = {f.path for f in fields()} | {f.path.split(".")[0] for f in fields()}
    for target in MOVED.values():
        for part in target.split(" and "):
            assert part in paths, part
