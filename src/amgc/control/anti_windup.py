"""Anti-windup of the adaptive laws (#11; docs/ADAPTATION.md, "While saturated").

An actuator with an effort limit applies ``clip(tau, -limit, limit)``, not the ``tau`` the
controller computed. On such a tick the tracking error that drives the adaptation no longer
answers to the estimates (the plant did not receive the torque the estimates produced), and
integrating it winds the estimates up: on the benchmark 4R from S1's start with limits at 1.3
times the largest static torque, AMGC adapting through saturation stays saturated 91 % of the
time and ends 4 m off the path, with the estimates pinned on their bound.

The remedy here is *conditional integration*: the adaptation holds on every tick whose
commanded torque exceeds a limit at any joint (``saturation_adaptation="gate"``, the default);
the control law itself is unchanged. ``"ignore"`` adapts through saturation (for comparison).
The controller learns the limits from :meth:`SaturationGate.set_effort_limits`, which
:func:`amgc.sim.closed_loop.simulate` calls with the limits of the run (the robot's effort
limits or ``torque_limit``); without limits nothing is gated.
"""

from __future__ import annotations

import numpy as np

from amgc.control.gains import show
from amgc.errors import InputError

#: How an adaptive law behaves while its torque saturates.
SATURATION_ADAPTATION = ("gate", "ignore")


class SaturationGate:
    """Mixin of the adaptive controllers (AMGC, Slotine-Li, Lee-Kwon-Park): the effort limits,
    the ``saturation_adaptation`` mode and the gate. Call :meth:`_init_saturation` in the
    constructor (after ``self.tau`` exists); subclasses with a compiled copy of the limits
    override :meth:`_sync_effort_limit`."""

    def _init_saturation(self, mode: str) -> None:
        self._effort_limit = np.full(self.robot.dof, np.inf)
        self.saturation_adaptation = mode

    @property
    def saturation_adaptation(self) -> str:
        """``"gate"`` (default: hold the estimates on ticks whose commanded torque exceeds an
        effort limit) or ``"ignore"`` (adapt through saturation)."""
        return self._saturation_adaptation

    @saturation_adaptation.setter
    def saturation_adaptation(self, value) -> None:
        if value not in SATURATION_ADAPTATION:
            raise InputError(f"saturation_adaptation: expected one of {list(SATURATION_ADAPTATION)}, got {value!r}")
        self.__dict__["_saturation_adaptation"] = value
        self._update_gate_flag()

    @property
    def effort_limits(self) -> np.ndarray:
        """The effort limits (n,) [N m or N] the gate compares the commanded torque with
        (``inf``: none); read-only, set by :meth:`set_effort_limits`."""
        out = self._effort_limit.copy()
        out.setflags(write=False)
        return out

    def set_effort_limits(self, limits) -> None:
        """The symmetric effort limits ``|tau_i| <= limits_i`` (scalar or (n,) [N m or N];
        ``None`` or ``inf`` entries: no limit) the controller's torques are saturated at."""
        n = self.robot.dof
        if limits is None:
            lim = np.full(n, np.inf)
        else:
            try:
                lim = np.broadcast_to(np.asarray(limits, dtype=float), (n,)).copy()
            except (TypeError, ValueError):
                raise InputError(f"limits: expected a scalar or {n} effort limits, got {show(limits)}") from None
            if np.any(np.isnan(lim)) or np.any(lim <= 0.0):
                raise InputError(f"limits: expected {n} positive effort limits (inf: none), got {show(lim)}")
        self._effort_limit = lim
        self._update_gate_flag()

    @property
    def gates_saturation(self) -> bool:
        """Whether the gate can act: mode ``"gate"`` and at least one finite limit (kept as a
        flag, set when the mode or the limits change: :meth:`step` reads it every tick)."""
        return self._gates_saturation

    def _update_gate_flag(self) -> None:
        self._gates_saturation = self._saturation_adaptation == "gate" and bool(np.isfinite(self._effort_limit).any())
        self._sync_effort_limit()

    def _sync_effort_limit(self) -> None:
        """Hook: copy the limits where a compiled kernel reads them (:meth:`kernel_effort_limits`)."""

    def kernel_effort_limits(self) -> np.ndarray:
        """The limits (n,) as the compiled kernels read them: a joint's finite limit while the mode
        is ``"gate"``, else 0 (no gate at that joint)."""
        on = self._saturation_adaptation == "gate"
        return np.where(on & np.isfinite(self._effort_limit), self._effort_limit, 0.0)

    def _saturation_gate(self) -> bool:
        """True when this tick's adaptation holds: mode ``"gate"`` and a commanded torque
        ``|tau_i|`` above its limit."""
        return self._saturation_adaptation == "gate" and bool(np.any(np.abs(self.tau) > self._effort_limit))


__all__ = ["SATURATION_ADAPTATION", "SaturationGate"]
