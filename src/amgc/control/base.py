"""The one small interface every controller implements.

A controller owns its model of the robot (which may differ from the plant's: the adaptive
study keeps the nominal model while the plant's densities are scaled), is reset once before
a run, and is called once per control tick with the measured joint state and the desired
joint trajectory sample; it returns joint torques and keeps the tick's diagnostics.
"""

from __future__ import annotations

import functools
import math
from abc import ABC, abstractmethod
from typing import Any, Callable, NamedTuple

import numpy as np

from amgc.model.robot import Robot


class CompiledTick(NamedTuple):
    """A controller's compiled tick: the one way compiled code (:mod:`amgc.sim.fast_loop`)
    calls a controller, returned by :meth:`Controller.compiled_tick`.

    - ``step``: the tick kernel, a numba dispatcher of signature
      :data:`amgc.compiled.core.TICK` ``(P, S, q, dq, q_d, dq_d, ddq_d) -> status``
      (``0`` = done; anything else: call ``finish``);
    - ``P``: its constants (2-D C-contiguous float64), ``S``: its state (1-D C-contiguous
      writable float64). The controller's ``tau`` and every array of ``diagnostics()`` are
      views of ``S``, so the caller reads them from ``S`` by offset;
    - ``power``: the power-flow kernel :data:`amgc.compiled.core.POWER` ``(S, F) -> status``
      that :meth:`observe_plant_wrench` runs (MGC/AMGC), or ``None``;
    - ``finish(t, status, q, dq, q_d, dq_d, ddq_d) -> tau``: what ``step`` does after the
      kernel returned ``status != 0`` (convert/validate and retry, the reference step, the
      reference adaptation...; raises what ``step`` raises).
    """

    step: Any
    P: np.ndarray
    S: np.ndarray
    power: Any
    finish: Callable


#: What a compiled tick must cover: a class that defines one of these after (below) the class
#: that defines ``compiled_tick`` changes the law the kernel computes, and is not run compiled.
COMPILED_TICK_COVERS = ("step", "step_reference", "diagnostics", "observe_plant_wrench")


def compiled_tick_applies(controller) -> bool:
    """Whether ``controller.compiled_tick()`` computes what its ``step`` does: the class that
    defines ``compiled_tick`` is also the most derived one defining each of
    :data:`COMPILED_TICK_COVERS` (a subclass changing the law without a new kernel runs the
    Python path)."""
    from amgc.compiled import binding_covers

    return binding_covers(controller, "compiled_tick", COMPILED_TICK_COVERS)


class Controller(ABC):
    """Base class: ``reset()``, then ``step(...)`` once per tick, ``diagnostics()`` after it.

    Subclasses set ``name`` and fill ``self._diag`` (a dict of preallocated arrays) in
    ``step``; ``diagnostics()`` returns views that the next ``step`` overwrites.
    """

    name: str = "controller"

    def __init__(self, robot: Robot):
        self.robot = robot
        self.tau = np.zeros(robot.dof)
        self._diag: dict[str, np.ndarray] = {}

    def reset(self) -> None:
        """Return to the initial controller state (adaptive estimates, filters, ...)."""

    @abstractmethod
    def step(
        self,
        t: float,
        q: np.ndarray,
        dq: np.ndarray,
        q_d: np.ndarray,
        dq_d: np.ndarray,
        ddq_d: np.ndarray,
    ) -> np.ndarray:
        """Joint torques (n,) [N m or N] for the measured ``q, dq`` and the desired
        ``q_d, dq_d, ddq_d`` (n,) at time ``t`` [s]."""

    def diagnostics(self) -> dict[str, np.ndarray]:
        """The last tick's diagnostics: name -> array of fixed shape (views; copy to keep)."""
        return self._diag

    def gains(self) -> dict:
        """The controller's gains, JSON-serialisable (for reports)."""
        return {}

    def compiled_tick(self) -> CompiledTick | None:
        """The controller's compiled tick (:class:`CompiledTick`), or ``None`` when it has none
        or runs its reference path (``AMGC_DISABLE_JIT``). A subclass that overrides
        ``step``, ``step_reference``, ``diagnostics`` or ``observe_plant_wrench`` must define
        ``compiled_tick`` too (:func:`compiled_tick_applies`)."""
        return None

    def __init_subclass__(cls, **kwargs):
        """Every ``step_reference`` a subclass defines goes through :meth:`_checked_step`, so
        both paths name a bad input the same way."""
        super().__init_subclass__(**kwargs)
        ref = cls.__dict__.get("step_reference")
        if ref is not None and not getattr(ref, "_checked", False):
            @functools.wraps(ref)
            def step_reference(self, t, q, dq, q_d, dq_d, ddq_d):
                return self._checked_step(functools.partial(ref, self), t, q, dq, q_d, dq_d, ddq_d)

            step_reference._checked = True
            cls.step_reference = step_reference

    def _screen_inputs(self, q, dq, q_d, dq_d, ddq_d) -> None:
        """Raise the :class:`~amgc.errors.InputError` / :class:`~amgc.errors.InputTypeError`
        naming the first bad input of a tick (in the order ``q, dq, q_d, dq_d, ddq_d``: wrong
        shape or type, complex, non-finite, or past :data:`amgc._validation.MAX_JOINT_STATE`,
        ``MAX_JOINT_EFFORT`` for ``ddq_d``); nothing if they are all good. Called only when a
        tick failed or returned non-finite torques, so the happy path pays nothing."""
        from amgc._validation import MAX_JOINT_EFFORT, MAX_JOINT_STATE, screen_joint_inputs

        b = MAX_JOINT_STATE
        screen_joint_inputs(self.robot.dof, (("q", q, b), ("dq", dq, b), ("q_d", q_d, b), ("dq_d", dq_d, b),
                                             ("ddq_d", ddq_d, MAX_JOINT_EFFORT)))

    def _checked_step(self, step, t, q, dq, q_d, dq_d, ddq_d):
        """``step(t, q, dq, q_d, dq_d, ddq_d)``, with any failure or non-finite torque traced
        back to the input that caused it (:meth:`_screen_inputs`) before it is re-raised."""
        try:
            tau = step(t, q, dq, q_d, dq_d, ddq_d)
        except Exception:
            self._screen_inputs(q, dq, q_d, dq_d, ddq_d)
            raise
        if not math.isfinite(sum(tau.tolist())):  # NaN/inf propagate; ~10x cheaper than tau.sum()
            self._screen_inputs(q, dq, q_d, dq_d, ddq_d)
        return tau


class ScalarGain:
    """A validated scalar gain attribute: stored as ``_<name>`` and handed to the owner's
    ``_set_scalar(name, value)``, which also copies it into the compiled path's constants."""

    def __init__(self, validator, doc: str):
        self.validator = validator
        self.__doc__ = doc

    def __set_name__(self, owner, name: str) -> None:
        self.name = name

    def __get__(self, obj, objtype=None):
        return self if obj is None else obj.__dict__["_" + self.name]

    def __set__(self, obj, value) -> None:
        obj._set_scalar(self.name, self.validator(self.name, value))


def tick_period(name: str, value) -> int:
    """A :class:`ScalarGain` validator: ``value`` as a whole number of ticks ``>= 1``."""
    from amgc.errors import InputError, InputTypeError

    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise InputTypeError(f"{name}: expected an integer number of ticks, got {type(value).__name__}")
    if value < 1:
        raise InputError(f"{name}: expected an integer >= 1, got {value}")
    return int(value)


class TrueDiagnosticsPeriod:
    """The period of an adaptive controller's distance diagnostics against the true model
    (``bregman`` and, for AMGC, ``riemannian_distance``, ``lambda_max_ratio``): evaluated on ticks
    ``0, k, 2k, ...`` since ``reset`` (a countdown ``_true_countdown`` (1,), in the compiled
    tick's buffers where there are some) and held in between. ``k`` is a :class:`ScalarGain`: the
    subclass's ``_set_scalar`` keeps the kernel's copy."""

    true_diagnostics_every = ScalarGain(
        tick_period,
        """``k`` (integer >= 1, default 1: every tick). A record kept at every ``m``-th tick
        (``SimulationResult.decimated(m)``) holds the same numbers for any ``k`` that divides ``m``
        (but for a last sample off that grid); the estimates, the law and every other diagnostic
        do not depend on it. ``amgc reproduce`` sets it to the decimation of the runs it saves
        (docs/DECISIONS.md, "Distances against the true model in the study").""")

    def _true_due(self) -> bool:
        """Whether this tick evaluates the distances (a true model attached, the countdown at 0)."""
        return self.L_true is not None and self._true_countdown[0] <= 0.0

    def _count_tick(self) -> None:
        """One tick on the countdown (the compiled ticks count alike: ``mgc.count_tick``)."""
        c = self._true_countdown
        c[0] = self._true_diagnostics_every - 1.0 if c[0] <= 0.0 else c[0] - 1.0


class CompiledStep:
    """Mixin for controllers with a compiled step: ``step`` runs the kernel bound by
    :meth:`_bind_fast` (derived state, rebuilt after unpickling, absent when the JIT is disabled
    with ``AMGC_DISABLE_JIT=1``) and falls back to :meth:`step_reference`, the pure-numpy path.
    """

    _fast = None

    def _bind_fast(self):
        """The bound compiled step (an object with ``step(t, q, dq, q_d, dq_d, ddq_d)``) or ``None``."""
        return None

    def _attach_fast(self) -> None:
        """Bind the compiled step unless the JIT is disabled."""
        from amgc.compiled import jit_disabled_by_environment

        self._fast = None if jit_disabled_by_environment() else self._bind_fast()

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        state.pop("_fast", None)
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._attach_fast()

    def step(self, t, q, dq, q_d, dq_d, ddq_d):
        fast = self._fast
        return self._checked_step(self.step_reference if fast is None else fast.step, t, q, dq, q_d, dq_d, ddq_d)

    def compiled_tick(self) -> CompiledTick | None:
        """:class:`CompiledTick` of the bound step (no power flows); ``finish`` runs the
        reference step, as :meth:`step` does when the kernel refuses a tick. Concrete classes
        that define ``step_reference`` re-declare it (``compiled_tick = CompiledStep.compiled_tick``)
        to state that their kernel computes it."""
        fast = self._fast
        if fast is None:
            return None

        def finish(t, status, q, dq, q_d, dq_d, ddq_d):
            return fast.reference(t, q, dq, q_d, dq_d, ddq_d)

        return CompiledTick(fast.kernel, fast.K, fast.W, None, finish)
