"""Atomic output, the NaN guard and figure rendering."""

import io
import json
import os
from pathlib import Path

import numpy as np
import pytest

from servocell.errors import InputError
from servocell.io import (
    MAX_TOML_BYTES,
    NonFiniteOutputError,
    OutputFileError,
    atomic_write_json,
    ensure_writable_folder,
    figure_png,
    merge_json,
    read_json_object,
    read_toml,
)


def test_nan_is_refused_and_nothing_is_written(tmp_path):
    path = tmp_path / "m.json"
    with pytest.raises(NonFiniteOutputError, match=r"m\.x"):
        atomic_write_json(path, {"m": {"x": float("nan")}})
    assert not path.exists()
    assert list(tmp_path.iterdir()) == []


def test_merge_keeps_other_keys_and_converts_numpy(tmp_path):
    path = tmp_path / "metrics.json"
    merge_json(path, "a", {"v": np.float64(1.5), "ok": np.bool_(True)})
    merge_json(path, "b", {"arr": np.arange(3)})
    data = json.loads(path.read_text())
    assert data == {"a": {"v": 1.5, "ok": True}, "b": {"arr": [0, 1, 2]}}


def _merge_many(path: str, tag: str, n: int) -> None:
    for i in range(n):
        merge_json(path, f"{tag}{i}", i)


def test_concurrent_merges_lose_no_key(tmp_path):
    import multiprocessing as mp

    path = str(tmp_path / "metrics.json")
    procs = [mp.Process(target=_merge_many, args=(path, tag, 150)) for tag in "ab"]
    for p in procs:
        p.start()
    for p in procs:
        p.join(60)
    assert all(p.exitcode == 0 for p in procs)
    data = json.loads((tmp_path / "metrics.json").read_text())
    assert set(data) == {f"{t}{i}" for t in "ab" for i in range(150)}


def test_a_metrics_file_holding_nan_is_refused(tmp_path):
    path = tmp_path / "metrics.json"
    path.write_text('{"a": {"x": NaN}}')
    with pytest.raises(OutputFileError, match="NaN"):
        read_json_object(path)


@pytest.mark.parametrize(
    ("make", "why"),
    [
        (lambda p: p.write_text("x = " + "[" * 5000 + "]" * 5000), "nested"),
        (lambda p: p.write_bytes(b"\0" * (MAX_TOML_BYTES + 1)), "larger than"),
        (lambda p: os.mkfifo(p), "not a regular file"),
        (lambda p: p.mkdir(), "not a regular file"),
    ],
    ids=["deep", "huge", "fifo", "folder"],
)
def test_hostile_toml_files_are_refused_quickly(make, why, tmp_path):
    path = tmp_path / "c.toml"
    make(path)
    with pytest.raises(InputError, match=why) as exc:
        read_toml(path, "CONFIG")
    assert exc.value.field == "CONFIG"


def test_a_device_is_refused_without_reading_it():
    with pytest.raises(InputError, match="not a regular file"):
        read_toml("/dev/zero", "CONFIG")


def test_a_byte_order_mark_is_accepted(tmp_path):
    path = tmp_path / "c.toml"
    path.write_bytes("\ufeffseed = 3\n".encode())
    assert read_toml(path, "CONFIG") == {"seed": 3}


def test_an_unwritable_out_is_found_before_anything_runs(tmp_path):
    # /proc refuses new files even to root; a 0500 folder refuses them to anyone else
    targets = [Path("/proc/servocell-out")]
    if os.geteuid() != 0:
        (tmp_path / "locked").mkdir(mode=0o500)
        targets.append(tmp_path / "locked" / "new")
    for out in targets:
        with pytest.raises(InputError, match="--out: expected a writable folder"):
            ensure_writable_folder(out)
    ensure_writable_folder(tmp_path / "new" / "deeper")  # a writable parent is enough
    assert list(tmp_path.iterdir()) == []


def test_a_file_as_out_is_refused(tmp_path):
    (tmp_path / "f").write_text("x")
    with pytest.raises(InputError, match="--out: expected a folder"):
        ensure_writable_folder(tmp_path / "f")
    with pytest.raises(InputError, match="inside the file"):
        ensure_writable_folder(tmp_path / "f" / "sub")


def test_a_non_finite_value_is_named_from_the_file_it_was_bound_for(tmp_path):
    with pytest.raises(NonFiniteOutputError, match=r"^summary\.failure_rate: expected a finite"):
        atomic_write_json(tmp_path / "summary.json", {"failure_rate": float("inf")})


def _savefig_tight(fig, dpi=120) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight")
    return buf.getvalue()


def _figures():
    """Figures of the kinds the scenarios draw, and a constrained-layout one."""
    import matplotlib.pyplot as plt
    from matplotlib.figure import Figure

    t = np.linspace(0.0, 3.0, 400)
    fig1, ax = plt.subplots(3, 1, figsize=(7.5, 7.8))
    for i, a in enumerate(ax):
        a.plot(t, np.exp(-t) * np.sin(7 * t + i), label="$u_R$ (um)")
        a.set_title(f"zeta = {0.5 + i:g}; a long title of the panel", fontsize=9)
        a.legend(fontsize=7)  # loc="best": placed in the draw
        a.set_ylabel("u (um on the image plane)")
    ax[1].twinx().semilogy(t, 1.0 + t**3, "r")
    fig1.suptitle("suptitle")
    fig1.tight_layout()
    fig2 = Figure(figsize=(7.5, 4.6))  # no pyplot canvas, as image-averaging draws
    a = fig2.add_subplot(1, 1, 1)
    a.loglog([1, 2, 4, 64], [1.0, 0.7, 0.5, 0.12], "o", label="simulated")
    a.legend(fontsize=8, ncol=3, loc="upper center", bbox_to_anchor=(0.5, -0.18))
    fig2.tight_layout()
    fig3, a = plt.subplots(figsize=(5, 4))
    im = a.imshow(np.random.default_rng(0).random((40, 60)))
    a.set_aspect("equal")
    fig3.colorbar(im, ax=a, label="grey level")
    fig4, a = plt.subplots(figsize=(5, 3), layout="constrained")
    a.plot(t, t**2)
    a.set_xlabel("time (s)")
    return [fig1, fig2, fig3, fig4]


def _log_figure(seed: int):
    import matplotlib.pyplot as plt

    t = np.linspace(0.0, 2.0, 300)
    fig, ax = plt.subplots(2, 1, figsize=(7.5, 4.8))
    decay = np.exp(-(3.0 + seed) * t)
    ax[0].semilogy(t, 1e2 * decay + 1e-4, label="error (mm)")
    ax[0].legend(fontsize=7)
    ax[1].loglog(t[1:], 1.0 / t[1:] ** (1 + seed))
    ax[1].set_title("the same $10^k$ tick labels as the panel above")
    fig.tight_layout()
    return fig


def test_figures_in_a_row_each_give_savefigs_bytes():
    """One figure after another (the measuring renderer re-made for the draw, one
    mathtext parser for every figure): each PNG is still savefig's, and each canvas
    keeps a renderer of its own figure's size."""
    import matplotlib.pyplot as plt

    figs = [_log_figure(seed) for seed in (0, 1, 0)]
    wants = [_savefig_tight(f) for f in figs]
    for fig, want in zip(figs, wants, strict=True):
        assert figure_png(fig) == want
        assert figure_png(fig) == want  # twice: nothing of the first save is left
    assert wants[0] == wants[2] != wants[1]
    for fig in figs:
        r = fig.canvas.get_renderer()
        assert (r.width, r.height) == fig.canvas.get_width_height(physical=True)
        plt.close(fig)


def test_figure_png_is_savefig_tight_byte_for_byte():
    import matplotlib.pyplot as plt

    for fig in _figures():
        engine, dpi, canvas = fig.get_layout_engine(), fig.dpi, fig.canvas
        want = _savefig_tight(fig)
        got = figure_png(fig)
        assert got[:8] == b"\x89PNG\r\n\x1a\n"
        assert got == want
        # the figure is left as it was: a second save (either way) is the same
        assert fig.get_layout_engine() is engine and fig.dpi == dpi and fig.canvas is canvas
        assert _savefig_tight(fig) == want
        plt.close(fig)


def _math_figure():
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(3.0, 2.0))
    ax.set_title(r"$x_{a} + \sin y$")
    ax.plot([1.0, 2.0])
    return fig


def test_the_shared_parser_follows_the_mathtext_settings():
    """A parse is cached by expression, dpi and font only: after a figure under the
    default settings, one under another ``mathtext.default`` is still savefig's."""
    import matplotlib as mpl
    import matplotlib.pyplot as plt

    first = _math_figure()
    figure_png(first)
    with mpl.rc_context({"mathtext.default": "regular"}):
        fig = _math_figure()
        want = _savefig_tight(fig)
        assert figure_png(fig) == want
    assert want != _savefig_tight(first)  # the setting shows in the pixels
    plt.close("all")


def test_a_thread_does_not_draw_with_another_threads_parses():
    """matplotlib keeps FreeType fonts per thread; a parse holds the fonts it used, so
    the parser figure_png shares is one per thread."""
    import threading

    import matplotlib.pyplot as plt
    from matplotlib.backends.backend_agg import RendererAgg

    from servocell.io import _shared_mathtext_parser

    fig = _math_figure()
    figure_png(fig)
    mine = _shared_mathtext_parser(RendererAgg(1, 1, 72))
    other = []
    t = threading.Thread(
        target=lambda: other.append(_shared_mathtext_parser(RendererAgg(1, 1, 72)))
    )
    t.start()
    t.join()
    assert other[0] is not mine
    assert _shared_mathtext_parser(RendererAgg(1, 1, 72)) is mine
    plt.close(fig)


def test_a_draw_event_asking_for_the_renderer_keeps_the_drawing():
    """A draw_event callback (a blitting widget's, say) calls canvas.get_renderer()
    during the save: the renderer is re-made once per save, not wiped by that call."""
    import matplotlib.pyplot as plt

    fig = _math_figure()
    fig.canvas.mpl_connect("draw_event", lambda event: event.canvas.get_renderer())
    want = _savefig_tight(fig)
    assert figure_png(fig) == want
    plt.close(fig)
