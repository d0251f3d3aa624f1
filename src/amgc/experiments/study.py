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
"""

from __future__ import annotations

import hashlib
import itertools
import json
import logging
import math
import os
import time
import tomllib
import warnings
import zlib
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Iterable

import numpy as np

from amgc.errors import InputError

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
]

#: Bumped when the meaning of a run's parameters changes (part of every run id).
FORMAT_VERSION = 1

#: Status values of a row.
STATUSES = ("ok", "diverged", "error")

#: Metrics summarised per controller.
SUMMARY_METRICS = ("e_ss_p", "e_rms_p")


class StudySpecError(InputError):
    """A study file is invalid; the message names the file and the offending key."""


# =============================================================================== value specs
DISTRIBUTIONS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    # name: (required parameters, optional parameters)
    "uniform": (("low", "high"), ()),
    "loguniform": (("low", "high"), ()),
    "normal": (("mean", "std"), ("low", "high")),  # optional truncation by resampling
    "lognormal": (("median", "sigma"), ()),
    "choice": (("values",), ()),
}
_GRID_KEYS = ("grid", "linspace", "geomspace")


def _is_number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _is_number_list(x) -> bool:
    return isinstance(x, list) and len(x) > 0 and all(_is_number(v) for v in x)


@dataclass(frozen=True)
class Value:
    """A parameter of the study: a constant, a grid axis or a random distribution.

    ``kind`` is ``"const"`` (``const``: a number or a list), ``"grid"`` (``values``) or
    ``"random"`` (``distribution`` with ``params``). ``scale`` (a number or a list)
    multiplies the value (e.g. a gain sweep in multiples of the paper's gain).
    """

    path: str
    kind: str
    const: Any = None
    values: tuple = ()
    distribution: str = ""
    params: dict = field(default_factory=dict)
    scale: Any = None

    def scaled(self, v):
        """``v`` times ``scale`` (a float, or a list when either is a list)."""
        if self.scale is None:
            return v if not isinstance(v, np.ndarray) else v.tolist()
        out = np.asarray(v, dtype=float) * np.asarray(self.scale, dtype=float)
        return float(out) if out.ndim == 0 else out.tolist()

    def draw(self, rng: np.random.Generator, size: int) -> np.ndarray:
        """``size`` draws (before ``scale``)."""
        p, d = self.params, self.distribution
        if d == "uniform":
            return rng.uniform(p["low"], p["high"], size)
        if d == "loguniform":
            return np.exp(rng.uniform(math.log(p["low"]), math.log(p["high"]), size))
        if d == "lognormal":
            return p["median"] * np.exp(p["sigma"] * rng.standard_normal(size))
        if d == "choice":
            return np.asarray(p["values"], dtype=float)[rng.integers(0, len(p["values"]), size)]
        # normal, optionally truncated to [low, high] by resampling the draws outside
        x = p["mean"] + p["std"] * rng.standard_normal(size)
        lo, hi = p.get("low", -math.inf), p.get("high", math.inf)
        for _ in range(1000):
            bad = (x < lo) | (x > hi)
            if not bad.any():
                return x
            x[bad] = p["mean"] + p["std"] * rng.standard_normal(int(bad.sum()))
        raise StudySpecError(f"{self.path}: the truncated normal distribution almost never falls in [{lo}, {hi}]")


def _value(path: str, raw, err: Callable[[str, str], StudySpecError], *, integer: bool = False) -> Value:
    """Parse a value spec at ``path``: a number, a list of numbers, or a table."""
    def check_int(vals, where):
        if integer and not all(float(v).is_integer() for v in np.ravel(vals)):
            raise err(where, f"expected whole numbers, got {vals!r}")

    if _is_number(raw) or _is_number_list(raw):
        check_int(raw, path)
        return Value(path, "const", const=raw)
    if not isinstance(raw, dict):
        raise err(path, f"expected a number, a list of numbers or a table ({{grid = [...]}}, "
                        f"{{distribution = \"uniform\", low = ..., high = ...}}, ...), got {raw!r}")
    kinds = [k for k in (*_GRID_KEYS, "distribution") if k in raw]
    if len(kinds) != 1:
        raise err(path, f"expected exactly one of {[*_GRID_KEYS, 'distribution']}, got keys {sorted(raw)}")
    kind = kinds[0]
    scale = raw.get("scale")
    if scale is not None and not (_is_number(scale) or _is_number_list(scale)):
        raise err(f"{path}.scale", f"expected a number or a list of numbers, got {scale!r}")
    if kind in _GRID_KEYS:
        _check_keys(raw, path, (kind, "scale"), err)
        arg = raw[kind]
        if kind == "grid":
            if not _is_number_list(arg):
                raise err(f"{path}.grid", f"expected a non-empty list of numbers, got {arg!r}")
            values = tuple(arg)
        else:
            if not (isinstance(arg, list) and len(arg) == 3 and all(_is_number(v) for v in arg)
                    and float(arg[2]).is_integer() and arg[2] >= 1):
                raise err(f"{path}.{kind}", f"expected [start, stop, count] with a whole count >= 1, got {arg!r}")
            if kind == "geomspace" and not (arg[0] > 0 and arg[1] > 0):
                raise err(f"{path}.geomspace", f"expected positive start and stop, got {arg!r}")
            fn = np.linspace if kind == "linspace" else np.geomspace
            values = tuple(float(v) for v in fn(arg[0], arg[1], int(arg[2])))
        check_int(values, f"{path}.{kind}")
        return Value(path, "grid", values=values, scale=scale)
    name = raw["distribution"]
    if name not in DISTRIBUTIONS:
        raise err(f"{path}.distribution", f"expected one of {list(DISTRIBUTIONS)}, got {name!r}")
    required, optional = DISTRIBUTIONS[name]
    _check_keys(raw, path, ("distribution", "scale", *required, *optional), err, required=required)
    params = {}
    for k in (*required, *optional):
        if k not in raw:
            continue
        v = raw[k]
        if k == "values":
            if not _is_number_list(v):
                raise err(f"{path}.values", f"expected a non-empty list of numbers, got {v!r}")
            check_int(v, f"{path}.values")
        elif not _is_number(v):
            raise err(f"{path}.{k}", f"expected a finite number, got {v!r}")
        params[k] = v
    if name in ("uniform", "loguniform") and not params["low"] < params["high"]:
        raise err(path, f"expected low < high, got low = {params['low']}, high = {params['high']}")
    if name == "loguniform" and not params["low"] > 0:
        raise err(f"{path}.low", f"expected a positive lower bound, got {params['low']}")
    if name in ("normal",) and not params["std"] >= 0:
        raise err(f"{path}.std", f"expected a non-negative standard deviation, got {params['std']}")
    if name == "lognormal" and not (params["median"] > 0 and params["sigma"] >= 0):
        raise err(path, f"expected median > 0 and sigma >= 0, got {params}")
    if integer and name != "choice":
        raise err(f"{path}.distribution", "expected 'choice' (this parameter takes whole numbers)")
    return Value(path, "random", distribution=name, params=params, scale=scale)


def _check_keys(table: dict, path: str, allowed: Iterable[str], err, required: Iterable[str] = ()) -> None:
    allowed = tuple(allowed)
    for k in table:
        if k not in allowed:
            where = f"{path}.{k}" if path else k
            raise err(where, f"unknown key; expected one of {sorted(allowed)}")
    for k in required:
        if k not in table:
            raise err(f"{path}.{k}" if path else k, "missing required key")


# =============================================================================== the spec
#: Perturbations and their keys, in the order they are applied to the plant.
PERTURBATIONS: dict[str, dict[str, str]] = {
    "density": {"scale": "value", "per_link": "bool", "links": "names"},
    "inertia": {"scale": "value", "per_link": "bool", "links": "names"},
    "com": {"offset": "value", "axes": "axes", "per_link": "bool", "links": "names"},
    "congruence": {"sigma": "value", "per_link": "bool", "links": "names"},
    "payload": {"mass": "value", "mass_fraction": "value", "radius": "value", "offset": "vec3"},
    "friction": {"viscous": "value", "coulomb": "value", "per_joint": "bool", "joints": "names"},
    "measurement": {"noise_q": "value", "noise_dq": "value", "delay_ticks": "int"},
    "saturation": {"torque_limit": "value"},
    # #12: the initial joint angles' offsets from the scenario's start [deg] (not a plant change)
    "initial": {"offset_deg": "value", "per_joint": "bool", "joints": "names"},
}
_RUN_KEYS = ("scenario", "reference", "reference_options", "duration", "plant", "dt", "substeps",
             "velocity_bound", "plant_wrench_diagnostics", "plant_density")


@dataclass(frozen=True)
class ControllerSpec:
    """A controller of the study: registry ``name``, unique ``label`` and gains (literals or :class:`Value`)."""

    name: str
    label: str
    gains: dict


@dataclass(frozen=True)
class StudySpec:
    """A parsed study file (see ``docs/STUDIES.md``)."""

    name: str
    description: str
    seed: int
    samples: int
    robot: dict
    run: dict
    controllers: tuple[ControllerSpec, ...]
    perturbations: dict
    source: str = "<study>"
    text: str = ""

    def grid_axes(self, label: str | None = None) -> list[tuple[str, Value]]:
        """``(axis name, Value)`` of the grid axes: the perturbations' (every controller), then
        ``label``'s gains (``None``: the perturbations' only)."""
        axes = [(f"{p}.{k}", v) for p, fields in self.perturbations.items()
                for k, v in fields.items() if isinstance(v, Value) and v.kind == "grid"]
        for c in self.controllers:
            if c.label == label:
                axes += [(f"{c.label}.{g}", v) for g, v in c.gains.items() if isinstance(v, Value) and v.kind == "grid"]
        return axes


def load_spec(path: str | Path) -> StudySpec:
    """Read and check a study file (TOML)."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise StudySpecError(f"study file {str(path)!r}: cannot be read ({exc.strerror or exc})") from None
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise StudySpecError(f"{path}: not valid TOML: {exc}") from None
    return parse_spec(doc, base_dir=path.parent, source=str(path), text=text)


def parse_spec(doc: dict, *, base_dir: str | Path | None = None, source: str = "<study>", text: str = "") -> StudySpec:
    """Check a study document (the parsed TOML) and return a :class:`StudySpec`."""
    def err(key: str, msg: str) -> StudySpecError:
        return StudySpecError(f"{source}: {key}: {msg}")

    from amgc.control.registry import CONTROLLERS

    _check_keys(doc, "", ("study", "robot", "run", "controllers", "perturbations"), err, required=("study", "controllers"))
    study = _table(doc, "study", err)
    _check_keys(study, "study", ("name", "description", "seed", "samples"), err, required=("name",))
    name = study["name"]
    if not isinstance(name, str) or not name.strip():
        raise err("study.name", f"expected a non-empty string, got {name!r}")
    seed = study.get("seed", 0)
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise err("study.seed", f"expected a non-negative integer, got {seed!r}")
    samples = study.get("samples", 1)
    if not isinstance(samples, int) or isinstance(samples, bool) or samples < 1:
        raise err("study.samples", f"expected a positive integer, got {samples!r}")
    description = study.get("description", "")
    if not isinstance(description, str):
        raise err("study.description", f"expected a string, got {description!r}")

    # robot
    robot_doc = _table(doc, "robot", err, default={"name": "heavy4r"})
    _check_keys(robot_doc, "robot", ("name", "urdf", "tip"), err)
    if "urdf" in robot_doc:
        if "name" in robot_doc:
            raise err("robot", "expected either name or urdf (with tip), got both")
        if not isinstance(robot_doc.get("tip"), str):
            raise err("robot.tip", "missing: a URDF robot needs the tip link or frame name")
        urdf = Path(robot_doc["urdf"])
        if not urdf.is_absolute() and base_dir is not None:
            urdf = Path(base_dir) / urdf
        if not urdf.is_file():
            raise err("robot.urdf", f"no such file: {str(urdf)!r}")
        robot = {"urdf": str(urdf.resolve()), "tip": robot_doc["tip"],
                 "sha256": hashlib.sha256(urdf.read_bytes()).hexdigest()}
    else:
        rname = robot_doc.get("name", "heavy4r")
        if rname not in ("heavy4r", "heavy_duty_4r"):
            raise err("robot.name", f"expected 'heavy4r' (or give urdf and tip), got {rname!r}")
        if "tip" in robot_doc:
            raise err("robot.tip", "only with robot.urdf")
        robot = {"name": "heavy4r"}
    is_4r = "name" in robot

    # run
    from amgc.experiments.scenarios import SCENARIOS
    from amgc.sim.plants import PLANT_KINDS
    from amgc.sim.references import REFERENCE_NAMES

    run_doc = _table(doc, "run", err, default={})
    _check_keys(run_doc, "run", _RUN_KEYS, err)
    scenario = run_doc.get("scenario", "nominal" if is_4r else "tracking")
    if scenario not in SCENARIOS:
        raise err("run.scenario", f"expected one of {list(SCENARIOS)}, got {scenario!r}")
    reference = run_doc.get("reference", "circle" if is_4r else "pose-circle")
    if reference not in REFERENCE_NAMES:
        raise err("run.reference", f"expected one of {list(REFERENCE_NAMES)}, got {reference!r}")
    ref_opts = run_doc.get("reference_options", {})
    if not isinstance(ref_opts, dict):
        raise err("run.reference_options", f"expected a table of keyword arguments, got {ref_opts!r}")
    duration = run_doc.get("duration", SCENARIOS[scenario].duration)
    if not _is_number(duration) or duration <= 0:
        raise err("run.duration", f"expected a positive number of seconds, got {duration!r}")
    plant = run_doc.get("plant", "native")
    if plant not in PLANT_KINDS:
        raise err("run.plant", f"expected one of {list(PLANT_KINDS)}, got {plant!r}")
    dt = run_doc.get("dt", 1e-3)
    if not _is_number(dt) or dt <= 0:
        raise err("run.dt", f"expected a positive control period [s], got {dt!r}")
    substeps = run_doc.get("substeps", 1)
    if not isinstance(substeps, int) or isinstance(substeps, bool) or substeps < 1:
        raise err("run.substeps", f"expected a positive integer, got {substeps!r}")
    vbound = run_doc.get("velocity_bound", 1e3)
    if not _is_number(vbound) or vbound <= 0:
        raise err("run.velocity_bound", f"expected a positive speed, got {vbound!r}")
    pwd = run_doc.get("plant_wrench_diagnostics", False)
    if not isinstance(pwd, bool):
        raise err("run.plant_wrench_diagnostics", f"expected true or false, got {pwd!r}")
    run = {"scenario": scenario, "reference": reference, "reference_options": ref_opts, "duration": float(duration),
           "plant": plant, "dt": float(dt), "substeps": substeps, "velocity_bound": float(vbound),
           "plant_wrench_diagnostics": pwd}
    if "plant_density" in run_doc:  # #12: replaces the scenario's plant density scale
        rho = run_doc["plant_density"]
        if not _is_number(rho) or not (math.isfinite(rho) and rho > 0):
            raise err("run.plant_density", f"expected a density scale > 0, got {rho!r}")
        run["plant_density"] = float(rho)

    # controllers
    raw_c = doc["controllers"]
    if not isinstance(raw_c, list) or not raw_c:
        raise err("controllers", f"expected a non-empty list of names or [[controllers]] tables, got {raw_c!r}")
    controllers = []
    for i, c in enumerate(raw_c):
        where = f"controllers[{i}]"
        if isinstance(c, str):
            c = {"name": c}
        if not isinstance(c, dict):
            raise err(where, f"expected a controller name or a table, got {c!r}")
        _check_keys(c, where, ("name", "label", "gains"), err, required=("name",))
        if c["name"] not in CONTROLLERS:
            raise err(f"{where}.name", f"expected one of {list(CONTROLLERS)}, got {c['name']!r}")
        label = c.get("label", c["name"])
        if not isinstance(label, str) or not label or "." in label:
            raise err(f"{where}.label", f"expected a non-empty string without '.', got {label!r}")
        if any(x.label == label for x in controllers):
            raise err(f"{where}.label", f"duplicate label {label!r}: give each controller entry its own label")
        gains_doc = c.get("gains", {})
        if gains_doc == "tuned":  # what `amgc tune` wrote (as `amgc reproduce` uses), else the defaults
            from amgc.experiments.reproduce import tuned_gains

            gains_doc = dict(tuned_gains().get("controllers", {}).get(c["name"], {}).get("gains", {}))
            if not gains_doc:
                warnings.warn(f"{source}: {where}.gains = 'tuned': no tuned gains for {c['name']!r} (run `amgc tune`);"
                              " using the controller's defaults", UserWarning, stacklevel=2)
        if not isinstance(gains_doc, dict):
            raise err(f"{where}.gains", f"expected a table of gains or 'tuned', got {gains_doc!r}")
        gains = {}
        for g, v in gains_doc.items():
            if isinstance(v, dict):
                # random draws are keyed by the label (not the entry's position in the file)
                v = replace(_value(f"{where}.gains.{g}", v, err), path=f"controllers.{label}.gains.{g}")
            gains[g] = v
        controllers.append(ControllerSpec(c["name"], label, gains))

    # perturbations
    pert_doc = _table(doc, "perturbations", err, default={})
    _check_keys(pert_doc, "perturbations", PERTURBATIONS, err)
    perturbations = {}
    for pname, schema in PERTURBATIONS.items():  # canonical order = application order
        if pname not in pert_doc:
            continue
        path = f"perturbations.{pname}"
        table = _table(pert_doc, pname, err, prefix="perturbations")
        _check_keys(table, path, schema, err)
        fields: dict[str, Any] = {}
        for k, kind in schema.items():
            if k not in table:
                continue
            v, where = table[k], f"{path}.{k}"
            if kind == "value":
                fields[k] = _value(where, v, err)
            elif kind == "int":
                fields[k] = _value(where, v, err, integer=True)
            elif kind == "bool":
                if not isinstance(v, bool):
                    raise err(where, f"expected true or false, got {v!r}")
                fields[k] = v
            elif kind == "names":
                if not (isinstance(v, list) and v and all(isinstance(x, str) for x in v)):
                    raise err(where, f"expected a non-empty list of names, got {v!r}")
                fields[k] = tuple(v)
            elif kind == "axes":
                if not (isinstance(v, str) and v and set(v) <= set("xyz") and len(set(v)) == len(v)):
                    raise err(where, f"expected some of the letters 'xyz', got {v!r}")
                fields[k] = v
            elif kind == "vec3":
                if not (isinstance(v, list) and len(v) == 3 and all(_is_number(x) for x in v)):
                    raise err(where, f"expected 3 numbers [m], got {v!r}")
                fields[k] = tuple(float(x) for x in v)
        main = {"density": "scale", "inertia": "scale", "com": "offset", "congruence": "sigma",
                "saturation": "torque_limit", "initial": "offset_deg"}.get(pname)
        if main and main not in fields:
            raise err(f"{path}.{main}", "missing required key")
        if pname == "payload" and ("mass" in fields) == ("mass_fraction" in fields):
            raise err(path, "expected exactly one of mass [kg] and mass_fraction (of the robot's total mass)")
        if pname == "friction" and not ({"viscous", "coulomb"} & set(fields)):
            raise err(path, "expected viscous and/or coulomb")
        if pname == "com" and fields["offset"].kind == "const" and np.shape(fields["offset"].const) not in ((), (3,)):
            raise err(f"{path}.offset", "expected a number or 3 numbers [m]")
        perturbations[pname] = fields
    return StudySpec(name.strip(), description, seed, samples, robot, run, tuple(controllers), perturbations,
                     source, text)


def _table(doc: dict, key: str, err, default=None, prefix: str = "") -> dict:
    where = f"{prefix}.{key}" if prefix else key
    if key not in doc:
        if default is None:
            raise err(where, "missing required table")
        return default
    v = doc[key]
    if not isinstance(v, dict):
        raise err(where, f"expected a table, got {v!r}")
    return v


# =============================================================================== planning
def _stream(seed: int, sample: int, key: str) -> np.random.Generator:
    """The generator of one spec key for one sample (independent of everything else)."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(sample, zlib.crc32(key.encode()))))


def build_robot(robot_params: dict):
    """The controller's (nominal) robot of a study."""
    import amgc

    if "urdf" in robot_params:
        path = Path(robot_params["urdf"])
        if not path.is_file():
            raise InputError(f"robot.urdf: {str(path)!r} does not exist on this machine (a study of a URDF robot needs"
                             " the file at the same path on every Dask worker)")
        if hashlib.sha256(path.read_bytes()).hexdigest() != robot_params["sha256"]:
            raise InputError(f"robot.urdf: {str(path)!r} changed since the study was planned")
        return amgc.Robot.from_urdf(path, tip=robot_params["tip"])
    return amgc.robots.heavy_duty_4r()


def _names_subset(where: str, names: tuple[str, ...] | None, valid: list[str], what: str) -> list[int]:
    if names is None:
        return list(range(len(valid)))
    idx = []
    for nm in names:
        if nm not in valid:
            raise StudySpecError(f"{where}: expected {what} names from {valid}, got {nm!r}")
        idx.append(valid.index(nm))
    return idx


def _jsonable(x):
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, (np.floating,)):
        return float(x)
    if isinstance(x, (np.integer,)):
        return int(x)
    return x


class _Resolver:
    """Realises :class:`Value` s for one run (a sample index and grid values)."""

    def __init__(self, seed: int, sample: int, grid: dict[str, Any]):
        self.seed, self.sample, self.grid = seed, sample, grid

    def __call__(self, axis: str, v: Value, size: int | None = None):
        """Raw (unscaled) values: a scalar (``size=None``) or (size,)."""
        if v.kind == "const":
            raw = np.asarray(v.const, dtype=float)
            if raw.ndim == 0:
                return float(raw) if size is None else np.full(size, float(raw))
            return raw  # a literal list: its consumer checks the length
        if v.kind == "grid":
            g = float(self.grid[axis])
            return g if size is None else np.full(size, g)
        x = v.draw(_stream(self.seed, self.sample, v.path), 1 if size is None else size)
        return float(x[0]) if size is None else x


def _item_values(spec: StudySpec, resolve: _Resolver, path: str, v: Value, names: list[str], what: str,
                 per_item: bool) -> np.ndarray:
    """One value per named link/joint: a literal list (its length checked), else drawn per item
    (``per_item``) or once and shared. ``path`` is the key below ``perturbations``."""
    if v.kind == "const" and np.ndim(v.const) == 1:
        if len(v.const) != len(names):
            raise StudySpecError(f"{spec.source}: perturbations.{path}: expected {len(names)} values"
                                 f" (one per {what} {names}), got {len(v.const)}")
        return np.asarray(v.scaled(v.const), dtype=float)
    raw = resolve(path, v, len(names) if per_item else None)
    return np.broadcast_to(np.asarray(v.scaled(raw), dtype=float), (len(names),))


def _realise(spec: StudySpec, robot, resolve: _Resolver) -> tuple[dict, dict | None, dict]:
    """Plant parameters, measurement parameters and the table columns of one run."""
    n = robot.dof
    links, joints = robot.body_names, robot.joint_names
    plant: dict[str, Any] = {}
    measurement = None
    cols: dict[str, Any] = {}
    P = spec.perturbations
    for pname, key in (("density", "scale"), ("inertia", "scale")):
        if pname in P:
            f = P[pname]
            idx = _names_subset(f"perturbations.{pname}.links", f.get("links"), links, "link")
            per = f.get("per_link", True)
            vals = _item_values(spec, resolve, f"{pname}.{key}", f[key], [links[i] for i in idx], "link", per)
            full: list[float | None] = [None] * n
            for i, x in zip(idx, vals):
                full[i] = float(x)
                cols[f"{pname}.{links[i]}"] = float(x)
            plant[pname] = full
    if "com" in P:
        f = P["com"]
        idx = _names_subset("perturbations.com.links", f.get("links"), links, "link")
        axes = [("xyz".index(a)) for a in f.get("axes", "xyz")]
        per = f.get("per_link", True)
        v = f["offset"]
        full = [None] * n
        if v.kind == "const" and np.ndim(v.const) == 1:
            off = np.asarray(v.scaled(v.const), dtype=float)
            rows = np.broadcast_to(off, (len(idx), 3))
        else:
            k = len(idx) * len(axes) if per else len(axes)
            raw = np.asarray(resolve("com.offset", v, k), dtype=float)
            d = np.asarray(v.scaled(raw), dtype=float).reshape(-1, len(axes))
            rows = np.zeros((len(idx), 3))
            rows[:, axes] = np.broadcast_to(d, (len(idx), len(axes)))
        for i, r in zip(idx, rows):
            full[i] = [float(x) for x in r]
            for a, x in zip("xyz", r):
                cols[f"com.{links[i]}.{a}"] = float(x)
        plant["com"] = full
    if "congruence" in P:
        f = P["congruence"]
        idx = _names_subset("perturbations.congruence.links", f.get("links"), links, "link")
        v = f["sigma"]
        sigma = float(np.asarray(v.scaled(resolve("congruence.sigma", v)), dtype=float))
        from amgc.experiments.perturbations import random_congruence

        rng = _stream(spec.seed, resolve.sample, "perturbations.congruence.A")
        shared = None if f.get("per_link", True) else random_congruence(rng, sigma)
        full = [None] * n
        for i in idx:
            A = shared if shared is not None else random_congruence(rng, sigma)
            full[i] = A.tolist()
        cols["congruence.sigma"] = sigma
        plant["congruence"] = full
    if "payload" in P:
        f = P["payload"]
        if "mass" in f:
            m = float(np.asarray(f["mass"].scaled(resolve("payload.mass", f["mass"])), dtype=float))
        else:
            v = f["mass_fraction"]
            frac = float(np.asarray(v.scaled(resolve("payload.mass_fraction", v)), dtype=float))
            cols["payload.mass_fraction"] = frac
            m = frac * robot.total_mass
        r = float(np.asarray(f["radius"].scaled(resolve("payload.radius", f["radius"])), dtype=float)) if "radius" in f else 0.0
        plant["payload"] = {"mass": m, "radius": r, "offset": list(f.get("offset", (0.0, 0.0, 0.0)))}
        cols["payload.mass"] = m
        cols["payload.radius"] = r
    if "friction" in P:
        f = P["friction"]
        idx = _names_subset("perturbations.friction.joints", f.get("joints"), joints, "joint")
        per = f.get("per_joint", True)
        for k in ("viscous", "coulomb"):
            full_f = np.zeros(n)
            if k in f:
                full_f[idx] = _item_values(spec, resolve, f"friction.{k}", f[k], [joints[i] for i in idx], "joint", per)
            plant[f"friction_{k}"] = full_f.tolist()
            for j in range(n):
                cols[f"friction_{k}.{joints[j]}"] = float(full_f[j])
    if "measurement" in P:
        f = P["measurement"]
        meas: dict[str, Any] = {}
        for k in ("noise_q", "noise_dq"):
            if k in f:
                v = f[k]
                x = v.scaled(v.const) if (v.kind == "const" and np.ndim(v.const) == 1) else v.scaled(resolve(f"measurement.{k}", v))
            else:
                x = 0.0
            meas[k] = x
            if np.ndim(x) == 0:
                cols[f"measurement.{k}"] = float(x)
            else:
                for j, xj in enumerate(x):
                    cols[f"measurement.{k}.{joints[j]}"] = float(xj)
        d = f["delay_ticks"].scaled(resolve("measurement.delay_ticks", f["delay_ticks"])) if "delay_ticks" in f else 0
        if not float(d).is_integer() or d < 0:
            raise StudySpecError(f"{spec.source}: perturbations.measurement.delay_ticks: expected a whole number >= 0, got {d!r}")
        meas["delay_ticks"] = int(d)
        cols["measurement.delay_ticks"] = int(d)
        meas["seed"] = int(np.random.SeedSequence(
            spec.seed, spawn_key=(resolve.sample, zlib.crc32(b"perturbations.measurement.noise"))).generate_state(1)[0])
        cols["measurement.seed"] = meas["seed"]
        measurement = meas
    if "saturation" in P:
        v = P["saturation"]["torque_limit"]
        lim = v.scaled(v.const) if (v.kind == "const" and np.ndim(v.const) == 1) else v.scaled(resolve("saturation.torque_limit", v))
        if np.ndim(lim) == 1 and len(lim) != n:
            raise StudySpecError(f"{spec.source}: perturbations.saturation.torque_limit: expected a number or {n} values, got {len(lim)}")
        plant["torque_limit"] = lim
        for j, x in enumerate(np.broadcast_to(np.asarray(lim, dtype=float), (n,))):
            cols[f"torque_limit.{joints[j]}"] = float(x)
    if "initial" in P:  # #12: q(0) = the scenario's q(0) + offsets [deg]
        f = P["initial"]
        idx = _names_subset("perturbations.initial.joints", f.get("joints"), joints, "joint")
        off = np.zeros(n)
        off[idx] = _item_values(spec, resolve, "initial.offset_deg", f["offset_deg"], [joints[i] for i in idx],
                                "joint", f.get("per_joint", True))
        plant["q0_offset_deg"] = off.tolist()
        for j in range(n):
            cols[f"initial.offset_deg.{joints[j]}"] = float(off[j])
    return _jsonable(plant), _jsonable(measurement), cols


def _gains(c: ControllerSpec, resolve: _Resolver) -> tuple[dict, dict]:
    """Realised gains of a controller for one run, and the columns of those that vary."""
    gains, cols = {}, {}
    for g, v in c.gains.items():
        if not isinstance(v, Value):
            gains[g] = v
            continue
        if v.kind == "const":
            x = v.scaled(v.const)
        else:
            raw = resolve(f"{c.label}.{g}", v)
            x = v.scaled(raw)
            if v.kind == "random":
                cols[f"gain.{g}"] = raw
        gains[g] = x
    return _jsonable(gains), cols


def _run_id(payload: dict) -> str:
    text = json.dumps(payload, sort_keys=True, separators=(",", ":"), allow_nan=True)
    return hashlib.sha256(text.encode()).hexdigest()[:20]


def plan(spec: StudySpec, robot=None) -> list[dict]:
    """Every run of the study, in row order (controllers x grid points x samples).

    Each run is ``{"index", "run_id", "columns", "params"}``: ``params`` is what
    :func:`execute_run` needs (small, JSON-able), ``columns`` the run's parameters as
    table columns.
    """
    robot = robot if robot is not None else build_robot(spec.robot)
    robot_key = spec.robot if "name" in spec.robot else {"urdf_sha256": spec.robot["sha256"], "tip": spec.robot["tip"]}
    runs: list[dict] = []
    for c in spec.controllers:
        axes = spec.grid_axes(c.label)
        points = list(itertools.product(*[v.values for _, v in axes])) if axes else [()]
        for gp, point in enumerate(points):
            grid = {name: val for (name, _), val in zip(axes, point)}
            for sample in range(spec.samples):
                resolve = _Resolver(spec.seed, sample, grid)
                plant, measurement, pcols = _realise(spec, robot, resolve)
                gains, gcols = _gains(c, resolve)
                payload = {"format": FORMAT_VERSION, "robot": robot_key, "run": spec.run, "controller": c.name,
                           "label": c.label, "gains": gains, "plant": plant, "measurement": measurement,
                           "seed": spec.seed, "sample": sample}
                run_id = _run_id(payload)
                params = {"run_id": run_id, "robot": spec.robot, "run": spec.run, "controller": c.name,
                          "label": c.label, "gains": gains, "plant": plant, "measurement": measurement}
                columns = {"index": len(runs), "run_id": run_id, "study": spec.name, "controller": c.name,
                           "label": c.label, "seed": spec.seed, "sample": sample, "grid_point": gp,
                           **{f"grid.{k}": float(v) for k, v in grid.items()}, **pcols, **gcols,
                           "gains": json.dumps(gains, sort_keys=True)}
                runs.append({"index": len(runs), "run_id": run_id, "columns": columns, "params": params})
    # A gain TypeError (unknown keyword) is a spec error: check one controller per label now.
    from amgc.control.registry import make_controller

    seen = set()
    for r in runs:
        lab = r["params"]["label"]
        if lab in seen:
            continue
        seen.add(lab)
        try:
            make_controller(r["params"]["controller"], robot, **r["params"]["gains"])
        except TypeError as exc:
            i = [c.label for c in spec.controllers].index(lab)
            raise StudySpecError(f"{spec.source}: controllers[{i}].gains: {exc}") from None
        except InputError:
            pass  # a bad gain value: that run becomes an error row
    return runs


# =============================================================================== one run
def build_plant_robot(robot, scenario_density: float, plant: dict):
    """The plant's robot: the scenario's density, then the perturbations in their canonical order."""
    from amgc.experiments import perturbations as pert

    r = robot.with_density_scale(scenario_density) if scenario_density != 1.0 else robot
    if "density" in plant:
        r = pert.scale_density(r, plant["density"])
    if "inertia" in plant:
        r = pert.scale_inertia(r, plant["inertia"])
    if "com" in plant:
        r = pert.shift_com(r, plant["com"])
    if "congruence" in plant:
        r = pert.congruence(r, [None if A is None else np.asarray(A) for A in plant["congruence"]])
    if "payload" in plant:
        p = plant["payload"]
        r = pert.add_tip_payload(r, p["mass"], p["radius"], p["offset"])
    return r


_ROBOTS: dict[str, Any] = {}
_REFERENCES: dict[str, Any] = {}


def _cached_robot(robot_params: dict):
    key = json.dumps(robot_params, sort_keys=True)
    if key not in _ROBOTS:
        _ROBOTS[key] = build_robot(robot_params)
    return _ROBOTS[key]


def _reference(robot, robot_params: dict, run: dict):
    from amgc.sim.references import default_home, make_reference

    key = json.dumps([robot_params, run["reference"], run["reference_options"]], sort_keys=True)
    if key not in _REFERENCES:
        opts = dict(run["reference_options"])
        if run["reference"] in ("pose-circle", "joint-sine") and "q_home" not in opts:
            opts["q_home"] = default_home(robot)
        _REFERENCES[key] = make_reference(run["reference"], robot, **opts)
    return _REFERENCES[key]


def _metric_columns(result, joint_names: list[str]) -> dict[str, float]:
    from amgc.sim.metrics import METRIC_KEYS

    cols = {k: math.nan for k in (*METRIC_KEYS, "tau_feedback_rms")}
    cols.update({f"tau_peak.{j}": math.nan for j in joint_names})
    if result is None or len(result.t) < 2:
        return cols
    for k, v in result.metrics().items():
        if isinstance(v, (list, tuple, np.ndarray)):
            for j, x in zip(joint_names, v):
                cols[f"{k}.{j}"] = float(x)
        else:
            cols[k] = float(v)
    return cols


def _make_controller(name: str, robot, gains: dict, plant_wrench_diagnostics: bool):
    """The controller, without the plant-wrench (power-flow) diagnostics unless asked for:
    they are not metrics and cost one plant dynamics pass per tick."""
    from amgc.control.registry import make_controller

    if not plant_wrench_diagnostics and "plant_wrench_diagnostics" not in gains:
        try:
            return make_controller(name, robot, plant_wrench_diagnostics=False, **gains)
        except TypeError as exc:  # a controller without the option
            if "plant_wrench_diagnostics" not in str(exc):
                raise
        controller = make_controller(name, robot, **gains)
        controller.wants_plant_wrench = False  # what simulate() reads
        return controller
    return make_controller(name, robot, **gains)


def execute_run(params: dict) -> dict:
    """Run one study sample (the Dask task): build everything from ``params``, simulate, and
    return the result columns (status, message, metrics, plant masses, timing). Never raises."""
    t0 = time.perf_counter()
    out: dict[str, Any] = {"run_id": params.get("run_id"), "status": "error", "message": "", "t_end": math.nan}
    result = None
    joint_names: list[str] = []
    try:
        from amgc.errors import DivergenceError
        from amgc.experiments.scenarios import get_scenario
        from amgc.sim.closed_loop import simulate
        from amgc.sim.measurement import Measurement
        from amgc.sim.plants import make_plant

        run, pl = params["run"], params["plant"]
        robot = _cached_robot(params["robot"])
        joint_names = robot.joint_names
        scenario = get_scenario(run["scenario"])
        if "plant_density" in run:  # #12
            from amgc.experiments.scenarios import with_plant_density

            scenario = with_plant_density(scenario, run["plant_density"])
        reference = _reference(robot, params["robot"], run)
        controller = _make_controller(params["controller"], robot, params["gains"], run["plant_wrench_diagnostics"])
        plant_robot = build_plant_robot(robot, scenario.density_scale, pl)
        out["plant.total_mass"] = plant_robot.total_mass
        for b in plant_robot.bodies:
            out[f"plant.mass.{b.name}"] = b.mass
        plant = make_plant(run["plant"], plant_robot, dt=run["dt"], substeps=run["substeps"],
                           friction_viscous=pl.get("friction_viscous", 0.0),
                           friction_coulomb=pl.get("friction_coulomb", 0.0))
        q0, dq0 = scenario.initial_state(reference)
        if "q0_offset_deg" in pl:  # #12: perturbations.initial
            q0 = q0 + np.deg2rad(np.asarray(pl["q0_offset_deg"], dtype=float))
        m = params.get("measurement")
        measurement = None if m is None else Measurement(
            noise_q=tuple(m["noise_q"]) if isinstance(m["noise_q"], list) else m["noise_q"],
            noise_dq=tuple(m["noise_dq"]) if isinstance(m["noise_dq"], list) else m["noise_dq"],
            delay_ticks=m["delay_ticks"], seed=m["seed"])
        try:
            result = simulate(controller, reference, duration=run["duration"], plant=plant, dt=run["dt"],
                              q0=q0, dq0=dq0, torque_limit=pl.get("torque_limit"),
                              velocity_bound=run["velocity_bound"], progress=False, measurement=measurement,
                              label=params["label"])
            out["status"] = "ok"
        except DivergenceError as exc:
            result = exc.result
            out["status"], out["message"] = "diverged", str(exc)
        if result is not None and len(result.t):
            out["t_end"] = float(result.t[-1])
    except Exception as exc:  # a row, never a crashed study
        out["status"], out["message"] = "error", f"{type(exc).__name__}: {exc}"
    try:
        out.update(_metric_columns(result, joint_names))
    except Exception as exc:
        out.update(_metric_columns(None, joint_names))
        if out["status"] == "ok":
            out["status"], out["message"] = "error", f"metrics failed: {type(exc).__name__}: {exc}"
    out["wall_time_s"] = time.perf_counter() - t0
    return out


# =============================================================================== the study
@dataclass
class StudyOutcome:
    """What :func:`run_study` did: the table, where it went, how many runs ran or were reused."""

    table: Any  # pandas.DataFrame
    out: Path
    ran: int
    reused: int
    summary: dict
    wall_time_s: float


def _error_result(run_id: str, exc: BaseException) -> dict:
    return {"run_id": run_id, "status": "error", "message": f"{type(exc).__name__}: {exc}", "t_end": math.nan,
            "wall_time_s": math.nan}


def _store(runs_dir: Path, run_id: str, params: dict, result: dict) -> None:
    path = runs_dir / f"{run_id}.json"
    tmp = path.with_suffix(f".tmp{os.getpid()}")
    tmp.write_text(json.dumps({"format": FORMAT_VERSION, "run_id": run_id, "params": params, "result": result}))
    os.replace(tmp, path)


def _load_stored(runs_dir: Path, run_id: str) -> dict | None:
    path = runs_dir / f"{run_id}.json"
    try:
        doc = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    if doc.get("run_id") != run_id or doc.get("format") != FORMAT_VERSION:
        return None
    res = doc.get("result")
    if not isinstance(res, dict) or res.get("status") not in ("ok", "diverged"):
        return None  # errors are retried
    return res


def _execute(todo: list[dict], workers: int | None, scheduler: str | None, on_result, progress: bool) -> None:
    """Run ``todo`` (``{"run_id", "params"}``) and call ``on_result(run, result)`` as each finishes."""
    from tqdm.auto import tqdm

    bar = tqdm(total=len(todo), desc="amgc study", unit="run", disable=not progress, dynamic_ncols=True)
    counts = {s: 0 for s in STATUSES}

    def done(run, res):
        on_result(run, res)
        counts[res.get("status", "error")] = counts.get(res.get("status", "error"), 0) + 1
        bar.update(1)
        bar.set_postfix(ok=counts["ok"], diverged=counts["diverged"], error=counts["error"], refresh=False)

    try:
        if not todo:
            return
        if workers == 0 and scheduler is None:  # in this process (debugging)
            for run in todo:
                done(run, execute_run(run["params"]))
            return
        from distributed import Client, LocalCluster, as_completed

        cluster = None
        if scheduler is not None:
            try:
                client = Client(scheduler, timeout="30s")
            except (OSError, TimeoutError, ValueError) as exc:
                raise InputError(f"scheduler: cannot connect to the Dask scheduler at {scheduler!r}: {exc}") from None
        else:
            n = max(1, min(workers or os.cpu_count() or 1, len(todo)))
            cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None,
                                   silence_logs=logging.ERROR)
            client = Client(cluster)
        try:
            futures = {}
            for run in todo:
                fut = client.submit(execute_run, run["params"], key=f"amgc-study-{run['run_id']}", retries=0)
                futures[fut.key] = (fut, run)
            for fut in as_completed([f for f, _ in futures.values()]):
                run = futures[fut.key][1]
                try:
                    res = fut.result()
                except Exception as exc:  # e.g. a worker that died
                    res = _error_result(run["run_id"], exc)
                done(run, res)
                fut.release()
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
    finally:
        bar.close()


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
        stored = _load_stored(runs_dir, r["run_id"])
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
        res = dict(results.get(r["run_id"]) or _error_result(r["run_id"], RuntimeError("no result")))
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


def _tidy(df):
    """Fixed column order: run identity, grid, parameters, status, metrics, plant, timing."""
    lead = ["index", "run_id", "study", "controller", "label", "seed", "sample", "grid_point"]
    tail = ["gains", "status", "message", "t_end"]
    metric_like = [c for c in df.columns if c.startswith(("e_", "tau_")) or c == "min_eig_Lhat"
                   or c.startswith("min_") or c.startswith("max_")]
    plant = [c for c in df.columns if c.startswith("plant.")]
    rest = [c for c in df.columns if c not in lead + tail + metric_like + plant + ["wall_time_s"]]
    grid = [c for c in rest if c.startswith("grid.")]
    params = [c for c in rest if not c.startswith("grid.")]
    order = [c for c in lead if c in df.columns] + grid + params + [c for c in tail if c in df.columns] \
        + metric_like + plant + (["wall_time_s"] if "wall_time_s" in df.columns else [])
    df = df[order].sort_values("index", kind="stable").reset_index(drop=True)
    df["message"] = df["message"].fillna("").astype(str)
    return df


# =============================================================================== summary
def _nan_to_none(x):
    if isinstance(x, dict):
        return {k: _nan_to_none(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_nan_to_none(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def _stats(values) -> dict:
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return {"median": math.nan, "p95": math.nan}
    return {"median": float(np.median(v)), "p95": float(np.percentile(v, 95))}


def summarise(table, spec: StudySpec) -> dict:
    """Per controller (label): status counts, median and 95th percentile of ``e_ss_p`` and
    ``e_rms_p`` over the runs that finished (status ``ok``); per grid point the same medians."""
    doc: dict[str, Any] = {"study": spec.name, "description": spec.description, "seed": spec.seed,
                           "samples": spec.samples, "controllers": {}, "grid": []}
    for c in spec.controllers:
        sub = table[table["label"] == c.label]
        ok = sub[sub["status"] == "ok"]
        entry = {"controller": c.name, "runs": int(len(sub)),
                 **{s: int((sub["status"] == s).sum()) for s in STATUSES}}
        for m in SUMMARY_METRICS:
            entry[m] = _stats(ok[m])
        doc["controllers"][c.label] = entry
        gcols = [f"grid.{a}" for a, _ in spec.grid_axes(c.label)]
        if gcols:
            for gp, g in sub.groupby("grid_point", sort=True):
                gok = g[g["status"] == "ok"]
                doc["grid"].append({"label": c.label, "grid_point": int(gp),
                                    **{col[5:]: float(g[col].iloc[0]) for col in gcols},
                                    "runs": int(len(g)), "diverged": int((g["status"] == "diverged").sum()),
                                    "error": int((g["status"] == "error").sum()),
                                    **{f"{m}_median": _stats(gok[m])["median"] for m in SUMMARY_METRICS}})
    return doc


def _fmt(x) -> str:
    return "–" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f"{x:.4g}"


def summary_markdown(summary: dict) -> str:
    lines = [f"# Study `{summary['study']}`", ""]
    if summary.get("description"):
        lines += [summary["description"], ""]
    lines += [f"{summary.get('runs', '?')} runs (seed {summary['seed']}, {summary['samples']} samples per grid point;"
              f" {summary.get('ran', '?')} ran, {summary.get('reused', '?')} reused from earlier runs)."
              " Statistics over the runs with status `ok`.", "",
              "| controller | runs | ok | diverged | error | e_ss_p median [m] | e_ss_p p95 [m] |"
              " e_rms_p median [m] | e_rms_p p95 [m] |",
              "|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for label, e in summary["controllers"].items():
        lines.append(f"| {label} | {e['runs']} | {e['ok']} | {e['diverged']} | {e['error']} | "
                     f"{_fmt(e['e_ss_p']['median'])} | {_fmt(e['e_ss_p']['p95'])} | "
                     f"{_fmt(e['e_rms_p']['median'])} | {_fmt(e['e_rms_p']['p95'])} |")
    if summary.get("grid"):
        keys = [k for k in summary["grid"][0] if k not in ("label", "grid_point", "runs", "diverged", "error",
                                                            "e_ss_p_median", "e_rms_p_median")]
        allkeys = sorted({k for g in summary["grid"] for k in g} - {"label", "grid_point", "runs", "diverged", "error",
                                                                    "e_ss_p_median", "e_rms_p_median"},
                         key=lambda k: (k not in keys, k))
        lines += ["", "## Grid", "", "| controller | " + " | ".join(allkeys) + " | runs | diverged | error |"
                  " e_ss_p median [m] | e_rms_p median [m] |",
                  "|---|" + "---:|" * (len(allkeys) + 5)]
        for g in summary["grid"]:
            lines.append(f"| {g['label']} | " + " | ".join(_fmt(g.get(k)) for k in allkeys)
                         + f" | {g['runs']} | {g['diverged']} | {g['error']} | {_fmt(g['e_ss_p_median'])} |"
                           f" {_fmt(g['e_rms_p_median'])} |")
    return "\n".join(lines) + "\n"


# =============================================================================== figures
def write_figures(table, spec: StudySpec, out: Path) -> list[Path]:
    """``distributions.png``, ``boxplots.png`` and (with grid axes) ``sensitivity.png``."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    labels = [c.label for c in spec.controllers]
    ok = table[table["status"] == "ok"]
    paths = []

    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for ax, m in zip(axes, SUMMARY_METRICS):  # empirical CDFs: overlay cleanly, any sample size
        drawn = False
        for lab in labels:
            v = np.sort(ok.loc[ok["label"] == lab, m].to_numpy(dtype=float))
            v = v[np.isfinite(v) & (v > 0)]
            if v.size:
                ax.step(np.concatenate([[v[0]], v]), np.arange(v.size + 1) / v.size, where="post",
                        label=f"{lab} (n={v.size})")
                drawn = True
        if drawn:
            ax.set_xscale("log")
            ax.legend(fontsize=8)
        else:
            ax.text(0.5, 0.5, "no finished runs", ha="center", va="center", transform=ax.transAxes)
        ax.set_xlabel(f"{m} [m]")
        ax.set_ylabel("fraction of runs")
        ax.grid(True, alpha=0.3)
    fig.suptitle(f"{spec.name}: empirical distributions (runs with status ok)")
    fig.tight_layout()
    paths.append(out / "distributions.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    fig, axes = plt.subplots(1, 3, figsize=(14, 4))
    for ax, m in zip(axes, (*SUMMARY_METRICS, "tau_rms")):
        data = [ok.loc[ok["label"] == lab, m].to_numpy(dtype=float) for lab in labels]
        data = [d[np.isfinite(d)] for d in data]
        if any(d.size for d in data):
            ax.boxplot([d if d.size else [np.nan] for d in data], tick_labels=labels, showfliers=True)
            if m != "tau_rms" and all((d > 0).all() for d in data if d.size):
                ax.set_yscale("log")
        ax.set_ylabel(f"{m} [{'kN m' if m == 'tau_rms' else 'm'}]")
        ax.tick_params(axis="x", rotation=30)
    counts = ", ".join(f"{lab}: {int(((table['label'] == lab) & (table['status'] != 'ok')).sum())}" for lab in labels)
    fig.suptitle(f"{spec.name}: box plots (status ok); not ok: {counts}")
    fig.tight_layout()
    paths.append(out / "boxplots.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    p = _sensitivity_figure(plt, table, spec, out)
    if p is not None:
        paths.append(p)
    return paths


def _sensitivity_figure(plt, table, spec: StudySpec, out: Path) -> Path | None:
    rows: list[tuple[str, Any]] = []  # ("line", (axis, labels)) | ("heat", label) | ("marginal", label)
    one_d: dict[str, list[str]] = {}
    for c in spec.controllers:
        axes = spec.grid_axes(c.label)
        if len(axes) == 1:
            one_d.setdefault(axes[0][0], []).append(c.label)
        elif len(axes) == 2:
            rows.append(("heat", c.label))
        elif len(axes) > 2:
            rows.append(("marginal", c.label))
    rows = [("line", (a, labs)) for a, labs in one_d.items()] + rows
    if not rows:
        return None
    ncols = max(2, max((len(spec.grid_axes(r[1])) if r[0] == "marginal" else 2) for r in rows))
    fig, axs = plt.subplots(len(rows), ncols, figsize=(5.5 * ncols, 4.2 * len(rows)), squeeze=False)
    for ax in axs.ravel():
        ax.set_visible(False)
    for r, (kind, what) in enumerate(rows):
        if kind == "line":
            axis, labs = what
            values = dict(spec.grid_axes(labs[0]))[axis].values
            for j, m in enumerate(SUMMARY_METRICS):
                ax = axs[r, j]
                ax.set_visible(True)
                for lab in labs:
                    sub = table[table["label"] == lab]
                    med, lo, hi, div = [], [], [], []
                    for v in values:
                        g = sub[sub[f"grid.{axis}"] == v]
                        x = g.loc[g["status"] == "ok", m].to_numpy(dtype=float)
                        x = x[np.isfinite(x)]
                        med.append(np.median(x) if x.size else np.nan)
                        lo.append(np.percentile(x, 5) if x.size else np.nan)
                        hi.append(np.percentile(x, 95) if x.size else np.nan)
                        div.append(int((g["status"] != "ok").sum()))
                    line, = ax.plot(values, med, "o-", label=lab)
                    if spec.samples > 1:
                        ax.fill_between(values, lo, hi, alpha=0.2, color=line.get_color())
                    bad = [v for v, d in zip(values, div) if d]
                    if bad:  # grid values with runs that did not finish: crosses at the bottom
                        ax.plot(bad, [0.03] * len(bad), "x", color=line.get_color(), markersize=9,
                                transform=ax.get_xaxis_transform(), label=f"{lab}: not ok")
                ax.set_xlabel(axis)
                ax.set_ylabel(f"{m} [m] (median" + (", 5-95 %)" if spec.samples > 1 else ")"))
                ax.set_yscale("log")
                ax.legend(fontsize=8)
        elif kind == "heat":
            lab = what
            (ax_name0, V0), (ax_name1, V1) = spec.grid_axes(lab)
            v0, v1 = V0.values, V1.values
            sub = table[table["label"] == lab]
            for j, m in enumerate(SUMMARY_METRICS):
                ax = axs[r, j]
                ax.set_visible(True)
                Z = np.full((len(v0), len(v1)), np.nan)
                notes = [[""] * len(v1) for _ in v0]
                for a, x0 in enumerate(v0):
                    for b, x1 in enumerate(v1):
                        g = sub[(sub[f"grid.{ax_name0}"] == x0) & (sub[f"grid.{ax_name1}"] == x1)]
                        x = g.loc[g["status"] == "ok", m].to_numpy(dtype=float)
                        x = x[np.isfinite(x) & (x > 0)]
                        bad = int((g["status"] != "ok").sum())
                        if x.size:
                            Z[a, b] = np.log10(np.median(x))
                            notes[a][b] = f"{np.median(x):.2g}" + (f"\n{bad} div" if bad else "")
                        else:
                            notes[a][b] = "div" if bad else "–"
                im = ax.imshow(Z, origin="lower", aspect="auto", cmap="viridis")
                zmin, zmax = (np.nanmin(Z), np.nanmax(Z)) if np.isfinite(Z).any() else (0.0, 1.0)
                for a in range(len(v0)):
                    for b in range(len(v1)):
                        light = np.isfinite(Z[a, b]) and (Z[a, b] - zmin) < 0.6 * max(zmax - zmin, 1e-12)
                        ax.text(b, a, notes[a][b], ha="center", va="center", fontsize=7, color="w" if light else "k")
                ax.set_xticks(range(len(v1)), [f"{x:g}" for x in v1])
                ax.set_yticks(range(len(v0)), [f"{x:g}" for x in v0])
                ax.set_xlabel(ax_name1)
                ax.set_ylabel(ax_name0)
                ax.set_title(f"{lab}: log10 median {m} [m]")
                fig.colorbar(im, ax=ax)
        else:
            lab = what
            sub = table[table["label"] == lab]
            for j, (axis, v) in enumerate(spec.grid_axes(lab)):
                ax = axs[r, j]
                ax.set_visible(True)
                med = []
                for x0 in v.values:
                    g = sub[(sub[f"grid.{axis}"] == x0) & (sub["status"] == "ok")]
                    x = g["e_rms_p"].to_numpy(dtype=float)
                    x = x[np.isfinite(x)]
                    med.append(np.median(x) if x.size else np.nan)
                ax.plot(v.values, med, "o-")
                ax.set_xlabel(axis)
                ax.set_ylabel("e_rms_p [m] (median over the other axes)")
                ax.set_yscale("log")
                ax.set_title(lab)
    fig.suptitle(f"{spec.name}: sensitivity over the grid")
    fig.tight_layout()
    path = out / "sensitivity.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def describe_plan(spec: StudySpec, runs: list[dict]) -> str:
    """A short text description of a plan (``amgc study --dry-run``)."""
    lines = [f"study {spec.name!r}: {len(runs)} runs of {spec.run['duration']:g} s ({spec.run['scenario']},"
             f" {spec.run['reference']}, {spec.run['plant']} plant), seed {spec.seed}, {spec.samples} samples"]
    for c in spec.controllers:
        axes = spec.grid_axes(c.label)
        n = sum(1 for r in runs if r["params"]["label"] == c.label)
        grid = " x ".join(f"{a} ({len(v.values)})" for a, v in axes) or "no grid"
        lines.append(f"  {c.label} ({c.name}): {n} runs; grid: {grid}")
    if spec.perturbations:
        lines.append("  perturbations: " + ", ".join(spec.perturbations))
    return "\n".join(lines)
