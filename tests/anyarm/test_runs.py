"""Any arm out of the box: no gains, no home, the default reference, on the MuJoCo plant."""

from __future__ import annotations

import json
import subprocess
import sys
import warnings

import mujoco
import numpy as np
import pytest
from test_defaults import spread_chain

import amgc
from amgc.control.registry import make_controller
from amgc.errors import InputError, UnknownNameError
from amgc.sim.closed_loop import simulate
from amgc.sim.mjcf import robot_to_mjcf
from amgc.sim.plants import MujocoPlant
from amgc.sim.references import default_reference

CONTROLLERS = ("mgc", "amgc", "vdc", "gic", "ctc")


def _run(robot, controller, duration, plant="mujoco"):
    res = simulate(make_controller(controller, robot), default_reference(robot), duration=duration,
                   plant=plant, progress=False)
    m = res.metrics()
    return res, m


@pytest.mark.parametrize("arm", ["panda", "ur5"])
@pytest.mark.parametrize("controller", ["mgc", "gic"])
def test_named_arm_short_default_run(arm, controller):
    res, m = _run(amgc.robots.load(arm), controller, 1.0)
    assert res.status == "ok" and m["e_ss_p"] <= 1e-3 and m["saturated_fraction"] == 0.0


@pytest.mark.slow
@pytest.mark.parametrize("arm", ["panda", "ur5"])
@pytest.mark.parametrize("controller", CONTROLLERS)
def test_named_arm_ten_seconds_no_gains_no_home(arm, controller):
    res, m = _run(amgc.robots.load(arm), controller, 10.0)
    assert res.status == "ok" and m["e_ss_p"] <= 1e-3


@pytest.mark.parametrize("n", [2, 6])
def test_random_chain_short_default_run(n):
    res, m = _run(spread_chain(n, n), "mgc", 1.0)
    assert res.status == "ok" and m["e_ss_p"] <= 1e-3


@pytest.mark.slow
@pytest.mark.parametrize("n", range(2, 10))
@pytest.mark.parametrize("controller", CONTROLLERS)
def test_random_chain_ten_seconds(n, controller):
    """Link masses 0.05 .. 500 kg in one chain, 2 to 9 joints (GIC included: its gains are
    shaped by the mobility averaged over the reference and its rotational gain has the asked
    stiffness, docs/GAINS.md; on 7 to 9 joints its null-space posture term acts)."""
    res, m = _run(spread_chain(n, n), controller, 10.0)
    assert res.status == "ok" and m["e_ss_p"] <= 1e-3


def test_gic_posture_term_is_invisible_at_the_tip(rng):
    """(G7): J_b M^-1 tau_N = 0 on a 7-joint chain; the term is off for 6 joints or fewer."""
    robot = amgc.robots.random_chain(7, 7)
    ctrl = make_controller("gic", robot, k_n=3.0)
    assert ctrl.posture_active and ctrl.compiled_tick() is not None  # the kernel computes (G7) too
    assert not make_controller("gic", amgc.robots.random_chain(6, 7), k_n=3.0).posture_active
    q, dq, q_d, dq_d, ddq_d = rng.normal(size=(5, 7))
    tau_n = ctrl.posture_torque(q, dq, q_d, dq_d, ddq_d)
    tau = ctrl.step(0.0, q, dq, q_d, dq_d, ddq_d).copy()  # (both return the controller's tau array)
    tau_ref = ctrl.step_reference(0.0, q, dq, q_d, dq_d, ddq_d).copy()
    np.testing.assert_allclose(tau, tau_ref, rtol=1e-10, atol=1e-10 * np.abs(tau_ref).max())
    ctrl.k_n = 0.0  # off: the kernel's and the reference's step lose the same term
    assert not ctrl.posture_active
    np.testing.assert_allclose(ctrl.step(0.0, q, dq, q_d, dq_d, ddq_d), tau_ref - tau_n, rtol=1e-9,
                               atol=1e-9 * np.abs(tau_ref).max())
    J, M = robot.body_jacobian(q), robot.mass_matrix(q)
    assert np.abs(J @ np.linalg.solve(M, tau_n)).max() < 1e-9 * max(np.abs(tau_n).max(), 1.0)


@pytest.mark.slow
def test_gic_posture_term_holds_the_self_motion():
    """Off (k_n = 0), a 2 s run's self-motion drifts further from the reference's joint path
    than with the default k_n (measured: 0.022 vs 1.3e-4 rad)."""
    robot = spread_chain(7, 7)
    ref = default_reference(robot)
    drift = {}
    for k_n in (None, 0.0):
        c = make_controller("gic", robot, **({} if k_n is None else {"k_n": k_n}))
        res = simulate(c, ref, duration=2.0, plant="native", progress=False)
        drift[k_n] = np.abs(res.q - res.q_desired).max()
    assert drift[None] < 0.5 * drift[0.0]


def test_effort_limits_saturate_by_default_and_can_be_switched_off():
    ur5 = amgc.robots.load("ur5")
    ref = default_reference(ur5)
    q0 = ref.joint(0.0)[0] + 0.3
    limits = np.array([j.effort_limit for j in ur5.joints])
    kw = dict(duration=0.2, plant="native", q0=q0, dq0=np.zeros(6), progress=False)
    sat = simulate(make_controller("mgc", ur5), ref, **kw)
    assert np.all(np.abs(sat.tau) <= limits) and sat.metrics()["saturated_fraction"] > 0
    free = simulate(make_controller("mgc", ur5), ref, effort_limits=False, **kw)
    assert np.any(np.abs(free.tau) > limits) and "saturated_fraction" not in free.metrics()
    heavy = simulate(
        make_controller("mgc", amgc.robots.heavy_duty_4r()),
        default_reference(amgc.robots.heavy_duty_4r()),
        duration=0.01,
        progress=False,
    )
    assert heavy.meta["torque_limit"] is None  # the benchmark arm has no effort limits


def _scene(robot) -> str:
    box = ('<body name="box" pos="5 5 5"><freejoint/><inertial pos="0 0 0" mass="1" diaginertia="0.01 0.01 0.01"/>'
           '<geom type="box" size="0.1 0.1 0.1"/></body>')
    return robot_to_mjcf(robot).replace("<worldbody>", "<worldbody>" + box, 1)


def test_user_scene_plant_agrees_with_the_generated_plant_open_loop(tmp_path, rng):
    robot = amgc.robots.random_chain(5, 9)
    path = tmp_path / "scene.xml"
    path.write_text(_scene(robot))
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the same inertias: no warning
        scene = MujocoPlant(robot, model=str(path))
    generated = MujocoPlant(robot)
    assert scene.model.nq == robot.dof + 7 and scene.inertia_mismatch["mass_matrix"] < 1e-12
    q0 = rng.normal(size=5)
    scene.reset(q0)
    generated.reset(q0)
    for _ in range(300):
        tau = rng.normal(size=5)
        scene.step(tau, 1e-3)
        generated.step(tau, 1e-3)
    assert np.abs(scene.q - generated.q).max() < 1e-12 and np.abs(scene.dq - generated.dq).max() < 1e-12


def test_user_scene_inertia_mismatch_warns_and_unknown_joints_are_named():
    robot = amgc.robots.random_chain(3, 9)
    model = mujoco.MjModel.from_xml_string(_scene(robot))
    with pytest.warns(UserWarning, match="differ") as rec:
        MujocoPlant(robot.with_density_scale(1.1), model=model)
    assert rec[0].filename == __file__
    other = amgc.robots.random_chain(3, 1)
    renamed = mujoco.MjModel.from_xml_string(_scene(other).replace('name="joint2"', 'name="elbow"'))
    with pytest.raises(UnknownNameError, match="joint2"):
        MujocoPlant(other, model=renamed)
    with pytest.raises(InputError, match="mujoco"):
        from amgc.sim.plants import make_plant

        make_plant("native", robot, plant_model=model)


def test_to_pandas_has_one_row_per_sample():
    robot = amgc.robots.load("so101")
    res, _ = _run(robot, "mgc", 0.05, plant="native")
    df = res.to_pandas()
    assert len(df) == len(res.t) and df.index.name == "t"
    assert np.array_equal(df[f"tau[{robot.joint_names[2]}]"].to_numpy(), res.tau[:, 2])
    assert np.allclose(df["position_error_norm"], np.linalg.norm(res.position_error, axis=1))
    assert "eta_norm[0]" in df.columns and df.attrs["controller"] == "mgc"


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "amgc.cli.main", *args], capture_output=True, text=True,
                          timeout=600)


def test_cli_robot_by_name_and_mjcf(tmp_path):
    out = _cli("simulate", "--robot", "panda", "--plant", "mujoco", "--duration", "0.5", "--json")
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout)["status"] == "ok"
    path = tmp_path / "arm.xml"
    path.write_text(robot_to_mjcf(amgc.robots.random_chain(4, 4)))
    out = _cli("simulate", "--mjcf", str(path), "--tip", "tip", "--plant", "mujoco", "--plant-model", str(path),
               "--duration", "0.2", "--json", "--controller", "vdc")
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout)["e_ss_p"] < 1e-3
