"""``amgc study``: Monte Carlo robustness studies and gain sweeps, locally or on a Dask cluster.

A study file (TOML, format in ``docs/STUDIES.md``) names the robot, the run conditions
(scenario, reference, horizon, plant), the controllers and their gains, perturbation
distributions and grids, the number of samples and the seed. :func:`run_study`:

1. parses and checks the file (:func:`load_spec`; a bad key raises :class:`StudySpecError`
   naming it);
2. plans every run (:func:`plan`): controllers x grid points x samples, in that (row) order.
   The random draws of sample ``i`` come from ``numpy.random.SeedSequence(seed,
   spawn_key=(i, crc32(key)))``, one stream per spec key, so that they do not depend on the
   controller, the grid point or on which other perturbations the file has (common random
   numbers: sample ``i`` is the same plant for every controller). A run is a small dict of
   parameters with a stable id (a hash of those parameters);
3. runs what is not already stored under ``OUT/runs/<run_id>.json`` (resume) on Dask: an
   embedded ``distributed.LocalCluster`` (``workers`` processes, one thread each) or an
   existing cluster at ``scheduler`` (``tcp://host:port``); each task builds its robot,
   controller, plant and reference from the parameters (:func:`execute_run`). A run that
   diverges is a row with status ``"diverged"`` and the metrics of its partial result; any
   other exception is a row with status ``"error"`` and the message;
4. writes ``table.parquet`` and ``table.csv`` (one row per run: parameters, metrics, status),
   ``summary.json`` and ``summary.md`` (median and 95th percentile of ``e_ss_p`` and
   ``e_rms_p`` per controller over the runs that finished, status counts) and the figures
   ``distributions.png``, ``boxplots.png`` and, with grids, ``sensitivity.png``.

Re-running a study with the same seed gives the same table (every column but ``wall_time_s``).

The package is split by concern: :mod:`~amgc.experiments.study.spec` (the file and its checks),
:mod:`~amgc.experiments.study.plan` (the runs), :mod:`~amgc.experiments.study.run` (one run, Dask),
:mod:`~amgc.experiments.study.store` (stored runs), :mod:`~amgc.experiments.study.summary` and
:mod:`~amgc.experiments.study.plots`; everything is importable from ``amgc.experiments.study``.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from amgc.experiments.study.plan import (  # noqa: F401 (the package's public and shared names)
    _REFERENCES,
    _ROBOTS,
    _gains,
    _item_values,
    jsonable,
    _names_subset,
    _realise,
    _Resolver,
    _run_id,
    _stream,
    build_robot,
    cached_robot,
    check_controllers_and_reference,
    describe_plan,
    plan,
    run_reference,
)
from amgc.experiments.study.plots import (  # noqa: F401 (the package's public and shared names)
    _sensitivity_figure,
    write_figures,
)
from amgc.experiments.study.run import (  # noqa: F401 (the package's public and shared names)
    RunTimeoutError,
    _execute,
    _make_controller,
    _metric_columns,
    build_plant_robot,
    execute_run,
)
from amgc.experiments.study.spec import (  # noqa: F401 (the package's public and shared names)
    _GRID_KEYS,
    _NAME,
    _RUN_KEYS,
    _SIGNS,
    DEFAULT_TIMEOUT_S,
    DISTRIBUTIONS,
    FORMAT_VERSION,
    MAX_RUNS,
    PERTURBATIONS,
    STATUSES,
    SUMMARY_METRICS,
    ControllerSpec,
    StudySpec,
    StudySpecError,
    Value,
    _candidates,
    _check_keys,
    _check_values,
    _is_number,
    _is_number_list,
    _table,
    _value,
    count_runs,
    load_spec,
    max_runs,
    parse_spec,
)
from amgc.experiments.study.store import (  # noqa: F401 (the package's public and shared names)
    _MAX_STORED_METRIC,
    _STORED_NUMBERS,
    error_result,
    _load_stored,
    _store,
    stored_run_problem,
)
from amgc.experiments.study.summary import (  # noqa: F401 (the package's public and shared names)
    _fmt,
    _nan_to_none,
    _stats,
    _tidy,
    summarise,
    summary_markdown,
)

__all__ = [
    "StudySpecError",
    "Value",
    "ControllerSpec",
    "StudySpec",
    "StudyOutcome",
    "load_spec",
    "parse_spec",
    "plan",
    "execute_run",
    "run_study",
    "build_plant_robot",
    "check_controllers_and_reference",
    "count_runs",
    "describe_plan",
    "stored_run_problem",
]


@dataclass
class StudyOutcome:
    """What :func:`run_study` did: the table, where it went, how many runs ran or were reused."""

    table: Any  # pandas.DataFrame
    out: Path
    ran: int
    reused: int
    summary: dict
    wall_time_s: float


def run_study(spec: StudySpec | str | Path, out: str | Path | None = None, *, workers: int | None = None,
              scheduler: str | None = None, progress: bool = True) -> StudyOutcome:
    """Run a study (a :class:`StudySpec` or the path of its TOML file) into ``out``.

    ``workers``: processes of the embedded ``LocalCluster`` (default: all cores; ``0`` runs
    in this process without Dask, for debugging); ``scheduler``: the address of an existing
    Dask scheduler (``tcp://host:port``) to run on instead. Runs stored in ``out/runs/``
    by an earlier call are reused (``reused``), the others run (``ran``).
    """
    import pandas as pd

    t0 = time.perf_counter()
    if not isinstance(spec, StudySpec):
        spec = load_spec(spec)
    out = Path(out) if out is not None else Path("results") / f"study-{spec.name}"
    runs_dir = out / "runs"
    runs_dir.mkdir(parents=True, exist_ok=True)
    if spec.text:
        (out / "study.toml").write_text(spec.text)
    robot = build_robot(spec.robot)
    runs = plan(spec, robot)

    results: dict[str, dict] = {}
    reused = 0
    todo, queued = [], set()
    for r in runs:
        if r["run_id"] in results or r["run_id"] in queued:
            continue
        stored = _load_stored(runs_dir, r["run_id"], r["params"])
        if stored is not None:
            results[r["run_id"]] = stored
            reused += 1
        else:
            todo.append(r)
            queued.add(r["run_id"])

    def on_result(run, res):
        results[run["run_id"]] = res
        _store(runs_dir, run["run_id"], run["params"], res)

    _execute(todo, workers, scheduler, on_result, progress)

    rows = []
    for r in runs:
        res = dict(results.get(r["run_id"]) or error_result(r["run_id"], RuntimeError("no result")))
        res.pop("run_id", None)
        rows.append({**r["columns"], **res})
    table = _tidy(pd.DataFrame(rows))
    table.to_parquet(out / "table.parquet", index=False)
    table.to_csv(out / "table.csv", index=False)
    summary = summarise(table, spec)
    summary.update({"runs": len(runs), "ran": len(todo), "reused": reused, "wall_time_s": time.perf_counter() - t0,
                    "out": str(out)})
    (out / "summary.json").write_text(json.dumps(_nan_to_none(summary), indent=2))
    (out / "summary.md").write_text(summary_markdown(summary))
    write_figures(table, spec, out)
    return StudyOutcome(table, out, len(todo), reused, summary, time.perf_counter() - t0)

