"""The table's column order and the per-controller summary (JSON and Markdown).

Part of :mod:`amgc.experiments.study` (see its docstring for the whole pipeline).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from amgc.experiments.study.spec import STATUSES, SUMMARY_METRICS, StudySpec

from amgc.sim.metrics import CONTACT_METRIC_KEYS as CONTACT_METRICS  # issue 16 (docs/CONTACT.md)


def _tidy(df):
    """Fixed column order: run identity, grid, parameters, status, metrics, plant, timing."""
    lead = ["index", "run_id", "study", "controller", "label", "seed", "sample", "grid_point"]
    tail = ["gains", "status", "message", "t_end"]
    metric_like = [c for c in df.columns if c.startswith(("e_", "tau_")) or c == "min_eig_Lhat"
                   or c.startswith("min_") or c.startswith("max_") or c in CONTACT_METRICS]
    plant = [c for c in df.columns if c.startswith("plant.")]
    rest = [c for c in df.columns if c not in lead + tail + metric_like + plant + ["wall_time_s"]]
    grid = [c for c in rest if c.startswith("grid.")]
    params = [c for c in rest if not c.startswith("grid.")]
    order = [c for c in lead if c in df.columns] + grid + params + [c for c in tail if c in df.columns] \
        + metric_like + plant + (["wall_time_s"] if "wall_time_s" in df.columns else [])
    df = df[order].sort_values("index", kind="stable").reset_index(drop=True)
    df["message"] = df["message"].fillna("").astype(str)
    return df


def _nan_to_none(x):
    if isinstance(x, dict):
        return {k: _nan_to_none(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_nan_to_none(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def _stats(values) -> dict:
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return {"median": math.nan, "p95": math.nan}
    return {"median": float(np.median(v)), "p95": float(np.percentile(v, 95))}


def summarise(table, spec: StudySpec) -> dict:
    """Per controller (label): status counts, median and 95th percentile of ``e_ss_p`` and
    ``e_rms_p`` over the runs that finished (status ``ok``); per grid point the same medians."""
    doc: dict[str, Any] = {"study": spec.name, "description": spec.description, "seed": spec.seed,
                           "samples": spec.samples, "controllers": {}, "grid": []}
    for c in spec.controllers:
        sub = table[table["label"] == c.label]
        ok = sub[sub["status"] == "ok"]
        entry = {"controller": c.name, "runs": int(len(sub)),
                 **{s: int((sub["status"] == s).sum()) for s in STATUSES}}
        for m in SUMMARY_METRICS:
            entry[m] = _stats(ok[m])
        for m in CONTACT_METRICS:  # issue 16: a contact study's metrics
            if m in table.columns:
                entry[m] = _stats(ok[m])
        doc["controllers"][c.label] = entry
        gcols = [f"grid.{a}" for a, _ in spec.grid_axes(c.label)]
        if gcols:
            for gp, g in sub.groupby("grid_point", sort=True):
                gok = g[g["status"] == "ok"]
                doc["grid"].append({"label": c.label, "grid_point": int(gp),
                                    **{col[5:]: float(g[col].iloc[0]) for col in gcols},
                                    "runs": int(len(g)), "diverged": int((g["status"] == "diverged").sum()),
                                    "error": int((g["status"] == "error").sum()),
                                    **{f"{m}_median": _stats(gok[m])["median"] for m in SUMMARY_METRICS}})
    return doc


def _fmt(x) -> str:
    return "–" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f"{x:.4g}"


def summary_markdown(summary: dict) -> str:
    lines = [f"# Study `{summary['study']}`", ""]
    if summary.get("description"):
        lines += [summary["description"], ""]
    lines += [f"{summary.get('runs', '?')} runs (seed {summary['seed']}, {summary['samples']} samples per grid point;"
              f" {summary.get('ran', '?')} ran, {summary.get('reused', '?')} reused from earlier runs)."
              " Statistics over the runs with status `ok`.", "",
              "| controller | runs | ok | diverged | error | e_ss_p median [m] | e_ss_p p95 [m] |"
              " e_rms_p median [m] | e_rms_p p95 [m] |",
              "|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for label, e in summary["controllers"].items():
        lines.append(f"| {label} | {e['runs']} | {e['ok']} | {e['diverged']} | {e['error']} | "
                     f"{_fmt(e['e_ss_p']['median'])} | {_fmt(e['e_ss_p']['p95'])} | "
                     f"{_fmt(e['e_rms_p']['median'])} | {_fmt(e['e_rms_p']['p95'])} |")
    contact = [m for m in CONTACT_METRICS if any(m in e for e in summary["controllers"].values())]
    if contact:  # issue 16
        lines += ["", "## Contact", "", "| controller | " + " | ".join(f"{m} median | {m} p95" for m in contact) + " |",
                  "|---|" + "---:|" * (2 * len(contact))]
        for label, e in summary["controllers"].items():
            lines.append(f"| {label} | " + " | ".join(f"{_fmt(e[m]['median'])} | {_fmt(e[m]['p95'])}"
                                                     for m in contact) + " |")
    if summary.get("grid"):
        keys = [k for k in summary["grid"][0] if k not in ("label", "grid_point", "runs", "diverged", "error",
                                                            "e_ss_p_median", "e_rms_p_median")]
        allkeys = sorted({k for g in summary["grid"] for k in g} - {"label", "grid_point", "runs", "diverged", "error",
                                                                    "e_ss_p_median", "e_rms_p_median"},
                         key=lambda k: (k not in keys, k))
        lines += ["", "## Grid", "", "| controller | " + " | ".join(allkeys) + " | runs | diverged | error |"
                  " e_ss_p median [m] | e_rms_p median [m] |",
                  "|---|" + "---:|" * (len(allkeys) + 5)]
        for g in summary["grid"]:
            lines.append(f"| {g['label']} | " + " | ".join(_fmt(g.get(k)) for k in allkeys)
                         + f" | {g['runs']} | {g['diverged']} | {g['error']} | {_fmt(g['e_ss_p_median'])} |"
                           f" {_fmt(g['e_rms_p_median'])} |")
    return "\n".join(lines) + "\n"

