"""Controllers by name, for the CLI, the reproduction and studies."""

from __future__ import annotations

from collections.abc import Callable

from amgc.control.base import Controller
from amgc.errors import UnknownNameError
from amgc.model.robot import Robot


def _mgc(robot: Robot, **kw) -> Controller:
    from amgc.control.mgc import ModularGeometricController

    return ModularGeometricController(robot, **kw)


def _ctc(robot: Robot, **kw) -> Controller:
    from amgc.control.computed_torque import ComputedTorque

    return ComputedTorque(robot, **kw)


def _vdc(robot: Robot, **kw) -> Controller:
    from amgc.control.vdc import VirtualDecompositionController

    return VirtualDecompositionController(robot, **kw)


def _gic(robot: Robot, **kw) -> Controller:
    from amgc.control.gic import GeometricImpedanceController

    return GeometricImpedanceController(robot, **kw)


def _amgc(robot: Robot, **kw) -> Controller:
    from amgc.control.amgc import AdaptiveModularGeometricController

    return AdaptiveModularGeometricController(robot, **kw)


def _slotine_li(robot: Robot, **kw) -> Controller:
    from amgc.control.adaptive_baselines import SlotineLiController

    return SlotineLiController(robot, **kw)


def _lee_natural(robot: Robot, **kw) -> Controller:
    from amgc.control.adaptive_baselines import NaturalAdaptiveController

    return NaturalAdaptiveController(robot, **kw)


CONTROLLERS: dict[str, Callable[..., Controller]] = {"mgc": _mgc, "amgc": _amgc, "vdc": _vdc, "gic": _gic, "ctc": _ctc,
                                                  "slotine-li": _slotine_li, "lee-natural": _lee_natural}


#: Controllers whose constructor takes the control period ``dt`` (their adaptation step).
_TAKES_DT = ("amgc", "slotine-li", "lee-natural")


def make_controller(name: str, robot: Robot, *, dt: float | None = None, **gains) -> Controller:
    """A controller called ``name`` for the model ``robot`` with optional ``gains``.

    ``dt`` is the control period [s] the controller will run at: gains not given get the
    robot-scaled defaults for that period (:mod:`amgc.control.defaults`; the constructors
    assume 1 ms), and the adaptive controllers get it as their step."""
    try:
        factory = CONTROLLERS[name]
    except KeyError:
        raise UnknownNameError(f"controller: expected one of {list(CONTROLLERS)}, got {name!r}") from None
    if dt is not None:
        from amgc.control.defaults import default_gains

        if name in _TAKES_DT:
            gains.setdefault("dt", dt)
        gains = {**default_gains(name, robot, dt), **gains}
    return factory(robot, **gains)
