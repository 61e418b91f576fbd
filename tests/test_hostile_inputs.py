"""Property-based hostile inputs for `servocell run` and `servocell sweep` (issue 17).

Every field of the run configuration and of each sweep scenario is taken from the
pydantic models (the schema) and given hostile values: extremes, non-finite numbers,
wrong types (`true`, "7", 7.0), huge lists and strings. Each input must either be
refused with an :class:`InputError` naming a field of the section it broke (or the
cost cap, ``--max-hours``), exit 2 through the CLI, or be accepted with an estimated
cost under the cap. Twenty accepted inputs are then run in full, each within 60 s.
"""

from __future__ import annotations

import json
import math
import time
import tomllib

import pytest
from hypothesis import HealthCheck, assume, event, given, settings
from hypothesis import strategies as st
from pydantic import BaseModel
from typer.testing import CliRunner

from servocell.cli import app
from servocell.config import CellConfig, parse_config
from servocell.cost import DEFAULT_MAX_HOURS, check_cost
from servocell.errors import InputError
from servocell.sweep import get_scenario, parse_sweep
from servocell.sweep.cost import sweep_cost
from servocell.userrun import checked_scenarios, run_cost

runner = CliRunner()
SWEEP_SCENARIOS = ["camera-adjustment", "tool-manipulation", "fig11-mismatch"]
# the registry loads a built-in scenario's module on first use
SCENARIOS = {name: get_scenario(name) for name in SWEEP_SCENARIOS}

# -- values a hostile user types -------------------------------------------------------

EXTREMES = [
    True, False, "7", "0.0028", "", "x" * 300, 0, -1, 1, 7.0, 0.5, -0.0,
    1e308, -1e308, 5e-324, 1e-9, 1e30, 1e9, 10**18, -(10**18),
    math.inf, -math.inf, math.nan, [], [True], [1e308] * 6, [0.0] * 6, [1] * 7,
    [math.nan] * 6, [0.5] * 5000, {"x": 1},
]  # fmt: skip
hostile = st.one_of(
    st.sampled_from(EXTREMES),
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(-(2**63), 2**63 - 1),
    st.lists(st.floats(-1e6, 1e6), max_size=8),
    st.text(max_size=20),
)


def plausible(default) -> st.SearchStrategy:
    """Values near a field's default (scaled numbers; the default list or text)."""
    if isinstance(default, (str, list)) and not isinstance(default, bool):
        return st.just(default)
    if default is None:  # an optional override: a number of the usual size
        return st.sampled_from([0.01, 0.1, 0.5, 1.0, 2.0, 10.0])
    if isinstance(default, bool) or not isinstance(default, (int, float)):
        return st.nothing()  # e.g. a required field: hostile values only
    return st.sampled_from([0.5, 0.9, 1.0, 1.1, 2.0]).map(lambda k: type(default)(default * k))


def _model_fields(model: type[BaseModel]) -> dict[str, type[BaseModel] | None]:
    """Field name -> nested model (a section) or None (a value), from the model itself."""
    out = {}
    for name, f in model.model_fields.items():
        ann = f.annotation
        out[name] = ann if isinstance(ann, type) and issubclass(ann, BaseModel) else None
    return out


CONFIG_FIELDS = [
    (section, name)
    for section, sub in _model_fields(CellConfig).items()
    if sub is not None
    for name in sub.model_fields
] + [(None, name) for name, sub in _model_fields(CellConfig).items() if sub is None]


# -- TOML text (so `true`, "7" and inf reach the loader as a user writes them) ---------


def _toml_value(v) -> str | None:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v) if -(2**63) <= v < 2**63 else None
    if isinstance(v, float):
        return (
            "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
        )
    if isinstance(v, str):  # a TOML basic string: JSON's escapes, DEL escaped too
        return json.dumps(v, ensure_ascii=False).replace("\x7f", "\\u007f")
    if isinstance(v, list):
        items = [_toml_value(x) for x in v]
        return None if None in items else "[" + ", ".join(items) + "]"
    if isinstance(v, dict):
        items = [f"{k} = {_toml_value(x)}" for k, x in v.items()]
        return "{" + ", ".join(items) + "}"
    return None


def _toml(data: dict) -> str:
    top, tables = [], []

    def walk(prefix: str, d: dict) -> None:
        scalars = [(k, v) for k, v in d.items() if not isinstance(v, dict) or not v]
        if prefix:
            tables.append(f"[{prefix}]")
        for k, v in scalars:
            (tables if prefix else top).append(f"{k} = {_toml_value(v)}")
        for k, v in d.items():
            if isinstance(v, dict) and v:
                walk(f"{prefix}.{k}" if prefix else k, v)

    walk("", data)
    return "\n".join(top + tables) + "\n"


def _set(data: dict, path: str, value) -> None:
    keys = path.split(".")
    for k in keys[:-1]:
        data = data.setdefault(k, {})
    data[keys[-1]] = value


def _check_refusal(exc: InputError, touched: list[str]) -> None:
    """The error names a field of a section the input changed, or the cost cap."""
    text = str(exc)
    assert text.startswith(f"{exc.field}: expected ") and ", got " in text, text
    if exc.field in ("--max-hours", "--chunk-size", "stages"):
        return
    sections = {t.split(".")[0] for t in touched}
    # a cross-field rule may name its partner field; the message then names ours
    partner = any(t.rsplit(".", 1)[-1] in text for t in touched)
    assert exc.field.split(".")[0] in sections or partner, (exc.field, touched)


# -- run configurations ----------------------------------------------------------------


def _default(section, name):
    model = CellConfig if section is None else CellConfig.model_fields[section].annotation
    return model.model_fields[name].default


config_edits = st.lists(
    st.sampled_from(CONFIG_FIELDS).flatmap(
        lambda f: st.tuples(st.just(f), hostile | plausible(_default(*f)))
    ),
    min_size=1,
    max_size=3,
)
stages = st.lists(
    st.sampled_from(
        ["joint_loop", "camera_adjustment", "tool_manipulation", "pipeline", "iso9283"]
    ),
    min_size=1,
    max_size=2,
)


def _config(stage_list, edits) -> tuple[dict, list[str]]:
    data: dict = {"stages": stage_list}
    touched = []
    for (section, name), value in edits:
        path = name if section is None else f"{section}.{name}"
        _set(data, path, value)
        touched.append(path)
    return data, touched


def _judge_config(data: dict, touched: list[str]):
    """Refused (and checked) -> None; accepted -> the config, its cost under the cap."""
    text = _toml(data)
    if text is None or "None" in text:
        return None
    try:
        cfg = parse_config(tomllib.loads(text))
        checked_scenarios(cfg, DEFAULT_MAX_HOURS)
    except InputError as exc:
        _check_refusal(exc, touched)
        return None
    return cfg


def test_a_visibility_refusal_names_the_camera_skew_among_its_deciding_fields():
    """Found by the property below: a skew of 2956 hides the tool markers, and the
    refusal on tool_robot.markers_m must say that camera.skew decides it."""
    assert (
        _judge_config({"stages": ["pipeline"], "camera": {"skew": 2956}}, ["camera.skew"]) is None
    )


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(stage_list=stages, edits=config_edits)
def test_hostile_config_fields_are_refused_naming_the_field_or_cost_under_the_cap(
    stage_list, edits
):
    data, touched = _config(stage_list, edits)
    cfg = _judge_config(data, touched)  # any other exception fails the test
    # refused inputs were checked to name a touched field; accepted ones cost under the cap
    assert cfg is None or run_cost(cfg).seconds <= DEFAULT_MAX_HOURS * 3600
    event("accepted" if cfg is not None else "refused")


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(stage_list=stages, edits=config_edits)
def test_refused_configs_exit_2_through_the_cli_and_write_nothing(
    stage_list, edits, tmp_path_factory
):
    data, touched = _config(stage_list, edits)
    assume(_judge_config(data, touched) is None)
    folder = tmp_path_factory.mktemp("cfg")
    (folder / "c.toml").write_text(_toml(data))
    result = runner.invoke(app, ["run", str(folder / "c.toml"), "--out", str(folder / "out")])
    assert result.exit_code == 2, result.output
    assert "expected" in result.output and "Traceback" not in result.output
    assert not (folder / "out").exists()


# -- sweeps ----------------------------------------------------------------------------


def _sweep_fields(name: str) -> list[str]:
    sc = SCENARIOS[name]
    fields = ["samples", "seed", "name", "metrics"]
    fields += [f"settings.{k}" for k in sc.settings.model_fields]
    fields += [f"nominal.{k}" for k in sc.parameters]
    for p in sc.parameters:
        fields += [f"parameters.{p}.{k}" for k in ("mean", "std", "low", "high", "values")]
    return fields


@st.composite
def sweeps(draw):
    name = draw(st.sampled_from(SWEEP_SCENARIOS))
    sc = SCENARIOS[name]
    p = draw(st.sampled_from(sorted(sc.parameters)))
    spec = sc.parameters[p]
    dist = draw(st.sampled_from(["uniform", "samples"] + ([] if spec.integer else ["normal"])))
    lo = spec.low if math.isfinite(spec.low) else spec.nominal - 1.0
    hi = spec.high if math.isfinite(spec.high) else spec.nominal + 1.0
    if spec.integer:
        lo, hi = spec.low, spec.low + 4
    else:
        lo, hi = lo + 0.25 * (hi - lo), lo + 0.75 * (hi - lo)
    base = {"uniform": {"low": lo, "high": hi},
            "normal": {"mean": spec.nominal, "std": 0.0},
            "samples": {"values": [spec.nominal]}}[dist]  # fmt: skip
    settings_ = {"horizon_s": 0.2} if name == "fig11-mismatch" else {}
    if p in ("frame_noise_m", "frames"):
        settings_ = {"camera": "averaging"}
    data = {"scenario": name, "samples": draw(st.integers(1, 20)), "seed": 1,
            "settings": settings_, "parameters": {p: {"distribution": dist, **base}}}  # fmt: skip
    parse_sweep(json.loads(json.dumps(data)))  # the unedited sweep is valid
    touched = []
    for _ in range(draw(st.integers(1, 3))):
        path = draw(st.sampled_from(_sweep_fields(name)))
        head, _, key = path.partition(".")
        default = None
        if head == "settings":
            default = sc.settings.model_fields[key].default
        elif head == "nominal":
            default = sc.parameters[key].nominal
        near = plausible(default) if default is not None else st.nothing()
        _set(data, path, draw(hostile | near))
        touched.append(path)
    return data, touched


def _judge_sweep(data: dict, touched: list[str], max_hours: float = DEFAULT_MAX_HOURS):
    text = _toml(data)
    if text is None or "None" in text:
        return None
    try:
        cfg = parse_sweep(tomllib.loads(text))
        check_cost(sweep_cost(cfg, 4096), max_hours)
    except InputError as exc:
        _check_refusal(exc, touched)
        return None
    return cfg


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(case=sweeps())
def test_hostile_sweep_fields_are_refused_naming_the_field_or_cost_under_the_cap(case):
    cfg = _judge_sweep(*case)
    assert cfg is None or sweep_cost(cfg, 4096).seconds <= DEFAULT_MAX_HOURS * 3600
    event("accepted" if cfg is not None else "refused")


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(case=sweeps())
def test_refused_sweeps_exit_2_through_the_cli_and_write_nothing(case, tmp_path_factory):
    data, touched = case
    assume(_judge_sweep(data, touched) is None)
    text = _toml(data)
    assume(text is not None and "None" not in text)
    folder = tmp_path_factory.mktemp("sweep")
    (folder / "s.toml").write_text(text)
    result = runner.invoke(app, ["sweep", str(folder / "s.toml"), "--out", str(folder / "out")])
    assert result.exit_code == 2, result.output
    assert "expected" in result.output and "Traceback" not in result.output
    assert not (folder / "out").exists()


# -- accepted inputs run in full -------------------------------------------------------

RUN_CAP_H = 0.003  # about 10 s estimated: the accepted runs stay short
SWEEP_CAP_H = 0.0005  # 1.8 s


@settings(max_examples=8, deadline=None, derandomize=True, suppress_health_check=list(HealthCheck))
@given(stage_list=st.lists(st.sampled_from(["camera_adjustment", "pipeline"]), min_size=1,
                           max_size=1), edits=config_edits)  # fmt: skip
def test_accepted_configs_run_in_full_within_60_s(stage_list, edits, tmp_path_factory):
    data, _ = _config(stage_list, edits)
    text = _toml(data)
    assume(text is not None and "None" not in text)
    try:
        cfg = parse_config(tomllib.loads(text))
        checked_scenarios(cfg, RUN_CAP_H)
    except InputError:
        assume(False)
    folder = tmp_path_factory.mktemp("ok")
    (folder / "c.toml").write_text(text)
    t0 = time.perf_counter()
    result = runner.invoke(
        app, ["run", str(folder / "c.toml"), "--out", str(folder / "out"), "--quiet",
              "--max-hours", str(RUN_CAP_H)]
    )  # fmt: skip
    elapsed = time.perf_counter() - t0
    assert result.exit_code == 0, result.output
    assert elapsed < 60.0
    metrics = json.loads((folder / "out" / "metrics.json").read_text())
    assert len(metrics) == len(set(cfg.stages))


@settings(
    max_examples=12, deadline=None, derandomize=True, suppress_health_check=list(HealthCheck)
)
@given(case=sweeps())
def test_accepted_sweeps_run_in_full_within_60_s(case, tmp_path_factory):
    data, touched = case
    cfg = _judge_sweep(data, touched, SWEEP_CAP_H)
    assume(cfg is not None)
    folder = tmp_path_factory.mktemp("ok")
    (folder / "s.toml").write_text(_toml(data))
    t0 = time.perf_counter()
    result = runner.invoke(
        app, ["sweep", str(folder / "s.toml"), "--out", str(folder / "out"), "--quiet",
              "--workers", "1", "--max-hours", str(SWEEP_CAP_H)]
    )  # fmt: skip
    elapsed = time.perf_counter() - t0
    assert result.exit_code in (0, 1), result.output  # 1: samples that failed, reported
    assert "Traceback" not in result.output
    assert elapsed < 60.0
    summary = json.loads((folder / "out" / "summary.json").read_text())
    assert summary["completed"] + summary["errored_samples"] == cfg.samples


pytestmark = pytest.mark.filterwarnings("ignore::RuntimeWarning")
