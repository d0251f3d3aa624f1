"""Serial-chain models from URDF, parsed by Pinocchio (we do not parse URDF ourselves).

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
        raise URDFError(f"path: could not parse {str(path)!r}: expected a <robot> root element, got <{root.tag}>")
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


def robot_from_urdf(
    path: str | Path,
    tip: str,
    *,
    lock_branches: bool = True,
    armature: float | np.ndarray = 0.0,
    gravity: np.ndarray | None = None,
    name: str | None = None,
) -> Robot:
    """Build the serial chain from the URDF root to the link or frame ``tip``.

    Parameters
    ----------
    path : URDF file.
    tip : name of a link or frame; the tip frame of the model.
    lock_branches : lock moving joints off the root..tip path at neutral (default) or raise.
    armature : motor inertia per joint (scalar or (n,)) [kg m^2 or kg].
    gravity : (3,) world gravity; default Pinocchio's ``(0, 0, -9.81)``.
    """
    path = Path(path)
    if not path.is_file():
        raise URDFError(f"path: expected an existing URDF file, got {str(path)!r} (no such file)")
    mimics = mimic_joints(path)  # also: readable XML with a <robot> root, before Pinocchio's C++ parser
    try:
        model = pin.buildModelFromUrdf(str(path))
    except Exception as exc:  # Pinocchio raises plain RuntimeError/ValueError
        raise URDFError(f"path: Pinocchio could not parse {str(path)!r}: {exc}") from exc
    if not model.existFrame(tip):
        links = [f.name for f in model.frames if f.type == pin.FrameType.BODY]
        raise UnknownNameError(f"tip: expected a link or frame of {path.name}, got {tip!r}; links are {links}")
    tip_frame = model.frames[model.getFrameId(tip)]
    chain = _chain_to(model, tip_frame.parentJoint)
    off_chain = [j for j in range(1, model.njoints) if j not in chain and model.joints[j].nv > 0]
    if off_chain:
        names = [model.names[j] for j in off_chain]
        if not lock_branches:
            raise NotASerialChainError(
                f"path: the joints {names} of {path.name} are not on the root..{tip!r} chain;"
                " pass lock_branches=True to lock them at neutral"
            )
        warnings.warn(f"{path.name}: locking joints {names} (not on the chain to {tip!r}) at neutral", stacklevel=2)
        model = pin.buildReducedModel(model, off_chain, pin.neutral(model))
        tip_frame = model.frames[model.getFrameId(tip)]
        chain = _chain_to(model, tip_frame.parentJoint)
    if not chain:
        raise NotASerialChainError(f"tip: {tip!r} is fixed to the URDF root; the chain has no joints")
    _refuse_mimic_on_chain(path, mimics, [model.names[j] for j in chain])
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
    arm = np.broadcast_to(np.asarray(armature, dtype=float), (n,))
    bodies, joints = [], []
    for k, j in enumerate(chain):
        S = np.asarray(data.joints[j].S).reshape(6)
        screw = np.concatenate([S[3:], S[:3]])
        screw = screw / np.linalg.norm(screw)
        kind = "revolute" if model.joints[j].shortname() in _REVOLUTE else "prismatic"
        I = model.inertias[j]
        M = spatial_inertia(float(I.mass), np.array(I.lever), np.array(I.inertia))
        link_names = [f.name for f in model.frames if f.type == pin.FrameType.BODY and f.parentJoint == j]
        T0 = np.array(model.jointPlacements[j].homogeneous)
        bodies.append(BodyModule(link_names[0] if link_names else model.names[j], T0, screw, M))
        idx_q = model.joints[j].idx_q
        lims = (float(model.lowerPositionLimit[idx_q]), float(model.upperPositionLimit[idx_q]))
        if model.joints[j].nq != 1:
            lims = (-np.inf, np.inf)
        effort = float(model.effortLimit[model.joints[j].idx_v])
        joints.append(JointModule(model.names[j], kind, armature=float(arm[k]), position_limits=lims,
                                  effort_limit=effort if effort > 0 else np.inf))
    g = np.array(model.gravity.linear) if gravity is None else np.asarray(gravity, dtype=float)
    return Robot(
        bodies=tuple(bodies),
        joints=tuple(joints),
        T_last_tip=np.array(tip_frame.placement.homogeneous),
        gravity=g,
        name=name or f"{model.name or path.stem}:{tip}",
    )
