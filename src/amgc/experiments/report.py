"""Tables, figures and the HTML report of ``amgc reproduce``."""

from __future__ import annotations

import base64
import csv
import html
import json
from itertools import islice
from pathlib import Path
from typing import Any

import numpy as np

from amgc.experiments import fair as fair_mod
from amgc.sim.metrics import METRIC_KEYS, METRIC_UNITS

CASE_TITLES = {"nominal": "Non-adaptive (S1)", "adaptive-minus10": "Adaptive, −10 % density (S2)",
               "adaptive-plus10": "Adaptive, +10 % density (S2)"}
LABELS = {"mgc": "MGC", "amgc": "AMGC", "vdc": "VDC", "gic": "GIC", "ctc": "CTC",
          "slotine-li": "Slotine–Li", "lee-natural": "Lee–Kwon–Park"}


# ============================== #12: bounded adaptation (rows, law labels, figures) ================
CASE_TITLES.update({"nominal-minus10": "S1 start, −10 % density", "nominal-plus10": "S1 start, +10 % density"})


def row_label(name: str, run: dict) -> str:
    """The controller's label, with the adaptation law for AMGC rows ("paper law" / "bounded,
    c = 2") and the bound of bounded baselines."""
    label = LABELS.get(name, name)
    g = run.get("gains_used") or {}
    if g.get("law") == "paper":
        return f"{label} (paper law)"
    if g.get("law") == "bounded" or g.get("bound") is not None:
        return f"{label} (bounded, c = {g['bound']:g})"
    return label


def _bounds_figure(runs, title):
    """Per body: the margin log c − max_j |log z_j| of L̂ to the bound B_c(L0) (< 0: outside) and
    the distance d_R the projection moved each step (0: it did not act)."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, len(runs), figsize=(6 * len(runs), 6), squeeze=False, sharex="col")
    for j, (case, r) in enumerate(runs):
        d = r.diagnostics
        for i in range(d["bound_margin"].shape[1]):
            axes[0, j].plot(r.t, d["bound_margin"][:, i], lw=0.9, label=f"body {i + 1}")
            axes[1, j].plot(r.t, d["projection_distance"][:, i], lw=0.9, label=f"body {i + 1}")
        frac = 100.0 * float(np.mean(d["projection_active"]))
        axes[0, j].axhline(0.0, color="k", lw=0.8)
        axes[0, j].set_title(f"{CASE_TITLES.get(case, case)}, {r.meta.get('label')}", fontsize=10)
        axes[0, j].set_ylabel("margin to the bound (log c − max|log z_j|)", fontsize=8)
        axes[1, j].set_ylabel(f"projection step d_R (acts at {frac:.2f} % of body-ticks)", fontsize=8)
        axes[1, j].set_xlabel("t [s]")
        for ax in axes[:, j]:
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=7, ncol=4)
    fig.suptitle(title)
    fig.set_layout_engine("tight", rect=None)  # = tight_layout(), done in the draw (save_figure)
    return fig


def write_bounded_figures(doc: dict, out: Path, reference: str, save, tag: str) -> None:
    """``s1_density``: AMGC (bounded) and MGC from S1 at ±10 % density (errors);
    ``amgc_bounds``: AMGC's margin to the bound and projection steps in those runs."""
    from amgc.sim.plotting import plot_comparison

    horizon = {r["key"]: r["metrics_horizon"] for r in doc["runs"]}
    bounded = []
    panels = []
    for case in ("nominal-minus10", "nominal-plus10"):
        runs = []
        for c in ("amgc", "mgc"):
            r = _load(doc, reference, case, c)
            if r is not None:
                row = next(x for x in doc["runs"] if x["key"] == f"{reference}/{case}/{c}")
                r.meta["label"] = row_label(c, row)
                runs.append(_trim(r, horizon[f"{reference}/{case}/{c}"]))
                if c == "amgc" and "bound_margin" in r.diagnostics:
                    bounded.append((case, runs[-1]))
        if runs:
            panels.append((case, runs))
    for case, runs in panels:
        name = "s1_density_minus10" if case.endswith("minus10") else "s1_density_plus10"
        save(plot_comparison(runs, "errors", f"Tracking errors, {CASE_TITLES[case]}, {reference}{tag}"), name)
    if bounded:
        save(_bounds_figure(bounded, f"AMGC's bounded law: margin to B_c(L0) and projection steps, {reference}{tag}"),
             "amgc_bounds")


BOUNDED_FIGURES = ("s1_density_minus10", "s1_density_plus10", "amgc_bounds")
# ============================== end #12 ===========================================================


def _paper_lookup() -> dict[tuple[str, str], dict]:
    from amgc.experiments.reproduce import paper_table

    return {(r["case"], r["controller"]): r for r in paper_table()["rows"]}


def _runs_by(doc: dict, reference: str) -> dict[tuple[str, str], dict]:
    """Runs of ``reference`` by (case, row); a row is the controller, ``@tuned`` appended for the
    tuned variant of a paper-gain controller."""
    return {(r["case"], r.get("row", r["controller"])): r for r in doc["runs"] if r["reference"] == reference}


def _label(row: str, run: dict | None = None) -> str:
    """The table label of a row: :func:`row_label` (#12: the adaptation law), with ``tuned``
    added for the ``@tuned`` variants of the fair comparison (docs/BENCHMARK.md §7)."""
    name, _, variant = row.partition("@")
    label = row_label(name, run or {})
    if not variant:
        return label
    return label[:-1] + f", {variant})" if label.endswith(")") else f"{label} ({variant})"


def headline_percentages(doc: dict, reference: str) -> list[dict[str, Any]]:
    """The paper's headline reductions (docs/BENCHMARK.md §5) recomputed from our S1 runs."""
    from amgc.experiments.reproduce import paper_table

    claims = paper_table()["headlines"]
    runs = _runs_by(doc, reference)
    rows = []
    for other in ("vdc", "gic"):
        for metric in ("e_rms_p", "e_rms_o", "e_iae_p"):
            ours = None
            a, b = runs.get(("nominal", "mgc")), runs.get(("nominal", other))
            if a and b and b["metrics"][metric] > 0:
                ours = 100.0 * (b["metrics"][metric] - a["metrics"][metric]) / b["metrics"][metric]
            rows.append({"comparison": f"MGC vs {LABELS[other]}", "metric": metric, "ours_percent": ours,
                         "paper_percent": claims.get(f"mgc_vs_{other}_{metric}_percent")})
    return rows


def write_tables(doc: dict, out: Path) -> None:
    """``table.md`` and ``table.csv``: the paper's table with our numbers beside the paper's."""
    paper = _paper_lookup()
    refs = sorted({r["reference"] for r in doc["runs"]}, key=lambda r: (r != "circle", r))
    lines = [f"# amgc reproduction — {doc['note']}", "",
             f"Plant: `{doc['plant']}`. Units: m, m·s (IAE), deg, kN·m. Each cell: ours / paper "
             "(paper rows only; extra rows are ours). `*` marks a run that diverged.", ""]
    with open(out / "table.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(
            [
                "reference",
                "case",
                "controller",
                "source",
                *METRIC_KEYS,
                "tau_feedback_rms",
                "tau_fb_rms",
                "tau_peak",
                "status",
                "wall_time_s",
            ]
        )
        for ref in refs:
            runs = _runs_by(doc, ref)
            lines += [f"## Reference `{ref}`", "",
                      "| case | controller | " + " | ".join(METRIC_KEYS) + " | rms τ−G | τ_fb,rms | status |",
                      "|---|---|" + "---|" * len(METRIC_KEYS) + "---|---|---|"]
            for (case, name), r in runs.items():
                m = r["metrics"]
                p = paper.get((case, name))
                cells = []
                for k in METRIC_KEYS:
                    ours = f"{m[k]:.4f}"
                    cells.append(f"{ours} / {p[k]:.4f}" if p else ours)
                star = "" if r["status"] == "ok" else " *"
                lines.append(
                    f"| {CASE_TITLES[case]} | {_label(name, r)}{star} | "
                    + " | ".join(cells)
                    + f" | {m.get('tau_feedback_rms', float('nan')):.3f} | {m.get('tau_fb_rms', float('nan')):.3f}"
                    f" | {r['status']} |"
                )
                w.writerow(
                    [
                        ref,
                        case,
                        name,
                        "amgc",
                        *[m[k] for k in METRIC_KEYS],
                        m.get("tau_feedback_rms"),
                        m.get("tau_fb_rms"),
                        " ".join(f"{x:.3f}" for x in m.get("tau_peak", [])),
                        r["status"],
                        f"{r['wall_time_s']:.2f}",
                    ]
                )
                if p:
                    w.writerow([ref, case, name, "paper", *[p[k] for k in METRIC_KEYS], "", "", "", "", ""])
            lines += ["", f"Headline percentages (MGC's reduction of each metric), reference `{ref}`:", "",
                      "| comparison | metric | ours | paper |", "|---|---|---|---|"]
            for h in headline_percentages(doc, ref):
                ours = "n/a" if h["ours_percent"] is None else f"{h['ours_percent']:.2f} %"
                lines.append(f"| {h['comparison']} | {h['metric']} | {ours} | {h['paper_percent']:.2f} % |")
            lines.append("")
    from amgc.experiments.fair import headline_markdown

    lines += ["## The headline stated twice (docs/BENCHMARK.md §7)", "", headline_markdown(doc)]
    (out / "table.md").write_text("\n".join(lines) + "\n")


# ------------------------------------------------------------------------------------ figures
def _load(doc: dict, reference: str, case: str, name: str):
    from amgc.sim.result import SimulationResult

    for r in doc["runs"]:
        if (r["reference"], r["case"], r.get("row", r["controller"])) == (reference, case, name) and "result_file" in r:
            res = SimulationResult.load(r["result_file"])
            res.meta["label"] = _label(name)
            return res
    return None


def _trim(res, horizon: float):
    from amgc.experiments.reproduce import _slice

    return _slice(res, horizon)


#: The figure groups of :func:`write_figures`, in the order of its files. Each reads its own
#: runs and writes its own files, so they may run in any order or in other processes.
FIGURE_GROUPS = ("s1", "animation", "adaptive", "bounded", "fair", "contact")
#: The order the groups are handed to a process pool (longest first: the animation's 60 frames).
_POOL_ORDER = ("animation", "s1", "adaptive", "bounded", "contact", "fair")
#: The cases of the runs each group reads, on the figures' reference or, for the groups in
#: :data:`EVERY_REFERENCE`, on every reference of the study: ``amgc reproduce`` draws a group as
#: soon as they are done, while other runs go on. ``()``: none (the contact section's figures,
#: from the measured results file), drawn at once. The fair comparison's tables
#: (``headline.md``), which read every run, are written by :func:`write_figures` itself.
FIGURE_INPUTS = {"s1": ("nominal",), "animation": ("nominal",), "adaptive": ("adaptive-minus10", "adaptive-plus10"),
                 "bounded": ("nominal-minus10", "nominal-plus10"), "fair": fair_mod.PARETO_CASES, "contact": ()}
#: The groups that read their cases on every reference (the Pareto figure's rings).
EVERY_REFERENCE = ("fair",)


def figure_inputs(group: str, specs, reference: str = "circle") -> list[str]:
    """The keys of the runs among ``specs`` (:class:`~amgc.experiments.reproduce.RunSpec`) that
    ``group`` reads when drawn for ``reference`` (:data:`FIGURE_INPUTS`)."""
    cases = FIGURE_INPUTS[group]
    every = group in EVERY_REFERENCE
    return [s.key for s in specs if s.case in cases and (every or s.reference == reference)]


def write_figures(doc: dict, out: Path, reference: str = "circle", pool=None, started=None) -> list[Path]:
    """One PNG per paper figure (for the default reference) plus module diagnostics, and the
    fair comparison's ``headline.md``; the paths written. ``pool``: a ``concurrent.futures``
    executor (``amgc reproduce`` passes its worker processes) to draw the :data:`FIGURE_GROUPS`
    in parallel (the same files); ``started``: group -> future of the groups already submitted
    to it (drawn from the runs they read while the others ran)."""
    if pool is None:
        parts = {g: figure_group(g, doc, out, reference) for g in FIGURE_GROUPS}
    else:
        futures = dict(started or {})
        for g in _POOL_ORDER:
            if g not in futures:
                futures[g] = pool.submit(figure_group, g, doc, Path(out), reference)
        parts = {g: futures[g].result() for g in FIGURE_GROUPS}
    parts["fair"] = parts["fair"] + fair_mod.write_headline(doc, Path(out))  # every run: here, at the end
    return [path for g in FIGURE_GROUPS for path in parts[g]]


#: The resolution of the report's PNGs [dots per inch]; the figures are laid out at it too (a
#: text's extent measured for the layout is then reused by the drawing, not measured again).
FIGURE_DPI = 110


def figure_group(group: str, doc: dict, out: Path, reference: str = "circle") -> list[Path]:
    """Draw one of :data:`FIGURE_GROUPS` into ``out``; the paths written."""
    import matplotlib

    matplotlib.use("Agg")
    if group not in FIGURE_GROUPS:
        raise ValueError(f"group: expected one of {FIGURE_GROUPS}, got {group!r}")
    with matplotlib.rc_context({"figure.dpi": FIGURE_DPI}):
        return _draw_group(group, doc, Path(out), reference)


def _draw_group(group: str, doc: dict, out: Path, reference: str) -> list[Path]:
    from amgc.sim.plotting import plot_comparison, save_figure

    files: list[Path] = []
    tag = " (QUICK run)" if doc["quick"] else ""
    horizon = {r["key"]: r["metrics_horizon"] for r in doc["runs"]}

    def save(fig, name):
        path = out / f"{name}.png"
        save_figure(fig, path, dpi=FIGURE_DPI)
        files.append(path)

    if group in ("s1", "animation"):
        loaded = (r for r in (_load(doc, reference, "nominal", c) for c in ("mgc", "mgc@tuned", "vdc", "gic", "ctc"))
                  if r is not None)
        s1 = list(loaded if group == "s1" else islice(loaded, 1))  # the animation shows the first run only
        if s1 and group == "animation":
            import amgc
            from amgc.sim.plotting import animate

            files.append(animate(s1[0], amgc.robots.heavy_duty_4r(), out / "animation.gif"))
        elif s1:
            save(
                plot_comparison(s1, "tracking", f"Tip position and pitch ζ against desired, S1, {reference}{tag}"),
                "Path_track",
            )
            save(plot_comparison(s1, "errors", f"Tracking errors, S1, {reference}{tag}"), "tracking_error")
            save(plot_comparison(s1, "torques", f"Joint torques, S1, {reference}{tag}"), "torques")
            save(_circle_figure(s1, f"3-D tip paths with tip frames, S1, {reference}{tag}"), "circle")
            save(_snapshots_figure(s1, f"Arm snapshots, S1, {reference}{tag}"), "controller_snaps")
            mgc = s1[0]
            save(_module_diagnostics_figure(mgc, f"MGC module diagnostics, S1, {reference}{tag}"), "mgc_diagnostics")
    elif group == "adaptive":
        for case, name in (("adaptive-minus10", "er_10m"), ("adaptive-plus10", "er_10p")):
            runs = []
            for c in ("amgc", "mgc", "slotine-li", "lee-natural"):
                r = _load(doc, reference, case, c)
                if r is not None:
                    runs.append(_trim(r, horizon[f"{reference}/{case}/{c}"]))
            if runs:
                save(plot_comparison(runs, "errors", f"Tracking errors, {CASE_TITLES[case]}, {reference}{tag}"), name)
        amgc_runs = [(case, _load(doc, reference, case, "amgc")) for case in ("adaptive-plus10", "adaptive-minus10")]
        amgc_runs = [(c, r) for c, r in amgc_runs if r is not None]
        if amgc_runs:
            save(_lhat_figure(amgc_runs, f"‖L̂_i‖ of AMGC, {reference}{tag}"), "L_hat")
            save(_adaptive_lyapunov_figure(amgc_runs, f"AMGC Lyapunov terms, {reference}{tag}"), "amgc_lyapunov")
    elif group == "bounded":
        write_bounded_figures(doc, out, reference, save, tag)  # #12
    elif group == "contact":  # the figures of the report's contact section (write_html reuses them)
        files += contact_figures(out, _contact_results_of(doc))
    else:
        files += fair_mod.write_pareto(doc, out)  # pareto.png, pareto.md (headline.md: write_figures)
    return files


def _circle_figure(results, title):
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(8, 7))
    ax = fig.add_subplot(111, projection="3d")
    r0 = results[0]
    pd = r0.tip_position_desired
    ax.plot(pd[:, 0], pd[:, 1], pd[:, 2], "k--", lw=1.5, label="desired")
    from mpl_toolkits.mplot3d.art3d import Line3DCollection

    for r in results:
        p = r.tip_position
        ax.plot(p[:, 0], p[:, 1], p[:, 2], lw=1.0, label=r.meta.get("label"))
        idx = np.linspace(0, len(r.t) - 1, 12).astype(int)
        # tip frames along the path: the axes x (the tool axis), y, z of T_tip as red, green, blue
        # segments of 0.15 m, one collection per run (36 artists drawn as one)
        start = np.repeat(p[idx], 3, axis=0)  # (36, 3): each frame's origin, once per axis
        axes_ = 0.15 * np.swapaxes(r.T_tip[idx, :3, :3], 1, 2).reshape(-1, 3)  # rows: R[:, 0], R[:, 1], R[:, 2]
        ax.add_collection3d(Line3DCollection(np.stack([start, start + axes_], axis=1), colors=["r", "g", "b"] * len(idx),
                                             linewidths=0.8, alpha=0.7))
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m] (down)")
    ax.invert_zaxis()
    ax.legend(fontsize=8)
    ax.set_title(title, fontsize=10)
    fig.set_layout_engine("tight", rect=None)  # = tight_layout(), done in the draw (save_figure)
    return fig


def _snapshots_figure(results, title):
    import matplotlib.pyplot as plt

    import amgc
    from amgc.sim.plotting import arm_points

    robot = amgc.robots.heavy_duty_4r()
    fig = plt.figure(figsize=(4.5 * len(results), 5))
    for j, r in enumerate(results):
        ax = fig.add_subplot(1, len(results), j + 1, projection="3d")
        T = r.t[-1]
        instants = [0.0, 0.02 * T, 0.05 * T, 0.1 * T, 0.25 * T, 0.5 * T, T]
        cmap = plt.get_cmap("viridis")
        for c, t in enumerate(instants):
            k = min(int(np.searchsorted(r.t, t)), len(r.t) - 1)
            pts = arm_points(robot, r.q[k])
            ax.plot(pts[:, 0], pts[:, 1], pts[:, 2], "-o", ms=2.5, lw=2, color=cmap(c / (len(instants) - 1)),
                    label=f"t = {r.t[k]:.1f} s")
        pd = r.tip_position_desired
        ax.plot(pd[:, 0], pd[:, 1], pd[:, 2], "k--", lw=1)
        ax.invert_zaxis()
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_zlabel("z [m]")
        ax.set_title(r.meta.get("label"))
        if j == 0:
            ax.legend(fontsize=7, loc="upper left")
    fig.suptitle(title)
    fig.set_layout_engine("tight", rect=None)  # = tight_layout(), done in the draw (save_figure)
    return fig


def _module_diagnostics_figure(res, title):
    import matplotlib.pyplot as plt

    from amgc.sim.plotting import log_axis

    d = res.diagnostics
    panels = [("eta_norm", "‖η_i‖"), ("twist_error_norm", "‖V^r_i − V_i‖ [m/s, rad/s]"),
              ("lyapunov_body", "V_i (eq. v_i)"), ("power_flow", "p_i (eq. vpf) [W]"),
              ("lyapunov_total", "Σ V_i + V_ai"), ("power_residual", "non-cancelling power Σ⟨F^r−F, r_i⟩ [W]"),
              ("dthetar_residual", "dthetar residual ‖w_i − ξ_i θ̇^r_i‖")]
    panels = [(k, lab) for k, lab in panels if k in d]
    fig, axes = plt.subplots(len(panels), 1, figsize=(8, 2.0 * len(panels) + 1), sharex=True)
    for ax, (k, lab) in zip(np.atleast_1d(axes), panels):
        v = d[k]
        if v.ndim == 1 or v.shape[1] == 1:
            ax.plot(res.t[: len(v)], v.reshape(len(v), -1)[:, 0], lw=1)
        else:
            for i in range(v.shape[1]):
                ax.plot(res.t[: len(v)], v[:, i], lw=0.9, label=f"module {i + 1}")
            ax.legend(fontsize=7, ncol=4)
        if k in ("lyapunov_total", "lyapunov_body", "eta_norm") and np.nanmin(v) > 0:
            log_axis(ax)
        ax.set_ylabel(lab, fontsize=8)
        ax.grid(True, alpha=0.3)
    np.atleast_1d(axes)[-1].set_xlabel("t [s]")
    fig.suptitle(title)
    fig.set_layout_engine("tight", rect=None)  # = tight_layout(), done in the draw (save_figure)
    return fig


def _lhat_figure(runs, title):
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(runs), figsize=(6 * len(runs), 4.2), squeeze=False)
    for ax, (case, r) in zip(axes[0], runs):
        v = r.diagnostics["Lhat_norm"]
        for i in range(v.shape[1]):
            ax.plot(r.t, v[:, i] / v[0, i], lw=1.0, label=f"body {i + 1} (‖L̂(0)‖ = {v[0, i]:.3g})")
        ax.set_title(CASE_TITLES[case], fontsize=10)
        ax.set_xlabel("t [s]")
        ax.set_ylabel("‖L̂_i(t)‖ / ‖L̂_i(0)‖")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(title)
    fig.set_layout_engine("tight", rect=None)  # = tight_layout(), done in the draw (save_figure)
    return fig


def _adaptive_lyapunov_figure(runs, title):
    import matplotlib.pyplot as plt

    from amgc.sim.plotting import log_axis

    fig, axes = plt.subplots(2, len(runs), figsize=(6 * len(runs), 6), squeeze=False, sharex=True)
    for j, (case, r) in enumerate(runs):
        d = r.diagnostics
        ax = axes[0, j]
        if "lyapunov_adaptive_total" in d:
            ax.plot(r.t, d["lyapunov_adaptive_total"][:, 0], label="total v_T")
        ax.plot(r.t, d["lyapunov_total"][:, 0], label="tracking Σ V_i")
        if "bregman" in d:
            ax.plot(r.t, d["bregman"].sum(axis=1), label="Σ d_h(L_i‖L̂_i)")
        log_axis(ax)
        ax.legend(fontsize=7)
        ax.set_title(CASE_TITLES[case], fontsize=10)
        ax.grid(True, alpha=0.3)
        ax2 = axes[1, j]
        if "lambda_max_ratio" in d:
            for i in range(d["lambda_max_ratio"].shape[1]):
                ax2.plot(r.t, d["lambda_max_ratio"][:, i], lw=0.9, label=f"λ_max(L̂⁻¹L), body {i + 1}")
        ax2.set_xlabel("t [s]")
        ax2.grid(True, alpha=0.3)
        ax2.legend(fontsize=7)
    fig.suptitle(title)
    fig.set_layout_engine("tight", rect=None)  # = tight_layout(), done in the draw (save_figure)
    return fig


# ------------------------------------------------------------------------------------ html
# #11: every figure's caption is a sentence (the file stem stays the image's alt text)
FIGURE_CAPTIONS = {
    "pareto": "Pareto fronts of amgc tune: the lowest tracking errors each controller reaches at each "
              "feedback-effort level, one panel per metric and reference.",
    "Path_track": "Tip position and pitch angle ζ of each controller against the desired ones in S1 "
                  "(nominal model, 1.37 m initial tip error).",
    "circle": "The 3-D tip paths of each controller in S1, with tip frames drawn along them, next to the "
              "desired circle.",
    "animation": "Animation of the arm under MGC in S1, from the initial error to the tracked circle.",
    "controller_snaps": "Snapshots of the arm under each controller in S1, from the start to the end of the "
                        "run (denser early, while the initial error closes).",
    "tracking_error": "Tip position and orientation errors of each controller over time in S1.",
    "torques": "Joint torques of each controller in S1, in kN·m.",
    "er_10m": "Tracking errors of AMGC, MGC, Slotine–Li and Lee–Kwon–Park in S2 with the plant's link "
              "densities at −10 % of the controller's model.",
    "er_10p": "Tracking errors of AMGC, MGC, Slotine–Li and Lee–Kwon–Park in S2 with the plant's link "
              "densities at +10 % of the controller's model.",
    "L_hat": "Frobenius norms of AMGC's pseudo-inertia estimates per body in the two S2 cases.",
    "mgc_diagnostics": "MGC's per-module diagnostics in S1: log errors, twist errors, Lyapunov terms and "
                       "virtual power flows per body, and the required-velocity residuals.",
    "amgc_lyapunov": "AMGC's Lyapunov terms in S2: the tracking sum of V_i, the Bregman divergences of the "
                     "estimates and their largest eigenvalue ratios.",
    "s1_density_minus10": "Tracking errors of AMGC (bounded law) and MGC from S1's start with the plant's "
                          "densities at −10 %.",
    "s1_density_plus10": "Tracking errors of AMGC (bounded law) and MGC from S1's start with the plant's "
                         "densities at +10 %.",
    "amgc_bounds": "AMGC's margin to the bound B_c(L⁰) and its projection steps per body in the S1 ±10 % "
                   "runs.",
}


def figure_caption(stem: str) -> str:
    """The caption sentence of the report figure ``stem`` (:data:`FIGURE_CAPTIONS`)."""
    return FIGURE_CAPTIONS.get(stem, f"Figure {stem.replace('_', ' ')} of this run.")


def _img(path: Path) -> str:
    data = base64.b64encode(path.read_bytes()).decode()
    mime = "image/gif" if path.suffix == ".gif" else "image/png"
    caption = html.escape(figure_caption(path.stem))
    return f'<figure><img src="data:{mime};base64,{data}" alt="{path.stem}"><figcaption>{caption}</figcaption></figure>'


def _discussion(doc: dict) -> str:
    runs = _runs_by(doc, "circle")
    paper = _paper_lookup()
    items = []
    for key in (("nominal", "mgc"), ("adaptive-minus10", "amgc"), ("adaptive-plus10", "amgc"),
                ("adaptive-minus10", "mgc"), ("adaptive-plus10", "mgc")):
        if key in runs and key in paper:
            m, p = runs[key]["metrics"], paper[key]
            ratios = ", ".join(f"{k} ×{m[k] / p[k]:.2f}" for k in ("e_rms_p", "e_max_p", "e_iae_p") if p[k] > 0)
            items.append(f"<li>{CASE_TITLES[key[0]]}, {LABELS[key[1]]}: ours/paper {ratios}.</li>")
    s1 = {c: runs[("nominal", c)]["metrics"] for c in ("mgc", "vdc", "gic") if ("nominal", c) in runs}
    ranking = ""
    if len(s1) == 3:
        for metric in ("e_rms_p", "e_rms_o", "e_iae_p"):
            order = sorted(s1, key=lambda c: s1[c][metric])
            ranking += f"<li>{metric}: " + " &lt; ".join(LABELS[c] for c in order) + " (lower is better)</li>"
    tau = ""
    if s1:
        tau = ", ".join(f"{LABELS[c]} {m['tau_rms']:.1f}" for c, m in s1.items())
    return f"""
<p>The robot is our benchmark model of docs/BENCHMARK.md §3, not the authors' machine (its parameters are not
published), so absolute numbers differ. <b>Where the stand-in differs from the paper:</b> its gravity load is
lower than the paper's τ<sub>rms</sub> ≈ 263 kN·m suggests (ours: {tau} kN·m, about 61), which is why controllers
are compared with each other at matched effort and not torque to the paper's torque; and since that total is
mostly gravity, the effort is matched on the feedback part τ<sub>fb</sub> = τ − τ<sub>ff</sub>
(docs/BENCHMARK.md §5), where controllers differ.</p>
<ul>{''.join(items)}</ul>
<p>Ranking we measure on S1 (reference <code>circle</code>), paper-gain MGC against the benchmarks tuned at
its feedback effort (gains from <code>amgc tune</code>: τ<sub>fb,rms</sub> at most MGC's and no joint's peak
feedback torque above MGC's + 10 %, docs/BENCHMARK.md §7):</p><ul>{ranking}</ul>
<p>The two headline tables below restate this with MGC tuned by the same search ("all tuned"), with a
sentence per comparison on how the ranking moves with the effort level (Pareto fronts) and across the search's
restarts. Where our ranking differs from the paper's (MGC first on every metric), the likely reasons are
that the paper's benchmark gains were tuned by hand, while ours are searched for the lowest
e<sub>rms</sub><sup>p</sup> under an explicit effort constraint, and that our robot and its gravity load are not
the authors'. We report the ranking as measured and do not adjust it.</p>
<p>The paper's printed reference (<code>paper-literal</code>) is a straight segment, not the circle its text
describes (docs/BENCHMARK.md §2 item 1); both are reported in the tables.</p>"""


def compact_gains(g) -> str:
    """Gains for a table cell: a diagonal matrix by its diagonal, equal entries once."""
    def fmt(v):
        a = np.asarray(v, dtype=float)
        if a.ndim == 0:
            return f"{float(a):.4g}"
        if a.ndim >= 2 and a.shape[-1] == a.shape[-2]:
            blocks = a.reshape(-1, a.shape[-1], a.shape[-1])
            if all(np.allclose(b, np.diag(np.diag(b))) for b in blocks) and np.allclose(blocks, blocks[0]):
                a = np.diag(blocks[0])
                return (
                    ("diag(" + ", ".join(f"{x:.4g}" for x in a) + ")") if not np.allclose(a, a[0]) else f"{a[0]:.4g}·I"
                )
        flat = a.ravel()
        if np.allclose(flat, flat[0]):
            return f"{flat[0]:.4g}"
        return "[" + ", ".join(f"{x:.4g}" for x in flat[:8]) + (", …]" if flat.size > 8 else "]")
    if not isinstance(g, dict):
        return html.escape(str(g))
    return ", ".join(f"{html.escape(k)} = {fmt(v) if not isinstance(v, str) else html.escape(v)}" for k, v in g.items())


def _html_table(doc: dict, reference: str) -> str:
    paper = _paper_lookup()
    head = "".join(f"<th>{k}<br><small>{METRIC_UNITS[k]}</small></th>" for k in METRIC_KEYS)
    rows = []
    for (case, name), r in _runs_by(doc, reference).items():
        p = paper.get((case, name))
        cells = []
        for k in METRIC_KEYS:
            v = r["metrics"][k]
            cells.append(f"<td>{v:.4f}" + (f"<br><small>paper {p[k]:.4f}</small>" if p else "") + "</td>")
        status = "" if r["status"] == "ok" else f" <b>({html.escape(r['status'])})</b>"
        rows.append(f"<tr><td>{CASE_TITLES[case]}</td><td>{_label(name, r)}{status}</td>{''.join(cells)}</tr>")
    hl = "".join(
        f"<tr><td>{h['comparison']}</td><td>{h['metric']}</td><td>"
        + ("n/a" if h["ours_percent"] is None else f"{h['ours_percent']:.1f} %")
        + f"</td><td>{h['paper_percent']:.2f} %</td></tr>" for h in headline_percentages(doc, reference))
    return (f"<h3>Reference <code>{reference}</code></h3><table><tr><th>case</th><th>controller</th>{head}</tr>"
            + "".join(rows) + "</table><p>MGC's reduction of each metric (positive: MGC better):</p>"
            "<table><tr><th>comparison</th><th>metric</th><th>ours</th><th>paper's claim</th></tr>" + hl + "</table>")


def _fair_html(doc: dict) -> str:
    from amgc.experiments.fair import headline_html

    return headline_html(doc)


def write_html(doc: dict, out: Path) -> Path:
    """One self-contained page: settings, table, headline numbers, figures and discussion."""
    refs = sorted({r["reference"] for r in doc["runs"]}, key=lambda r: (r != "circle", r))
    pngs = [out / f"{n}.png" for n in ("pareto", "Path_track", "circle", "controller_snaps", "tracking_error",
                                       "torques", "er_10m", "er_10p", "L_hat", "mgc_diagnostics", "amgc_lyapunov",
                                       *BOUNDED_FIGURES)]
    pngs.insert(3, out / "animation.gif")
    gains_rows = "".join(
        f"<tr><td>{html.escape(r['key'])}</td><td>{compact_gains(r['gains_used'])}</td>"
        f"<td>{r['metrics']['tau_rms']:.2f}</td><td>{r['metrics'].get('tau_feedback_rms', float('nan')):.2f}</td>"
        f"<td>{r['metrics'].get('tau_fb_rms', float('nan')):.3f}</td>"
        f"<td>{', '.join(f'{x:.1f}' for x in r['metrics'].get('tau_peak', []))}</td><td>{r['wall_time_s']:.1f}</td></tr>"
        for r in doc["runs"]
        if r["reference"] == "circle"
    )
    banner = f'<p class="banner">{html.escape(doc["note"])}</p>' if doc["quick"] else ""
    body = f"""<!doctype html><html><head><meta charset="utf-8"><title>amgc reproduction</title>
<style>body{{font-family:sans-serif;max-width:1100px;margin:2em auto;line-height:1.4}}
table{{border-collapse:collapse;font-size:12px;margin:.5em 0}}td,th{{border:1px solid #ccc;padding:2px 6px;text-align:right}}
td:first-child,td:nth-child(2){{text-align:left}}small{{color:#777}}
pre{{background:#f6f6f6;padding:1em;overflow-x:auto;font-size:11px}}img{{max-width:100%}}
.banner{{background:#fee;border:2px solid #c00;padding:.6em;font-weight:bold}}figure{{margin:1em 0}}</style></head><body>
<h1>Adaptive Modular Geometric Control — reproduction of the paper's study</h1>{banner}
<p>Plant <code>{html.escape(doc["plant"])}</code>; control at 1 kHz with zero-order hold, RK4 plant;
total wall time {doc["wall_time_s"]:.1f} s. Versions: <code>{html.escape(str(doc["versions"]))}</code></p>
<h2>Scenarios</h2><ul>
<li>S1 nominal: θ(0) = [−10, 70, −90, −70]°, θ̇(0) = 0, exact model; MGC Γ = diag(30,30,30,20,0.1,10), K<sub>v</sub> = 2000·I, k<sub>a</sub> = 0.</li>
<li>S2: θ(0) = θ<sup>d</sup>(0), plant densities ×0.9 and ×1.1, controller keeps the nominal model; AMGC γ = 10⁴, σ = 0.1, L̂(0) = L⁰ (runs of 120 s on the circle, the figures' reference, 60 s on paper-literal; metrics on the first 60 s), with the paper's adaptation law (eq. M_adapt as printed).</li>
<li>S1 start, ±10 % density (not in the paper): S1's θ(0) with S2's plants; AMGC with its default bounded law (eq. M_adapt followed by the log-det Bregman projection onto {{L⁰/c ⪯ L̂ ⪯ c L⁰}}, c = 2; docs/ADAPTATION.md) next to MGC. The paper's law diverges from S1's start.</li></ul>
<h2>Table <code>tab:controller_metrics</code>: ours, with the paper's value below</h2>
{"".join(_html_table(doc, r) for r in refs)}
<p>The same numbers are in <code>table.md</code>, <code>table.csv</code> and <code>metrics.json</code>.</p>
<h2>Discussion</h2>{_discussion(doc)}
<h2>The headline stated twice: paper gains and all tuned (docs/BENCHMARK.md §7)</h2>{_fair_html(doc)}
<h2>Gains and effort (reference circle)</h2>
<table><tr><th>run</th><th>gains</th><th>τ<sub>rms</sub> [kN·m]</th><th>rms of τ − G(q) [kN·m]</th><th>τ<sub>fb,rms</sub> = rms of τ − τ<sub>ff</sub> [kN·m]</th><th>peak |τ| per joint [kN·m]</th><th>wall [s]</th></tr>{gains_rows}</table>
<h2>Figures</h2>{"".join(_img(p) for p in pngs if p.is_file())}
<h2>Contact: the environment at the tip port (docs/CONTACT.md)</h2>{write_contact_section(out, _contact_results_of(doc))}
</body></html>"""
    path = out / "report.html"
    path.write_text(body)
    return path


# ============================== #16: contact results (measured; amgc/data/contact_results.json) =====
#: Figures of the contact section (one row of panels per run): plate-press with MGC and AMGC at
#: the nominal model, and at plant density x0.9 (where they differ).
CONTACT_FIGURES = {"contact_plate_nominal": ("plate-press", ("mgc", "amgc"), 1.0),
                   "contact_plate_minus10": ("plate-press", ("mgc", "amgc"), 0.9)}


def _contact_cell(v, scale: float = 1.0, fmt: str = "{:.3g}") -> str:
    return "–" if v is None else fmt.format(v * scale)


def contact_rows_html(section: dict) -> str:
    """One contact scenario's rows (a section of the results file) as an HTML table."""
    head = ("<tr><th>arm</th><th>controller</th><th>plant density</th><th>status</th><th>f_rms_err [N]</th>"
            "<th>f_max [N]</th><th>contact loss</th><th>e_rms_p_tangential [mm]</th><th>penetration_max [mm]</th>"
            "<th>energy residual [% of actuator work]</th><th>wall [s]</th></tr>")
    rows = []
    for r in section["rows"]:
        e = r.get("energy")
        res = "–" if not e or not e["actuator_work"] else f"{100 * e['residual'] / abs(e['actuator_work']):.2g}"
        status = html.escape(r["status"]) + (
            f" <small>{html.escape(r['message'][:80])}</small>" if r["message"] else ""
        )
        rows.append(
            f"<tr><td>{html.escape(r['arm'])}</td><td>{html.escape(r['label'])}</td><td>{r['density']:g}</td>"
            f"<td>{status}</td><td>{_contact_cell(r['f_rms_err'])}</td>"
            f"<td>{_contact_cell(r['f_max'], fmt='{:.0f}')}</td><td>{_contact_cell(r['contact_loss_fraction'])}</td>"
            f"<td>{_contact_cell(r['e_rms_p_tangential'], 1e3)}</td><td>{_contact_cell(r['penetration_max'], 1e3)}</td>"
            f"<td>{res}</td><td>{r['wall_s']:.0f}</td></tr>"
        )
    return f"<table>{head}{''.join(rows)}</table>"


def contact_findings(section: dict) -> list[str]:
    """Sentences read off one scenario's rows (nothing typed in): the nominal force errors, and
    per density error whether AMGC's f_rms_err is at most MGC's."""
    rows = {(r["arm"], r["controller"], r["density"]): r for r in section["rows"]}
    out = []
    for arm in dict.fromkeys(r["arm"] for r in section["rows"]):
        nominal = [(c, rows[(arm, c, 1.0)]) for c in ("mgc", "amgc", "gic", "ctc") if (arm, c, 1.0) in rows]
        if nominal:
            out.append(
                f"{arm}, nominal model: f_rms_err "
                + ", ".join(f"{r['label']} {_contact_cell(r['f_rms_err'])} N" for _, r in nominal)
                + "; tangential RMS "
                + ", ".join(f"{r['label']} {_contact_cell(r['e_rms_p_tangential'], 1e3)} mm" for _, r in nominal)
                + "."
            )
        for rho in sorted({d for (a, _, d) in rows if a == arm and d != 1.0}):
            a, m = rows.get((arm, "amgc", rho)), rows.get((arm, "mgc", rho))
            if a and m and a["f_rms_err"] is not None and m["f_rms_err"] is not None:
                verdict = "no worse than" if a["f_rms_err"] <= m["f_rms_err"] * (1 + 1e-3) else "worse than"
                out.append(f"{arm}, plant density ×{rho:g}: AMGC's f_rms_err {a['f_rms_err']:.3g} N is {verdict} MGC's"
                           f" {m['f_rms_err']:.3g} N (impact peak {a['f_max']:.0f} N against {m['f_max']:.0f} N,"
                           f" tangential RMS {1e3 * a['e_rms_p_tangential']:.3g} mm against"
                           f" {1e3 * m['e_rms_p_tangential']:.3g} mm).")
    return out


def _contact_results_of(doc: dict) -> dict | None:
    """The results file ``amgc reproduce --contact`` measured into the output directory
    (``doc["contact_results_file"]``), else ``None`` (the package's)."""
    from amgc.experiments.contact_results import load_results

    path = doc.get("contact_results_file")
    return load_results(path) if path else None


def write_contact_section(out: Path, results: dict | None = None) -> str:
    """The report's contact section (HTML) from the measured results file (default the
    package's ``amgc/data/contact_results.json``, written by
    ``python -m amgc.experiments.contact_results SCENARIO``; nothing is simulated here), its
    figures (:func:`contact_figures`: normal force against the desired one, the path on the
    plate, the tip-port power) and ``contact.md``."""
    from amgc.experiments.contact_results import load_results
    from amgc.experiments.contact_tasks import markdown_table

    results = load_results() if results is None else results
    if not results:
        return ("<p>No measured contact results in this installation (run <code>python -m "
                "amgc.experiments.contact_results plate-press</code>).</p>")
    parts, md = [], ["# Contact results (measured)", ""]
    for scenario, section in results.items():
        if section.get("power_flows"):  # eq:vpf: rendered after the scenario tables
            continue
        cmd, date = html.escape(section["command"]), html.escape(section["date"])
        override = section.get("duration_override_s")
        note = f" <b>Shortened runs: {override:g} s each.</b>" if override else ""
        parts.append(f"<h3><code>{html.escape(scenario)}</code> on MuJoCo</h3><p>Measured {date} by "
                     f"<code>{cmd}</code> (rerun it to regenerate; <code>amgc reproduce --contact</code> does it"
                     f" into the output directory).{note} Plant density: the plant's link densities scaled, the"
                     " controllers keep the nominal model.</p>" + contact_rows_html(section)
                     + "<ul>" + "".join(f"<li>{html.escape(s)}</li>" for s in contact_findings(section)) + "</ul>")
        md += [f"## {scenario}", "", f"Measured {section['date']} by `{section['command']}`.", "",
               markdown_table([{**r, "controller": f"{r['arm']} {r['label']}" if scenario != "plate-press"
                                else r["label"]} for r in section["rows"]]), "",
               *[f"- {s}" for s in contact_findings(section)], ""]
    (out / "contact.md").write_text("\n".join(md))
    for key, section in results.items():
        if section.get("power_flows"):
            parts.append(_power_flow_section(key, section))
    return "".join(parts) + "".join(_img(p) for p in contact_figures(out, results))


def contact_figures(out: Path, results: dict | None = None) -> list[Path]:
    """The contact section's figures (:data:`CONTACT_FIGURES` and ``contact_power_flows.png``)
    from the measured ``results`` (default the package's file), drawn into ``out`` unless an
    earlier call drew them there from the same results (a digest in ``contact_figures.sha256``);
    the paths. ``amgc reproduce`` draws them on a worker (figure group ``contact``)."""
    from amgc.experiments.contact_results import load_results

    results = load_results() if results is None else results
    if not results:
        return []
    import hashlib

    figures = []
    # the figures depend on the results only: kept from an earlier report of the same results
    stamp = out / "contact_figures.sha256"
    digest = hashlib.sha256(json.dumps(results, sort_keys=True).encode()).hexdigest()
    fresh = stamp.is_file() and stamp.read_text() == digest
    for name, (scenario, controllers, rho) in CONTACT_FIGURES.items():
        rows = [r for c in controllers for r in results.get(scenario, {}).get("rows", [])
                if r["controller"] == c and r["density"] == rho and "series" in r]
        if not rows:
            continue
        if fresh and (out / f"{name}.png").is_file():
            figures.append(out / f"{name}.png")
            continue
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        from amgc.sim.contact import plot_contact_signals
        from amgc.sim.plotting import save_figure

        fig, axes = plt.subplots(len(rows), 3, figsize=(14, 3.6 * len(rows)), squeeze=False)
        for ax, row in zip(axes, rows):
            s = row["series"]

            def arr(k, s=s):
                return np.array([np.nan if x is None else x for x in s[k]], dtype=float)

            plot_contact_signals(arr("t"), arr("f_n"), arr("f_d"), (arr("u"), arr("w")), (arr("u_d"), arr("w_d")),
                                 arr("port_power"), s["t_trace"], f"{row['label']}, plant density ×{rho:g}", axes=ax)
        fig.suptitle(f"{scenario} on MuJoCo (measured {results[scenario]['date']}; thinned series of the results file)")
        fig.subplots_adjust(left=0.06, right=0.94, top=0.9, bottom=0.08, wspace=0.35, hspace=0.4)
        path = out / f"{name}.png"
        save_figure(fig, path, dpi=90)
        figures.append(path)
    for key, section in results.items():
        if section.get("power_flows"):
            path = _power_flow_figure(out, key, section, fresh)
            if path is not None:
                figures.append(path)
    stamp.write_text(digest)
    return figures


def _power_flow_section(key: str, section: dict) -> str:
    """A power-flow section of the results file (eq. ``eq:vpf`` in contact): a table of the
    flows' work per module and at the port, the modules' sum against the largest flow (its
    figure: :func:`_power_flow_figure`)."""
    head = ("<tr><th>controller</th><th>plant density</th><th>status</th><th>∫p<sub>i</sub> dt per body module [J]</th>"
            "<th>∫p<sub>n+1</sub> dt, the port [J]</th><th>largest |flow| [W]</th>"
            "<th>largest |Σ balance| [W]</th></tr>")
    rows = []
    for r in section["rows"]:
        f = r.get("power_flows")
        if f is None:
            rows.append(f"<tr><td>{html.escape(r['label'])}</td><td>{r['density']:g}</td>"
                        f"<td>{html.escape(r['status'])}</td><td colspan=4>–</td></tr>")
            continue
        rows.append(f"<tr><td>{html.escape(r['label'])}</td><td>{r['density']:g}</td><td>{html.escape(r['status'])}</td>"
                    f"<td>{', '.join(f'{x:.3g}' for x in f['module_work'])}</td><td>{f['port_work']:.3g}</td>"
                    f"<td>{f['max_abs_flow']:.3g}</td><td>{f['max_abs_balance']:.2g}</td></tr>")
    text = (f"<h3>Virtual power flows (eq. <code>eq:vpf</code>), {html.escape(section.get('scenario', key))}</h3>"
            f"<p>Measured {html.escape(section['date'])} by <code>{html.escape(section['command'])}</code>"
            + (f" (runs of {section['duration_override_s']:g} s)" if section.get("duration_override_s") else "")
            + ". p<sub>i</sub> = ⟨F<sup>r</sup><sub>i</sub> − F<sub>i</sub>, V<sup>r</sup><sub>i</sub> − V<sub>i</sub>⟩"
            " with the plant's transmitted wrenches including the environment's; p<sub>n+1</sub> the environment"
            " port's. Summed over the modules the internal flows cancel: Σ⟨dB<sub>i</sub>, dV<sub>i</sub>⟩ +"
            " p<sub>n+1</sub> − (joint ports) − (eq. dthetar residual) = 0 up to round-off (docs/CONTACT.md).</p>"
            f"<table>{head}{''.join(rows)}</table>")
    return text


def _power_flow_figure(out: Path, key: str, section: dict, fresh: bool) -> Path | None:
    """``contact_power_flows.png``: ``p_i``, ``p_{n+1}`` over time per run of a power-flow
    section (kept if ``fresh`` and there); ``None`` if no run has flows."""
    ok = [r for r in section["rows"] if r.get("power_flows") is not None]
    path = out / "contact_power_flows.png"
    if not ok:
        return None
    if fresh and path.is_file():
        return path
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from amgc.sim.plotting import save_figure

    fig, axes = plt.subplots(1, len(ok), figsize=(4.6 * len(ok), 3.6), squeeze=False, sharex=True)
    for ax, r in zip(axes[0], ok):
        s = r["series"]
        t = np.asarray(s["t"], dtype=float)
        for i, p in enumerate(s["p_i"]):
            ax.plot(t, np.asarray(p, dtype=float), lw=0.9, label=f"p_{i + 1}")
        ax.plot(t, np.asarray(s["p_port"], dtype=float), "k--", lw=1.0, label="p_n+1 (port)")
        ax.set_title(f"{r['label']}, density ×{r['density']:g}", fontsize=9)
        ax.set_xlabel("t [s]")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    axes[0, 0].set_ylabel("virtual power flow [W]")
    fig.suptitle(f"eq:vpf in {section.get('scenario', key)} (measured {section['date']})", fontsize=10)
    fig.subplots_adjust(left=0.07, right=0.98, top=0.84, bottom=0.14, wspace=0.3)
    save_figure(fig, path, dpi=90)
    return path
