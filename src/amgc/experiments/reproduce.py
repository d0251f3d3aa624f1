"""``amgc reproduce``: the paper's study (docs/BENCHMARK.md §4) in one command.

Runs, for each reference (``circle``, ``paper-literal``):
- S1 ``nominal``: MGC, VDC, GIC (paper rows) and computed torque (extra row), exact model;
- S2 ``adaptive-minus10`` / ``adaptive-plus10``: AMGC with the paper's law and MGC (paper rows),
  Slotine-Li and the Lee-Kwon-Park natural law (extra rows); AMGC's runs on the figures'
  reference (``circle``) last 120 s for the ``||L_hat_i||`` histories, and its metrics are taken
  on the first 60 s like every other row (on ``paper-literal``, whose runs no figure draws, they
  last 60 s: the same metrics);
- ``nominal-minus10`` / ``nominal-plus10`` (extra rows): S1's start with S2's plants, AMGC with
  its default bounded law (docs/ADAPTATION.md) next to MGC.

Writes ``metrics.json``, ``table.md``, ``table.csv``, one PNG per paper figure and
``report.html`` into the output directory. ``--quick`` shortens every horizon tenfold (and
says so in every output).
"""

from __future__ import annotations

import json
import os
import platform
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from amgc.experiments.scenarios import get_scenario
from amgc.sim.metrics import METRIC_KEYS

#: The paper's rows and the extra rows we add, per case.
CASE_CONTROLLERS = {
    "nominal": ["mgc", "vdc", "gic", "ctc"],
    "adaptive-minus10": ["amgc", "mgc", "slotine-li", "lee-natural"],
    "adaptive-plus10": ["amgc", "mgc", "slotine-li", "lee-natural"],
}
PAPER_ROWS = {("nominal", "mgc"), ("nominal", "vdc"), ("nominal", "gic"),
              ("adaptive-minus10", "amgc"), ("adaptive-minus10", "mgc"),
              ("adaptive-plus10", "amgc"), ("adaptive-plus10", "mgc")}
REFERENCES = ("circle", "paper-literal")
#: The reference the figures are drawn for (:func:`amgc.experiments.report.write_figures`).
FIGURE_REFERENCE = "circle"
QUICK_FACTOR = 10.0
#: Every how many ticks a run's saved record keeps a sample (``SimulationResult.decimated``); the
#: adaptive controllers' distances against the true model are evaluated at that rate
#: (``true_diagnostics_every``: the saved records hold the same numbers, docs/DECISIONS.md).
RECORD_EVERY = 10

# ============================== #12: bounded adaptation rows ======================================
#: S1's start with S2's plants (not in the paper): AMGC with its default, bounded law, next to MGC.
S1_DENSITY_CASES = {"nominal-minus10": ["amgc", "mgc"], "nominal-plus10": ["amgc", "mgc"]}
CASE_CONTROLLERS.update(S1_DENSITY_CASES)
#: The S2 cases whose AMGC rows mirror the paper: they run the paper's law (``law="paper"``).
PAPER_LAW_CASES = ("adaptive-minus10", "adaptive-plus10")


def adaptation_gains(case: str, name: str) -> dict:
    """AMGC's law per row: the paper's in the S2 rows that mirror the paper, else the default
    (``"bounded"``); the report names the law of every adaptive row."""
    return {"law": "paper"} if name == "amgc" and case in PAPER_LAW_CASES else {}
# ============================== end #12 ===========================================================


@dataclass(frozen=True)
class RunSpec:
    """One row of the study."""

    case: str
    controller: str
    reference: str
    duration: float          # simulated horizon [s]
    metrics_horizon: float   # metrics are computed on [0, metrics_horizon]
    plant: str
    gains: dict = field(default_factory=dict)
    variant: str = ""        # "" (the paper's or the package's gains) or "tuned" (amgc tune's)

    @property
    def row(self) -> str:
        """The row name: the controller, ``@tuned`` appended for a tuned variant."""
        return self.controller + (f"@{self.variant}" if self.variant else "")

    @property
    def key(self) -> str:
        return f"{self.reference}/{self.case}/{self.row}"


def paper_table() -> dict:
    """The paper's Table ``tab:controller_metrics`` and headline claims (package data)."""
    return json.loads(resources.files("amgc.data").joinpath("paper_table.json").read_text())


def tuned_gains_path() -> Path:
    """Where ``amgc tune`` writes and ``amgc reproduce`` reads the benchmark gains."""
    return Path(str(resources.files("amgc.data").joinpath("tuned_gains.json")))


def tuned_gains() -> dict:
    """Benchmark gains written by ``amgc tune`` (package data), or {} if none were committed."""
    f = tuned_gains_path()
    return json.loads(f.read_text()) if f.is_file() else {}


def plan(plant: str = "native", quick: bool = False) -> list[RunSpec]:
    """Every run of the study, in report order."""
    tuned = tuned_gains().get("controllers", {})
    scale = 1.0 / QUICK_FACTOR if quick else 1.0
    specs = []
    for ref in REFERENCES:
        for case, controllers in CASE_CONTROLLERS.items():
            base = get_scenario(case).duration * scale
            for name in controllers:
                # the 120 s of the L_hat histories only where a figure draws them (the metrics are
                # on the first 60 s, bitwise the same as a 60 s run's)
                long = name == "amgc" and case in PAPER_LAW_CASES and ref == FIGURE_REFERENCE
                horizon = 2 * base if long else base
                gains = dict(tuned.get(name, {}).get("gains", {})) if name in ("vdc", "gic", "ctc") else {}
                gains.update(adaptation_gains(case, name))  # #12
                specs.append(RunSpec(case, name, ref, horizon, base, plant, gains))
            specs += _tuned_rows(case, ref, base, plant, tuned)
    return specs


# ---- fair benchmark (docs/BENCHMARK.md §7): tuned rows beside the paper-gain rows ----------
#: Controllers whose gains the paper (or the package) sets, run a second time with the gains
#: of ``amgc tune`` (VDC, GIC and CTC are only ever run tuned).
#: The adaptive rows are tuned on S2 with the circle, and run on it only (60 s each).
TUNED_ROWS = {"nominal": ("mgc",), "adaptive-minus10": ("amgc", "slotine-li", "lee-natural"),
              "adaptive-plus10": ("amgc", "slotine-li", "lee-natural")}


def _tuned_rows(case: str, ref: str, base: float, plant: str, tuned: dict) -> list[RunSpec]:
    """The ``@tuned`` rows of ``case`` on ``ref`` (those with committed tuned gains)."""
    if case != "nominal" and ref != "circle":
        return []
    return [RunSpec(case, name, ref, base, base, plant, {**tuned[name]["gains"], **adaptation_gains(case, name)},
                    "tuned") for name in TUNED_ROWS.get(case, ()) if name in tuned]
# ---- end fair benchmark rows ------------------------------------------------------------------


#: The progress queue of a worker process of :class:`_Pool` (set by its initializer).
_WORKER_QUEUE = None


def _init_worker(queue) -> None:
    """A worker's set-up: its progress queue, and its exit without the interpreter's teardown
    (:func:`_exit_now`, registered first among its exit hooks, so it runs after the others)."""
    import atexit

    global _WORKER_QUEUE
    _WORKER_QUEUE = queue
    atexit.register(_exit_now)


def _exit_now() -> None:
    """End a worker process once the pool has shut it down and its exit hooks ran: what it made
    is handed over by then (results returned, files closed, the progress queue flushed by
    ``multiprocessing`` before the process exits), so the teardown of its modules (numba's LLVM,
    matplotlib; ~0.7-1 s of CPU per worker at the end of every study, measured) has nothing to
    give and only delays the end of ``reproduce``."""
    import sys

    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # closed or broken: nothing to flush
            pass
    os._exit(0)


def run_spec(spec: RunSpec, out_dir: str | None = None, progress_queue=None) -> dict[str, Any]:
    """Simulate one :class:`RunSpec`; return its metrics and where its result was saved.
    ``progress_queue`` (default: the worker's, in :class:`_Pool`) receives ``(key, fraction)``."""
    from amgc.control.base import TrueDiagnosticsPeriod
    from amgc.control.registry import make_controller
    from amgc.errors import DivergenceError
    from amgc.experiments.tune import benchmark_reference, benchmark_robot
    from amgc.sim.closed_loop import simulate

    if progress_queue is None:
        progress_queue = _WORKER_QUEUE
    robot = benchmark_robot()  # one model and reference per process: tau_ff is computed once
    scenario = get_scenario(spec.case)
    reference = _study_reference(spec.reference, benchmark_reference)
    plant_robot = robot.with_density_scale(scenario.density_scale)
    controller = make_controller(spec.controller, robot, **spec.gains)
    if isinstance(controller, TrueDiagnosticsPeriod):
        controller.true_diagnostics_every = RECORD_EVERY  # (only the saved, decimated record reads them)
    q0, dq0 = scenario.initial_state(reference)

    def report(k, total):
        if progress_queue is not None:
            progress_queue.put((spec.key, k / max(total, 1)))

    t0 = time.perf_counter()
    try:
        result = simulate(controller, reference, duration=spec.duration, plant=spec.plant, plant_robot=plant_robot,
                          q0=q0, dq0=dq0, progress=False, progress_callback=report,
                          meta={"case": spec.case, "scenario": spec.case, "density_scale": scenario.density_scale})
    except DivergenceError as exc:
        result = exc.result
    wall = time.perf_counter() - t0
    window = _slice(result, spec.metrics_horizon)
    metrics = window.metrics()
    if "Lhat_min_eig" in window.diagnostics:  # physical consistency of the estimates (L_hat > 0)
        metrics["consistency_violation_fraction"] = float(np.mean(np.any(window.diagnostics["Lhat_min_eig"] <= 0,
                                                                          axis=1)))
    out: dict[str, Any] = {
        **asdict(spec),
        "key": spec.key,
        "row": spec.row,
        "metrics": metrics,
        "status": result.status,
        "message": result.meta.get("message", ""),
        "gains_used": controller.gains(),
        "wall_time_s": wall,
    }
    if out_dir is not None:
        path = Path(out_dir) / "runs" / (spec.key.replace("/", "__") + ".npz")
        # figures need no more than 100 Hz; stored, not deflated: the 40 files take ~200 MB instead
        # of ~130 MB and 0.3 s of CPU to write instead of ~4 s (float64 records compress little)
        out["result_file"] = str(result.decimated(RECORD_EVERY).save(path, compress=False))
    if progress_queue is not None:
        progress_queue.put((spec.key, 1.0))
    return out


class _ReferenceOnGrids:
    """The study's reference with its samples kept for every time grid it was sampled on (the
    rows alternate the 60 s and the 120 s grids; a reference keeps its last grid's only, see
    ``Reference.sample``): the same samples, computed once per grid and process."""

    def __init__(self, reference):
        self._reference = reference
        self._grids: dict[tuple, tuple[np.ndarray, Any]] = {}

    def __getattr__(self, name):  # name, robot, joint, ...: the reference's own
        return getattr(self._reference, name)

    def sample(self, times):
        t = np.asarray(times, dtype=float)
        key = (t.shape, float(t.flat[0]), float(t.flat[-1])) if t.size else (t.shape,)
        hit = self._grids.get(key)
        if hit is not None and np.array_equal(hit[0], t):
            return hit[1]
        samples = self._reference.sample(times)
        self._grids[key] = (t.copy(), samples)
        return samples


_STUDY_REFERENCES: dict[str, _ReferenceOnGrids] = {}


def _study_reference(name: str, make) -> _ReferenceOnGrids:
    """One :class:`_ReferenceOnGrids` per reference name and process (``tau_ff`` is cached per
    reference object, :func:`amgc.sim.closed_loop.feedforward_torques`)."""
    ref = _STUDY_REFERENCES.get(name)
    if ref is None:
        ref = _STUDY_REFERENCES[name] = _ReferenceOnGrids(make(name))
    return ref


def _slice(result, horizon: float):
    """The result restricted to ``t <= horizon`` (a view-like copy)."""
    k = int(np.searchsorted(result.t, horizon + 1e-9))
    if k >= len(result.t):
        return result
    return result.select(slice(0, k))


def reproduce(out: str | Path = "results", plant: str = "native", quick: bool = False, workers: int | None = None,
              progress: bool = True, contact: bool = False) -> dict[str, Any]:
    """Run the whole study and write every output into ``out``. Returns the metrics document.
    ``contact``: also re-measure the contact results (docs/CONTACT.md, about half an hour)
    into ``out/contact_results.json`` for the report's contact section, which otherwise
    renders the package's measured file."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    specs = plan(plant, quick)
    workers = workers or min(len(specs), os.cpu_count() or 1)
    with _Pool(workers) as pool:  # the runs and the figures, on the same worker processes
        t0 = time.perf_counter()
        figures = _EarlyFigures(out, quick, pool.executor)
        runs = _execute(specs, out, pool, progress, figures)
        total = time.perf_counter() - t0
        return _write_outputs(specs, runs, total, out, plant, quick, contact, workers, progress, pool.executor,
                              figures.started)


def _write_outputs(specs, runs, total, out, plant, quick, contact, workers, progress, executor,
                   started=None) -> dict[str, Any]:
    """``metrics.json``, the tables, the figures (drawn on ``executor`` when given; ``started``:
    the groups already submitted there, :class:`_EarlyFigures`) and the HTML report of the
    study's ``runs``; returns the metrics document."""
    from amgc.experiments import report as report_mod

    doc = {
        "quick": quick,
        "note": ("QUICK RUN: every horizon is shortened tenfold; numbers are not comparable to the paper's"
                 if quick else "full reproduction of docs/BENCHMARK.md §4"),
        "plant": plant,
        "versions": _versions(),
        "wall_time_s": total,
        "runs": sorted(runs, key=lambda r: [s.key for s in specs].index(r["key"])),
    }
    if contact:  # issue 16: the contact runs (Python loop, slow), measured into out/
        from amgc.experiments.contact_results import measure_all

        doc["contact_results_file"] = str(measure_all(out / "contact_results.json", workers=workers,
                                                      command="amgc reproduce --contact", progress=progress))
    (out / "metrics.json").write_text(json.dumps(doc, indent=2, default=_default))
    report_mod.write_tables(doc, out)
    report_mod.write_figures(doc, out, pool=executor, started=started)
    report_mod.write_html(doc, out)
    return doc


#: Thread counts of the BLAS/OpenMP libraries in the study's workers: two workers on two cores,
#: each with its own BLAS thread pool, would oversubscribe the cores (OpenBLAS's idle threads
#: spin). A value the user set is kept.
WORKER_THREAD_ENV = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


class _Pool:
    """The study's worker processes (``spawn``, one BLAS thread each) and a queue for their
    progress (handed to them at start-up, no manager process), or nothing with one worker
    (everything runs in this process)."""

    def __init__(self, workers: int):
        self.workers = workers
        self.executor = self.queue = None
        self._env: dict[str, str | None] = {}

    def __enter__(self):
        if self.workers > 1:
            import multiprocessing as mp

            ctx = mp.get_context("spawn")
            self.queue = ctx.Queue()
            # the workers are spawned on the first submissions and inherit this environment
            self._env = {k: os.environ.get(k) for k in WORKER_THREAD_ENV}
            for k, v in self._env.items():
                if v is None:
                    os.environ[k] = "1"
            self.executor = ProcessPoolExecutor(max_workers=self.workers, mp_context=ctx, initializer=_init_worker,
                                                initargs=(self.queue,))
        return self

    def __exit__(self, *exc):
        if self.executor is not None:
            self.executor.shutdown(wait=True)
            for k, v in self._env.items():
                if v is None:
                    os.environ.pop(k, None)
            self.queue.close()
        return False


class _EarlyFigures:
    """The figure groups drawn on the workers while the runs still go on: a group is submitted
    as soon as the runs it reads (:func:`amgc.experiments.report.figure_inputs`) are done, ahead
    of the runs not yet submitted (a group that reads none at once); only the fair comparison's
    ``headline.md``, which reads every run, is left for the end. ``started``: group -> future."""

    REFERENCE = FIGURE_REFERENCE

    def __init__(self, out: Path, quick: bool, executor):
        self.out, self.quick, self.executor = Path(out), quick, executor
        self.started: dict[str, Any] = {}

    def _inputs(self, specs: list[RunSpec]) -> dict[str, list[str]]:
        """group -> the keys of the runs among ``specs`` it reads."""
        from amgc.experiments.report import FIGURE_INPUTS, figure_inputs

        return {g: figure_inputs(g, specs, self.REFERENCE) for g in FIGURE_INPUTS}

    def ready(self, specs: list[RunSpec], done: list[dict]) -> list[str]:
        """The groups whose runs are all in ``done`` and that are not started."""
        if self.executor is None:
            return []
        finished = {r["key"] for r in done}
        return [group for group, needed in self._inputs(specs).items()
                if group not in self.started and all(k in finished for k in needed)]

    def priority(self, spec: RunSpec, specs: list[RunSpec]) -> int:
        """Where ``spec`` (one of ``specs``) comes in the order runs are handed out: the runs of
        the largest early group first (S1's: the animation and six figures, ~3.5 s of drawing),
        then those of the next ones, then the rest (the groups' own order in ``FIGURE_INPUTS``)."""
        inputs = [keys for keys in self._inputs(specs).values() if keys]
        if self.executor is not None:
            for i, keys in enumerate(inputs):
                if spec.key in keys:
                    return i
        return len(inputs)

    def submit(self, group: str, done: list[dict]):
        from amgc.experiments.report import figure_group

        doc = {"quick": self.quick, "runs": list(done)}
        future = self.executor.submit(figure_group, group, doc, self.out, self.REFERENCE)
        self.started[group] = future
        return future


def _cost(spec: RunSpec) -> float:
    """A run's relative wall time (simulated seconds, the adaptive laws' ticks 1.2-2x MGC's):
    the runs are handed out longest first (after those the early figures read), so that the
    last ones to finish are short."""
    weight = {"amgc": 2.0, "slotine-li": 1.3, "lee-natural": 1.5}.get(spec.controller, 1.0)
    return spec.duration * weight


def _execute(specs: list[RunSpec], out: Path, pool: _Pool, progress: bool,
             figures: _EarlyFigures | None = None) -> list[dict]:
    """Run every spec (on the pool when there is one: the runs the early figure groups read
    first, longest first otherwise, ``workers + 1`` tasks in flight, the figure groups whose runs
    are done submitted ahead of the remaining runs); the run results in completion order."""
    from concurrent.futures import FIRST_COMPLETED, wait

    from tqdm.auto import tqdm

    bar = tqdm(total=len(specs), desc="amgc reproduce", unit="run", disable=not progress, dynamic_ncols=True)
    running: dict[str, float] = {}
    results: list[dict] = []
    if pool.executor is None:
        for spec in specs:
            bar.set_postfix_str(spec.key)
            results.append(run_spec(spec, str(out)))
            bar.update(1)
        bar.close()
        return results
    queue = pool.queue
    # the runs of the early figure groups first, each block longest first (report order among equals)
    todo = sorted(specs, key=lambda sp: (figures.priority(sp, specs) if figures is not None else 0, -_cost(sp)))
    runs: dict[Any, RunSpec] = {}
    in_flight: set = set()
    while todo or runs:
        while len(in_flight) < pool.workers + 1:
            group = next(iter(figures.ready(specs, results)), None) if figures is not None else None
            if group is not None:
                in_flight.add(figures.submit(group, results))
                continue
            if not todo:
                break
            spec = todo.pop(0)
            f = pool.executor.submit(run_spec, spec, str(out))
            runs[f] = spec
            in_flight.add(f)
        done, _ = wait(in_flight, timeout=0.2, return_when=FIRST_COMPLETED)
        for f in done:
            in_flight.discard(f)
            spec = runs.pop(f, None)
            if spec is None:  # a figure group: its result is collected by write_figures
                continue
            results.append(f.result())
            running.pop(spec.key, None)
            bar.update(1)
        while True:
            try:
                key, frac = queue.get_nowait()
            except Exception:  # queue.Empty
                break
            if frac < 1.0:
                running[key] = frac
            else:
                running.pop(key, None)
        bar.set_postfix_str("  ".join(f"{k} {100 * v:.0f}%" for k, v in sorted(running.items())))
    if figures is not None:  # groups that became ready with the last runs
        for group in figures.ready(specs, results):
            figures.submit(group, results)
    bar.close()
    return results


def _version(module: str, *distributions: str) -> str:
    """The version of ``module``: its ``__version__`` if it is imported, else its installed
    distribution's (``distributions``: the names it is installed under, e.g. Pinocchio as
    ``pin`` from PyPI, ``pinocchio`` from conda), else imported to ask it (importing Pinocchio
    and MuJoCo only for their versions costs ~0.5 s after the runs)."""
    import sys
    from importlib import metadata

    mod = sys.modules.get(module)
    if mod is not None and getattr(mod, "__version__", None):
        return str(mod.__version__)
    for dist in distributions or (module,):
        try:
            return metadata.version(dist)
        except metadata.PackageNotFoundError:
            continue
    import importlib

    return str(importlib.import_module(module).__version__)


def _versions() -> dict[str, str]:
    import amgc

    return {"amgc": amgc.__version__, "python": platform.python_version(), "numpy": np.__version__,
            "scipy": _version("scipy"), "pinocchio": _version("pinocchio", "pin", "pinocchio"),
            "mujoco": _version("mujoco"), "numba": _version("numba"), "matplotlib": _version("matplotlib"),
            "machine": platform.machine(), "cpus": str(os.cpu_count())}


def _default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    raise TypeError(type(o).__name__)


__all__ = ["RunSpec", "plan", "run_spec", "reproduce", "paper_table", "tuned_gains", "METRIC_KEYS", "PAPER_ROWS"]
