"""A sweep's report in a real browser: brushing a range of a factor selects exactly its samples.

The sweep is real (``servocell sweep``, 40 samples of a narrow camera view, so a
third of them fail); the page is opened offline in headless chromium and a range
of ``phi_deg`` is brushed by dragging the mouse across its column, as a user does.
What the page then marks is read back (the points Plotly draws highlighted in
every panel, the list of failing samples) and compared with the set computed here
from ``results.parquet``.
"""

from __future__ import annotations

import numpy as np
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from report.test_sweep import SWEEP as NARROW
from servocell.cli import app
from test_report import CHROMIUM, CHROMIUM_ARGS, _sync_playwright, watch_page

runner = CliRunner()

# test_sweep's narrow view (a third of the samples fail), with a third factor
SWEEP = (
    NARROW
    + """[parameters.tau_in_s]
distribution = "uniform"
low = 0.008
high = 0.012
"""
)
#: the dragged part of phi_deg's axis (fractions of its length): the right side,
#: where the reference point leaves the narrow view, so failing samples are in it
DRAG = (0.55, 0.97)


@pytest.fixture(scope="module")
def sweep_folder(tmp_path_factory):
    root = tmp_path_factory.mktemp("brush")
    (root / "brush.toml").write_text(SWEEP)
    out = root / "out"
    result = runner.invoke(
        app, ["sweep", str(root / "brush.toml"), "--out", str(out), "--workers", "1"]
    )
    assert result.exit_code == 0, result.output
    return out


def _open(pw, tmp_path, problems, requests):
    context = pw.chromium.launch_persistent_context(
        str(tmp_path / "profile"),
        executable_path=str(CHROMIUM),
        headless=True,
        args=CHROMIUM_ARGS,
        offline=True,
        viewport={"width": 1300, "height": 1000},
    )
    page = context.new_page()
    watch_page(page, problems)
    page.on("request", lambda r: requests.append(r.url))
    return context, page


#: the axis of phi_deg in a scatter panel (not its histogram), its place on the page
_AXIS = """() => {
    const spec = JSON.parse(document.getElementById('sweep-plot-spec').textContent);
    const gd = document.getElementById('sweep-plot');
    const fl = gd._fullLayout;
    const names = Object.keys(spec.axis_factor).filter(
        (x) => spec.axis_factor[x] === 'phi_deg'
            && gd.data.some((t) => t.type === 'scatter' && (t.xaxis || 'x') === x));
    const xa = fl['xaxis' + names[0].slice(1)];
    const ya = fl[xa.anchor.replace('y', 'yaxis')];
    const box = gd.getBoundingClientRect();
    return {name: names[0], left: box.left + xa._offset, width: xa._length,
            range: xa.range, type: xa.type, top: box.top + ya._offset, height: ya._length};
}"""

#: what the page marks: per point trace, the samples it draws and those highlighted
_MARKED = """() => {
    const gd = document.getElementById('sweep-plot');
    const points = gd.data.filter((t) => t.type === 'scatter');
    return {
        traces: points.map((t) => ({
            name: t.name, panel: (t.xaxis || 'x') + (t.yaxis || 'y'),
            drawn: t.customdata,
            marked: t.selectedpoints === null || t.selectedpoints === undefined
                ? null : t.selectedpoints.map((j) => t.customdata[j]),
        })),
        // what the browser rendered: points drawn at full opacity (the others dimmed)
        opaque: Array.from(document.querySelectorAll('#sweep-plot g.trace.scatter path.point'))
            .filter((p) => getComputedStyle(p).opacity === '1').length,
        failing: Array.from(document.querySelectorAll('#sweep-failing tr[data-sample]'))
            .map((tr) => Number(tr.dataset.sample)),
        text: document.querySelector('#sweep-selection .count')?.textContent ?? null,
        selection: window.servocellSweep.selection(),
    };
}"""


def test_brushing_a_range_of_a_factor_selects_exactly_its_samples(sweep_folder, tmp_path):
    table = pq.read_table(sweep_folder / "results.parquet").to_pydict()
    samples = np.asarray(table["sample"])
    phi = np.asarray(table["phi_deg"])
    failed = np.asarray(table["failed"], dtype=bool)
    assert 0 < failed.sum() < len(samples)  # the sweep has both kinds

    sync_playwright = _sync_playwright()
    problems: list[str] = []
    requests: list[str] = []
    with sync_playwright() as pw:
        context, page = _open(pw, tmp_path, problems, requests)
        try:
            page.goto((sweep_folder / "report.html").as_uri(), wait_until="load")
            page.wait_for_selector("#sweep-plot[data-ready=true]", timeout=30_000)
            page.locator("#plots").scroll_into_view_if_needed()
            before = page.evaluate(_MARKED)
            axis = page.evaluate(_AXIS)
            # a real drag across phi_deg's column, in the middle of a scatter panel
            x0, x1 = (axis["left"] + f * axis["width"] for f in DRAG)
            y = axis["top"] + axis["height"] / 2
            page.mouse.move(x0, y)
            page.mouse.down()
            page.mouse.move((x0 + x1) / 2, y, steps=8)
            page.mouse.move(x1, y, steps=8)
            page.mouse.up()
            page.wait_for_function("window.servocellSweep.selection().factor !== null")
            page.wait_for_timeout(300)  # the restyles after the selection
            after = page.evaluate(_MARKED)
            # double-click clears the brush
            page.mouse.dblclick((x0 + x1) / 2, y)
            page.wait_for_function("window.servocellSweep.selection().factor === null")
            page.wait_for_timeout(300)
            cleared = page.evaluate(_MARKED)
        finally:
            context.close()

    assert problems == []
    assert requests and all(u.split(":", 1)[0] in {"file", "data", "blob"} for u in requests)

    # before any brush nothing is marked, and every failing sample is drawn as failing
    for t in before["traces"]:
        assert t["marked"] is None
        expected_drawn = failed if t["name"] == "failed" else ~failed
        assert sorted(t["drawn"]) == sorted(samples[expected_drawn].tolist()), t["panel"]
    assert before["text"] is None

    # the brushed range is the dragged one (the axis is linear: pixels -> degrees)
    assert axis["type"] == "linear"
    lo_r, hi_r = axis["range"]
    per_px = (hi_r - lo_r) / axis["width"]
    sel = after["selection"]
    assert sel["factor"] == "phi_deg"
    assert sel["lo"] == pytest.approx(lo_r + DRAG[0] * (hi_r - lo_r), abs=2 * per_px)
    assert sel["hi"] == pytest.approx(lo_r + DRAG[1] * (hi_r - lo_r), abs=2 * per_px)

    # exactly the samples whose phi_deg lies in the brushed range
    inside = (phi >= sel["lo"]) & (phi <= sel["hi"])
    expected = set(samples[inside].tolist())
    assert 0 < len(expected) < len(samples)
    assert set(sel["samples"]) == expected
    panels = {t["panel"] for t in after["traces"]}
    assert len(panels) == 3 * 2  # 3 factors x 2 metrics (overshoot and final error)
    for panel in panels:
        marked = [s for t in after["traces"] if t["panel"] == panel for s in t["marked"]]
        assert sorted(marked) == sorted(expected), panel
    for t in after["traces"]:
        assert set(t["marked"]) == expected & set(t["drawn"])
    # and the browser draws them so: one opaque point per brushed sample per panel
    assert after["opaque"] == len(expected) * len(panels)

    # the failing ones among them are listed (and only they)
    failing = samples[inside & failed].tolist()
    assert failing, "the dragged range should hold failing samples"
    assert sorted(after["failing"]) == sorted(failing)
    assert after["text"].startswith(f"{len(expected)} of {len(samples)} samples with phi_deg")
    assert after["text"].endswith(f"{len(failing)} failing")

    assert cleared["selection"]["factor"] is None
    assert all(t["marked"] is None for t in cleared["traces"])
    assert cleared["failing"] == []
