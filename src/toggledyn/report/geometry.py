"""Where the parts of a mechanism are: poses and element geometry for drawings.

No plotting here (no matplotlib): these functions turn the project's kinematics into
plain positions (m, global frame) that :mod:`toggledyn.report.draw`,
:mod:`toggledyn.report.animate` and the HTML report draw.

A *pose* of a body is ``(x m, y m, angle rad)`` of its body frame in the global frame,
the convention of :attr:`toggledyn.model.elements.Body.pose`.  Poses come from

* the model as written (the drawing position, :func:`drawing_poses`);
* the assembled start of an operation (:func:`start_poses`), from the operation's
  compiled assemblies (:class:`~toggledyn.dynamics.coupled.CoupledOperation`: the
  path's state at each assembly's start, equilibrium starts solved) — what
  :func:`toggledyn.simulate` starts from;
* a simulated motion (:func:`result_poses`), from the result's ``body.NAME.x|y|angle``
  channels; bodies the operation locks stay at their drawing pose (as the kinematics
  hold them).

Nothing here solves the geometry again.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from toggledyn.errors import ModelError
from toggledyn.model.elements import GROUND, Mechanism, Operation

if TYPE_CHECKING:
    from toggledyn.result import SimulationResult

Pose = tuple[float, float, float]
Poses = dict[str, Pose]


def _rot(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s], [s, c]])


def drawing_poses(mech: Mechanism) -> Poses:
    """Every body's pose as written in the model (the drawing position)."""
    return {b.name: tuple(float(v) for v in b.pose) for b in mech.bodies}  # type: ignore[misc]


@dataclass(frozen=True)
class Assembled:
    """The mechanism assembled at the start of an operation.

    ``poses``: body poses (m, rad); ``free_lengths``: every spring's free length (m) or
    torsion spring's free angle (rad), as the dynamics resolved them from the preloads;
    ``locked``: the bodies the operation holds; ``coordinates``: each assembly's
    coordinate joint → its start value (rad or m).
    """

    poses: Poses
    free_lengths: dict[str, float]
    locked: tuple[str, ...]
    coordinates: dict[str, float]


def start_poses(mech: Mechanism, operation: Operation | str | None = None) -> Assembled:
    """The mechanism at the assembled start of ``operation`` (default: the first).

    The start is the operation's declared one (``theta0``, assemblies in equilibrium where
    the model asks for it), as :func:`toggledyn.simulate` uses when the operation is run
    on its own.
    """
    from toggledyn.dynamics.coupled import CoupledOperation

    op = operation if isinstance(operation, Operation) else mech.operation(operation)
    co = CoupledOperation(mech, op, friction="off")
    poses = drawing_poses(mech)
    for k, d in enumerate(co.dyn):
        ks = d.path.state(float(co.theta0[k]))
        r, phi = d.system.ext_pose(ks.q)
        for name in co.parts[k].bodies:
            i = d.system.ext_index[name]
            b = mech.body(name)
            a = float(phi[i])
            origin = r[i] - _rot(a) @ np.array(b.cg)
            poses[name] = (float(origin[0]), float(origin[1]), a)
    coords = {p.coordinate: float(co.theta0[k]) for k, p in enumerate(co.parts)}
    return Assembled(poses, dict(co.free_lengths), tuple(op.locked), coords)


def first_free_lengths(mech: Mechanism) -> dict[str, float]:
    """Free lengths (m) / free angles (rad) resolved at the start of the first operation
    (the model's reference for its preloads); empty without operations."""
    if not mech.operations:
        return {}
    return start_poses(mech, mech.operations[0]).free_lengths


def result_poses(mech: Mechanism, result: SimulationResult,
                 index: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Body poses along a simulated motion: body → array (n, 3) of (x m, y m, angle rad)
    at the samples ``index`` (default: all), from the result's ``body.NAME.x|y|angle``
    channels; a body without channels (locked in the operation) keeps its drawing pose.
    """
    idx = np.arange(len(result.t)) if index is None else np.asarray(index, dtype=int)
    out: dict[str, np.ndarray] = {}
    for b in mech.bodies:
        key = f"body.{b.name}"
        if f"{key}.angle" in result.channels:
            a = np.asarray(result.channels[f"{key}.angle"], float)[idx]
            x = np.asarray(result.channels[f"{key}.x"], float)[idx]
            y = np.asarray(result.channels[f"{key}.y"], float)[idx]
            c, s = np.cos(a), np.sin(a)
            ox = x - (c * b.cg[0] - s * b.cg[1])
            oy = y - (s * b.cg[0] + c * b.cg[1])
            out[b.name] = np.column_stack([ox, oy, a])
        else:
            out[b.name] = np.tile(np.array(b.pose, float), (len(idx), 1))
    return out


def point(mech: Mechanism, poses: Mapping[str, Pose], ref: str) -> np.ndarray:
    """Global position (m) of point ``"body.point"`` (``"ground.NAME"``, ``"body.cg"``)."""
    body, _, name = ref.partition(".")
    if body == GROUND:
        return np.array(mech.ground[name], float)
    b = mech.body(body)
    local = np.array(b.cg if name == "cg" else b.points[name], float)
    x, y, a = poses[body]
    return np.array([x, y]) + _rot(a) @ local


def all_points(mech: Mechanism, poses: Mapping[str, Pose]) -> dict[str, np.ndarray]:
    """Every named point of the mechanism (ground points and all bodies' points), m."""
    out = {f"{GROUND}.{k}": np.array(v, float) for k, v in mech.ground.items()}
    for b in mech.bodies:
        for p in b.points:
            out[f"{b.name}.{p}"] = point(mech, poses, f"{b.name}.{p}")
    return out


def size(mech: Mechanism) -> float:
    """A characteristic size of the drawing (m): the larger side of the bounding box of
    every point in the drawing position (at least 1 mm)."""
    pts = np.array(list(all_points(mech, drawing_poses(mech)).values()))
    if len(pts) < 2:
        return 0.1
    return max(float(np.max(np.ptp(pts, axis=0))), 1e-3)


def body_outline(body_points: Mapping[str, tuple[float, float]]) -> tuple[str, list[str]]:
    """How to draw a body from its points (body frame): ``("block", [p])`` for one
    point, ``("bar", [p, q])`` for points on a line (the two extreme ones) and
    ``("plate", [hull...])`` for the convex hull in counter-clockwise order."""
    names = list(body_points)
    if not names:
        return "none", []
    if len(names) == 1:
        return "block", names
    P = np.array([body_points[n] for n in names], float)
    span = float(np.max(np.ptp(P, axis=0)))
    # extreme pair
    d = np.linalg.norm(P[:, None, :] - P[None, :, :], axis=2)
    i, j = np.unravel_index(int(np.argmax(d)), d.shape)
    u = (P[j] - P[i]) / max(d[i, j], 1e-300)
    off = np.abs((P - P[i]) @ np.array([-u[1], u[0]]))
    if span == 0 or float(np.max(off)) <= 0.02 * span:
        return "bar", [names[i], names[j]]
    hull = _convex_hull(P)
    return "plate", [names[k] for k in hull]


def _convex_hull(P: np.ndarray) -> list[int]:
    order = sorted(range(len(P)), key=lambda k: (P[k, 0], P[k, 1]))

    def turn(o: int, a: int, b: int) -> float:
        return float((P[a, 0] - P[o, 0]) * (P[b, 1] - P[o, 1])
                     - (P[a, 1] - P[o, 1]) * (P[b, 0] - P[o, 0]))
    lower: list[int] = []
    for k in order:
        while len(lower) >= 2 and turn(lower[-2], lower[-1], k) <= 0:
            lower.pop()
        lower.append(k)
    upper: list[int] = []
    for k in reversed(order):
        while len(upper) >= 2 and turn(upper[-2], upper[-1], k) <= 0:
            upper.pop()
        upper.append(k)
    return lower[:-1] + upper[:-1]


def spring_state(mech: Mechanism, name: str, length: float,
                 free_lengths: Mapping[str, float]) -> tuple[float, float]:
    """(deflection m, force N — positive tension) of spring ``name`` at ``length`` m, by
    the dynamics' own spring law."""
    from toggledyn.dynamics.forces import ForceSet, PiecewiseLinear
    from toggledyn.model.elements import Spring

    f = mech.force(name)
    if not isinstance(f, Spring):
        raise ModelError(f"{name!r} is not a spring", f"spring {name}")
    L0 = free_lengths.get(name)
    if L0 is None:
        raise ModelError(f"spring {name}: no free length resolved; give free_length or "
                         "preload", f"spring {name}")
    law = PiecewiseLinear(f.table) if f.table else None
    ften, _, _ = ForceSet.spring_force(f, law, length - L0)
    return length - L0, ften


def joint_position(mech: Mechanism, poses: Mapping[str, Pose], joint: str) -> np.ndarray:
    """Position (m) of a joint: a revolute's pin (its point ``a``), a prismatic's slider
    point."""
    from toggledyn.model.elements import Revolute

    j = mech.joint(joint)
    return point(mech, poses, j.a if isinstance(j, Revolute) else j.slider)


def guide_axis(mech: Mechanism, poses: Mapping[str, Pose], joint: str) -> np.ndarray:
    """Global unit direction of a prismatic joint's guide line."""
    j = mech.joint(joint)
    body = j.guide.split(".")[0]  # type: ignore[union-attr]
    u = np.array(j.axis, float) / math.hypot(*j.axis)  # type: ignore[union-attr]
    a = 0.0 if body == GROUND else poses[body][2]
    return _rot(a) @ u
