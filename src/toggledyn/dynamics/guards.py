"""Guards around an adaptive integration: trial stages are not the motion.

An embedded Runge–Kutta method evaluates the right-hand side at *trial* states that
the accepted trajectory may never reach: beyond a fold of the coordinate, past a
change point, inside a region where Coulomb friction has no consistent solution.
:class:`GuardedRhs` wraps a right-hand side so that

* a failure of the model at a trial stage (:data:`TRIAL_FAILURES`: the loop closure
  cannot be assembled, joint friction has no consistent solution, the generalized
  inertia is not positive) and a non-finite derivative return NaN — scipy's step
  control then rejects the step and shrinks it (its error norm is NaN, the step
  factor falls to its minimum) — instead of raising;
* only :meth:`GuardedRhs.confirm`, called on an *accepted* state when the stepper gives
  up, may raise the model's error, and then at a coordinate on the motion;
* every evaluation is counted and the wall time watched: a run past
  :attr:`Limits.max_evaluations` or :attr:`Limits.max_wall_s` ends with
  :class:`GuardError` naming the option, the operation and the state reached —
  never a hang.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from toggledyn.errors import (
    AssemblyError,
    FrictionLockError,
    GuardError,
    LockupError,
    SimulationError,
)

if TYPE_CHECKING:
    from toggledyn.kinematics.path import Path

__all__ = ["REACH_STEPS", "TRIAL_FAILURES", "GuardError", "GuardedRhs", "Limits",
           "check_reach", "describe_coordinate"]

#: model failures that, at a trial stage, only mean "this step is too long"
TRIAL_FAILURES: tuple[type[BaseException], ...] = (AssemblyError, FrictionLockError,
                                                     FloatingPointError, ZeroDivisionError)


#: how far beyond the solved range of a branch a trial stage may lie, in anchor steps of
#: the path (2° each for a revolute coordinate: half a turn)
REACH_STEPS = 90


def check_reach(path: Path, theta: float, where: str, steps: int = REACH_STEPS) -> None:
    """Refuse a trial coordinate ``theta`` (rad or m) far beyond the solved range.

    Reaching θ walks the branch there anchor by anchor, one Newton solve per
    ``path.step``; a trial stage of an embedded Runge–Kutta step taken with a huge
    acceleration can lie thousands of radians off the motion, and that single
    evaluation would take minutes — out of reach of the wall-time guard, which checks
    between evaluations.  More than ``steps`` anchor steps beyond :meth:`Path.range`
    raises :class:`~toggledyn.errors.AssemblyError`, a trial failure: the step shrinks.
    The accepted motion extends the solved range as it goes, so it is never refused.
    """
    lo, hi = path.range()
    reach = steps * path.step
    if theta > hi + reach or theta < lo - reach:
        raise AssemblyError(
            f"{where}: trial coordinate {theta:.6g} lies more than {steps} path steps "
            f"({reach:.3g}) beyond the solved range [{lo:.6g}, {hi:.6g}]", theta=theta)


@dataclass(frozen=True)
class Limits:
    """Guards of one simulation: at most ``max_evaluations`` right-hand-side
    evaluations and ``max_wall_s`` seconds of wall time (both over every phase of the
    run)."""

    max_evaluations: int = 2_000_000
    max_wall_s: float = 120.0

    def __post_init__(self) -> None:
        if not (isinstance(self.max_evaluations, int) and self.max_evaluations > 0):
            raise ValueError(f"max_evaluations must be a positive integer, got "
                             f"{self.max_evaluations!r}")
        if not (self.max_wall_s > 0 and not math.isnan(self.max_wall_s)):
            raise ValueError(f"max_wall_s must be > 0 s, got {self.max_wall_s!r}")


class GuardedRhs:
    """``fn(t, y)`` behind the guards of :class:`Limits` (see the module docstring).

    ``where`` names the operation in messages; ``describe(y)`` renders a state in the
    model's units for messages (default: the raw vector).
    """

    def __init__(self, fn: Callable[[float, np.ndarray], np.ndarray], *, where: str,
                 limits: Limits | None = None,
                 describe: Callable[[np.ndarray], str] | None = None,
                 started: float | None = None,
                 passthrough: tuple[type[BaseException], ...] = (LockupError,)) -> None:
        self.fn = fn
        self.passthrough = passthrough  # errors a caller handles itself (a new lock-up)
        self.where = where
        self.limits = limits or Limits()
        self.describe = describe or (lambda y: f"state {np.array2string(y[:2])}")
        self.evaluations = 0
        self.rejected_trials = 0
        self.last_failure: BaseException | None = None
        self._t0 = time.perf_counter() if started is None else started

    def __call__(self, t: float, y: np.ndarray) -> np.ndarray:
        self.evaluations += 1
        lim = self.limits
        if self.evaluations > lim.max_evaluations:
            raise GuardError(
                f"{self.where}: more than {lim.max_evaluations} right-hand-side evaluations "
                f"(guard max_evaluations) at t = {t:.6g} s, {self.describe(y)}; the motion "
                "creeps (a tolerance too tight for the model, a stiffness far too high, or "
                "chattering at a stop): loosen rtol/atol or raise max_evaluations")
        if self.evaluations % 512 == 0 and time.perf_counter() - self._t0 > lim.max_wall_s:
            raise GuardError(
                f"{self.where}: the simulation ran longer than {lim.max_wall_s:g} s of wall "
                f"time (guard max_wall_s) and reached t = {t:.6g} s, {self.describe(y)}; "
                "loosen rtol/atol, shorten t_end or raise max_wall_s")
        if not np.all(np.isfinite(y)):
            self.rejected_trials += 1
            return np.full_like(y, np.nan)
        try:
            out = self.fn(t, y)
        except self.passthrough:
            raise
        except TRIAL_FAILURES as exc:
            self.rejected_trials += 1
            self.last_failure = exc
            return np.full_like(y, np.nan)
        if not np.all(np.isfinite(out)):
            self.rejected_trials += 1
            self.last_failure = SimulationError(
                f"{self.where}: the equations of motion give a non-finite derivative at "
                f"t = {t:.6g} s, {self.describe(y)} (component "
                f"{int(np.flatnonzero(~np.isfinite(out))[0])})")
            return np.full_like(out, np.nan)
        return out

    def confirm(self, t: float, y: np.ndarray, message: str) -> SimulationError:
        """The error to raise when the stepper gave up at the accepted state (t, y):
        the model's own failure there when it fails there (self-locking, assembly), else
        the last trial failure that stopped every step beyond it."""
        try:
            out = self.fn(t, y)
        except self.passthrough:
            raise
        except TRIAL_FAILURES as exc:
            return SimulationError(f"{self.where}: at t = {t:.6g} s, {self.describe(y)}: "
                                   f"{exc}")
        if not np.all(np.isfinite(out)):
            return SimulationError(f"{self.where}: the state at t = {t:.6g} s, "
                                   f"{self.describe(y)} gives a non-finite derivative")
        why = f": {self.last_failure}" if self.last_failure is not None else ""
        return SimulationError(
            f"{self.where}: the motion cannot be continued past t = {t:.6g} s, "
            f"{self.describe(y)} ({message}); every step beyond fails{why}")


def describe_coordinate(names: list[str], revolute: list[bool], *,
                        rates: bool = True) -> Callable[[np.ndarray], str]:
    """A state formatter for messages: each assembly's coordinate in the model's units
    (degrees for a revolute coordinate, millimetres for a sliding one) and, with
    ``rates``, its rate."""
    n = len(names)

    def describe(y: np.ndarray) -> str:
        parts = []
        for k in range(n):
            th, om = float(y[k]), float(y[n + k])
            if revolute[k]:
                text = f"{names[k]} = {math.degrees(th):.6g} deg"
                rate = f" ({math.degrees(om):.6g} deg/s)"
            else:
                text, rate = f"{names[k]} = {th * 1e3:.6g} mm", f" ({om * 1e3:.6g} mm/s)"
            parts.append(text + rate if rates else text)
        return ", ".join(parts)
    return describe


class Watchdog:
    """One daemon thread that ends compiled runs past their wall-time guard: a run arms
    it with its deadline and its stop flag (a one-element int array the kernel polls;
    the kernel releases the GIL), the thread sets the flag to 1 when the deadline
    passes, and the run disarms it when it ends.  Arming and disarming cost a lock and
    a notify — a fresh ``threading.Timer`` per run started a thread each time, a
    millisecond of a run that itself takes a fraction of one."""

    def __init__(self) -> None:
        self._cv = threading.Condition()
        self._armed: dict[int, tuple[float, np.ndarray]] = {}
        self._next = 0
        self._wake = math.inf  # when the thread next looks (monotonic s)
        self._thread: threading.Thread | None = None

    def arm(self, seconds: float, flag: np.ndarray) -> int:
        """Set ``flag[0] = 1`` once ``seconds`` (wall) have passed, unless disarmed;
        returns the token for :meth:`disarm`."""
        with self._cv:
            self._next += 1
            token = self._next
            deadline = time.monotonic() + float(seconds)
            self._armed[token] = (deadline, flag)
            if self._thread is None or not self._thread.is_alive():
                self._thread = threading.Thread(target=self._watch, name="toggledyn-watchdog",
                                                daemon=True)
                self._thread.start()
            elif deadline < self._wake:  # sooner than the thread looks: wake it
                self._cv.notify()
        return token

    def disarm(self, token: int) -> None:
        """Forget the deadline of ``token`` (a run that ended in time)."""
        with self._cv:
            self._armed.pop(token, None)

    def _watch(self) -> None:
        with self._cv:
            while True:
                now = time.monotonic()
                for token, (deadline, flag) in list(self._armed.items()):
                    if deadline <= now:
                        flag[0] = 1
                        del self._armed[token]
                self._wake = min((d for d, _ in self._armed.values()), default=now + 3600.0)
                self._cv.wait(timeout=max(self._wake - now, 1e-3))


#: the process's watchdog of compiled runs (:meth:`TabulatedOperation.run`)
WATCHDOG = Watchdog()
