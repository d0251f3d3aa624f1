"""amgc: Adaptive Modular Geometric Control of robot manipulators.

Quick tour::

    import amgc
    robot = amgc.robots.heavy_duty_4r()           # docs/BENCHMARK.md §3 benchmark, world z down
    tau = robot.inverse_dynamics(q, dq, ddq)       # the paper's recursions Vi, Ai, Fi
"""

from amgc import errors, lie
from amgc.model import robots
from amgc.model.robot import Poses, Robot, RobotData

__version__ = "0.1.0"

__all__ = ["Robot", "RobotData", "Poses", "robots", "lie", "errors", "__version__"]
