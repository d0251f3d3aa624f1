"""CPU seconds numba spends on a first ``amgc simulate``'s kernels, compiled in one process.

Each run is a fresh Python process with ``NUMBA_CACHE_DIR`` at a new temporary directory, so
every kernel compiles; it builds MGC for the heavy 4R (the controller's tick and power flow),
then readies the loop's kernels (the plant's step, ``run_ticks``, the path passes) and prints
the process's CPU seconds for each. CPU seconds, unlike the first run's wall time
(``benchmarks/cold_start.py``), hardly depend on what else the machine runs, so two source
trees can be compared on a shared machine; ``--tree`` runs given trees alternately.

    python benchmarks/compile_cpu.py                          # this tree, 2 runs
    python benchmarks/compile_cpu.py --runs 3 --tree /tmp/before/src --tree src

docs/PERFORMANCE.md, "First run", records its numbers.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src"

CHILD = r"""
import json, time
t0 = time.process_time()
import amgc
from amgc.compiled import cache, loop
from amgc.control.registry import make_controller
out = {"import": time.process_time() - t0}
t = time.process_time()
make_controller("mgc", amgc.robots.heavy_duty_4r())
out["mgc tick + power flow"] = time.process_time() - t
for name in ("native_plant_step", "run_ticks", "path_passes"):
    t = time.process_time()
    cache.ready(getattr(loop, name))
    out[name] = time.process_time() - t
out["total"] = sum(out.values())
print(json.dumps(out))
"""


def run(tree: Path) -> dict:
    with tempfile.TemporaryDirectory(prefix="amgc-numba-") as cache_dir:
        env = dict(os.environ, PYTHONPATH=str(tree), NUMBA_CACHE_DIR=cache_dir)
        env.pop("AMGC_DISABLE_JIT", None)
        done = subprocess.run([sys.executable, "-c", CHILD], env=env, capture_output=True, text=True, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=2, help="runs per tree (default 2)")
    parser.add_argument("--tree", action="append", type=Path,
                        help="a source tree (the directory holding amgc/); repeatable; default this one's src")
    args = parser.parse_args(argv)
    trees = args.tree or [SRC]
    for _ in range(args.runs):
        for tree in trees:
            out = run(tree.resolve())
            print(f"{str(tree):28s} " + "  ".join(f"{k} {v:5.2f}" for k, v in out.items()), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
