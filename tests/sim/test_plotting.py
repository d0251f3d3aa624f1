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
