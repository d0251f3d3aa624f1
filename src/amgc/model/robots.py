"""Ready-made robots: the benchmark heavy-duty 4R (docs/BENCHMARK.md §3) and random serial chains.

The heavy-duty 4R's parameters are not published with the paper; this is the project's
benchmark model, consistent with the paper's figures (total mass 9350 kg, reach 7 m). The
world frame has **z pointing down**: gravity is ``+9.81 m/s^2`` along ``+z``.
"""

from __future__ import annotations

import numpy as np

from amgc._validation import positive_scalar
from amgc.lie import se3
from amgc.lie.pseudo_inertia import spatial_inertia
from amgc.lie.so3 import exp_so3
from amgc.model.modules import BodyModule, JointModule
from amgc.model.robot import Robot

#: docs/BENCHMARK.md §3 check configuration, deg.
HEAVY4R_CHECK_Q_DEG = (-10.0, 70.0, -90.0, -70.0)


def _translate(x: float, y: float = 0.0, z: float = 0.0) -> np.ndarray:
    return se3.make_pose(np.eye(3), np.array([x, y, z]))


def _cylinder_x(mass: float, radius: float, length: float) -> np.ndarray:
    """Inertia about the COM of a solid cylinder along x [kg m^2]."""
    ixx = mass * radius**2 / 2.0
    iyy = mass * (3.0 * radius**2 + length**2) / 12.0
    return np.diag([ixx, iyy, iyy])


def heavy_duty_4r(density_scale: float = 1.0, armature: float = 0.0) -> Robot:
    """The benchmark redundant heavy-duty 4R of docs/BENCHMARK.md §3 (slew, boom, arm, tool; world z down).

    ``density_scale`` scales every link's density (mass, first and second moments together),
    as in the paper's adaptive study (0.9 and 1.1). ``armature`` is each joint's motor
    inertia ``I_m`` [kg m^2] (0 in the paper's study).
    """
    s = positive_scalar("density_scale", density_scale)
    z_axis = np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
    y_axis = np.array([0.0, 1.0, 0.0, 0.0, 0.0, 0.0])
    table = [
        # name, screw, T_{i-1,i}(0), mass, com, inertia about com
        ("slew_house", z_axis, np.eye(4), 3500.0, (0.10, 0.0, 0.60), np.diag([1750.0, 1750.0, 1050.0])),
        ("boom", y_axis, _translate(1.00), 2800.0, (1.375, 0.0, 0.0), _cylinder_x(2800.0, 0.25, 2.75)),
        ("arm", y_axis, _translate(2.75), 2000.0, (1.625, 0.0, 0.0), _cylinder_x(2000.0, 0.25, 3.25)),
        ("tool", y_axis, _translate(3.25), 1050.0, (0.25, 0.0, 0.0), _cylinder_x(1050.0, 0.25, 0.50)),
    ]
    bodies = tuple(
        BodyModule(name, T0, xi, s * spatial_inertia(m, np.array(c), I))
        for name, xi, T0, m, c, I in table
    )
    joints = tuple(JointModule(f"joint{i + 1}", "revolute", armature=armature) for i in range(4))
    return Robot(
        bodies=bodies,
        joints=joints,
        T_last_tip=_translate(0.50),
        gravity=np.array([0.0, 0.0, 9.81]),
        name="heavy_duty_4r" + ("" if s == 1.0 else f" (density x{s:g})"),
    )


def random_chain(
    dof: int,
    seed: int = 0,
    *,
    prismatic_fraction: float = 0.3,
    armature: bool = True,
    gravity: np.ndarray | None = None,
) -> Robot:
    """A random serial chain: revolute joints about axes through random points (screws
    ``(a, -a x r)``), prismatic joints along random directions, random link placements and
    physically consistent random inertias, optional random armature. For tests and studies.
    """
    if int(dof) != dof or dof < 1:
        raise ValueError(f"dof: expected a positive integer, got {dof!r}")
    rng = np.random.default_rng(seed)
    bodies, joints = [], []
    for i in range(int(dof)):
        a = rng.normal(size=3)
        a /= np.linalg.norm(a)
        if rng.uniform() < prismatic_fraction and i > 0:
            xi, kind = np.concatenate([np.zeros(3), a]), "prismatic"
        else:
            r = rng.normal(scale=0.2, size=3)
            xi, kind = np.concatenate([a, -np.cross(a, r)]), "revolute"
        T0 = se3.exp(np.concatenate([rng.normal(scale=0.8, size=3), rng.normal(scale=0.4, size=3)]))
        mass = rng.uniform(0.5, 5.0)
        com = rng.normal(scale=0.15, size=3)
        # Principal moments satisfying the triangle inequalities, random principal axes.
        d = rng.uniform(0.2, 1.0, size=3) * mass * 0.05
        d[2] = rng.uniform(abs(d[0] - d[1]) + 1e-3 * mass, d[0] + d[1])
        Rp = exp_so3(rng.normal(size=3))
        bodies.append(BodyModule(f"link{i + 1}", T0, xi, spatial_inertia(mass, com, Rp @ np.diag(d) @ Rp.T)))
        joints.append(JointModule(f"joint{i + 1}", kind, armature=rng.uniform(0.0, 0.2) if armature else 0.0))
    T_tip = se3.exp(rng.normal(scale=0.3, size=6))
    g = np.array([0.0, 0.0, -9.81]) if gravity is None else np.asarray(gravity, dtype=float)
    return Robot(tuple(bodies), tuple(joints), T_last_tip=T_tip, gravity=g, name=f"random_chain_{dof}_{seed}")


# ============================================================================================
# Arms of example-robot-data, by name (the ``test`` extra installs it)
# ============================================================================================

#: name -> (URDF path under example-robot-data's ``robots/`` folder, tip link). Panda's and
#: SO-101's gripper joints are locked (off the chain to the tip).
EXAMPLE_ROBOTS: dict[str, tuple[str, str]] = {
    "panda": ("panda_description/urdf/panda.urdf", "panda_link8"),
    "ur3": ("ur_description/urdf/ur3_robot.urdf", "tool0"),
    "ur5": ("ur_description/urdf/ur5_robot.urdf", "tool0"),
    "ur10": ("ur_description/urdf/ur10_robot.urdf", "tool0"),
    "kinova": ("kinova_description/robots/kinova.urdf", "j2s6s200_end_effector"),
    "xarm7": ("xarm_description/urdf/xarm7.urdf", "link_eef"),
    "z1": ("z1_description/urdf/z1.urdf", "gripperStator"),
    "so101": ("so_arm_description/urdf/so101.urdf", "gripper_frame_link"),
}

#: Built-in robots that need no files.
BUILTIN_ROBOTS = ("heavy4r",)


def example_robot_data_dir():
    """The ``robots/`` folder of the installed example-robot-data (a
    :class:`pathlib.Path`), or :class:`~amgc.errors.UnknownNameError` naming the test extra."""
    import site
    import sys
    from pathlib import Path

    from amgc.errors import UnknownNameError

    rel = Path("cmeel.prefix/share/example-robot-data/robots")
    roots = [*site.getsitepackages(), site.getusersitepackages(), *sys.path]
    for root in roots:
        if root and (Path(root) / rel).is_dir():
            return Path(root) / rel
    raise UnknownNameError(
        "robot: the named arms come from example-robot-data, which is not installed; install"
        " amgc's test extra (python -m pip install 'amgc[test]', or pip install example-robot-data)"
        " or give a URDF/MJCF file (Robot.from_urdf / --urdf, Robot.from_mjcf / --mjcf)")


def load(name: str, **kwargs) -> Robot:
    """A robot by name: ``"heavy4r"`` (the benchmark, :func:`heavy_duty_4r`; ``kwargs`` go to
    it) or an arm of example-robot-data (:data:`EXAMPLE_ROBOTS`: panda, ur3, ur5, ur10, kinova,
    xarm7, z1, so101; ``kwargs`` go to :meth:`Robot.from_urdf`, e.g. ``armature``)."""
    from amgc.errors import UnknownNameError

    key = str(name).lower().replace("-", "_")
    if key in ("heavy4r", "heavy_duty_4r"):
        return heavy_duty_4r(**kwargs)
    if key not in EXAMPLE_ROBOTS:
        raise UnknownNameError(f"robot: expected one of {[*BUILTIN_ROBOTS, *EXAMPLE_ROBOTS]}, got {name!r}")
    rel, tip = EXAMPLE_ROBOTS[key]
    path = example_robot_data_dir() / rel
    kwargs.setdefault("name", key)
    import warnings

    with warnings.catch_warnings():  # the locked grippers are part of the catalogue entry
        warnings.simplefilter("ignore", UserWarning)
        return Robot.from_urdf(path, tip, **kwargs)
