"""Issue #14: every bad input a clear error, every divergence a result, every stored file checked.

Table-driven: each case of the issue (and its siblings for every controller) is either a clear
error of a documented type naming the argument, or the documented result.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

import amgc
from amgc.control.registry import CONTROLLERS, make_controller
from amgc.errors import (
    DivergenceError,
    InputError,
    InputTypeError,
    ResultFileError,
    UnsupportedFeatureError,
)
from amgc.sim.closed_loop import simulate
from amgc.sim.result import SimulationResult

Q0 = np.deg2rad([-10.0, 70.0, -90.0, -70.0])
Z = np.zeros(4)




# ---------------------------------------------------------------------------- dynamics inputs
BIG, B160 = np.full(4, 1e300), np.full(4, 1e160)
DYNAMICS = [
    ("inverse_dynamics q=1e300", lambda r: r.inverse_dynamics(BIG, Z, Z), InputError, r"^q: expected magnitudes"),
    ("inverse_dynamics dq=1e160", lambda r: r.inverse_dynamics(Z, B160, Z), InputError, r"^dq: expected magnitudes"),
    ("inverse_dynamics ddq=1e300", lambda r: r.inverse_dynamics(Z, Z, BIG), InputError, r"^ddq: expected magnitudes"),
    ("mass_matrix q=1e300", lambda r: r.mass_matrix(BIG), InputError, r"^q: expected magnitudes"),
    ("forward_kinematics q=1e300", lambda r: r.forward_kinematics(BIG), InputError, r"^q: expected magnitudes"),
    ("forward_dynamics dq=1e160", lambda r: r.forward_dynamics(Z, B160, Z), InputError, r"^dq: expected magnitudes"),
    ("forward_dynamics complex q", lambda r: r.forward_dynamics(Z + 1j, Z, Z), InputTypeError, r"^q: .*complex"),
    ("inverse_dynamics complex dq", lambda r: r.inverse_dynamics(Z, Z + 0.5j, Z), InputTypeError, r"^dq: .*complex"),
    ("inverse_dynamics data='abc'", lambda r: r.inverse_dynamics(Z, Z, Z, "abc"), InputTypeError, r"^data: expected"),
    ("mass_matrix data=3", lambda r: r.mass_matrix(Z, 3), InputTypeError, r"^data: expected"),
    ("inverse_dynamics_reference q=1e300", lambda r: r.inverse_dynamics_reference(BIG, Z, Z), InputError,
     r"^q: expected magnitudes"),
]


@pytest.mark.parametrize("label, call, error, match", DYNAMICS, ids=[d[0] for d in DYNAMICS])
def test_dynamics_refuse_meaningless_inputs(label, call, error, match, robot):
    with pytest.raises(error, match=match):
        call(robot)


# ---------------------------------------------------------------------------- controller steps
STEP_CASES = [  # (label, args for step(t, q, dq, q_d, dq_d, ddq_d), error, regex)
    ("q=1e300", (BIG, Z, Q0, Z, Z), InputError, r"^q: expected magnitudes"),
    ("q_d=nan", (Q0, Z, Q0 + np.nan, Z, Z), InputError, r"^q_d: expected finite values"),
    ("dq_d=inf", (Q0, Z, Q0, Z + np.inf, Z), InputError, r"^dq_d: expected finite values"),
    ("ddq_d=inf", (Q0, Z, Q0, Z, Z + np.inf), InputError, r"^ddq_d: expected finite values"),
    ("dq=inf", (Q0, Z + np.inf, Q0, Z, Z), InputError, r"^dq: expected finite values"),
    ("q complex", (Q0 + 1j, Z, Q0, Z, Z), InputTypeError, r"^q: .*complex"),
    ("q_d complex", (Q0, Z, Q0 + 1j, Z, Z), InputTypeError, r"^q_d: .*complex"),
    ("q short", (Q0[:3], Z, Q0, Z, Z), InputError, r"^q: expected shape \(4,\)"),
]


@pytest.mark.parametrize("name", list(CONTROLLERS))
@pytest.mark.parametrize("label, args, error, match", STEP_CASES, ids=[c[0] for c in STEP_CASES])
def test_every_controller_step_names_the_bad_input(name, label, args, error, match, robot):
    ctrl = make_controller(name, robot)
    if label == "q=1e300" and name == "gic":  # finite torques at that angle (sin/cos are defined):
        tau = ctrl.step(0.0, *args)  # the documented alternative is a finite output
        assert np.all(np.isfinite(tau))
        return
    with pytest.raises(error, match=match):
        ctrl.step(0.0, *args)


@pytest.mark.parametrize("name", list(CONTROLLERS))
def test_overflowing_velocity_is_an_error_or_a_finite_torque(name, robot):
    ctrl = make_controller(name, robot)
    try:
        tau = ctrl.step(0.0, Q0, B160, Q0, Z, Z)
    except InputError as exc:
        assert str(exc).startswith("dq: ")
    else:
        assert np.all(np.isfinite(tau))


# ---------------------------------------------------------------------------- simulate
def _run(robot, ref, gains=None, **kw):
    try:
        return simulate(make_controller("mgc", robot, **(gains or {})), ref, progress=False, **kw)
    except DivergenceError as exc:
        return exc.result


@pytest.mark.parametrize("bound, match", [(np.nan, "positive finite"), (0.0, "positive finite"),
                                          (-1.0, "positive finite"), (True, "positive number"),
                                          ("fast", "positive number")])
def test_velocity_bound_is_validated(bound, match, robot, ref):
    with pytest.raises((InputError, InputTypeError), match=f"velocity_bound: expected a {match}"):
        simulate(make_controller("mgc", robot), ref, duration=0.01, velocity_bound=bound, progress=False)


@pytest.mark.parametrize("kw, error, match", [
    ({"plant": None}, InputTypeError, r"^plant: expected"),
    ({"plant": 3}, InputTypeError, r"^plant: expected"),
    ({"torque_limit": [1.0, 2.0]}, InputError, r"^torque_limit: expected shape \(4,\), got shape \(2,\)"),
    ({"torque_limit": 0.0}, InputError, r"^torque_limit: expected positive values"),
    ({"torque_limit": np.nan}, InputError, r"^torque_limit: expected finite"),
    ({"duration": 1e6}, InputError, r"^duration: 1e\+06 s at dt = 0.001 s is 1e\+09 samples, .* GiB"),
    ({"duration": np.inf}, InputError, r"^duration: expected a positive finite"),
    ({"duration": True}, InputTypeError, r"^duration: "),
])
def test_simulate_refuses_bad_arguments_before_running(kw, error, match, robot, ref):
    kw = {"duration": 0.01} | kw
    with pytest.raises(error, match=match):
        simulate(make_controller("mgc", robot), ref, progress=False, **kw)


def test_first_tick_divergence_is_a_result_with_one_sample(robot, ref):
    res = _run(robot, ref, {"Kv": 1e12}, duration=2.0)
    assert res.status == "diverged" and len(res.t) >= 1
    assert res.meta["diverged_at_s"] > 0 and "exceeds the bound" in res.meta["cause"]
    m = res.metrics()
    assert all(np.isfinite(m[k]) for k in ("e_rms_p", "e_max_p", "e_iae_p", "tau_rms"))


def test_duration_shorter_than_dt_gives_one_sample(robot, ref):
    res = _run(robot, ref, duration=1e-4)
    assert res.status == "ok" and len(res.t) == 1
    m = res.metrics()
    assert m["e_iae_p"] == 0.0 and np.isfinite(m["e_rms_p"])


def test_controller_failing_at_the_first_tick_keeps_an_empty_result(robot, ref):
    class Failing(type(make_controller("ctc", robot))):
        def step(self, *args):
            raise InputError("boom: expected nothing")

    with pytest.raises(DivergenceError) as info:
        simulate(Failing(robot), ref, duration=0.01, progress=False, compiled=False)
    res = info.value.result
    assert res.status == "diverged" and len(res.t) == 0
    assert all(v is None for v in res.metrics().values())


# ---------------------------------------------------------------------------- stored results
@pytest.fixture(scope="module")
def saved(robot, ref, tmp_path_factory):
    path = tmp_path_factory.mktemp("res") / "r.npz"
    _run(robot, ref, duration=0.05).save(path)
    return path


def _tamper(src, dst, **changes):
    z = dict(np.load(src))
    for k, v in changes.items():
        if v is None:
            z.pop(k)
        else:
            z[k] = v
    np.savez(dst, **z)
    return dst


def _meta(saved, **upd):
    m = json.loads(str(np.load(saved)["meta_json"]))
    m.update(upd)
    return np.array(json.dumps(m))


TAMPER = [
    ("status banana", lambda s: {"meta_json": _meta(s, status="banana")}, r"status expected one of"),
    ("q cut", lambda s: {"q": np.load(s)["q"][:10]}, r"member 'q': expected shape \(51, n\)"),
    ("tau missing", lambda s: {"tau": None}, r"member 'tau' missing"),
    ("meta missing", lambda s: {"meta_json": None}, r"member 'meta_json' missing"),
    ("meta not json", lambda s: {"meta_json": np.array("{bad")}, r"member 'meta_json': expected a JSON object"),
    ("meta a list", lambda s: {"meta_json": np.array("[1, 2]")}, r"member 'meta_json': expected a JSON object"),
    ("t strings", lambda s: {"t": np.array(["a"] * 51)}, r"member 't': expected a float array"),
    ("t decreasing", lambda s: {"t": np.load(s)["t"][::-1]}, r"member 't': expected increasing"),
    ("T_tip shape", lambda s: {"T_tip": np.zeros((51, 3, 3))}, r"member 'T_tip': expected shape \(51, 4, 4\)"),
    ("diag rows", lambda s: {"diag__eta_norm": np.zeros((3, 4))}, r"member 'diag__eta_norm': expected 51 rows"),
]


@pytest.mark.parametrize("label, change, match", TAMPER, ids=[c[0] for c in TAMPER])
def test_load_validates_and_names_the_member(label, change, match, saved, tmp_path):
    bad = _tamper(saved, tmp_path / "bad.npz", **change(saved))
    with pytest.raises(ResultFileError, match=match):
        SimulationResult.load(bad)


def test_load_of_garbage_or_missing_file(saved, tmp_path):
    (tmp_path / "g.npz").write_text("garbage")
    with pytest.raises(ResultFileError, match="not a result file"):
        SimulationResult.load(tmp_path / "g.npz")
    with pytest.raises(ResultFileError, match="no such result file"):
        SimulationResult.load(tmp_path / "none.npz")
    good = SimulationResult.load(saved)
    assert np.isfinite(good.metrics()["e_rms_p"])


@pytest.mark.parametrize("status", ["tripped", "aborted"])
def test_a_hardware_run_status_loads(status, saved, tmp_path):
    """``amgc hil`` writes the run its safety layer stopped (``"tripped"``) or whose robot stopped
    streaming (``"aborted"``): the file loads with its status."""
    path = _tamper(saved, tmp_path / "hil.npz", meta_json=_meta(saved, status=status))
    assert SimulationResult.load(path).status == status


def test_a_stored_and_a_deflated_file_load_the_same_result(saved, tmp_path):
    """``save(compress=False)`` (``amgc reproduce``'s run files) and the deflated default are
    the same ``.npz`` members; numpy reads both."""
    import zipfile

    a = SimulationResult.load(saved)
    b = SimulationResult.load(a.save(tmp_path / "stored.npz", compress=False))
    assert {i.compress_type for i in zipfile.ZipFile(saved).infolist()} == {zipfile.ZIP_DEFLATED}
    assert {i.compress_type for i in zipfile.ZipFile(tmp_path / "stored.npz").infolist()} == {zipfile.ZIP_STORED}
    za, zb = np.load(saved), np.load(tmp_path / "stored.npz")
    assert sorted(za.files) == sorted(zb.files)
    for k in za.files:
        assert np.array_equal(za[k], zb[k]), k
    assert a.meta == b.meta and np.array_equal(a.tau, b.tau)


# ---------------------------------------------------------------------------- URDF mimic joints
MIMIC = """<?xml version="1.0"?>
<robot name="m">
  <link name="base"/>
  <link name="l1"><inertial><mass value="1"/><inertia ixx="0.1" iyy="0.1" izz="0.1" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="l2"><inertial><mass value="1"/><inertia ixx="0.1" iyy="0.1" izz="0.1" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="l3"><inertial><mass value="1"/><inertia ixx="0.1" iyy="0.1" izz="0.1" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="10" velocity="1"/></joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/><origin xyz="1 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="10" velocity="1"/><mimic joint="j1" multiplier="1" offset="0"/></joint>
  <joint name="j3" type="revolute"><parent link="l2"/><child link="l3"/><origin xyz="1 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="10" velocity="1"/></joint>
</robot>
"""


def test_mimic_joint_on_the_chain_is_refused_by_name(tmp_path):
    path = tmp_path / "mimic.urdf"
    path.write_text(MIMIC)
    with pytest.raises(UnsupportedFeatureError, match=r"joint 'j2' of mimic.urdf mimics joint 'j1'"):
        amgc.Robot.from_urdf(path, tip="l3")
    plain = tmp_path / "plain.urdf"
    plain.write_text(MIMIC.replace('<mimic joint="j1" multiplier="1" offset="0"/>', ""))
    assert amgc.Robot.from_urdf(plain, tip="l3").dof == 3
