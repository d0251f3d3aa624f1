"""Desired trajectories (amgc.sim.references): IK accuracy, exact derivatives, benchmark values,
workspace and singularity errors, the factory."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

import amgc
from amgc.errors import InputError, UnknownNameError, WorkspaceError
from amgc.lie import se3
from amgc.sim import references as refs
from amgc.sim.references import (
    CircleReference,
    JointSineReference,
    PaperLiteralReference,
    PoseCircleReference,
    ReferenceSamples,
    make_reference,
)

PANDA_HOME = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
UR5_HOME = np.array([0.0, -1.57, 1.57, -1.57, -1.57, 0.0])


# ------------------------------------------------------------------------------ fixtures
@pytest.fixture(scope="module")
def ur5_urdf(panda_urdf: Path) -> Path:
    """``ur5_robot.urdf`` next to the Panda description of example-robot-data, else skip."""
    path = panda_urdf.parents[2] / "ur_description" / "urdf" / "ur5_robot.urdf"
    if not path.is_file():
        pytest.skip("example-robot-data has no ur5_robot.urdf")
    return path


@pytest.fixture(scope="module")
def heavy4r() -> amgc.Robot:
    return amgc.robots.heavy_duty_4r()


@pytest.fixture(scope="module")
def panda(panda_urdf: Path) -> amgc.Robot:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "locking joints [fingers] ..."
        return amgc.Robot.from_urdf(panda_urdf, tip="panda_link8")


@pytest.fixture(scope="module")
def ur5(ur5_urdf: Path) -> amgc.Robot:
    return amgc.Robot.from_urdf(ur5_urdf, tip="tool0")


@pytest.fixture(scope="module")
def panda_circle(panda: amgc.Robot) -> PoseCircleReference:
    return PoseCircleReference(panda, PANDA_HOME, radius=0.1, period=4.0)


@pytest.fixture(scope="module")
def ur5_circle(ur5: amgc.Robot) -> PoseCircleReference:
    return PoseCircleReference(ur5, UR5_HOME, radius=0.1, period=4.0)


def _rx(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _paper_position(t: np.ndarray, literal: bool, T: float = 60.0) -> np.ndarray:
    """The paper's P^d(t) (N, 3), written independently of the module."""
    w = 2.0 * np.pi * np.asarray(t) / T
    third = np.cos(w) if literal else np.sin(w)
    local = np.stack([5.0 + 0.5 * np.cos(w), np.zeros_like(w), -0.5 + 0.5 * third], axis=-1)
    return local @ _rx(np.pi / 6.0).T


def _fd_errors(ref, times: np.ndarray, h: float) -> tuple[float, float]:
    """Max errors of the central differences of q (vs dq) and of dq (vs ddq) at step h."""
    plus, minus, mid = ref.sample(times + h), ref.sample(times - h), ref.sample(times)
    e1 = np.abs((plus.q - minus.q) / (2.0 * h) - mid.dq).max()
    e2 = np.abs((plus.dq - minus.dq) / (2.0 * h) - mid.ddq).max()
    return float(e1), float(e2)


def _assert_second_order(ref, times: np.ndarray, h: float) -> None:
    a1, a2 = _fd_errors(ref, times, h)
    b1, b2 = _fd_errors(ref, times, h / 2.0)
    for coarse, fine in ((a1, b1), (a2, b2)):
        assert coarse < 1e-3
        assert 3.6 < coarse / fine < 4.4, (coarse, fine)


# ------------------------------------------------------------------------------ 4R task refs
def test_circle_spec_start(heavy4r):
    ref = CircleReference(heavy4r)
    q0, _, _ = ref.joint(0.0)
    assert np.allclose(np.rad2deg(q0), [2.60, 55.81, -80.19, -65.62], atol=0.01)
    s = ref.sample([0.0])
    assert np.allclose(s.p_tip[0], [5.5, 0.25, -0.433], atol=5e-4)
    assert np.allclose(ref.tip_pose(0.0)[:3, 3], [5.5, 0.25, -0.4330127018922193], atol=1e-12)
    assert s.zeta[0] == pytest.approx(-np.pi / 2)


@pytest.mark.parametrize("cls, literal", [(CircleReference, False), (PaperLiteralReference, True)])
def test_4r_ik_reproduces_position_and_pitch(heavy4r, cls, literal):
    ref = cls(heavy4r)
    t = np.linspace(0.0, 60.0, 241)
    s = ref.sample(t)
    P = _paper_position(t, literal)
    assert np.abs(s.p_tip - P).max() < 1e-12
    fk = np.array([heavy4r.forward_kinematics(q).T_world_tip for q in s.q])
    assert np.abs(fk[:, :3, 3] - P).max() < 1e-9
    assert np.abs(s.q[:, 1:].sum(axis=1) + np.pi / 2).max() < 1e-9  # zeta = -pi/2
    assert np.abs(s.T_tip - fk).max() < 1e-12
    assert np.all(s.q[:, 2] < 0.0)  # elbow branch
    # the tool points straight down (+z): tip x axis
    assert np.abs(fk[:, :3, 0] - [0.0, 0.0, 1.0]).max() < 1e-9


def test_circle_is_the_tilted_circle(heavy4r):
    ref = CircleReference(heavy4r)
    s = ref.sample(np.linspace(0.0, 60.0, 61))
    centre = _rx(np.pi / 6.0) @ [5.0, 0.0, -0.5]
    normal = _rx(np.pi / 6.0) @ [0.0, 1.0, 0.0]
    assert np.allclose(np.linalg.norm(s.p_tip - centre, axis=1), 0.5, atol=1e-12)
    assert np.allclose((s.p_tip - centre) @ normal, 0.0, atol=1e-12)


@pytest.mark.parametrize("cls", [CircleReference, PaperLiteralReference])
def test_4r_derivatives_match_central_differences(heavy4r, cls):
    ref = cls(heavy4r)
    _assert_second_order(ref, np.array([3.0, 17.0, 29.5, 41.0, 55.0]), h=0.5)


def test_4r_task_velocity_and_acceleration(heavy4r):
    """dq, ddq map to the analytic task velocity/acceleration (world tip, zeta)."""
    ref = CircleReference(heavy4r)
    t = np.array([0.0, 7.0, 23.0])
    s = ref.sample(t)
    P, dP, ddP = ref.position(t)
    for k in range(len(t)):
        q, dq, ddq = s.q[k], s.dq[k], s.ddq[k]
        Tt = heavy4r.forward_kinematics(q).T_world_tip
        V = heavy4r.tip_twist(q, dq)
        assert np.allclose(Tt[:3, :3] @ V[3:], dP[k], atol=1e-12)
        assert abs(dq[1:].sum()) < 1e-12 and abs(ddq[1:].sum()) < 1e-12
        data = heavy4r.create_data()
        heavy4r.inverse_dynamics(q, dq, ddq, data, gravity=False)
        A = heavy4r._X_tip @ data.A[-1]
        acc = Tt[:3, :3] @ (A[3:] + np.cross(V[:3], V[3:]))
        assert np.allclose(acc, ddP[k], atol=1e-12)


def test_bias_acceleration_equals_the_recursion(rng):
    """dJ/dt dq (bracket form) == tip body acceleration of the recursion at ddq = 0."""
    for robot in (amgc.robots.heavy_duty_4r(), amgc.robots.random_chain(6, 4)):
        kin = refs._ChainKinematics(robot)
        Q = rng.normal(size=(4, robot.dof))
        dQ = rng.normal(size=(4, robot.dof))
        R_b, p_b, R_t, p_t = kin.forward(Q)
        J = kin.body_jacobian(R_b, p_b, R_t, p_t)
        a = refs._tip_bias_acceleration(J, dQ)
        for k in range(4):
            assert np.abs(J[k] - robot.body_jacobian(Q[k])).max() < 1e-12
            T_tip = robot.forward_kinematics(Q[k]).T_world_tip
            assert np.abs(refs._make_poses(R_t[k], p_t[k]) - T_tip).max() < 1e-12
            data = robot.create_data()
            robot.inverse_dynamics(Q[k], dQ[k], np.zeros(robot.dof), data, gravity=False)
            assert np.abs(robot._X_tip @ data.A[-1] - a[k]).max() < 1e-12


def test_4r_target_outside_workspace_names_the_time(heavy4r):
    ref = CircleReference(heavy4r, center=(4.0, 0.0, 2.5), radius=2.5, tilt=0.0)
    t = np.linspace(0.0, 60.0, 601)
    # independent reach computation: the wrist is 0.5 m above the tip (z down), the
    # shoulder at r = 1 m, z = 0
    w = 2.0 * np.pi * t / 60.0
    P = np.stack([4.0 + 2.5 * np.cos(w), 0 * w, 2.5 + 2.5 * np.sin(w)], axis=-1)
    D = np.hypot(np.hypot(P[:, 0], P[:, 1]) - 1.0, P[:, 2] - 0.5)
    k = int(np.flatnonzero(D > 6.0)[0])
    assert k > 0
    with pytest.raises(WorkspaceError) as info:
        ref.validate(t)
    msg = str(info.value)
    assert f"at t = {t[k]:.3f} s" in msg and "outside the workspace" in msg
    assert "m > reach 6.0" in msg
    assert "reference 'circle'" in msg and f"({P[k, 0]:.3f}, {P[k, 1]:.3f}, {P[k, 2]:.3f}) m" in msg
    ref.validate(t[:k])  # the reachable part is fine
    with pytest.raises(WorkspaceError, match="at t = 0.000 s"):
        CircleReference(heavy4r, radius=2.0).sample([0.0, 1.0])
    with pytest.raises(WorkspaceError, match="inner reach"):
        CircleReference(heavy4r, center=(1.0, 0.0, 0.5), radius=0.1, tilt=0.0).joint(0.0)


def test_4r_near_singularity_raises(heavy4r):
    # wrist distance 6 m - 1e-8 m: reachable, but the elbow is nearly stretched
    ref = CircleReference(heavy4r, center=(7.0 - 1e-8, 0.0, 0.5), radius=0.0, tilt=0.0)
    with pytest.raises(WorkspaceError, match=r"t = 0\.000 s is too close to a singularity"):
        ref.validate([0.0])


def test_4r_references_reject_other_robots(panda):
    with pytest.raises(InputError, match="robot"):
        CircleReference(panda)
    with pytest.raises(InputError, match="robot"):
        PaperLiteralReference(amgc.robots.random_chain(4, 1))


# ------------------------------------------------------------------------------ joint sine
def test_joint_sine_values_and_derivatives(panda):
    ref = JointSineReference(panda, q_home=PANDA_HOME, amplitude=0.2, frequency=0.2, phase=0.3)
    t = np.array([0.0, 1.1, 3.7])
    s = ref.sample(t)
    arg = 2 * np.pi * 0.2 * t[:, None] + 0.3
    assert np.allclose(s.q, PANDA_HOME + 0.2 * np.sin(arg), atol=1e-15)
    assert s.p_tip is None and s.zeta is None
    fk = np.array([panda.forward_kinematics(q).T_world_tip for q in s.q])
    assert np.abs(fk - s.T_tip).max() < 1e-12
    _assert_second_order(ref, np.array([0.4, 2.2, 4.9]), h=0.02)


def test_joint_sine_default_home_respects_limits(panda, heavy4r):
    ref = JointSineReference(panda, amplitude=0.2)  # Panda joints 4 and 6 cannot be 0 +- 0.2
    lo = np.array([j.position_limits[0] for j in panda.joints])
    hi = np.array([j.position_limits[1] for j in panda.joints])
    assert np.all(ref.q_home - 0.2 >= lo - 1e-12) and np.all(ref.q_home + 0.2 <= hi + 1e-12)
    assert ref.q_home[3] == pytest.approx(hi[3] - 0.2)
    assert ref.q_home[5] == pytest.approx(lo[5] + 0.2)
    assert np.all(ref.q_home[[0, 1, 2, 4, 6]] == 0.0)
    ref.validate(np.linspace(0.0, 10.0, 101))
    assert np.all(JointSineReference(heavy4r).q_home == 0.0)
    with pytest.raises(WorkspaceError, match="panda_joint4.*position limits"):
        JointSineReference(panda, q_home=PANDA_HOME, amplitude=2.0).validate(np.linspace(0, 5, 51))
    unchecked = JointSineReference(panda, q_home=PANDA_HOME, amplitude=2.0, check_limits=False)
    unchecked.validate([0.0, 1.0])


# ------------------------------------------------------------------------------ pose circle
@pytest.mark.parametrize("which", ["panda_circle", "ur5_circle"])
def test_pose_circle_ik_holds_the_pose(request, which):
    ref: PoseCircleReference = request.getfixturevalue(which)
    robot = ref.robot
    t = np.linspace(0.0, 4.0, 161)
    s = ref.sample(t)
    T_d = ref.desired_pose(t)[0]
    errs = []
    for q, Td in zip(s.q, T_d):
        T = robot.forward_kinematics(q).T_world_tip
        errs.append(np.linalg.norm(se3.log(se3.inverse(T) @ Td)))
    assert max(errs) < 1e-9, max(errs)
    assert np.abs(s.T_tip[:, :3, :3] - ref.T_home[:3, :3]).max() < 1e-9  # orientation held
    assert np.allclose(s.q[0], ref.q_home) and np.allclose(T_d[0], ref.T_home)
    centre = ref.T_home[:3, 3] - 0.1 * np.array([1.0, 0.0, 0.0])
    assert np.allclose(np.linalg.norm(s.p_tip - centre, axis=1), 0.1, atol=1e-12)
    assert np.allclose(s.p_tip[:, 2], ref.T_home[2, 3], atol=1e-12)  # horizontal plane
    assert np.abs(s.T_tip[:, :3, 3] - s.p_tip).max() < 1e-9


@pytest.mark.parametrize("which", ["panda_circle", "ur5_circle"])
def test_pose_circle_derivatives_match_central_differences(request, which):
    ref: PoseCircleReference = request.getfixturevalue(which)
    _assert_second_order(ref, np.array([0.7, 1.9, 3.3]), h=0.02)


def test_pose_circle_tracks_desired_twist(panda_circle):
    """J dq = Ad_e V_d (= V_d at zero pose error) and dJ dq + J ddq = the desired acceleration."""
    ref, robot = panda_circle, panda_circle.robot
    t = np.array([0.5, 2.5])
    s = ref.sample(t)
    _, V_d, A_d = ref.desired_pose(t)
    for k in range(len(t)):
        data = robot.create_data()
        robot.inverse_dynamics(s.q[k], s.dq[k], s.ddq[k], data, gravity=False)
        V = robot._X_tip @ data.V[-1]
        A = robot._X_tip @ data.A[-1]
        assert np.abs(V - V_d[k]).max() < 1e-9
        assert np.abs(A - A_d[k]).max() < 1e-8


def test_pose_circle_is_grid_independent(panda_circle):
    q, dq, ddq = panda_circle.joint(1.2345)
    s = panda_circle.sample(np.array([0.0, 1.0, 1.2345, 2.0]))
    assert np.allclose(s.q[2], q, atol=1e-14) and np.allclose(s.dq[2], dq, atol=1e-14)
    assert np.allclose(s.ddq[2], ddq, atol=1e-13)
    assert np.allclose(panda_circle.tip_pose(1.2345), s.T_tip[2], atol=1e-12)


def test_pose_circle_singular_home_raises(ur5, panda):
    ref = PoseCircleReference(ur5, np.zeros(6))  # UR5 all zeros: stretched, singular
    with pytest.raises(WorkspaceError, match=r"at t = 0\.000 s is too close to a singularity"):
        ref.validate(np.linspace(0.0, 1.0, 11))
    stretched = np.zeros(7)  # Panda fully stretched (axes 1, 3, 5, 7 aligned)
    with pytest.raises(WorkspaceError, match="singularity"):
        PoseCircleReference(panda, stretched).sample([0.0, 0.1])


def test_pose_circle_out_of_reach_raises_at_a_later_time(ur5):
    ref = PoseCircleReference(ur5, UR5_HOME, radius=1.5, period=4.0)
    with pytest.raises(WorkspaceError) as info:
        ref.validate(np.linspace(0.0, 4.0, 41))
    msg = str(info.value)
    assert "reference 'pose-circle'" in msg and "target pose" in msg
    t_fail = float(msg.split("at t = ")[1].split(" s")[0])
    assert 0.0 < t_fail < 4.0


def test_pose_circle_needs_six_joints(heavy4r):
    with pytest.raises(InputError, match="robot"):
        PoseCircleReference(heavy4r, np.zeros(4))


# ------------------------------------------------------------------------------ factory, API
def test_make_reference(heavy4r, panda):
    assert isinstance(make_reference("circle", heavy4r), CircleReference)
    assert isinstance(make_reference("paper-literal", heavy4r, period=30.0), PaperLiteralReference)
    assert make_reference("joint-sine", panda, q_home=PANDA_HOME).name == "joint-sine"
    assert make_reference("pose-circle", panda, q_home=PANDA_HOME).name == "pose-circle"
    with pytest.raises(UnknownNameError) as info:
        make_reference("square", heavy4r)
    for name in ("circle", "paper-literal", "joint-sine", "pose-circle", "square"):
        assert name in str(info.value)


def test_long_grid_samples_are_read_only_and_own_their_times(heavy4r):
    """A grid sampled by the kernels (its arrays adopted, not copied) is read-only too, and its
    times are a copy of the caller's grid."""
    t = np.linspace(0.0, 60.0, refs.COMPILED_SAMPLING_MIN)
    s = CircleReference(heavy4r).sample(t)
    for name in ("t", "q", "dq", "ddq", "T_tip", "p_tip", "zeta"):
        with pytest.raises(ValueError):
            getattr(s, name).flat[0] = 1.0
    t[0] = -1.0
    assert s.t[0] == 0.0
    with pytest.raises(TypeError, match="unexpected fields"):
        ReferenceSamples.adopt(t=t, q=s.q, dq=s.dq, ddq=s.ddq, T_tip=s.T_tip, tip=None)


def test_samples_are_read_only_and_times_checked(heavy4r):
    ref = CircleReference(heavy4r)
    s = ref.sample(np.linspace(0.0, 1.0, 5))
    assert isinstance(s, ReferenceSamples) and len(s) == 5
    assert s.q.shape == (5, 4) and s.T_tip.shape == (5, 4, 4) and s.p_tip.shape == (5, 3)
    with pytest.raises(ValueError):
        s.q[0, 0] = 1.0
    with pytest.raises(InputError, match="non-decreasing"):
        ref.sample([0.0, 2.0, 1.0])
    with pytest.raises(InputError, match="finite"):
        ref.sample([0.0, np.nan])
    with pytest.raises(InputError, match="finite"):
        ref.joint(np.inf)
