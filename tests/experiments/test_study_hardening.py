"""Issue #14 for studies: names stay inside the output directory, the file check catches what
docs/STUDIES.md promises before anything runs, stored runs are validated, sizes are bounded,
a run has a timeout."""

from __future__ import annotations

import copy
import json
import math
import time
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from amgc.experiments.study import StudySpecError, parse_spec, run_study



BASE = {"study": {"name": "h", "samples": 1}, "run": {"duration": 0.02},
        "controllers": [{"name": "mgc"}]}


def _doc(**upd):
    d = copy.deepcopy(BASE)
    for path, v in upd.items():
        t = d
        *head, last = path.split("__")
        for k in head:
            t = t.setdefault(k, {})
        t[last] = v
    return d


@pytest.mark.parametrize("doc, key, match", [
    (_doc(study__name="x/../../../../ESCAPED"), "study.name", "must stay inside"),
    (_doc(study__name=".."), "study.name", "letters, digits"),
    (_doc(study__name="/abs"), "study.name", "letters, digits"),
    (_doc(study__samples=10**9), "study.samples", r"1e\+09 runs .* the bound is"),
    (_doc(run__duration=1e-5), "run.duration", "at least one control period"),
    (_doc(run__duration=1e7), "run.duration", "GiB"),
    (_doc(run__timeout=0), "run.timeout", "positive number of seconds"),
    (_doc(perturbations__saturation={"torque_limit": 0.0}), "perturbations.saturation.torque_limit",
     "expected positive values"),
    (_doc(perturbations__density={"scale": {"grid": [1.0, -0.5]}}), "perturbations.density.scale",
     "expected positive values"),
    (_doc(perturbations__payload={"mass": {"distribution": "uniform", "low": -1.0, "high": 1.0}}),
     "perturbations.payload.mass", "non-negative"),
])
def test_file_check_without_the_robot(doc, key, match):
    with pytest.raises(StudySpecError, match=match) as info:
        parse_spec(doc, source="s.toml")
    assert f"s.toml: {key}:" in str(info.value)


@pytest.mark.parametrize("doc, key, match", [
    (_doc(run__reference_options={"foo": 1}), "run.reference_options", "foo"),
    (_doc(controllers=[{"name": "mgc", "gains": {"Kv": float("nan")}}]), "controllers[0].gains.Kv",
     "expected finite values"),
    (_doc(controllers=[{"name": "mgc", "gains": {"Kv": -2000.0}}]), "controllers[0].gains.Kv",
     "positive definite"),
    (_doc(controllers=[{"name": "ctc", "gains": {"kp": {"grid": [9.0, -9.0]}}}]), "controllers[0].gains.kp",
     "expected positive values"),
    (_doc(controllers=[{"name": "mgc", "gains": {"Kv": True}}]), "controllers[0].gains.Kv", "boolean"),
    (_doc(controllers=[{"name": "vdc", "gains": {"foo": 1}}]), "controllers[0].gains", "unknown key 'foo'"),
])
def test_check_before_anything_runs(doc, key, match, robot, tmp_path):
    spec = parse_spec(doc, source="s.toml")
    with pytest.raises(StudySpecError, match=match) as info:
        run_study(spec, tmp_path / "out", workers=0, progress=False)
    assert f"s.toml: {key}" in str(info.value)
    assert not (tmp_path / "out" / "runs").exists() or not list((tmp_path / "out" / "runs").iterdir())


def test_dry_run_is_cheap_for_any_size(tmp_path, capsys):
    from amgc.cli.main import main

    f = tmp_path / "big.toml"
    f.write_text('[study]\nname = "big"\nsamples = 900000\n[[controllers]]\nname = "mgc"\n')
    t0 = time.process_time()
    assert main(["study", str(f), "--dry-run"]) == 0
    assert "900000 runs" in capsys.readouterr().out
    assert time.process_time() - t0 < 60  # counts, not 900000 planned dicts (generous: shared CPU)


@pytest.fixture(scope="module")
def stored(tmp_path_factory):
    out = tmp_path_factory.mktemp("study")
    spec = parse_spec(_doc(study__samples=2))
    outcome = run_study(spec, out, workers=0, progress=False)
    return spec, out, outcome


DAMAGE = [
    ("a list", lambda doc: [1, 2, 3], "expected a JSON object"),
    ("garbage metric", lambda doc: doc["result"].update(e_rms_p="garbage") or doc, "result.e_rms_p: expected a number"),
    ("status only", lambda doc: doc.update(result={"status": "ok"}) or doc, "result.e_rms_p: missing"),
    ("huge metric", lambda doc: doc["result"].update(e_rms_p=1e300) or doc, r"result.e_rms_p: expected a value in"),
    (
        "nan metric of an ok run",
        lambda doc: doc["result"].update(e_max_p=float("nan")) or doc,
        "result.e_max_p: expected a finite",
    ),
    ("bad status", lambda doc: doc["result"].update(status="banana") or doc, "result.status"),
    ("other params", lambda doc: doc["params"].update(controller="vdc") or doc, "params: not the parameters"),
]


@pytest.mark.parametrize("label, damage, match", DAMAGE, ids=[d[0] for d in DAMAGE])
def test_damaged_stored_runs_are_rerun_with_a_warning(label, damage, match, stored):
    spec, out, _first = stored
    files = sorted((out / "runs").glob("*.json"))
    victim = files[0]
    original = victim.read_text()
    try:
        victim.write_text(json.dumps(damage(json.loads(original))))
        with pytest.warns(UserWarning, match=rf"{victim.name}: damaged stored run \({match}"):
            again = run_study(spec, out, workers=0, progress=False)
        assert (again.ran, again.reused) == (1, len(files) - 1)
        assert (again.table["status"] == "ok").all()
        assert np.isfinite(again.table["e_rms_p"]).all() and again.table["e_rms_p"].max() < 10
    finally:
        victim.write_text(original)


def test_unreadable_stored_run_is_rerun(stored):
    spec, out, _ = stored
    victim = min((out / "runs").glob("*.json"))
    original = victim.read_text()
    try:
        victim.write_text("{not json")
        with pytest.warns(UserWarning, match="unreadable stored run"):
            again = run_study(spec, out, workers=0, progress=False)
        assert again.ran == 1
    finally:
        victim.write_text(original)


def test_a_run_past_its_timeout_is_an_error_row(tmp_path):
    spec = parse_spec(_doc(run__duration=3.0, run__timeout=1e-6))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        outcome = run_study(spec, tmp_path, workers=0, progress=False)
    row = outcome.table.iloc[0]
    assert row["status"] == "error" and "run.timeout" in row["message"]


# ---------------------------------------------------------------------------- fuzz (study files)
def _tv(v) -> str:
    """A TOML value (inline)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v == float("inf") else "-inf" if v == -float("inf") else repr(v))
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(_tv(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{json.dumps(k)} = {_tv(x)}" for k, x in v.items()) + "}"
    raise TypeError(type(v).__name__)


def _toml(doc: dict) -> str:
    lines = []
    for table, body in doc.items():
        if table == "controllers":
            for c in body:
                lines.append("[[controllers]]")
                lines += [f"{json.dumps(k)} = {_tv(v)}" for k, v in c.items()]
        elif table == "perturbations":
            for name, t in body.items():
                lines.append(f"[perturbations.{name}]")
                lines += [f"{json.dumps(k)} = {_tv(v)}" for k, v in t.items()]
        else:
            lines.append(f"[{table}]")
            lines += [f"{json.dumps(k)} = {_tv(v)}" for k, v in body.items()]
    return "\n".join(lines) + "\n"


_MUTATIONS = st.sampled_from([
    ("study", "name", st.one_of(st.text(max_size=12), st.integers(), st.none())),
    ("study", "samples", st.one_of(st.integers(-5, 10**12), st.floats(), st.text(max_size=3))),
    ("study", "seed", st.one_of(st.integers(-5, 5), st.floats())),
    ("run", "duration", st.one_of(st.floats(), st.integers(-3, 10**9), st.text(max_size=3))),
    ("run", "dt", st.one_of(st.floats(), st.integers(-1, 2))),
    ("run", "velocity_bound", st.floats()),
    ("run", "timeout", st.one_of(st.floats(), st.booleans())),
    ("run", "reference_options", st.dictionaries(st.text(max_size=5), st.integers(), max_size=2)),
    ("run", "reference", st.text(max_size=8)),
    ("gains", "Kv", st.one_of(st.floats(), st.booleans(), st.lists(st.floats(), max_size=7),
                             st.dictionaries(st.sampled_from(["grid", "distribution", "low"]),
                                             st.one_of(st.floats(), st.lists(st.floats(), max_size=3)),
                                             max_size=2))),
    ("saturation", "torque_limit", st.one_of(st.floats(), st.lists(st.floats(), max_size=5))),
])


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_study_file_mutations_never_give_a_traceback(data, tmp_path_factory, capsys):
    from amgc.cli.main import main

    doc = copy.deepcopy(BASE)
    for _ in range(data.draw(st.integers(1, 3))):
        table, key, values = data.draw(_MUTATIONS)
        value = data.draw(values)
        if table == "gains":
            doc["controllers"] = [{"name": "mgc", "gains": {key: value}}]
        elif table == "saturation":
            doc.setdefault("perturbations", {})["saturation"] = {key: value}
        else:
            doc.setdefault(table, {})[key] = value
    f = tmp_path_factory.mktemp("fuzz") / "s.toml"
    try:
        f.write_text(_toml(doc))
    except TypeError:  # not representable in TOML (None): nothing to test
        return
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        code = main(["study", str(f), "--dry-run"])
    err = capsys.readouterr().err
    assert "Traceback" not in err and "internal error" not in err, err
    assert code in (0, 2), err
