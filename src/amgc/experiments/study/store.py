"""Stored runs ``OUT/runs/<run_id>.json``: writing, and reading back only what passes the schema.

Part of :mod:`amgc.experiments.study` (see its docstring for the whole pipeline).
"""

from __future__ import annotations

import json
import math
import os
import warnings
from pathlib import Path

from amgc.experiments.study.plan import jsonable
from amgc.experiments.study.spec import FORMAT_VERSION, STATUSES


def error_result(run_id: str, exc: BaseException) -> dict:
    """The stored result of a run that raised ``exc`` (status ``"error"``)."""
    return {"run_id": run_id, "status": "error", "message": f"{type(exc).__name__}: {exc}", "t_end": math.nan,
            "wall_time_s": math.nan}


def _store(runs_dir: Path, run_id: str, params: dict, result: dict) -> None:
    path = runs_dir / f"{run_id}.json"
    tmp = path.with_suffix(f".tmp{os.getpid()}")
    tmp.write_text(json.dumps({"format": FORMAT_VERSION, "run_id": run_id, "params": params, "result": result}))
    os.replace(tmp, path)


#: Result columns every stored run has: name -> what it must be.
_STORED_NUMBERS = ("t_end", "wall_time_s")


#: A metric of a finished run larger than this cannot come from a run that kept its velocity
#: bound; a stored file holding one was damaged.
_MAX_STORED_METRIC = 1e100


def stored_run_problem(doc, run_id: str, params: dict | None = None) -> str:
    """What is wrong with a stored run document (``""``: nothing): the schema of
    ``runs/<run_id>.json`` written by :func:`_store`."""
    from amgc.sim.metrics import METRIC_KEYS

    if not isinstance(doc, dict):
        return f"expected a JSON object, got {type(doc).__name__}"
    if doc.get("format") != FORMAT_VERSION:
        return f"format: expected {FORMAT_VERSION}, got {doc.get('format')!r}"
    if doc.get("run_id") != run_id:
        return f"run_id: expected {run_id!r}, got {doc.get('run_id')!r}"
    if params is not None and jsonable(doc.get("params")) != json.loads(json.dumps(params)):
        return "params: not the parameters this run id stands for"
    res = doc.get("result")
    if not isinstance(res, dict):
        return f"result: expected an object, got {type(res).__name__}"
    status = res.get("status")
    if status not in STATUSES:
        return f"result.status: expected one of {list(STATUSES)}, got {status!r}"
    if not isinstance(res.get("message", ""), str):
        return "result.message: expected a string"
    for k in (*METRIC_KEYS, *_STORED_NUMBERS):
        if k not in res:
            return f"result.{k}: missing"
    for k, v in res.items():
        if k in ("run_id", "status", "message"):
            continue
        if v is not None and (not isinstance(v, (int, float)) or isinstance(v, bool)):
            return f"result.{k}: expected a number, got {v!r}"[:200]
        if k in METRIC_KEYS or k.startswith(("tau_", "e_")):
            x = math.nan if v is None else float(v)
            if status == "ok" and not math.isfinite(x):
                return f"result.{k}: expected a finite number for a finished run, got {v!r}"
            if math.isfinite(x) and not 0.0 <= x <= _MAX_STORED_METRIC:
                return f"result.{k}: expected a value in [0, {_MAX_STORED_METRIC:g}], got {v!r}"
    return ""


def _load_stored(runs_dir: Path, run_id: str, params: dict | None = None) -> dict | None:
    """The stored result of ``run_id``, or ``None`` to run it: absent, an ``error`` row
    (retried), or a file that fails :func:`stored_run_problem` (a warning names it)."""
    path = runs_dir / f"{run_id}.json"
    if not path.exists():
        return None
    try:
        doc = json.loads(path.read_text())
    except (OSError, ValueError, RecursionError) as exc:
        warnings.warn(f"{path}: unreadable stored run ({exc}); running it again", UserWarning, stacklevel=3)
        return None
    if isinstance(doc, dict) and isinstance(doc.get("result"), dict) and doc["result"].get("status") == "error":
        return None  # errors are retried (quietly: they were reported when they happened)
    problem = stored_run_problem(doc, run_id, params)
    if problem:
        warnings.warn(f"{path}: damaged stored run ({problem}); running it again", UserWarning, stacklevel=3)
        return None
    res = doc["result"]
    return {k: (math.nan if v is None else v) for k, v in res.items()}

