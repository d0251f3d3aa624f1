"""Contact: the environment port at the tip, contact plants, scenarios and metrics (issue 16).

Default tests are short (a fixed-pose press of the heavy 4R, under a few seconds each); the
scenario runs of docs/CONTACT.md are marked slow, with a short default variant.
"""

from __future__ import annotations

import numpy as np
import pytest

import amgc
from amgc.control.amgc import AMGC
from amgc.control.force import ForceLoopController, ForceProfile, TipForceTask
from amgc.control.mgc import MGC
from amgc.errors import InputError, InputTypeError
from amgc.sim.closed_loop import simulate
from amgc.sim.contact import ContactSurface, ForceTorqueSensor, energy_balance
from amgc.sim.metrics import contact_metrics
from amgc.sim.mjcf import robot_to_mjcf
from amgc.sim.plants import make_plant
from amgc.sim.references import JointSineReference



Q_TOUCH = np.deg2rad([2.60, 55.81, -80.19, -65.62])
NORMAL = np.array([0.0, np.cos(np.pi / 6), np.sin(np.pi / 6)])


def _press(robot, *, depth=0.0, friction=0.3, **kw):
    """A plate under the tip sphere at ``Q_TOUCH``, ``depth`` [m] into it."""
    T = robot.forward_kinematics(Q_TOUCH).T_world_tip
    r = 0.05
    return ContactSurface(point=T[:3, 3] - (r - depth) * NORMAL, normal=NORMAL, friction=friction,
                          tip_radius=r, stiffness=2e7, damping=4e5, **kw)


def _hold(robot):
    return JointSineReference(robot, q_home=Q_TOUCH, amplitude=0.0)


# ------------------------------------------------------------------ surface and sensor
def test_surface_validates_its_arguments():
    with pytest.raises(InputError, match="normal"):
        ContactSurface(point=np.zeros(3), normal=np.zeros(3))
    with pytest.raises(InputError, match="friction"):
        ContactSurface(point=np.zeros(3), normal=[0, 0, 1], friction=-0.1)
    with pytest.raises(InputError, match="solref"):
        ContactSurface(point=np.zeros(3), normal=[0, 0, 1], solref=(0.0, 1.0))
    with pytest.raises(InputTypeError, match="contact"):
        make_plant("native", amgc.robots.heavy_duty_4r(), contact="plate")


def test_penalty_wrench_spring_damper_and_friction_cone():
    s = ContactSurface(point=np.zeros(3), normal=[0, 0, 1], friction=0.5, tip_radius=0.1,
                       stiffness=1e4, damping=100.0, friction_velocity=1e-6)
    T = np.eye(4)
    T[:3, 3] = (0.0, 0.0, 0.09)  # 1 cm into the surface
    W, f_n, delta = s.penalty_wrench(T, np.zeros(6))
    assert delta == pytest.approx(0.01) and f_n == pytest.approx(100.0)
    np.testing.assert_allclose(W, [0, 0, 0, 0, 0, 100.0], atol=1e-12)
    V = np.array([0, 0, 0, 0.2, 0.0, -0.01])  # sliding along x, moving into the surface
    W, f_n, _ = s.penalty_wrench(T, V)
    assert f_n == pytest.approx(100.0 + 100.0 * 0.01)
    assert W[3] == pytest.approx(-0.5 * f_n, rel=1e-6)  # Coulomb, against the slip
    # the moment of the friction force applied at the contact point, 0.1 m below the tip
    np.testing.assert_allclose(W[:3], np.cross([0, 0, -0.1], W[3:]), atol=1e-12)
    T[2, 3] = 0.2
    assert s.penalty_wrench(T, V)[1] == 0.0


def test_sensor_noise_and_first_order_filter():
    sensor = ForceTorqueSensor(time_constant=0.01)
    x = np.r_[np.zeros(3), 0, 0, 10.0]
    y = [sensor.measure(x if k else np.zeros(6), 1e-3)[5] for k in range(11)]
    assert y[1] == pytest.approx(10 * (1 - np.exp(-0.1)))
    assert y[10] == pytest.approx(10 * (1 - np.exp(-0.1 * 10)))
    noisy = ForceTorqueSensor(noise_force=2.0, seed=3)
    samples = np.array([noisy.measure(np.zeros(6), 1e-3) for _ in range(4000)])
    assert samples[:, 3:].std() == pytest.approx(2.0, rel=0.05) and np.all(samples[:, :3] == 0)


def test_mjcf_without_contact_is_unchanged_and_with_contact_has_the_pair(robot):
    assert robot_to_mjcf(robot) == robot_to_mjcf(robot, contact=None)
    assert 'contact="disable"' in robot_to_mjcf(robot)
    text = robot_to_mjcf(robot, contact=_press(robot))
    assert 'contact="disable"' not in text and "<pair" in text and 'name="tip_sphere"' in text


@pytest.mark.parametrize("kind", ["native", "mujoco"])
def test_plants_report_the_contact_wrench_on_the_tip(robot, kind):
    """Sign and direction: pressed into the plate, the environment pushes the tip out along n."""
    p = make_plant(kind, robot, contact=_press(robot, depth=2e-4, friction=0.0))
    p.reset(Q_TOUCH)
    p.step(robot.gravity_torques(Q_TOUCH), 1e-3)  # MuJoCo's force depends on the applied one
    W, f_n, delta, T, _ = p.tip_contact()
    assert f_n > 0 and delta > 0
    f_world = T[:3, :3] @ W[3:]
    np.testing.assert_allclose(f_world / np.linalg.norm(f_world), NORMAL, atol=1e-4)
    free = make_plant(kind, robot)
    with pytest.raises(InputError, match="contact"):
        free.tip_contact()


# ------------------------------------------------------------------ the port
def _random_tick(rng):
    q = rng.normal(size=4)
    return q, 0.1 * rng.normal(size=4), q + 0.01 * rng.normal(size=4), 0.1 * rng.normal(size=4), \
        0.1 * rng.normal(size=4)


def test_port_adds_exactly_the_tip_jacobian_transpose_of_the_environment_wrench(robot, rng):
    """Without the motion selection, the environment changes only the tip body's balance
    (eq. Fri): tau(port) - tau(free) = J_b^T F^r_{n+1}."""
    free, port = MGC(robot), MGC(robot)
    task = TipForceTask(NORMAL, 3000.0, mode="hybrid", select_motion=False)
    port.set_interaction(task)
    for _ in range(3):
        q, dq, qd, dqd, ddqd = _random_tick(rng)
        W = 500 * rng.normal(size=6)
        port.observe_tip_wrench(W)
        tau_free = free.step(0.0, q, dq, qd, dqd, ddqd).copy()
        tau_port = port.step(0.0, q, dq, qd, dqd, ddqd).copy()
        data = robot.create_data()
        J = robot.body_jacobian(q, data)
        F = task.required_wrench(0.0, data.T_world_tip)
        np.testing.assert_allclose(tau_port - tau_free, J.T @ F, rtol=1e-10, atol=1e-8 * np.abs(tau_free).max())
        # the measured tangential wrench is returned, the normal force is commanded
        f_world = data.T_world_tip[:3, :3] @ F[3:]
        assert NORMAL @ f_world == pytest.approx(-(3000.0 + 0.2 * (3000.0 - task.last["measured_normal_force"])))


@pytest.mark.parametrize("cls", [MGC, AMGC])
def test_fast_port_path_equals_the_reference(robot, rng, cls):
    a, b = cls(robot), cls(robot)
    for c in (a, b):
        c.set_interaction(TipForceTask(NORMAL, ForceProfile(5000, 0.0, 1.0)))
        c.reset()
    if cls is AMGC:
        for c in (a, b):
            c.attach_plant_model(robot.with_density_scale(1.1))
    for k in range(4):
        q, dq, qd, dqd, ddqd = _random_tick(rng)
        W = 1000 * rng.normal(size=6)
        for c in (a, b):
            c.observe_tip_wrench(W)
        ta = a.step(0.1 * k, q, dq, qd, dqd, ddqd).copy()
        tb = b.step_reference(0.1 * k, q, dq, qd, dqd, ddqd).copy()
        np.testing.assert_allclose(ta, tb, rtol=1e-12, atol=1e-10 * np.abs(tb).max())
        for key, value in b.diagnostics().items():
            np.testing.assert_allclose(a.diagnostics()[key], value, rtol=1e-9, atol=1e-9, err_msg=key)
        if cls is AMGC:
            np.testing.assert_allclose(a.L_hat, b.L_hat, rtol=1e-12, atol=1e-12 * np.abs(b.L_hat).max())


@pytest.mark.parametrize("cls", [MGC, AMGC])
def test_assigning_interaction_connects_the_port_like_set_interaction(robot, rng, cls):
    """``controller.interaction = task`` is ``set_interaction(task)``: the compiled common path
    (which has no port) is left for the port tick, and taken again when the port is removed."""
    by_attribute, by_method, free = cls(robot), cls(robot), cls(robot)
    task_a, task_m = (TipForceTask(NORMAL, 3000.0, mode="hybrid", select_motion=False) for _ in range(2))
    by_attribute.interaction = task_a
    by_method.set_interaction(task_m)
    assert by_attribute.interaction is task_a
    q, dq, qd, dqd, ddqd = _random_tick(rng)
    W = 500 * rng.normal(size=6)
    for c in (by_attribute, by_method):
        c.observe_tip_wrench(W)
    tau_a = by_attribute.step(0.0, q, dq, qd, dqd, ddqd).copy()
    tau_m = by_method.step(0.0, q, dq, qd, dqd, ddqd).copy()
    tau_free = free.step(0.0, q, dq, qd, dqd, ddqd).copy()
    np.testing.assert_array_equal(tau_a, tau_m)
    assert np.abs(tau_a - tau_free).max() > 1.0  # the port acted
    by_attribute.interaction = None
    by_method.set_interaction(None)
    assert by_attribute._tick_call is not None  # the compiled common path again
    tick = (0.0, q, dq, qd, dqd, ddqd)
    np.testing.assert_array_equal(by_attribute.step(*tick), by_method.step(*tick))
    with pytest.raises(InputError, match="interaction"):
        by_attribute.interaction = "press"


def test_motion_selection_removes_only_the_normal_translation_of_the_tip(robot):
    task = TipForceTask(NORMAL, 0.0)
    T = robot.forward_kinematics(Q_TOUCH).T_world_tip
    P = task.motion_projector(T, robot._X_tip)
    np.testing.assert_allclose(P @ P, P, atol=1e-12)
    eta_tip = np.r_[0.01, -0.02, 0.03, T[:3, :3].T @ (0.004 * NORMAL + np.array([0.001, 0.0, 0.0]))]
    eta = np.linalg.solve(robot._X_tip, eta_tip)  # the same error in the last body's frame
    sel_tip = robot._X_tip @ (P @ eta)
    n_t = T[:3, :3].T @ NORMAL
    assert abs(n_t @ sel_tip[3:]) < 1e-12
    np.testing.assert_allclose(sel_tip[:3], eta_tip[:3], atol=1e-12)
    assert TipForceTask(NORMAL, 0.0, mode="impedance").motion_projector(T, robot._X_tip) is None


def test_task_validates_mode_and_interaction_type(robot):
    with pytest.raises(InputError, match="mode"):
        TipForceTask(NORMAL, 1.0, mode="admittance")
    with pytest.raises(InputError, match="interaction"):
        MGC(robot).set_interaction("press")


def test_free_space_run_is_unchanged_by_the_contact_hooks(robot):
    """No contact defined: the compiled loop runs, and the same run through a plant built
    with ``contact=None`` and a controller whose port was connected and removed is bitwise equal."""
    from amgc.sim.references import make_reference

    ref = make_reference("circle", robot)
    a = simulate(MGC(robot), ref, duration=0.3, progress=False)
    c = MGC(robot)
    c.set_interaction(TipForceTask(NORMAL, 1.0))
    c.set_interaction(None)
    b = simulate(c, ref, duration=0.3, plant=make_plant("native", robot, contact=None), progress=False)
    assert np.array_equal(a.q, b.q) and np.array_equal(a.tau, b.tau)
    assert "contact_task" not in a.meta and "f_rms_err" not in a.metrics()


# ------------------------------------------------------------------ closed loop
def _press_run(robot, kind, controller, *, force=5000.0, duration=1.2, surface=None, sensor=None):
    surface = surface or _press(robot)
    p = make_plant(kind, robot, contact=surface)
    return simulate(controller, _hold(robot), duration=duration, plant=p, progress=False, ft_sensor=sensor,
                    meta={"contact_task": {"scenario": "press", "force": force, "t_approach": 0.0,
                                           "t_ramp_end": 0.5, "t_trace": 0.5, "normal": NORMAL.tolist()}})


def _press_controller(robot, cls=MGC, mode="hybrid", **kw):
    c = cls(robot, plant_wrench_diagnostics=False, **kw)
    c.set_interaction(TipForceTask(NORMAL, ForceProfile(5000.0, 0.0, 0.5), mode=mode, k_i=20.0))
    return c


def test_native_compliant_and_mujoco_agree_on_the_steady_pressing_force(robot):
    forces = {}
    for kind in ("native", "mujoco"):
        r = _press_run(robot, kind, _press_controller(robot))
        assert r.status == "ok" and "compiled" not in r.meta.get("message", "")
        forces[kind] = float(np.mean(r.diagnostics["contact_normal_force"][r.t >= 1.0]))
    assert forces["native"] == pytest.approx(5000.0, rel=0.01)
    assert forces["mujoco"] == pytest.approx(forces["native"], rel=0.05)


def test_compiled_loop_refuses_contact_runs(robot):
    p = make_plant("native", robot, contact=_press(robot))
    with pytest.raises(InputError, match="contact"):
        simulate(MGC(robot), _hold(robot), duration=0.01, plant=p, compiled=True, progress=False)
    with pytest.raises(InputError, match="ft_sensor"):
        simulate(MGC(robot), _hold(robot), duration=0.01, ft_sensor=ForceTorqueSensor(), progress=False)


def test_tip_port_energy_balance_within_integration_error(robot):
    """Native penalty plant, pressing while the arm moves: the actuators' work (exact for the
    zero-order hold) equals the change of the robot's energy plus the work through the tip
    port on the environment, up to the integration error (it shrinks with the step as a
    second-order method's does)."""
    residual = []
    for dt in (1e-3, 5e-4):
        c = MGC(robot, plant_wrench_diagnostics=False)
        c.set_interaction(TipForceTask(NORMAL, ForceProfile(5000.0, 0.0, 0.3), k_i=20.0))
        ref = JointSineReference(robot, q_home=Q_TOUCH, amplitude=[0.0, 0.02, -0.02, 0.0], frequency=1.0)
        p = make_plant("native", robot, contact=_press(robot, friction=0.3), substeps=2)
        r = simulate(c, ref, duration=0.8, plant=p, dt=dt, progress=False)
        bal = energy_balance(r, robot)
        assert bal["environment_work"] > 100.0  # the test exercises the port
        residual.append(abs(bal["residual"]) / abs(bal["actuator_work"]))
    assert residual[0] < 1e-2 and residual[1] < residual[0] / 4


@pytest.mark.parametrize("kind", ["native", "mujoco"])
def test_transmitted_wrenches_with_the_environment_balance_the_applied_torques(robot, kind):
    """eq. Fi with the environment as module n + 1: the plant's transmitted wrenches at its
    actual acceleration, with the tip's contact wrench carried down the chain, give back the
    applied torques (without it they miss J_b^T F_ext)."""
    from amgc.sim.contact import add_environment_wrench

    p = make_plant(kind, robot, contact=_press(robot, depth=1e-3, friction=0.3))
    p.reset(Q_TOUCH)
    tau = robot.gravity_torques(Q_TOUCH) + 1e3 * np.array([1.0, -2.0, 3.0, 1.0])
    p.step(tau, 1e-3)  # MuJoCo's contact force depends on the applied torque
    q, dq = p.q.copy(), p.dq.copy()
    ddq, W = p.acceleration_and_tip_wrench(q, dq, tau)
    assert np.linalg.norm(W) > 1e3
    data = robot.create_data()
    robot.inverse_dynamics(q, dq, ddq, data, screen=False)
    free = np.einsum("ij,ij->i", robot.screws, data.F)
    add_environment_wrench(robot, data, W)
    joint = np.einsum("ij,ij->i", robot.screws, data.F)
    scale = np.abs(tau).max()
    assert np.abs(free - tau).max() > 0.1 * np.abs(robot.body_jacobian(q).T @ W).max()
    np.testing.assert_allclose(joint, tau, atol=(1e-10 if kind == "native" else 1e-5) * scale)


@pytest.mark.parametrize("kind", ["native", "mujoco"])
def test_virtual_power_flows_sum_to_the_environment_port(robot, kind):
    """eq. vpf in a contact run (MGC keeping its power flows): summed over the modules the
    internal flows cancel, leaving the environment port, the joint ports and the dthetar
    residual: sum_i <dB_i, dV_i> + p_{n+1} = sum_i (xi^T dF_i) d(dtheta)_i + sum_i <dF_i, r_i>."""
    c = MGC(robot)  # plant_wrench_diagnostics on by default
    c.set_interaction(TipForceTask(NORMAL, ForceProfile(5000.0, 0.0, 0.3), k_i=20.0))
    ref = JointSineReference(robot, q_home=Q_TOUCH, amplitude=[0.0, 0.02, -0.02, 0.0], frequency=1.0)
    p = make_plant(kind, robot, contact=_press(robot, friction=0.3), substeps=2)
    r = simulate(c, ref, duration=0.5, plant=p, progress=False)
    d = r.diagnostics
    assert r.status == "ok" and np.isfinite(d["power_flow"]).all()
    port = np.abs(d["port_power_flow"]).max()
    assert port > 100.0  # the test exercises the port
    scale = max(port, np.abs(d["module_power"]).max(), np.abs(d["power_residual"]).max())
    assert np.abs(d["power_balance"]).max() < 1e-9 * scale
    assert "port_power_flow" not in MGC(robot).diagnostics()


# ------------------------------------------------------------------ AMGC in contact
def test_amgc_does_not_mistake_the_contact_wrench_for_an_inertia_error(robot):
    """Impedance press with the desired tip 5 cm inside the plate (exact model): the blocked
    motion error persists; adapting on it ("ignore") drifts the estimates by percents, the
    gated adaptation keeps them at the nominal (true) model."""
    surface = _press(robot, depth=0.0, friction=0.3)
    T = robot.forward_kinematics(Q_TOUCH).T_world_tip
    J = robot.body_jacobian(Q_TOUCH)
    u = np.linalg.pinv(J) @ np.r_[0.0, 0.0, 0.0, T[:3, :3].T @ NORMAL]  # tip along the normal
    ref = JointSineReference(robot, q_home=Q_TOUCH - 0.05 * u, amplitude=0.0)
    drift = {}
    for how in ("ignore", "gate"):
        c = AMGC(robot, plant_wrench_diagnostics=False, contact_adaptation=how, contact_threshold=1.0)
        c.set_interaction(TipForceTask(NORMAL, 0.0, mode="impedance"))
        r = simulate(c, ref, duration=2.0, plant=make_plant("native", robot, contact=surface), q0=Q_TOUCH,
                     progress=False)
        assert r.status == "ok" and np.mean(r.diagnostics["contact_normal_force"][r.t > 1.0]) > 100.0
        drift[how] = float(np.abs(c.L_hat[:, 3, 3] / c.L0[:, 3, 3] - 1.0).max())  # mass estimates
    assert drift["ignore"] > 5e-3
    assert drift["gate"] < 0.1 * drift["ignore"]
    with pytest.raises(InputError, match="contact_adaptation"):
        AMGC(robot, contact_adaptation="project")


def test_force_loop_wrapper_adds_the_port_to_any_controller(robot, rng):
    from amgc.control.computed_torque import ComputedTorque

    task = TipForceTask(NORMAL, 100.0)
    c = ForceLoopController(ComputedTorque(robot), task)
    assert c.name == "ctc+force" and c.gains()["force"]["mode"] == "hybrid"
    q, dq, qd, dqd, ddqd = _random_tick(rng)
    tau = c.step(0.0, q, dq, qd, dqd, ddqd).copy()
    tau0 = ComputedTorque(robot).step(0.0, q, dq, qd, dqd, ddqd)
    data = robot.create_data()
    J = robot.body_jacobian(q, data)
    np.testing.assert_allclose(tau - tau0, J.T @ task.required_wrench(0.0, data.T_world_tip), rtol=1e-12)


# ------------------------------------------------------------------ metrics
def test_contact_metrics_on_synthetic_signals():
    t = np.linspace(0.0, 4.0, 401)
    fd = np.where(t >= 2.0, 10.0, 0.0)
    f = fd + np.where(t >= 2.0, 1.0, 0.0)
    f[(t > 3.0) & (t < 3.1)] = 0.0
    e = np.zeros((t.size, 3))
    e[:, 0], e[:, 2] = 0.003, 0.05  # normal (z) part excluded from the tangential error
    pen = np.full(t.size, -1.0)
    pen[200] = 2e-4
    m = contact_metrics(t, f, fd, e, pen, np.array([0, 0, 1.0]), 1.0, 2.0)
    assert m["e_rms_p_tangential"] == pytest.approx(0.003)
    assert m["penetration_max"] == 2e-4 and m["f_max"] == 11.0
    assert m["contact_loss_fraction"] == pytest.approx(9 / 201)
    assert m["f_rms_err"] == pytest.approx(np.sqrt((192 * 1.0 + 9 * 100.0) / 201))
    with pytest.raises(InputError, match="ramp"):
        contact_metrics(t, f, fd, e, pen, np.array([0, 0, 1.0]), 1.0, 5.0)


# ------------------------------------------------------------------ scenarios
def test_plate_press_short_variant_on_mujoco():
    from amgc.experiments.contact_tasks import run_contact

    r = run_contact("plate-press", "mgc", plant="mujoco", duration=4.5)
    m = r.metrics()
    assert r.status == "ok" and m["contact_loss_fraction"] == 0.0
    assert m["f_rms_err"] <= 0.05 * 5000.0 and m["e_rms_p_tangential"] <= 0.005
    assert r.meta["contact"]["friction"] == 0.3 and r.meta["gains"]["force"]["mode"] == "hybrid"


def test_scenario_paths_start_off_the_surface_and_touch_it_after_the_approach():
    from amgc.experiments.contact_tasks import make_setup

    s = make_setup("plate-press")
    t = np.array([0.0, 2.0, 3.0, 4.0, 34.0, 64.0])
    P = s.reference.sample(t).T_tip[:, :3, 3]
    gap = s.surface.penetration_batch(P)
    assert gap[0] == pytest.approx(-0.05) and np.allclose(gap[1:], 0.0, atol=1e-9)
    np.testing.assert_allclose(P[-1], P[1], atol=1e-9)  # one loop of the circle
    circle_centre = s.path.start - s.path.radius * s.path.u
    assert np.linalg.norm(P[4] - s.surface.tip_radius * s.surface.normal - circle_centre) == pytest.approx(0.5)


# ------------------------------------------------------------------ full scenarios (slow)
@pytest.fixture(scope="module")
def plate_runs():
    from amgc.experiments.contact_tasks import make_setup, run_contact

    setup = make_setup("plate-press")
    cache = {}

    def get(controller, density=1.0):
        key = (controller, density)
        if key not in cache:
            cache[key] = run_contact("plate-press", controller, plant="mujoco", density_scale=density,
                                     setup=setup).metrics()
        return cache[key]
    return get


@pytest.mark.slow
@pytest.mark.parametrize("controller", ["mgc", "amgc"])
def test_plate_press_on_mujoco_nominal(plate_runs, controller):
    m = plate_runs(controller)
    assert m["contact_loss_fraction"] == 0.0
    assert m["f_rms_err"] <= 0.05 * 5000.0
    assert m["e_rms_p_tangential"] <= 0.005


@pytest.mark.slow
@pytest.mark.parametrize("density", [0.9, 1.1])
def test_plate_press_density_error_amgc_no_worse_than_mgc(plate_runs, density):
    amgc_m, mgc_m = plate_runs("amgc", density), plate_runs("mgc", density)
    assert amgc_m["f_rms_err"] <= mgc_m["f_rms_err"] * (1.0 + 1e-3)


@pytest.mark.slow
@pytest.mark.parametrize("controller", ["mgc", "amgc"])
@pytest.mark.parametrize("arm", ["panda", "ur5"])
def test_table_press_on_mujoco_with_default_gains(arm, controller, panda_urdf, ur5_urdf):
    """The full 24 s table-press with every gain at its default (robot-scaled motion gains of
    amgc.control.defaults, default_force_gains): status ok, f_rms_err <= 10 % of 10 N."""
    import warnings

    from amgc.control.registry import make_controller
    from amgc.experiments.contact_tasks import make_setup, run_contact

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # Panda's locked fingers
        robot = (amgc.Robot.from_urdf(panda_urdf, tip="panda_hand") if arm == "panda"
                 else amgc.Robot.from_urdf(ur5_urdf, tip="tool0"))
    setup = make_setup("table-press", robot)
    assert setup.gains == {} and setup.force_gains == {}  # nothing scenario-specific
    r = run_contact("table-press", controller, setup=setup, plant="mujoco")
    m = r.metrics()
    assert r.status == "ok" and m["contact_loss_fraction"] == 0.0
    assert m["f_rms_err"] <= 0.1 * 10.0
    defaults = make_controller(controller, robot, dt=1e-3).gains()
    np.testing.assert_array_equal(np.asarray(r.meta["gains"]["Kv"]), np.asarray(defaults["Kv"]))
    assert r.meta["gains"]["force"]["k_i"] == 20.0 and r.meta["gains"]["force"]["k_f"] == 0.2


def test_default_force_gains_are_bounded_by_the_control_period():
    from amgc.control.force import default_force_gains

    assert default_force_gains(1e-3) == {"k_f": 0.2, "k_i": 20.0}
    assert default_force_gains(4e-3)["k_i"] == pytest.approx(5.0)
    with pytest.raises(InputError, match="dt"):
        default_force_gains(0.0)
