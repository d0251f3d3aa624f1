"""Robustness studies: perturbations, measurement options, spec parsing, and `amgc study` on Dask
(an embedded LocalCluster and a separate scheduler + worker on loopback)."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import amgc
from amgc.control.base import Controller
from amgc.control.registry import make_controller
from amgc.experiments import perturbations as pert
from amgc.experiments.study import StudySpecError, load_spec, parse_spec, plan, run_study
from amgc.lie.pseudo_inertia import is_physically_consistent, spatial_inertia
from amgc.sim.closed_loop import simulate
from amgc.sim.measurement import Measurement
from amgc.sim.references import make_reference

SMALL_STUDY = """
[study]
name = "small"
description = "4 samples x 2 controllers, 0.5 s"
seed = 2024
samples = 4

[run]
scenario = "tracking"
reference = "circle"
duration = 0.5

[[controllers]]
name = "mgc"

[[controllers]]
name = "vdc"

[perturbations.density]
scale = {distribution = "uniform", low = 0.9, high = 1.1}

[perturbations.payload]
mass = {distribution = "uniform", low = 0.0, high = 200.0}

[perturbations.measurement]
noise_q = 1e-5
delay_ticks = 1
"""

METRICS = ["e_rms_p", "e_max_p", "e_ss_p", "e_iae_p", "e_rms_o", "e_max_o", "tau_rms"]



@pytest.fixture(scope="module")
def small_spec_file(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("spec") / "small.toml"
    path.write_text(SMALL_STUDY)
    return path


@pytest.fixture(scope="module")
def local_run(small_spec_file, tmp_path_factory):
    """The small study on an embedded LocalCluster with two workers."""
    out = tmp_path_factory.mktemp("local")
    t0 = time.perf_counter()
    outcome = run_study(small_spec_file, out, workers=2, progress=False)
    return outcome, time.perf_counter() - t0


def _comparable(df: pd.DataFrame) -> pd.DataFrame:
    return df.drop(columns=["wall_time_s"])


# ------------------------------------------------------------------------------ the study on Dask
def test_local_cluster_table(local_run):
    outcome, _ = local_run
    df = pd.read_parquet(outcome.out / "table.parquet")
    assert len(df) == 8 and outcome.ran == 8 and outcome.reused == 0
    assert df["index"].tolist() == list(range(8))
    assert df["label"].tolist() == ["mgc"] * 4 + ["vdc"] * 4
    assert df["sample"].tolist() == [0, 1, 2, 3] * 2
    assert (df["seed"] == 2024).all() and df["run_id"].is_unique
    assert (df["status"] == "ok").all(), df["message"].tolist()
    assert np.isfinite(df[METRICS].to_numpy()).all()
    # common random numbers: sample i is the same plant for both controllers
    for col in ["density.boom", "payload.mass", "plant.total_mass", "measurement.seed"]:
        np.testing.assert_array_equal(df[col][:4].to_numpy(), df[col][4:].to_numpy())
    assert df["density.boom"][:4].nunique() == 4
    assert ((df.filter(like="density.") >= 0.9) & (df.filter(like="density.") <= 1.1)).all().all()
    # CSV, summary and figures
    csv = pd.read_csv(outcome.out / "table.csv")
    assert len(csv) == 8 and list(csv.columns) == list(df.columns)
    summary = json.loads((outcome.out / "summary.json").read_text())
    assert summary["controllers"]["mgc"]["ok"] == 4 and summary["controllers"]["vdc"]["diverged"] == 0
    assert summary["controllers"]["mgc"]["e_ss_p"]["median"] == pytest.approx(np.median(df["e_ss_p"][:4]))
    assert summary["controllers"]["mgc"]["e_rms_p"]["p95"] == pytest.approx(np.percentile(df["e_rms_p"][:4], 95))
    assert "| mgc | 4 | 4 | 0 | 0 |" in (outcome.out / "summary.md").read_text()
    for png in ("distributions.png", "boxplots.png"):
        assert (outcome.out / png).stat().st_size > 1000
    assert len(list((outcome.out / "runs").glob("*.json"))) == 8


def test_same_seed_same_table_and_resume(local_run, small_spec_file, tmp_path):
    outcome, _ = local_run
    first = pd.read_parquet(outcome.out / "table.parquet")
    again = run_study(small_spec_file, tmp_path / "again", workers=2, progress=False)
    pd.testing.assert_frame_equal(_comparable(again.table), _comparable(first))
    # resume: every row is stored, nothing runs (and no cluster is started)
    t0 = time.perf_counter()
    resumed = run_study(small_spec_file, tmp_path / "again", progress=False)
    assert (resumed.ran, resumed.reused) == (0, 8) and time.perf_counter() - t0 < 30
    pd.testing.assert_frame_equal(resumed.table, again.table)  # reused rows keep their wall times
    # one run lost: only that one reruns
    lost = again.table["run_id"][5]
    (tmp_path / "again" / "runs" / f"{lost}.json").unlink()
    partial = run_study(small_spec_file, tmp_path / "again", workers=1, progress=False)
    assert (partial.ran, partial.reused) == (1, 7)
    pd.testing.assert_frame_equal(_comparable(partial.table), _comparable(first))


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait_for_port(port: int, proc: subprocess.Popen, timeout: float = 60.0) -> None:
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        if proc.poll() is not None:
            raise RuntimeError(f"dask scheduler exited with {proc.returncode}")
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=0.5):
                return
        except OSError:
            time.sleep(0.2)
    raise TimeoutError(f"no dask scheduler on port {port} after {timeout} s")


@pytest.fixture
def dask_cluster(tmp_path):
    """A `dask scheduler` and one `dask worker` as separate processes on loopback."""
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    procs = []
    logs = [open(tmp_path / "scheduler.log", "w"), open(tmp_path / "worker.log", "w")]
    try:
        procs.append(subprocess.Popen(
            [sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port", str(port),
             "--no-dashboard"], stdout=logs[0], stderr=subprocess.STDOUT, env=env, cwd=tmp_path))
        _wait_for_port(port, procs[0])
        procs.append(subprocess.Popen(
            [sys.executable, "-m", "distributed.cli.dask_worker", address, "--nworkers", "1", "--nthreads", "1",
             "--no-dashboard"], stdout=logs[1], stderr=subprocess.STDOUT, env=env, cwd=tmp_path))
        from distributed import Client

        with Client(address, timeout="30s") as client:
            client.wait_for_workers(1, timeout=90)
        yield address
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in reversed(procs):
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        for f in logs:
            f.close()


def test_remote_scheduler_gives_the_local_table(dask_cluster, local_run, small_spec_file, tmp_path, capsys):
    from amgc.cli.main import main

    outcome, _ = local_run
    out = tmp_path / "remote"
    code = main(["study", str(small_spec_file), "--out", str(out), "--scheduler", dask_cluster, "--quiet"])
    assert code == 0
    assert "8 runs (8 ran, 0 reused)" in capsys.readouterr().out
    remote = pd.read_parquet(out / "table.parquet")
    pd.testing.assert_frame_equal(_comparable(remote), _comparable(pd.read_parquet(outcome.out / "table.parquet")))


def test_divergent_and_failing_runs_are_rows(tmp_path):
    doc = {
        "study": {"name": "diverge", "seed": 1},
        "run": {"scenario": "nominal", "duration": 0.2},
        "controllers": [
            {"name": "mgc", "gains": {"Kv": {"grid": [1.0, 500.0], "scale": 2000.0}}},
            # a draw the gain layer refuses (negative Gamma) is an error row (a constant one is a spec error)
            {"name": "mgc", "label": "broken", "gains": {"Gamma": {"distribution": "normal", "mean": -1.0,
                                                                   "std": 0.01, "scale": 30.0}}},
        ],
    }
    outcome = run_study(parse_spec(doc), tmp_path, workers=0, progress=False)
    df = outcome.table
    assert df["status"].tolist() == ["ok", "diverged", "error"]
    assert df["grid.mgc.Kv"].tolist()[:2] == [1.0, 500.0] and np.isnan(df["grid.mgc.Kv"][2])
    div = df.iloc[1]
    assert "diverged" in div["message"] and 0.0 < div["t_end"] < 0.2
    assert np.isfinite(div[METRICS].to_numpy(dtype=float)).all()  # metrics of the partial run
    assert json.loads(div["gains"])["Kv"] == 1e6
    assert "Gamma" in df.iloc[2]["message"] and np.isnan(df.iloc[2]["e_rms_p"])
    summary = outcome.summary["controllers"]
    assert (summary["mgc"]["ok"], summary["mgc"]["diverged"], summary["broken"]["error"]) == (1, 1, 1)
    assert (tmp_path / "sensitivity.png").is_file()
    # a diverged row is final (reused), an error row is retried
    again = run_study(parse_spec(doc), tmp_path, workers=0, progress=False)
    assert (again.ran, again.reused) == (1, 2)


def test_gain_grid_plan(robot):
    doc = {
        "study": {"name": "grid"},
        "controllers": [{"name": "mgc", "gains": {
            "Kv": {"geomspace": [0.5, 2.0, 3], "scale": 2000.0},
            "Gamma": {"grid": [0.5, 1.0], "scale": [30, 30, 30, 20, 0.1, 10]}}}],
        "perturbations": {"payload": {"mass_fraction": {"linspace": [0.0, 0.2, 3]}}},
    }
    runs = plan(parse_spec(doc), robot)
    assert len(runs) == 3 * 3 * 2
    first, last = runs[0]["params"], runs[-1]["params"]
    assert first["gains"] == {"Kv": 1000.0, "Gamma": [15.0, 15.0, 15.0, 10.0, 0.05, 5.0]}
    assert last["gains"]["Kv"] == pytest.approx(4000.0) and last["plant"]["payload"]["mass"] == pytest.approx(
        0.2 * robot.total_mass
    )
    assert runs[-1]["columns"]["grid.payload.mass_fraction"] == pytest.approx(0.2)
    assert len({r["run_id"] for r in runs}) == len(runs)


# ------------------------------------------------------------------------------ perturbations
def test_random_perturbations_stay_physically_consistent(robot):
    rng = np.random.default_rng(0)
    n = robot.dof
    for _ in range(100):
        r = pert.scale_density(robot, rng.uniform(0.5, 1.5, n))
        r = pert.scale_inertia(r, rng.uniform(0.3, 3.0, n))
        r = pert.shift_com(r, rng.normal(0.0, 0.3, (n, 3)))
        r = pert.congruence(r, [pert.random_congruence(rng, 0.3) for _ in range(n)])
        r = pert.add_tip_payload(r, rng.uniform(0, 2000), rng.uniform(0, 0.5), rng.normal(0, 0.2, 3))
        assert all(is_physically_consistent(b.spatial_inertia) for b in r.bodies)
        assert all(is_physically_consistent(L) for L in r.pseudo_inertias)


def test_inertial_perturbations_do_what_they_say(robot):
    b = robot.bodies[1]
    Ic = b.spatial_inertia[:3, :3] - b.mass * (np.dot(b.com, b.com) * np.eye(3) - np.outer(b.com, b.com))

    def I_com(body):
        c = body.com
        return body.spatial_inertia[:3, :3] - body.mass * (np.dot(c, c) * np.eye(3) - np.outer(c, c))

    d = pert.scale_density(robot, [None, 1.1, None, None])
    np.testing.assert_array_equal(d.spatial_inertias[1], 1.1 * robot.spatial_inertias[1])
    np.testing.assert_array_equal(d.spatial_inertias[0], robot.spatial_inertias[0])
    k = pert.scale_inertia(robot, [None, 1.5, None, None]).bodies[1]
    assert k.mass == pytest.approx(b.mass) and np.allclose(k.com, b.com)
    np.testing.assert_allclose(I_com(k), 1.5 * Ic, rtol=1e-9, atol=1e-6)
    delta = np.array([0.1, -0.05, 0.02])
    s = pert.shift_com(robot, [None, delta, None, None]).bodies[1]
    assert s.mass == pytest.approx(b.mass)
    np.testing.assert_allclose(s.com, b.com + delta, atol=1e-12)
    np.testing.assert_allclose(I_com(s), Ic, rtol=1e-9, atol=1e-6)
    with pytest.raises(pert.PerturbationError, match="density scale"):
        pert.scale_density(robot, [-1.0, None, None, None])


def test_payload_adds_mass_at_the_tip(robot):
    m, r = 935.0, 0.3
    p = pert.add_tip_payload(robot, m, radius=r)
    assert p.bodies[-1].mass == pytest.approx(robot.bodies[-1].mass + m)
    assert p.total_mass == pytest.approx(robot.total_mass + m)
    for b0, b1 in zip(robot.bodies[:-1], p.bodies[:-1]):
        np.testing.assert_array_equal(b0.spatial_inertia, b1.spatial_inertia)
    last = robot.bodies[-1]
    tip = robot.T_last_tip[:3, 3]
    np.testing.assert_allclose(p.bodies[-1].com, (last.mass * last.com + m * tip) / (last.mass + m), atol=1e-12)
    # the same as adding the sphere's inertia, expressed at its centre, by hand
    M_sphere = spatial_inertia(m, tip, 0.4 * m * r * r * np.eye(3))
    np.testing.assert_allclose(p.spatial_inertias[-1], last.spatial_inertia + M_sphere, rtol=1e-12, atol=1e-9)
    # static torques: the payload's weight at the tip
    q = np.deg2rad([2.6, 55.8, -80.2, -65.6])
    J = robot.body_jacobian(q)  # tip frame
    R = robot.forward_kinematics(q).T_world_tip[:3, :3]
    f_tip = R.T @ (m * robot.gravity)  # the weight in tip axes
    np.testing.assert_allclose(p.gravity_torques(q) - robot.gravity_torques(q), -J[3:].T @ f_tip, rtol=1e-9, atol=1e-6)
    assert pert.add_tip_payload(robot, 0.0) is robot


# ------------------------------------------------------------------------------ measurement
class _Spy(Controller):
    """Records what it is given, delegating the torque to a real controller."""

    name = "spy"

    def __init__(self, inner):
        super().__init__(inner.robot)
        self.inner, self.seen_q, self.seen_dq = inner, [], []

    def reset(self):
        self.inner.reset()
        self.seen_q, self.seen_dq = [], []

    def step(self, t, q, dq, q_d, dq_d, ddq_d):
        self.seen_q.append(q.copy())
        self.seen_dq.append(dq.copy())
        return self.inner.step(t, q, dq, q_d, dq_d, ddq_d)


def test_default_measurement_changes_nothing(robot):
    ref = make_reference("circle", robot)
    a = simulate(make_controller("mgc", robot), ref, duration=0.1, progress=False)
    b = simulate(make_controller("mgc", robot), ref, duration=0.1, progress=False, measurement=Measurement())
    np.testing.assert_array_equal(a.q, b.q)
    np.testing.assert_array_equal(a.tau, b.tau)
    assert "measured_q" not in a.diagnostics and a.meta["measurement"] is None


def test_one_tick_delay(robot):
    ref = make_reference("circle", robot)
    spy = _Spy(make_controller("mgc", robot))
    q0 = ref.joint(0.0)[0] + np.deg2rad([1.0, -1.0, 1.0, 0.5])  # a transient, so the state moves
    res = simulate(spy, ref, duration=0.05, q0=q0, progress=False, measurement=Measurement(delay_ticks=1))
    seen_q, seen_dq = np.array(spy.seen_q), np.array(spy.seen_dq)
    np.testing.assert_array_equal(seen_q[0], res.q[0])
    np.testing.assert_array_equal(seen_q[1:], res.q[:-1])  # tick k sees tick k-1
    np.testing.assert_array_equal(seen_dq[1:], res.dq[:-1])
    assert not np.array_equal(res.q[1:], res.q[:-1])
    np.testing.assert_array_equal(res.diagnostics["measured_q"], seen_q)
    with pytest.raises(amgc.errors.InputError, match="delay_ticks"):
        Measurement(delay_ticks=-1)


def test_noise_statistics_and_seed(robot):
    ref = make_reference("circle", robot)
    meas = Measurement(noise_q=1e-4, noise_dq=(1e-3, 2e-3, 3e-3, 4e-3), seed=11)
    spy = _Spy(make_controller("vdc", robot))
    res = simulate(spy, ref, duration=2.0, progress=False, measurement=meas)
    eq = np.array(spy.seen_q) - res.q
    edq = np.array(spy.seen_dq) - res.dq
    N = len(res.t)
    assert np.all(np.abs(eq.mean(axis=0)) < 4 * 1e-4 / np.sqrt(N))
    np.testing.assert_allclose(eq.std(axis=0), 1e-4, rtol=0.06)
    np.testing.assert_allclose(edq.std(axis=0), [1e-3, 2e-3, 3e-3, 4e-3], rtol=0.06)
    assert abs(np.corrcoef(eq[1:, 0], eq[:-1, 0])[0, 1]) < 0.1  # white
    nq, ndq = meas.draw(N, 4)
    np.testing.assert_allclose(eq, nq, atol=1e-15)  # the seeded draw, up front
    again = Measurement(noise_q=1e-4, noise_dq=(1e-3, 2e-3, 3e-3, 4e-3), seed=11).draw(N, 4)
    np.testing.assert_array_equal(nq, again[0])
    assert not np.array_equal(nq, Measurement(noise_q=1e-4, seed=12).draw(N, 4)[0])


# ------------------------------------------------------------------------------ seeds and spec errors
def test_plan_is_seeded(robot, small_spec_file):
    spec = load_spec(small_spec_file)
    a, b = plan(spec, robot), plan(spec, robot)
    assert [r["run_id"] for r in a] == [r["run_id"] for r in b]
    assert [r["params"] for r in a] == [r["params"] for r in b]
    doc = json.loads(json.dumps({"study": {"name": "x", "seed": 2025, "samples": 4},
                                 "run": {"scenario": "tracking", "duration": 0.5}, "controllers": ["mgc", "vdc"],
                                 "perturbations": {"density": {"scale": {"distribution": "uniform", "low": 0.9,
                                                                         "high": 1.1}}}}))
    c = plan(parse_spec(doc), robot)
    assert c[0]["params"]["plant"]["density"] != a[0]["params"]["plant"]["density"]
    # adding a perturbation does not change the others' draws
    doc["study"]["seed"] = 2024
    d = plan(parse_spec(doc), robot)
    assert [r["params"]["plant"]["density"] for r in d] == [r["params"]["plant"]["density"] for r in a]


@pytest.mark.parametrize("change, key", [
    (lambda d: d["study"].update(sampels=3), "study.sampels"),
    (lambda d: d.update(extra={}), "extra"),
    (lambda d: d["perturbations"]["density"].update(scael=1.0), "perturbations.density.scael"),
    (lambda d: d["perturbations"].update(desnity={"scale": 1.0}), "perturbations.desnity"),
    (lambda d: d["perturbations"]["density"].update(scale={"distribution": "gauss", "low": 0, "high": 1}),
     "perturbations.density.scale.distribution"),
    (lambda d: d["perturbations"]["density"].update(scale={"distribution": "uniform", "low": 0.9}),
     "perturbations.density.scale.high"),
    (lambda d: d["perturbations"]["density"].update(scale={"grid": [1.0], "linspace": [0, 1, 2]}),
     "perturbations.density.scale"),
    (lambda d: d["controllers"].append({"name": "pid"}), "controllers[2].name"),
    (lambda d: d["controllers"].append({"name": "mgc"}), "controllers[2].label"),
    (lambda d: d["controllers"][0].update(gain={}), "controllers[0].gain"),
    (lambda d: d["controllers"][0].update(gains={"Kvv": 1.0}), "controllers[0].gains"),
    (lambda d: d["run"].update(scenario="S9"), "run.scenario"),
    (lambda d: d["run"].update(duration=-1), "run.duration"),
    (lambda d: d["study"].update(seed=-3), "study.seed"),
    (lambda d: d["perturbations"].update(payload={"radius": 0.1}), "perturbations.payload"),
    (lambda d: d["perturbations"].update(measurement={"delay_ticks": 0.5}), "perturbations.measurement.delay_ticks"),
])
def test_bad_spec_keys_are_named(change, key, robot):
    doc = {"study": {"name": "bad", "samples": 2}, "run": {"duration": 0.5},
           "controllers": [{"name": "mgc"}, {"name": "vdc"}],
           "perturbations": {"density": {"scale": {"distribution": "uniform", "low": 0.9, "high": 1.1}}}}
    change(doc)
    with pytest.raises(StudySpecError) as info:
        plan(parse_spec(doc, source="bad.toml"), robot)
    assert f"bad.toml: {key}:" in str(info.value)
    assert isinstance(info.value, amgc.errors.InputError)


def test_cli_reports_spec_errors(tmp_path, capsys):
    from amgc.cli.main import main

    f = tmp_path / "bad.toml"
    f.write_text('[study]\nname = "bad"\n[[controllers]]\nname = "mgc"\n[perturbations.density]\nscael = 1.0\n')
    assert main(["study", str(f), "--dry-run"]) == 2
    assert "perturbations.density.scael: unknown key" in capsys.readouterr().err


@pytest.mark.filterwarnings("ignore:.*no tuned gains:UserWarning")
def test_shipped_studies_parse(robot):
    root = Path(__file__).resolve().parents[2] / "studies"
    files = sorted(root.glob("*.toml"))
    assert len(files) >= 3
    counts = {}
    for f in files:
        spec = load_spec(f)
        counts[spec.name] = len(plan(spec, robot))
    assert counts == {"density-mc": 1000, "payload-sweep": 22, "mgc-gain-sweep": 25,
                      "amgc-random-starts": 300, "contact-density": 12, "density-mc-tuned": 1400}
