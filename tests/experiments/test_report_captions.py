"""Report figure captions are sentences, not file stems (#11)."""

from __future__ import annotations

from amgc.experiments import report


def test_every_report_figure_has_a_sentence_caption():
    stems = ("pareto", "Path_track", "circle", "animation", "controller_snaps", "tracking_error", "torques",
             "er_10m", "er_10p", "L_hat", "mgc_diagnostics", "amgc_lyapunov", *report.BOUNDED_FIGURES)
    for stem in stems:
        caption = report.figure_caption(stem)
        assert caption != stem
        assert caption[0].isupper() and caption.endswith(".") and len(caption.split()) >= 6, stem
    assert report.figure_caption("other_plot").endswith(".")
