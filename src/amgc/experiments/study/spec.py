"""The study file: value specs (constants, grids, distributions), the parsed :class:`StudySpec`
and every check that needs no robot (keys, types, signs, sizes).

Part of :mod:`amgc.experiments.study` (see its docstring for the whole pipeline).
"""

from __future__ import annotations

import hashlib
import math
import os
import tomllib
import warnings
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from amgc.errors import InputError

#: Bumped when the meaning of a run's parameters changes (part of every run id).
FORMAT_VERSION = 1


#: Status values of a row.
STATUSES = ("ok", "diverged", "error")


#: Metrics summarised per controller.
SUMMARY_METRICS = ("e_ss_p", "e_rms_p")


#: Largest number of runs a study may plan (``AMGC_STUDY_MAX_RUNS`` overrides): refused before
#: anything is allocated, so that a typo like ``samples = 1000000000`` costs nothing.
MAX_RUNS = 1_000_000


#: Default per-run wall-time limit [s] (``run.timeout``): a run still going after it becomes
#: an ``error`` row (checked at the simulation's progress reports, every 500 ticks).
DEFAULT_TIMEOUT_S = 3600.0


#: A study name: letters, digits, ``.``, ``_``, ``-`` (it names the output directory, which
#: must stay inside ``results/``).
_NAME = __import__("re").compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,99}")


class StudySpecError(InputError):
    """A study file is invalid; the message names the file and the offending key."""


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
             "velocity_bound", "plant_wrench_diagnostics", "timeout",
             "plant_density")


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

    _check_keys(
        doc, "", ("study", "robot", "run", "controllers", "perturbations"), err, required=("study", "controllers")
    )
    study = _table(doc, "study", err)
    _check_keys(study, "study", ("name", "description", "seed", "samples"), err, required=("name",))
    name = study["name"]
    if not isinstance(name, str) or not name.strip():
        raise err("study.name", f"expected a non-empty string, got {name!r}")
    if not _NAME.fullmatch(name.strip()) or ".." in name:
        raise err("study.name", "expected letters, digits, '.', '_' or '-' (it names the output directory"
                                f" results/study-NAME and must stay inside it), got {name!r}")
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
    contact = _check_contact_run(scenario, run_doc, is_4r, err)  # issue 16: plate-press / table-press
    if scenario not in SCENARIOS and not contact:
        raise err("run.scenario", f"expected one of {[*SCENARIOS, *CONTACT_SCENARIOS]}, got {scenario!r}")
    reference = run_doc.get("reference", scenario if contact else "circle" if is_4r else "pose-circle")
    if reference not in REFERENCE_NAMES and not contact:
        raise err("run.reference", f"expected one of {list(REFERENCE_NAMES)}, got {reference!r}")
    ref_opts = run_doc.get("reference_options", {})
    if not isinstance(ref_opts, dict):
        raise err("run.reference_options", f"expected a table of keyword arguments, got {ref_opts!r}")
    duration = run_doc.get("duration", scenario_duration(scenario) if contact else SCENARIOS[scenario].duration)
    if not _is_number(duration) or duration <= 0:
        raise err("run.duration", f"expected a positive number of seconds, got {duration!r}")
    if contact and duration <= T_APPROACH + T_RAMP:
        raise err(
            "run.duration",
            f"expected more than the approach and the force ramp of {scenario}"
            f" ({T_APPROACH + T_RAMP:g} s: the contact metrics start after them), got {duration!r}",
        )
    plant = run_doc.get("plant", "mujoco" if contact else "native")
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
    if duration < dt:
        raise err("run.duration", f"expected at least one control period (dt = {dt:g} s), got {duration!r}")
    from amgc.sim.closed_loop import max_run_bytes, run_bytes

    need, limit = run_bytes(duration / dt + 1, 8), max_run_bytes()
    if need > limit:
        raise err("run.duration", f"{duration:g} s at dt = {dt:g} s needs about {need / 2**30:.3g} GiB of records"
                                  f" per run; the bound is {limit / 2**30:.3g} GiB")
    timeout = run_doc.get("timeout", DEFAULT_TIMEOUT_S)
    if not _is_number(timeout) or timeout <= 0:
        raise err("run.timeout", f"expected a positive number of seconds, got {timeout!r}")
    run = {"scenario": scenario, "reference": reference, "reference_options": ref_opts, "duration": float(duration),
           "plant": plant, "dt": float(dt), "substeps": substeps, "velocity_bound": float(vbound),
           "plant_wrench_diagnostics": pwd}
    if "timeout" in run_doc:  # only when given: run ids of older studies stay the same
        run["timeout"] = float(timeout)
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
        if contact and c["name"] not in CONTACT_CONTROLLERS:
            raise err(f"{where}.name", f"expected one of {list(CONTACT_CONTROLLERS)} for the contact scenario"
                                       f" {scenario!r}, got {c['name']!r}")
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
    spec = StudySpec(name.strip(), description, seed, samples, robot, run, tuple(controllers), perturbations,
                     source, text)
    total, limit = count_runs(spec), max_runs()
    if total > limit:
        raise err("study.samples", f"the study has {total:.4g} runs (controllers x grid points x samples);"
                                   f" the bound is {limit} (AMGC_STUDY_MAX_RUNS)")
    _check_values(spec, err)
    return spec


# ============================== issue 16: contact scenarios in study files ==========================
from amgc.experiments.contact_tasks import (  # noqa: E402  (light: numpy and the model only)
    CONTACT_CONTROLLERS,
    CONTACT_SCENARIOS,
    T_APPROACH,
    T_RAMP,
    scenario_duration,
)


def _check_contact_run(scenario, run_doc: dict, is_4r: bool, err) -> bool:
    """Whether ``run.scenario`` is a contact scenario (``plate-press`` needs the benchmark 4R,
    ``table-press`` an arm given by URDF); its reference is the scenario's own path."""
    if scenario not in CONTACT_SCENARIOS:
        return False
    if scenario == "plate-press" and not is_4r:
        raise err("run.scenario", "plate-press is the benchmark 4R's (robot.name = 'heavy4r'); an arm of a URDF"
                                  " takes table-press")
    if scenario == "table-press" and is_4r:
        raise err("run.scenario", "table-press needs an arm with >= 6 joints (robot.urdf and robot.tip);"
                                  " the 4R takes plate-press")
    for key in ("reference", "reference_options"):
        if key in run_doc and (key == "reference_options" or run_doc[key] != scenario):
            raise err(f"run.{key}", f"a contact scenario follows its own path ({scenario}); leave {key} out")
    return True


def max_runs() -> int:
    """The bound on a study's run count (:data:`MAX_RUNS`, or ``AMGC_STUDY_MAX_RUNS``)."""
    env = os.environ.get("AMGC_STUDY_MAX_RUNS")
    return int(float(env)) if env else MAX_RUNS


def count_runs(spec: StudySpec) -> int:
    """Runs of the study (controllers x grid points x samples), without planning them."""
    return sum(math.prod(len(v.values) for _, v in spec.grid_axes(c.label)) * spec.samples
               for c in spec.controllers)


#: Perturbation parameters and the sign they need (constants, grid values and the support of
#: uniform / loguniform / choice distributions are checked when the file is read).
_SIGNS = {("density", "scale"): "positive", ("inertia", "scale"): "positive",
          ("saturation", "torque_limit"): "positive", ("payload", "mass"): "nonnegative",
          ("payload", "mass_fraction"): "nonnegative", ("payload", "radius"): "nonnegative",
          ("friction", "viscous"): "nonnegative", ("friction", "coulomb"): "nonnegative",
          ("measurement", "noise_q"): "nonnegative", ("measurement", "noise_dq"): "nonnegative",
          ("measurement", "delay_ticks"): "nonnegative", ("congruence", "sigma"): "nonnegative"}


def _candidates(v: Value) -> list:
    """The values ``v`` can take that are known before drawing: its constant, its grid values,
    the ends of a uniform / loguniform support, a choice's values (all scaled)."""
    if v.kind == "const":
        return [v.scaled(v.const)]
    if v.kind == "grid":
        return [v.scaled(x) for x in v.values]
    p = v.params
    if v.distribution in ("uniform", "loguniform"):
        return [v.scaled(p["low"]), v.scaled(p["high"])]
    if v.distribution == "choice":
        return [v.scaled(x) for x in p["values"]]
    return []


def _check_values(spec: StudySpec, err) -> None:
    """Signs of the perturbation values that are known before drawing."""
    for pname, fields in spec.perturbations.items():
        for k, v in fields.items():
            sign = _SIGNS.get((pname, k))
            if sign is None or not isinstance(v, Value):
                continue
            for x in _candidates(v):
                a = np.asarray(x, dtype=float)
                if np.any(a <= 0) if sign == "positive" else np.any(a < 0):
                    what = "positive" if sign == "positive" else "non-negative"
                    raise err(f"perturbations.{pname}.{k}", f"expected {what} values, got {x!r}")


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

