"""`amgc tune`: the same search for every controller, matched feedback effort, Pareto rows,
restarts, resumable evaluation logs (tiny horizons: the structure, not the numbers)."""

from __future__ import annotations

import itertools
import json

import numpy as np
import pytest

from amgc.errors import InputError, UnknownNameError
from amgc.experiments import tune as T


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    out = tmp_path_factory.mktemp("tune")
    budget = T.Budget(samples=3, refine=2, restarts=2, horizon=0.3)
    doc = T.run_tuning(["mgc", "ctc", "amgc"], budget, out, workers=0)
    return out, budget, doc


def test_every_controller_gets_a_record_with_its_command(tiny, tmp_path):
    doc = tiny[2]
    assert set(doc["records"]) == {"mgc", "ctc", "amgc"}
    for name, rec in doc["records"].items():
        assert rec["stage"] == T.SPACES[name].stage
        assert rec["command"].startswith("amgc tune --controller mgc ctc amgc")
        assert rec["search"]["restarts"] == 2 and len(rec["restarts"]["winners"]) == 2
        s = rec["restarts"]["e_rms_p"]
        if s["restarts_feasible"]:
            assert s["min"] <= s["median"] <= s["max"]
        if rec["feasible"]:  # matched at level 1 against the paper-gain controller of its stage
            t = next(iter(rec["paper_gain_effort"].values()))
            assert rec["metrics"]["tau_fb_rms"] <= t["tau_fb_rms"] * (1 + 1e-9)
    # MGC's own paper gains are a candidate: its tuned error is never worse at the same effort
    mgc = doc["records"]["mgc"]
    assert mgc["metrics"]["e_rms_p"] <= mgc["paper_gain_effort"]["circle"]["e_rms_p"]
    gains = tmp_path / "g.json"
    pareto = tmp_path / "p.json"
    T.write_tuned(doc, gains, pareto)
    g = json.loads(gains.read_text())
    assert set(g["controllers"]) == {"mgc", "ctc", "amgc"} and all(r["command"] for r in g["controllers"].values())
    p = json.loads(pareto.read_text())
    assert set(p["fronts"]) == {"mgc", "ctc"}  # S1 controllers only
    assert set(p["fronts"]["mgc"]) == {"circle", "paper-literal"} and p["command"]


def test_pareto_rows_are_monotone_in_effort(tiny):
    _, _, doc = tiny
    for name, fronts in doc["pareto"].items():
        for ref, rows in fronts.items():
            assert [r["level"] for r in rows] == list(T.EFFORT_LEVELS)
            for key in T.ERROR_KEYS:
                vals = [np.inf if r[key] is None else r[key] for r in rows]
                assert all(b <= a for a, b in itertools.pairwise(vals)), (name, ref, key)  # more effort: no worse


def test_every_other_effort_level_gets_its_own_refinement():
    """S1 searches run their own Nelder-Mead at every front level other than 1 (``refine``
    evaluations each, on the first reference); the front at a level is at least as good as the
    best point of its own refinement feasible there; S2 searches refine at level 1 only."""
    budget = T.Budget(samples=2, refine=3, restarts=1, horizon=0.3)
    job = T.search_job("ctc", 0, budget)
    assert set(job["refined_at_levels"]) == {f"{c:g}" for c in T.EFFORT_LEVELS if c != 1.0}
    by_key = {e["key"]: e for e in job["evaluations"]}
    for keys in job["refined_at_levels"].values():
        assert 1 <= len(keys) <= budget.refine
        assert all(by_key[k]["reference"] == "circle" for k in keys)
    _, front = T.assemble("ctc", [job], budget, "amgc tune --controller ctc")
    target = job["targets"]["circle"]
    for row in front["circle"]:
        own = [by_key[k]["metrics"]["e_rms_p"] for k in job["refined_at_levels"].get(f"{row['level']:g}", [])
               if T.feasible(by_key[k]["metrics"], target, row["level"])]
        if own:
            assert row["e_rms_p"] <= min(own)
    s2 = T.search_job("amgc", 0, T.Budget(samples=2, refine=1, restarts=1, horizon=0.3))
    assert s2["refined_at_levels"] == {}


def test_rerun_resumes_from_the_logs(tiny):
    out, budget, doc = tiny
    again = T.run_tuning(["ctc"], budget, out, workers=0)
    n = doc["records"]["ctc"]["search"]["evaluations"]
    assert again["reused"] >= n and again["records"]["ctc"]["metrics"] == doc["records"]["ctc"]["metrics"]


def test_feasibility_is_the_effort_bound():
    target = {"tau_fb_rms": 2.0, "tau_fb_peak": [10.0, 10.0]}
    ok = {"status": "ok", "tau_fb_rms": 1.9, "tau_fb_peak": [10.9, 1.0]}
    assert T.feasible(ok, target) and not T.feasible(ok, target, level=0.5)
    assert not T.feasible({**ok, "tau_fb_peak": [11.1, 1.0]}, target)  # every joint's peak is bounded
    assert T.feasible({**ok, "tau_fb_peak": [21.9, 1.0]}, target, level=2.0)  # the bound scales with the level
    assert not T.feasible({**ok, "tau_fb_peak": [22.1, 1.0]}, target, level=2.0)
    assert not T.feasible({"status": "diverged"}, target)


def test_bad_requests_are_named():
    with pytest.raises(UnknownNameError, match="controller: expected one of"):
        T.run_tuning(["pid"], T.Budget(), "/nonexistent")
    with pytest.raises(InputError, match="samples: expected a positive integer"):
        T.Budget(samples=0)
    with pytest.raises(InputError, match="horizon: expected a positive"):
        T.Budget(horizon=-1.0)


def test_a_smaller_budget_counts_only_its_own_evaluations(tiny):
    out, _, _ = tiny
    small = T.Budget(samples=2, refine=0, restarts=1, horizon=0.3)
    doc = T.run_tuning(["ctc"], small, out, workers=0)
    rec = doc["records"]["ctc"]
    assert rec["search"]["evaluations"] == 2 * 2  # two Sobol points on both references, all reused
    assert doc["reused"] >= 4  # (plus the winner's look-up on the second reference)
