"""Serial-chain models from URDF, MJCF or a ``pinocchio.Model`` (we do not parse files ourselves:
Pinocchio's URDF and MJCF readers do).

Pinocchio already merges the links behind fixed joints into their parent body and records
them as frames. From its model we take the path of joints from the root to the tip frame:
body ``i``'s frame is Pinocchio's joint frame ``i``; ``T_{i-1,i}(0)`` is the joint placement;
the screw is the joint's motion subspace (axis through the joint origin); the inertia is the
joint's body inertia (fixed children included).

Moving joints off that path (e.g. Panda's fingers) make the model a tree. By default they are
locked at their neutral position (``pinocchio.buildReducedModel``, their inertia merged into
the chain) and listed in a warning; pass ``lock_branches=False`` to get
:class:`NotASerialChainError` instead.

Mimic joints (``<mimic joint="j1" .../>``: ``q_j2 = multiplier q_j1 + offset``) are a
constraint amgc's independent-joint chain cannot express: a mimic joint on the chain, or one
mimicking a chain joint, is refused with :class:`~amgc.errors.UnsupportedFeatureError` naming
both joints. Off the chain both are locked at neutral with the other branches (Panda's
fingers), which keeps the constraint.
"""

from __future__ import annotations

import warnings
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pinocchio as pin

from amgc.errors import (
    InputError,
    InputTypeError,
    NotASerialChainError,
    UnknownNameError,
    UnsupportedFeatureError,
    UnsupportedJointError,
    URDFError,
)
from amgc.lie.pseudo_inertia import spatial_inertia
from amgc.model.modules import BodyModule, JointModule
from amgc.model.robot import Robot

_REVOLUTE = {"JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned",
             "JointModelRUBX", "JointModelRUBY", "JointModelRUBZ", "JointModelRevoluteUnboundedUnaligned"}
_PRISMATIC = {"JointModelPX", "JointModelPY", "JointModelPZ", "JointModelPrismaticUnaligned"}


def _chain_to(model: pin.Model, joint_id: int) -> list[int]:
    chain = []
    while joint_id != 0:
        chain.append(joint_id)
        joint_id = model.parents[joint_id]
    return chain[::-1]


def mimic_joints(path: Path) -> dict[str, str]:
    """``{mimic joint: the joint it follows}`` declared in the URDF at ``path``."""
    try:
        root = ET.parse(path).getroot()
    except (ET.ParseError, OSError) as exc:
        raise URDFError(f"path: could not parse {str(path)!r}: not readable XML ({exc})") from exc
    if root.tag != "robot":
        hint = " (an MJCF file? use Robot.from_mjcf / --mjcf)" if root.tag == "mujoco" else ""
        raise URDFError(f"path: could not parse {str(path)!r}: expected a <robot> root element, got"
                        f" <{root.tag}>{hint}")
    out = {}
    for joint in root.iter("joint"):
        m = joint.find("mimic")
        if m is not None:
            out[joint.get("name", "?")] = m.get("joint", "?")
    return out


def _refuse_mimic_on_chain(path: Path, mimics: dict[str, str], chain_names: list[str]) -> None:
    on = set(chain_names)
    for j, leader in mimics.items():
        if j in on or leader in on:
            raise UnsupportedFeatureError(
                f"path: joint {j!r} of {path.name} mimics joint {leader!r} (a coupling constraint);"
                " amgc models independent joints only: remove the <mimic> tag or make the joint fixed")


def _parse(path: str | Path, kind: str, package_dirs=None) -> tuple[Path, pin.Model]:
    """Pinocchio's model of a URDF (``kind = "URDF"``) or MJCF (``"MJCF"``) file."""
    path = Path(path)
    if not path.is_file():
        raise URDFError(f"path: expected an existing {kind} file, got {str(path)!r} (no such file)")
    if package_dirs is not None:  # they locate meshes only, which the dynamics do not read
        dirs = [package_dirs] if isinstance(package_dirs, (str, Path)) else list(package_dirs)
        missing = [str(d) for d in dirs if not Path(d).is_dir()]
        if missing:
            raise URDFError(f"package_dirs: expected existing folders, got {missing} (no such folder)")
    try:
        model = pin.buildModelFromMJCF(str(path)) if kind == "MJCF" else pin.buildModelFromUrdf(str(path))
    except Exception as exc:  # Pinocchio raises plain RuntimeError/ValueError
        hint = ""
        if kind == "URDF" and path.suffix.lower() == ".xml":
            hint = " (an MJCF file? use Robot.from_mjcf / --mjcf)"
        raise URDFError(f"path: Pinocchio could not parse {str(path)!r} as {kind}: {exc}{hint}") from exc
    return path, model


def robot_from_urdf(
    path: str | Path,
    tip: str,
    *,
    package_dirs=None,
    lock_branches: bool = True,
    armature: float | np.ndarray | None = None,
    gravity: np.ndarray | None = None,
    name: str | None = None,
) -> Robot:
    """Build the serial chain from the URDF root to the link or frame ``tip``.

    Parameters
    ----------
    path : URDF file.
    tip : name of a link or frame; the tip frame of the model.
    package_dirs : folder(s) where ``package://`` URIs resolve (meshes only: the dynamics do
        not need them; accepted so that a user's call for Pinocchio works unchanged).
    lock_branches : lock moving joints off the root..tip path at neutral (default) or raise.
    armature : motor inertia per joint (scalar or (n,)) [kg m^2 or kg]; default 0.
    gravity : (3,) world gravity; default Pinocchio's ``(0, 0, -9.81)``.
    """
    given = Path(path)  # readable XML with a <robot> root, checked before Pinocchio's C++ parser
    mimics = mimic_joints(given) if given.is_file() else {}
    path, model = _parse(path, "URDF", package_dirs)
    robot = robot_from_pinocchio(model, tip, lock_branches=lock_branches, armature=armature, gravity=gravity,
                                 name=name or f"{model.name or path.stem}:{tip}", source=path.name)
    _refuse_mimic_on_chain(path, mimics, list(robot.joint_names))
    return robot


def robot_from_mjcf(
    path: str | Path,
    tip: str,
    *,
    lock_branches: bool = True,
    armature: float | np.ndarray | None = None,
    gravity: np.ndarray | None = None,
    name: str | None = None,
) -> Robot:
    """Build the serial chain from an MJCF file (MuJoCo's XML, e.g. MuJoCo Menagerie) to the
    body or site ``tip``, parsed by Pinocchio's MJCF reader. The joints' ``armature`` is kept
    unless ``armature`` is given; geoms, actuators and contacts are not part of the model (use
    the file as the MuJoCo plant for those: ``plant_model=``). Otherwise as
    :func:`robot_from_urdf`."""
    path, model = _parse(path, "MJCF")
    robot = robot_from_pinocchio(model, tip, lock_branches=lock_branches, armature=armature, gravity=gravity,
                                 name=name or f"{model.name or path.stem}:{tip}", source=path.name)
    limits = _mjcf_actuator_limits(path, robot.joint_names)
    if limits is None:
        return robot
    from dataclasses import replace

    joints = tuple(replace(j, effort_limit=float(min(j.effort_limit, lim))) for j, lim in zip(robot.joints, limits))
    return replace(robot, joints=joints)


def _mjcf_actuator_limits(path: Path, joint_names: list[str]) -> np.ndarray | None:
    """Per joint, the tightest torque limit of the MJCF's joint actuators [N m or N]: ``gear``
    times the largest ``|ctrlrange|`` of a control-limited motor, its ``forcerange`` when
    force-limited (inf where none). Pinocchio's reader keeps only ``actuatorfrcrange``; MuJoCo
    reads the rest. ``None`` when MuJoCo is not installed or cannot compile the file."""
    try:
        import mujoco

        m = mujoco.MjModel.from_xml_path(str(path))
    except (ImportError, ValueError):  # no MuJoCo, or a file only Pinocchio's reader accepts
        return None
    out = np.full(len(joint_names), np.inf)
    for a in range(m.nu):
        if int(m.actuator_trntype[a]) != int(mujoco.mjtTrn.mjTRN_JOINT):
            continue
        jname = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, int(m.actuator_trnid[a, 0]))
        if jname not in joint_names:
            continue
        gear = abs(float(m.actuator_gear[a, 0]))
        lim = np.inf
        if m.actuator_ctrllimited[a] and gear > 0 and float(m.actuator_gainprm[a, 0]) == 1.0 \
                and not np.any(m.actuator_biasprm[a, :3]):  # a plain motor: force = gear * ctrl
            lim = gear * float(np.abs(m.actuator_ctrlrange[a]).max())
        if m.actuator_forcelimited[a]:
            lim = min(lim, gear * float(np.abs(m.actuator_forcerange[a]).max()))
        i = joint_names.index(jname)
        out[i] = min(out[i], lim)
    return out


def robot_from_pinocchio(
    model: pin.Model,
    tip: str,
    *,
    lock_branches: bool = True,
    armature: float | np.ndarray | None = None,
    gravity: np.ndarray | None = None,
    name: str | None = None,
    source: str | None = None,
) -> Robot:
    """Build the serial chain of a ``pinocchio.Model`` from its root to the frame ``tip``.

    Body ``i``'s frame is Pinocchio's joint frame ``i``, ``T_{i-1,i}(0)`` the joint placement,
    the screw the joint's motion subspace, the inertia the joint's body inertia; the model's
    ``armature`` is kept unless ``armature`` is given; the effort and position limits are the
    model's. The model is not modified. ``source`` names the model in messages.
    """
    if not isinstance(model, pin.Model):
        raise InputTypeError(f"model: expected a pinocchio.Model, got {type(model).__name__}")
    source = source or (model.name or "the Pinocchio model")
    if not model.existFrame(tip):
        links = [f.name for f in model.frames if f.type == pin.FrameType.BODY]
        raise UnknownNameError(f"tip: expected a link or frame of {source}, got {tip!r}; links are {links}")
    tip_frame = model.frames[_frame_id(model, tip)]
    chain = _chain_to(model, tip_frame.parentJoint)
    off_chain = [j for j in range(1, model.njoints) if j not in chain and model.joints[j].nv > 0]
    if off_chain:
        names = [model.names[j] for j in off_chain]
        if not lock_branches:
            raise NotASerialChainError(
                f"path: the joints {names} of {source} are not on the root..{tip!r} chain;"
                " pass lock_branches=True to lock them at neutral"
            )
        warnings.warn(f"{source}: locking joints {names} (not on the chain to {tip!r}) at neutral",
                      stacklevel=_caller_stacklevel())
        model = pin.buildReducedModel(model, off_chain, pin.neutral(model))
        tip_frame = model.frames[_frame_id(model, tip)]
        chain = _chain_to(model, tip_frame.parentJoint)
    if not chain:
        raise NotASerialChainError(f"tip: {tip!r} is fixed to the root of {source}; the chain has no joints")
    for k, j in enumerate(chain):
        if model.parents[j] != (chain[k - 1] if k else 0):
            raise NotASerialChainError(f"path: joint {model.names[j]!r} does not continue the chain")
        kind = model.joints[j].shortname()
        if kind not in _REVOLUTE | _PRISMATIC:
            raise UnsupportedJointError(
                f"path: joint {model.names[j]!r} has Pinocchio type {kind}; expected revolute,"
                " continuous, prismatic or fixed joints"
            )
    data = model.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))
    n = len(chain)
    if armature is None:
        arm = np.array([float(model.armature[model.joints[j].idx_v]) for j in chain])
    else:
        arm = np.broadcast_to(np.asarray(armature, dtype=float), (n,))
    bodies, joints = [], []
    for k, j in enumerate(chain):
        S = np.asarray(data.joints[j].S).reshape(6)
        screw = np.concatenate([S[3:], S[:3]])
        screw = screw / np.linalg.norm(screw)
        kind = "revolute" if model.joints[j].shortname() in _REVOLUTE else "prismatic"
        I = model.inertias[j]
        link_names = [f.name for f in model.frames if f.type == pin.FrameType.BODY and f.parentJoint == j]
        body_name = link_names[0] if link_names else model.names[j]
        try:
            M = spatial_inertia(float(I.mass), np.array(I.lever), np.array(I.inertia))
        except InputError as exc:
            raise type(exc)(f"link {body_name!r} of {source} (moved by joint {model.names[j]!r}): {exc}") from exc
        T0 = np.array(model.jointPlacements[j].homogeneous)
        bodies.append(BodyModule(body_name, T0, screw, M))
        idx_q = model.joints[j].idx_q
        lims = (float(model.lowerPositionLimit[idx_q]), float(model.upperPositionLimit[idx_q]))
        if model.joints[j].nq != 1 or not lims[0] < lims[1]:
            lims = (-np.inf, np.inf)
        effort = float(model.effortLimit[model.joints[j].idx_v])
        joints.append(JointModule(model.names[j], kind, armature=float(arm[k]), position_limits=lims,
                                  effort_limit=effort if 0 < effort < 1e30 else np.inf))
    g = np.array(model.gravity.linear) if gravity is None else np.asarray(gravity, dtype=float)
    return Robot(
        bodies=tuple(bodies),
        joints=tuple(joints),
        T_last_tip=np.array(tip_frame.placement.homogeneous),
        gravity=g,
        name=name or f"{model.name or 'pinocchio'}:{tip}",
    )


def _frame_id(model: pin.Model, name: str) -> int:
    """Index of the frame ``name``; a body (link) frame when several frames share the name (a
    URDF link and its fixed joint, say)."""
    ids = [i for i, f in enumerate(model.frames) if f.name == name]
    bodies = [i for i in ids if model.frames[i].type == pin.FrameType.BODY]
    return (bodies or ids)[0]


def _caller_stacklevel() -> int:
    """``stacklevel`` for a warning so that it points at the first frame outside amgc."""
    import sys

    frame, level = sys._getframe(1), 1
    while frame is not None and frame.f_globals.get("__name__", "").startswith("amgc"):
        frame, level = frame.f_back, level + 1
    return level


#: Public name of :func:`_caller_stacklevel` (used by amgc.sim.plants' warnings).
caller_stacklevel = _caller_stacklevel
