"""Figures of runs, laid out as the paper's panels; one or several runs overlaid."""

from __future__ import annotations

from typing import Sequence

import matplotlib

if matplotlib.get_backend().lower() not in ("agg", "pdf", "svg", "cairo") and not matplotlib.is_interactive():
    try:  # headless machines: never try to open a window
        import os

        if not os.environ.get("DISPLAY"):
            matplotlib.use("Agg")
    except Exception:  # pragma: no cover
        pass
import matplotlib.pyplot as plt
import numpy as np

from matplotlib.backends.backend_agg import FigureCanvasAgg, RendererAgg, get_hinting_flag  # noqa: E402
from matplotlib.font_manager import fontManager, get_font  # noqa: E402
from matplotlib.ticker import Locator, LogFormatterSciNotation, NullLocator  # noqa: E402

KINDS = ("tracking", "errors", "torques", "diagnostics")


# ------------------------------------------------------------------ drawing: a renderer with caches
#: Process-wide caches of :class:`CachedRendererAgg` (text extents, font height metrics, glyph
#: layouts). Their values are pure functions of their keys, so a figure's pixels do not depend on
#: what was drawn before in the process; bounded (cleared when full).
_TEXT_CACHES: dict[str, dict] = {"extent": {}, "height": {}, "layout": {}}
_CACHE_SIZE = 20_000
#: Whether :meth:`CachedRendererAgg.draw_text` uses the private matplotlib API it reuses (matplotlib
#: 3.11's Agg text path); without it, or once a call into it fails (another matplotlib's private
#: path), the renderer draws text as Agg does, uncached.
_LAYOUT_API = {"on": hasattr(RendererAgg, "_draw_text_glyphs_and_boxes") and hasattr(RendererAgg, "_prepare_font")}


#: The font tables ``Text._get_layout`` reads a font's height metrics from, in its order.
_HEIGHT_TABLES = (("OS/2", "sTypoLineGap", "sTypoAscender", "sTypoDescender"), ("hhea", "lineGap", "ascent", "descent"))


def _cached(kind: str, key, compute):
    cache = _TEXT_CACHES[kind]
    try:
        return cache[key]
    except KeyError:
        pass
    if len(cache) >= _CACHE_SIZE:
        cache.clear()
    value = cache[key] = compute()
    return value


class CachedRendererAgg(RendererAgg):
    """Matplotlib's Agg renderer with process-wide caches of what a text costs before its glyphs
    are drawn: its extent (``get_text_width_height_descent``: matplotlib caches it per renderer
    only, so each figure measured "0", "t [s]", ... again), its font's height metrics (read
    from the font's tables on every text layout) and its glyph layout (redone on every draw).
    The same numbers as Agg's, so the same pixels (``tests/sim/test_plotting.py``)."""

    def get_text_width_height_descent(self, s, prop, ismath):
        if ismath:  # mathtext: matplotlib caches its parses
            return super().get_text_width_height_descent(s, prop, ismath)
        return _cached("extent", (s, prop.copy(), self.dpi, get_hinting_flag()),
                       lambda: super(CachedRendererAgg, self).get_text_width_height_descent(s, prop, ismath))

    def _get_font_height_metrics(self, prop):
        """``(ascent, descent, line gap)`` [px] of ``prop``'s font from its OS/2 (else hhea)
        table, as ``Text._get_layout`` computes them when a renderer has no such method;
        ``(None, None, None)`` without either table (``Text`` then measures "lp")."""
        def compute():
            find = getattr(fontManager, "_find_fonts_by_props", None)  # private: absent, Text measures "lp"
            if find is None:
                return None, None, None
            font = get_font(find(prop))
            for table_name, gap_key, ascent_key, descent_key in _HEIGHT_TABLES:
                table = font.get_sfnt_table(table_name)
                if table is None:
                    continue
                scale = 1 / font.get_sfnt_table("head")["unitsPerEm"] * prop.get_size_in_points() * self.dpi / 72
                return table[ascent_key] * scale, -table[descent_key] * scale, table[gap_key] * scale
            return None, None, None

        return _cached("height", (prop.copy(), self.dpi), compute)

    def draw_text(self, gc, x, y, s, prop, angle, ismath=False, mtext=None):
        if not ismath and _LAYOUT_API["on"]:
            try:
                if self._draw_text_cached(gc, x, y, s, prop, angle, mtext):
                    return None
            except (AttributeError, TypeError):  # another matplotlib's private text path: Agg's from now on
                _LAYOUT_API["on"] = False
        return super().draw_text(gc, x, y, s, prop, angle, ismath=ismath, mtext=mtext)

    def _draw_text_cached(self, gc, x, y, s, prop, angle, mtext) -> bool:
        """Agg's plain-text path with the glyph layout cached; ``False`` (nothing drawn) for a
        text this path does not cover (a language given as ranges)."""
        features = mtext.get_fontfeatures() if mtext is not None else None
        language = mtext.get_language() if mtext is not None else None
        if not isinstance(language, (str, type(None))):
            return False
        flags = get_hinting_flag()

        def layout():
            return self._prepare_font(prop)._layout(s, flags=flags, features=features, language=language)

        items = _cached("layout", (s, prop.copy(), self.dpi, flags, None if features is None else tuple(features),
                                   language), layout)
        size = prop.get_size_in_points()
        self._draw_text_glyphs_and_boxes(
            gc, x, y, angle, ((item.ft_object, size, item.glyph_index, 0, 1, item.x, item.y) for item in items), [])
        return True


class CachedCanvasAgg(FigureCanvasAgg):
    """An Agg canvas drawing with :class:`CachedRendererAgg` (``CachedCanvasAgg(fig)`` attaches
    it to ``fig``; :func:`save_figure` does)."""

    def get_renderer(self):
        w, h = self.get_width_height(physical=True)
        key = w, h, self.figure.dpi
        if self._lastKey != key:
            self.renderer = CachedRendererAgg(w, h, self.figure.dpi)
            self._lastKey = key
        return self.renderer



#: Panel labels with units of the controllers' diagnostics (mixed twists: angular part in
#: rad, rad/s; linear part in m, m/s).
DIAGNOSTIC_LABELS = {
    "eta_norm": "‖η_i‖ [rad, m]",
    "twist_error_norm": "‖V^r_i − V_i‖ [rad/s, m/s]",
    "required_velocity_error": "‖θ̇^r − θ̇‖ [rad/s]",
    "lyapunov_body": "V_i (body) [J]",
    "lyapunov_joint": "V_a,i (joint) [J]",
    "lyapunov_total": "V total [J]",
    "lyapunov_adaptive_total": "v_T total [J]",
    "dthetar_residual": "ξθ̇^r residual [rad/s, m/s]",
    "power_flow": "p_i [W]",
    "power_residual": "power residual [W]",
    "Lhat_norm": "‖L̂_i‖ [kg m²]",
    "Lhat_min_eig": "λ_min(L̂_i) [kg m²]",
    "joint_error": "θ_d − θ [rad, m]",
    "joint_error_norm": "‖θ_d − θ‖ [rad, m]",
    "position_error": "‖p_d − p‖ [m]",
    "rotation_error": "rotation error [rad]",
    "measured_q": "measured θ [rad, m]",
    "measured_dq": "measured θ̇ [rad/s, m/s]",
    "bregman": "d_h(L_i, L̂_i) [1]",
    "riemannian_distance": "d_R(L_i, L̂_i) [1]",
    "lambda_max_ratio": "λ_max ratio [1]",
}


_SUPERSCRIPT = str.maketrans("0123456789-.", "⁰¹²³⁴⁵⁶⁷⁸⁹⁻·")


class UnicodeLogFormatter(LogFormatterSciNotation):
    """Matplotlib's default log-axis labels (the same ticks labelled, e.g. ``10⁻²``, ``2×10⁻¹``)
    as plain text with Unicode superscripts instead of mathtext (``$\\mathdefault{10^{-2}}$``):
    the same reading, without parsing mathtext (its parser is built once per process, ~0.2 s,
    and each new label is parsed)."""

    def __call__(self, x, pos=None):
        return mathtext_to_unicode(super().__call__(x, pos))


def mathtext_to_unicode(label: str) -> str:
    """A log formatter's ``$\\mathdefault{...}$`` label as plain text: ``^{...}`` as superscripts,
    ``\\times`` as ×, a leading ``-`` as the minus sign mathtext draws; other text unchanged."""
    if not (label.startswith("$\\mathdefault{") and label.endswith("}$")):
        return label
    body = label[len("$\\mathdefault{"):-2].replace("\\times", "\u2009×\u2009")
    base, _, exponent = body.partition("^{")
    text = base + exponent.rstrip("}").translate(_SUPERSCRIPT)
    return "−" + text[1:] if text.startswith("-") else text


def log_axis(ax, which: str = "y") -> None:
    """Put ``ax``'s ``which`` axis ("x" or "y") on a log scale with :class:`UnicodeLogFormatter`
    labels (the major and minor formatters matplotlib's log scale sets, as plain text)."""
    axis = {"x": ax.xaxis, "y": ax.yaxis}[which]
    (ax.set_xscale if which == "x" else ax.set_yscale)("log")
    axis.set_major_formatter(UnicodeLogFormatter())
    axis.set_minor_formatter(UnicodeLogFormatter(labelOnlyBase=False))


def diagnostic_label(name: str) -> str:
    """The panel label (with units) of diagnostic ``name``; distances and ratios on P(4) are
    dimensionless."""
    if name in DIAGNOSTIC_LABELS:
        return DIAGNOSTIC_LABELS[name]
    return f"{name} [1]" if any(k in name for k in ("d_h", "d_R", "bregman", "lambda", "ratio")) else f"{name} [SI]"


def _torque_unit(result) -> tuple[str, float]:
    """``(unit, N m per unit)`` of a run's torques: kN m for the benchmark 4R, N m otherwise
    (runs saved before the unit was recorded: kN m)."""
    unit = result.meta.get("torque_unit", "kN m")
    return unit, (1e3 if unit == "kN m" else 1.0)


def _has_pitch(result) -> bool:
    """Whether the run's reference defines the 4R's pitch angle ``zeta``."""
    return result.meta.get("reference") in ("circle", "paper-literal")


def _label(result) -> str:
    return result.meta.get("label") or result.meta.get("controller", "run")


def plot_comparison(results: Sequence, kind: str = "tracking", title: str | None = None):
    """Overlay several :class:`~amgc.sim.result.SimulationResult` in one figure of ``kind``."""
    if kind not in KINDS:
        raise ValueError(f"kind: expected one of {list(KINDS)}, got {kind!r}")
    results = list(results)
    r0 = results[0]
    if kind == "tracking":
        fig, axes = plt.subplots(4, 1, figsize=(8, 9), sharex=True)
        names = ["x [m]", "y [m]", "z [m]"]
        for i in range(3):
            axes[i].plot(r0.t, r0.tip_position_desired[:, i], "k--", lw=1.2, label="desired")
            for r in results:
                axes[i].plot(r.t, r.tip_position[:, i], lw=1.0, label=_label(r))
            axes[i].set_ylabel(names[i])
        if _has_pitch(r0):
            zeta, zeta_d = r0.pitch_deg()
            axes[3].plot(r0.t, zeta_d, "k--", lw=1.2, label="desired")
            for r in results:
                axes[3].plot(r.t, r.pitch_deg()[0], lw=1.0, label=_label(r))
            axes[3].set_ylabel("ζ [deg]")
        else:  # no pitch angle: the geodesic orientation error
            for r in results:
                axes[3].plot(r.t, r.orientation_error_deg, lw=1.0, label=_label(r))
            axes[3].set_ylabel("orientation error\n(geodesic) [deg]")
        axes[0].legend(loc="best", fontsize=8)
    elif kind == "errors":
        fig, axes = plt.subplots(4, 1, figsize=(8, 9), sharex=True)
        names = ["$e^p_x$ [m]", "$e^p_y$ [m]", "$e^p_z$ [m]"]
        for r in results:
            for i in range(3):
                axes[i].plot(r.t, r.position_error[:, i], lw=1.0, label=_label(r))
            axes[3].plot(r.t, r.orientation_error_deg, lw=1.0, label=_label(r))
        for i in range(3):
            axes[i].set_ylabel(names[i])
        axes[3].set_ylabel("$e^o$ [deg]" if _has_pitch(r0) else "$e^o$ (geodesic) [deg]")
        axes[0].legend(loc="best", fontsize=8)
    elif kind == "torques":
        n = r0.tau.shape[1]
        fig, axes = plt.subplots(n, 1, figsize=(8, 2.2 * n + 1), sharex=True)
        axes = np.atleast_1d(axes)
        unit = _torque_unit(r0)[0]
        names = r0.meta.get("joint_names") or [f"joint{j + 1}" for j in range(n)]
        for r in results:
            for j in range(n):
                axes[j].plot(r.t, r.tau[:, j] / _torque_unit(r)[1], lw=1.0, label=_label(r))
        for j in range(n):
            axes[j].set_ylabel(f"τ {names[j]}\n[{unit}]", fontsize=8)
        axes[0].legend(loc="best", fontsize=8)
    else:
        names = [k for k, v in r0.diagnostics.items() if v.ndim <= 2 and v.size]
        if not names:
            fig, ax = plt.subplots(1, 1, figsize=(8, 2))
            ax.text(0.5, 0.5, "no diagnostics", ha="center", va="center")
            ax.set_axis_off()
            return fig
        fig, axes = plt.subplots(len(names), 1, figsize=(8, 2.0 * len(names) + 1), sharex=True)
        axes = np.atleast_1d(axes)
        for ax, name in zip(axes, names):
            for r in results:
                if name not in r.diagnostics:
                    continue
                v = r.diagnostics[name]
                if v.ndim == 1:
                    ax.plot(r.t[: len(v)], v, lw=1.0, label=_label(r))
                else:
                    for c in range(v.shape[1]):
                        ax.plot(r.t[: len(v)], v[:, c], lw=0.9, label=f"{_label(r)} [{c + 1}]")
            ax.set_ylabel(diagnostic_label(name), fontsize=8)
        axes[0].legend(loc="best", fontsize=7, ncol=2)
    axes[-1].set_xlabel("t [s]")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    fig.suptitle(title or f"{kind} — {r0.meta.get('reference', '')} on {r0.meta.get('plant', '')} plant")
    fig.set_layout_engine("tight", rect=None)  # = tight_layout(), done in the draw (save_figure: its renderer)
    return fig


def save_figure(fig, path, dpi: float = 110, compress_level: int = 3) -> None:
    """Draw ``fig`` at ``dpi`` into the PNG ``path`` and close it: the pixels ``fig.savefig(path,
    dpi=dpi)`` writes, drawn once on :class:`CachedCanvasAgg` (the figure's layout engine, e.g.
    ``fig.set_layout_engine("tight")``, runs inside that draw, on the same renderer) and stored
    as RGB (the figures are opaque) by :func:`write_png` at zlib level ``compress_level``. A
    figure laid out by ``tight_layout`` keeps a placeholder layout engine, for which ``savefig``
    walks the whole figure once more with drawing disabled before it draws; the layout is done,
    so the figure is drawn once."""
    from matplotlib.layout_engine import PlaceHolderLayoutEngine

    if isinstance(fig.get_layout_engine(), PlaceHolderLayoutEngine):
        fig.set_layout_engine(None)
    _prepare_draw(fig)
    if not isinstance(fig.canvas, CachedCanvasAgg):
        CachedCanvasAgg(fig)  # attaches itself to the figure
    fig.set_dpi(dpi)
    fig.canvas.draw()
    rgba = np.asarray(fig.canvas.buffer_rgba())
    write_png(path, rgba[..., :3] if rgba[..., 3].min() == 255 else rgba, dpi, compress_level)
    plt.close(fig)


class InViewLocator(Locator):
    """``locator``'s ticks that the axis draws: those in its view interval (within the tolerance
    ``Axis._update_ticks`` keeps them by). Matplotlib makes a tick object (~0.8 ms: three lines,
    two texts) and positions and labels it on every update for each location its locator gives,
    then draws only those in view; MaxNLocator gives one beyond each end, a log axis's minor
    locator whole decades beyond."""

    def __init__(self, locator: Locator):
        self.locator = locator
        self._last: tuple | None = None

    def set_axis(self, axis):
        super().set_axis(axis)
        self.locator.set_axis(axis)
        self._last = None

    def __call__(self):
        if self.axis is None:
            return self.locator()
        # what matplotlib's locators read of their axis: the view interval and (nbins or numticks
        # "auto") the tick space; one draw asks ~9 times per axis (layout, labels, spines, titles)
        key = (*self.axis.get_view_interval(), self.axis.get_tick_space())
        if self._last is not None and self._last[0] == key:
            return self._last[1].copy()
        locs = np.asarray(self.locator(), dtype=float)
        if locs.size:
            transform = self.axis.get_transform()
            lo, hi = transform.transform(sorted(self.axis.get_view_interval()))
            tol = 1e-10 * (hi - lo)  # the tolerance of matplotlib's transforms._interval_contains_close
            with np.errstate(invalid="ignore", divide="ignore"):
                t = transform.transform(locs)
            locs = locs[(t >= lo - tol) & (t <= hi + tol)]
        self._last = (key, locs)
        return locs.copy()

    def tick_values(self, vmin, vmax):
        return self.locator.tick_values(vmin, vmax)

    def view_limits(self, vmin, vmax):
        return self.locator.view_limits(vmin, vmax)

    def nonsingular(self, v0, v1):
        return self.locator.nonsingular(v0, v1)


def _prepare_draw(fig) -> None:
    """What :func:`save_figure` changes before it draws, none of it visible: the tick locators of
    the 2-D axes give only the ticks in view (:class:`InViewLocator`), and a legend anchored to
    its axes (inside them) is left out of the figure's layout, which then does not search the
    lines' vertices for its "best" place (the draw does, once: 26 ms for 4 lines of 12 000
    points)."""
    for ax in fig.axes:
        if ax.name != "rectilinear":  # 3-D axes keep ticks of their own margins
            continue
        for axis in (ax.xaxis, ax.yaxis):
            for get, put in ((axis.get_major_locator, axis.set_major_locator),
                             (axis.get_minor_locator, axis.set_minor_locator)):
                locator = get()
                if not isinstance(locator, (InViewLocator, NullLocator)):
                    put(InViewLocator(locator))
        legend = ax.get_legend()
        if legend is not None and legend.get_bbox_to_anchor() is ax.bbox:
            legend.set_in_layout(False)


def write_png(path, pixels: np.ndarray, dpi: float, compress_level: int = 3) -> None:
    """``pixels`` (h, w, 3) RGB or (h, w, 4) RGBA uint8 as the PNG ``path`` (8 bits per channel,
    ``dpi`` in its pHYs chunk, matplotlib's Software text): every row unfiltered and the whole
    deflated at zlib level ``compress_level``. On the report's figures (large flat areas) that
    is ~3x faster than Pillow's adaptive row filters for a file within ~5 % of its size."""
    import struct
    import zlib

    h, w, c = pixels.shape
    if c not in (3, 4) or pixels.dtype != np.uint8:
        raise ValueError(f"pixels: expected (h, w, 3|4) uint8, got {pixels.shape} {pixels.dtype}")
    rows = np.empty((h, 1 + w * c), np.uint8)
    rows[:, 0] = 0  # filter type 0 (none) on every row
    rows[:, 1:].reshape(h, w, c)[...] = pixels  # one copy, also from a strided view (RGB of RGBA)

    def chunk(tag: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data))

    ppm = int(dpi / 0.0254 + 0.5)  # pixels per metre, as Pillow writes it
    software = f"Matplotlib version{matplotlib.__version__}, https://matplotlib.org/"
    with open(path, "wb") as fh:
        fh.write(b"\x89PNG\r\n\x1a\n"
                 + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2 if c == 3 else 6, 0, 0, 0))
                 + chunk(b"pHYs", struct.pack(">IIB", ppm, ppm, 1))
                 + chunk(b"tEXt", b"Software\0" + software.encode("latin-1"))
                 + chunk(b"IDAT", zlib.compress(rows, compress_level))
                 + chunk(b"IEND", b""))


def plot_result(result, kind: str = "tracking"):
    """One run's figure of ``kind`` (see :func:`plot_comparison`)."""
    return plot_comparison([result], kind=kind)


def animate(result, robot, path, frames: int = 60, fps: int = 12):
    """A GIF of the arm following the reference: links as 3-D segments, the tip's path so far
    and the desired path (matplotlib + Pillow). ``frames`` instants evenly spread over the run.

    The static part (axes, panes, ticks, labels, the desired path, the legend) is drawn once; each
    frame restores it and draws only the moving artists (the arm, the tip's path so far, the
    title with the time) on Agg (``copy_from_bbox`` / ``restore_region``), so the moving artists
    lie on top of the legend. The frames share one palette (:func:`_palette_frames`).

    Returns the written path.
    """
    from pathlib import Path

    path = Path(path)
    idx = np.linspace(0, len(result.t) - 1, max(2, frames)).astype(int)
    pts = np.array([arm_points(robot, result.q[k]) for k in idx])
    dpi = 80
    fig = plt.figure(figsize=(6, 5), dpi=dpi)
    ax = fig.add_subplot(111, projection="3d")
    pd = result.tip_position_desired
    ax.plot(pd[:, 0], pd[:, 1], pd[:, 2], "k--", lw=1, label="desired tip path")
    arm, = ax.plot([], [], [], "-o", lw=3, ms=4, color="tab:blue", label=result.meta.get("label", "arm"),
                   animated=True)
    trail, = ax.plot([], [], [], lw=1, color="tab:red", label="tip path", animated=True)
    lo, hi = pts.reshape(-1, 3).min(axis=0), pts.reshape(-1, 3).max(axis=0)
    span = float((hi - lo).max()) / 2 + 1e-9
    mid = (hi + lo) / 2
    ax.set_xlim(mid[0] - span, mid[0] + span)
    ax.set_ylim(mid[1] - span, mid[1] + span)
    ax.set_zlim(mid[2] - span, mid[2] + span)
    if robot.gravity[2] > 0:  # world z down (the benchmark 4R): draw up as up
        ax.invert_zaxis()
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.legend(loc="upper left", fontsize=7)
    # the first frame's text before the static part is drawn: matplotlib places a title above
    # the axes' decorations only when it has a text (its height is the same in every frame)
    title = ax.set_title(f"{result.meta.get('label', '')}  t = {result.t[idx[0]]:.1f} s", animated=True)
    tip = result.tip_position
    canvas = fig.canvas
    canvas.draw()  # the static part, once; the axes' projection (ax.M) stays set for the frames
    background = canvas.copy_from_bbox(fig.bbox)
    rgba = []
    for j, k in enumerate(idx):
        arm.set_data_3d(pts[j][:, 0], pts[j][:, 1], pts[j][:, 2])
        trail.set_data_3d(tip[: k + 1, 0], tip[: k + 1, 1], tip[: k + 1, 2])
        title.set_text(f"{result.meta.get('label', '')}  t = {result.t[k]:.1f} s")
        canvas.restore_region(background)
        ax.draw_artist(arm)
        ax.draw_artist(trail)
        ax.draw_artist(title)
        rgba.append(np.array(canvas.buffer_rgba()))  # opaque: the figure's face is white
    plt.close(fig)
    images = _palette_frames(rgba)
    images[0].save(path, save_all=True, append_images=images[1:], duration=int(1000 / fps), loop=0)
    return path


def _palette_frames(frames: list[np.ndarray]) -> list:
    """Opaque RGBA frames (h, w, 4) uint8 as Pillow "P" images with one palette: Pillow's adaptive
    palette of the last frame (it holds the most colours: the whole tip path), each colour mapped
    to its nearest palette entry (exact for the colours in the palette). Only the pixels that
    differ from the first frame are looked up per frame: what Pillow's GIF writer would do by
    quantizing every frame on its own, at a fraction of the cost."""
    from PIL import Image

    pal_image = Image.fromarray(np.ascontiguousarray(frames[-1][..., :3])).convert("P", palette=Image.Palette.ADAPTIVE)
    palette = np.array(pal_image.getpalette()[: 3 * 256], dtype=np.int64).reshape(-1, 3)
    lut: dict[int, int] = {}

    def indices(codes: np.ndarray) -> np.ndarray:  # packed RGBA (m,) uint32 -> (m,) palette indices
        uniq, inverse = np.unique(codes, return_inverse=True)
        new = np.array([c for c in uniq.tolist() if c not in lut], dtype=np.int64)
        if new.size:
            rgb = np.stack([(new >> s) & 255 for s in (0, 8, 16)] if np.little_endian else
                           [(new >> s) & 255 for s in (24, 16, 8)], axis=1)
            nearest = ((rgb[:, None, :] - palette[None, :, :]) ** 2).sum(axis=2).argmin(axis=1)
            lut.update(zip(new.tolist(), nearest.tolist()))
        return np.array([lut[c] for c in uniq.tolist()], dtype=np.uint8)[inverse.ravel()]

    packed = [np.ascontiguousarray(f).view(np.uint32)[..., 0] for f in frames]
    first = packed[0]
    base = indices(first.ravel()).reshape(first.shape)
    images = []
    for codes in packed:
        changed = codes != first
        idx = base.copy()
        idx[changed] = indices(codes[changed])
        im = Image.frombytes("P", (idx.shape[1], idx.shape[0]), idx.tobytes())
        im.putpalette(pal_image.getpalette())
        images.append(im)
    return images


def arm_points(robot, q: np.ndarray) -> np.ndarray:
    """Joint origins and tip of the arm at ``q``: (n + 2, 3) points from the base [m] (the
    numpy forward kinematics, :meth:`~amgc.model.robot.Robot.kinematics_reference`: a figure
    needs a few poses, not the compiled kernel)."""
    data = robot.kinematics_reference(np.asarray(q, dtype=float), robot.create_data())
    return np.concatenate([np.zeros((1, 3)), data.T_world[:, :3, 3], data.T_world_tip[None, :3, 3]])
