"""The first run on an empty numba cache: wall and CPU seconds of a command in a fresh cache.

Runs ``amgc simulate --duration 1`` (or the command given after ``--``) with ``NUMBA_CACHE_DIR``
pointing at a new temporary directory, so every kernel it needs compiles, then once more on
that now warm cache; with ``--compare`` twice: with ``AMGC_COMPILE_ELSEWHERE=1`` (the loop
compiled in a second process, whatever the load) and ``=0`` (everything in the one process, as
before the second-process compile); by default the environment's setting (``auto``: a second
process when a CPU is free). Prints one line per run
and, with ``--json``, a JSON document. CPU seconds are user + system of the command and the
processes it waited for (the second compile process included when it was reaped).

    python benchmarks/cold_start.py                 # cold, then warm
    python benchmarks/cold_start.py --compare       # second process forced, then one process
    python benchmarks/cold_start.py -- reproduce --quick --out /tmp/q

Run from the repository root (it puts ``src`` on ``PYTHONPATH``). docs/PERFORMANCE.md, "First
run", records its numbers.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src"


def timed(command: list[str], env: dict) -> dict:
    """Wall and CPU seconds of ``python -m amgc.cli.main COMMAND`` under ``env``, and the
    compile messages it printed."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    run = subprocess.run([sys.executable, "-m", "amgc.cli.main", *command], env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    compiled = [line for line in run.stderr.splitlines() if line.startswith("amgc: compiled")]
    return {"wall_s": round(wall, 2), "cpu_s": round(cpu, 2), "returncode": run.returncode, "compiled": compiled}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--compare", action="store_true",
                        help="run with AMGC_COMPILE_ELSEWHERE=1, then =0")
    parser.add_argument("--json", action="store_true", help="print a JSON document")
    parser.add_argument("command", nargs="*", default=["simulate", "--duration", "1"])
    args = parser.parse_args(argv)
    env = dict(os.environ, PYTHONPATH=str(SRC) + (os.pathsep + os.environ["PYTHONPATH"]
                                                   if os.environ.get("PYTHONPATH") else ""))
    env.pop("AMGC_DISABLE_JIT", None)
    modes = ([("second process", {"AMGC_COMPILE_ELSEWHERE": "1"}), ("one process", {"AMGC_COMPILE_ELSEWHERE": "0"})]
             if args.compare else [("default", {})])
    doc = {"command": "amgc " + " ".join(args.command), "load_average": os.getloadavg(), "runs": []}
    for mode, extra in modes:
        with tempfile.TemporaryDirectory(prefix="amgc-numba-") as cache:
            e = dict(env, NUMBA_CACHE_DIR=cache, **extra)
            for state in ("cold", "warm"):
                r = {"mode": mode, "cache": state, **timed(args.command, e)}
                doc["runs"].append(r)
                if not args.json:
                    print(f"{mode:15s} {state}: {r['wall_s']:6.1f} s wall, {r['cpu_s']:6.1f} s CPU"
                          f" (exit {r['returncode']}; {len(r['compiled'])} kernels compiled)", flush=True)
                    for line in r["compiled"]:
                        print("    " + line)
    doc["load_average_after"] = os.getloadavg()
    if args.json:
        print(json.dumps(doc, indent=2))
    else:
        print(f"load average before {doc['load_average'][0]:.2f}, after {doc['load_average_after'][0]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
