"""Exceptions raised by amgc.

Every error on bad input subclasses :class:`ValueError` or :class:`TypeError` and says which
argument was wrong, what was expected and what came, so that a mistake surfaces where it is
made and never as a NaN later.
"""

from __future__ import annotations


class AmgcError(Exception):
    """Base class of all amgc errors."""


class InputError(AmgcError, ValueError):
    """An argument has the wrong shape, a non-finite value, or an invalid value."""


class InputTypeError(AmgcError, TypeError):
    """An argument has the wrong type."""


class URDFError(InputError):
    """A URDF cannot be turned into an amgc serial-chain model."""


class NotASerialChainError(URDFError):
    """The URDF (or the requested base..tip path) is not a serial chain."""


class UnsupportedJointError(URDFError):
    """A joint type other than revolute, continuous, prismatic or fixed was met."""


class UnknownNameError(InputError):
    """A link, joint, frame, controller or reference name does not exist."""


class UnknownGainError(UnknownNameError, TypeError):
    """A gain the controller does not have (a ``TypeError`` too, like an unknown keyword)."""


class WorkspaceError(InputError):
    """A reference leaves the reachable workspace or passes too close to a singularity."""


class ResultFileError(InputError):
    """A stored result (``SimulationResult.load``) or study run file is missing, damaged or
    inconsistent; the message names the file and the member."""


class UnsupportedFeatureError(URDFError):
    """A model feature amgc does not simulate (e.g. URDF mimic joints); the message names it."""


class DivergenceError(AmgcError, RuntimeError):
    """A simulation left the admissible state set (non-finite or past a bound).

    ``result`` holds everything computed up to the failing tick; ``time`` is the
    simulation time [s] of the failure and ``where`` says which quantity failed.
    """

    def __init__(self, message: str, *, time: float, where: str, result=None):
        super().__init__(message)
        self.time = time
        self.where = where
        self.result = result
