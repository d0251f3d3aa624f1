"""Models from URDF, MJCF and Pinocchio; robots by name; converters."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import amgc
from amgc.errors import InputError, UnknownNameError
from amgc.lie import se3
from amgc.lie.pseudo_inertia import params_from_spatial
from amgc.model import pinocchio_bridge as bridge
from amgc.model import robots as robots_module
from amgc.sim.mjcf import robot_to_mjcf


def _agree(robot: amgc.Robot, model: pin.Model, rng, tol=1e-9):
    data = model.createData()
    for _ in range(4):
        q, dq, ddq, tau = (rng.normal(size=robot.dof) for _ in range(4))
        pairs = [
            (robot.inverse_dynamics(q, dq, ddq), pin.rnea(model, data, q, dq, ddq)),
            (robot.mass_matrix(q), pin.crba(model, data, q)),
            (robot.forward_dynamics(q, dq, tau), pin.aba(model, data, q, dq, tau)),
        ]
        for ours, theirs in pairs:
            theirs = np.array(theirs)
            if theirs.ndim == 2:
                theirs = np.triu(theirs) + np.triu(theirs, 1).T
            assert np.abs(ours - theirs).max() <= tol * max(1.0, np.abs(theirs).max())


@pytest.mark.parametrize("n", [1, 4, 7])
def test_from_mjcf_agrees_with_pinocchio_on_the_same_file(tmp_path, n, rng):
    src = amgc.robots.random_chain(n, n + 20)
    path = tmp_path / "arm.xml"
    path.write_text(robot_to_mjcf(src))
    robot = amgc.Robot.from_mjcf(path, src.bodies[-1].name)
    model = pin.buildModelFromMJCF(str(path))
    _agree(robot, model, rng)
    assert np.allclose(robot.armature, src.armature)


def test_from_pinocchio_agrees_with_the_model_it_reads(rng, ur5_urdf):
    model = pin.buildModelFromUrdf(str(ur5_urdf))
    model.armature[:] = np.linspace(0.1, 0.6, model.nv)
    robot = amgc.Robot.from_pinocchio(model, "tool0")
    _agree(robot, model, rng)
    assert np.allclose(robot.armature, model.armature)
    sample = amgc.robots.random_chain(5, 2)
    robot2 = amgc.Robot.from_pinocchio(bridge.to_pinocchio(sample), "tip")
    _agree(robot2, bridge.to_pinocchio(sample), rng)


def test_mjcf_actuator_and_joint_limits(tmp_path):
    path = tmp_path / "arm3.xml"
    path.write_text("""<mujoco model="arm3"><worldbody>
      <body name="l1" pos="0 0 0.1"><joint name="j1" axis="0 0 1" range="-90 90" actuatorfrcrange="-30 30"/>
        <inertial pos="0.1 0 0" mass="1" diaginertia="0.01 0.01 0.01"/>
        <body name="l2" pos="0.2 0 0"><joint name="j2" axis="0 1 0"/>
          <inertial pos="0.1 0 0" mass="0.5" diaginertia="0.005 0.005 0.005"/>
          <body name="l3" pos="0.2 0 0"><joint name="j3" axis="0 1 0"/>
            <inertial pos="0.05 0 0" mass="0.2" diaginertia="0.001 0.001 0.001"/><site name="ee" pos="0.1 0 0"/>
      </body></body></body></worldbody>
      <actuator><motor joint="j2" gear="10" ctrlrange="-2 2" ctrllimited="true"/>
        <motor joint="j3" forcerange="-5 5" forcelimited="true"/></actuator></mujoco>""")
    robot = amgc.Robot.from_mjcf(path, "ee")
    assert [j.effort_limit for j in robot.joints] == [30.0, 20.0, 5.0]
    assert robot.joints[0].position_limits == pytest.approx((-np.pi / 2, np.pi / 2))


def test_urdf_inertia_error_names_the_link(tmp_path):
    path = tmp_path / "bad.urdf"
    path.write_text("""<robot name="bad"><link name="base"/>
      <link name="forearm"><inertial><mass value="1"/><inertia ixx="-1" iyy="1" izz="1" ixy="0" ixz="0" iyz="0"/>
      </inertial></link>
      <joint name="j1" type="revolute"><parent link="base"/><child link="forearm"/><axis xyz="0 0 1"/>
        <limit lower="-1" upper="1" effort="10" velocity="1"/></joint></robot>""")
    with pytest.raises(InputError, match="forearm"):
        amgc.Robot.from_urdf(path, "forearm")


def test_branch_warning_points_at_the_callers_line(panda_urdf):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        amgc.Robot.from_urdf(panda_urdf, "panda_link8")
    assert caught and Path(caught[0].filename).resolve() == Path(__file__).resolve()
    assert "panda_finger_joint1" in str(caught[0].message)


def test_mjcf_given_as_urdf_hints_at_from_mjcf(tmp_path):
    path = tmp_path / "arm.xml"
    path.write_text(robot_to_mjcf(amgc.robots.random_chain(2, 0)))
    with pytest.raises(InputError, match="from_mjcf"):
        amgc.Robot.from_urdf(path, "tip")


def test_robots_by_name():
    panda = amgc.robots.load("panda")
    assert panda.dof == 7 and panda.joints[0].effort_limit == 87.0
    assert amgc.robots.load("ur5").dof == 6 and amgc.robots.load("so101").dof == 5
    assert amgc.robots.load("heavy4r").name == "heavy_duty_4r"
    with pytest.raises(UnknownNameError, match="ur5"):
        amgc.robots.load("ur6")


def test_missing_example_robot_data_names_the_test_extra(monkeypatch):
    import site
    import sys

    monkeypatch.setattr(site, "getsitepackages", list)
    monkeypatch.setattr(site, "getusersitepackages", lambda: "")
    monkeypatch.setattr(sys, "path", [])
    with pytest.raises(UnknownNameError, match=r"test extra.*amgc\[test\]"):
        robots_module.load("panda")


def test_converters_between_amgc_and_pinocchio_orders(rng):
    T = se3.exp(rng.normal(size=6))
    assert np.abs(bridge.spatial_matrix_to_ours(pin.SE3(T).action) - se3.Ad(T)).max() < 1e-14
    M = amgc.robots.random_chain(2, 1).spatial_inertias[1]
    inertia = pin.Inertia.FromDynamicParameters(params_from_spatial(M))
    assert np.abs(bridge.spatial_matrix_to_ours(inertia) - M).max() < 1e-12
    V = rng.normal(size=6)
    F = bridge.force_to_ours(inertia * pin.Motion(bridge.motion_to_pinocchio(V)))
    assert np.abs(F - M @ V).max() < 1e-12
    assert np.array_equal(bridge.motion_to_ours(bridge.motion_to_pinocchio(V)), V)
    assert np.array_equal(bridge.force_to_pinocchio(bridge.force_to_ours(V)), V)
    assert np.abs(bridge.spatial_matrix_to_pinocchio(M) - inertia.matrix()).max() < 1e-12
    with pytest.raises(InputError, match="shape"):
        bridge.motion_to_ours(np.zeros(5))
