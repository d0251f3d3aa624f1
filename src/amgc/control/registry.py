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


def make_controller(name: str, robot: Robot, *, dt: float | None = None, **gains) -> Controller:
    """A controller called ``name`` for the model ``robot`` with optional ``gains`` (checked
    by the controller's declared :class:`~amgc.control.gains.GainSet`: an unknown key is an
    :class:`~amgc.errors.InputError` naming it and the accepted ones).

    ``dt`` is the control period [s] the controller will run at: gains not given get the
    robot-scaled defaults for that period (:mod:`amgc.control.defaults`; the constructors
    assume 1 ms), and the adaptive controllers get it as their step."""
    from amgc.errors import InputTypeError

    cls = controller_class(name)
    if not isinstance(robot, Robot):
        raise InputTypeError(f"robot: expected an amgc Robot, got {type(robot).__name__}")
    spec = getattr(cls, "GAINS", None)
    if spec is not None:
        spec.check_keys(gains)
    if dt is not None:  # #11: defaults for this control period
        from amgc.control.defaults import default_gains

        if spec is not None and "dt" in spec.names:
            gains.setdefault("dt", dt)
        scaled = default_gains(name, robot, dt)
        if gains.get("Kv_per_inertia") is not None:
            scaled.pop("Kv", None)
        gains = {**scaled, **gains}
    return cls(robot, **gains)
