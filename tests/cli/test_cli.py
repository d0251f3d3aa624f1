"""The command line as a new user calls it (the installed ``amgc`` console script)."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import pytest

from amgc.sim.metrics import METRIC_KEYS


def _amgc(*args: str, timeout: float = 600) -> subprocess.CompletedProcess:
    exe = shutil.which("amgc")
    cmd = [exe, *args] if exe else [sys.executable, "-m", "amgc.cli.main", *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)


def test_info_cross_checks_pinocchio():
    out = _amgc("info", "--json")
    assert out.returncode == 0, out.stderr
    doc = json.loads(out.stdout)
    assert doc["dof"] == 4 and doc["max_relative_difference"] < 1e-12
    assert doc["gravity_torques_Nm"][1] == pytest.approx(126991.6, abs=1.0)


@pytest.mark.parametrize("controller", ["mgc", "vdc", "gic", "ctc"])
def test_simulate_json_prints_the_spec_metrics(controller):
    out = _amgc("simulate", "--controller", controller, "--scenario", "nominal", "--duration", "1", "--json")
    assert out.returncode == 0, out.stderr
    doc = json.loads(out.stdout.strip().splitlines()[-1])
    assert set(METRIC_KEYS) <= set(doc)
    assert doc["e_max_p"] == pytest.approx(1.370, abs=1e-3)  # docs/BENCHMARK.md §3: the initial tip error


def test_simulate_amgc_reports_min_eig():
    out = _amgc("simulate", "--controller", "amgc", "--scenario", "adaptive-minus10", "--duration", "1", "--json")
    assert out.returncode == 0, out.stderr
    doc = json.loads(out.stdout.strip().splitlines()[-1])
    assert doc["min_eig_Lhat"] > 0
    assert set(METRIC_KEYS) <= set(doc)


def test_simulate_out_writes_result_figures_and_animation(tmp_path):
    out = _amgc("simulate", "--controller", "mgc", "--duration", "0.5", "--plant", "mujoco", "--out", str(tmp_path))
    assert out.returncode == 0, out.stderr
    for name in ("result.npz", "metrics.json", "tracking.png", "errors.png", "torques.png", "diagnostics.png",
                 "animation.gif"):
        assert (tmp_path / name).stat().st_size > (100 if name.endswith(".json") else 1000), name


def test_bad_arguments_give_clear_errors():
    out = _amgc("simulate", "--controller", "nope", "--duration", "0.1", "--json")
    assert out.returncode == 2
    assert "controller: expected one of" in out.stderr
    out = _amgc("simulate", "--reference", "spiral", "--duration", "0.1")
    assert out.returncode == 2 and "expected one of" in out.stderr


# ------------------------------------------------------------------ contact scenarios (issue 16)
def test_simulate_contact_scenario_rejects_an_unknown_controller():
    r = _amgc("simulate", "--scenario", "plate-press", "--controller", "vdc", "--plant", "mujoco", "--json")
    assert r.returncode != 0 and "controller" in r.stderr


@pytest.mark.slow
def test_simulate_plate_press_prints_the_contact_metrics(tmp_path):
    r = _amgc("simulate", "--scenario", "plate-press", "--plant", "mujoco", "--duration", "4.5", "--json",
              "--out", str(tmp_path))
    assert r.returncode == 0, r.stderr
    m = json.loads(r.stdout)
    for key in ("f_rms_err", "f_max", "contact_loss_fraction", "e_rms_p_tangential", "penetration_max"):
        assert key in m
    assert m["f_rms_err"] < 250.0 and (tmp_path / "contact.png").is_file()
