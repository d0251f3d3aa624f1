"""One validation layer for controller gains: every controller declares its gains here.

A controller class sets ``GAINS = GainSet("name", Gain(...), ...)`` and its constructor calls
``GAINS.resolve(robot, Kv=Kv, ...)``: each gain is parsed by its *kind* (the shapes it
accepts and the array it becomes), checked against its *constraint* (the sign or
definiteness the closed loop's stability argument needs), and replaced by its *default*
when not given (``None``). Every error is an :class:`~amgc.errors.InputError` /
:class:`~amgc.errors.InputTypeError` naming the gain, what was expected and what came.

Kinds (``n`` = the robot's joint count):

====================  ==============================================  ===================
kind                  accepted                                        result
====================  ==============================================  ===================
``"scalar"``          a number                                        ``float``
``"joint"``           a number (every joint) or (n,)                  (n,) array
``"body6"``           (6,) (every body) or (n, 6)                     (n, 6) array
``"body_matrix6"``    a number ``k`` (``k 1_6``), (6,) diagonal,      (n, 6, 6) array
                      (6, 6) (every body) or (n, 6, 6)
``"matrix3"``,        a number ``k`` (``k 1``), (m,) diagonal or      (m, m) array
``"matrix6"``         (m, m)
``"choice"``          one of ``choices`` (strings)                    the string
``"flag"``            ``True`` / ``False``                            ``bool``
``"object"``          anything; ``parse(name, value, robot)`` checks  what ``parse`` says
====================  ==============================================  ===================

Constraints: ``"positive"`` (every entry > 0), ``"nonnegative"`` (>= 0), ``"spd"``
(symmetric positive definite), ``"psd"`` (symmetric positive semi-definite), ``"any"``
(finite). Booleans are refused for numeric kinds (``True`` is not a gain of 1), and so are
complex numbers, strings and non-finite entries.

A default is a value, or a callable ``default(robot, resolved)`` of the robot and the gains
resolved so far (declaration order), so a robot-scaled default is one declaration:
``Gain("Kv", "body_matrix6", "spd", default=lambda robot, g: ...)``, and a new option is one
line: ``Gain("law", "choice", choices=("a", "b"), default="a")``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from amgc.errors import InputError, InputTypeError, UnknownGainError

#: Marks a gain without a default (it must be given).
REQUIRED = object()

_KINDS = ("scalar", "joint", "body6", "body_matrix6", "matrix3", "matrix6", "choice", "flag", "object")
_CONSTRAINTS = ("positive", "nonnegative", "spd", "psd", "any")
_EXPECT = {
    "positive": "positive values", "nonnegative": "non-negative values",
    "spd": "a symmetric positive definite matrix", "psd": "a symmetric positive semi-definite matrix",
    "any": "finite values",
}


def show(value, limit: int = 80) -> str:
    """A short ``repr`` of ``value`` for error messages (arrays as lists, cut at ``limit``)."""
    if isinstance(value, np.ndarray):
        text = np.array2string(value, threshold=12, separator=", ", max_line_width=10**6)
    else:
        text = repr(value)
    text = " ".join(text.split())
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _has_bool(value) -> bool:
    if isinstance(value, (bool, np.bool_)):
        return True
    if isinstance(value, np.ndarray):
        return value.dtype == bool
    if isinstance(value, (list, tuple)):
        return any(_has_bool(v) for v in value)
    return False


def as_real(name: str, value, expect: str) -> np.ndarray:
    """``value`` as a float64 array of any shape; :class:`InputTypeError` for booleans,
    strings, complex numbers and anything not numeric, naming ``name`` and ``expect``."""
    if _has_bool(value):
        raise InputTypeError(f"{name}: expected {expect}, got the boolean {show(value)} (a gain is a number)")
    if isinstance(value, (str, bytes)):
        raise InputTypeError(f"{name}: expected {expect}, got the string {show(value)}")
    try:
        arr = np.asarray(value)
        if arr.dtype.kind == "c":
            raise InputTypeError(f"{name}: expected {expect} (real), got the complex {show(value)}")
        if arr.dtype.kind not in "iuf":
            arr = arr.astype(float)  # e.g. object arrays of numbers; fails on anything else
            if arr.dtype.kind not in "f":
                raise TypeError
        return np.asarray(arr, dtype=float)
    except (TypeError, ValueError, OverflowError) as exc:
        raise InputTypeError(f"{name}: expected {expect}, got {type(value).__name__} {show(value)}") from exc


def _finite(name: str, arr: np.ndarray, raw) -> np.ndarray:
    if not np.all(np.isfinite(arr)):
        bad = tuple(int(i) for i in np.argwhere(~np.isfinite(arr))[0])
        where = f" at index {bad}" if bad else ""
        raise InputError(f"{name}: expected finite values, got {arr[bad]}{where} (value {show(raw)})")
    return arr


def _shape_error(name: str, accepted: str, arr: np.ndarray, raw) -> InputError:
    return InputError(f"{name}: expected {accepted}, got shape {arr.shape} (value {show(raw)})")


def check_constraint(name: str, arr: np.ndarray, constraint: str, raw=None) -> np.ndarray:
    """Check ``arr`` (entries, or the trailing square matrices for ``spd`` / ``psd``) against
    ``constraint``; returns ``arr`` or raises :class:`InputError` naming ``name``."""
    raw = arr if raw is None else raw
    if constraint in ("positive", "nonnegative"):
        bad = arr <= 0.0 if constraint == "positive" else arr < 0.0
        if np.any(bad):
            i = tuple(int(j) for j in np.argwhere(bad)[0])
            raise InputError(f"{name}: expected {_EXPECT[constraint]}, got {arr[i]} at index {i}"
                             f" (value {show(raw)})")
    elif constraint in ("spd", "psd"):
        mats = arr.reshape((-1,) + arr.shape[-2:])
        for k, K in enumerate(mats):
            label = f"{name}[{k}]" if arr.ndim == 3 else name
            scale = max(1.0, float(np.abs(K).max()))
            asym = float(np.abs(K - K.T).max())
            if asym > 1e-9 * scale:
                raise InputError(f"{label}: expected a symmetric matrix, got asymmetry {asym:.3g}"
                                 f" (value {show(raw)})")
            lo = float(np.linalg.eigvalsh(0.5 * (K + K.T)).min())
            if lo <= 0.0 if constraint == "spd" else lo < -1e-12 * scale:
                raise InputError(f"{label}: expected {_EXPECT[constraint]}, got smallest eigenvalue"
                                 f" {lo:.6g} (value {show(raw)})")
    return arr


@dataclass(frozen=True)
class Gain:
    """One declared gain (or option) of a controller: ``name``, ``kind``, ``constraint``,
    ``default`` (a value, a callable ``default(robot, resolved)``, ``None`` for "absent"
    or :data:`REQUIRED`), ``choices`` (kind ``"choice"``), ``parse`` (kind ``"object"``:
    ``parse(name, value, robot)``), ``doc`` (with units)."""

    name: str
    kind: str
    constraint: str = "any"
    default: Any = REQUIRED
    choices: tuple = ()
    parse: Callable | None = None
    doc: str = ""

    def __post_init__(self):
        if self.kind not in _KINDS:
            raise ValueError(f"Gain {self.name}: unknown kind {self.kind!r}")
        if self.constraint not in _CONSTRAINTS:
            raise ValueError(f"Gain {self.name}: unknown constraint {self.constraint!r}")

    @property
    def expectation(self) -> str:
        """What the gain accepts, in words (for messages and ``--help`` texts)."""
        k, c = self.kind, _EXPECT[self.constraint]
        return {
            "scalar": f"a finite number ({c})",
            "joint": f"a number or an (n,) array ({c})",
            "body6": f"a (6,) or (n, 6) array ({c})",
            "body_matrix6": f"a number, (6,), (6, 6) or (n, 6, 6) ({c})",
            "matrix3": f"a number, (3,) or (3, 3) ({c})",
            "matrix6": f"a number, (6,) or (6, 6) ({c})",
            "choice": f"one of {list(self.choices)}",
            "flag": "true or false",
            "object": self.doc or "a valid value",
        }[k]

    def validate(self, value, robot):
        """The parsed, checked value of this gain for ``robot``."""
        name, kind = self.name, self.kind
        if kind == "choice":
            if not isinstance(value, str) or value not in self.choices:
                raise InputError(f"{name}: expected one of {list(self.choices)}, got {show(value)}")
            return value
        if kind == "flag":
            if not isinstance(value, (bool, np.bool_)):
                raise InputTypeError(f"{name}: expected true or false, got {show(value)}")
            return bool(value)
        if kind == "object":
            return self.parse(name, value, robot) if self.parse is not None else value
        arr = as_real(name, value, self.expectation)
        if kind == "scalar":
            if arr.shape != ():
                raise _shape_error(name, "a single number", arr, value)
            return float(check_constraint(name, _finite(name, arr, value), self.constraint, value))
        n = robot.dof
        if kind == "joint":
            if arr.shape == ():
                arr = np.full(n, float(arr))
            elif arr.shape != (n,):
                raise InputError(f"{name}: expected shape ({n},), got shape {arr.shape} (value {show(value)})")
        elif kind == "body6":
            if arr.shape == (6,):
                arr = np.broadcast_to(arr, (n, 6))
            elif arr.shape != (n, 6):
                raise _shape_error(name, f"shape (6,) or ({n}, 6)", arr, value)
        elif kind == "body_matrix6":
            if arr.shape == () or arr.shape == (6,):
                arr = float(arr) * np.eye(6) if arr.shape == () else np.diag(arr)
            if arr.shape == (6, 6):  # one matrix for every body: checked (and named) once
                arr = check_constraint(name, _finite(name, arr, value), self.constraint, value)
                return np.array(np.broadcast_to(arr, (n, 6, 6)))
            if arr.shape != (n, 6, 6):
                raise _shape_error(name, f"shape (6, 6) or ({n}, 6, 6) (or a number, or (6,) diagonal)",
                                   arr, value)
        else:  # matrix3, matrix6
            m = 3 if kind == "matrix3" else 6
            if arr.shape == ():
                arr = float(arr) * np.eye(m)
            elif arr.shape == (m,):
                arr = np.diag(arr)
            elif arr.shape != (m, m):
                raise InputError(f"{name}: expected shape ({m}, {m}), got shape {arr.shape}"
                                 f" (value {show(value)})")
        arr = _finite(name, np.array(arr, dtype=float), value)
        return check_constraint(name, arr, self.constraint, value)


@dataclass(frozen=True)
class GainSet:
    """The gains a controller accepts, in resolution order."""

    controller: str
    gains: tuple[Gain, ...] = field(default=())

    def __init__(self, controller: str, *gains: Gain):
        object.__setattr__(self, "controller", controller)
        object.__setattr__(self, "gains", tuple(gains))

    @property
    def names(self) -> list[str]:
        return [g.name for g in self.gains]

    def __getitem__(self, name: str) -> Gain:
        for g in self.gains:
            if g.name == name:
                return g
        raise KeyError(name)

    def extend(self, controller: str, *gains: Gain) -> GainSet:
        """This set under another controller name, with ``gains`` added (or replacing the
        declarations of the same name, in place)."""
        new = {g.name: g for g in gains}
        kept = [new.pop(g.name, g) for g in self.gains]
        return GainSet(controller, *kept, *new.values())

    def with_default(self, name: str, default) -> GainSet:
        """The same set with ``name``'s default replaced (e.g. a robot-scaled one)."""
        return GainSet(self.controller, *(replace(g, default=default) if g.name == name else g
                                          for g in self.gains))

    def check_keys(self, given: Mapping) -> None:
        """:class:`InputError` naming every key of ``given`` that is not a declared gain,
        with the accepted ones."""
        unknown = [k for k in given if k not in self.names]
        if unknown:
            raise UnknownGainError(f"{self.controller} gains: unknown {'key' if len(unknown) == 1 else 'keys'} "
                             f"{', '.join(map(repr, unknown))}; accepted: {', '.join(self.names)}")

    def resolve(self, robot, **given) -> dict[str, Any]:
        """Every declared gain, parsed and checked (``None`` or absent: its default)."""
        self.check_keys(given)
        out: dict[str, Any] = {}
        for g in self.gains:
            value = given.get(g.name)
            if value is None:
                if g.default is REQUIRED:
                    raise InputError(f"{g.name}: required ({g.expectation}), not given")
                value = g.default(robot, out) if callable(g.default) else g.default
                if value is None:
                    out[g.name] = None
                    continue
            out[g.name] = g.validate(value, robot)
        return out


def scalar_validator(constraint: str) -> Callable[[str, Any], float]:
    """A ``validator(name, value) -> float`` for :class:`~amgc.control.base.ScalarGain`."""
    def validate(name: str, value) -> float:
        return Gain(name, "scalar", constraint).validate(value, None)

    return validate


def controller_gains(name: str) -> GainSet | None:
    """The declared gains of the registered controller ``name`` (``None`` if it declares none)."""
    from amgc.control.registry import controller_class

    return getattr(controller_class(name), "GAINS", None)
