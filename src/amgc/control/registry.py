"""Controllers by name, for the CLI, the reproduction and studies."""

from __future__ import annotations

from importlib import import_module

from amgc.control.base import Controller
from amgc.errors import UnknownNameError
from amgc.model.robot import Robot

#: name -> (module, class) of every registered controller (imported on first use).
_CLASSES: dict[str, tuple[str, str]] = {
    "mgc": ("amgc.control.mgc", "ModularGeometricController"),
    "amgc": ("amgc.control.amgc", "AdaptiveModularGeometricController"),
    "vdc": ("amgc.control.vdc", "VirtualDecompositionController"),
    "gic": ("amgc.control.gic", "GeometricImpedanceController"),
    "ctc": ("amgc.control.computed_torque", "ComputedTorque"),
    "slotine-li": ("amgc.control.adaptive_baselines", "SlotineLiController"),
    "lee-natural": ("amgc.control.adaptive_baselines", "NaturalAdaptiveController"),
}


def controller_class(name: str) -> type[Controller]:
    """The class of the controller called ``name``, else :class:`UnknownNameError`."""
    if not isinstance(name, str) or name not in _CLASSES:
        raise UnknownNameError(f"controller: expected one of {list(_CLASSES)}, got {name!r}")
    module, cls = _CLASSES[name]
    return getattr(import_module(module), cls)


def _factory(name: str):
    def make(robot: Robot, **kw) -> Controller:
        return controller_class(name)(robot, **kw)

    make.__name__ = f"_{name.replace('-', '_')}"
    return make


#: name -> factory ``f(robot, **gains)``.
CONTROLLERS = {name: _factory(name) for name in _CLASSES}


def make_controller(name: str, robot: Robot, **gains) -> Controller:
    """A controller called ``name`` for the model ``robot`` with optional ``gains`` (checked
    by the controller's declared :class:`~amgc.control.gains.GainSet`: an unknown key is an
    :class:`~amgc.errors.InputError` naming it and the accepted ones)."""
    from amgc.errors import InputTypeError

    cls = controller_class(name)
    if not isinstance(robot, Robot):
        raise InputTypeError(f"robot: expected an amgc Robot, got {type(robot).__name__}")
    spec = getattr(cls, "GAINS", None)
    if spec is not None:
        spec.check_keys(gains)
    return cls(robot, **gains)
