"""The fair comparison: committed tuned gains beat the paper's at the same feedback effort;
the headline sentences follow the data; the committed Pareto fronts are complete."""

from __future__ import annotations

import copy
import json

import numpy as np

import pytest

from amgc.experiments import fair
from amgc.experiments.reproduce import tuned_gains
from amgc.experiments.tune import EFFORT_LEVELS, SPACES, evaluate, peak_bound


def test_committed_gains_hold_every_controller_with_its_command():
    ctrl = tuned_gains()["controllers"]
    assert set(SPACES) <= set(ctrl)
    for name, rec in ctrl.items():
        assert rec["command"].startswith("amgc tune"), name
        assert rec["stage"] == SPACES[name].stage


def test_tuned_mgc_no_worse_than_paper_mgc_at_the_same_feedback_effort():
    """Both 60 s S1 runs, reference circle, with the committed gains."""
    rec = tuned_gains()["controllers"]["mgc"]
    paper = evaluate("mgc", {}, "S1", "circle", 60.0)
    tuned = evaluate("mgc", rec["gains"], "S1", "circle", 60.0)
    assert tuned["status"] == paper["status"] == "ok"
    assert tuned["tau_fb_rms"] <= paper["tau_fb_rms"] * (1 + 1e-6)
    assert all(a <= b * (1 + 1e-6) for a, b in zip(tuned["tau_fb_peak"], peak_bound(paper)))
    assert tuned["e_rms_p"] <= paper["e_rms_p"]


def test_committed_pareto_fronts_span_half_to_twice_mgc_effort():
    p = fair.pareto_data()
    assert p["command"].startswith("amgc tune") and p["wall_time_s"] > 0
    assert len(p["levels"]) >= 5 and min(p["levels"]) <= 0.5 and max(p["levels"]) >= 2.0
    assert set(p["fronts"]) == {n for n, s in SPACES.items() if s.stage == "S1"}
    for name, fronts in p["fronts"].items():
        assert set(fronts) == {"circle", "paper-literal"}, name
        for rows in fronts.values():
            assert [r["level"] for r in rows] == list(EFFORT_LEVELS)
    assert "circle" in fair.pareto_markdown(p)


def _doc(e_mgc, e_vdc):
    def run(row, e):
        return {"reference": "circle", "case": "nominal", "controller": row.partition("@")[0], "row": row,
                "status": "ok", "metrics": {"e_rms_p": e, "e_rms_o": 0.1, "e_iae_p": 1.0, "tau_fb_rms": 2.0,
                                            "tau_peak": [1.0], "tau_rms": 60.0}}
    return {"runs": [run("mgc", e_mgc), run("mgc@tuned", e_mgc), run("vdc", e_vdc)], "quick": False}


@pytest.mark.parametrize(("e_mgc", "e_vdc", "verdict"), [(0.1, 0.2, "holds"), (0.2, 0.1, "does not hold")])
def test_sentence_follows_the_numbers(e_mgc, e_vdc, verdict):
    pareto = {"fronts": {}}
    heads = fair.headline(_doc(e_mgc, e_vdc), "circle", pareto, tuned={})
    assert [h["title"] for h in heads] == ["paper gains", "all tuned"]
    for h in heads:
        (c,) = h["comparisons"]
        assert f"the paper's ranking {verdict}" in c["sentence"]
        assert c["ours_percent"]["e_rms_p"] == pytest.approx(100 * (e_vdc - e_mgc) / e_vdc)


def test_robustness_counts_pareto_levels():
    def front(es):
        return [{"level": c, "e_rms_p": e} for c, e in zip(EFFORT_LEVELS, es)]

    pareto = {"fronts": {"mgc": {"circle": front([0.3, 0.2, 0.1, 0.09, 0.08])},
                         "vdc": {"circle": front([0.25, 0.21, 0.15, 0.1, 0.07])}}}
    text = fair._robustness_levels(pareto, "circle", "mgc@tuned", "vdc", 0.1)
    assert "MGC leads at 3 of 5 effort levels" in text
    text = fair._robustness_levels(copy.deepcopy(pareto), "circle", "mgc", "vdc", 0.15)
    assert "reaches paper-gain MGC's e_rms_p already at 1×" in text


def test_row_labels_and_html():
    assert fair.row_label("mgc") == "MGC (paper gains)" and fair.row_label("mgc@tuned") == "MGC (tuned)"
    assert fair.row_label("vdc") == "VDC (tuned)" and fair.row_label("slotine-li") == "Slotine–Li (defaults)"
    out = fair._md_to_html("### T\n\n| a | b |\n|---|---|\n| 1 | 2 |\n\n- x < y")
    assert "<h3>T</h3>" in out and "<th>a</th>" in out and "<td>2</td>" in out and "x &lt; y" in out


# ------------------------------------------------------------------ the adaptive comparison
def _adaptive_row(case, row, e, status="ok", within=True, violation=0.0):
    return {"case": case, "row": row, "label": fair.row_label(row), "status": status, "within_bound": within,
            "metrics": {"e_rms_p": e, "consistency_violation_fraction": violation}}


def test_adaptive_sentences_name_the_best_tuned_law_the_bound_and_p4():
    rows = [_adaptive_row("adaptive-minus10", "amgc@tuned", 8e-4),
            _adaptive_row("adaptive-minus10", "slotine-li@tuned", 3e-4, within=False, violation=0.2),
            _adaptive_row("adaptive-minus10", "lee-natural@tuned", 9e-4),
            _adaptive_row("adaptive-minus10", "slotine-li", 1e-4, violation=0.5),  # untuned: never "best"
            _adaptive_row("adaptive-plus10", "amgc@tuned", 7e-4),
            _adaptive_row("adaptive-plus10", "lee-natural@tuned", 6e-4, status="diverged")]
    minus, plus = fair.adaptive_sentences(rows)
    # the best tracker among the tuned rows, even when it misses the bound: the sentence says so
    assert minus.startswith("adaptive-minus10:") and "Slotine–Li (tuned) tracks best (e_rms_p 3.00e-04 m)" in minus
    assert "no γ, σ of Slotine–Li (tuned) meets the bound" in minus
    assert "leave the physically consistent set P(4) in: Slotine–Li (tuned), Slotine–Li (defaults)" in minus
    # a diverged row is not a winner; no violation -> the sentence says none leaves P(4)
    assert "AMGC (tuned) tracks best (e_rms_p 7.00e-04 m)" in plus
    assert "meets the bound" not in plus and "no estimate leaves the physically consistent set P(4)" in plus


def test_adaptive_sentences_skip_cases_without_a_tuned_run():
    assert fair.adaptive_sentences([_adaptive_row("adaptive-plus10", "amgc", 1e-3)]) == []


def test_bound_column_is_the_tuners_feasibility_against_amgc_paper():
    from amgc.experiments.reproduce import tuned_gains

    target = tuned_gains()["controllers"]["amgc"]["paper_gain_effort"]["circle"]
    at = {"status": "ok", "metrics": {"tau_fb_rms": target["tau_fb_rms"], "tau_fb_peak": target["tau_fb_peak"]}}
    assert fair._within(at) is True
    louder = {"status": "ok", "metrics": {**at["metrics"], "tau_fb_rms": 1.5 * target["tau_fb_rms"]}}
    assert fair._within(louder) is False
    peaky = {"status": "ok", "metrics": {**at["metrics"], "tau_fb_peak": [2 * p for p in target["tau_fb_peak"]]}}
    assert fair._within(peaky) is False
    assert fair._within({**at, "status": "diverged"}) is False
    assert fair._within({"status": "ok", "metrics": {"tau_fb_rms": 1.0}}) is None  # no peaks recorded


# ------------------------------------------------------------------ the density study at the headline's gains
def test_density_study_summary_and_its_sentence(tmp_path):
    import pandas as pd

    rows = []
    for sample in range(4):
        rows.append({"study": "d", "label": "mgc-tuned", "controller": "mgc", "sample": sample, "status": "ok",
                     "e_rms_p": [1e-3, 2e-3, 3e-3, 9e-3][sample], "e_ss_p": 1e-4, "wall_time_s": 1.0})
        rows.append({"study": "d", "label": "vdc", "controller": "vdc", "sample": sample,
                     "status": "diverged" if sample == 3 else "ok",
                     "e_rms_p": [2e-3, 1e-3, 4e-3, float("nan")][sample], "e_ss_p": 2e-4, "wall_time_s": 1.0})
    pd.DataFrame(rows).to_csv(tmp_path / "table.csv", index=False)
    out = tmp_path / "density.json"
    assert fair.main(["density", str(tmp_path), "--out", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert doc["samples"] == 4 and doc["command"].startswith("amgc study studies/density_mc_tuned.toml")
    v = doc["labels"]["vdc"]
    assert (v["runs"], v["ok"]) == (4, 3) and v["e_rms_p_by_sample"][3] is None
    assert v["e_rms_p"]["median"] == pytest.approx(2e-3)
    assert doc["labels"]["mgc-tuned"]["e_rms_p"]["p95"] == pytest.approx(np.percentile([1e-3, 2e-3, 3e-3, 9e-3], 95))
    text = fair._robustness_density(doc, "mgc@tuned", "vdc")
    assert "MGC tracks better in 2 of 3 paired samples" in text and "4-sample density study" in text
    assert fair._robustness_density(doc, "mgc", "vdc") == ""  # no paper-gain MGC in this study: no claim
    heads = fair.headline(_doc(0.1, 0.2), "circle", {"fronts": {}}, tuned={}, density=doc)
    tuned_vdc = heads[1]["comparisons"][0]["sentence"]
    assert "MGC tracks better in 2 of 3 paired samples (the same ranking as on S1)" in tuned_vdc
    assert tuned_vdc.endswith(".")
    flipped = fair.headline(_doc(0.2, 0.1), "circle", {"fronts": {}}, tuned={}, density=doc)
    assert "(the opposite ranking to S1's)" in flipped[1]["comparisons"][0]["sentence"]


def test_density_summary_needs_a_finished_study(tmp_path, capsys):
    with pytest.raises(SystemExit):
        fair.main(["density", str(tmp_path)])
    assert "expected a finished study directory with table.csv" in capsys.readouterr().err
