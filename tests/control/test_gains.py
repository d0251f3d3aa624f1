"""The gain validation layer (amgc.control.gains): every controller refuses what its stability
argument excludes, names the gain, and says what it expected and what came."""

from __future__ import annotations

import numpy as np
import pytest

from amgc.control.gains import Gain, GainSet
from amgc.control.registry import CONTROLLERS, controller_class, make_controller
from amgc.errors import InputError, InputTypeError



ASYM = np.eye(6) + np.triu(np.ones((6, 6)), 1)
INDEF = np.diag([1.0, 1.0, 1.0, 1.0, 1.0, -1.0])

# (controller, gains, error type, regex): the cases and their siblings
BAD = [
    # MGC / AMGC: Kv SPD, Gamma > 0, Kz PSD, k_a >= 0
    *[(c, {"Kv": v}, InputError, m) for c in ("mgc", "amgc") for v, m in (
        (-2000.0, r"Kv: expected a symmetric positive definite matrix, got smallest eigenvalue -2000"),
        (0.0, r"Kv: expected a symmetric positive definite"),
        (INDEF, r"Kv: expected a symmetric positive definite.*-1"),
        (ASYM, r"Kv: expected a symmetric matrix, got asymmetry"),
        (np.nan, r"Kv: expected finite values, got nan"),
        (np.ones((5, 5)), r"Kv: expected shape \(6, 6\) or \(4, 6, 6\).*got shape \(5, 5\)"),
    )],
    *[(c, {"Kv": True}, InputTypeError, r"Kv: expected .*got the boolean True") for c in ("mgc", "amgc", "vdc")],
    *[(c, {"Gamma": g}, InputError, m) for c in ("mgc", "amgc") for g, m in (
        ([30, 30, 30, 20, 0.0, 10], r"Gamma: expected positive values, got 0.0 at index \(0, 4\)"),
        ([30, 30, 30, 20, -0.1, 10], r"Gamma: expected positive values"),
        ([1.0, 2.0], r"Gamma: expected shape \(6,\) or \(4, 6\), got shape \(2,\)"),
    )],
    *[(c, {"Kz": -1.0}, InputError, r"Kz: expected a symmetric positive semi-definite") for c in ("mgc", "amgc")],
    *[(c, {"k_a": -1.0}, InputError, r"k_a: expected non-negative values") for c in ("mgc", "amgc", "vdc")],
    ("mgc", {"Kv": "abc"}, InputTypeError, r"Kv: expected .*got the string 'abc'"),
    ("mgc", {"Kv": 1 + 2j}, InputTypeError, r"Kv: expected .*complex"),
    ("mgc", {"Kv": [1, "a"]}, InputTypeError, r"Kv: expected"),
    ("mgc", {"Kv": {"a": 1}}, InputTypeError, r"Kv: expected"),
    ("mgc", {"Kv": 2000.0, "Kv_per_inertia": 5.0}, InputError, r"Kv or Kv_per_inertia, not both"),
    ("mgc", {"Kv_per_inertia": True}, InputTypeError, r"Kv_per_inertia: .*boolean"),
    ("mgc", {"plant_wrench_diagnostics": 1}, InputTypeError, r"plant_wrench_diagnostics: expected true or false"),
    # AMGC adaptation
    ("amgc", {"gamma": 0.0}, InputError, r"gamma: expected positive values, got 0.0"),
    ("amgc", {"gamma": -1.0}, InputError, r"gamma: expected positive"),
    ("amgc", {"gamma": True}, InputTypeError, r"gamma: .*boolean"),
    ("amgc", {"sigma": -0.1}, InputError, r"sigma: expected non-negative"),
    ("amgc", {"sigma": np.inf}, InputError, r"sigma: expected finite"),
    ("amgc", {"update": "rk4"}, InputError, r"update: expected one of \['exp', 'euler'\]"),
    ("amgc", {"dt": 0.0}, InputError, r"dt: expected positive"),
    ("amgc", {"L0": np.ones((3, 4, 4))}, InputError, r"L0: expected \(4, 4, 4\) pseudo-inertias"),
    ("amgc", {"true_robot": "x"}, InputTypeError, r"true_robot: expected an amgc Robot"),
    # Slotine-Li / Lee-Kwon-Park
    *[(c, g, e, m) for c in ("slotine-li", "lee-natural") for g, e, m in (
        ({"Kv": -2000.0}, InputError, r"Kv: expected a symmetric positive definite"),
        ({"Kv": ASYM}, InputError, r"Kv: expected a symmetric matrix"),
        ({"Kv": True}, InputTypeError, r"Kv: .*boolean"),
        ({"gamma": 0.0}, InputError, r"gamma: expected positive"),
        ({"gamma": -1e4}, InputError, r"gamma: expected positive"),
        ({"sigma": -1.0}, InputError, r"sigma: expected non-negative"),
        ({"Lambda": [1.0, 1.0, 0.0, 1.0]}, InputError, r"Lambda: expected positive values, got 0.0 at index \(2,\)"),
        ({"Lambda": np.ones(3)}, InputError, r"Lambda: expected shape \(4,\), got shape \(3,\)"),
    )],
    # CTC: kp, kd > 0
    ("ctc", {"kp": -9.0, "kd": -6.0}, InputError, r"kp: expected positive values, got -9.0"),
    ("ctc", {"kd": -6.0}, InputError, r"kd: expected positive values, got -6.0"),
    ("ctc", {"kp": 0.0}, InputError, r"kp: expected positive"),
    ("ctc", {"kp": True}, InputTypeError, r"kp: .*boolean"),
    ("ctc", {"kd": [1.0, np.nan, 1.0, 1.0]}, InputError, r"kd: expected finite values, got nan at index \(1,\)"),
    # VDC and GIC (already refused these; same layer now)
    ("vdc", {"lam": -1.0}, InputError, r"lam: expected positive"),
    ("vdc", {"Kv": -np.eye(6)}, InputError, r"Kv: expected a symmetric positive definite"),
    ("vdc", {"coriolis": 3}, InputError, r"coriolis: expected one of"),
    ("gic", {"K_p": 0.0}, InputError, r"K_p: expected a symmetric positive definite"),
    ("gic", {"K_R": -1.0}, InputError, r"K_R: expected a symmetric positive definite"),
    ("gic", {"K_d": [1, 1, 1, 1, 1, np.inf]}, InputError, r"K_d: expected finite values"),
    ("gic", {"K_d": False}, InputTypeError, r"K_d: .*boolean"),
]


@pytest.mark.parametrize("name, gains, error, match", BAD, ids=[f"{c}-{'-'.join(g)}" for c, g, _, _ in BAD])
def test_bad_gains_are_refused_with_the_gain_named(name, gains, error, match, robot):
    with pytest.raises(error, match=match):
        make_controller(name, robot, **gains)


@pytest.mark.parametrize("name", list(CONTROLLERS))
def test_unknown_keys_are_named_with_the_accepted_ones(name, robot):
    accepted = controller_class(name).GAINS.names
    with pytest.raises(InputError, match=rf"{name} gains: unknown keys 'foo', 'Kvv'; accepted: ") as info:
        make_controller(name, robot, foo=1, Kvv=2)
    assert all(a in str(info.value) for a in accepted)


@pytest.mark.parametrize("name", list(CONTROLLERS))
def test_every_controller_declares_its_gains_and_defaults_resolve(name, robot):
    cls = controller_class(name)
    assert isinstance(cls.GAINS, GainSet)
    ctrl = make_controller(name, robot)  # the defaults pass their own constraints
    assert ctrl.gains()


def test_scalar_gain_attributes_refuse_bools_after_construction(robot):
    ctrl = make_controller("amgc", robot)
    with pytest.raises(InputTypeError, match="gamma"):
        ctrl.gamma = True
    with pytest.raises(InputError, match="sigma"):
        ctrl.sigma = -1.0


def test_valid_forms_broadcast(robot):
    a = make_controller("mgc", robot, Kv=[1, 2, 3, 4, 5, 6])
    assert np.allclose(a.Kv[2], np.diag([1, 2, 3, 4, 5, 6]))
    b = make_controller("ctc", robot, kp=np.int64(4), kd=[1, 2, 3, 4])
    assert np.allclose(b.kp, 4.0) and np.allclose(b.kd, [1, 2, 3, 4])
    c = make_controller("mgc", robot, Kz=0.0)  # PSD: zero is allowed for the diagnostics weight
    assert np.all(c.Kz == 0.0)


def test_declaring_a_gain_and_a_default_is_one_line(robot):
    spec = GainSet("demo", Gain("k", "joint", "positive", default=lambda robot, g: float(robot.dof)))
    assert np.allclose(spec.resolve(robot)["k"], 4.0)
    spec2 = spec.extend("demo2", Gain("law", "choice", choices=("a", "b"), default="a"))
    assert spec2.resolve(robot, law="b")["law"] == "b"
    spec3 = spec2.with_default("k", 2.0)
    assert np.allclose(spec3.resolve(robot)["k"], 2.0)
    with pytest.raises(InputError, match=r"law: expected one of \['a', 'b'\], got 'c'"):
        spec2.resolve(robot, law="c")
