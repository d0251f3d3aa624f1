"""The report's figure writers: the PNG writer keeps savefig's pixels, the GIF's shared palette
maps every colour to its nearest entry, the blitted animation frames are full redraws."""

from __future__ import annotations

from types import SimpleNamespace

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from PIL import Image, ImageSequence  # noqa: E402

from amgc.sim import plotting  # noqa: E402


def _figure():
    t = np.linspace(0.0, 10.0, 2001)
    fig, axes = plt.subplots(3, 1, figsize=(6, 6), sharex=True)
    for i, ax in enumerate(axes):
        for k in range(3):
            ax.plot(t, np.sin((k + 1) * t) * np.exp(-t / (i + 2)), lw=1.0, label=f"run {k}")
        ax.set_ylabel(f"$e^p_{i}$ [m]")
        ax.grid(True, alpha=0.3)
    axes[0].legend(loc="best", fontsize=8)
    axes[-1].set_xlabel("t [s]")
    fig.suptitle("a comparison")
    fig.tight_layout()
    return fig


def test_save_figure_writes_the_pixels_savefig_draws(tmp_path):
    ours, theirs = tmp_path / "ours.png", tmp_path / "theirs.png"
    plotting.save_figure(_figure(), ours, dpi=90)
    fig = _figure()
    fig.savefig(theirs, dpi=90)
    plt.close(fig)
    a, b = Image.open(ours), Image.open(theirs)
    assert a.mode == "RGB" and a.size == b.size == (540, 540)
    assert np.array_equal(np.asarray(a), np.asarray(b.convert("RGB")))
    assert a.info["dpi"] == pytest.approx((90, 90), abs=0.01)


def test_save_figure_keeps_the_alpha_of_a_transparent_figure(tmp_path):
    fig = _figure()
    fig.patch.set_alpha(0.0)
    for ax in fig.axes:
        ax.patch.set_alpha(0.0)
    plotting.save_figure(fig, tmp_path / "clear.png", dpi=50)
    im = Image.open(tmp_path / "clear.png")
    assert im.mode == "RGBA" and np.asarray(im)[..., 3].min() == 0


def test_palette_frames_map_every_colour_to_its_nearest_palette_entry():
    rng = np.random.default_rng(3)
    colours = rng.integers(0, 256, size=(300, 3), dtype=np.uint8)  # more colours than a GIF palette holds
    frames = []
    for _ in range(4):
        rgb = colours[rng.integers(0, len(colours), size=(20, 30))]
        frames.append(np.concatenate([rgb, np.full((20, 30, 1), 255, np.uint8)], axis=2))
    frames[1][:5] = frames[0][:5]  # unchanged pixels come from the first frame's look-up
    images = plotting._palette_frames(frames)
    palette = np.array(images[0].getpalette()[: 3 * 256]).reshape(-1, 3)
    assert len(images) == 4 and all(im.mode == "P" and im.getpalette() == images[0].getpalette() for im in images)
    for im, f in zip(images, frames):
        idx = np.asarray(im)
        src = f[..., :3].reshape(-1, 1, 3).astype(int)
        dist = ((src - palette[None, :, :]) ** 2).sum(axis=2)
        assert np.array_equal(dist[np.arange(dist.shape[0]), idx.ravel()], dist.min(axis=1))
    # frames of fewer colours than a palette holds come back exactly
    few = [np.concatenate([colours[:40][rng.integers(0, 40, size=(20, 30))], np.full((20, 30, 1), 255, np.uint8)], 2)
           for _ in range(3)]
    for im, f in zip(plotting._palette_frames(few), few):
        assert np.array_equal(np.asarray(im.convert("RGB")), f[..., :3])


def _fake_run(robot, n=400):
    """A run-like object for :func:`plotting.animate`: the arm moving between two poses."""
    t = np.linspace(0.0, 4.0, n)
    q = np.deg2rad(np.array([-10.0, 70.0, -90.0, -70.0]))[None, :] + np.outer(t / 4.0, [0.6, -0.4, 0.5, 0.3])
    tip = np.array([plotting.arm_points(robot, qk)[-1] for qk in q])
    return SimpleNamespace(t=t, q=q, tip_position=tip, tip_position_desired=tip + 0.05, meta={"label": "MGC"})


def test_animation_frames_are_the_full_redraws_of_each_instant(tmp_path, monkeypatch):
    """Blitting draws the moving artists over the static part drawn once; each frame is the
    figure a full draw gives at that instant (away from the legend, which a full draw paints
    over the moving artists and the blit under them)."""
    import amgc

    robot = amgc.robots.heavy_duty_4r()
    run = _fake_run(robot)
    frames = {"blit": [], "full": []}
    palette_frames = plotting._palette_frames

    def keep(kind):
        def keep_frames(fs):
            frames[kind].extend(np.array(f[..., :3]) for f in fs)
            return palette_frames(fs)
        return keep_frames

    monkeypatch.setattr(plotting, "_palette_frames", keep("blit"))
    path = plotting.animate(run, robot, tmp_path / "a.gif", frames=5)
    gif = [np.asarray(f.convert("RGB")) for f in ImageSequence.Iterator(Image.open(path))]
    assert len(gif) == 5 and gif[0].shape == (400, 480, 3)
    assert not np.array_equal(gif[0], gif[-1])

    # the same animation with nothing animated and a whole draw per frame
    real_plot, real_title = plt.Axes.plot, plt.Axes.set_title
    monkeypatch.setattr(plt.Axes, "plot", lambda self, *a, animated=False, **k: real_plot(self, *a, **k))
    monkeypatch.setattr(plt.Axes, "set_title", lambda self, *a, animated=False, **k: real_title(self, *a, **k))
    monkeypatch.setattr(plt.Axes, "draw_artist",
                        lambda self, a: self.figure.canvas.draw() if a.__class__.__name__ == "Text" else None)
    monkeypatch.setattr(plotting, "_palette_frames", keep("full"))
    plotting.animate(run, robot, tmp_path / "b.gif", frames=5)
    assert len(frames["blit"]) == len(frames["full"]) == 5
    away = np.ones(gif[0].shape[:2], bool)
    away[:80, :130] = False  # the legend's corner (upper left)
    for j, (blit, whole) in enumerate(zip(frames["blit"], frames["full"])):
        assert np.array_equal(blit[away], whole[away]), j
        assert not np.array_equal(blit, frames["blit"][0]) or j == 0


def _log_figure(layout: str):
    """Log and linear panels, a 'best' legend, mathtext and Unicode labels; laid out by
    ``tight_layout()`` now (``"now"``) or by the tight layout engine in the draw (``"draw"``)."""
    t = np.linspace(0.0, 120.0, 12001)
    fig, axes = plt.subplots(2, 2, figsize=(8, 5), sharex="col", dpi=90)
    for j in range(2):
        for k in range(4):
            axes[0, j].plot(t, np.exp(-t / (5 + 10 * k)) + 1e-9, lw=0.9, label=f"body {k + 1} (‖L̂(0)‖ = {k:.3g})")
            axes[1, j].plot(t, 1.1 + 0.004 * np.sin(t / (k + 1)), lw=0.9, label=f"λ_max, body {k + 1}")
        plotting.log_axis(axes[0, j])
        axes[0, j].legend(fontsize=7)
        axes[1, j].legend(fontsize=7, loc="best")
        axes[1, j].set_xlabel("t [s]")
        axes[0, j].set_ylabel("$e^o$ [deg]")
    fig.suptitle("a log comparison")
    if layout == "now":
        fig.tight_layout()
    else:
        fig.set_layout_engine("tight", rect=None)
    return fig


def test_save_figure_lays_out_and_draws_once_what_tight_layout_and_savefig_draw(tmp_path):
    """The layout done in save_figure's single draw (cached text metrics, in-view tick locators,
    legends inside their axes left out of the layout) gives savefig's pixels of the figure laid
    out by tight_layout(); drawn again once the caches are warm, the same bytes."""
    fig = _log_figure("now")
    fig.savefig(tmp_path / "theirs.png", dpi=90)
    plt.close(fig)
    for name in ("ours.png", "again.png"):
        plotting.save_figure(_log_figure("draw"), tmp_path / name, dpi=90)
    ours, theirs = np.asarray(Image.open(tmp_path / "ours.png")), np.asarray(Image.open(tmp_path / "theirs.png"))
    assert np.array_equal(ours, theirs[..., :3])
    assert (tmp_path / "ours.png").read_bytes() == (tmp_path / "again.png").read_bytes()
    assert plotting._TEXT_CACHES["extent"] and plotting._TEXT_CACHES["layout"]


def test_a_changed_private_text_path_falls_back_to_aggs_own(tmp_path, monkeypatch):
    """The cached text path repeats matplotlib's Agg text drawing on its private functions; with a
    release whose private glyph function takes another signature (and whose Agg ``draw_text``
    calls it so), the renderer draws text by Agg's ``draw_text`` (the same pixels) from then on."""
    import types

    from matplotlib.backends.backend_agg import RendererAgg

    original, agg_draw_text = RendererAgg._draw_text_glyphs_and_boxes, RendererAgg.draw_text

    def changed(self, gc, x, y, angle, glyphs, boxes, *, new_argument):
        return original(self, gc, x, y, angle, glyphs, boxes)

    def new_agg_draw_text(self, *args, **kwargs):  # the release's own draw_text, which knows its function
        self._draw_text_glyphs_and_boxes = types.MethodType(original, self)
        try:
            return agg_draw_text(self, *args, **kwargs)
        finally:
            del self._draw_text_glyphs_and_boxes

    monkeypatch.setattr(RendererAgg, "_draw_text_glyphs_and_boxes", changed)
    monkeypatch.setattr(RendererAgg, "draw_text", new_agg_draw_text)
    monkeypatch.setitem(plotting._LAYOUT_API, "on", True)
    ours, theirs = tmp_path / "ours.png", tmp_path / "theirs.png"
    plotting.save_figure(_figure(), ours, dpi=90)
    assert plotting._LAYOUT_API["on"] is False
    fig = _figure()
    fig.savefig(theirs, dpi=90)
    plt.close(fig)
    assert np.array_equal(np.asarray(Image.open(ours)), np.asarray(Image.open(theirs).convert("RGB")))


def test_in_view_locator_gives_the_ticks_the_axis_draws():
    fig, axes = plt.subplots(1, 3)
    axes[0].plot([-3.0, 63.0], [1e-11, 2.0])
    plotting.log_axis(axes[0])
    axes[1].plot([0.0, 1.0], [0.101, 0.1043])
    axes[2].plot([1e-3, 5.0], [1.0, 2.0])
    plotting.log_axis(axes[2], "x")
    fig.canvas.draw()
    for ax in axes:
        for axis in (ax.xaxis, ax.yaxis):
            drawn = sorted(tick.get_loc() for tick in axis._update_ticks())
            plain = (axis.get_majorticklocs(), axis.get_minorticklocs())
            for get, put in ((axis.get_major_locator, axis.set_major_locator),
                             (axis.get_minor_locator, axis.set_minor_locator)):
                put(plotting.InViewLocator(get()))
            inview = (axis.get_majorticklocs(), axis.get_minorticklocs())
            assert sum(len(x) for x in inview) == len(drawn) < sum(len(x) for x in plain)
            assert sorted(tick.get_loc() for tick in axis._update_ticks()) == drawn
    plt.close(fig)


def test_unicode_log_labels_read_as_the_mathtext_ones():
    from matplotlib.ticker import LogFormatterSciNotation

    fig, ax = plt.subplots()
    ax.set_yscale("log")
    ax.set_ylim(0.09, 0.21)  # few decades: the minor ticks are labelled too
    ours, theirs = plotting.UnicodeLogFormatter(labelOnlyBase=False), LogFormatterSciNotation(labelOnlyBase=False)
    for f in (ours, theirs):
        f.set_axis(ax.yaxis)
        f.set_locs()
    values = [1e-11, 0.01, 0.1, 0.2, 1.0, 1e3, 3e5]
    times = "\u2009×\u2009"  # mathtext's spacing around a binary operator
    assert [ours(v) for v in values] == ["10⁻¹¹", "10⁻²", "10⁻¹", f"2{times}10⁻¹", "10⁰", "10³", f"3{times}10⁵"]
    assert all(theirs(v).startswith("$") for v in values)
    assert plotting.mathtext_to_unicode("$\\mathdefault{-10^{3}}$") == "−10³"
    assert plotting.mathtext_to_unicode("t [s]") == "t [s]"
    plt.close(fig)


def test_write_png_round_trips_rgb_and_rgba(tmp_path):
    rng = np.random.default_rng(0)
    for c in (3, 4):
        pixels = rng.integers(0, 256, size=(17, 23, c), dtype=np.uint8)
        plotting.write_png(tmp_path / f"p{c}.png", pixels, dpi=110)
        im = Image.open(tmp_path / f"p{c}.png")
        assert im.mode == ("RGB" if c == 3 else "RGBA") and np.array_equal(np.asarray(im), pixels)
        assert im.info["dpi"] == pytest.approx((110, 110), abs=0.01)
    with pytest.raises(ValueError, match="pixels"):
        plotting.write_png(tmp_path / "bad.png", np.zeros((4, 4, 2), np.uint8), dpi=110)
