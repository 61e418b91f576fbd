"""A folder someone else wrote: its report embeds only that folder's own files.

``manifest.json`` names the figures (and the configuration copy) the page embeds; a
received folder may name ``../../etc/passwd``, an absolute path, a symlink out of
the folder or a file that is no image. The page is still written, the entry is
skipped with a visible note (and a warning), and nothing outside the folder ever
reaches the page.
"""

from __future__ import annotations

import base64
import json
import os
import string
import warnings
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st
from typer.testing import CliRunner

from servocell.cli import app
from servocell.folder import (
    PNG_SIGNATURE,
    FolderFileRefused,
    SkippedFileWarning,
    check_plain_name,
    read_folder_file,
)
from servocell.report import build_report

runner = CliRunner()

#: what a leaked file would carry into the page
SECRET = b"root:x:0:0:SECRET-MARKER:/root:/bin/bash\n"
#: a file that starts like a PNG (all the report checks) but lives outside the folder
OUTSIDE_PNG = PNG_SIGNATURE + b"OUTSIDE-PNG-MARKER" * 4


def _png() -> bytes:
    # a real 1x1 PNG
    return base64.b64decode(
        "iVBORw0KGgoAAAANSUhEUgAAAAEAAAABCAYAAAAfFcSJAAAADUlEQVR42mNkYPhfDwAChwGA60e6kgAAAABJRU5ErkJggg=="
    )


def _folder(tmp_path: Path, figures: list[str], *, kind: str = "reproduction") -> Path:
    """A reproduction folder of one scenario ``demo`` whose manifest lists ``figures``."""
    out = tmp_path / "received"
    out.mkdir()
    (out / "metrics.json").write_text(json.dumps({"demo": {"value": 1.0, "elapsed_s": 0.1}}))
    manifest = {
        "format": 1,
        "kind": kind,
        "scenarios": {
            "demo": {
                "title": "Demo",
                "paper": "",
                "source": "api",
                "params": {},
                "figures": figures,
            }
        },
    }
    (out / "manifest.json").write_text(json.dumps(manifest))
    (out / "demo.png").write_bytes(_png())
    return out


@pytest.fixture
def secret(tmp_path):
    """Files outside the received folder: text and a PNG-looking one."""
    outside = tmp_path / "outside"
    outside.mkdir()
    (outside / "passwd").write_bytes(SECRET)
    (outside / "photo.png").write_bytes(OUTSIDE_PNG)
    return outside


def _page(out: Path) -> tuple[str, list[str]]:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        page = build_report(out)
    return page, [str(w.message) for w in caught if issubclass(w.category, SkippedFileWarning)]


def _assert_nothing_leaked(page: str) -> None:
    for marker in (SECRET, OUTSIDE_PNG):
        assert base64.b64encode(marker).decode() not in page
    assert "SECRET-MARKER" not in page and "OUTSIDE-PNG-MARKER" not in page


def test_a_relative_path_out_of_the_folder_is_skipped(tmp_path, secret):
    out = _folder(tmp_path, ["demo.png", "../outside/passwd", "../outside/photo.png"])
    page, warned = _page(out)
    _assert_nothing_leaked(page)
    assert page.count("<img ") == 1  # demo.png, the folder's own figure, is still there
    assert "figure <code>../outside/passwd</code> skipped" in page
    assert any("../outside/photo.png" in w and "not a plain file name" in w for w in warned)


def test_an_absolute_path_is_skipped(tmp_path, secret):
    out = _folder(tmp_path, [str(secret / "photo.png"), str(secret / "passwd")])
    page, warned = _page(out)
    _assert_nothing_leaked(page)
    assert "<img " not in page and len(warned) == 2


def test_a_symlink_out_of_the_folder_is_skipped(tmp_path, secret):
    out = _folder(tmp_path, ["demo-leak.png"])
    os.symlink(secret / "photo.png", out / "demo-leak.png")
    page, warned = _page(out)
    _assert_nothing_leaked(page)
    assert "figure <code>demo-leak.png</code> skipped" in page
    assert any("outside the folder" in w for w in warned)


def test_a_symlink_out_is_skipped_without_a_manifest(tmp_path, secret):
    # an old folder's figures are found by name (*.png): a link is not followed out either
    out = _folder(tmp_path, [])
    (out / "manifest.json").unlink()
    os.symlink(secret / "photo.png", out / "demo-x.png")
    page, _ = _page(out)
    _assert_nothing_leaked(page)


def test_a_file_that_is_no_png_is_not_embedded(tmp_path):
    out = _folder(tmp_path, ["demo-notes.png"])
    (out / "demo-notes.png").write_bytes(b"<svg onload='alert(1)'>" + SECRET)
    page, warned = _page(out)
    _assert_nothing_leaked(page)
    assert "<img " not in page
    assert any("not a PNG image" in w for w in warned)


def test_a_folder_or_a_device_named_as_a_figure_is_skipped(tmp_path):
    out = _folder(tmp_path, ["sub", "demo.png"])
    (out / "sub").mkdir()
    page, warned = _page(out)
    assert page.count("<img ") == 1 and any("not a regular file" in w for w in warned)


def test_a_symlink_inside_the_folder_is_embedded(tmp_path):
    out = _folder(tmp_path, ["demo-copy.png"])
    os.symlink("demo.png", out / "demo-copy.png")
    page, warned = _page(out)
    assert page.count("<img ") == 1 and not warned


def test_a_user_folder_config_copy_out_of_the_folder_is_not_shown(tmp_path, secret):
    out = _folder(tmp_path, ["demo.png"], kind="user-cell")
    manifest = json.loads((out / "manifest.json").read_text())
    manifest["config"] = {
        "file": "cell.toml",
        "path": "cell.toml",
        "sha256": "0" * 64,
        "copy": "../outside/passwd",
    }
    (out / "manifest.json").write_text(json.dumps(manifest))
    page, warned = _page(out)
    _assert_nothing_leaked(page)
    assert any("../outside/passwd" in w for w in warned)


def test_a_config_copy_linked_out_of_the_folder_is_not_shown(tmp_path, secret):
    out = _folder(tmp_path, ["demo.png"], kind="user-cell")
    os.symlink(secret / "passwd", out / "config.toml")
    page, warned = _page(out)
    _assert_nothing_leaked(page)
    assert any("config.toml" in w and "outside the folder" in w for w in warned)


def test_a_sweep_folder_figure_out_of_the_folder_is_skipped(tmp_path, secret):
    out = tmp_path / "sweep"
    out.mkdir()
    (out / "summary.json").write_text(json.dumps({"sweep": "s", "samples": 1, "completed": 1}))
    (out / "index.json").write_text(json.dumps({"format": 1}))
    manifest = {
        "format": 1,
        "kind": "sweep",
        "sweep": {"name": "s", "figures": ["../outside/photo-distributions.png"]},
    }
    (secret / "photo-distributions.png").write_bytes(OUTSIDE_PNG)
    (out / "manifest.json").write_text(json.dumps(manifest))
    page, warned = _page(out)
    _assert_nothing_leaked(page)
    assert warned


def test_the_report_command_warns_on_stderr_and_still_writes_the_page(tmp_path, secret):
    out = _folder(tmp_path, ["demo.png", "../outside/passwd"])
    result = runner.invoke(app, ["report", "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert "warning: manifest.json: figure ../outside/passwd skipped" in result.stderr
    page = (out / "report.html").read_text(encoding="utf-8")
    _assert_nothing_leaked(page)
    assert page.count("<img ") == 1


def test_an_oversized_file_is_refused(tmp_path, monkeypatch):
    from servocell import folder

    out = _folder(tmp_path, ["demo.png"])
    monkeypatch.setattr(folder, "MAX_FIGURE_BYTES", 10)
    with pytest.raises(FolderFileRefused, match="larger than"):
        read_folder_file(out, "demo.png", max_bytes=folder.MAX_FIGURE_BYTES)


# --- the name check, as a property -----------------------------------------------

_PLAIN = st.text(alphabet=string.ascii_letters + string.digits + "-_.", min_size=1, max_size=60)


@given(_PLAIN.filter(lambda s: s not in (".", "..")))
def test_any_plain_name_passes(name):
    check_plain_name(name)


@given(
    st.lists(_PLAIN | st.just(".."), min_size=1, max_size=4),
    st.sampled_from(["/", "\\"]),
    st.booleans(),
)
def test_any_name_with_a_separator_is_refused(parts, sep, absolute):
    name = (sep if absolute else "") + sep.join(parts)
    if sep not in name:
        name = name + sep + "x"
    with pytest.raises(FolderFileRefused):
        check_plain_name(name)


@given(st.sampled_from(["..", ".", "", "a\x00b", "C:x.png", "/etc/passwd"]))
def test_special_names_are_refused(name):
    with pytest.raises(FolderFileRefused):
        check_plain_name(name)


@pytest.mark.parametrize("name", ["metrics.json", "manifest.json"])
def test_a_data_file_linked_out_of_the_folder_is_refused(tmp_path, name):
    out = _folder(tmp_path, ["demo.png"])
    elsewhere = tmp_path / f"elsewhere-{name}"
    (out / name).rename(elsewhere)
    os.symlink(elsewhere, out / name)
    result = runner.invoke(app, ["report", "--out", str(out)])
    assert result.exit_code == 2, result.output
    assert "a link to a file outside the folder" in result.stderr
    assert "Traceback" not in result.output and not (out / "report.html").exists()
