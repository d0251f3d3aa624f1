"""The packed robot constants ``C``: a named, public description of the buffer every kernel
reads the robot from (pure numpy; no numba needed).

The robot's constants travel to the kernels as ONE C-contiguous ``(n + 1, NCOL)`` float64
array (numba's dispatcher costs ~60 ns per array argument and a reshape inside a kernel
~20 ns, so neither separate arrays nor views of a flat buffer):

- row ``i < n``: ``T_{i-1,i}(0)`` (4x4, row-major) | ``xi_i`` (6) | ``M_i`` (6x6, row-major)
  | ``I_m,i`` | the joint's exponential precomputed (:func:`amgc.compiled.spatial.screw_exp`):
  ``omega_i = |w_i|`` (0 for a prismatic joint), the top three rows of ``E1 = T0 xi^ / omega``
  and ``E2 = T0 xi^2 / omega^2`` (12 each; prismatic: ``E1 = T0 xi^``, ``E2 = 0``) | the
  joint's axis ``k`` when ``xi_i = (e_k, 0)``, else ``-1`` (:func:`screw_axis`) | ``k`` again when
  moreover ``T_{i-1,i}(0)`` does not rotate, else ``-1`` (:func:`rotation_axis`);
- row ``n``: ``T_last_tip`` (4x4) | ``A_0 = (0, -g)`` (6) | zeros (6, the base acceleration
  without gravity) | unused.

Controllers append their own columns after :data:`NCOL` (:mod:`amgc.compiled.mgc`) or rows
after ``n`` (:mod:`amgc.compiled.benchmarks`).

The workspace of the robot passes, :class:`amgc.model.robot.RobotData`, is the opposite case:
fifteen arrays, most of which a pass writes. Their dispatch would cost more than the pass
itself (~1.6 us of a 2.6 us RNEA on four joints), so they are views of ONE flat buffer
(:data:`ROBOT_DATA_FIELDS`, :func:`robot_data_layout`) that a kernel carves again
(:func:`amgc.compiled.dynamics.kinematics_views`, ``motion_views``, ``mass_views``).
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np

#: Column of each field: ``C[i, T0 + 4 r + c] = T_{i-1,i}(0)[r, c]``, ``C[i, XI + k] = xi_i[k]``,
#: ``C[i, MI + 6 r + c] = M_i[r, c]``, ``C[i, IM] = I_m,i``; in row ``n``:
#: ``C[n, TIP + 4 r + c] = T_last_tip[r, c]``, ``C[n, A0 + k] = A_0[k]``, ``C[n, Z6 + k] = 0``.
#: ``C[i, OMEGA] = omega_i``, ``C[i, E1 + 4 r + c] = E1_i[r, c]``, ``C[i, E2 + 4 r + c] = E2_i[r, c]``
#: (``r < 3``), ``C[i, AXIS] = k`` if ``xi_i = (e_k, 0)`` else ``-1``, ``C[i, ROT] = k`` if moreover
#: ``T_{i-1,i}(0)`` does not rotate, else ``-1``.
RobotColumns = namedtuple("RobotColumns", "T0 XI MI IM NCOL TIP A0 Z6 OMEGA E1 E2 AXIS ROT")
ROBOT_COLUMNS = RobotColumns(T0=0, XI=16, MI=22, IM=58, NCOL=86, TIP=0, A0=16, Z6=22, OMEGA=59, E1=60, E2=72,
                             AXIS=84, ROT=85)

T0, XI, MI, IM, NCOL, TIP, A0, Z6, OMEGA, E1, E2, AXIS, ROT = ROBOT_COLUMNS

#: Bits of the ``flags`` argument of the robot-pass kernels (an integer: numba dispatches a
#: bool argument ~50 ns slower): :data:`WITH_GRAVITY` the base acceleration is ``A_0``
#: (else zero); :data:`BOUNDED` the kernel refuses inputs beyond the magnitude screen of the
#: public dynamics (status ``OUT_OF_RANGE``).
WITH_GRAVITY = 1
BOUNDED = 2


def pass_flags(gravity, bounded) -> int:
    """The ``flags`` argument of the robot-pass kernels: :data:`WITH_GRAVITY` if ``gravity``,
    :data:`BOUNDED` if ``bounded``."""
    return (WITH_GRAVITY if gravity else 0) | (BOUNDED if bounded else 0)


def pack_constants(robot) -> np.ndarray:
    """The ``(n + 1, NCOL)`` constants array ``C`` of ``robot`` (layout above)."""
    n = robot.dof
    C = np.zeros((n + 1, NCOL))
    for i, body in enumerate(robot.bodies):
        C[i, T0:T0 + 16] = np.asarray(body.T_parent_body_zero, dtype=float).ravel()
        C[i, XI:XI + 6] = robot.screws[i]
        C[i, MI:MI + 36] = robot.spatial_inertias[i].ravel()
        C[i, IM] = robot.armature[i]
        C[i, OMEGA:E2 + 12] = exponential_columns(body.T_parent_body_zero, robot.screws[i])
        C[i, AXIS] = screw_axis(robot.screws[i])
        C[i, ROT] = rotation_axis(body.T_parent_body_zero, robot.screws[i])
    C[n, AXIS] = C[n, ROT] = -1.0  # (row n is no joint)
    C[n, TIP:TIP + 16] = np.asarray(robot.T_last_tip, dtype=float).ravel()
    C[n, A0:A0 + 6] = robot.base_acceleration
    return C


def screw_axis(screw) -> float:
    """``k`` (0, 1 or 2) if the joint screw is exactly the unit rotation ``(e_k, 0)`` about its
    body's ``k``-th axis (every joint of the benchmark 4R and the Panda), else ``-1``: the passes
    then read ``xi^T F`` as ``F[k]`` and ``M xi`` as the ``k``-th column of ``M``
    (:func:`amgc.compiled.dynamics.joint_dot`, ``inertia_column``), the numbers the general
    products give for finite operands, up to the sign of a zero (``0 x = +-0``, ``y +- 0 = y``)."""
    screw = np.asarray(screw, dtype=float)
    for k in range(3):
        if np.array_equal(screw, np.eye(6)[k]):
            return float(k)
    return -1.0


def rotation_axis(T0_i, screw) -> float:
    """``k`` when the joint's screw is ``(e_k, 0)`` (:func:`screw_axis`) and its zero pose
    ``T0_i`` has no rotation (exactly ``1``), so that ``T_{i-1,i}(q)``'s rotation is the elementary
    rotation about ``e_k`` (every joint of the benchmark 4R), else ``-1``: the passes then apply it
    on its four entries (:func:`amgc.compiled.spatial.rotate`; its others are exactly ``0`` and
    ``1``), else on nine."""
    k = screw_axis(screw)
    return k if k >= 0 and np.array_equal(np.asarray(T0_i, dtype=float)[:3, :3], np.eye(3)) else -1.0


def exponential_columns(T0_i, screw) -> np.ndarray:
    """``(omega, E1[:3].ravel(), E2[:3].ravel())`` (25,) of a joint with zero-pitch screw ``xi =
    (w, v)`` (the joint screws the model accepts, :func:`amgc.model.modules.screw_kind`), so that
    ``T0 exp(xi^ q) = T0 + sin(omega q) E1 + (1 - cos(omega q)) E2`` (revolute, ``omega = |w|``:
    ``xi^3 = -omega^2 xi^`` [MLS §2.4]) or ``T0 + q E1`` (prismatic, ``omega = 0``)."""
    T0_i, screw = np.asarray(T0_i, dtype=float), np.asarray(screw, dtype=float)
    w, v = screw[:3], screw[3:]
    hat = np.zeros((4, 4))
    hat[:3, :3] = [[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]]
    hat[:3, 3] = v
    omega = float(np.linalg.norm(w))
    if omega > 0.0:
        E1, E2 = T0_i @ hat / omega, T0_i @ hat @ hat / (omega * omega)
    else:
        E1, E2 = T0_i @ hat, np.zeros((4, 4))
    return np.concatenate([[omega], E1[:3].ravel(), E2[:3].ravel()])


def work_size(n: int) -> int:
    """Length of the flat RK4 work buffer of ``rk4_step_kernel`` for ``n`` joints: ``T_local``
    16n, ``X`` 36n, ``T_world`` 16n, ``T_world_tip`` 16, ``V``/``A``/``F`` 18n, ``Ic`` 36n,
    ``H``/``L`` 2n^2, and eight (n,) vectors (bias, zero ddq, qs, vs, kq, kv, tau_total, acc)."""
    return 130 * n + 2 * n * n + 16


#: The fields of a :class:`~amgc.model.robot.RobotData` workspace in the order of its flat
#: buffer, with their shapes for ``n`` joints (``"n"`` stands for ``n``).
ROBOT_DATA_FIELDS = (
    ("q", ("n",)), ("dq", ("n",)), ("ddq", ("n",)),
    ("T_local", ("n", 4, 4)), ("X", ("n", 6, 6)), ("T_world", ("n", 4, 4)), ("T_world_tip", (4, 4)),
    ("V", ("n", 6)), ("A", ("n", 6)), ("F", ("n", 6)), ("tau", ("n",)),
    ("mass_matrix", ("n", "n")), ("composite", ("n", 6, 6)), ("ddq_out", ("n",)), ("cholesky", ("n", "n")),
)


def robot_data_layout(n: int) -> dict[str, tuple[int, tuple[int, ...]]]:
    """``{field: (offset, shape)}`` of the flat workspace buffer of an ``n``-joint robot, in
    :data:`ROBOT_DATA_FIELDS`'s order (the order the kernels of :mod:`amgc.compiled.dynamics` carve)."""
    layout, offset = {}, 0
    for name, dims in ROBOT_DATA_FIELDS:
        shape = tuple(n if d == "n" else d for d in dims)
        layout[name] = (offset, shape)
        offset += math.prod(shape)
    return layout


def robot_data_size(n: int) -> int:
    """Length of the flat workspace buffer of an ``n``-joint robot: ``2 n^2 + 127 n + 16``."""
    return 2 * n * n + 127 * n + 16
