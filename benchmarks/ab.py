"""Before/after per-call timings of two source trees on the same machine in the same minutes.

    python benchmarks/ab.py BEFORE_SRC AFTER_SRC [4r] [panda] [s1] [bench]

e.g. ``git archive 71bbadb src | tar -x -C /tmp/before`` then
``python benchmarks/ab.py /tmp/before/src src 4r panda``. Each tree runs in its own process
(``PYTHONPATH=<tree>``), alternately, and reports the minimum over 60 batches of 200 calls
(robust to a machine shared with other work) of what ``amgc bench`` times: ``pin.rnea``,
``Robot.inverse_dynamics``, ``Robot.forward_dynamics``, the MGC and AMGC steps and their bare
kernels, each also as a ratio to ``pin.rnea`` of the same process; ``s1``: S1 with MGC for 60 s
on the native plant, the loop's and the end-to-end real-time factors (best of 3, as ``amgc bench``
counts them); ``bench``: also the CTC, VDC, GIC and Slotine-Li steps.
"""

from __future__ import annotations

import os
import subprocess
import sys

_CHILD = r'''
import sys, timeit, numpy as np
import amgc, pinocchio as pin
from amgc.control.registry import make_controller
from amgc.model.pinocchio_bridge import to_pinocchio
from amgc.experiments.bench import _panda, _controller_gains

def t(fn):
    fn()
    return min(timeit.repeat(fn, number=200, repeat=60)) / 200 * 1e6

def s1():
    import time
    from amgc.experiments.scenarios import get_scenario
    from amgc.sim.closed_loop import simulate
    from amgc.sim.references import make_reference
    robot = amgc.robots.heavy_duty_4r()
    q0, dq0 = get_scenario("nominal").initial_state(make_reference("circle", robot))
    simulate(make_controller("mgc", robot), make_reference("circle", robot), duration=0.05, q0=q0, dq0=dq0,
             progress=False)
    best = None
    for _ in range(3):
        ref = make_reference("circle", robot)  # a fresh reference: no cached samples
        t0 = time.perf_counter()
        res = simulate(make_controller("mgc", robot), ref, duration=60.0, q0=q0, dq0=dq0, progress=False)
        wall = time.perf_counter() - t0
        if best is None or wall < best[0]:
            best = (wall, res.meta["wall_time_s"])
    print(f"s1 loop rtf {60 / best[1]:.0f}, end to end rtf {60 / best[0]:.0f}"
          f" (wall {best[0]:.2f} s, loop {best[1]:.2f} s; best of 3)", flush=True)

for name in sys.argv[1:]:
    if name == "bench":
        continue
    if name == "s1":
        s1()
        continue
    robot = amgc.robots.heavy_duty_4r() if name == "4r" else _panda()
    rng = np.random.default_rng(0)
    n = robot.dof
    q, dq, ddq, tau = (rng.normal(scale=0.3, size=n) for _ in range(4))
    model = to_pinocchio(robot); pdata = model.createData(); data = robot.create_data()
    res = {"rnea": t(lambda: pin.rnea(model, pdata, q, dq, ddq))}
    res["inverse_dynamics"] = t(lambda: robot.inverse_dynamics(q, dq, ddq, data))
    res["forward_dynamics"] = t(lambda: robot.forward_dynamics(q, dq, tau, data))
    q_d, dq_d = q + 1e-4, dq.copy()
    for c_name in ("mgc", "amgc"):
        c = make_controller(c_name, robot, **_controller_gains(c_name, robot)); c.reset()
        res[c_name] = t(lambda: c.step(0.0, q, dq, q_d, dq_d, ddq))
        k, P, S = c._kernel, c._P, c._S
        res[c_name + "_kernel"] = t(lambda: k(P, S, q, dq, q_d, dq_d, ddq))
    if "bench" in sys.argv[1:]:  # the benchmark controllers' steps too
        for c_name in ("ctc", "vdc", "gic", "slotine-li"):
            c = make_controller(c_name, robot); c.reset()
            res[c_name] = t(lambda: c.step(0.0, q, dq, q_d, dq_d, ddq))
    r = res["rnea"]
    print(name, " ".join(f"{k}={v:.2f}({v / r:.2f}x)" for k, v in res.items()), flush=True)
'''


def main(argv: list[str]) -> int:
    if len(argv) < 2:
        print(__doc__, file=sys.stderr)
        return 2
    before, after, robots = argv[0], argv[1], argv[2:] or ["4r"]
    for label, src in (("before", before), ("after", after)):
        env = dict(os.environ, PYTHONPATH=os.path.abspath(src))
        out = subprocess.run([sys.executable, "-c", _CHILD, *robots], env=env, capture_output=True, text=True)
        for line in out.stdout.splitlines():
            print(f"{label:6s} {line}")
        if out.returncode:
            print(out.stderr, file=sys.stderr)
            return out.returncode
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
