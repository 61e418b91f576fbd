"""Issue 25 (a security review): no traceback, and a received folder cannot leak files.

- a number too long for Python's int conversion (> 4300 digits) in any TOML or YAML
  file is a clean input error naming the file, not a ``ValueError`` traceback;
- a JSON file of a folder nested deeper than the parser's stack is refused (exit 2);
- a FIFO, a folder or an oversized file named ``manifest.json`` / ``metrics.json``
  is refused at once (a FIFO used to hang ``servocell report`` forever);
- symlink loops are refused (data files) or skipped (figures), not a traceback;
- the report reads only the folder: the configuration copy's ``hand_eye.file`` and
  robot model files are neither opened nor stat'ed (a page that differed with the
  existence of a local file was an oracle);
- hostile manifests (wrong types, a figure list that is a string, 10^6 figures).
"""

from __future__ import annotations

import base64
import json
import os
import subprocess
import sys
import textwrap
import time
import warnings
from pathlib import Path

import pytest
from typer.testing import CliRunner

import servocell
from servocell.cli import app
from servocell.errors import InputError
from servocell.folder import SkippedFileWarning
from servocell.report import build_report

runner = CliRunner()
BIG = "9" * 5000  # over Python's 4300-digit limit of int(str)
DATA = Path(__file__).parent / "camera" / "data"
SRC = str(Path(servocell.__file__).parents[1])
#: a real 1 x 1 PNG
PNG = base64.b64decode(
    "iVBORw0KGgoAAAANSUhEUgAAAAEAAAABCAYAAAAfFcSJAAAADUlEQVR42mNkYPhfDwAChwGA60e6kgAAAABJRU5ErkJggg=="
)


def _clean_exit_2(result, *names: str) -> None:
    assert result.exit_code == 2, (result.exit_code, result.output, result.exception)
    assert "Traceback" not in result.output
    for name in names:
        assert name in result.output, result.output


# -- 1. a number too long in a TOML file -------------------------------------


def test_a_cell_file_with_a_5000_digit_integer_exits_2_and_writes_nothing(tmp_path):
    cfg = tmp_path / "bigcell.toml"
    cfg.write_text(f'stages = ["camera_adjustment"]\nseed = {BIG}\n')
    out = tmp_path / "o1"
    result = runner.invoke(app, ["run", str(cfg), "--out", str(out)])
    _clean_exit_2(result, "bigcell.toml", "a number too long")
    assert "CONFIG" in result.output
    assert not out.exists()


def test_a_dh_table_with_a_5000_digit_length_is_an_input_error(tmp_path):
    from servocell.robots.dh_file import load_dh_table

    path = tmp_path / "arm.toml"
    path.write_text(f"[[joint]]\nd_m = {BIG}\na_m = 0.0\nalpha_deg = 0.0\n")
    with pytest.raises(InputError, match="a number too long") as info:
        load_dh_table(path)
    assert "arm.toml" in str(info.value)


def test_a_sweep_file_with_a_5000_digit_integer_exits_2(tmp_path):
    path = tmp_path / "big_sweep.toml"
    path.write_text(f'scenario = "camera-adjustment"\nsamples = {BIG}\n')
    result = runner.invoke(app, ["sweep", str(path), "--out", str(tmp_path / "s")])
    _clean_exit_2(result, "big_sweep.toml", "a number too long")
    assert not (tmp_path / "s").exists()


def test_a_5000_digit_float_mantissa_is_refused_too(tmp_path):
    # 9999...9.5 is a float for TOML: it parses (to inf) and the range check refuses it
    from servocell.config.file import ConfigError, load_cell

    cfg = tmp_path / "c.toml"
    cfg.write_text(f'stages = ["camera_adjustment"]\n[camera]\nfu_m = {BIG}.5\n')
    with pytest.raises(ConfigError, match=r"camera\.fu_m"):
        load_cell(cfg)


# -- 2. the same in YAML / XML calibration files -------------------------------


def test_a_ros_camera_info_with_a_5000_digit_integer_is_an_input_error(tmp_path):
    from servocell.camera import load_calibration

    path = tmp_path / "cam.yaml"
    path.write_text(f"image_width: {BIG}\nimage_height: 480\n")
    with pytest.raises(InputError, match="a number too long") as info:
        load_calibration(path)
    assert "cam.yaml" in str(info.value)


@pytest.mark.parametrize(
    "text",
    [
        f"%YAML:1.0\n---\nimage_width: {BIG}\n",
        f'<?xml version="1.0"?>\n<opencv_storage><image_width>{BIG}</image_width>'
        "</opencv_storage>\n",
    ],
)
def test_an_opencv_file_with_a_5000_digit_integer_is_an_input_error(tmp_path, text):
    # OpenCV parses numbers in C: no Python limit, and the file is refused by its checks
    from servocell.camera import load_calibration

    path = tmp_path / ("cam.xml" if text.startswith("<") else "cam.yml")
    path.write_text(text)
    with pytest.raises(InputError):
        load_calibration(path)


# -- folders -------------------------------------------------------------------


def _folder(tmp_path: Path, *, kind: str = "reproduction", figures=("demo.png",)) -> Path:
    """A folder of one scenario ``demo`` (as tests/report/test_folder_hostile.py)."""
    out = tmp_path / "received"
    out.mkdir()
    (out / "metrics.json").write_text(json.dumps({"demo": {"value": 1.0, "elapsed_s": 0.1}}))
    entry = {"title": "Demo", "paper": "", "source": "api", "params": {}, "figures": figures}
    if not isinstance(figures, str):
        entry["figures"] = list(figures)
    manifest = {"format": 1, "kind": kind, "scenarios": {"demo": entry}}
    (out / "manifest.json").write_text(json.dumps(manifest))
    (out / "demo.png").write_bytes(PNG)
    return out


def _report(out: Path):
    return runner.invoke(app, ["report", "--out", str(out)])


def _report_subprocess(out: Path, timeout: float = 60.0) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": SRC, "MPLBACKEND": "Agg"}
    return subprocess.run(
        [sys.executable, "-m", "servocell.cli", "report", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=timeout,
        env=env,
    )


# -- 3. deep JSON ----------------------------------------------------------------


@pytest.mark.parametrize("name", ["metrics.json", "manifest.json"])
def test_deep_json_in_a_folder_exits_2_naming_the_file(tmp_path, name):
    out = _folder(tmp_path)
    (out / name).write_text("[" * 100_000 + "]" * 100_000)
    result = _report(out)
    _clean_exit_2(result, name)
    assert not (out / "report.html").exists()


def test_deep_json_in_a_sweep_summary_exits_2(tmp_path):
    out = tmp_path / "sweep"
    out.mkdir()
    (out / "summary.json").write_text('{"a": ' * 100_000 + "1" + "}" * 100_000)
    (out / "index.json").write_text(json.dumps({"format": 1}))
    (out / "manifest.json").write_text(json.dumps({"format": 1, "kind": "sweep", "sweep": {}}))
    _clean_exit_2(_report(out), "summary.json")
    assert not (out / "report.html").exists()


def test_a_5000_digit_integer_in_metrics_json_exits_2(tmp_path):
    out = _folder(tmp_path)
    (out / "metrics.json").write_text(f'{{"demo": {{"value": {BIG}}}}}')
    _clean_exit_2(_report(out), "metrics.json")
    assert not (out / "report.html").exists()


def test_the_sweep_index_with_deep_json_is_an_input_error(tmp_path):
    from servocell.sweep.storage import SweepStore

    (tmp_path / "index.json").write_text("[" * 100_000 + "]" * 100_000)
    with pytest.raises(InputError, match=r"index\.json"):
        SweepStore(tmp_path).read_index()


# -- 4. FIFOs, folders and oversized files named as data files --------------------


@pytest.mark.parametrize("name", ["manifest.json", "metrics.json"])
def test_a_fifo_named_as_a_data_file_is_refused_at_once(tmp_path, name):
    out = _folder(tmp_path)
    (out / name).unlink()
    os.mkfifo(out / name)
    start = time.monotonic()
    proc = _report_subprocess(out, timeout=30)  # today: hangs until the timeout
    assert time.monotonic() - start < 30
    assert proc.returncode == 2, proc.stderr
    assert name in proc.stderr and "a regular file" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_a_folder_named_manifest_json_is_refused(tmp_path):
    out = _folder(tmp_path)
    (out / "manifest.json").unlink()
    (out / "manifest.json").mkdir()
    _clean_exit_2(_report(out), "manifest.json", "a regular file")
    assert not (out / "report.html").exists()


def test_an_oversized_metrics_json_is_refused_without_reading_it(tmp_path):
    from servocell.io import MAX_FOLDER_JSON_BYTES

    out = _folder(tmp_path)
    with open(out / "metrics.json", "r+b") as fh:  # sparse: no disk used
        fh.truncate(MAX_FOLDER_JSON_BYTES + 1)
    result = _report(out)
    _clean_exit_2(result, "metrics.json", "larger than")
    assert not (out / "report.html").exists()


def test_the_size_cap_is_far_above_a_real_folder():
    from servocell.io import MAX_FOLDER_JSON_BYTES

    golden = Path(__file__).parent / "golden" / "metrics.json"  # every paper scenario
    assert golden.stat().st_size * 100 < MAX_FOLDER_JSON_BYTES


def test_a_folder_file_is_opened_without_following_a_swapped_link(tmp_path, monkeypatch):
    # the checks are made on the opened descriptor: the file is opened once, by
    # os.open with O_NOFOLLOW | O_NONBLOCK, never stat'ed and re-opened by path
    from servocell.folder import read_folder_file

    out = _folder(tmp_path)
    opened = []
    real_open = os.open

    def spy(path, flags, *args, **kwargs):
        opened.append((os.fspath(path), flags))
        return real_open(path, flags, *args, **kwargs)

    monkeypatch.setattr(os, "open", spy)
    assert read_folder_file(out, "demo.png", max_bytes=10_000).startswith(b"\x89PNG")
    assert [Path(p).name for p, _ in opened] == ["demo.png"]
    flags = opened[0][1]
    assert flags & os.O_NOFOLLOW and flags & os.O_NONBLOCK


# -- 5. symlink loops --------------------------------------------------------------


def test_a_symlink_loop_as_metrics_json_exits_2(tmp_path):
    out = _folder(tmp_path)
    (out / "metrics.json").unlink()
    os.symlink("m2", out / "metrics.json")
    os.symlink("metrics.json", out / "m2")
    _clean_exit_2(_report(out), "metrics.json")
    assert not (out / "report.html").exists()


def test_a_symlink_loop_as_manifest_json_exits_2(tmp_path):
    out = _folder(tmp_path)
    (out / "manifest.json").unlink()
    os.symlink("x", out / "manifest.json")
    os.symlink("manifest.json", out / "x")
    _clean_exit_2(_report(out), "manifest.json")
    assert not (out / "report.html").exists()


def test_a_figure_in_a_symlink_loop_is_skipped_with_a_note(tmp_path):
    out = _folder(tmp_path, figures=["demo.png", "demo-loop.png"])
    os.symlink("demo-l2.png", out / "demo-loop.png")
    os.symlink("demo-loop.png", out / "demo-l2.png")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        page = build_report(out)
    assert page.count("<img ") == 1
    assert "figure <code>demo-loop.png</code> skipped" in page
    assert any(issubclass(w.category, SkippedFileWarning) for w in caught)


def test_a_figure_found_by_name_in_a_symlink_loop_is_skipped(tmp_path):
    out = _folder(tmp_path)
    (out / "manifest.json").unlink()  # an old folder: figures found by name
    os.symlink("demo-b.png", out / "demo-a.png")
    os.symlink("demo-a.png", out / "demo-b.png")
    with warnings.catch_warnings(record=True):
        warnings.simplefilter("always")
        page = build_report(out)
    assert page.count("<img ") == 1 and "skipped" in page


# -- 6. the report opens no file the config copy names -----------------------------


def _user_folder(tmp_path: Path, name: str, hand_eye: str, model: str) -> Path:
    (tmp_path / name).mkdir()
    out = _folder(tmp_path / name, kind="user-cell", figures=[])
    text = textwrap.dedent(
        f"""\
        name = "cell"
        stages = ["pipeline"]
        [hand_eye]
        file = "{hand_eye}"
        [tool_robot]
        model = "{model}"
        """
    )
    (out / "config.toml").write_text(text)
    manifest = json.loads((out / "manifest.json").read_text())
    manifest["config"] = {"file": "c.toml", "path": "c.toml", "sha256": "0", "copy": "config.toml"}
    (out / "manifest.json").write_text(json.dumps(manifest))
    return out


@pytest.fixture
def local_files(tmp_path):
    """A usable hand-eye file and a robot model on this machine, and two that do not exist."""
    here = tmp_path / "local"
    here.mkdir()
    (here / "he.yml").write_bytes((DATA / "hand_eye.yml").read_bytes())
    (here / "arm.urdf").write_text("<robot/>")
    gone = tmp_path / "gone"  # same length as "local"
    return (here / "he.yml", here / "arm.urdf"), (gone / "he.yml", gone / "arm.urdf")


def _page_without(out: Path, *names: str) -> str:
    import re

    page = build_report(out)
    page = re.sub(r"built \d{4}-\d\d-\d\d \d\d:\d\d UTC", "built T", page)
    page = page.replace(str(out), "OUT")
    page = re.sub(r"sha256 [0-9a-f]{16}", "sha256 H", page)  # of the copy, names and all
    for n in names:
        page = page.replace(n, "NAME")
    return page


def test_the_page_does_not_depend_on_whether_a_named_local_file_exists(tmp_path, local_files):
    (he, arm), (he_gone, arm_gone) = local_files
    exists = _user_folder(tmp_path, "a", str(he), str(arm))
    missing = _user_folder(tmp_path, "b", str(he_gone), str(arm_gone))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SkippedFileWarning)
        page_a = _page_without(exists, str(he.parent))
        page_b = _page_without(missing, str(he_gone.parent))
    assert page_a == page_b
    # the fields show what the user wrote
    assert "NAME/he.yml" in page_a and "NAME/arm.urdf" in page_a
    assert "not a valid cell file" not in page_a


def test_the_report_opens_and_stats_no_file_outside_the_folder(tmp_path, local_files):
    (he, arm), _ = local_files
    out = _user_folder(tmp_path, "a", str(he), str(arm))
    warm = _user_folder(tmp_path, "warm", "w.yml", "w.urdf")  # imports done before the hook
    script = textwrap.dedent(
        f"""\
        import os, sys, warnings
        warnings.simplefilter("ignore")
        from servocell.report import build_report
        build_report({str(warm)!r})
        seen = []
        def hook(event, args):
            if event == "open" and isinstance(args[0], (str, bytes, os.PathLike)):
                seen.append(os.fsdecode(args[0]))
        sys.addaudithook(hook)
        real_stat = os.stat
        def stat(path, *a, **k):
            seen.append(os.fsdecode(path) if not isinstance(path, int) else "")
            return real_stat(path, *a, **k)
        os.stat = stat
        build_report({str(out)!r})
        os.stat = real_stat
        print("\\n".join(seen))
        """
    )
    env = {**os.environ, "PYTHONPATH": SRC, "MPLBACKEND": "Agg"}
    proc = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, env=env, timeout=120
    )
    assert proc.returncode == 0, proc.stderr
    touched = [p for p in proc.stdout.splitlines() if p]
    assert touched, "the hook saw nothing: the test would pass vacuously"
    folder = str(out.resolve())
    outside = [
        p
        for p in touched
        if not str(Path(p).resolve()).startswith(folder) and not p.endswith((".py", ".pyc"))
    ]
    assert str(he) not in touched and str(arm) not in touched
    assert not outside, outside


# -- 7. other hostile folders ------------------------------------------------------


@pytest.mark.parametrize(
    "manifest",
    [
        {"format": 1, "kind": "reproduction", "scenarios": []},
        {"format": 1, "kind": "reproduction", "scenarios": {"demo": "x"}},
        {"format": 1, "kind": ["user-cell"], "scenarios": {"demo": {"title": {"a": 1}}}},
        {"format": 1, "kind": "user-cell", "config": "config.toml", "scenarios": {"demo": 5}},
        {
            "format": 1,
            "kind": "user-cell",
            "config": {"copy": ["x"], "sha256": 5, "path": None},
            "scenarios": {"demo": {"title": 5, "params": [1], "paper": {}, "figures": 7}},
        },
        {"format": 1, "kind": "reproduction", "scenarios": {"demo": {"figures": "demo.png"}}},
        {"format": 1, "kind": "sweep", "sweep": {"figures": "s.png", "parameters": [1]}},
    ],
)
def test_a_manifest_with_wrong_types_gives_a_page_or_exit_2(tmp_path, manifest):
    out = _folder(tmp_path)
    (out / "manifest.json").write_text(json.dumps(manifest))
    if manifest.get("kind") == "sweep":
        (out / "summary.json").write_text(json.dumps({"failure_rate": {"value": "x"}}))
    result = _report(out)
    assert result.exit_code in (0, 2), (result.output, result.exception)
    assert "Traceback" not in result.output


@pytest.mark.parametrize("metrics", ["[1, 2]", '"text"', "null", '{"demo": [1, {"a": []}]}'])
def test_a_metrics_json_that_is_no_object_gives_a_page_or_exit_2(tmp_path, metrics):
    out = _folder(tmp_path)
    (out / "metrics.json").write_text(metrics)
    result = _report(out)
    assert result.exit_code in (0, 2), (result.output, result.exception)
    if not metrics.startswith("{"):
        _clean_exit_2(result, "metrics.json")


def test_a_million_listed_figures_are_capped(tmp_path):
    out = _folder(tmp_path, figures=["demo.png"] * 1_000_000)
    start = time.monotonic()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        page = build_report(out)
    assert time.monotonic() - start < 30
    shown = page.count("<img ")
    assert 1 <= shown <= 1000
    assert f"{1_000_000 - shown:,} more" in page
    assert len(caught) < 10
    assert len(page) < 50_000_000
