"""Issue #14: every error a user can cause on the command line is one line naming it (exit 2),
never a traceback; --out is checked before the run; a diverged run still prints and writes."""

from __future__ import annotations

import json
import re

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from amgc.cli.main import main


def _run(capsys, *argv):
    try:
        code = main(list(argv))
    except SystemExit as exc:  # argparse
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


BAD = [
    (("simulate", "--gains", "{bad json"), r"--gains: expected a JSON object, got invalid JSON"),
    (("simulate", "--gains", '{"foo": 1}'), r"mgc gains: unknown key 'foo'; accepted: Gamma"),
    (("simulate", "--gains", '{"Kv": "abc"}'), r"Kv: expected .* got the string 'abc'"),
    (("simulate", "--gains", "[1,2]"), r"--gains: expected a JSON object .* got a JSON list"),
    (("simulate", "--gains", '{"Kv": true}'), r"Kv: expected .*boolean True"),
    (("simulate", "--gains", '{"Kv": -2000}'), r"Kv: expected a symmetric positive definite"),
    (("simulate", "--controller", "ctc", "--gains", '{"kp": -9, "kd": -6}'), r"kp: expected positive values"),
    (("simulate", "--out", "/proc/amgc-x"), r"--out: cannot write to the directory"),
    (("simulate", "--duration", "-1"), r"argument --duration: expected a positive finite number"),
    (("simulate", "--duration", "nan"), r"argument --duration: expected a positive finite number"),
    (("simulate", "--dt", "0"), r"argument --dt: expected a positive finite number"),
    (("simulate", "--duration", "1e6"), r"duration: 1e\+06 s .* GiB"),
    (("simulate", "--urdf", "/nonexistent.urdf", "--tip", "x"), r"expected an existing URDF file"),
    (("simulate", "--urdf", "/nonexistent.urdf"), r"--urdf needs --tip"),
    (("tune", "--samples", "0"), r"argument --samples: expected a positive integer, got 0"),
    (("tune", "--samples", "-3"), r"argument --samples: expected a positive integer, got -3"),
    (("tune", "--horizon", "-1"), r"argument --horizon: expected a positive finite number"),
    (("bench", "--repeats", "0"), r"argument --repeats: expected a positive integer, got 0"),
    (("reproduce", "--workers", "-1"), r"argument --workers: expected a positive integer, got -1"),
    (("study", "x.toml", "--workers", "-1"), r"argument --workers: expected a non-negative integer"),
    (("study", "/nonexistent.toml"), r"cannot be read"),
    (("simulate", "--bogus"), r"unrecognized arguments: --bogus"),
]


@pytest.mark.parametrize("argv, match", BAD, ids=[" ".join(a) for a, _ in BAD])
def test_user_errors_are_one_line_exit_2(argv, match, capsys):
    import re

    code, _out, err = _run(capsys, *argv)
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    assert re.search(match, lines[0]), lines[0]


def test_out_naming_an_existing_file_is_refused_before_the_run(tmp_path, capsys):
    f = tmp_path / "taken"
    f.write_text("keep me")
    code, out, err = _run(capsys, "simulate", "--duration", "30", "--out", str(f), "--json")
    assert code == 2 and "--out: expected a directory, got the existing file" in err
    assert out == "" and f.read_text() == "keep me"  # refused before the 30 s run


def test_tune_out_is_checked_before_tuning(tmp_path, capsys):
    code, _, err = _run(capsys, "tune", "--out", str(tmp_path))
    assert code == 2 and "--out: expected a file, got the directory" in err


@pytest.mark.slow
def test_first_tick_divergence_prints_json_and_writes_out(tmp_path, capsys):
    code, out, _err = _run(capsys, "simulate", "--duration", "2", "--json", "--gains", '{"Kv": 1e12}',
                          "--out", str(tmp_path / "o"))
    assert code == 3
    doc = json.loads(out.strip().splitlines()[-1])
    assert doc["status"] == "diverged" and doc["samples"] >= 1 and doc["diverged_at_s"] > 0
    assert "exceeds the bound" in doc["cause"] and doc["e_rms_p"] > 0
    for name in ("result.npz", "metrics.json", "tracking.png", "animation.gif"):
        assert (tmp_path / "o" / name).is_file(), name


def test_duration_below_dt_prints_one_sample_metrics(capsys):
    code, out, err = _run(capsys, "simulate", "--duration", "0.0001", "--json")
    assert code == 0, err
    doc = json.loads(out.strip().splitlines()[-1])
    assert doc["status"] == "ok" and doc["e_iae_p"] == 0.0


# ---------------------------------------------------------------------------- fuzz
_json_values = st.recursive(
    st.one_of(st.none(), st.booleans(), st.integers(-10**6, 10**6), st.floats(allow_nan=False),
              st.text(max_size=5)),
    lambda inner: st.one_of(st.lists(inner, max_size=7), st.dictionaries(st.text(max_size=4), inner, max_size=3)),
    max_leaves=12,
)
_keys = st.sampled_from(["Kv", "Gamma", "Kz", "k_a", "gamma", "sigma", "kp", "kd", "lam", "K_p", "K_d",
                         "Lambda", "update", "coriolis", "foo", "Kv_per_inertia", "plant_wrench_diagnostics"])
_gains = st.one_of(st.dictionaries(_keys, _json_values, max_size=3).map(json.dumps),
                   _json_values.map(json.dumps), st.text(max_size=20))


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(gains=_gains, controller=st.sampled_from(["mgc", "amgc", "vdc", "ctc", "slotine-li"]))
def test_random_gains_never_give_a_traceback(gains, controller, capsys):
    code, out, err = _run(capsys, "simulate", "--controller", controller, "--duration", "0.005", "--json",
                          "--gains", gains)
    assert "Traceback" not in err and "internal error" not in err, err
    assert code in (0, 2, 3), err
    if code == 2:
        assert len(err.strip().splitlines()) == 1, err
    else:
        json.loads(out.strip().splitlines()[-1])  # the metrics, strict JSON


@pytest.mark.parametrize("content", ["garbage", "<foo/>", "<robot name='x'><link name='a'/>"])
def test_a_bad_urdf_is_one_line(content, tmp_path, capsys):
    f = tmp_path / "bad.urdf"
    f.write_text(content)
    code, _, err = _run(capsys, "info", "--urdf", str(f), "--tip", "a")
    assert code == 2 and len(err.strip().splitlines()) == 1 and "could not parse" in err, err


def test_study_out_naming_a_file_is_refused(tmp_path, capsys):
    spec = tmp_path / "s.toml"
    spec.write_text('[study]\nname = "s"\n[run]\nduration = 0.01\n[[controllers]]\nname = "mgc"\n')
    taken = tmp_path / "taken"
    taken.write_text("x")
    code, _, err = _run(capsys, "study", str(spec), "--out", str(taken), "--workers", "0")
    assert code == 2 and "--out: expected a directory" in err


def test_tune_command_writes_gains_and_fronts_with_its_command(capsys, tmp_path):
    """`amgc tune` end to end on a tiny budget (0.3 s horizon): the gains file holds the searched
    controller with the command that produced it, the fronts file its rows, and a rerun reuses
    every evaluation from the logs."""
    gains, pareto, evals = tmp_path / "gains.json", tmp_path / "pareto.json", tmp_path / "evals"
    argv = ("tune", "--controller", "ctc", "--horizon", "0.3", "--samples", "2", "--refine", "1",
            "--restarts", "1", "--workers", "0", "--evals", str(evals), "--out", str(gains),
            "--pareto", str(pareto))
    code, out, err = _run(capsys, *argv)
    assert code == 0, err
    assert "ctc: e_rms_p" in out and f"wrote {gains}" in out
    doc = json.loads(gains.read_text())
    rec = doc["controllers"]["ctc"]
    assert rec["command"].startswith("amgc tune --controller ctc") and set(rec["gains"]) == {"kp", "kd"}
    assert all(v > 0 for v in rec["gains"].values())
    assert "ctc" in json.loads(pareto.read_text())["fronts"]
    code, out, _ = _run(capsys, *argv)
    reused = re.search(r"\((\d+) evaluations reused\)", out)
    assert code == 0 and reused and int(reused.group(1)) >= 3  # 2 samples + 1 refinement (+ the paper point)
