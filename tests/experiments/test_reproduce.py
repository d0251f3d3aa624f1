"""`amgc reproduce --quick` end to end: every row present, metrics finite, files non-empty."""

from __future__ import annotations

import json
import math

import pytest

from amgc.experiments.reproduce import CASE_CONTROLLERS, PAPER_ROWS, REFERENCES, plan, reproduce
from amgc.sim.metrics import METRIC_KEYS

FIGURES = ("Path_track", "circle", "controller_snaps", "tracking_error", "torques", "er_10m", "er_10p", "L_hat",
           "mgc_diagnostics", "amgc_lyapunov")


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce")
    doc = reproduce(out, quick=True, workers=2, progress=False)
    return out, doc


def test_all_rows_present_and_finite(quick_run):
    out, doc = quick_run
    assert doc["quick"] and "QUICK" in doc["note"]
    keys = {(r["reference"], r["case"], r["controller"]) for r in doc["runs"]}
    expected = {(ref, case, c) for ref in REFERENCES for case, cs in CASE_CONTROLLERS.items() for c in cs}
    assert keys == expected
    for r in doc["runs"]:
        assert r["status"] == "ok", r["key"]
        assert all(math.isfinite(r["metrics"][k]) for k in METRIC_KEYS), r["key"]
        assert r["wall_time_s"] > 0 and r["gains_used"] is not None
    on_disk = json.loads((out / "metrics.json").read_text())
    assert on_disk["versions"]["pinocchio"] and len(on_disk["runs"]) == len(plan(quick=True))
    assert len(plan(quick=True)) >= len(expected)  # plus the tuned variants of paper-gain controllers


def test_tables_figures_report(quick_run):
    out, doc = quick_run
    table = (out / "table.md").read_text()
    assert "QUICK" in table
    for case, c in PAPER_ROWS:
        assert "/" in table  # ours / paper cells
    csv_lines = (out / "table.csv").read_text().strip().splitlines()
    assert len(csv_lines) == 1 + len(doc["runs"]) + len(REFERENCES) * len(PAPER_ROWS)
    for name in FIGURES:
        assert (out / f"{name}.png").stat().st_size > 10_000, name
    assert (out / "animation.gif").stat().st_size > 10_000
    html = (out / "report.html").read_text()
    assert "QUICK RUN" in html and html.count("data:image/") >= len(FIGURES)
    assert "tab:controller_metrics" in html


def test_both_headlines_and_the_pareto_figure(quick_run):
    out, doc = quick_run
    rows = {r.get("row") for r in doc["runs"] if r["case"] == "nominal"}
    assert {"mgc", "mgc@tuned", "vdc", "gic", "ctc"} <= rows
    headline = (out / "headline.md").read_text()
    for text in ("MGC (tuned)", "MGC (paper gains)", "Headline, paper gains", "Headline, all tuned",
                 "Adaptive comparison at matched adaptation", "Robustness:"):
        assert text in headline, text
    assert "MGC (tuned)" in (out / "table.md").read_text()
    assert (out / "pareto.png").stat().st_size > 10_000
    assert "Headline, all tuned" in (out / "report.html").read_text()
    assert "amgc tune" in (out / "pareto.md").read_text()


def test_bounded_adaptation_rows_laws_and_figures(quick_run):
    """#12: the S2 AMGC rows mirror the paper with its law; the S1 +-10 % rows run AMGC's
    bounded default next to MGC; the report names each row's law; the figures exist."""
    out, doc = quick_run
    laws = {(r["reference"], r["case"]): r["gains_used"].get("law") for r in doc["runs"] if r["controller"] == "amgc"}
    for (ref, case), law in laws.items():
        assert law == ("paper" if case.startswith("adaptive") else "bounded"), (ref, case)
    assert {"nominal-minus10", "nominal-plus10"} <= {case for _, case in laws}
    for r in doc["runs"]:
        if r["controller"] == "amgc" and r["case"].startswith("nominal"):
            assert r["metrics"]["min_bound_margin"] >= -1e-8
    table = (out / "table.md").read_text()
    assert "AMGC (paper law)" in table and "AMGC (bounded, c = 2)" in table
    for name in ("s1_density_minus10", "s1_density_plus10", "amgc_bounds"):
        assert (out / f"{name}.png").stat().st_size > 10_000, name


# ------------------------------------------------------------------ issue 16: the contact section
def test_report_has_the_measured_contact_section(quick_run):
    """Rendered from the package's measured file (no contact run inside reproduce)."""
    from amgc.experiments.contact_results import load_results
    from amgc.experiments.report import CONTACT_FIGURES

    out, doc = quick_run
    html = (out / "report.html").read_text()
    measured = load_results()
    assert "Contact: the environment at the tip port" in html and measured["plate-press"]["command"] in html
    assert "amgc reproduce --contact" in html and "contact_results_file" not in doc
    for name in CONTACT_FIGURES:
        assert (out / f"{name}.png").stat().st_size > 10_000, name
    assert "| amgc | 1.1 |" in (out / "contact.md").read_text()


@pytest.mark.slow
def test_figures_drawn_on_the_workers_are_the_files_drawn_here(quick_run, tmp_path):
    """``reproduce`` draws the figure groups on its worker processes; drawn one after the other
    in this process they are the same bytes (and the same list, in the same order)."""
    from amgc.experiments import report

    out, doc = quick_run
    files = report.write_figures(doc, tmp_path)
    assert [f.name for f in files][:7] == ["Path_track.png", "tracking_error.png", "torques.png", "circle.png",
                                           "controller_snaps.png", "mgc_diagnostics.png", "animation.gif"]
    for f in files:
        if f.suffix in (".png", ".gif"):
            assert f.read_bytes() == (out / f.name).read_bytes(), f.name
    with pytest.raises(ValueError, match="group"):
        report.figure_group("nowhere", doc, tmp_path)


def test_the_study_reference_keeps_the_samples_of_every_grid():
    """The rows alternate two grids; each is sampled once per process, with the reference's own
    numbers."""
    import numpy as np

    from amgc.experiments.reproduce import _ReferenceOnGrids
    from amgc.experiments.tune import benchmark_reference

    own = benchmark_reference("circle")
    ref = _ReferenceOnGrids(own)
    a, b = np.arange(301) * 1e-3, np.arange(601) * 1e-3
    sa, sb = ref.sample(a), ref.sample(b)
    assert ref.sample(a) is sa and ref.sample(b) is sb  # no new evaluation on either grid
    for s, t in ((sa, a), (sb, b)):
        fresh = own._evaluate(t)
        for field in ("q", "dq", "ddq", "T_tip"):
            assert np.array_equal(getattr(s, field), getattr(fresh, field)), field
    assert ref.name == own.name and ref.robot is own.robot
    assert ref.sample(a + 1e-3) is not sa  # another grid of the same length


def test_a_figure_group_is_ready_when_the_runs_it_reads_are_done():
    """``reproduce`` draws a figure group on the workers as soon as its runs (its cases, on the
    figures' reference; the Pareto figure's S1 rows on every reference) are done; a group that
    reads none (the contact section's) at once."""
    from amgc.experiments.reproduce import _EarlyFigures

    class Executor:
        def __init__(self):
            self.calls = []

        def submit(self, fn, *args):
            self.calls.append(args)
            return args

    specs = plan(quick=True)
    ex = Executor()
    figures = _EarlyFigures("out", True, ex)
    assert figures.ready(specs, []) == ["contact"]
    done = [{"key": s.key} for s in specs if s.case != "nominal" or s.reference != "circle"]
    assert "s1" not in figures.ready(specs, done) and "animation" not in figures.ready(specs, done)
    assert {"adaptive", "bounded", "contact"} == set(figures.ready(specs, done))  # fair: S1 of the circle too
    nominal = [{"key": s.key} for s in specs if s.case == "nominal" and s.reference == "circle"]
    assert {"s1", "animation", "adaptive", "bounded", "contact"} == set(figures.ready(specs, done + nominal)) - {"fair"}
    assert {"s1", "animation", "contact"} == set(figures.ready(specs, nominal))
    literal = [{"key": s.key} for s in specs if s.case == "nominal" and s.reference == "paper-literal"]
    assert "fair" in figures.ready(specs, nominal + literal) and "fair" not in figures.ready(specs, literal)
    figures.submit("s1", nominal)
    assert "s1" not in figures.ready(specs, done + nominal)
    group, doc, _, reference = ex.calls[0]
    assert group == "s1" and doc["quick"] and doc["runs"] == nominal and reference == "circle"
    assert _EarlyFigures("out", True, None).ready(specs, done + nominal) == []  # no pool: none early
    # the runs are handed out by the first group that reads them: S1 of the circle, ..., then the rest
    order = sorted(specs, key=lambda s: figures.priority(s, specs))
    blocks = [figures.priority(s, specs) for s in order]
    assert blocks == sorted(blocks) and order[0].key.startswith("circle/nominal/")
    assert {s.key for s in order if figures.priority(s, specs) == 4} == {x["key"] for x in literal}


def test_the_workers_get_one_blas_thread_and_the_parent_keeps_its_environment(monkeypatch):
    import os

    from amgc.experiments.reproduce import WORKER_THREAD_ENV, _Pool

    monkeypatch.delenv("OPENBLAS_NUM_THREADS", raising=False)
    monkeypatch.setenv("OMP_NUM_THREADS", "3")  # the user's setting is kept
    with _Pool(2) as pool:
        got = pool.executor.submit(os.getenv, "OPENBLAS_NUM_THREADS").result()
        omp = pool.executor.submit(os.getenv, "OMP_NUM_THREADS").result()
    assert (got, omp) == ("1", "3")
    assert "OPENBLAS_NUM_THREADS" not in os.environ and os.environ["OMP_NUM_THREADS"] == "3"
    assert "OPENBLAS_NUM_THREADS" in WORKER_THREAD_ENV


def test_a_worker_runs_the_exit_hooks_of_its_tasks_before_it_ends(tmp_path):
    """The workers end by ``os._exit`` (no interpreter teardown) from their first exit hook,
    which runs last: a hook a task registered still runs."""
    import atexit
    import pathlib

    from amgc.experiments.reproduce import _Pool

    marks = [tmp_path / f"hook{i}" for i in range(2)]
    with _Pool(2) as pool:
        for mark in marks:  # a hook in at least one worker (maybe both in one)
            assert pool.executor.submit(atexit.register, pathlib.Path.touch, mark).result() is pathlib.Path.touch
    assert all(mark.is_file() for mark in marks)


def test_the_long_adaptive_runs_are_on_the_figures_reference_only():
    """AMGC's paper-law S2 rows run 120 s where the L_hat figure draws them (the circle) and
    60 s on paper-literal; every row's metrics are on the first 60 s."""
    from amgc.experiments.reproduce import FIGURE_REFERENCE, PAPER_LAW_CASES

    for quick in (False, True):
        specs = plan(quick=quick)
        base = 60.0 / (10.0 if quick else 1.0)
        for s in specs:
            long = s.controller == "amgc" and not s.variant and s.case in PAPER_LAW_CASES
            expected = 2 * base if long and s.reference == FIGURE_REFERENCE else base
            assert s.duration == pytest.approx(expected), s.key
            assert s.metrics_horizon == pytest.approx(base), s.key
        assert sum(s.duration > base for s in specs) == len(PAPER_LAW_CASES)


def test_versions_name_the_installed_packages():
    import matplotlib
    import scipy

    from amgc.experiments.reproduce import _version, _versions

    v = _versions()
    assert v["scipy"] == scipy.__version__ and v["matplotlib"] == matplotlib.__version__
    assert v["pinocchio"] and v["mujoco"] and v["numba"]
    assert _version("json", "no-such-distribution-amgc") == __import__("json").__version__  # the module's own
