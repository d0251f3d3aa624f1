"""The measured contact results (issue 16): the package's file, its report section, and the
command that writes it (a shortened run, slow)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from amgc.experiments.contact_results import load_results, measure, results_path, thinned_indices
from amgc.experiments.report import CONTACT_FIGURES, contact_findings, write_contact_section
from amgc.sim.metrics import CONTACT_METRIC_KEYS


def test_the_package_file_holds_every_plate_press_run_with_its_command():
    doc = load_results()
    assert results_path().is_file() and "plate-press" in doc
    section = doc["plate-press"]
    assert section["command"].startswith("python -m amgc.experiments.contact_results plate-press")
    assert section["date"] and section["duration_override_s"] is None
    got = {(r["controller"], r["density"]) for r in section["rows"]}
    assert got == {(c, d) for c in ("mgc", "amgc", "gic", "ctc") for d in (1.0, 0.9, 1.1)}
    for r in section["rows"]:
        assert r["status"] == "ok" and r["duration_s"] == 64.0
        assert all(r[k] is not None and np.isfinite(r[k]) for k in CONTACT_METRIC_KEYS)
        e = r["energy"]  # the tip port's balance, within the integration error
        assert abs(e["residual"]) < 0.01 * abs(e["actuator_work"])
    by = {(r["controller"], r["density"]): r for r in section["rows"]}  # the checks, as measured
    for c in ("mgc", "amgc"):
        m = by[(c, 1.0)]
        assert m["contact_loss_fraction"] == 0.0 and m["f_rms_err"] <= 0.05 * 5000.0
        assert m["e_rms_p_tangential"] <= 0.005
    for rho in (0.9, 1.1):
        assert by[("amgc", rho)]["f_rms_err"] <= by[("mgc", rho)]["f_rms_err"] * (1.0 + 1e-3)
    flows = doc.get("plate-press power flows")
    if flows is not None:  # eq:vpf: the modules' flows sum to the port's within round-off
        for r in flows["rows"]:
            f = r["power_flows"]
            assert f["max_abs_flow"] > 0 and f["max_abs_balance"] < 1e-9 * f["max_abs_flow"]
            assert len(f["module_work"]) == 4 and len(r["series"]["p_i"]) == 4
    if "table-press" in doc:  # the check on Panda and UR5 with default gains (MGC, AMGC)
        rows = doc["table-press"]["rows"]
        assert {r["arm"] for r in rows} == {"panda", "ur5"} and all(r["status"] == "ok" for r in rows)
        for r in rows:
            if r["controller"] in ("mgc", "amgc"):
                assert r["f_rms_err"] <= 0.1 * 10.0 and r["contact_loss_fraction"] == 0.0, r["arm"] + r["controller"]


def test_the_report_section_renders_the_file_without_simulating(tmp_path):
    doc = load_results()
    text = write_contact_section(tmp_path, doc)
    for name in CONTACT_FIGURES:
        assert (tmp_path / f"{name}.png").is_file() and name in text
    stamp = tmp_path / "contact_figures.sha256"
    mtime = {n: (tmp_path / f"{n}.png").stat().st_mtime_ns for n in CONTACT_FIGURES}
    assert write_contact_section(tmp_path, doc) == text  # the same results: figures kept
    assert all((tmp_path / f"{n}.png").stat().st_mtime_ns == t for n, t in mtime.items())
    stamp.write_text("other results")
    write_contact_section(tmp_path, doc)
    assert all((tmp_path / f"{n}.png").stat().st_mtime_ns > t for n, t in mtime.items())
    assert doc["plate-press"]["command"] in text
    for r in doc["plate-press"]["rows"]:
        assert f"{r['f_rms_err']:.3g}" in text
    md = (tmp_path / "contact.md").read_text()
    assert "| amgc | 0.9 |" in md and doc["plate-press"]["date"] in md
    assert any("no worse than" in s or "worse than" in s for s in contact_findings(doc["plate-press"]))
    if "plate-press power flows" in doc:
        assert (tmp_path / "contact_power_flows.png").is_file() and "eq:vpf" in text
    empty = write_contact_section(tmp_path, {})
    assert "contact_results plate-press" in empty


def test_thinned_grid_keeps_the_ends_and_is_finer_before_the_circle():
    t = np.arange(0.0, 10.0005, 1e-3)
    k = thinned_indices(t, 5.0)
    assert k[0] == 0 and k[-1] == len(t) - 1
    assert np.diff(t[k][t[k] < 5.0]) == pytest.approx(1e-2)
    assert np.diff(t[k][t[k] >= 5.0])[:-1] == pytest.approx(0.2)


@pytest.mark.slow
def test_the_command_writes_a_section_with_the_figures_series(tmp_path):
    out = tmp_path / "contact.json"
    measure("plate-press", controllers=("mgc", "ctc"), densities=(1.0,), duration=4.5, out=out, progress=False,
            command="test")
    doc = json.loads(out.read_text())
    rows = doc["plate-press"]["rows"]
    assert [r["controller"] for r in rows] == ["mgc", "ctc"] and doc["plate-press"]["duration_override_s"] == 4.5
    s = rows[0]["series"]
    assert len(s["t"]) == len(s["f_n"]) == len(s["port_power"]) and s["t"][-1] == 4.5
    assert rows[0]["f_rms_err"] <= 0.05 * 5000.0
    text = write_contact_section(tmp_path, doc)
    assert (tmp_path / "contact_plate_nominal.png").is_file() and "Shortened runs: 4.5 s" in text
