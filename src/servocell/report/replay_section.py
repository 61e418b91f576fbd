"""The report's 3-D replay section: each 6-DOF stage's run, played in the page.

Reads each stage's ``<id>-replay.json`` (:mod:`servocell.replay`, written at run time)
through :func:`servocell.replay.read_replay`, embeds it as JSON data, and
once per page the viewer (``replay.js``, beside this file) with three.js, bundled
by ``make js`` from npm into ``vendor/three.bundle.js`` with its ``LICENSE`` (shown
in the page). Nothing is fetched: the page works offline. Beside the 3-D view, the
stage's "what the camera saw" figures (``<id>-camera-<k>.png``); a click on one
moves the replay to its instant.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from html import escape
from importlib import resources
from pathlib import Path
from typing import Any

from servocell.folder import FolderFileRefused, skipped
from servocell.replay import REPLAY_FILE, read_replay
from servocell.report.figures import Figure, figures_html

__all__ = ["CAMERA_FIGURE_PREFIX", "REPLAY_CSS", "SECTION_ID", "replay_section"]

SECTION_ID = "replay"
#: A stage's camera figures are named ``camera-<k>`` (file ``<id>-camera-<k>.png``).
CAMERA_FIGURE_PREFIX = "camera-"

REPLAY_CSS = """
.replay { border: 1px solid var(--line); padding: .6rem; margin: 1rem 0; }
.replay-body { display: flex; flex-wrap: wrap; gap: .8rem; align-items: flex-start; }
.replay-canvas { flex: 3 1 520px; min-width: 320px; }
.replay-canvas canvas { display: block; max-width: 100%; border: 1px solid var(--line); }
.replay-side { flex: 1 1 260px; max-height: 560px; overflow-y: auto; }
.replay-side figure { margin: 0 0 .6rem 0; cursor: pointer; }
.replay-side img { max-width: 100%; }
.replay-controls { display: flex; gap: .6rem; align-items: center; margin-top: .4rem;
  flex-wrap: wrap; }
.replay-slider { flex: 1 1 300px; }
.replay-time { font-family: monospace; font-size: .85rem; }
.replay-key span { display: inline-block; width: .8em; height: .8em; border-radius: 50%;
  margin: 0 .2em 0 .6em; vertical-align: middle; }
"""


def _asset(name: str) -> str | None:
    """A packaged text file of the report (``replay.js``, ``vendor/...``), or None if absent."""
    path = resources.files("servocell.report").joinpath(name)
    try:
        return path.read_text(encoding="utf-8")
    except (FileNotFoundError, NotADirectoryError):
        return None


def _script(js: str) -> str:
    # a script's text ends at the first "</script": never inside the bundle, but guard
    return "<script>" + js.replace("</script", "<\\/script") + "</script>"


def _data_script(element_id: str, data: Mapping[str, Any]) -> str:
    text = json.dumps(data, separators=(",", ":"), allow_nan=False).replace("<", "\\u003c")
    return f'<script type="application/json" id="{element_id}">{text}</script>'


def _controls(n_clips: Sequence[str]) -> str:
    select = ""
    if len(n_clips) > 1:
        options = "".join(
            f'<option value="{k}">{escape(name)}</option>' for k, name in enumerate(n_clips)
        )
        select = f'<select class="replay-clip" aria-label="run">{options}</select>'
    return (
        '<div class="replay-controls"><button class="replay-play" type="button">play</button>'
        '<input class="replay-slider" type="range" min="0" max="0" step="1" value="0" '
        'aria-label="frame">'
        '<select class="replay-speed" aria-label="speed"><option value="0.25">0.25x</option>'
        '<option value="1" selected>1x</option><option value="4">4x</option></select>'
        f'{select}<span class="replay-time"></span></div>'
    )


_KEY = (
    '<p class="meta replay-key">Markers:<span style="background:#1a9e3a"></span>seen by both '
    'cameras<span style="background:#f0a020"></span>by one<span style="background:#d62728">'
    "</span>by neither (the run's own visibility test, frame by frame). Blue: camera robot; "
    "green: tool robot (links from their kinematics, computed at run time); orange and brown: "
    "the left and right cameras' view frusta; purple: the tool point's path; gold: the "
    "target. Drag to orbit, scroll to zoom. Frames are evenly spaced within each stage, "
    "not in time: stage 1's search is shown faster than stages 2 and 3.</p>"
)


def _shots(sid: str, figures: Sequence[Figure], times: Mapping[str, float]) -> str:
    shots = [f for f in figures if f.name.startswith(CAMERA_FIGURE_PREFIX)]
    if not shots:
        return (
            '<p class="muted">No camera images recorded for this stage: it simulates '
            "the markers' image features, not rendered images (its figures show them).</p>"
        )
    parts = ["<h4>What the camera saw</h4>"]
    for fig in shots:
        t = times.get(fig.name)
        attr = f' data-replay-t="{t:.6g}"' if t is not None else ""
        parts.append(f'<div class="replay-shot"{attr}>{figures_html(sid, [fig])}</div>')
    return "".join(parts)


def _stage_replay(
    out_dir: Path, sid: str, k: int, figures: Sequence[Figure]
) -> tuple[str, bool] | None:
    """One stage's viewer (HTML, whether it embeds data); None when it has no replay file."""
    name = f"{sid}-{REPLAY_FILE}"
    try:
        data = read_replay(out_dir, name)
    except FileNotFoundError:
        return None
    except FolderFileRefused as err:
        return skipped("replay", err, "folder"), False
    clips = data["clips"]
    times = {
        s["figure"]: float(s["t_s"])
        for s in data.get("snapshots", [])
        if isinstance(s, Mapping)
        and isinstance(s.get("figure"), str)
        and isinstance(s.get("t_s"), (int, float))
    }
    element = f"replay-data-{k}"
    html = (
        f'<div class="replay" id="replay-{escape(sid)}" data-replay="{element}">'
        f"<h3><code>{escape(sid)}</code></h3>"
        '<div class="replay-body"><div class="replay-canvas"></div>'
        f'<div class="replay-side">{_shots(sid, figures, times)}</div></div>'
        f"{_controls([str(c.get('name', '')) for c in clips])}"
        f"{_data_script(element, data)}</div>"
    )
    return html, True


def replay_section(
    out_dir: Path, ids: Sequence[str], figures: Mapping[str, Sequence[Figure]]
) -> str:
    """The 3-D replay section (HTML) of the stages that wrote a replay; "" if none did."""
    viewers = []
    for sid in ids:
        one = _stage_replay(out_dir, sid, len(viewers), figures.get(sid, []))
        if one is not None:
            viewers.append(one)
    if not viewers:
        return ""
    parts = [
        f'<section id="{SECTION_ID}"><h2>3-D replay</h2>',
        '<p class="meta">Each 6-DOF stage\'s run as it was simulated: both robots, the '
        "stereo camera and its view, the markers and the target, played from the poses "
        "and visibility flags the run wrote into this folder.</p>",
        _KEY,
        *(html for html, _ in viewers),
    ]
    if any(has_data for _, has_data in viewers):
        three, viewer = _asset("vendor/three.bundle.js"), _asset("replay.js")
        if three is None or viewer is None:
            parts.append(
                '<p class="missing">The 3-D viewer is not installed with this servocell '
                "(three.js is bundled at install time by <code>make js</code>, from npm): "
                "the replay's data is in the page but cannot be drawn.</p>"
            )
        else:
            licence = _asset("vendor/three.LICENSE") or ""
            parts.append(
                "<details><summary>three.js (MIT licence), bundled in this page</summary>"
                f'<pre class="config">{escape(licence)}</pre></details>'
            )
            parts += [_script(three), _script(viewer)]
    parts.append("</section>")
    return "\n".join(parts)
