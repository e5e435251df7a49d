"""The tabulated coupled engine: many designs of one geometry, fast.

A design study of a breaker varies spring preloads and stiffnesses, friction
coefficients, restitutions and stop positions, but not the linkage.  Every kinematic
quantity the coupled engine (:mod:`toggledyn.dynamics.coupled`) solves for at each
instant is then the same function of each assembly's coordinate θₖ for every design:

* the generalized inertia Iₖ(θ) and Cₖ(θ) = ½ dIₖ/dθ, gravity's moment and potential;
* the position P(θ) and coefficient dP/dθ of every point a spring, damper or contact
  acts on, the angle of every joint that carries a torsion spring, the value and
  coefficient of every hard-stop channel and travel channel, and each body's kinetic
  coefficient;
* with friction, the *reaction maps*: the joint multipliers per unit force at each
  such point (λ = J⁻ᵀ Q is linear in the loads), per unit θ'' and θ'², per unit
  friction action at each joint, and each joint's relative rate.

:class:`TabulatedOperation` tabulates all of these once, on a uniform grid of each
assembly's coordinate (cubic splines), and the compiled kernel
(:mod:`toggledyn.dynamics._kernel`) integrates the coupled equations of motion of any
design from them: the force laws, Coulomb friction (consistent with the reactions,
solved by fixed-point iteration at every evaluation, as the coupled engine does) and
every event rule of the coupled engine, with an adaptive Dormand–Prince 5(4) method.

The grid's node count is error-controlled: the branch is first followed over a coarse
grid (the spacing of every 8th node of the finest grid, 1201 nodes per ±90°), the
splines' midpoint error there at twice that spacing (through every other coarse state,
against the states between) gives, by the fourth-power law of a cubic spline's error,
the spacing at which every column meets :data:`TABLE_TOL` (2e-9 of its block's
magnitude) — at most the finest grid, which stays where the error is not in that
regime (next to a lock-up or a fold).  Smooth single-assembly linkages get 350–950
nodes, a body sliding on a fixed guide the coarse grid's 151.

The tables are built for all nodes at once: each assembly is assembled at its drawing,
its branch is followed by batched continuation over the coarse grid and then solved at
every node from the quintic Hermite curves through those states (most nodes take no
Newton iteration; :meth:`~toggledyn.kinematics.batch.BatchKinematics.march`, Newton's
method row by row in compiled code), every column is computed for all nodes in a few
array operations (:mod:`toggledyn.kinematics.batch`), the splines by one compiled
tridiagonal solve — about 4–6 ms of CPU for a bundled single-assembly example and
15 ms for the reference breaker's closing (``benchmarks/bench_tables.py``), so a design
that changes the geometry gets tables of its own
(:func:`toggledyn.design.fast.tables_for_design`).  :func:`table_errors` is their error
control against the exact provider: every column against a position solve and the
per-state coefficients at each midpoint between the nodes.

Stop conditions on position-level channels (the coordinate, body and point
coordinates, joint coordinates) are kernel conditions on their tabulated channel at an
absolute level: a terminal one ends the run with status ``"stop"``, another logs a mark
at every crossing, as the exact engines do.

What it does not model it refuses with :class:`TabulationError` (applied forces
and torques, tabulated spring laws, stop conditions on velocity- or force-level
channels, spring channels on hard stops; and
in :meth:`TabulatedOperation.params`, a design of another geometry than the tables');
a design that leaves the tabulated range of an assembly's coordinate comes back with
status ``"range"``.  The design studies run such designs with the coupled engine
instead and say so (:mod:`toggledyn.design.fast`).

Agreement with the coupled engine is a test (``tests/validation/test_tabulated.py``),
and so is agreement of the tables with the exact provider for geometric variants
(``tests/validation/test_fast_tables.py``).
"""

from __future__ import annotations

import hashlib
import logging
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np
from numba import njit
from scipy.interpolate import CubicSpline

from toggledyn.dynamics import _kernel as kern
from toggledyn.dynamics import warm
from toggledyn.dynamics.coupled import (
    CONTACT_LAWS,
    CoupledOperation,
    _channel_bodies,
    needs_coupled,
    partition,
)
from toggledyn.dynamics.generalized import Dynamics
from toggledyn.dynamics.guards import WATCHDOG
from toggledyn.dynamics.kinetostatics import Kinetostatics
from toggledyn.errors import LockupError, ModelError
from toggledyn.kinematics.batch import BatchKinematics, GridStates, _hermite5
from toggledyn.kinematics.channels import coefficient, evaluate, joint_coordinate
from toggledyn.kinematics.system import KinState, System
from toggledyn.model.channels import Channel, parse_output
from toggledyn.model.elements import (
    Damper,
    Force,
    HardStop,
    Mechanism,
    Operation,
    Prismatic,
    RotaryDamper,
    Spring,
    StopCondition,
    Torque,
    TorsionSpring,
    joint_rubs,
)

STATUS = {kern.ST_TEND: "t_end", kern.ST_REST: "rest", kern.ST_LOCKUP: "lockup",
          kern.ST_STUCK: "stuck",
          kern.ST_STALLED: "stalled", kern.ST_MAXEV: "max_events", kern.ST_RANGE: "range",
          kern.ST_SELFLOCK: "selflock", kern.ST_START: "start", kern.ST_MAXSTEP: "max_steps",
          kern.ST_FAILED: "failed", kern.ST_WALL: "wall", kern.ST_STOP: "stop"}


_log = logging.getLogger("toggledyn")

#: non-empty once the kernel's machine code is known to be loaded or in numba's cache
#: (:func:`toggledyn.dynamics._kernel.needs_compile`, which reads the cache's index
#: from disk while no run has loaded it: tables built before any run ask once)
_KERNEL_READY: list[bool] = []


class TabulationError(ModelError):
    """The model or the design has something the tabulated engine does not model."""


#: the channel kinds a stop condition may watch in the kernel: position-level channels
#: the tables carry as splines of an assembly's coordinate
STOP_CHANNELS = ("theta", "body", "point", "joint")


def stop_unsupported(mech: Mechanism, stop: StopCondition) -> str | None:
    """None when the kernel can watch stop condition ``stop`` (a position-level channel
    the tables carry: ``theta``, ``body.*``, ``point.*``, ``joint.*.coordinate``), else
    why not, as a sentence naming the condition."""
    kind = parse_output(mech, stop.output, f"stop condition {stop.label}").kind
    if kind in STOP_CHANNELS:
        return None
    what = ("a velocity" if kind == "omega" else
            "a spring force or length" if kind == "spring" else f"a {kind} channel")
    return (f"stop condition {stop.label}: {stop.output} is {what}, which the tables do "
            "not carry (the kernel watches position-level channels: theta, body, point, "
            "joint coordinate)")


def unsupported(mech: Mechanism, op: Operation,
                stops: Sequence[StopCondition] | None = None) -> str | None:
    """The declared capability of the tabulated engine: None when it models operation
    ``op`` of ``mech`` with the stop conditions ``stops`` (default: the operation's),
    else the first element it does not model, as a sentence."""
    for s in (op.stops if stops is None else stops):
        why = stop_unsupported(mech, s)
        if why is not None:
            return why
    for f in mech.forces:
        if isinstance(f, Force | Torque):
            return (f"{type(f).__name__.lower()} {f.name}: applied forces and torques are "
                    "not tabulated")
        if isinstance(f, Spring) and f.table:
            return f"spring {f.name}: force-deflection tables are not tabulated"
    for hs in mech.hard_stops:
        if hs.output.startswith("spring."):
            return f"hard stop {hs.name}: a spring channel is not tabulated"
    return None


#: geometry keys and digests of recent mechanisms, by (id, operation); each entry holds
#: its (frozen) mechanism, so the id cannot be reused while the entry lives
_KEYS: dict[tuple[int, str], tuple[Mechanism, tuple, list[str]]] = {}
#: repr texts of recent key parts (the bodies and operations tuples a model's designs
#: share), by id; each entry holds its (immutable) part
_REPRS: dict[int, tuple[object, str]] = {}
#: how many entries each of the two memos keeps
_MEMO = 32


def geometry_key(mech: Mechanism, operation: str) -> tuple:
    """A value that is equal for two mechanisms exactly when the tabulated engine may
    share its tables between them: bodies (mass, inertia, points), joints without their
    friction data, ground, gravity, the operations, and the topology of the force
    elements, contacts and hard stops (not their laws) — but tables of an assembly
    without friction take no design with friction on it
    (:meth:`TabulatedOperation.friction_fits`).  Memoized by the identity of the
    (immutable) mechanism: a design's tables_for, tables_for_design and params ask for
    the key of the same object."""
    return _key_entry(mech, operation)[1]


def geometry_digest(mech: Mechanism, operation: str) -> str:
    """The sha256 hex digest of ``repr(geometry_key(mech, operation))`` (what keys
    the tables caches), memoized like the key; the repr of a part the mechanism shares
    with a recent one (its bodies, its operations) is taken from a memo by identity."""
    entry = _key_entry(mech, operation)
    if not entry[2]:
        parts = []
        for part in entry[1]:
            hit = _REPRS.get(id(part))
            if hit is None or hit[0] is not part:
                if len(_REPRS) >= _MEMO:
                    _REPRS.pop(next(iter(_REPRS)))
                hit = _REPRS[id(part)] = (part, repr(part))
            parts.append(hit[1])
        # the repr of a tuple of several items, written out from its items' reprs
        entry[2].append(hashlib.sha256(("(" + ", ".join(parts) + ")").encode()).hexdigest())
    return entry[2][0]


def _key_entry(mech: Mechanism, operation: str) -> tuple[Mechanism, tuple, list[str]]:
    hit = _KEYS.get((id(mech), operation))
    if hit is None or hit[0] is not mech:
        if len(_KEYS) >= _MEMO:
            _KEYS.pop(next(iter(_KEYS)))
        hit = _KEYS[(id(mech), operation)] = (mech, _geometry_key(mech, operation), [])
    return hit


def _geometry_key(mech: Mechanism, operation: str) -> tuple:
    """:func:`geometry_key`, computed."""
    joints = tuple((type(j).__name__, j.name, getattr(j, "a", None), getattr(j, "b", None),
                    getattr(j, "guide", None), getattr(j, "slider", None),
                    getattr(j, "axis", None)) for j in mech.joints)
    forces = []
    for f in mech.forces:
        if isinstance(f, Spring | Damper):
            forces.append((type(f).__name__, f.name, f.a, f.b,
                           getattr(f, "mode", ""), bool(getattr(f, "table", None))))
        elif isinstance(f, TorsionSpring | RotaryDamper):
            forces.append((type(f).__name__, f.name, f.joint))
        else:
            forces.append((type(f).__name__, f.name))
    contacts = tuple((c.name, c.a, c.b, c.axis) for c in mech.contacts)
    stops = tuple((h.name, h.output, h.min is None) for h in mech.hard_stops)
    return (mech.bodies, joints, tuple(sorted(mech.ground.items())), mech.gravity,
            mech.operations, tuple(forces), contacts, stops, operation)


# ====================================================================== table building
def drawn_coordinates(mech: Mechanism, op: Operation) -> dict[str, float]:
    """Each assembly's coordinate (rad or m, offset included) at the drawing position."""
    s = System(mech, op)
    q = s.drawn_q()
    z = np.zeros_like(q)
    ks = KinState(0.0, q, z, z, *s.points(q), 1.0)
    return {p.coordinate: joint_coordinate(s, p.coordinate, ks)[0] + p.offset
            for p in partition(mech, op)}


#: the error control of a table's node count: the largest error of any column between
#: the nodes, relative to its block's largest magnitude (the measure of
#: :func:`table_errors`), that the node count is chosen for — a fifth of the 1e-8 the
#: tables are held to against the exact provider (tests/validation/test_fast_tables.py)
TABLE_TOL = 2e-9

#: the coarse check grid's spacing in nodes of the finest grid (see :func:`_node_count`)
_COARSE = 8


def _hermite3(t: np.ndarray, x: np.ndarray, q: np.ndarray, h: np.ndarray) -> np.ndarray:
    """The cubic Hermite curves through the values ``q`` (N, nq) and their derivatives
    ``h`` at the uniform nodes ``x`` (N,), at ``t`` (an end interval's curve beyond the
    grid): (len(t), nq) — a nearby geometry's branch read on another grid (q and dq/dθ),
    or the velocity coefficients between the nodes (dq/dθ and d²q/dθ²)."""
    step = (float(x[-1]) - float(x[0])) / (len(x) - 1)
    i = np.clip(np.floor((t - x[0]) / step).astype(np.int64), 0, len(x) - 2)
    s = ((t - x[i]) / step)[:, None]
    s2, s3 = s * s, s * s * s
    return ((2 * s3 - 3 * s2 + 1) * q[i] + (s3 - 2 * s2 + s) * step * h[i]
            + (3 * s2 - 2 * s3) * q[i + 1] + (s3 - s2) * step * h[i + 1])


def _midpoint_error(x: np.ndarray, cols: Mapping[str, np.ndarray]) -> float:
    """The error control on a coarse grid: the not-a-knot splines through the column
    blocks ``cols`` (name → (N, width)) at every other node of the uniform grid ``x``
    (N odd), against the blocks at the nodes between (exact states: the midpoints of
    the spline's intervals, where a cubic spline errs most); the largest error relative
    to its block's largest magnitude (absolute for a block that is zero throughout), as
    :func:`table_errors` measures it."""
    xe, xo = x[0::2], x[1::2]
    blocks = list(cols.values())
    data = np.concatenate(blocks, axis=1)
    c = _spline_coefficients(xe, data[0::2])  # every block's columns in one solve
    dx = (xo - xe[:-1])[:, None]
    err = np.max(np.abs(((c[:, 0] * dx + c[:, 1]) * dx + c[:, 2]) * dx + c[:, 3]
                        - data[1::2]), axis=0)
    mag = np.max(np.abs(data), axis=0)
    worst = 0.0
    c0 = 0
    for a in blocks:
        w = a.shape[1]
        scale = float(np.max(mag[c0:c0 + w]))
        e = float(np.max(err[c0:c0 + w]))
        worst = max(worst, e / scale if scale > 0 else e)
        c0 += w
    return worst


def _node_count(nodes: int, coarse: int, err: float) -> int:
    """The node count of a table whose coarse check grid of ``coarse`` nodes (spacing H)
    measured the midpoint error ``err`` at spacing 2H (:func:`_midpoint_error`): a
    cubic spline's error falls as the fourth power of the spacing, so the spacing
    2H (TABLE_TOL / err)^¼ meets :data:`TABLE_TOL`; rounded up to a multiple of 8
    intervals, at least the coarse grid's and at most ``nodes`` (the finest: the
    default spacing, kept where the error is not in that regime — a lock-up's or a
    fold's neighbourhood)."""
    if not math.isfinite(err):  # a column not finite somewhere: no estimate
        return nodes
    if not err > 0.0:
        return coarse
    intervals = 0.5 * (coarse - 1) * (err / TABLE_TOL) ** 0.25
    n = 1 + 8 * math.ceil(intervals / 8.0 - 1e-9)
    return int(min(max(n, coarse), nodes))


def _branch_on_grid(d: Dynamics, lo: float, hi: float, nodes: int, scale: float,
                    like: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
                    columns: Any = None
                    ) -> tuple[GridStates, list[tuple[int, float]]]:
    """The states of assembly ``d``'s branch on a uniform grid of [lo, hi] (rad or m) and
    its lock-ups there, as (direction, θ) pairs.

    The grid has ``nodes`` nodes, or — with ``columns`` (a function of branch states,
    :class:`GridStates`, to the table's column blocks there) — as many as the error
    control asks for, at most ``nodes``: the branch is first followed over a coarse grid
    of every 8th node's spacing by batched continuation
    (:meth:`BatchKinematics.march`); the columns there give the splines' midpoint
    error at twice that spacing (:func:`_midpoint_error`) and so the node count that
    meets :data:`TABLE_TOL` (:func:`_node_count`); every node of that grid is then
    solved at once from the quintic Hermite curves through the coarse states (most
    nodes take no Newton iteration).  Without ``columns`` the march runs on the
    ``nodes`` grid with its own coarse pass.  When the branch cannot reach every node —
    a lock-up or turning point inside [lo, hi] — the exact path locates the lock-up as
    it always has (:meth:`Path.scan`), the grid of ``nodes`` nodes stops ``2e-7 scale``
    short of it and its nodes are solved by :meth:`Path.states` (near a lock-up the
    exact provider's own solve: there the node values are sensitive to how the solve
    converges).

    ``like``: (grid, configurations (N, nq), coefficients (N, nq)) of a nearby
    geometry on the same range: read on this grid (cubic Hermite curves), they seed the
    solve (one batched Newton solve instead of the march's rounds)."""
    path = d.path
    grid = np.linspace(lo, hi, nodes)
    bk = BatchKinematics(d.system)
    check = columns is not None and nodes > 16 * _COARSE
    if check:
        grid = np.linspace(lo, hi, 1 + 2 * math.ceil((nodes - 1) / (2 * _COARSE)))
    i0 = int(np.argmin(np.abs(grid - path.theta0)))
    try:
        # the start state (the path's anchor) and its Taylor step to the node nearest
        # it, which the march solves first; a drawing away from that node (a declared
        # start elsewhere) is walked there by the exact path
        ks = path.state(float(path.theta0))
        if abs(float(grid[i0]) - ks.theta) > 2.0 * float(grid[1] - grid[0]):
            ks = path.state(float(grid[i0]))
        d0 = float(grid[i0]) - ks.theta
        q0 = ks.q + ks.h * d0 + 0.5 * ks.hp * (d0 * d0)
        guess = None
        coarse = 1 if check else _COARSE  # the march's own coarse pass
        if like is not None and like[0][0] == grid[0] and like[0][-1] == grid[-1] \
                and like[1].shape[1] == ks.q.shape[0]:
            guess = like[1] if np.array_equal(like[0], grid) else \
                _hermite3(grid, like[0], like[1], like[2])
        elif not np.any(ks.hp) and not np.any(ks.h[2::3]):
            guess = ks.q + np.outer(grid - ks.theta, ks.h)  # a translation: exact
            coarse = 1
        gs, complete = bk.march(grid, i0, q0, path.tol, path.scale, guess=guess,
                                coarse=coarse)
        if check and complete and gs is not None:
            n = _node_count(nodes, len(grid), _midpoint_error(grid, columns(gs)))
            if n != len(grid):
                fine = np.linspace(lo, hi, n)
                pos = np.clip(np.searchsorted(grid, fine, side="right") - 1, 0,
                              len(grid) - 2)
                guess = _hermite5(fine, grid[pos], gs.q[pos], gs.h[pos], gs.hp[pos],
                                  grid[pos + 1], gs.q[pos + 1], gs.h[pos + 1],
                                  gs.hp[pos + 1])
                j0 = int(np.argmin(np.abs(fine - path.theta0)))
                gs, complete = bk.march(fine, j0, guess[j0], path.tol, path.scale,
                                        guess=guess, coarse=1)
    except LockupError:
        gs, complete = None, False
    if complete and gs is not None:
        return gs, []
    path.scan(lo, hi)
    margin = 1e-7 * scale
    lims: list[tuple[int, float]] = []
    for direction, lim in path.limits.items():
        if direction > 0:
            hi = min(hi, lim.theta - 2 * margin)
        else:
            lo = max(lo, lim.theta + 2 * margin)
        lims.append((direction, lim.theta - direction * margin))
    return GridStates.stack(path.states(np.linspace(lo, hi, nodes))), lims


def _fold_cuts(d: Dynamics, lims: Sequence[tuple[int, float]], lo: float,
               hi: float) -> dict[int, float]:
    """Which limit positions ``lims`` of the coordinate (from :func:`_branch_on_grid`,
    whose grid spans [lo, hi] up to them) are folds of its chart rather than lock-ups,
    and where the tables stop short of them: at a limit position whose best-conditioned
    chart is another joint's, the exact single-assembly engine
    (:func:`toggledyn.dynamics.integrate.simulate`) changes chart where the coordinate's
    conditioning falls to its switch threshold
    (:func:`~toggledyn.dynamics.integrate.switch_thresholds`) and follows the motion
    through the fold; the tables end there, so that a run reaching it leaves them
    (status ``"range"``) and the exact engine takes it, instead of the kernel
    integrating I(θ) → ∞ from splines.  The conditioning is sampled at 65 points from
    the start to the grid's end (linear between the two samples around the threshold);
    where the branch cannot be solved there, the tables stop at the start on that side.
    Returns direction (+1 / −1) → that coordinate (rad or m); a limit where no other
    chart does better (a lock-up for every engine) is not cut."""
    from toggledyn.dynamics.integrate import switch_thresholds
    from toggledyn.errors import AssemblyError

    path = d.path
    away = switch_thresholds(path)[0]
    start = float(path.theta0)
    cuts: dict[int, float] = {}
    for direction, _inside in lims:
        lim = path.limits.get(direction)
        if lim is None or lim.state is None or path.conditioning(lim.state)[2] == \
                path.coordinate:
            continue
        end = hi if direction > 0 else lo
        if not (end - start) * direction > 0:
            cuts[direction] = start  # the start is at the grid's end already
            continue
        ths = np.linspace(start, end, 65)
        try:
            excess = np.array([path.conditioning(ks)[0] for ks in path.states(ths)]) - away
        except (LockupError, AssemblyError):
            cuts[direction] = start
            continue
        below = np.flatnonzero(excess <= 0.0)
        if not below.size:
            continue  # well conditioned up to the grid's end: nothing to leave to the other
        i = int(below[0])
        cuts[direction] = start if i == 0 else float(
            ths[i - 1] + (ths[i] - ths[i - 1]) * excess[i - 1] / (excess[i - 1] - excess[i]))
    return cuts


def _spline_coefficients(x: np.ndarray, y: np.ndarray,
                         out: np.ndarray | None = None) -> np.ndarray:
    """The not-a-knot cubic spline through the columns of ``y`` (N, ncol) on the uniform
    grid ``x`` (N,), as the kernel reads it: coefficients (N − 1, 4, ncol) of
    c₀ dx³ + c₁ dx² + c₂ dx + c₃ on each interval (dx = θ − node).  The same spline as
    :class:`scipy.interpolate.CubicSpline` with its default end conditions (equal to
    it to rounding), its node slopes from one tridiagonal solve (compiled).  ``out``:
    a flat array of (N − 1)·4·ncol to fill (returned reshaped)."""
    n = len(x)
    c = np.empty((n - 1, 4, y.shape[1])) if out is None else out.reshape(n - 1, 4, y.shape[1])
    if n < 4:
        c[:] = np.transpose(CubicSpline(x, y, axis=0).c, (1, 0, 2))
        return c
    _not_a_knot(float((x[-1] - x[0]) / (n - 1)), np.ascontiguousarray(y, dtype=float), c)
    return c


def _periodic_coefficients(x: np.ndarray, y: np.ndarray,
                           out: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The periodic cubic spline through the columns of ``y`` (N, ncol) on the uniform
    grid ``x`` (N,) that spans one period P = x[-1] − x[0] (rad) of a fully rotatable
    assembly: (coefficients (N − 1, 4, ncol) as :func:`_spline_coefficients` lays them
    out, jumps (ncol,)).  A column returns to its value after a period up to a *jump*
    J, a whole number of turns (2π k: a body's or joint's angle that turns with the
    crank; 0 for every position, coefficient, inertia, potential or reaction map):
    the spline is y(θ) = y_p(θ) + J (θ − x₀)/P with y_p periodic, so its value, slope
    and curvature are continuous across the period's end once the jump is added
    (value at θ + P = value at θ + J).  The node slopes solve the cyclic system
    sᵢ₋₁ + 4 sᵢ + sᵢ₊₁ = 3 (Δᵢ₋₁ + Δᵢ) (Δᵢ the chord slopes, indices modulo N − 1),
    whose matrix is circulant: it is diagonal in the discrete Fourier basis
    (eigenvalues 4 + 2 cos 2πk/(N − 1)), so the solve is two real FFTs per column.
    ``out``: a flat array of (N − 1)·4·ncol to fill (returned reshaped)."""
    n = len(x) - 1  # intervals = distinct nodes of the period
    h = float((x[-1] - x[0]) / n)
    y = np.array(y, dtype=float)
    turns = 2.0 * math.pi
    jump = turns * np.round((y[-1] - y[0]) / turns)
    y[-1] = y[0] + jump  # the period's end node, closed exactly
    d = np.diff(y, axis=0) / h  # (n, ncol) chord slopes
    rhs = 3.0 * (d + np.roll(d, 1, axis=0))
    lam = 4.0 + 2.0 * np.cos(2.0 * math.pi * np.arange(n // 2 + 1) / n)
    s = np.fft.irfft(np.fft.rfft(rhs, axis=0) / lam[:, None], n=n, axis=0)
    s1 = np.roll(s, -1, axis=0)
    c = np.empty((n, 4, y.shape[1])) if out is None else out.reshape(n, 4, y.shape[1])
    t = (s + s1 - 2.0 * d) / h
    c[:, 0] = t / h
    c[:, 1] = (d - s) / h - t
    c[:, 2] = s
    c[:, 3] = y[:-1]
    return c, jump


def _wrapped(grid: np.ndarray, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A periodic table's coordinates ``theta`` (rad) read in its period ``grid``: (θ
    wrapped in by whole periods where it lies off the grid, the number of periods taken
    off) — the kernel's :func:`~toggledyn.dynamics._kernel._wrapped`, vectorized."""
    nint = len(grid) - 1
    period = float(grid[-1]) - float(grid[0])
    x = (theta - grid[0]) / (period / nint)
    off = ~((x >= 0.0) & (x <= nint))
    turns = np.where(off, np.floor((theta - grid[0]) / period), 0.0)
    return theta - turns * period, turns


def _closes(s: System, gs: GridStates) -> bool:
    """Whether the branch states ``gs`` on a grid of one full turn of a revolute drive
    close up: every body back at its position (to 1e-9 of the mechanism's size) and
    angle (to 1e-9 rad, up to whole turns), with the same velocity coefficients (the
    same branch, assembled at every node of the turn)."""
    q0, q1 = gs.q[0], gs.q[-1]
    scale = max(float(s.length_scale()), 1e-12)
    dq = q1 - q0
    dq[2::3] -= 2.0 * math.pi * np.round(dq[2::3] / (2.0 * math.pi))
    dh = gs.h[-1] - gs.h[0]
    hs = max(float(np.max(np.abs(gs.h))), 1.0)
    tol = np.where(np.arange(len(dq)) % 3 == 2, 1e-9, 1e-9 * scale)
    return bool(np.all(np.abs(dq) <= tol) and np.all(np.abs(dh) <= 1e-7 * hs))


@njit(cache=True, error_model="numpy")
def _not_a_knot(h: float, y: np.ndarray, c: np.ndarray) -> None:  # pragma: no cover - jit
    """Fill ``c`` (see :func:`_spline_coefficients`) for node spacing ``h``.  The node
    slopes s solve  s₀ + 2 s₁ = (5 Δ₀ + Δ₁)/2,  sᵢ₋₁ + 4 sᵢ + sᵢ₊₁ = 3 (Δᵢ₋₁ + Δᵢ),
    2 sₙ₋₂ + sₙ₋₁ = (Δₙ₋₃ + 5 Δₙ₋₂)/2 (not-a-knot ends; Δᵢ the chord slopes), by
    Gaussian elimination of the tridiagonal system (Thomas).  The matrix is the same
    for every column: its elimination factors are computed once, and each row of the
    sweeps runs over all columns at once.  The slopes are kept where the coefficients
    want them (``c[i, 2]``; the last node's in a row of its own) and the chord slopes
    are recomputed where they are needed: no table-sized scratch memory, whose first
    touch would cost as much as the arithmetic."""
    n, m = y.shape
    rh = 1.0 / h
    cp = np.empty(n)  # the eliminated super-diagonal
    rd = np.empty(n)  # 1 / the eliminated diagonal
    cp[0] = 2.0
    rd[0] = 1.0
    for i in range(1, n - 1):
        rd[i] = 1.0 / (4.0 - cp[i - 1])
        cp[i] = rd[i]
    rd[n - 1] = 1.0 / (1.0 - 2.0 * cp[n - 2])
    cp[n - 1] = 0.0
    last = np.empty(m)  # the slopes at the last node
    for j in range(m):
        d0 = (y[1, j] - y[0, j]) * rh
        d1 = (y[2, j] - y[1, j]) * rh
        c[0, 2, j] = 0.5 * (5.0 * d0 + d1)
    for i in range(1, n - 1):
        r = rd[i]
        for j in range(m):
            dm = (y[i, j] - y[i - 1, j]) * rh
            dp = (y[i + 1, j] - y[i, j]) * rh
            c[i, 2, j] = (3.0 * (dm + dp) - c[i - 1, 2, j]) * r
    r = rd[n - 1]
    for j in range(m):
        dm = (y[n - 2, j] - y[n - 3, j]) * rh
        dp = (y[n - 1, j] - y[n - 2, j]) * rh
        last[j] = (0.5 * (dm + 5.0 * dp) - 2.0 * c[n - 2, 2, j]) * r
    f = cp[n - 2]
    for j in range(m):
        c[n - 2, 2, j] -= f * last[j]
    for i in range(n - 3, -1, -1):
        f = cp[i]
        for j in range(m):
            c[i, 2, j] -= f * c[i + 1, 2, j]
    for i in range(n - 1):
        for j in range(m):
            d = (y[i + 1, j] - y[i, j]) * rh
            s0 = c[i, 2, j]
            s1 = c[i + 1, 2, j] if i < n - 2 else last[j]
            t = (s0 + s1 - 2.0 * d) * rh
            c[i, 0, j] = t * rh
            c[i, 1, j] = (d - s0) * rh - t
            c[i, 3, j] = y[i, j]


class _BatchRows:
    """The kinematics an assembly's table columns need, at all its nodes at once
    (:class:`~toggledyn.kinematics.batch.BatchKinematics`): the fast provider."""

    def __init__(self, d: Dynamics, kin: Kinetostatics, gs: GridStates) -> None:
        self.s = d.system
        self.bk = BatchKinematics(d.system)
        self.kin = kin
        self.theta, self.q, self.h, self.hp = gs.theta, gs.q, gs.h, gs.hp
        self.P, self.rel, self.Jinv = gs.P, gs.rel, gs.Jinv

    def inertia(self) -> tuple[np.ndarray, np.ndarray]:
        m = self.s.mass_diag
        return (self.h * self.h) @ m, (self.h * self.hp) @ m

    def pose(self) -> tuple[np.ndarray, np.ndarray]:
        return self.bk.pose(self.q)

    def coeffs(self) -> tuple[np.ndarray, np.ndarray]:
        return self.bk.coeffs(self.h)

    def point_coeffs(self, idx: np.ndarray) -> np.ndarray:
        """dP/dθ (N, len(idx), 2) of the indexed points ``idx``."""
        return self.bk.point_coeffs(self.rel, self.h, idx)

    def channel(self, ch: Channel) -> tuple[np.ndarray, np.ndarray]:
        return self.bk.channel(ch, self.theta, self.q, self.h)

    def rates(self) -> np.ndarray:
        return self.bk.joint_rates(self.kin.joints, self.q, self.h, self.P,  # type: ignore[arg-type]
                                   self.rel)

    def wrenches(self) -> np.ndarray:
        return self.bk.unit_wrenches(self.kin.joints, self.q, self.P,  # type: ignore[arg-type]
                                     self.rel)

    def kinetic(self) -> np.ndarray:
        return self.bk.kinetic_coefficients(self.h)


class _ExactRows(_BatchRows):
    """The same quantities from the exact provider: a position solve per coordinate
    (:meth:`Path.state`) and the per-state definitions of :class:`System`,
    :class:`Dynamics`, :class:`Kinetostatics` and the channels — the reference the
    tables are checked against (:func:`table_errors`)."""

    def __init__(self, d: Dynamics, kin: Kinetostatics, thetas: np.ndarray) -> None:
        self.d = d
        self.states = [d.path.state(float(t)) for t in thetas]
        super().__init__(d, kin, GridStates.stack(self.states))

    def inertia(self) -> tuple[np.ndarray, np.ndarray]:
        ic = np.array([self.d.inertia_terms(ks) for ks in self.states])
        return ic[:, 0], ic[:, 1]

    def pose(self) -> tuple[np.ndarray, np.ndarray]:
        pr = [self.s.ext_pose(ks.q) for ks in self.states]
        return np.array([r for r, _ in pr]), np.array([p for _, p in pr])

    def coeffs(self) -> tuple[np.ndarray, np.ndarray]:
        pr = [self.s.ext_coeff(ks.h) for ks in self.states]
        return np.array([r for r, _ in pr]), np.array([p for _, p in pr])

    def point_coeffs(self, idx: np.ndarray) -> np.ndarray:
        return np.array([self.s.point_velocity_coeff(ks.rel, ks.h, idx)
                         for ks in self.states])

    def channel(self, ch: Channel) -> tuple[np.ndarray, np.ndarray]:
        return (np.array([evaluate(ch, self.s, ks, 0.0, None) for ks in self.states]),
                np.array([coefficient(ch, self.s, ks) for ks in self.states]))

    def rates(self) -> np.ndarray:
        return np.array([self.kin.rates(ks) for ks in self.states])

    def wrenches(self) -> np.ndarray:
        return np.array([self.kin._unit_wrenches(ks) for ks in self.states])

    def kinetic(self) -> np.ndarray:
        return np.array([self.d.kinetic_energy(ks, 1.0) for ks in self.states])


@dataclass
class _AsmSpec:
    """The columns of one assembly's table (see the module docstring), by the names the
    layout uses: ``I``, ``C`` (kg·m² or kg), ``Vg`` (J), ``Mg`` (N·m or N); ``p{i}``
    position (m) and dP/dθ of force point i; ``r{ri}`` angle (rad) and coefficient of a
    torsion element's joint; ``s{si}`` / ``c{ci}`` value and coefficient of a stop /
    tabulated channel; ``j{ji}`` a joint's relative rate; and the reaction maps
    (multipliers, N or N·m, per unit load): ``Lg`` gravity, ``La`` θ'', ``Lw`` θ'²,
    ``L{i}`` unit x and y forces at force point i, ``Lr{ri}`` a unit torque on a
    torsion element's joint, ``LG{ji}`` a unit friction action at joint ji (only with
    ``unit_friction``); ``kin`` each body's kinetic energy per unit θ'² (J·s²)."""

    dyn: Dynamics
    kin: Kinetostatics
    points: list[tuple[int, int, int]]  # (force point i, its point index, its body)
    rotary: list[tuple[int, int, int, np.ndarray]]  # (ri, body a, body b, unit torque)
    stops: list[tuple[int, Channel, float]]  # (si, channel, sign)
    joints: list[int]  # ji of kin.joints, in order
    chans: list[tuple[int, Channel]]  # (ci, channel)
    fric: bool
    Qg: np.ndarray  # gravity's generalized forces (N)
    #: whether the tables carry the multipliers per unit friction action (``LG{ji}``):
    #: tables built with friction ``"off"`` do not (no design run on them has a
    #: friction load; their kernel never reads those columns)
    unit_friction: bool = True

    def fingerprint(self, lo: float, hi: float, nodes: int, periodic: bool = False) -> str:
        """A digest equal for two assemblies exactly when their tables on ``nodes`` nodes
        of [lo, hi] (``periodic``: asked for one periodic turn where the branch closes
        up) are equal: every number the assembly's position solve, its branch
        and its columns read (masses and inertias, body-frame points, the fixed bodies'
        poses, joints, the driver, the drawing the branch starts from, gravity) and the
        column blocks."""
        s = self.dyn.system
        h = hashlib.sha256()
        arrays = [s.mass_diag, s._pb, s._ps, s.r_fixed, s.phi_fixed, s.rev_a, s.rev_b,
                  s.drawn_q(), np.asarray(s.mech.gravity, float), self.Qg,
                  np.array([lo, hi, nodes, s.op.offset, float(periodic)], float)]
        arrays += [np.array([pg, ps, gb, sb, *u, phi0], float)
                   for pg, ps, gb, sb, u, phi0 in s.pri]
        arrays += [u for _, _, _, u in self.rotary]
        for a in arrays:
            h.update(np.ascontiguousarray(a, dtype=float).tobytes())
        drive = s.drive_bodies if s.drive_kind == "revolute" else s.drive_prismatic[:4]
        locals_ = [(ch.name, s.local_point(f"{ch.args[0]}.{ch.args[1]}", ch.name)[0],
                    tuple(s.local_point(f"{ch.args[0]}.{ch.args[1]}", ch.name)[1]))
                   for _, ch, _ in self.stops if ch.kind == "point"]
        locals_ += [(ch.name, s.local_point(f"{ch.args[0]}.{ch.args[1]}", ch.name)[0],
                     tuple(s.local_point(f"{ch.args[0]}.{ch.args[1]}", ch.name)[1]))
                    for _, ch in self.chans if ch.kind == "point"]
        for ch in [c for _, c, _ in self.stops] + [c for _, c in self.chans]:
            j = s.mech.joint(ch.args[0]) if ch.kind == "joint" else None
            if isinstance(j, Prismatic):
                locals_.append((ch.name, tuple(j.axis),
                                *(tuple(s.local_point(r, ch.name)[1]) for r in (j.guide,
                                                                               j.slider))))
        h.update(repr((s.drive_kind, tuple(int(x) for x in drive),
                       sorted(s.point_index.items()), sorted(s.ext_index.items()),
                       self.points, [(ri, ia, ib) for ri, ia, ib, _ in self.rotary],
                       [(si, ch.name, sg) for si, ch, sg in self.stops], self.joints,
                       [(ci, ch.name) for ci, ch in self.chans], self.fric,
                       self.unit_friction,
                       [(jf.name, jf.kind, jf.a, jf.b, jf.p_slider, jf.axis)
                        for jf in self.kin.joints], locals_)).encode())
        return h.hexdigest()

    def rows(self, kp: _BatchRows) -> dict[str, np.ndarray]:
        """Every column block at the provider's coordinates: name → (N, width)."""
        s = self.dyn.system
        out: dict[str, np.ndarray] = {}
        I, C = kp.inertia()
        out["I"], out["C"] = I[:, None], C[:, None]
        r, phi = kp.pose()
        _hr, hphi = kp.coeffs()
        grav = np.asarray(s.mech.gravity, float)
        out["Vg"] = (-((r[:, :s.nb] @ grav) @ s.mass))[:, None]
        out["Mg"] = (kp.h @ self.Qg)[:, None]
        if self.points:
            ips = np.array([ip for _, ip, _ in self.points])
            vco = kp.point_coeffs(ips)
            for m, (i, ip, _) in enumerate(self.points):
                out[f"p{i}"] = np.column_stack([kp.P[:, ip], vco[:, m]])
        for ri, ia, ib, _ in self.rotary:
            out[f"r{ri}"] = np.column_stack([phi[:, ib] - phi[:, ia], hphi[:, ib] - hphi[:, ia]])
        for si, ch, sign in self.stops:
            out[f"s{si}"] = sign * np.column_stack(kp.channel(ch))
        if self.fric or self.kin.nj:
            rates = kp.rates()
            for pos, ji in enumerate(self.joints):
                out[f"j{ji}"] = rates[:, pos:pos + 1]
        if self.kin.nj:
            # the multipliers per unit load: λ = J⁻ᵀ v for every load vector v,
            # (J⁻ᵀ v)ᵢ = Σⱼ J⁻¹ⱼᵢ vⱼ for the constraint rows i < n_constraints; a unit
            # force at a point loads three coordinates of its body, so its multipliers
            # are three rows of J⁻¹ combined (no product with the sparse vector)
            mb = s.mass_diag
            Jc = kp.Jinv[:, :, :s.n_constraints]  # (N, nq, n_constraints)

            def lam(v: np.ndarray) -> np.ndarray:  # v (N, nq) → λ (N, n_constraints)
                return (v[:, None, :] @ Jc)[:, 0]
            out["Lg"] = self.Qg @ Jc
            out["La"] = lam(-mb * kp.h)
            out["Lw"] = lam(-mb * kp.hp)
            for i, ip, bi in self.points:
                if bi >= s.nb:
                    continue
                jx, jy, jr = Jc[:, 3 * bi], Jc[:, 3 * bi + 1], Jc[:, 3 * bi + 2]
                out[f"L{i}"] = np.hstack([jx - kp.rel[:, ip, 1:2] * jr,
                                          jy + kp.rel[:, ip, 0:1] * jr])
            for ri, _, _, u in self.rotary:
                out[f"Lr{ri}"] = u @ Jc
            if self.joints and self.unit_friction:
                LG = np.swapaxes(kp.wrenches(), 1, 2) @ Jc  # (N, joints, n_constraints)
                for pos, ji in enumerate(self.joints):
                    out[f"LG{ji}"] = LG[:, pos]
        for ci, ch in self.chans:
            out[f"c{ci}"] = np.column_stack(kp.channel(ch))
        out["kin"] = kp.kinetic()
        return out


def _asm_spec(d: Dynamics, kin: Kinetostatics, mech: Mechanism, refs: list[str],
              mine: list[int], my_r: list[tuple[int, str]], my_s: list[tuple[int, HardStop]],
              my_j: list[int], my_ch: list[tuple[int, Channel]], fric: bool,
              unit_friction: bool = True) -> _AsmSpec:
    """Compile the column blocks of assembly ``d`` (indices are the operation's);
    ``unit_friction``: with the multipliers per unit friction action."""
    s = d.system
    points = []
    for i in mine:
        ip = s.point_index[refs[i]]
        points.append((i, ip, int(s._pb[ip])))
    rotary = []
    for ri, jn in my_r:
        j = mech.joint(jn)
        u = np.zeros(s.nq)
        for ref, sg in ((j.b, 1.0), (j.a, -1.0)):  # type: ignore[union-attr]
            b = ref.split(".")[0]
            if b in s.body_index:
                u[3 * s.body_index[b] + 2] += sg
        rotary.append((ri, s.ext_index[j.a.split(".")[0]],  # type: ignore[union-attr]
                       s.ext_index[j.b.split(".")[0]], u))  # type: ignore[union-attr]
    stops = [(si, parse_output(d.mech, hs.output, f"hard stop {hs.name}"),
              1.0 if hs.min is not None else -1.0) for si, hs in my_s]
    grav = np.asarray(mech.gravity, float)
    Qg = np.zeros(s.nq)
    Qg[0::3] = s.mass * grav[0]
    Qg[1::3] = s.mass * grav[1]
    return _AsmSpec(d, kin, points, rotary, stops, my_j, my_ch, fric, Qg, unit_friction)


def _compile_recorder(tab: TabulatedOperation, p: Any) -> None:
    from toggledyn.dynamics.trajectory import compile_recorder

    compile_recorder(tab, p)


def table_errors(tab: TabulatedOperation, *, every: int = 1,
                 assemblies: tuple[int, ...] | None = None,
                 near_lockup: float = 0.0) -> list[dict[str, float]]:
    """The error control of the tables against the exact provider: at the midpoints
    between grid nodes (every ``every``-th), where a cubic spline errs most, each
    column as the kernel interpolates it against the exact kinematics there (a
    position solve per point, :class:`_ExactRows`).  Returns, per assembly (those in
    ``assemblies``, default all; the others get an empty dict), column block name →
    the largest error relative to the block's largest magnitude (a block's entries
    share a unit; the absolute error for a block that is zero throughout).

    ``near_lockup`` (rad or m): leave out the midpoints this close to a lock-up that
    ends a table, where I(θ) and the coefficients grow without bound and no polynomial
    follows them (the error there is large; the motion rarely gets there)."""
    out: list[dict[str, float]] = []
    for k in range(tab.n):
        if assemblies is not None and k not in assemblies:
            out.append({})
            continue
        d, kin = tab.co.dyn[k], tab.co.kin[k]
        grid = tab.grids[k]
        mids = (0.5 * (grid[:-1] + grid[1:]))[::every]
        for kk, lim, _ in tab.limits:
            if kk == k:
                mids = mids[np.abs(mids - lim) > near_lockup]
        exact = tab._specs[k].rows(_ExactRows(d, kin, mids))
        got = np.array([tab._row(k, float(t)) for t in mids])
        errs: dict[str, float] = {}
        for name, c0 in tab.layout[k]["col"].items():
            ref = exact[name]
            scale = float(np.max(np.abs(ref)))
            diff = float(np.max(np.abs(got[:, c0:c0 + ref.shape[1]] - ref)))
            errs[name] = diff / scale if scale > 0 else diff
        out.append(errs)
    return out


@dataclass
class TabRun:
    """The outcome of one design: status, events, final state and the books."""

    status: str
    t_final: float
    events: list[tuple[str, str, float, np.ndarray, float]]  # kind, name, t, y, value
    y_final: np.ndarray
    y_start: np.ndarray
    steps: int
    kinetic_max: float
    closure_max: float
    peak_loads: dict[str, float] = field(default_factory=dict)  # joint → N (reactions=True)
    latch_loads: dict[str, float] = field(default_factory=dict)  # locked body → N (same)
    start: dict[str, Any] = field(default_factory=dict)
    end: dict[str, Any] = field(default_factory=dict)
    params: Any = None
    #: (t, y, y', mode, stages) of every record when the run kept its trajectory (see
    #: :func:`toggledyn.dynamics._kernel._record`)
    trajectory: tuple[np.ndarray, ...] | None = None


class TabulatedOperation:
    """One operation of ``mech`` tabulated for fast repeated simulation (see the
    module docstring).

    ``friction``: ``"coupled"`` or ``"off"``; ``nodes``: grid nodes per assembly at
    most — the finest grid; the error control takes fewer where the splines meet
    :data:`TABLE_TOL` with fewer (see the module docstring; a grid of up to 128 nodes
    is taken as it is);
    ``rtol`` / ``atol``: the integrator's tolerances; ``channels``: further channels to
    tabulate (travel channels of the breaker's poles are always included);
    ``marks``: ``(channel, level, direction)`` crossings to time exactly, the level
    measured from the channel's value at the start; ``stops``: the stop conditions
    (default: the operation's; see :func:`stop_unsupported`), whose channels are
    tabulated too; ``like``: the tables of a nearby
    geometry of the same operation (a design study's base model), whose node
    configurations seed the position solve — the tables do not depend on it, only
    the time to build them; ``span``: a factor on the tabulated range, by default
    ±90° about the start for a revolute coordinate and ± the mechanism's size for a
    sliding one (stopped short of a lock-up), widened on the first assembly to reach a
    ``theta`` stop condition beyond it (with as many more nodes: the same spacing);
    ``periodic``: tables of one full turn for every assembly whose drive is revolute
    and whose branch assembles over the whole circle and closes up (the configuration
    at θ₀ + π is the one at θ₀ − π, up to whole turns of the bodies' angles): one
    period [θ₀ − π, θ₀ + π] at the spacing of the ordinary tables, periodic splines
    (:func:`_periodic_coefficients`) in every column, read at any θ by wrapping it into
    the period (the state keeps the accumulated θ); the other assemblies get the
    ordinary tables.  ``self.periodic`` says which assemblies got periodic ones.

    Building the tables takes a few to a few tens of milliseconds: the assemblies are
    assembled at their drawing, each branch is solved on its grid by batched
    continuation and every column is computed for all nodes at once
    (:mod:`toggledyn.kinematics.batch`); :func:`table_errors` checks them against the
    exact provider.
    """

    def __init__(self, mech: Mechanism, operation: Operation | str | None = None, *,
                 friction: str = "coupled", nodes: int = 1201, rtol: float = 1e-8,
                 atol: float = 1e-11, channels: tuple[str, ...] = (),
                 marks: tuple[tuple[str, float, int], ...] = (),
                 like: TabulatedOperation | None = None, span: float = 1.0,
                 stops: Sequence[StopCondition] | None = None,
                 periodic: bool = False) -> None:
        op = operation if isinstance(operation, Operation) else mech.operation(operation)
        self.stops: tuple[StopCondition, ...] = tuple(op.stops if stops is None else stops)
        if not _KERNEL_READY and kern.needs_compile():
            _log.info("compiling the simulation kernel for this processor (about 30-60 s, "
                      "once: later runs load it from numba's cache; `pip install .` builds "
                      "it into the package)")
            warm.start()  # its integrator in a second process meanwhile
        elif not _KERNEL_READY:  # machine code loaded or cached: it stays so
            _KERNEL_READY.append(True)
        if friction not in ("coupled", "off"):
            raise TabulationError(f"the tabulated engine takes friction 'coupled' or "
                                        f"'off', got {friction!r}", "simulation")
        self._check(mech, op, self.stops)
        span_factor = float(span)
        self.span = span_factor
        self.mech, self.op, self.friction = mech, op, friction
        self.rtol, self.atol = float(rtol), float(atol)
        self.key = geometry_key(mech, op.name)
        #: (kind, name) of a kernel event by its (code, index), filled as runs report them
        self._ev_labels: dict[tuple[int, int], tuple[str, str]] = {}
        # each assembly is assembled at its drawing (one Newton solve, no continuation)
        # and without the start's settle: the tables depend on the geometry only, and
        # every design's start is settled by the kernel (:meth:`start`)
        drawn = drawn_coordinates(mech, op)
        co = CoupledOperation(mech, op, friction=friction, free_lengths={}, theta0s=drawn)
        self.co = co
        # one assembly without contacts: its exact engine is the single-assembly one,
        # which follows a fold of the coordinate by changing chart (_fold_cuts)
        single = not needs_coupled(mech, op)
        n = co.n
        # the tables are centred on the declared starts, and on the drawing for the
        # assemblies that start in static equilibrium
        eq = [p.theta0 is None for p in co.parts]
        centre = np.array([drawn[p.coordinate] if e else float(p.theta0)  # type: ignore[arg-type]
                           for p, e in zip(co.parts, eq, strict=True)])
        self.n = n
        self.assemblies = [p.coordinate for p in co.parts]
        first = mech.operations[0] if mech.operations else op
        self.first_is_op = first.name == op.name
        # ------------------------------------------------ elements and points
        self.e_list = [f for f in mech.forces if isinstance(f, Spring | Damper)]
        self.r_list = [f for f in mech.forces if isinstance(f, TorsionSpring | RotaryDamper)]
        self.c_list = list(mech.contacts)
        self.s_list: list[tuple[int, HardStop]] = [(k, hs) for k in range(n)
                                                    for hs in co.stops[k]]
        self.j_list = [(k, jf) for k in range(n) for jf in co.kin[k].joints]
        refs: list[str] = []
        for f in self.e_list + self.c_list:
            for ref in (f.a, f.b):
                if ref not in refs:
                    refs.append(ref)
        self.refs = refs
        owner = co.owner
        fixed_sys = co.dyn[0].system
        ks_fixed = co.dyn[0].path.state(float(co.dyn[0].path.theta0))
        p_asm = np.array([owner.get(r.split(".")[0], -1) for r in refs], dtype=np.int64)
        p_fix = np.zeros((len(refs), 2))
        for i, r in enumerate(refs):
            if p_asm[i] < 0:
                p_fix[i] = fixed_sys.point_state(r, ks_fixed)[0]
        br = mech.breaker
        chans = list(channels)
        if br is not None:
            chans += [p.travel for p in br.poles if p.travel not in chans]
        for c_ in [c_ for c_, _, _ in marks] + [s_.output for s_ in self.stops]:
            if c_ not in chans:
                chans.append(c_)
        self.channels = chans
        # ------------------------------------------------ tables per assembly
        cols_rhs: list[list[np.ndarray]] = []
        cols_post: list[list[np.ndarray]] = []
        layout: list[dict[str, Any]] = []
        self.grids: list[np.ndarray] = []
        self.ranges: list[tuple[float, float]] = []
        p_col = np.full(len(refs), -1, dtype=np.int64)
        p_lam = np.full(len(refs), -1, dtype=np.int64)
        r_asm = np.full(len(self.r_list), -1, dtype=np.int64)
        r_col = np.full(len(self.r_list), -1, dtype=np.int64)
        r_lam = np.full(len(self.r_list), -1, dtype=np.int64)
        r_const = np.zeros(len(self.r_list))
        s_col = np.zeros(len(self.s_list), dtype=np.int64)
        self.s_sign = np.zeros(len(self.s_list))
        j_col = np.zeros(len(self.j_list), dtype=np.int64)
        j_row = np.zeros(len(self.j_list), dtype=np.int64)
        j_G = np.full(len(self.j_list), -1, dtype=np.int64)
        ch_asm = np.zeros(len(chans), dtype=np.int64)
        ch_col = np.zeros(len(chans), dtype=np.int64)
        ch_k = []
        for ci, name in enumerate(chans):
            bodies = _channel_bodies(mech, name)
            # "theta": the first assembly's coordinate, as the coupled engine reads it
            k = 0 if name == "theta" else next((owner[b] for b in bodies if b in owner), -1)
            if k < 0:
                raise TabulationError(f"channel {name!r} does not move in operation "
                                            f"{op.name!r}", "tabulated engine")
            ch_k.append(k)
            ch_asm[ci] = k
        self.lam_rows = []
        self.limits: list[tuple[int, float, int]] = []
        self._specs: list[_AsmSpec] = []
        #: each assembly's table digest (:meth:`_AsmSpec.fingerprint`), computed when a
        #: table is compared with another's (:meth:`fingerprint`)
        self._fingerprints: list[str | None] = []
        self._fingerprint_args: list[tuple[float, float, int, bool]] = []
        #: per assembly: whether its table is one periodic turn (see ``periodic``)
        self.periodic: list[bool] = []
        self.node_q: list[np.ndarray] = []  # each assembly's configurations at its nodes
        self.node_h: list[np.ndarray] = []  # and their velocity coefficients dq/dθ
        self.node_hp: list[np.ndarray] = []  # and d²q/dθ²
        reused: list[int] = []  # assemblies whose table is ``like``'s
        for k in range(n):
            d = co.dyn[k]
            s = d.system
            kin = co.kin[k]
            th0 = float(centre[k])
            span = float(span_factor) * (0.5 * math.pi if s.drive_kind == "revolute"
                                         else 1.0 * d.path.scale)
            lo, hi = th0 - span, th0 + span
            nodes_k = nodes
            # a stop condition on the coordinate beyond that range: the range reaches
            # past it (by a twentieth of the span), with as many more nodes
            levels = [float(s_.value) for s_ in self.stops if s_.output == "theta" and k == 0]
            if levels and (min(levels) < lo or max(levels) > hi):
                lo = min(lo, min(levels) - 0.05 * span)
                hi = max(hi, max(levels) + 0.05 * span)
                nodes_k = 1 + math.ceil((nodes - 1) * (hi - lo) / (2.0 * span))
            ncon = s.n_constraints
            self.lam_rows.append(ncon)
            fr = bool(co.fric[k])
            lamt = kin.nj > 0  # reaction maps: for friction and for the reactions' peaks
            mine = [i for i in range(len(refs)) if p_asm[i] == k]
            my_r = []
            for ri, f in enumerate(self.r_list):
                j = mech.joint(f.joint)
                ba, bb = j.a.split(".")[0], j.b.split(".")[0]
                if ba in owner or bb in owner:
                    kk = owner.get(ba, owner.get(bb))
                    if kk == k:
                        my_r.append(ri)
            my_s = [si for si, (kk, _) in enumerate(self.s_list) if kk == k]
            my_j = [ji for ji, (kk, _) in enumerate(self.j_list) if kk == k]
            my_ch = [ci for ci in range(len(chans)) if ch_k[ci] == k]
            spec = _asm_spec(d, kin, mech, refs, mine,
                             [(ri, self.r_list[ri].joint) for ri in my_r],
                             [(si, self.s_list[si][1]) for si in my_s], my_j,
                             [(ci, parse_output(mech, chans[ci])) for ci in my_ch], fr,
                             unit_friction=friction != "off")
            self._specs.append(spec)
            self._fingerprints.append(None)
            want_periodic = bool(periodic) and s.drive_kind == "revolute"
            self._fingerprint_args.append((lo, hi, nodes_k, want_periodic))
            same = like is not None and like.assemblies == [p.coordinate for p in co.parts]
            if same and like is not None and like.fingerprint(k) == self.fingerprint(k):
                # this assembly's geometry is the nearby one's: its table is too
                self.node_q.append(like.node_q[k])
                self.node_h.append(like.node_h[k])
                self.node_hp.append(like.node_hp[k])
                self.limits += [lim for lim in like.limits if lim[0] == k]
                self.grids.append(like.grids[k])
                self.ranges.append(like.ranges[k])
                self.periodic.append(like.periodic[k])
                lay = like.layout[k]
                layout.append(lay)
                cols_rhs.append([])
                cols_post.append([])
                reused.append(k)
                col = lay["col"]
                self._table_columns(k, col, mine, my_r, my_s, my_j, my_ch, p_col, p_lam,
                                    r_asm, r_col, r_lam, s_col, j_col, j_row, j_G, ch_col)
                continue
            seed = (like.grids[k], like.node_q[k], like.node_h[k]) \
                if same and like is not None else None

            last: list[tuple[GridStates, dict[str, np.ndarray]]] = []

            def columns(states: GridStates, spec: _AsmSpec = spec, d: Dynamics = d,
                        kin: Kinetostatics = kin,
                        last: list[tuple[GridStates, dict[str, np.ndarray]]] = last
                        ) -> dict[str, np.ndarray]:
                """The column blocks at ``states`` (those of the last states asked for
                again: a grid the error control keeps at its coarse check)."""
                if not last or last[0][0] is not states:
                    last[:] = [(states, spec.rows(_BatchRows(d, kin, states)))]
                return last[0][1]
            gs: GridStates | None = None
            per_k = False
            if want_periodic:  # one full turn about the start, at the ordinary spacing
                lo_p, hi_p = th0 - math.pi, th0 + math.pi
                nodes_p = 1 + math.ceil((nodes - 1) * math.pi / span - 1e-9)
                gs_p, lims_p = _branch_on_grid(d, lo_p, hi_p, nodes_p, float(co.scale[k]),
                                               seed, columns)
                if not lims_p and gs_p.theta[0] == lo_p and gs_p.theta[-1] == hi_p \
                        and _closes(s, gs_p):
                    gs, lims, per_k = gs_p, [], True
                elif (lo_p, hi_p, nodes_p) == (lo, hi, nodes_k):
                    gs, lims = gs_p, lims_p
            if gs is None:
                gs, lims = _branch_on_grid(d, lo, hi, nodes_k, float(co.scale[k]), seed,
                                           columns)
                cuts = _fold_cuts(d, lims, float(gs.theta[0]), float(gs.theta[-1])) \
                    if lims and single else {}
                if cuts:  # the exact engine changes chart there: the tables stop short
                    lo_c, hi_c = max(lo, cuts.get(-1, lo)), min(hi, cuts.get(1, hi))
                    if hi_c - lo_c < 1e-6 * (hi - lo):  # folds on both sides of the start:
                        lo_c, hi_c = lo_c - 1e-6 * (hi - lo), hi_c + 1e-6 * (hi - lo)
                    nodes_c = max(8, 1 + math.ceil((nodes_k - 1) * (hi_c - lo_c) / (hi - lo)))
                    gs, lims = _branch_on_grid(d, lo_c, hi_c, nodes_c, float(co.scale[k]),
                                               None, columns)
                    lims = [lim for lim in lims if lim[0] not in cuts]
            self.periodic.append(per_k)
            self.node_q.append(gs.q)
            self.node_h.append(gs.h)
            self.node_hp.append(gs.hp)
            for direction, lim_theta in lims:
                self.limits.append((k, lim_theta, direction))
            grid = gs.theta
            self.grids.append(grid)
            self.ranges.append((float(grid[0]), float(grid[-1])))
            rows = columns(gs)
            # column layout: what the right-hand side reads first, the rest after
            order_rhs = ["I", "C", "Vg", "Mg"] + [f"p{i}" for i in mine] + \
                [f"r{ri}" for ri in my_r] + [f"s{si}" for si in my_s] + \
                [f"j{ji}" for ji in my_j if f"j{ji}" in rows] + [f"c{ci}" for ci in my_ch]
            if lamt:
                order_rhs += ["Lg", "La", "Lw"] + [f"L{i}" for i in mine if f"L{i}" in rows] + \
                    [f"Lr{ri}" for ri in my_r] + [f"LG{ji}" for ji in my_j if f"LG{ji}" in rows]
            order_post = ["kin"]
            col: dict[str, int] = {}
            blocks_r, blocks_p = [], []
            c0 = 0
            for name in order_rhs:
                a = rows[name]
                col[name] = c0
                c0 += a.shape[1]
                blocks_r.append(a)
            n_rhs = c0
            n_nofric = col["Lg"] if lamt else c0
            for name in order_post:
                a = rows[name]
                col[name] = c0
                c0 += a.shape[1]
                blocks_p.append(a)
            cols_rhs.append(blocks_r)
            cols_post.append(blocks_p)
            layout.append({"col": col, "n_rhs": n_rhs, "n_nofric": n_nofric, "ncol": c0,
                           "fric": fr,
                           "nlam": ncon, "nbody": s.nb,
                           "bodies": [b.name for b in s.free]})
            self._table_columns(k, col, mine, my_r, my_s, my_j, my_ch, p_col, p_lam, r_asm,
                                r_col, r_lam, s_col, j_col, j_row, j_G, ch_col)
        # constant angles of joint elements on fixed bodies
        for ri, f in enumerate(self.r_list):
            if r_asm[ri] < 0:
                j = mech.joint(f.joint)
                ang = co._angle_at(co.theta0)
                r_const[ri] = ang(j.b.split(".")[0]) - ang(j.a.split(".")[0])
        self.layout = layout
        self.body_names = [b for lay in layout for b in lay["bodies"]]
        # ------------------------------------------------ spline coefficients
        tab_off = np.zeros(n, dtype=np.int64)
        tab_nint = np.array([len(g) - 1 for g in self.grids], dtype=np.int64)
        tab_ncol = np.array([lay["ncol"] for lay in layout], dtype=np.int64)
        tab_lo = np.zeros(n)
        tab_h = np.zeros(n)
        tab_per = np.array(self.periodic, dtype=np.int64)
        # a periodic table's coefficients are followed by its columns' jumps per turn
        tab_size = 4 * tab_nint * tab_ncol + tab_per * tab_ncol
        tab_off[1:] = np.cumsum(tab_size)[:-1]
        coef = np.empty(int(np.sum(tab_size)))
        for k in range(n):
            size = int(tab_size[k])
            if k in reused and like is not None:
                o = int(like._ints["tab_off"][k])
                coef[tab_off[k]:tab_off[k] + size] = like.model.coef[o:o + size]
            elif self.periodic[k]:
                data = np.concatenate(cols_rhs[k] + cols_post[k], axis=1)
                ns = int(4 * tab_nint[k] * tab_ncol[k])
                _, jump = _periodic_coefficients(self.grids[k], data,
                                                 out=coef[tab_off[k]:tab_off[k] + ns])
                coef[tab_off[k] + ns:tab_off[k] + size] = jump
            else:
                data = np.concatenate(cols_rhs[k] + cols_post[k], axis=1)
                _spline_coefficients(self.grids[k], data,
                                     out=coef[tab_off[k]:tab_off[k] + size])
            tab_lo[k] = self.grids[k][0]
            tab_h[k] = (self.grids[k][-1] - self.grids[k][0]) / (len(self.grids[k]) - 1)
        nlam = np.array([lay["nlam"] for lay in layout], dtype=np.int64)
        lam_off = np.concatenate([[0], np.cumsum(nlam)[:-1]]).astype(np.int64)

        def colk(name: str) -> np.ndarray:
            return np.array([lay["col"].get(name, -1) for lay in layout], dtype=np.int64)
        e_kind = np.array([0 if isinstance(f, Spring) else 1 for f in self.e_list], np.int64)
        e_mode = np.array([{"both": 0, "tension": 1, "compression": 2}[f.mode]
                           if isinstance(f, Spring) else 0 for f in self.e_list], np.int64)
        e_pa = np.array([refs.index(f.a) for f in self.e_list], np.int64)
        e_pb = np.array([refs.index(f.b) for f in self.e_list], np.int64)
        c_pa = np.array([refs.index(f.a) for f in self.c_list], np.int64)
        c_pb = np.array([refs.index(f.b) for f in self.c_list], np.int64)
        c_axis = np.zeros((len(self.c_list), 2))
        c_has = np.zeros(len(self.c_list), np.int64)
        for i, f in enumerate(self.c_list):
            if f.axis is not None:
                c_axis[i] = f.axis
                c_has[i] = 1
        self.marks = list(marks)
        # the kernel's mark rows: travel marks (from the start value), then the stop
        # conditions (absolute levels; terminal or not)
        mk_rows = [(chans.index(c_), lv, dr, 0, 0) for c_, lv, dr in marks] + \
            [(chans.index(s_.output), float(s_.value), int(s_.direction), 1,
              1 if s_.terminal else 0) for s_ in self.stops]
        mk_ch = np.array([r_[0] for r_ in mk_rows], np.int64)
        mk_level = np.array([r_[1] for r_ in mk_rows], float)
        mk_dir = np.array([r_[2] for r_ in mk_rows], np.int64)
        mk_abs = np.array([r_[3] for r_ in mk_rows], np.int64)
        mk_term = np.array([r_[4] for r_ in mk_rows], np.int64)
        nc = len(self.c_list)
        nj = len(self.j_list)
        self.ny = 2 * n + 1 + nc + nj
        ints: dict[str, np.ndarray] = {
            "tab_off": tab_off, "tab_nint": tab_nint, "tab_ncol": tab_ncol,
            "ncol_rhs": np.array([lay["n_rhs"] for lay in layout], np.int64),
            "col_I": colk("I"), "col_C": colk("C"), "col_Vg": colk("Vg"),
            "col_Mg": colk("Mg"), "nlam": nlam, "lam_off": lam_off, "col_Lg": colk("Lg"),
            "col_La": colk("La"), "col_Lw": colk("Lw"),
            "fric": np.array([1 if lay["fric"] else 0 for lay in layout], np.int64),
            "ncol_nofric": np.array([lay["n_nofric"] for lay in layout], np.int64),
            "j_first": np.array([next((i for i, (kk, _) in enumerate(self.j_list) if kk == k),
                                      0) for k in range(n)], np.int64),
            "j_end": np.array([max((i + 1 for i, (kk, _) in enumerate(self.j_list) if kk == k),
                                   default=0) for k in range(n)], np.int64),
            "col_kin": colk("kin"),
            "nbody": np.array([lay["nbody"] for lay in layout], np.int64),
            "tab_periodic": tab_per,
            "p_asm": p_asm, "p_col": p_col, "p_lam": p_lam,
            "e_kind": e_kind, "e_mode": e_mode, "e_pa": e_pa, "e_pb": e_pb,
            "r_kind": np.array([0 if isinstance(f, TorsionSpring) else 1
                                for f in self.r_list], np.int64),
            "r_asm": r_asm, "r_col": r_col, "r_lam": r_lam,
            "c_pa": c_pa, "c_pb": c_pb, "c_hasaxis": c_has,
            "s_asm": np.array([k for k, _ in self.s_list], np.int64), "s_col": s_col,
            "j_asm": np.array([k for k, _ in self.j_list], np.int64), "j_col": j_col,
            "j_row": j_row,
            "j_kind": np.array([0 if jf.kind == "revolute" else 1 for _, jf in self.j_list],
                               np.int64), "j_G": j_G,
            "l_asm": np.array([k for k, _, _ in self.limits], np.int64),
            "l_dir": np.array([d for _, _, d in self.limits], np.int64),
            "ch_asm": ch_asm, "ch_col": ch_col, "mk_ch": mk_ch, "mk_dir": mk_dir,
            "mk_abs": mk_abs, "mk_term": mk_term}
        floats: dict[str, np.ndarray] = {
            "tab_lo": tab_lo, "tab_h": tab_h, "p_fix_x": p_fix[:, 0], "p_fix_y": p_fix[:, 1],
            "r_const": r_const, "c_axis_x": c_axis[:, 0], "c_axis_y": c_axis[:, 1],
            "l_theta": np.array([t for _, t, _ in self.limits], float), "mk_level": mk_level}
        # latch loads: the locked bodies of the first assembly's system
        s0 = co.dyn[0].system
        lq: list[tuple[int, int, int, int, float, float, float, float]] = []
        self.latch_bodies = [b.name for b in s0.fixed]
        self.latch_ok = True
        grav = np.asarray(mech.gravity, float)
        for sl, body in enumerate(s0.fixed):
            ext = s0.nb + 1 + sl
            cg = np.asarray(s0.r_fixed[1 + sl], float)
            lq.append((sl, 2, 0, 0, body.mass * grav[0], body.mass * grav[1], 0.0, 0.0))
            for i, ref in enumerate(refs):
                if ref.split(".")[0] == body.name:
                    lq.append((sl, 0, i, 0, 0.0, 0.0, float(cg[0]), float(cg[1])))
            for ji, (kk, jf) in enumerate(self.j_list):
                if kk != 0 or ext not in (jf.a, jf.b):
                    continue
                if jf.kind != "revolute":
                    self.latch_ok = False  # a locked guide's load is not tabulated
                    continue
                jm = mech.joint(jf.name)
                ref = jm.b if jf.b == ext else jm.a  # type: ignore[union-attr]
                arm = fixed_sys.point_state(ref, ks_fixed)[0] - cg
                lq.append((sl, 1, ji, 1 if jf.b == ext else -1, 0.0, 0.0, float(arm[0]),
                           float(arm[1])))
            for ri, f in enumerate(self.r_list):  # joint elements' torques on it
                j = mech.joint(f.joint)
                for end, sg in ((j.b, 1), (j.a, -1)):  # type: ignore[union-attr]
                    if end.split(".")[0] == body.name:
                        lq.append((sl, 3, ri, sg, 0.0, 0.0, 0.0, 0.0))
        ints.update({"lq_slot": np.array([q[0] for q in lq], np.int64),
                     "lq_kind": np.array([q[1] for q in lq], np.int64),
                     "lq_index": np.array([q[2] for q in lq], np.int64),
                     "lq_sign": np.array([q[3] for q in lq], np.int64)})
        floats.update({"lq_fx": np.array([q[4] for q in lq], float),
                       "lq_fy": np.array([q[5] for q in lq], float),
                       "lq_ax": np.array([q[6] for q in lq], float),
                       "lq_ay": np.array([q[7] for q in lq], float)})
        sizes = {"ra": n, "rp": len(refs), "re": len(self.e_list), "rr": len(self.r_list),
                 "rc": nc, "rs": len(self.s_list), "rj": nj, "rl": len(self.limits),
                 "rk": len(chans), "rh": len(mk_rows), "rq": len(lq)}
        rows = sum(sizes.values())
        MI = np.zeros((rows, 20), np.int64)
        MF = np.zeros((rows, max(len(fc) for _, fc in kern.BLOCKS.values())))
        first: dict[str, int] = {}
        r0 = 0
        for blk, (icols, fcols) in kern.BLOCKS.items():
            first[blk] = r0
            for c_i, name in enumerate(icols):
                MI[r0:r0 + sizes[blk], c_i] = ints[name]
            for c_i, name in enumerate(fcols):
                MF[r0:r0 + sizes[blk], c_i] = floats[name]
            r0 += sizes[blk]
        self.model = kern.Model(n, nc, nj, self.ny, sizes["re"], sizes["rr"], sizes["rs"],
                             sizes["rl"], sizes["rh"], sizes["rk"], sizes["rp"], len(lq),
                             len(self.latch_bodies),
                             *(first[b] for b in kern.BLOCKS), MI, MF,
                             coef)
        self._ints = ints
        # per-assembly n_rhs may differ: the kernel reads ncol_rhs columns of each,
        # so pad the request to each table's own width
        self.ncol_max = int(tab_ncol.max())
        self.equilibrium = np.array(eq, dtype=np.bool_)
        self.scale = np.array(co.scale, float)
        self.theta_start_guess = centre.copy()  # declared starts; equilibrium guesses
        self._drawn = np.array([co.dyn[k].path.theta0 for k in range(n)], float)

    def fingerprint(self, k: int) -> str:
        """The digest of assembly k's table (:meth:`_AsmSpec.fingerprint`): equal for two
        tabulated operations exactly when that assembly's tables are equal."""
        fp = self._fingerprints[k]
        if fp is None:
            fp = self._fingerprints[k] = self._specs[k].fingerprint(*self._fingerprint_args[k])
        return fp

    def _table_columns(self, k: int, col: dict[str, int], mine: list[int], my_r: list[int],
                       my_s: list[int], my_j: list[int], my_ch: list[int],
                       p_col: np.ndarray, p_lam: np.ndarray, r_asm: np.ndarray,
                       r_col: np.ndarray, r_lam: np.ndarray, s_col: np.ndarray,
                       j_col: np.ndarray, j_row: np.ndarray, j_G: np.ndarray,
                       ch_col: np.ndarray) -> None:
        """Where each element of assembly k finds its columns in the table (in place)."""
        for i in mine:
            p_col[i] = col[f"p{i}"]
            p_lam[i] = col.get(f"L{i}", -1)
        for ri in my_r:
            r_asm[ri] = k
            r_col[ri] = col[f"r{ri}"]
            r_lam[ri] = col.get(f"Lr{ri}", -1)
        for si in my_s:
            s_col[si] = col[f"s{si}"]
            self.s_sign[si] = 1.0 if self.s_list[si][1].min is not None else -1.0
        for ji in my_j:
            jf = self.j_list[ji][1]
            j_col[ji] = col.get(f"j{ji}", -1)
            j_row[ji] = jf.rows.start
            j_G[ji] = col.get(f"LG{ji}", -1)
        for ci in my_ch:
            ch_col[ci] = col[f"c{ci}"]

    # ------------------------------------------------------------------ checks
    def friction_fits(self, mech: Mechanism) -> bool:
        """Whether design ``mech`` (of these tables' geometry) has no joint friction
        (Coulomb, static or viscous) on an assembly whose tables have no friction loop —
        tables built from a model without friction there (the kernel would run such a
        design frictionless).  With friction ``"off"`` every design fits."""
        if self.friction == "off":
            return True
        for k in range(self.n):
            if self.co.fric[k]:
                continue
            if any(joint_rubs(mech.joint(jf.name)) for jf in self.co.kin[k].joints):
                return False
        return True

    @staticmethod
    def _check(mech: Mechanism, op: Operation, stops: Sequence[StopCondition]) -> None:
        why = unsupported(mech, op, stops)
        if why is not None:
            raise TabulationError(why, "tabulated engine")

    # ------------------------------------------------------------------ designs
    def params(self, mech: Mechanism, *, t_end: float | None = None,
               max_events: int = 2000) -> tuple[Any, np.ndarray, np.ndarray]:
        """The kernel parameters of design ``mech`` (same geometry as the tabulated
        one, else :class:`TabulationError`), with the preloads' free lengths
        still to settle: returns (params, e_preload, r_preload)."""
        if geometry_key(mech, self.op.name) != self.key:
            raise TabulationError("the design changes the geometry (bodies, points, "
                                        "joints or element topology) of the tabulated model",
                                        "tabulated engine")
        if not self.friction_fits(mech):
            raise TabulationError("the design has joint friction on an assembly tabulated "
                                  "without friction (tables of a frictionless model); "
                                  "tabulate the design itself", "tabulated engine")
        forces = {f.name: f for f in mech.forces}
        ne, nr = len(self.e_list), len(self.r_list)
        e_par = np.zeros((ne, 4))
        e_pre = np.full(ne, np.nan)
        for i, f0 in enumerate(self.e_list):
            f = forces[f0.name]
            if isinstance(f, Spring):
                e_par[i] = (f.stiffness, f.free_length if f.free_length is not None else 0.0,
                            f.gap, 0.0)
                if f.free_length is None:
                    e_pre[i] = float(f.preload or 0.0)
            else:
                e_par[i, 3] = f.damping  # type: ignore[union-attr]
        r_par = np.zeros((nr, 3))
        r_pre = np.full(nr, np.nan)
        for i, f0 in enumerate(self.r_list):
            f = forces[f0.name]
            if isinstance(f, TorsionSpring):
                r_par[i] = (f.stiffness, f.free_angle if f.free_angle is not None else 0.0, 0.0)
                if f.free_angle is None:
                    r_pre[i] = float(f.preload or 0.0)
            else:
                r_par[i, 2] = f.damping  # type: ignore[union-attr]
        cmap = {c.name: c for c in mech.contacts}
        c_par = np.zeros((len(self.c_list), 5))
        for i, c0 in enumerate(self.c_list):
            c = cmap[c0.name]
            c_par[i] = (c.stiffness, c.exponent, CONTACT_LAWS[c.law](c.restitution),
                        c.clearance, c.rest_speed)
        jmap = {j.name: j for j in mech.joints}
        j_par = np.zeros((len(self.j_list), 5))
        for i, (_, jf) in enumerate(self.j_list):
            j = jmap[jf.name]
            mu = j.mu if self.friction != "off" else 0.0
            mus = (j.mu if j.mu_static is None else j.mu_static) if self.friction != "off" \
                else 0.0
            rad = j.pin_radius if not isinstance(j, Prismatic) else 1.0
            j_par[i] = (mu, mus, rad, j.viscous if self.friction != "off" else 0.0,
                        getattr(j, "length", 0.0) or 0.0)
        smap = {h.name: h for h in mech.hard_stops}
        s_par = np.zeros((len(self.s_list), 4))
        for i, (_, hs0) in enumerate(self.s_list):
            hs = smap[hs0.name]
            lim = hs.min if hs.min is not None else hs.max
            s_par[i] = (hs.restitution, hs.rest_speed, 1.0 if hs.latch else 0.0,
                        self.s_sign[i] * float(lim))  # type: ignore[arg-type]
        op = mech.operation(self.op.name)
        tf = op.t_end if t_end is None else float(t_end)
        theta0 = self.theta_start_guess.copy()
        omega0 = np.array([p.omega0 for p in self.co.parts], float)
        p = kern.Params(e_par, r_par, c_par, j_par, s_par, theta0, omega0, float(tf),
                     self.rtol, self.atol, int(max_events), 2_000_000, 0.0, False)
        return p, e_pre, r_pre

    def work(self) -> Any:
        """Scratch arrays for the kernel (one per thread)."""
        m = self.model
        n = self.n
        return kern.Work(np.zeros((n, self.ncol_max)), np.zeros(n),
                      np.zeros(int(np.sum(self._ints["nlam"])) or 1),
                      np.zeros(int(np.sum(self._ints["nlam"])) or 1),
                      np.zeros(max(m.nj, 1)), np.zeros(max(m.nj, 1)), np.zeros(n), np.zeros(n),
                      np.zeros(max(m.nc, 1)), np.zeros(2), np.zeros(n, np.bool_), np.ones(n),
                      np.zeros(max(m.nc, 1)), np.zeros(max(m.nmk, 1)),
                      np.zeros(2 * max(m.np_, 1)), np.zeros(max(m.nj, 1)),
                      np.zeros((max(m.np_, 1), 6)), np.zeros(m.ny), np.zeros(n, np.bool_),
                      np.zeros(1, np.int64), np.zeros(max(m.nj, 1)), np.zeros(2, np.int64),
                      np.zeros(max(m.nj, 1)), np.zeros(max(m.nj, 1)), np.zeros(max(m.nj, 1)),
                      np.zeros(max(m.nj, 1)))

    def start(self, mech: Mechanism, *, t_end: float | None = None,
              free_lengths: Mapping[str, float] | None = None,
              theta0s: Mapping[str, float] | None = None,
              omega0s: Mapping[str, float] | None = None,
              guesses: Mapping[str, float] | None = None) -> Any:
        """Kernel parameters of design ``mech`` with its start settled as the coupled
        engine does: free lengths from the preloads at the start of the model's first
        operation, assemblies without a declared start in static equilibrium.

        ``theta0s`` / ``omega0s``: start coordinates (rad or m) and rates (rad/s or m/s)
        by coordinate joint name, overriding the operation's (an assembly given a start
        coordinate no longer starts in equilibrium); ``guesses``: start guesses of the
        assemblies that still do (default: their drawn coordinates) — as
        :class:`~toggledyn.dynamics.coupled.CoupledOperation` takes them."""
        for what, given in (("theta0s", theta0s), ("omega0s", omega0s),
                            ("guesses", guesses)):
            unknown = sorted(set(given or {}) - set(self.assemblies))
            if unknown:
                raise ModelError(f"{what} names {', '.join(unknown)}, which is no assembly's "
                                 f"coordinate (they are {', '.join(self.assemblies)})",
                                 f"operation {self.op.name}")
        p, e_pre, r_pre = self.params(mech, t_end=t_end)
        w = self.work()
        if self.model.nc:
            w.v_in[:] = p.c_par[:, 4]
        if free_lengths is None and not self.first_is_op:
            first = mech.operations[0]
            free_lengths = CoupledOperation(mech, first, friction="off").free_lengths
        if free_lengths is not None:
            for i, f in enumerate(self.e_list):
                if isinstance(f, Spring):
                    p.e_par[i, 1] = free_lengths[f.name]
            for i, f in enumerate(self.r_list):
                if isinstance(f, TorsionSpring):
                    p.r_par[i, 1] = free_lengths[f.name]
            update = False
        else:
            update = True
        # equilibrium assemblies start from their drawn coordinate (or the guess given)
        eq = self.equilibrium.copy()
        for k, name in enumerate(self.assemblies):
            if theta0s and name in theta0s:
                p.theta0[k] = float(theta0s[name])
                eq[k] = False
            elif eq[k]:
                p.theta0[k] = float((guesses or {}).get(name, self._drawn[k]))
            if omega0s and name in omega0s:
                p.omega0[k] = float(omega0s[name])
        res = kern.settle(self.model, p, w, eq, update, e_pre, r_pre, self.scale)
        if eq.any() and not res <= 1e-8 * max(1.0, res):
            names = ", ".join(self.assemblies[k] for k in range(self.n) if eq[k])
            raise ModelError(f"no static equilibrium found for the assemblies on {names} at "
                             f"the start (residual {res:.3g})", f"operation {self.op.name}")
        for i, f in enumerate(self.e_list):
            if isinstance(f, Spring) and p.e_par[i, 1] < 0:
                raise ModelError(f"the preload needs a negative free length "
                                 f"({p.e_par[i, 1]:.4g} m); lower the preload or raise the "
                                 "stiffness", f"spring {f.name}")
        return p

    def run(self, p: Any, w: Any = None, *, reactions: bool = False,
            record: int = 0, max_wall_s: float | None = None) -> TabRun:
        """Simulate the design with kernel parameters ``p`` (from :meth:`start`);
        ``reactions``: also track every joint's largest load (``TabRun.peak_loads``);
        ``record``: keep the trajectory (room for that many records, grown as needed;
        ``TabRun.trajectory``); ``max_wall_s``: the wall-time guard (s) — a watchdog
        thread ends a longer run with status ``"wall"`` (the step guard is
        ``p.max_steps``)."""
        m = self.model
        w = w if w is not None else self.work()
        if record:  # a first run after an install: the recorder compiles meanwhile
            warm.wait(before=lambda: _compile_recorder(self, p))
        else:
            warm.wait()
        cap = int(record)
        w.stop[0] = 0
        token = WATCHDOG.arm(float(max_wall_s), w.stop) if max_wall_s is not None else None
        try:
            while True:
                rec = (np.empty(cap), np.empty((cap, m.ny)), np.empty((cap, m.ny)),
                       np.empty((cap, 2 * self.n + m.nc + 2 + m.nj)), np.zeros(2, np.int64),
                       np.zeros((cap, 7, m.ny)))
                run = self._run(p, w, reactions, rec)
                if not rec[4][1] or run.status == "wall":
                    break
                cap *= 4
        finally:
            if token is not None:
                WATCHDOG.disarm(token)
            w.stop[0] = 0
        if cap:
            k = int(rec[4][0])
            run.trajectory = (rec[0][:k].copy(), rec[1][:k].copy(), rec[2][:k].copy(),
                              rec[3][:k].copy(), rec[5][:k].copy())
        return run

    def _run(self, p: Any, w: Any, reactions: bool, rec: tuple[np.ndarray, ...]) -> TabRun:
        m = self.model
        ev_kind = np.empty(kern.MAX_EV, np.int64)
        ev_idx = np.empty(kern.MAX_EV, np.int64)
        ev_t = np.empty(kern.MAX_EV)
        ev_y = np.empty((kern.MAX_EV, m.ny))
        ev_v = np.zeros(kern.MAX_EV)
        track = np.zeros(3 + max(m.nj, 1) + len(self.latch_bodies))
        y0 = np.zeros(m.ny)
        y0[:self.n] = p.theta0
        y0[self.n:2 * self.n] = p.omega0
        status, nev, t, y, steps = kern.simulate(m, p, w, self.friction != "off", ev_kind,
                                                 ev_idx, ev_t, ev_y, ev_v, track, reactions,
                                                 *rec)
        events = []
        labels = self._ev_labels
        for code, idx, te, ye, ve in zip(ev_kind[:nev].tolist(), ev_idx[:nev].tolist(),
                                         ev_t[:nev].tolist(), ev_y[:nev], ev_v[:nev].tolist(),
                                         strict=True):
            label = labels.get((code, idx))
            if label is None:
                label = labels[(code, idx)] = (self._ev_kind(code, idx),
                                               self._ev_name(code, idx))
            events.append((label[0], label[1], te, ye.copy(), ve))
        run = TabRun(STATUS[int(status)], float(t), events, np.array(y), y0, int(steps),
                     float(track[0]), float(track[1]), params=p)
        if reactions:
            run.peak_loads = {jf.name: float(track[3 + i])
                              for i, (_, jf) in enumerate(self.j_list)}
            run.latch_loads = {b: float(track[3 + m.nj + i])
                               for i, b in enumerate(self.latch_bodies)}
        run.end = self.report(p, w, run.y_final)
        w.held[:] = False  # the start: nothing held, contacts damp with their rest speed
        if m.nc:
            w.v_in[:] = p.c_par[:, 4]
        run.start = self.report(p, w, y0)
        w.held[:] = run.end["held"]
        w.v_in[:] = run.end["v_in"]
        return run

    _KINDS: ClassVar[dict[int, str]] = {
              kern.EV_IMPACT: "impact", kern.EV_LATCHED: "latched", kern.EV_REST: "rest",
              kern.EV_RELEASE: "release", kern.EV_STALL: "stall", kern.EV_STUCK: "stuck",
              kern.EV_TOUCH: "touch", kern.EV_SEPARATION: "separation", kern.EV_MARK: "mark",
              kern.EV_LOCKUP: "lockup", kern.EV_TEND: "t_end", kern.EV_BREAKAWAY: "release",
              kern.EV_STALLED: "stalled"}

    def _ev_kind(self, code: int, idx: int) -> str:
        """The event kind of a kernel event: a stop condition's crossing is ``"stop"``
        (terminal) or ``"condition"`` (logged), a travel mark's ``"mark"``."""
        if code == kern.EV_MARK and idx >= len(self.marks):
            return "stop" if self.stops[idx - len(self.marks)].terminal else "condition"
        return self._KINDS[code]

    def _ev_name(self, code: int, idx: int) -> str:
        if code in (kern.EV_IMPACT, kern.EV_LATCHED):
            return self.s_list[idx][1].name
        if code == kern.EV_REST:
            return f"rests on {self.s_list[idx][1].name}"
        if code == kern.EV_RELEASE:
            return f"leaves {self.s_list[idx][1].name}"
        if code == kern.EV_BREAKAWAY:
            return f"breaks away {self.assemblies[idx]}"
        if code in (kern.EV_TOUCH, kern.EV_SEPARATION):
            return self.c_list[idx].name
        if code == kern.EV_MARK and idx >= len(self.marks):
            return self.stops[idx - len(self.marks)].label
        if code == kern.EV_MARK:
            c_, lv, _dr = self.marks[idx]
            return f"{c_}@{lv:.9g}"
        if code in (kern.EV_STALL, kern.EV_STUCK, kern.EV_STALLED):
            return self.assemblies[idx]
        return ""

    def _report(self, p: Any, w: Any, y: np.ndarray) -> tuple[np.ndarray, ...]:
        """The kernel's report at state y: (e_len m, e_force N, e_pot J, r_pot J, c_gap m,
        c_force N, c_pot J, vg J, channels (value, rate), kinetic J by body)."""
        ne, nr, nc = len(self.e_list), len(self.r_list), len(self.c_list)
        out = (np.empty(ne), np.empty(ne), np.empty(ne), np.empty(nr), np.empty(nc),
               np.empty(nc), np.empty(nc), np.empty(self.n),
               np.empty((len(self.channels), 2)), np.empty(len(self.body_names)))
        kern.report(self.model, p, w, np.asarray(y, float), *out)
        return out

    def spring_lengths(self, p: Any, w: Any, y: np.ndarray) -> np.ndarray:
        """The lengths (m) of the tabulated springs and dampers (``e_list``) at state y:
        :meth:`report`'s ``e_len`` (the same kernel report, without building its
        dictionary)."""
        return self._report(p, w, y)[0]

    def report(self, p: Any, w: Any, y: np.ndarray) -> dict[str, Any]:
        """Element states, channels and kinetic energies at state y."""
        (e_len, e_force, e_pot, r_pot, c_gap, c_force, c_pot, vg, chans,
         kin) = self._report(p, w, y)
        return {"e_len": e_len, "e_force": e_force, "e_pot": e_pot, "r_pot": r_pot,
                "c_gap": c_gap, "c_force": c_force, "c_pot": c_pot, "vg": vg,
                "channels": {name: (float(chans[i, 0]), float(chans[i, 1]))
                             for i, name in enumerate(self.channels)},
                "kinetic": dict(zip(self.body_names, kin.tolist(), strict=True)),
                "held": w.held.copy(), "v_in": w.v_in.copy()}

    def poses(self, k: int, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Assembly k's body coordinates q (x m, y m, angle rad per free body; shape
        (len(theta), nq)) and their coefficients h = dq/dθ at the coordinates ``theta``,
        from the exact branch states at the table nodes: on each interval the quintic
        Hermite curve through q, h and h' = d²q/dθ² at its two nodes (for q) and the
        cubic one through h and h' (for h) — local, so that a result's samples cost no
        spline solve over every node; a coordinate beyond the grid takes its end
        interval's curves, as the kernel's interpolation does.  On a periodic table θ is
        wrapped into the period and the bodies' angles get the whole turns wrapped off
        (the period's turns of each angle, as :func:`_periodic_coefficients` takes
        them)."""
        grid = self.grids[k]
        Q, H, HP = self.node_q[k], self.node_h[k], self.node_hp[k]
        th = np.atleast_1d(np.asarray(theta, float))
        nint = len(grid) - 1
        step = (float(grid[-1]) - float(grid[0])) / nint
        turns = None
        if self.periodic[k]:
            th, turns = _wrapped(grid, th)
        i = np.clip(np.floor((th - grid[0]) / step).astype(np.int64), 0, nint - 1)
        q = _hermite5(th, grid[i], Q[i], H[i], HP[i], grid[i + 1], Q[i + 1], H[i + 1],
                      HP[i + 1])
        h = _hermite3(th, grid, H, HP)
        if turns is not None:
            jump = np.zeros(Q.shape[1])
            turn = 2.0 * math.pi
            jump[2::3] = turn * np.round((Q[-1, 2::3] - Q[0, 2::3]) / turn)
            q = q + turns[:, None] * jump[None, :]
        return q, h

    def column(self, k: int, col: int, theta: np.ndarray) -> np.ndarray:
        """Column ``col`` of assembly k's table (the kernel's splines) at the
        coordinates ``theta`` (rad or m), vectorized."""
        nc = int(self._ints["tab_ncol"][k])
        off = int(self._ints["tab_off"][k])
        ns = 4 * (len(self.grids[k]) - 1) * nc
        c = self.model.coef[off:off + ns]
        jump = self.model.coef[off + ns + col:off + ns + col + 1] if self.periodic[k] \
            else None
        return self._at(k, c.reshape(-1, 4, nc)[:, :, col:col + 1], theta, jump)[:, 0]

    def _at(self, k: int, coef: np.ndarray, theta: np.ndarray,
            jump: np.ndarray | None = None) -> np.ndarray:
        """Piecewise cubics ``coef`` (nint, 4, ncol) on assembly k's grid at ``theta``:
        (len(theta), ncol); a coordinate beyond the grid takes its end interval's
        cubic, as the kernel's interpolation does — or, with the columns' ``jump`` per
        turn (ncol,) of a periodic table, is wrapped into the period and the jumps of
        the whole turns wrapped off added (the kernel's :func:`_kernel._periodic_row`)."""
        grid = self.grids[k]
        th = np.atleast_1d(np.asarray(theta, float))
        nint = len(grid) - 1
        step = (float(grid[-1]) - float(grid[0])) / nint
        turns = None
        if jump is not None:
            th, turns = _wrapped(grid, th)
        i = np.clip(np.floor((th - grid[0]) / step).astype(np.int64), 0, nint - 1)
        dx = (th - (grid[0] + i * step))[:, None]
        c = coef[i]  # (len(theta), 4, ncol)
        v = ((c[:, 0] * dx + c[:, 1]) * dx + c[:, 2]) * dx + c[:, 3]
        if turns is not None:
            v = v + turns[:, None] * jump[None, :]
        return v

    def _row(self, k: int, theta: float) -> np.ndarray:
        vals = np.zeros((self.n, self.ncol_max))
        tab_ncol_k = self._ints["tab_ncol"][k]
        m = self.model
        kern.interp(m.MI, m.MF, m.coef, m.ra, k, theta, int(tab_ncol_k), vals)
        return vals[k]

    def channel(self, name: str, y: np.ndarray) -> tuple[float, float]:
        """(value, rate) of a tabulated channel at state y (rate 0 for a held assembly is
        not known here: the raw θ' is used)."""
        ci = self.channels.index(name)
        k = int(self._ints["ch_asm"][ci])
        vals = self._row(k, float(y[k]))
        c0 = int(self._ints["ch_col"][ci])
        return float(vals[c0]), float(vals[c0 + 1] * y[self.n + k])
