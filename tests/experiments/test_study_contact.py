"""Contact scenarios in study files (issue 16): spec checks, and a tiny plate-press study end
to end whose rows equal the direct runs."""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest

from amgc.experiments.study import StudySpecError, load_spec, parse_spec, run_study
from amgc.sim.metrics import CONTACT_METRIC_KEYS

STUDY = Path(__file__).resolve().parents[2] / "studies" / "contact_density.toml"


def _doc(**run):
    doc = tomllib.loads(STUDY.read_text())
    doc["run"].update(run)
    return doc


def test_the_example_contact_study_parses_with_the_scenario_defaults():
    spec = load_spec(STUDY)
    assert spec.run["scenario"] == spec.run["reference"] == "plate-press"
    assert spec.run["plant"] == "mujoco" and spec.run["duration"] == 64.0
    assert [c.name for c in spec.controllers] == ["mgc", "amgc", "gic", "ctc"]
    doc = _doc()
    del doc["run"]["plant"]
    assert parse_spec(doc).run["plant"] == "mujoco"  # the contact scenarios' default plant


@pytest.mark.parametrize("change, key", [
    ({"run": {"duration": 3.0}}, "run.duration"),                 # ends before the force ramp does
    ({"run": {"reference": "circle"}}, "run.reference"),          # the scenario has its own path
    ({"controllers": ["vdc"]}, r"controllers\[0\].name"),          # no environment port
    ({"run": {"scenario": "table-press"}}, "run.scenario"),       # an arm's scenario, not the 4R's
    ({"run": {"scenario": "wall-press"}}, "run.scenario"),
])
def test_contact_study_files_are_checked_by_key(change, key):
    doc = _doc()
    for table, value in change.items():
        if isinstance(value, dict):
            doc[table].update(value)
        else:
            doc[table] = value
    with pytest.raises(StudySpecError, match=key):
        parse_spec(doc)


@pytest.mark.slow
def test_tiny_contact_study_end_to_end_equals_the_direct_runs(tmp_path):
    """plate-press for 4.3 s (approach, ramp, 0.3 s of the circle), MGC at two plant densities:
    the study table carries the contact metrics, equal to :func:`run_contact`'s."""
    from amgc.experiments.contact_tasks import run_contact

    doc = _doc(duration=4.3)
    doc["controllers"] = ["mgc"]
    doc["perturbations"]["density"]["scale"] = {"grid": [1.0, 1.1]}
    outcome = run_study(parse_spec(doc), tmp_path, workers=0, progress=False)
    df = outcome.table
    assert df["status"].tolist() == ["ok", "ok"]
    for rho, row in zip((1.0, 1.1), df.itertuples()):
        direct = run_contact("plate-press", "mgc", plant="mujoco", density_scale=rho, duration=4.3).metrics()
        for k in CONTACT_METRIC_KEYS:
            assert getattr(row, k) == pytest.approx(direct[k], rel=1e-12, abs=1e-15), k
    assert df["f_rms_err"][0] <= 0.05 * 5000.0 and df["contact_loss_fraction"][0] == 0.0
    assert df["f_max"][1] > df["f_max"][0]  # the heavier plant hits the plate harder
    summary = (tmp_path / "summary.md").read_text()
    assert "## Contact" in summary and "f_rms_err median" in summary
    assert np.isfinite(outcome.summary["controllers"]["mgc"]["f_rms_err"]["median"])
    # resumed from the stored rows (their schema holds the contact columns)
    again = run_study(parse_spec(doc), tmp_path, workers=0, progress=False)
    assert (again.ran, again.reused) == (0, 2)
