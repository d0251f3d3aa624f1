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

KINDS = ("tracking", "errors", "torques", "diagnostics")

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
    fig.tight_layout()
    return fig


def save_figure(fig, path, dpi: float = 110, compress_level: int = 3) -> None:
    """Draw ``fig`` at ``dpi`` into the PNG ``path`` and close it: the pixels ``fig.savefig(path,
    dpi=dpi)`` writes, stored as RGB (the figures are opaque) at zlib level ``compress_level``
    (3: ~half the encoding time of matplotlib's RGBA at level 6, files ~5 % smaller). A figure
    laid out by ``tight_layout`` keeps a placeholder layout engine, for which ``savefig`` walks
    the whole figure once more with drawing disabled before it draws; the layout is done, so the
    figure is drawn once."""
    from matplotlib.layout_engine import PlaceHolderLayoutEngine
    from PIL import Image, PngImagePlugin

    if isinstance(fig.get_layout_engine(), PlaceHolderLayoutEngine):
        fig.set_layout_engine(None)
    fig.set_dpi(dpi)
    fig.canvas.draw()
    rgba = np.asarray(fig.canvas.buffer_rgba())
    if rgba[..., 3].min() == 255:
        image = Image.fromarray(np.ascontiguousarray(rgba[..., :3]))
    else:  # a transparent figure keeps its alpha
        image = Image.fromarray(np.array(rgba))
    info = PngImagePlugin.PngInfo()
    info.add_text("Software", f"Matplotlib version{matplotlib.__version__}, https://matplotlib.org/")
    image.save(path, format="png", dpi=(dpi, dpi), pnginfo=info, compress_level=compress_level)
    plt.close(fig)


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
