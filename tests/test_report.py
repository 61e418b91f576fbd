"""The report: a self-contained page that renders in headless Chromium; Ctrl-C.

The browser test drives Debian's ``chromium`` (``/usr/bin/chromium``, installed by
``make test``) through Playwright for Python with ``executable_path``; Playwright
never downloads a browser of its own here.
"""

import html
import json
import os
import re
import shutil
import subprocess
import sys
from html.parser import HTMLParser
from pathlib import Path

import pytest
from typer.testing import CliRunner

from servocell import scenarios
from servocell.cli import app
from servocell.report import (
    find_figures,
    format_number,
    format_value,
    metrics_html,
    render_markdown,
    write_report,
)
from servocell.reproduce import reproduce
from servocell.scenarios.registry import register

CHROMIUM = Path("/usr/bin/chromium")
# the machine has no network: without these chromium floods refused connections
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-dev-shm-usage",
]

runner = CliRunner()


@pytest.fixture(scope="module")
def report_dir(tmp_path_factory):
    """A folder reproduced with one fast scenario (report written by reproduce)."""
    out = tmp_path_factory.mktemp("out")
    reproduce(["robot-calibration"], out)
    return out


# --- the page as text ---------------------------------------------------------------


class _Collect(HTMLParser):
    def __init__(self):
        super().__init__()
        self.tags: list[tuple[str, dict]] = []

    def handle_starttag(self, tag, attrs):
        self.tags.append((tag, dict(attrs)))


def test_reproduce_writes_a_self_contained_report(report_dir):
    page = (report_dir / "report.html").read_text(encoding="utf-8")
    tags = _Collect()
    tags.feed(page)
    # no external resource of any kind: no scripts, no stylesheets, images inline
    assert not [t for t, _ in tags.tags if t in {"script", "iframe", "object", "embed"}]
    for tag, attrs in tags.tags:
        if tag == "img":
            assert attrs["src"].startswith("data:image/png;base64,")
        if tag == "link":
            assert attrs.get("href", "").startswith("data:")
        for key in ("src", "href"):
            value = attrs.get(key, "")
            assert not re.match(r"(https?:)?//", value), (tag, value)
    assert "@import" not in page and "url(http" not in page
    # one section per scenario of the folder (not per registered one), then the ledger
    section_ids = [a["id"] for t, a in tags.tags if t == "section"]
    assert section_ids == ["sc-robot-calibration", "claims"]
    sc = scenarios.get("robot-calibration")
    assert sc.title in page.replace("&#x27;", "'")
    assert sc.paper in page
    data = json.loads((report_dir / "metrics.json").read_text())
    assert f"took {data['robot-calibration']['elapsed_s']:.2f} s" in page
    assert "rms_error_after_m" in page and "noise_m" in page  # metrics and params


def test_report_command_rebuilds_and_exits_2_without_metrics(report_dir, tmp_path):
    (report_dir / "report.html").unlink()
    result = runner.invoke(app, ["report", "--out", str(report_dir)])
    assert result.exit_code == 0, result.output
    assert (report_dir / "report.html").stat().st_size > 10_000
    empty = tmp_path / "empty"
    empty.mkdir()
    result = runner.invoke(app, ["report", "--out", str(empty)])
    assert result.exit_code == 2
    assert "metrics.json" in result.output and "Traceback" not in result.output
    assert not (empty / "report.html").exists()


def _report_in_a_fresh_interpreter_without_the_registry(folder: Path) -> str:
    """Build the report of ``folder`` in a new interpreter where the registry cannot load."""
    code = (
        "import sys\n"
        # any import of the scenario registry fails
        "sys.modules['servocell.scenarios'] = None\n"
        "sys.modules['servocell.scenarios.registry'] = None\n"
        "from servocell.report import write_report\n"
        f"write_report({str(folder)!r})\n"
        "assert not any(m.startswith('servocell.scenarios') and sys.modules[m] is not None\n"
        "               for m in sys.modules), 'the registry was imported'\n"
    )
    src = Path(__file__).resolve().parents[1] / "src"
    env = {**os.environ, "PYTHONPATH": str(src), "MPLBACKEND": "Agg"}
    done = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0, done.stderr
    return (folder / "report.html").read_text(encoding="utf-8")


def test_a_copied_folder_reports_from_its_manifest_alone(report_dir, tmp_path, monkeypatch):
    copy = tmp_path / "elsewhere"
    shutil.copytree(report_dir, copy)
    (copy / "report.html").unlink()
    manifest = json.loads((copy / "manifest.json").read_text())
    entry = manifest["scenarios"]["robot-calibration"]
    sc = scenarios.get("robot-calibration")
    assert entry["title"] == sc.title and entry["paper"] == sc.paper
    assert entry["source"] == "registry" and entry["seeds"] == {"seed": sc.params["seed"]}
    assert entry["figures"] == ["robot-calibration.png"]

    # in this process, with every registry function raising
    def refuse(*args, **kwargs):
        raise AssertionError("the report consulted the scenario registry")

    for name in ("get", "ids", "all_scenarios"):
        monkeypatch.setattr(scenarios.registry, name, refuse)
        monkeypatch.setattr(scenarios, name, refuse)
    monkeypatch.setattr(scenarios.registry, "_REGISTRY", None)
    pages = [write_report(copy).read_text(encoding="utf-8")]
    monkeypatch.undo()
    pages.append(_report_in_a_fresh_interpreter_without_the_registry(copy))
    for page in pages:
        text = page.replace("&#x27;", "'")
        assert sc.title in text and sc.paper in text
        for key, value in sc.params.items():  # every parameter, named and valued
            assert f'<th class="key">{key}</th>' in page
            assert html.escape(format_value(value)) in page
        assert page.count("<img ") == 1 and "robot-calibration.png" in page
        assert 'id="claims"' in page  # a paper scenario: the ledger follows
        assert str(copy) in page


def test_every_scenario_of_a_copied_folder_keeps_title_params_and_figures(tmp_path):
    import matplotlib.pyplot as plt

    from servocell.reproduce import run_scenarios
    from servocell.scenarios.registry import Scenario, ScenarioResult

    def run(params):
        figs = {name: plt.figure() for name in params["figures"]}
        return ScenarioResult({"x": params["gain"]}, figs)

    made = [
        Scenario("one", "First & <one>", {"gain": 0.25, "figures": ["", "b", "a"]}, run, "Sec. 1"),
        Scenario("one-two", "Second", {"gain": 2, "figures": [""], "seed": 7}, run),
    ]
    run_scenarios(made, tmp_path / "made")
    copy = tmp_path / "copy"
    shutil.copytree(tmp_path / "made", copy)
    (copy / "report.html").unlink()
    page = _report_in_a_fresh_interpreter_without_the_registry(copy)
    assert "First &amp; &lt;one&gt;" in page and "Second" in page and "Sec. 1" in page
    assert page.count('<th class="key">gain</th>') == 2 and '<th class="key">seed</th>' in page
    # figures by the manifest: one.png first, then one-a, one-b; one-two.png its own
    alts = re.findall(r'<img src="data:image/png;base64,[^"]+" alt="([^"]+)"', page)
    assert alts == ["one figure", "one figure a", "one figure b", "one-two figure"]
    assert json.loads((copy / "manifest.json").read_text())["scenarios"]["one"]["source"] == "api"
    assert 'id="claims"' not in page  # not paper scenarios: no claims ledger


def test_a_folder_without_manifest_still_gets_a_report(report_dir, tmp_path):
    old = tmp_path / "old"
    shutil.copytree(report_dir, old)
    (old / "manifest.json").unlink()
    page = write_report(old).read_text(encoding="utf-8")
    assert "has no <code>manifest.json</code>" in page
    assert "parameters and seeds are not recorded" in page
    # the metrics and the figure (matched by name) are still there
    assert "rms_error_after_m" in page and page.count("<img ") == 1
    assert "(no manifest entry)" in page and '<th class="key">noise_m</th>' not in page
    # a manifest that lacks one scenario of metrics.json says which
    data = json.loads((report_dir / "metrics.json").read_text())
    (old / "metrics.json").write_text(json.dumps({**data, "extra": {"x": 1}}))
    shutil.copy(report_dir / "manifest.json", old / "manifest.json")
    page = write_report(old).read_text(encoding="utf-8")
    assert "Not described in <code>manifest.json</code>" in page
    assert '<th class="key">noise_m</th>' in page
    assert re.search(r"metrics only\): <code>extra</code>", page)


def test_manifest_text_is_escaped_and_missing_figures_are_named(tmp_path):
    from servocell.manifest import record_scenario, scenario_entry

    (tmp_path / "metrics.json").write_text(json.dumps({"<i>s</i>": {"runs": [{"a": 1}]}}))
    entry = scenario_entry(
        title="<script>alert(1)</script>",
        paper="Sec. <b>2</b> & more",
        params={"<p>": "</td><script>", "inf_bound": float("inf")},
        figures=["<i>s</i>.png", "gone<i>.png"],
        source="config",
        config={"file": "<x>.toml", "sha256": "ab" * 32},
    )
    record_scenario(tmp_path, "<i>s</i>", entry)
    with pytest.warns(UserWarning, match="not a plain file name"):
        page = write_report(tmp_path).read_text()
    assert "<script>" not in page and "<b>" not in page and "<i>" not in page
    assert "&lt;script&gt;alert(1)&lt;/script&gt;" in page
    assert "Sec. &lt;b&gt;2&lt;/b&gt; &amp; more" in page
    assert "&lt;/td&gt;&lt;script&gt;" in page and "<td>inf</td>" in page
    assert "is listed in manifest.json but is not in this folder" in page  # gone<i>.png
    assert "figure <code>&lt;i&gt;s&lt;/i&gt;.png</code> skipped" in page  # holds a '/'
    assert 'id="claims"' not in page  # no paper scenario here: no ledger


def test_text_is_escaped_and_unregistered_entries_are_shown(tmp_path):
    (tmp_path / "metrics.json").write_text(
        json.dumps({"<b>x</b>": {"note": "<script>alert(1)</script>", "runs": [{"a": 1}]}})
    )
    page = write_report(tmp_path).read_text()
    assert "<script>" not in page and "<b>x</b>" not in page
    assert "&lt;script&gt;alert(1)&lt;/script&gt;" in page


def test_figures_go_to_the_longest_matching_id(tmp_path):
    for name in ["fig11.png", "fig11-variants.png", "fig11-mismatch.png", "fig11-mismatch-a.png"]:
        (tmp_path / name).write_bytes(b"")
    found = find_figures(tmp_path, ["fig11", "fig11-mismatch"])
    assert [n for n, _ in found["fig11"]] == ["", "variants"]
    assert [n for n, _ in found["fig11-mismatch"]] == ["", "a"]


def test_metrics_tables_number_format_and_markdown():
    html = metrics_html(
        {
            "runs": [{"zeta": 0.5, "settling_time_s": None}, {"zeta": 1.0, "extra": {"k": 2}}],
            "variants": {"step": {"e_m": 4.404e-05}, "quintic": {"e_m": 1.0}},
            "nested": {"a": 1, "b": {"c": 3}},
            "elapsed_s": 1.0,
        }
    )
    # runs: one row per run, union of keys (nested dicts flattened) as columns
    assert re.search(r"<th>zeta</th><th>settling_time_s</th><th>extra\.k</th>", html)
    # header + rows: runs (2), variants as a table (2), scalars (nested flattened: 2)
    assert html.count("<tr>") == 3 + 3 + 3
    assert "nested.a" in html and "nested.b.c" in html and "elapsed_s" not in html
    assert re.search(r"<th>variants</th><th>e_m</th>", html)
    assert format_number(4.404109906e-05) == "4.404e-5"
    assert format_number(20261213) == "20261213"
    assert format_number(24.893534) == "24.89"
    assert format_number(None) == "\u2014" and format_number(True) == "true"
    md = render_markdown(
        "# T\n\ntext *em* and `a|b` <x>\n\n| h1 | h2 |\n|---|---|\n| `fig11` | **y** \\| z |\n"
    )
    assert "<h3" in md.html and "<em>em</em>" in md.html and "&lt;x&gt;" in md.html
    assert re.search(r"<td><code>fig11</code></td>\s*<td><strong>y</strong> \| z</td>", md.html)
    assert "<code>a|b</code>" in md.html
    assert len(md.rows) == 1
    # raw HTML is text; links are shown, never followed (the page is offline)
    md = render_markdown(
        "<script>alert(1)</script>\n\n[doc](https://x.org/a?b=1&c=2) and "
        '[bad](javascript:alert(1)) <img src=x onerror="y">\n\n# `fig11` & <b>\n'
    )
    assert "<script" not in md.html and "<img" not in md.html and "<a " not in md.html
    assert "&lt;script&gt;alert(1)&lt;/script&gt;" in md.html
    assert 'doc (<span class="url">https://x.org/a?b=1&amp;c=2</span>)' in md.html
    assert md.headings == [("md-fig11-b", "`fig11` & <b>")]
    assert '<h3 id="md-fig11-b"><code>fig11</code> &amp; &lt;b&gt;</h3>' in md.html


# --- the page in a browser -----------------------------------------------------------


def _sync_playwright():
    if not CHROMIUM.exists():
        pytest.fail(
            f"Chromium could not be had: {CHROMIUM} does not exist. `make test` installs "
            "Debian's chromium (apt-get install chromium, as root); install it and rerun."
        )
    try:
        from playwright.sync_api import sync_playwright
    except ImportError as exc:
        pytest.fail(f"Playwright for Python is missing ({exc}): pip install -e '.[dev]'")
    return sync_playwright


def test_report_renders_in_chromium_with_all_images_and_no_console_errors(report_dir, tmp_path):
    sync_playwright = _sync_playwright()
    problems: list[str] = []
    with sync_playwright() as pw:
        context = pw.chromium.launch_persistent_context(
            str(tmp_path / "profile"),  # a fresh user-data dir
            executable_path=str(CHROMIUM),
            headless=True,
            args=CHROMIUM_ARGS,
            offline=True,
        )
        try:
            page = context.new_page()
            page.on(
                "console",
                lambda m: (
                    problems.append(f"console {m.type}: {m.text}")
                    if m.type in {"error", "warning"}
                    else None
                ),
            )
            page.on("pageerror", lambda e: problems.append(f"page error: {e}"))
            page.on("requestfailed", lambda r: problems.append(f"request failed: {r.url[:80]}"))
            page.goto((report_dir / "report.html").as_uri(), wait_until="load")
            state = page.evaluate(
                """() => {
                    const imgs = Array.from(document.images);
                    return {
                        title: document.title,
                        sections: Array.from(document.querySelectorAll('section'))
                            .map(s => s.id),
                        images: imgs.map(i => ({alt: i.alt, complete: i.complete,
                                               w: i.naturalWidth, h: i.naturalHeight,
                                               shown: i.getBoundingClientRect().width})),
                        tables: document.querySelectorAll('table').length,
                        height: document.body.scrollHeight,
                    };
                }"""
            )
        finally:
            context.close()
    assert problems == []
    assert state["title"] == "servocell report"
    assert state["sections"] == ["sc-robot-calibration", "claims"]
    pngs = sorted(report_dir.glob("*.png"))
    assert len(state["images"]) == len(pngs) >= 1
    for img in state["images"]:
        assert img["complete"] and img["w"] > 0 and img["h"] > 0, img
        assert img["shown"] > 0, img
    assert state["tables"] >= 4  # summary, parameters, metrics, ledger
    assert state["height"] > 1000


# --- Ctrl-C ---------------------------------------------------------------------------


@pytest.fixture
def interrupting_scenario():
    @register("test-interrupt", "raises KeyboardInterrupt", {})
    def _interrupt(params):
        raise KeyboardInterrupt

    try:
        yield "test-interrupt"
    finally:
        scenarios.registry._REGISTRY.pop("test-interrupt")


def _assert_first_intact_second_absent(out: Path) -> None:
    assert (out / "robot-calibration.png").stat().st_size > 1000
    data = json.loads((out / "metrics.json").read_text())
    assert set(data) == {"robot-calibration"}
    assert not list(out.glob("test-interrupt*"))
    assert not list(out.glob(".*.tmp"))  # no half-written file left behind


def test_keyboard_interrupt_keeps_finished_scenarios(tmp_path, interrupting_scenario):
    with pytest.raises(KeyboardInterrupt):
        reproduce(["robot-calibration", interrupting_scenario], tmp_path)
    _assert_first_intact_second_absent(tmp_path)


def test_cli_exits_130_on_ctrl_c_without_traceback(tmp_path, interrupting_scenario):
    # one process: the first has finished when the second is interrupted
    args = ["reproduce", "robot-calibration", interrupting_scenario, "--jobs", "1"]
    result = runner.invoke(app, [*args, "--out", str(tmp_path)])
    assert result.exit_code == 130, result.output
    assert "interrupted" in result.output and "Traceback" not in result.output
    assert "robot-calibration" in result.output  # the finished one was reported
    _assert_first_intact_second_absent(tmp_path)


def test_the_contents_stay_one_click_away(tmp_path):
    (tmp_path / "metrics.json").write_text(json.dumps({"a": {"x": 1.0}}))
    page = write_report(tmp_path).read_text()
    assert '<nav class="toc" id="contents">' in page
    # a link fixed to the window (CSS position: fixed) leads back to it
    assert 'class="to-contents" href="#contents"' in page and "position: fixed" in page
