"""One name per quantity: retired names stay out of the source.

:data:`servocell.names.RENAMED` lists each retired identifier with the name the
quantity keeps; none may come back in ``src/`` as an identifier, an attribute, a
keyword or a string key (``"frame_sigma_m"``).
"""

from __future__ import annotations

import io
import re
import tokenize
from pathlib import Path

import pytest

from servocell.config.file import MOVED
from servocell.names import RENAMED, renamed_hint

SRC = Path(__file__).resolve().parents[1] / "src" / "servocell"
NAMES_MODULE = SRC / "names.py"


def uses(old: str) -> list[str]:
    """``file:line`` of every token of ``src/`` that is ``old`` or a string naming it.

    The old cell-file keys the loader refuses with where they moved
    (:data:`servocell.config.file.MOVED`) are history, not uses.
    """
    word = re.compile(rf"(?<![\w]){re.escape(old)}(?![\w])")
    found = []
    for path in sorted(SRC.rglob("*.py")):
        if path == NAMES_MODULE:
            continue
        tokens = tokenize.generate_tokens(io.StringIO(path.read_text(encoding="utf-8")).readline)
        for tok in tokens:
            if (tok.type == tokenize.NAME and tok.string == old) or (
                tok.type == tokenize.STRING
                and word.search(tok.string)
                and tok.string.strip("\"'") not in MOVED
            ):
                found.append(f"{path.relative_to(SRC)}:{tok.start[0]}")
    return found


@pytest.mark.parametrize("old", sorted(RENAMED))
def test_a_retired_name_does_not_come_back(old):
    assert uses(old) == [], f"{old} is retired: use {RENAMED[old]}"


def test_the_new_names_are_in_use_and_not_retired():
    for new in set(RENAMED.values()):
        assert new not in RENAMED
        assert uses(new), f"{new} is used nowhere in src/"


def test_the_scan_finds_names_and_string_keys(tmp_path, monkeypatch):
    probe = tmp_path / "servocell"
    probe.mkdir()
    (probe / "a.py").write_text('x = {"frame_sigma_m": 1}\nframe_sigma = 2\nframe_sigmas = 3\n')
    monkeypatch.setattr(f"{__name__}.SRC", probe)
    assert uses("frame_sigma_m") == ["a.py:1"]
    assert uses("frame_sigma") == ["a.py:2"]


def test_the_hint_names_the_new_name():
    assert renamed_hint("frame_sigma_m") == " (renamed to frame_noise_m)"
    assert renamed_hint("frame_noise_m") == ""
