"""The study's figures: distributions, box plots and, with grids, the sensitivity plot.

Part of :mod:`amgc.experiments.study` (see its docstring for the whole pipeline).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from amgc.experiments.study.spec import SUMMARY_METRICS, StudySpec


def write_figures(table, spec: StudySpec, out: Path) -> list[Path]:
    """``distributions.png``, ``boxplots.png`` and (with grid axes) ``sensitivity.png``."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    labels = [c.label for c in spec.controllers]
    ok = table[table["status"] == "ok"]
    paths = []

    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for ax, m in zip(axes, SUMMARY_METRICS):  # empirical CDFs: overlay cleanly, any sample size
        drawn = False
        for lab in labels:
            v = np.sort(ok.loc[ok["label"] == lab, m].to_numpy(dtype=float))
            v = v[np.isfinite(v) & (v > 0)]
            if v.size:
                ax.step(np.concatenate([[v[0]], v]), np.arange(v.size + 1) / v.size, where="post",
                        label=f"{lab} (n={v.size})")
                drawn = True
        if drawn:
            ax.set_xscale("log")
            ax.legend(fontsize=8)
        else:
            ax.text(0.5, 0.5, "no finished runs", ha="center", va="center", transform=ax.transAxes)
        ax.set_xlabel(f"{m} [m]")
        ax.set_ylabel("fraction of runs")
        ax.grid(True, alpha=0.3)
    fig.suptitle(f"{spec.name}: empirical distributions (runs with status ok)")
    fig.tight_layout()
    paths.append(out / "distributions.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    fig, axes = plt.subplots(1, 3, figsize=(14, 4))
    for ax, m in zip(axes, (*SUMMARY_METRICS, "tau_rms")):
        data = [ok.loc[ok["label"] == lab, m].to_numpy(dtype=float) for lab in labels]
        data = [d[np.isfinite(d)] for d in data]
        if any(d.size for d in data):
            ax.boxplot([d if d.size else [np.nan] for d in data], tick_labels=labels, showfliers=True)
            if m != "tau_rms" and all((d > 0).all() for d in data if d.size):
                ax.set_yscale("log")
        ax.set_ylabel(f"{m} [{'kN m' if m == 'tau_rms' else 'm'}]")
        ax.tick_params(axis="x", rotation=30)
    counts = ", ".join(f"{lab}: {int(((table['label'] == lab) & (table['status'] != 'ok')).sum())}" for lab in labels)
    fig.suptitle(f"{spec.name}: box plots (status ok); not ok: {counts}")
    fig.tight_layout()
    paths.append(out / "boxplots.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    p = _sensitivity_figure(plt, table, spec, out)
    if p is not None:
        paths.append(p)
    return paths


def _sensitivity_figure(plt, table, spec: StudySpec, out: Path) -> Path | None:
    rows: list[tuple[str, Any]] = []  # ("line", (axis, labels)) | ("heat", label) | ("marginal", label)
    one_d: dict[str, list[str]] = {}
    for c in spec.controllers:
        axes = spec.grid_axes(c.label)
        if len(axes) == 1:
            one_d.setdefault(axes[0][0], []).append(c.label)
        elif len(axes) == 2:
            rows.append(("heat", c.label))
        elif len(axes) > 2:
            rows.append(("marginal", c.label))
    rows = [("line", (a, labs)) for a, labs in one_d.items()] + rows
    if not rows:
        return None
    ncols = max(2, max((len(spec.grid_axes(r[1])) if r[0] == "marginal" else 2) for r in rows))
    fig, axs = plt.subplots(len(rows), ncols, figsize=(5.5 * ncols, 4.2 * len(rows)), squeeze=False)
    for ax in axs.ravel():
        ax.set_visible(False)
    for r, (kind, what) in enumerate(rows):
        if kind == "line":
            axis, labs = what
            values = dict(spec.grid_axes(labs[0]))[axis].values
            for j, m in enumerate(SUMMARY_METRICS):
                ax = axs[r, j]
                ax.set_visible(True)
                for lab in labs:
                    sub = table[table["label"] == lab]
                    med, lo, hi, div = [], [], [], []
                    for v in values:
                        g = sub[sub[f"grid.{axis}"] == v]
                        x = g.loc[g["status"] == "ok", m].to_numpy(dtype=float)
                        x = x[np.isfinite(x)]
                        med.append(np.median(x) if x.size else np.nan)
                        lo.append(np.percentile(x, 5) if x.size else np.nan)
                        hi.append(np.percentile(x, 95) if x.size else np.nan)
                        div.append(int((g["status"] != "ok").sum()))
                    line, = ax.plot(values, med, "o-", label=lab)
                    if spec.samples > 1:
                        ax.fill_between(values, lo, hi, alpha=0.2, color=line.get_color())
                    bad = [v for v, d in zip(values, div) if d]
                    if bad:  # grid values with runs that did not finish: crosses at the bottom
                        ax.plot(bad, [0.03] * len(bad), "x", color=line.get_color(), markersize=9,
                                transform=ax.get_xaxis_transform(), label=f"{lab}: not ok")
                ax.set_xlabel(axis)
                ax.set_ylabel(f"{m} [m] (median" + (", 5-95 %)" if spec.samples > 1 else ")"))
                ax.set_yscale("log")
                ax.legend(fontsize=8)
        elif kind == "heat":
            lab = what
            (ax_name0, V0), (ax_name1, V1) = spec.grid_axes(lab)
            v0, v1 = V0.values, V1.values
            sub = table[table["label"] == lab]
            for j, m in enumerate(SUMMARY_METRICS):
                ax = axs[r, j]
                ax.set_visible(True)
                Z = np.full((len(v0), len(v1)), np.nan)
                notes = [[""] * len(v1) for _ in v0]
                for a, x0 in enumerate(v0):
                    for b, x1 in enumerate(v1):
                        g = sub[(sub[f"grid.{ax_name0}"] == x0) & (sub[f"grid.{ax_name1}"] == x1)]
                        x = g.loc[g["status"] == "ok", m].to_numpy(dtype=float)
                        x = x[np.isfinite(x) & (x > 0)]
                        bad = int((g["status"] != "ok").sum())
                        if x.size:
                            Z[a, b] = np.log10(np.median(x))
                            notes[a][b] = f"{np.median(x):.2g}" + (f"\n{bad} div" if bad else "")
                        else:
                            notes[a][b] = "div" if bad else "–"
                im = ax.imshow(Z, origin="lower", aspect="auto", cmap="viridis")
                zmin, zmax = (np.nanmin(Z), np.nanmax(Z)) if np.isfinite(Z).any() else (0.0, 1.0)
                for a in range(len(v0)):
                    for b in range(len(v1)):
                        light = np.isfinite(Z[a, b]) and (Z[a, b] - zmin) < 0.6 * max(zmax - zmin, 1e-12)
                        ax.text(b, a, notes[a][b], ha="center", va="center", fontsize=7, color="w" if light else "k")
                ax.set_xticks(range(len(v1)), [f"{x:g}" for x in v1])
                ax.set_yticks(range(len(v0)), [f"{x:g}" for x in v0])
                ax.set_xlabel(ax_name1)
                ax.set_ylabel(ax_name0)
                ax.set_title(f"{lab}: log10 median {m} [m]")
                fig.colorbar(im, ax=ax)
        else:
            lab = what
            sub = table[table["label"] == lab]
            for j, (axis, v) in enumerate(spec.grid_axes(lab)):
                ax = axs[r, j]
                ax.set_visible(True)
                med = []
                for x0 in v.values:
                    g = sub[(sub[f"grid.{axis}"] == x0) & (sub["status"] == "ok")]
                    x = g["e_rms_p"].to_numpy(dtype=float)
                    x = x[np.isfinite(x)]
                    med.append(np.median(x) if x.size else np.nan)
                ax.plot(v.values, med, "o-")
                ax.set_xlabel(axis)
                ax.set_ylabel("e_rms_p [m] (median over the other axes)")
                ax.set_yscale("log")
                ax.set_title(lab)
    fig.suptitle(f"{spec.name}: sensitivity over the grid")
    fig.tight_layout()
    path = out / "sensitivity.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path

