"""Planning: every run of a study as a small dict of parameters with a stable id (common random
numbers per spec key), the checks that need the robot, and the ``--dry-run`` description.

Part of :mod:`amgc.experiments.study` (see its docstring for the whole pipeline).
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import zlib
from pathlib import Path
from typing import Any

import numpy as np

from amgc.errors import InputError
from amgc.experiments.study.spec import (
    FORMAT_VERSION,
    ControllerSpec,
    StudySpec,
    StudySpecError,
    Value,
    _candidates,
    count_runs,
)


def check_controllers_and_reference(spec: StudySpec, robot) -> None:
    """What needs the robot, before anything runs: every controller's gains (unknown keys,
    and the constant and grid values against the controller's declared constraints,
    :mod:`amgc.control.gains`) and the reference with its ``reference_options``; a problem
    is a :class:`StudySpecError` naming the key."""
    from amgc.control.gains import Gain
    from amgc.control.registry import controller_class

    for i, c in enumerate(spec.controllers):
        where = f"{spec.source}: controllers[{i}].gains"
        declared = getattr(controller_class(c.name), "GAINS", None)
        if declared is None:
            continue
        try:
            declared.check_keys(c.gains)
        except InputError as exc:
            raise StudySpecError(f"{where}: {exc}") from None
        for g, v in c.gains.items():
            gain: Gain = declared[g]
            for x in (_candidates(v) if isinstance(v, Value) else [v]):
                try:
                    gain.validate(jsonable(x), robot)
                except InputError as exc:  # InputTypeError is a TypeError: both named here
                    raise StudySpecError(f"{where}.{exc}") from None
                except TypeError as exc:
                    raise StudySpecError(f"{where}.{exc}") from None
    try:
        run_reference(robot, spec.robot, spec.run)
    except TypeError as exc:  # an unknown keyword of the reference
        raise StudySpecError(f"{spec.source}: run.reference_options: {exc}") from None
    except InputError as exc:
        raise StudySpecError(f"{spec.source}: run.reference_options: {exc}") from None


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


def jsonable(x):
    """``x`` with numpy arrays and scalars turned into lists and Python numbers (JSON-ready)."""
    if isinstance(x, dict):
        return {k: jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist())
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
        r = (
            float(np.asarray(f["radius"].scaled(resolve("payload.radius", f["radius"])), dtype=float))
            if "radius" in f
            else 0.0
        )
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
                x = (
                    v.scaled(v.const)
                    if (v.kind == "const" and np.ndim(v.const) == 1)
                    else v.scaled(resolve(f"measurement.{k}", v))
                )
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
            raise StudySpecError(
                f"{spec.source}: perturbations.measurement.delay_ticks: expected a whole number >= 0, got {d!r}"
            )
        meas["delay_ticks"] = int(d)
        cols["measurement.delay_ticks"] = int(d)
        meas["seed"] = int(np.random.SeedSequence(
            spec.seed, spawn_key=(resolve.sample, zlib.crc32(b"perturbations.measurement.noise"))).generate_state(1)[0])
        cols["measurement.seed"] = meas["seed"]
        measurement = meas
    if "saturation" in P:
        v = P["saturation"]["torque_limit"]
        lim = (
            v.scaled(v.const)
            if (v.kind == "const" and np.ndim(v.const) == 1)
            else v.scaled(resolve("saturation.torque_limit", v))
        )
        if np.ndim(lim) == 1 and len(lim) != n:
            raise StudySpecError(
                f"{spec.source}: perturbations.saturation.torque_limit: expected a number or {n} values, got {len(lim)}"
            )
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
    return jsonable(plant), jsonable(measurement), cols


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
    return jsonable(gains), cols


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
    check_controllers_and_reference(spec, robot)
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
    return runs


_ROBOTS: dict[str, Any] = {}


_REFERENCES: dict[str, Any] = {}


def cached_robot(robot_params: dict):
    """The robot of a study's ``robot`` parameters (:func:`build_robot`), built once per process."""
    key = json.dumps(robot_params, sort_keys=True)
    if key not in _ROBOTS:
        _ROBOTS[key] = build_robot(robot_params)
    return _ROBOTS[key]


def contact_setup(robot, robot_params: dict, run: dict):
    """The contact scenario's setup (surface, path, reference, desired force) of a study run
    (issue 16), cached per robot; ``None`` for a free-space scenario."""
    from amgc.experiments.contact_tasks import CONTACT_SCENARIOS, make_setup

    if run["scenario"] not in CONTACT_SCENARIOS:
        return None
    key = json.dumps(["contact", robot_params, run["scenario"]], sort_keys=True)
    if key not in _REFERENCES:
        _REFERENCES[key] = make_setup(run["scenario"], robot)
    return _REFERENCES[key]


def run_reference(robot, robot_params: dict, run: dict):
    """The reference of a study run: the contact scenario's (:func:`contact_setup`) or the named
    one with its options (a default home for the homed references), cached per robot and options."""
    from amgc.sim.references import default_home, make_reference

    setup = contact_setup(robot, robot_params, run)
    if setup is not None:
        return setup.reference
    key = json.dumps([robot_params, run["reference"], run["reference_options"]], sort_keys=True)
    if key not in _REFERENCES:
        opts = dict(run["reference_options"])
        if run["reference"] in ("pose-circle", "joint-sine") and "q_home" not in opts:
            opts["q_home"] = default_home(robot)
        _REFERENCES[key] = make_reference(run["reference"], robot, **opts)
    return _REFERENCES[key]


def describe_plan(spec: StudySpec, runs: list[dict] | None = None) -> str:
    """A short text description of a plan (``amgc study --dry-run``): from the counts alone
    when ``runs`` is not given (cheap for any size)."""
    def count(label: str) -> int:
        if runs is not None:
            return sum(1 for r in runs if r["params"]["label"] == label)
        return math.prod(len(v.values) for _, v in spec.grid_axes(label)) * spec.samples

    total = len(runs) if runs is not None else count_runs(spec)
    lines = [f"study {spec.name!r}: {total} runs of {spec.run['duration']:g} s ({spec.run['scenario']},"
             f" {spec.run['reference']}, {spec.run['plant']} plant), seed {spec.seed}, {spec.samples} samples"]
    for c in spec.controllers:
        axes = spec.grid_axes(c.label)
        n = count(c.label)
        grid = " x ".join(f"{a} ({len(v.values)})" for a, v in axes) or "no grid"
        lines.append(f"  {c.label} ({c.name}): {n} runs; grid: {grid}")
    if spec.perturbations:
        lines.append("  perturbations: " + ", ".join(spec.perturbations))
    return "\n".join(lines)

