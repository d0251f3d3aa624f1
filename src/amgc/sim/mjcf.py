"""Our robot model as an MJCF document (MuJoCo's XML), for the MuJoCo plant.

The mapping, body by body (``n`` nested ``<body>`` elements, body ``i`` inside body ``i-1``):

- ``<body pos quat>`` = ``T_{i-1,i}(0)`` (``BodyModule.T_parent_body_zero``), the pose of our
  body frame ``i`` at ``q = 0`` in the parent body frame. MuJoCo quaternions are ordered
  ``(w, x, y, z)``.
- Revolute screw ``xi = (a, v)`` (``v = -a x r``): ``<joint type="hinge" axis="a" pos="r">``
  with ``r = a x v`` the point on the axis closest to the body origin (MuJoCo rotates the
  body about the axis through the joint's ``pos``, given in the body frame, which is exactly
  ``exp(xi^ q) = Tr(r) Rot(a, q) Tr(-r)``). Prismatic ``xi = (0, a)``:
  ``<joint type="slide" axis="a">``.
- ``<inertial pos="c" mass="m" fullinertia="Ixx Iyy Izz Ixy Ixz Iyz">`` with ``c`` the COM
  and ``I_c = I_O - m (|c|^2 1 - c c^T)`` the rotational inertia about the COM in body axes
  (Steiner, inverted). MuJoCo diagonalises it at compile time into ``body_ipos``,
  ``body_iquat``, ``body_inertia``; with ``balanceinertia="false"``, ``boundmass="0"`` and
  ``boundinertia="0"`` it is not altered otherwise.
- Each joint carries ``armature`` (= ``JointModule.armature``) and ``damping``; there are no
  joint limits, no geoms, no actuators (torques enter through ``qfrc_applied``), contacts are
  disabled, and the energy flag is enabled (``data.energy = (potential, kinetic)``).
- A ``<site name="tip">`` at ``T_last_tip`` on the last body.

Numbers are written with ``repr`` (shortest round-trip decimal), so the compiled model holds
the same doubles as ours.
"""

from __future__ import annotations

from xml.sax.saxutils import quoteattr

import numpy as np

from amgc._validation import as_array, positive_scalar
from amgc.errors import InputError, UnknownNameError
from amgc.lie.so3 import hat3
from amgc.model.robot import Robot

#: MuJoCo's integrator names (MJCF ``<option integrator>``).
INTEGRATORS = ("Euler", "RK4", "implicit", "implicitfast")


def per_joint(name: str, value, n: int) -> np.ndarray:
    """``value`` (scalar or (n,)) as a finite, non-negative (n,) float array, else :class:`InputError`."""
    if np.ndim(value) == 0:
        arr = np.full(n, float(as_array(name, value, ())))
    else:
        arr = as_array(name, value, (n,)).copy()
    if np.any(arr < 0.0):
        raise InputError(f"{name}: expected non-negative values, got {arr.tolist()}")
    return arr


def _num(x: float) -> str:
    x = float(x)
    return "0" if x == 0.0 else repr(x)


def _vec(v) -> str:
    return " ".join(_num(x) for x in np.asarray(v, dtype=float).ravel())


def quat_wxyz(R: np.ndarray) -> np.ndarray:
    """Unit quaternion ``(w, x, y, z)`` of a rotation matrix ``R`` (3, 3), ``w >= 0``.

    Shepperd's method (branch on the largest of ``w^2, x^2, y^2, z^2``; numerically stable).
    """
    R = np.asarray(R, dtype=float)
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    cands = np.array([tr, R[0, 0], R[1, 1], R[2, 2]])
    k = int(np.argmax(cands))
    if k == 0:
        s = 2.0 * np.sqrt(max(1.0 + tr, 0.0))
        q = np.array([0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s])
    elif k == 1:
        s = 2.0 * np.sqrt(max(1.0 + R[0, 0] - R[1, 1] - R[2, 2], 0.0))
        q = np.array([(R[2, 1] - R[1, 2]) / s, 0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s])
    elif k == 2:
        s = 2.0 * np.sqrt(max(1.0 - R[0, 0] + R[1, 1] - R[2, 2], 0.0))
        q = np.array([(R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s])
    else:
        s = 2.0 * np.sqrt(max(1.0 - R[0, 0] - R[1, 1] + R[2, 2], 0.0))
        q = np.array([(R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s])
    q /= np.linalg.norm(q)
    return -q if q[0] < 0.0 else q


def inertia_about_com(spatial_inertia: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """``(m, c, I_c)`` of a spatial inertia ``M`` (6, 6) about the body origin, ``(omega, v)``.

    ``M = [[I_O, m c^], [(m c^)^T, m 1]]``; ``I_c = I_O - m c^T c^ = I_O - m (|c|^2 1 - c c^T)``
    (3, 3) in body axes [kg m^2]; ``c`` (3,) [m]; ``m`` [kg].
    """
    M = as_array("spatial_inertia", spatial_inertia, (6, 6))
    m = float(np.trace(M[3:, 3:])) / 3.0
    H = 0.5 * (M[:3, 3:] - M[3:, :3])  # hat(m c)
    c = np.array([H[2, 1], H[0, 2], H[1, 0]]) / m
    C = hat3(c)
    I_O = 0.5 * (M[:3, :3] + M[:3, :3].T)
    I_c = I_O - m * (C.T @ C)
    return m, c, 0.5 * (I_c + I_c.T)


def robot_to_mjcf(
    robot: Robot,
    *,
    timestep: float = 1e-3,
    damping: np.ndarray | float = 0.0,
    integrator: str = "RK4",
    contact=None,
) -> str:
    """MJCF text (str) of ``robot``: one nested body per link, one hinge/slide joint each.

    Parameters
    ----------
    robot : the model to write.
    timestep : MuJoCo's ``opt.timestep`` [s] (the plant overwrites it with ``dt / substeps``).
    damping : joint damping [N m s/rad or N s/m], scalar or (n,); MuJoCo's passive force
        ``-damping * qvel``.
    integrator : one of ``'Euler'``, ``'RK4'``, ``'implicit'``, ``'implicitfast'``.
    contact : a :class:`~amgc.sim.contact.ContactSurface`, or ``None`` (default: free space,
        contacts disabled, the document unchanged). Given, contacts are enabled with the
        elliptic friction cone, the plate geom goes into the world body, the tip sphere onto
        the last body and one ``<pair>`` between them (:func:`amgc.sim.contact.mjcf_contact_elements`).
    """
    n = robot.dof
    h = positive_scalar("timestep", timestep)
    d = per_joint("damping", damping, n)
    if integrator not in INTEGRATORS:
        raise UnknownNameError(f"integrator: expected one of {list(INTEGRATORS)}, got {integrator!r}")
    g = robot.gravity
    if contact is not None:  # issue 16: the environment at the tip port
        from amgc.sim.contact import mjcf_contact_elements

        plate, tip_geom, pair = mjcf_contact_elements(contact)
    lines = [
        f"<mujoco model={quoteattr(robot.name)}>",
        '  <compiler angle="radian" inertiafromgeom="false" balanceinertia="false"'
        ' boundmass="0" boundinertia="0" autolimits="false"/>',
        f'  <option timestep="{_num(h)}" integrator="{integrator}" gravity="{_vec(g)}">',
        '    <flag contact="disable" energy="enable"/>',
        "  </option>",
        "  <worldbody>",
    ]
    if contact is not None:
        lines[2] = lines[2][:-1] + ' cone="elliptic">'
        lines[3] = '    <flag energy="enable"/>'
        lines.append(f"    {plate}")
    indent = "    "
    for i, (body, joint) in enumerate(zip(robot.bodies, robot.joints)):
        T0 = body.T_parent_body_zero
        xi = body.screw
        m, c, I = inertia_about_com(body.spatial_inertia)
        lines.append(
            f"{indent}<body name={quoteattr(body.name)} pos=\"{_vec(T0[:3, 3])}\""
            f" quat=\"{_vec(quat_wxyz(T0[:3, :3]))}\">"
        )
        inner = indent + "  "
        common = f'limited="false" armature="{_num(joint.armature)}" damping="{_num(d[i])}"'
        if joint.kind == "revolute":
            a = xi[:3]
            r = np.cross(a, xi[3:])
            lines.append(
                f"{inner}<joint name={quoteattr(joint.name)} type=\"hinge\" axis=\"{_vec(a)}\""
                f" pos=\"{_vec(r)}\" {common}/>"
            )
        else:
            lines.append(
                f"{inner}<joint name={quoteattr(joint.name)} type=\"slide\""
                f" axis=\"{_vec(xi[3:])}\" {common}/>"
            )
        full = (I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2])
        lines.append(
            f'{inner}<inertial pos="{_vec(c)}" mass="{_num(m)}" fullinertia="{_vec(full)}"/>'
        )
        if i == n - 1:
            T = robot.T_last_tip
            lines.append(
                f'{inner}<site name="tip" pos="{_vec(T[:3, 3])}"'
                f' quat="{_vec(quat_wxyz(T[:3, :3]))}"/>'
            )
            if contact is not None:
                lines.append(inner + tip_geom.replace("POS", _vec(T[:3, 3])))
        indent = inner
    for _ in range(n):
        indent = indent[:-2]
        lines.append(f"{indent}</body>")
    lines += ["  </worldbody>"] + ([pair] if contact is not None else []) + ["</mujoco>", ""]
    return "\n".join(lines)
