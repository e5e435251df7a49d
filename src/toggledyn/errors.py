"""The exception tree of toggledyn.

Every error raised on bad input derives from :class:`ToggledynError` and from the
matching built-in exception, so callers may catch either.  Messages name the element
at fault, what was given, what was expected and how to fix it.
"""

from __future__ import annotations


class ToggledynError(Exception):
    """Root of all toggledyn errors."""


class ModelError(ToggledynError, ValueError):
    """A model description is invalid (unknown reference, bad value, wrong mobility)."""

    def __init__(self, message: str, element: str | None = None) -> None:
        self.element = element
        super().__init__(f"{element}: {message}" if element else message)


class UnitError(ModelError):
    """A quantity in a model or study file has missing or wrong units."""


class AssemblyError(ToggledynError, RuntimeError):
    """The loop-closure equations cannot be solved at the requested coordinate."""

    def __init__(self, message: str, theta: float | None = None, residual: float | None = None,
                 joint: str | None = None) -> None:
        self.theta = theta
        self.residual = residual
        self.joint = joint
        super().__init__(message)


class LockupError(AssemblyError):
    """The constraint Jacobian is singular: the input coordinate cannot move further."""


class BranchChangeError(AssemblyError):
    """Past a change point the motion could only go on along another assembly branch:
    the velocities would have to jump (an impulse) at the joint named in ``joint``."""


class SimulationError(ToggledynError, RuntimeError):
    """The integration failed (non-finite state, non-positive generalized inertia, ...)."""


class FrictionLockError(SimulationError):
    """Joint friction has no consistent solution at a state: the mechanism self-locks."""


class GuardError(SimulationError):
    """A simulation exceeded its evaluation-count or wall-time guard."""


class OptionError(ToggledynError, ValueError):
    """A command-line option is invalid (out of range, unwritable output, ...)."""


class MissingExtraError(ToggledynError, ImportError):
    """An optional dependency is not installed; the message names the extra to install."""


class OutputError(ToggledynError, OSError):
    """A result file could not be written (disk full, folder vanished, ...)."""
