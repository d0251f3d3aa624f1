"""#12's study options: ``run.plant_density`` and ``[perturbations.initial]`` (random starts),
and ``amgc simulate --plant-density``."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import numpy as np
import pytest

from amgc.experiments.study import StudySpecError, parse_spec, run_study

BASE = {
    "study": {"name": "starts", "seed": 3, "samples": 2},
    "run": {"scenario": "nominal", "duration": 0.2, "plant_density": 0.9},
    "controllers": ["amgc"],
    "perturbations": {"initial": {"offset_deg": {"distribution": "uniform", "low": -30.0, "high": 30.0}}},
}


def test_initial_offsets_and_plant_density_reach_the_run(tmp_path):
    out = run_study(parse_spec(BASE), tmp_path / "out", workers=0, progress=False)
    df = out.table
    assert list(df["status"]) == ["ok", "ok"]
    off = df[[f"initial.offset_deg.joint{j}" for j in range(1, 5)]].to_numpy()
    assert np.all(np.abs(off) <= 30.0) and not np.allclose(off[0], off[1])
    # the plant is 0.9 x the nominal arm (9350 kg), the controller's model is not
    assert df["plant.total_mass"].iloc[0] == pytest.approx(0.9 * 9350.0, rel=1e-3)
    # the start differs per sample: different initial tip errors
    assert df["e_max_p"].iloc[0] != df["e_max_p"].iloc[1]
    assert (df["min_bound_margin"] >= -1e-8).all()


@pytest.mark.parametrize("bad, key", [
    ({"run": {"plant_density": 0.0}}, "run.plant_density"),
    ({"run": {"plant_density": "x"}}, "run.plant_density"),
    ({"perturbations": {"initial": {"per_joint": True}}}, "perturbations.initial.offset_deg"),
    ({"perturbations": {"initial": {"offset_deg": 1.0, "joints": ["nope"]}}}, "perturbations.initial.joints"),
])
def test_bad_options_name_the_key(bad, key, tmp_path):
    doc = json.loads(json.dumps(BASE))
    for table, value in bad.items():
        doc[table] = value
    with pytest.raises(StudySpecError, match=key.replace(".", r"\.")):
        spec = parse_spec(doc)
        run_study(spec, tmp_path / "out", workers=0, progress=False)


def _amgc(*args: str) -> subprocess.CompletedProcess:
    exe = shutil.which("amgc")
    cmd = [exe, *args] if exe else [sys.executable, "-m", "amgc.cli.main", *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=600, check=False)


def test_cli_plant_density_scales_the_plant_only():
    runs = {}
    for rho in ("0.9", "1.1"):
        out = _amgc("simulate", "--controller", "mgc", "--scenario", "nominal", "--plant-density", rho,
                    "--duration", "0.3", "--json")
        assert out.returncode == 0, out.stderr
        runs[rho] = json.loads(out.stdout.strip().splitlines()[-1])
    assert runs["0.9"]["tau_rms"] < runs["1.1"]["tau_rms"]  # the same controller, lighter plant
    out = _amgc("simulate", "--scenario", "nominal", "--plant-density", "-1", "--duration", "0.1")
    assert out.returncode != 0 and "plant_density" in out.stderr


@pytest.mark.slow
def test_shipped_random_starts_study_small(tmp_path):
    """The shipped study file, cut to 4 samples of 10 s and AMGC's default: no divergence, no
    estimate outside B_2(L0) (the full 100 x 60 s table is in docs/STUDY_RESULTS.md)."""
    import tomllib
    from pathlib import Path

    doc = tomllib.loads((Path(__file__).parents[2] / "studies" / "amgc_random_starts.toml").read_text())
    doc["study"]["samples"] = 4
    doc["run"]["duration"] = 10.0
    doc["controllers"] = [c for c in doc["controllers"] if c.get("label") == "amgc"]
    df = run_study(parse_spec(doc), tmp_path / "out", workers=0, progress=False).table
    assert (df["status"] == "ok").all()
    assert (df["min_bound_margin"] >= -2e-9).all()
    offsets = df[[c for c in df.columns if c.startswith("initial.offset_deg.")]].to_numpy()
    assert np.all(np.abs(offsets) <= 30.0)
