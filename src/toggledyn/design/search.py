"""Bracketing the boundary between failing and succeeding designs along one factor.

:func:`bracket_boundary` finds, by bisection (or multisection when several designs can
be evaluated at once), the least value of a scalar at which a yes/no ``predicate``
holds, assuming it fails below some boundary and holds above it (more closing energy
closes a mechanism that less energy does not).  The result is a :class:`Bracket`: a
value that fails and one that succeeds, no farther apart than the tolerance.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from toggledyn.errors import ToggledynError


class BracketError(ToggledynError, ValueError):
    """The search interval does not contain a boundary (both ends fail or both succeed)."""


@dataclass(frozen=True)
class Bracket:
    """The boundary lies between ``lo_fails`` (predicate false) and ``hi_ok`` (true).

    ``tol``: the tolerance asked for (``hi_ok − lo_fails ≤ tol`` on success);
    ``evaluations``: every (value, outcome) in evaluation order; ``monotone``: False when
    an evaluation contradicted the assumed order (a success below a failure), in which
    case the bracket is the lowest fail→success transition seen.
    """

    lo_fails: float
    hi_ok: float
    tol: float
    evaluations: tuple[tuple[float, bool], ...]
    monotone: bool = True

    @property
    def width(self) -> float:
        """``hi_ok − lo_fails``."""
        return self.hi_ok - self.lo_fails

    @property
    def midpoint(self) -> float:
        return 0.5 * (self.lo_fails + self.hi_ok)


def bracket_boundary(predicate: Callable[[float], bool], lo: float, hi: float, tol: float, *,
                     predicate_many: Callable[[Sequence[float]], Sequence[bool]] | None = None,
                     points_per_round: int = 1, max_rounds: int = 200) -> Bracket:
    """Bracket the least value in ``[lo, hi]`` at which ``predicate`` holds.

    Parameters
    ----------
    predicate: value → True (succeeds) / False (fails); expected false at ``lo`` and
        true at ``hi``.
    lo, hi: the search interval (``lo < hi``), in the units of the value.
    tol: the bracket width to reach (> 0, same units).
    predicate_many: optional batch version (values → outcomes), used for the two ends
        and for rounds of ``points_per_round`` interior points (multisection: each
        round shrinks the bracket by ``points_per_round + 1``).
    max_rounds: bound on the number of rounds.

    Raises
    ------
    BracketError: when both ends fail or both succeed, naming the values.
    """
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise BracketError(f"the search interval needs finite lower < upper, got [{lo!r}, "
                           f"{hi!r}]")
    if not (math.isfinite(tol) and tol > 0):
        raise BracketError(f"the tolerance must be a number > 0, got {tol!r}")
    k = max(1, int(points_per_round))
    log: list[tuple[float, bool]] = []

    def many(xs: Sequence[float]) -> list[bool]:
        outs = (list(predicate_many(xs)) if predicate_many is not None
                else [bool(predicate(x)) for x in xs])
        outs = [bool(o) for o in outs]
        log.extend(zip(xs, outs, strict=True))
        return outs

    ok_lo, ok_hi = many([lo, hi])
    if ok_lo and ok_hi:
        raise BracketError(f"the design already succeeds at the lower end {lo:g} of the "
                           f"search interval: lower the lower bound to bracket the boundary")
    if not ok_lo and not ok_hi:
        raise BracketError(f"the design fails even at the upper end {hi:g} of the search "
                           f"interval: raise the upper bound (or check the success criterion)")
    monotone = True
    if ok_lo and not ok_hi:
        raise BracketError(f"the design succeeds at the lower end {lo:g} and fails at the "
                           f"upper end {hi:g}: the search expects failure below the boundary "
                           "and success above it")
    a, b = lo, hi
    rounds = 0
    while b - a > tol and rounds < max_rounds:
        rounds += 1
        n = k
        xs = [a + (b - a) * (i + 1) / (n + 1) for i in range(n)]
        outs = many(xs)
        pts = [(a, False), *zip(xs, outs, strict=True), (b, True)]
        # the lowest fail -> success transition
        for (x0, o0), (x1, o1) in itertools.pairwise(pts):
            if not o0 and o1:
                a, b = x0, x1
                break
        if any(o0 and not o1 for (_, o0), (_, o1) in itertools.pairwise(pts)):
            monotone = False
    return Bracket(a, b, tol, tuple(log), monotone)
