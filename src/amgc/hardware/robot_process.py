"""``python -m amgc.hardware.robot_process FD``: the simulated robot's process (started by
:class:`amgc.hardware.sim_robot.SimulatedRobot`; ``FD`` is its end of the control socket pair)."""

if __name__ == "__main__":  # pragma: no cover - runs in the child process
    import sys

    from amgc.hardware.sim_robot import _child_entry

    _child_entry(int(sys.argv[1]))
