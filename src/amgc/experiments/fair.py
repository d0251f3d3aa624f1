"""The fair comparison of ``amgc reproduce`` (docs/BENCHMARK.md §7): the headline stated twice,
the Pareto fronts, the adaptive comparison at matched adaptation.

- **Paper gains**: MGC with the paper's gains against the benchmarks tuned at MGC's feedback
  effort (what the paper compares).
- **All tuned**: every controller at its best at the same feedback effort (MGC tuned too).
- **Pareto fronts** (``pareto.png``, ``pareto.md``): the committed fronts of ``amgc tune``
  (package data ``pareto.json``; the searches are not rerun), with the paper-gain point and
  this run's tuned points marked.

Each headline comparison comes with a sentence saying which ranking holds and how robust it is:
across effort levels (does the same controller lead on the Pareto front at every level?) and
across search restarts (is the gap larger than the spread of the restarts' winners?).
"""

from __future__ import annotations

import html
import json
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

ERROR_KEYS = ("e_rms_p", "e_rms_o", "e_iae_p")
S1_ROWS = {"paper gains": ("mgc", "vdc", "gic", "ctc"), "all tuned": ("mgc@tuned", "vdc", "gic", "ctc")}
NAMES = {"mgc": "MGC", "amgc": "AMGC", "vdc": "VDC", "gic": "GIC", "ctc": "CTC", "slotine-li": "Slotine–Li",
         "lee-natural": "Lee–Kwon–Park"}
ADAPTIVE_ROWS = ("amgc", "amgc@tuned", "slotine-li", "slotine-li@tuned", "lee-natural", "lee-natural@tuned", "mgc")


def row_label(row: str) -> str:
    """``"mgc"`` -> ``"MGC (paper gains)"``, ``"mgc@tuned"`` -> ``"MGC (tuned)"``, ``"vdc"`` ->
    ``"VDC (tuned)"`` (the benchmarks are only run tuned), ``"slotine-li"`` -> ``"Slotine–Li
    (defaults)"``."""
    name, _, variant = row.partition("@")
    base = NAMES.get(name, name)
    if variant:
        return f"{base} ({variant})"
    if name in ("mgc", "amgc"):
        return f"{base} (paper gains)"
    if name in ("vdc", "gic", "ctc"):
        return f"{base} (tuned)"
    return f"{base} (defaults)"


def pareto_data() -> dict:
    """The committed Pareto fronts (package data ``pareto.json``), or {}."""
    f = resources.files("amgc.data").joinpath("pareto.json")
    return json.loads(f.read_text()) if f.is_file() else {}


def _runs(doc: dict, reference: str) -> dict[tuple[str, str], dict]:
    return {(r["case"], r.get("row", r["controller"])): r for r in doc["runs"] if r["reference"] == reference}


def _reduction(a: float, b: float) -> float | None:
    """MGC's reduction of a metric against ``b``, in percent (positive: MGC better)."""
    return None if b is None or a is None or b <= 0 else 100.0 * (b - a) / b


def _front(pareto: dict, name: str, reference: str) -> list[dict]:
    return pareto.get("fronts", {}).get(name, {}).get(reference, [])


def _robustness_levels(pareto: dict, reference: str, mgc_row: str, other: str, mgc_paper_e: float) -> str:
    """How the e_rms_p ranking moves with the effort level on the committed fronts."""
    fo = _front(pareto, other, reference)
    if not fo:
        return "no committed Pareto front for this reference"
    if mgc_row == "mgc":  # the paper's MGC is one point: at which effort does the benchmark reach it?
        reach = [r["level"] for r in fo if r["e_rms_p"] is not None and r["e_rms_p"] <= mgc_paper_e]
        if not reach:
            return (f"{NAMES[other]} does not reach paper-gain MGC's e_rms_p at any effort level up to "
                    f"{fo[-1]['level']:g}× MGC's feedback effort")
        return (f"{NAMES[other]} reaches paper-gain MGC's e_rms_p already at {min(reach):g}× MGC's feedback effort"
                f" ({len(reach)} of {len(fo)} levels)")
    fm = _front(pareto, "mgc", reference)
    pairs = [(a, b) for a, b in zip(fm, fo) if a["e_rms_p"] is not None and b["e_rms_p"] is not None]
    if not pairs:
        return "the fronts have no common feasible level"
    wins = [a["level"] for a, b in pairs if a["e_rms_p"] < b["e_rms_p"]]
    levels = ", ".join(f"{a['level']:g}×" for a, _ in pairs)
    return (f"on the fronts MGC leads at {len(wins)} of {len(pairs)} effort levels ({levels})"
            + (f"; MGC leads at {', '.join(f'{w:g}×' for w in wins)}" if 0 < len(wins) < len(pairs) else ""))


#: Rows of the S1 headline -> labels of the density study with the same gains
#: (``studies/density_mc_tuned.toml``).
DENSITY_LABELS = {"mgc": "mgc-paper", "mgc@tuned": "mgc-tuned", "vdc": "vdc", "gic": "gic", "ctc": "ctc"}
DENSITY_COMMAND = ("amgc study studies/density_mc_tuned.toml --out results/study-density-mc-tuned && "
                   "python -m amgc.experiments.fair density results/study-density-mc-tuned")


def density_data() -> dict:
    """The committed summary of the density study at the headline's gains (package data
    ``density_tuned.json``, written by :func:`summarise_density_study`), or {}."""
    f = resources.files("amgc.data").joinpath("density_tuned.json")
    return json.loads(f.read_text()) if f.is_file() else {}


def summarise_density_study(study_dir: str | Path) -> dict:
    """Per label of a finished density study (``table.csv`` in ``study_dir``): status counts,
    median and 95th percentile of ``e_rms_p`` and ``e_ss_p`` [m] over the runs that finished,
    and every sample's ``e_rms_p`` (None where the run did not finish), so that paired
    comparisons (sample *i* is the same plant for every controller) can be counted."""
    import pandas as pd

    study_dir = Path(study_dir)
    table = pd.read_csv(study_dir / "table.csv")
    out: dict[str, Any] = {"command": DENSITY_COMMAND, "study": str(table["study"].iloc[0]),
                           "samples": int(table["sample"].nunique()), "labels": {}}
    for label, sub in table.groupby("label", sort=False):
        sub = sub.sort_values("sample")
        ok = sub[sub["status"] == "ok"]
        entry: dict[str, Any] = {"controller": str(sub["controller"].iloc[0]), "runs": int(len(sub)),
                                 "ok": int(len(ok))}
        for key in ("e_rms_p", "e_ss_p"):
            v = ok[key].to_numpy(dtype=float)
            entry[key] = {"median": float(np.median(v)), "p95": float(np.percentile(v, 95))} if v.size else None
        entry["e_rms_p_by_sample"] = [float(e) if st == "ok" and np.isfinite(e) else None
                                      for e, st in zip(sub["e_rms_p"], sub["status"])]
        if "wall_time_s" in sub:
            entry["wall_time_s"] = float(sub["wall_time_s"].sum())
        out["labels"][str(label)] = entry
    return out


def _robustness_density(density: dict, mgc_row: str, other: str, mgc_leads_s1: bool | None = None) -> str:
    """The ranking across the density study at these gains: medians, p95s, paired wins, and
    (given who leads on S1) whether the study's majority ranking is S1's or the opposite."""
    labels = density.get("labels", {})
    a, b = labels.get(DENSITY_LABELS.get(mgc_row, "")), labels.get(DENSITY_LABELS.get(other, ""))
    if not a or not b or not a["e_rms_p"] or not b["e_rms_p"]:
        return ""
    pairs = [(x, y) for x, y in zip(a["e_rms_p_by_sample"], b["e_rms_p_by_sample"]) if x is not None and y is not None]
    wins = sum(x < y for x, y in pairs)
    return (f"; across the {density['samples']}-sample density study at these gains (±10 % per link, start on"
            f" the path) e_rms_p median / p95 {row_label(mgc_row)} {a['e_rms_p']['median']:.2e} /"
            f" {a['e_rms_p']['p95']:.2e} m, {row_label(other)} {b['e_rms_p']['median']:.2e} /"
            f" {b['e_rms_p']['p95']:.2e} m, MGC tracks better in {wins} of {len(pairs)} paired samples"
            + ("" if mgc_leads_s1 is None or 2 * wins == len(pairs) else
               " (the same ranking as on S1)" if (2 * wins > len(pairs)) == mgc_leads_s1 else
               " (the opposite ranking to S1's)"))


def _restart_spread(tuned: dict, name: str) -> tuple[float, float] | None:
    s = tuned.get(name, {}).get("restarts", {}).get("e_rms_p", {})
    return None if s.get("min") is None else (s["min"], s["max"])


def headline(doc: dict, reference: str, pareto: dict | None = None, tuned: dict | None = None,
             density: dict | None = None) -> list[dict]:
    """The two headline tables of S1 on ``reference``: ``[{"title", "rows", "comparisons"}]``;
    rows carry the metrics, comparisons MGC's reductions, the paper's and a sentence (whose
    robustness part draws on the Pareto fronts, the restarts and, on ``circle``, the density
    study at the same gains: ``density``, default the committed :func:`density_data`)."""
    from amgc.experiments.reproduce import paper_table, tuned_gains

    pareto = pareto_data() if pareto is None else pareto
    density = density_data() if density is None else density
    tuned = tuned_gains().get("controllers", {}) if tuned is None else tuned
    runs = _runs(doc, reference)
    paper_rows = {(r["case"], r["controller"]): r for r in paper_table()["rows"]}
    claims = paper_table()["headlines"]
    out = []
    for title, rows in S1_ROWS.items():
        table = []
        for row in rows:
            r = runs.get(("nominal", row))
            if r is None:
                continue
            p = paper_rows.get(("nominal", row.partition("@")[0]))
            table.append({"row": row, "label": row_label(row), "metrics": r["metrics"], "status": r["status"],
                          "paper": None if p is None else {k: p[k] for k in ERROR_KEYS + ("tau_rms",)}})
        comps = []
        mgc_row = rows[0]
        a = runs.get(("nominal", mgc_row))
        for other in ("vdc", "gic", "ctc"):
            b = runs.get(("nominal", other))
            if a is None or b is None:
                continue
            red = {k: _reduction(a["metrics"][k], b["metrics"][k]) for k in ERROR_KEYS}
            paper = {k: claims.get(f"mgc_vs_{other}_{k}_percent") for k in ERROR_KEYS}
            comps.append({"mgc": mgc_row, "other": other, "ours_percent": red, "paper_percent": paper,
                          "sentence": _sentence(mgc_row, other, a, b, red, paper, reference, pareto, tuned,
                                                density if reference == "circle" else {})})
        out.append({"title": title, "rows": table, "comparisons": comps})
    return out


def _sentence(mgc_row, other, a, b, red, paper, reference, pareto, tuned, density=None) -> str:
    e = red["e_rms_p"]
    lead = row_label(mgc_row) if e is not None and e > 0 else row_label(other)
    if paper["e_rms_p"] is None:
        verdict = "(the paper has no such comparison)"
    else:
        verdict = ("the paper's ranking holds" if e is not None and e > 0 else "the paper's ranking does not hold")
    effort = (f"feedback effort τ_fb,rms {a['metrics'].get('tau_fb_rms', float('nan')):.2f} vs "
              f"{b['metrics'].get('tau_fb_rms', float('nan')):.2f} kN·m")
    cuts = ", ".join(f"{_fmt(v, '+.1f')} % on {k}" + ("" if paper[k] is None else f" (paper {paper[k]:+.2f} %)")
                     for k, v in red.items())
    text = (f"{row_label(mgc_row)} vs {row_label(other)}: {lead} tracks better on e_rms_p; MGC's reduction {cuts},"
            f" at {effort}; {verdict}. Robustness: "
            + _robustness_levels(pareto, reference, mgc_row, other, a["metrics"]["e_rms_p"]))
    # MGC's first, then the other's (a tuple: a set's order would follow the string hash, per process)
    names = dict.fromkeys((mgc_row.partition("@")[0], other) if "@" in mgc_row else (other,))
    spreads = [(n, _restart_spread(tuned, n)) for n in names]
    gap = abs(a["metrics"]["e_rms_p"] - b["metrics"]["e_rms_p"])
    sp = [f"{NAMES[n]} {lo:.4f}–{hi:.4f}" for n, s in spreads if s for lo, hi in [s]]
    if sp and reference == "circle":
        width = max(hi - lo for _, s in spreads if s for lo, hi in [s])
        text += (f"; restart winners' e_rms_p {', '.join(sp)} m: the gap {gap:.4f} m is "
                 + ("larger than" if gap > width else "within") + " the search's spread")
    return text + _robustness_density(density or {}, mgc_row, other, e is not None and e > 0) + "."


def adaptive_table(doc: dict, reference: str) -> list[dict]:
    """S2 rows at matched adaptation: metrics, feedback effort and the physical consistency
    of the estimates (``min_eig_Lhat`` and the fraction of the run with some ``L_hat_i`` not
    positive definite)."""
    runs = _runs(doc, reference)
    rows = []
    for case in ("adaptive-minus10", "adaptive-plus10"):
        for row in ADAPTIVE_ROWS:
            r = runs.get((case, row))
            if r is not None:
                rows.append({"case": case, "row": row, "label": row_label(row), "metrics": r["metrics"],
                             "status": r["status"], "gains": r.get("gains_used"), "within_bound": _within(r)})
    return rows


def _within(run: dict) -> bool | None:
    """Whether an S2 run is within AMGC-paper's effort bound of ``amgc tune`` (RMS and peaks)."""
    from amgc.experiments.reproduce import tuned_gains
    from amgc.experiments.tune import EFFORT_TOLERANCE, feasible

    target = tuned_gains().get("controllers", {}).get("amgc", {}).get("paper_gain_effort", {}).get("circle")
    if not target or "tau_fb_peak" not in run["metrics"]:
        return None
    return feasible({**run["metrics"], "status": run["status"]}, target, 1.0, EFFORT_TOLERANCE["S2"])


def adaptive_sentences(rows: list[dict]) -> list[str]:
    """Per S2 case: which tuned adaptive law tracks best, and which ever leave P(4)."""
    out = []
    for case in dict.fromkeys(r["case"] for r in rows):
        tuned = [r for r in rows if r["case"] == case and r["row"].endswith("@tuned") and r["status"] == "ok"]
        if not tuned:
            continue
        best = min(tuned, key=lambda r: r["metrics"]["e_rms_p"])
        bad = [r["label"] for r in rows if r["case"] == case
               and (r["metrics"].get("consistency_violation_fraction") or 0.0) > 0]
        over = [r["label"] for r in tuned if r["within_bound"] is False]
        out.append(f"{case}: at matched adaptation (γ, σ by the same search, feedback effort within AMGC-paper's) "
                   f"{best['label']} tracks best (e_rms_p {best['metrics']['e_rms_p']:.2e} m); "
                   + (f"no γ, σ of {', '.join(over)} meets the bound (the row is the search's least-violating "
                      "point); " if over else "")
                   + (f"estimates leave the physically consistent set P(4) in: {', '.join(bad)}." if bad else
                      "no estimate leaves the physically consistent set P(4)."))
    return out


# ------------------------------------------------------------------------------ markdown
def _fmt(v, spec=".4f") -> str:
    return "n/a" if v is None or (isinstance(v, float) and not np.isfinite(v)) else format(v, spec)


def headline_markdown(doc: dict, pareto: dict | None = None, tuned: dict | None = None) -> str:
    """Both headline tables, the comparisons' sentences and the adaptive table (Markdown)."""
    lines = []
    refs = sorted({r["reference"] for r in doc["runs"]}, key=lambda r: (r != "circle", r))
    for ref in refs:
        for h in headline(doc, ref, pareto, tuned):
            lines += [
                f"### Headline, {h['title']} (S1, reference `{ref}`)",
                "",
                (
                    "| row | e_rms_p [m] | e_rms_o [deg] | e_iae_p [m s] | τ_fb,rms [kN·m] | peak τ, max joint [kN·m] |"
                    " τ_rms [kN·m] |"
                ),
                "|---|---|---|---|---|---|---|",
            ]
            for r in h["rows"]:
                m, p = r["metrics"], r["paper"]
                def cell(k, m=m, p=p):
                    return f"{m[k]:.4f}" + (f" / {p[k]:.4f}" if p else "")
                lines.append(f"| {r['label']} | {cell('e_rms_p')} | {cell('e_rms_o')} | {cell('e_iae_p')} | "
                             f"{_fmt(m.get('tau_fb_rms'), '.3f')} | {max(m['tau_peak']):.1f} | "
                             f"{m['tau_rms']:.2f}" + (f" / {p['tau_rms']:.1f}" if p else "") + " |")
            lines += ["", "Cells: ours / paper's. MGC's reduction of each metric: positive when MGC tracks better.", ""]
            lines += [f"- {c['sentence']}" for c in h["comparisons"]]
            lines.append("")
        rows = adaptive_table(doc, ref)
        if rows:
            lines += [f"### Adaptive comparison at matched adaptation (S2, reference `{ref}`)", "",
                      ("| case | row | e_rms_p [m] | e_rms_o [deg] | τ_fb,rms [kN·m] | within AMGC's effort bound |"
                       " min λ(L̂) | time with L̂ ⊁ 0 | γ, σ |"), "|---|---|---|---|---|---|---|---|---|"]
            for r in rows:
                m, g = r["metrics"], r["gains"] or {}
                gs = ", ".join(f"{g[k]:.3g}" for k in ("gamma", "sigma") if isinstance(g.get(k), (int, float)))
                lines.append(f"| {r['case']} | {r['label']} | {m['e_rms_p']:.5f} | {m['e_rms_o']:.4f} | "
                             f"{_fmt(m.get('tau_fb_rms'), '.3f')} | "
                             f"{ {True: 'yes', False: 'no', None: 'n/a'}[r['within_bound']]} | "
                             f"{_fmt(m.get('min_eig_Lhat'), '.3g')} | "
                             f"{_fmt(m.get('consistency_violation_fraction'), '.0%')} | {gs} |")
            lines.append("")
            lines += [f"- {t}" for t in adaptive_sentences(rows)]
            lines.append("")
    return "\n".join(lines)


def pareto_markdown(pareto: dict | None = None) -> str:
    """The committed fronts as tables: best e_rms_p (restarts' min–max), e_rms_o, e_iae_p per
    effort level and controller."""
    pareto = pareto_data() if pareto is None else pareto
    if not pareto:
        return "No committed Pareto fronts (run `amgc tune`).\n"
    lines = [(f"Command: `{pareto['command']}` ({pareto['wall_time_s'] / 60:.1f} min wall on 2 cores shared with"
              " other jobs)."),
             "", pareto["note"], ""]
    for ref, t in pareto["paper_gain_targets"].items():
        lines += [(f"#### Reference `{ref}` (MGC-paper: τ_fb,rms = {t['tau_fb_rms']:.3f} kN·m, e_rms_p = "
                   f"{t['e_rms_p']:.4f} m, e_rms_o = {t['e_rms_o']:.4f} deg, e_iae_p = {t['e_iae_p']:.4f} m s)"), "",
                  "| controller | " + " | ".join(f"{c:g}×" for c in pareto["levels"]) + " |",
                  "|---|" + "---|" * len(pareto["levels"])]
        for key in ERROR_KEYS:
            for name, fronts in pareto["fronts"].items():
                cells = []
                for row in fronts.get(ref, []):
                    s = row[f"{key}_restarts"]
                    cells.append(_fmt(row[key]) + ("" if s["min"] is None else
                                                   f" ({s['min']:.4f}–{s['max']:.4f}, {s['restarts_feasible']})"))
                lines.append(f"| {NAMES[name]} {key} | " + " | ".join(cells) + " |")
        lines.append("")
    lines.append("Cell: the lowest value over every evaluation feasible at that level (MGC's includes its paper "
                 "gains); in brackets the restarts' winners (min–max, number of restarts with a feasible point).")
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------------------ figure
def pareto_figure(pareto: dict | None = None, doc: dict | None = None, title: str = ""):
    """``pareto.png``: rows e_rms_p, e_rms_o, e_iae_p; columns the references; one curve per
    controller (best over restarts; band: the restarts' winners), MGC-paper marked by a star and
    this run's tuned rows (``doc``) by circles."""
    import matplotlib.pyplot as plt

    from amgc.sim.plotting import log_axis

    pareto = pareto_data() if pareto is None else pareto
    refs = list(pareto.get("paper_gain_targets", {})) or ["circle"]
    fig, axes = plt.subplots(len(ERROR_KEYS), len(refs), figsize=(6.2 * len(refs), 3.2 * len(ERROR_KEYS)),
                             squeeze=False)
    colours = {"mgc": "C0", "vdc": "C1", "gic": "C2", "ctc": "C3"}
    for j, ref in enumerate(refs):
        t = pareto.get("paper_gain_targets", {}).get(ref)
        runs = _runs(doc, ref) if doc else {}
        for i, key in enumerate(ERROR_KEYS):
            ax = axes[i, j]
            for name, fronts in pareto.get("fronts", {}).items():
                rows = [r for r in fronts.get(ref, []) if r[key] is not None]
                if not rows:
                    continue
                x = [r["tau_fb_rms_bound"] for r in rows]
                ax.plot(x, [r[key] for r in rows], "-o", ms=3, color=colours.get(name), label=NAMES[name])
                band = [(r["tau_fb_rms_bound"], r[f"{key}_restarts"]) for r in rows if r[f"{key}_restarts"]["min"]]
                if band:
                    ax.fill_between([b[0] for b in band], [b[1]["min"] for b in band], [b[1]["max"] for b in band],
                                    color=colours.get(name), alpha=0.15, lw=0)
            if t:
                ax.plot([t["tau_fb_rms"]], [t[key]], "k*", ms=12, label="MGC (paper gains)")
                ax.axvline(t["tau_fb_rms"], color="k", lw=0.6, ls=":")
            for row in ("mgc@tuned", "vdc", "gic", "ctc"):
                r = runs.get(("nominal", row))
                if r and r["status"] == "ok" and "tau_fb_rms" in r["metrics"]:
                    ax.plot([r["metrics"]["tau_fb_rms"]], [r["metrics"][key]], "o", mfc="none", ms=8,
                            color=colours.get(row.partition("@")[0]))
            log_axis(ax)
            ax.set_xlabel("feedback effort bound τ_fb,rms [kN·m]")
            ax.set_ylabel(f"best {key}")
            ax.grid(True, alpha=0.3, which="both")
            if i == 0:
                ax.set_title(f"S1, reference {ref}", fontsize=10)
            if i == 0 and j == 0:
                ax.legend(fontsize=7)
    cmd = pareto.get("command", "no committed fronts")
    fig.suptitle((title + "\n" if title else "") + f"Pareto fronts at matched feedback effort (from `{cmd}`;"
                 " rings: this run's tuned rows)", fontsize=9)
    fig.set_layout_engine("tight", rect=None)  # = tight_layout(), done in the draw (save_figure)
    return fig


def headline_html(doc: dict, pareto: dict | None = None, tuned: dict | None = None) -> str:
    """The Markdown of :func:`headline_markdown` and :func:`pareto_markdown` as HTML."""
    return _md_to_html(headline_markdown(doc, pareto, tuned) + "\n### Pareto fronts\n\n" + pareto_markdown(pareto))


def _md_to_html(md: str) -> str:
    """The small Markdown subset written above (headings, pipe tables, bullets, paragraphs)."""
    out, table = [], []

    def flush():
        if table:
            head, *body = [r for r in table if not set(r.replace("|", "").strip()) <= {"-"}]
            def cells(r, tag):
                return "".join(f"<{tag}>{html.escape(c.strip())}</{tag}>" for c in r.strip("|").split("|"))
            out.append("<table><tr>" + cells(head, "th") + "</tr>" + "".join(f"<tr>{cells(r, 'td')}</tr>" for r in body)
                       + "</table>")
            table.clear()

    for line in md.splitlines():
        if line.startswith("|"):
            table.append(line)
            continue
        flush()
        if line.startswith("#"):
            level = len(line) - len(line.lstrip("#"))
            out.append(f"<h{level}>{html.escape(line.lstrip('#').strip())}</h{level}>")
        elif line.startswith("- "):
            out.append(f"<p>• {html.escape(line[2:])}</p>")
        elif line.strip():
            out.append(f"<p>{html.escape(line)}</p>")
    flush()
    return "\n".join(out)


def write(doc: dict, out: Path) -> list[Path]:
    """``pareto.png``, ``pareto.md`` and ``headline.md`` into ``out``."""
    return write_pareto(doc, out) + write_headline(doc, out)


def _quick_tag(doc: dict) -> str:
    return " (QUICK run: rings not comparable)" if doc.get("quick") else ""


#: The runs :func:`write_pareto` reads: the S1 rows (case ``nominal``) of every reference (its
#: rings); ``amgc reproduce`` draws it as soon as they are done.
PARETO_CASES = ("nominal",)


def write_pareto(doc: dict, out: Path) -> list[Path]:
    """``pareto.png`` and ``pareto.md`` into ``out``: the committed fronts and this run's tuned
    rows, which ``doc`` needs only for the cases :data:`PARETO_CASES`."""
    import matplotlib

    matplotlib.use("Agg")
    from amgc.sim.plotting import save_figure

    out = Path(out)
    fig = pareto_figure(doc=doc, title=_quick_tag(doc).strip())
    save_figure(fig, out / "pareto.png", dpi=110)
    (out / "pareto.md").write_text("# Pareto fronts (`amgc tune`)\n\n" + pareto_markdown())
    return [out / "pareto.png", out / "pareto.md"]


def write_headline(doc: dict, out: Path) -> list[Path]:
    """``headline.md`` into ``out`` (from every run of ``doc``)."""
    path = Path(out) / "headline.md"
    path.write_text(f"# Headline{_quick_tag(doc)}\n\n" + headline_markdown(doc))
    return [path]


def main(argv: list[str] | None = None) -> int:
    """``python -m amgc.experiments.fair density STUDY_DIR [--out FILE]``: summarise a finished
    density study into the package data the headline reads (default
    ``src/amgc/data/density_tuned.json``)."""
    import argparse

    ap = argparse.ArgumentParser(prog="python -m amgc.experiments.fair")
    sub = ap.add_subparsers(dest="what", required=True)
    d = sub.add_parser("density", help="summarise a density study (table.csv) for the headline")
    d.add_argument("study_dir")
    d.add_argument("--out", default=str(Path(__file__).resolve().parents[1] / "data" / "density_tuned.json"))
    args = ap.parse_args(argv)
    if not (Path(args.study_dir) / "table.csv").is_file():
        ap.error(f"study_dir: expected a finished study directory with table.csv, got {args.study_dir!r}")
    doc = summarise_density_study(args.study_dir)
    Path(args.out).write_text(json.dumps(doc, indent=1))
    print(f"wrote {args.out}: " + ", ".join(f"{k} e_rms_p median {v['e_rms_p']['median']:.3g} m"
                                            for k, v in doc["labels"].items() if v["e_rms_p"]))
    return 0


__all__: list[Any] = [
    "adaptive_table",
    "density_data",
    "headline",
    "summarise_density_study",
    "headline_markdown",
    "pareto_figure",
    "pareto_markdown",
    "row_label",
    "write",
    "write_headline",
    "write_pareto",
    "PARETO_CASES",
]


if __name__ == "__main__":
    raise SystemExit(main())
