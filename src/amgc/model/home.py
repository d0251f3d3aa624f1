"""Default home configuration of any serial arm, and the robot's characteristic scales.

A home is where a default reference starts and where the robot-scaled default gains
(:mod:`amgc.control.defaults`) evaluate the arm's inertia. It must be well conditioned (far
from singularities) and inside the joint limits with a margin. :func:`default_home` finds it
deterministically by maximising the log-manipulability of the tip task (the full tip twist for
arms with 6 or more joints, the tip's linear velocity for fewer; linear rows divided by the
reach so that the measure has no units) inside the joint limits shrunk by a margin, with a
penalty on static torques above half of the effort limits and a weak pull to the middle of
the box (it fixes the joints manipulability ignores, such as the base yaw). The search is a fixed-seed sample
of the box followed by bounded quasi-Newton refinement of the best samples (scipy), so the
same robot always gets the same home.

The benchmark 4R of docs/BENCHMARK.md keeps its historical home (zeros: it has no limits) so
every existing result with it is unchanged.
"""

from __future__ import annotations

import functools

import numpy as np

from amgc.model.robot import Robot

#: Fraction of each finite joint range kept free at both ends of the home search.
LIMIT_MARGIN = 0.1


def reach(robot: Robot) -> float:
    """Length scale of the chain [m]: the sum of the link offsets ``|p(T_{i-1,i}(0))|`` and the
    tip offset (an upper bound of the distance from the first joint to the tip), at least 1 mm.
    Cached on the (immutable) robot."""
    cached = robot.__dict__.get("_reach")
    if cached is not None:
        return cached
    lengths = [np.linalg.norm(b.T_parent_body_zero[:3, 3]) for b in robot.bodies[1:]]
    lengths.append(np.linalg.norm(robot.T_last_tip[:3, 3]))
    # revolute axes through points off the frame origin lengthen the lever arms too
    lengths += [np.linalg.norm(np.cross(b.screw[:3], b.screw[3:])) for b in robot.bodies]
    value = max(float(np.sum(lengths)), 1e-3)
    object.__setattr__(robot, "_reach", value)
    return value


def is_benchmark_4r(robot: Robot) -> bool:
    """Whether ``robot`` has the kinematics and gravity of the benchmark heavy-duty 4R (any link
    densities, any base pose): such a robot keeps the paper's gains and its historical defaults.
    Cached on the (immutable) robot."""
    cached = robot.__dict__.get("_is_benchmark_4r")
    if cached is not None:
        return cached
    value = robot.dof == 4 and _same_kinematics_and_gravity(robot, _benchmark_4r())
    object.__setattr__(robot, "_is_benchmark_4r", value)
    return value


@functools.lru_cache(maxsize=1)
def _benchmark_4r() -> Robot:
    from amgc.model.robots import heavy_duty_4r

    return heavy_duty_4r()


def _same_kinematics_and_gravity(robot: Robot, ref: Robot) -> bool:
    """Whether ``robot`` and ``ref`` (of the same dof) have the same joint screws, placements
    (but the first: the base pose), tip offset and gravity in the first body's frame."""
    R0 = robot.bodies[0].T_parent_body_zero[:3, :3]
    same = np.allclose(robot.T_last_tip, ref.T_last_tip) and np.allclose(R0.T @ robot.gravity, ref.gravity)
    for k, (b, rb) in enumerate(zip(robot.bodies, ref.bodies)):
        same = same and np.allclose(b.screw, rb.screw)
        if k:  # the first placement is the base pose
            same = same and np.allclose(b.T_parent_body_zero, rb.T_parent_body_zero)
    return bool(same)


def task_rows(robot: Robot) -> slice:
    """Rows of the tip body Jacobian ``(omega, v)`` a default reference controls: all six for
    arms with 6 or more joints, the linear velocity (rows 3..5) otherwise."""
    return slice(0, 6) if robot.dof >= 6 else slice(3, 6)


def search_box(robot: Robot, margin: float = LIMIT_MARGIN) -> tuple[np.ndarray, np.ndarray]:
    """Bounds (n,), (n,) of the home search: finite limits shrunk by ``margin`` of their range
    at both ends; unlimited revolute joints in ``[-pi, pi]``, unlimited prismatic joints in
    ``[-0.1, 0.1] reach``."""
    n = robot.dof
    lo, hi = np.empty(n), np.empty(n)
    ell = reach(robot)
    for i, j in enumerate(robot.joints):
        a, b = j.position_limits
        if np.isfinite(a) and np.isfinite(b) and b > a:
            d = margin * (b - a)
            lo[i], hi[i] = a + d, b - d
        else:
            w = np.pi if j.kind == "revolute" else 0.1 * ell
            lo[i] = a if np.isfinite(a) else (b - 2 * w if np.isfinite(b) else -w)
            hi[i] = b if np.isfinite(b) else lo[i] + 2 * w
    return lo, hi


def conditioning(robot: Robot, q: np.ndarray, data=None) -> float:
    """Log-manipulability of the default task at ``q``: ``sum_k log sigma_k`` of the task rows of
    the tip body Jacobian, linear rows divided by :func:`reach` (dimensionless)."""
    J = robot.body_jacobian(q, data)
    J[3:] *= 1.0 / reach(robot)
    s = np.linalg.svd(J[task_rows(robot)], compute_uv=False)
    return float(np.sum(np.log(np.maximum(s, 1e-300))))


def _objective(robot: Robot, q: np.ndarray, data, effort: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> float:
    # a weak pull to the middle of the box picks the joints manipulability ignores (base yaw)
    value = conditioning(robot, q, data) - 0.1 * float(np.sum(((q - 0.5 * (lo + hi)) / (hi - lo)) ** 2))
    if np.any(np.isfinite(effort)):
        G = robot.gravity_torques(q, data)
        ratio = np.where(np.isfinite(effort), np.abs(G) / effort, 0.0)
        value -= 100.0 * float(np.sum(np.maximum(ratio - 0.5, 0.0) ** 2))
    return value


def default_home(robot: Robot, *, margin: float = LIMIT_MARGIN, samples: int = 256, seed: int = 0) -> np.ndarray:
    """A well-conditioned home (n,) [rad or m] inside the joint limits (module docstring), from
    which the robot's default reference (:func:`amgc.sim.references.default_reference_name`,
    one period) stays clear of singularities and joint limits: candidates are tried best
    first until one passes. Deterministic for a given robot, ``margin``, ``samples`` and
    ``seed``; cached on the (immutable) robot for the default arguments. The benchmark 4R
    (:func:`is_benchmark_4r`) keeps its historical home, the middle of its (infinite) limits:
    zeros."""
    if is_benchmark_4r(robot):
        return np.zeros(robot.dof)
    defaults = (margin, samples, seed) == (LIMIT_MARGIN, 256, 0)
    cached = robot.__dict__.get("_home") if defaults else None
    if cached is not None:
        return cached.copy()
    from scipy.optimize import minimize

    lo, hi = search_box(robot, margin)
    data = robot.create_data()
    effort = np.array([j.effort_limit for j in robot.joints], dtype=float)
    rng = np.random.default_rng(seed)
    mid = 0.5 * (lo + hi)
    candidates = np.vstack([mid, lo + (hi - lo) * rng.uniform(size=(samples, robot.dof))])
    scores = np.array([_objective(robot, q, data, effort, lo, hi) for q in candidates])
    order = np.argsort(-scores)
    refined = []
    for k in order[:3]:
        res = minimize(lambda q: -_objective(robot, q, data, effort, lo, hi), candidates[k], method="L-BFGS-B",
                       bounds=list(zip(lo, hi)), options={"maxiter": 60})
        q = np.clip(res.x, lo, hi) if np.all(np.isfinite(res.x)) else candidates[k]
        refined.append((-float(res.fun) if np.all(np.isfinite(res.x)) else scores[k], q))
    refined.sort(key=lambda item: -item[0])
    tried = [q for _, q in refined] + [candidates[k] for k in order[3:12]]
    home = next((q for q in tried if _reference_ok(robot, q)), tried[0])
    home = np.asarray(home, dtype=float)
    if defaults:
        object.__setattr__(robot, "_home", home.copy())
    return home


def _reference_ok(robot: Robot, q_home: np.ndarray) -> bool:
    """Whether the robot's default reference from ``q_home`` is executable over one period."""
    from amgc.errors import WorkspaceError
    from amgc.sim.references import default_reference_name, make_reference

    try:
        name = default_reference_name(robot)
        coarse = {"ode_step": 0.02} if name.endswith("circle") else {}  # a screening grid
        ref = make_reference(name, robot, q_home=q_home, **coarse)
        ref.validate(np.linspace(0.0, float(getattr(ref, "period", 10.0)), 101))
    except WorkspaceError:
        return False
    return True


__all__ = ["LIMIT_MARGIN", "conditioning", "default_home", "is_benchmark_4r", "reach", "search_box", "task_rows"]
