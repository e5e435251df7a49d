"""Drawings of a mechanism: bodies, pins, guides, springs, dampers, stops, latches,
contacts, ground, labels and (on request) dimensions.

:func:`draw` draws one position into a matplotlib ``Axes``: the drawing position (the
poses as written in the model), the assembled start of an operation, or any poses
(a frame of a simulated motion).  :func:`draw_figure` makes the figure of
``toggledyn draw``: the drawing position and the assembled start of each operation, one
panel each.  Positions come from :mod:`toggledyn.report.geometry` (the project's
kinematics); lengths are shown in mm, angles in degrees, forces in N.

The figures are made with the object-oriented API (:class:`matplotlib.figure.Figure`):
the user's pyplot backend is never changed.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from toggledyn.model.elements import (
    GROUND,
    Damper,
    Force,
    Mechanism,
    Operation,
    Prismatic,
    Revolute,
    RotaryDamper,
    Spring,
    Torque,
    TorsionSpring,
)
from toggledyn.report import geometry as geo
from toggledyn.report.plots import join_names, new_figure

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

__all__ = ["draw", "draw_figure", "new_figure"]

_BODY_COLORS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#9467bd", "#8c564b", "#e377c2",
                "#17becf", "#bcbd22", "#d62728", "#7f7f7f")
_SPRING_COLOR = "#b22222"
_SLACK_COLOR = "0.55"
_STOP_COLOR = "0.15"
_CONTACT_COLOR = "#6a3d9a"


# ------------------------------------------------------------------------------ labels
class _Labels:
    """Collects labels and merges those at the same place (coincident poles, say), so that
    they do not pile up: names sharing a prefix are joined ("pole1/2/3")."""

    def __init__(self, tol: float) -> None:
        self.tol = tol
        self.items: list[tuple[np.ndarray, str, str, tuple[float, float], dict[str, Any]]] = []

    def add(self, xy: np.ndarray, name: str, detail: str = "",
            offset: tuple[float, float] = (4.0, 4.0), **kw: Any) -> None:
        self.items.append((np.asarray(xy, float), name, detail, offset, kw))

    def render(self, ax: Axes) -> None:
        groups: list[list[int]] = []
        for i, (xy, _, detail, off, _kw) in enumerate(self.items):
            for g in groups:
                xy0, _, d0, off0, _ = self.items[g[0]]
                if np.linalg.norm(xy - xy0) <= self.tol and off == off0 and detail == d0:
                    g.append(i)
                    break
            else:
                groups.append([i])
        anns = []
        for g in groups:
            xy, _, detail, off, kw = self.items[g[0]]
            names = join_names([self.items[i][1] for i in g])
            text = f"{names}: {detail}" if detail else names
            style = {"fontsize": 7, "color": "0.15", "zorder": 20}
            style.update(kw)
            anns.append(ax.annotate(text, xy, xytext=off, textcoords="offset points",
                                    **style))
        self._declutter(ax, anns)

    @staticmethod
    def _declutter(ax: Axes, anns: list[Any]) -> None:
        """Move a label that overlaps an earlier one up or down by its height (up to four
        steps each way) until it is clear."""
        fig = ax.figure
        get = getattr(fig.canvas, "get_renderer", None)
        if get is None or len(anns) < 2:
            return
        renderer = get()
        ax.apply_aspect()
        placed: list[Any] = []
        for ann in anns:
            bb = ann.get_window_extent(renderer)
            x0, y0 = ann.xyann
            step = bb.height * 72.0 / fig.dpi + 1.0
            k = 0
            while any(bb.overlaps(p) for p in placed) and k < 8:
                k += 1
                shift = ((k + 1) // 2) * (1 if k % 2 else -1)
                ann.xyann = (x0, y0 + shift * step)
                bb = ann.get_window_extent(renderer)
            if any(bb.overlaps(p) for p in placed):
                ann.xyann = (x0, y0)  # no clear place near: leave it where it was
                bb = ann.get_window_extent(renderer)
            placed.append(bb)


# ------------------------------------------------------------------------------ symbols
def _zigzag(a: np.ndarray, b: np.ndarray, amp: float, n: int = 8) -> np.ndarray:
    d = b - a
    L = float(np.hypot(*d))
    if L == 0:
        return np.array([a, b])
    u = d / L
    v = np.array([-u[1], u[0]])
    lead = min(0.15 * L, 2 * amp)
    s = np.linspace(lead, L - lead, 2 * n + 1)
    offs = np.zeros_like(s)
    offs[1:-1:2] = amp
    offs[2:-1:2] = -amp
    pts = [a] + [a + u * si + v * oi for si, oi in zip(s, offs, strict=True)] + [b]
    return np.array(pts)


def _dashpot(ax: Axes, a: np.ndarray, b: np.ndarray, w: float, color: str) -> None:
    d = b - a
    L = float(np.hypot(*d))
    if L == 0:
        return
    u = d / L
    v = np.array([-u[1], u[0]])
    m = a + 0.5 * d
    cl = min(0.25 * L, 3 * w)  # cylinder length
    c0, c1 = m - u * cl, m + u * cl
    ax.plot(*np.array([a, m]).T, color=color, lw=1.0, zorder=3)
    ax.plot(*np.array([m + u * 0.3 * cl, b]).T, color=color, lw=1.0, zorder=3)
    cyl = np.array([c1 + v * w, c0 + v * w, c0 - v * w, c1 - v * w])
    ax.plot(*cyl.T, color=color, lw=1.2, zorder=3)
    ax.plot(*np.array([m + v * 0.8 * w, m - v * 0.8 * w]).T, color=color, lw=2.0, zorder=3)


def _ground_symbol(ax: Axes, p: np.ndarray, s: float, pivot: bool) -> None:
    """A fixed pivot (triangle on hatched ground) or a ground anchor (hatched bar)."""
    from matplotlib.patches import Polygon

    h = 1.6 * s
    if pivot:
        tri = np.array([p, p + np.array([-h * 0.6, -h]), p + np.array([h * 0.6, -h])])
        ax.add_patch(Polygon(tri, closed=True, fc="0.85", ec="k", lw=0.8, zorder=2))
        base = p[1] - h
    else:
        base = p[1]
    x0, x1 = p[0] - h, p[0] + h
    ax.plot([x0, x1], [base, base], color="k", lw=1.0, zorder=2)
    for x in np.linspace(x0, x1, 6):
        ax.plot([x, x - 0.4 * h], [base, base - 0.4 * h], color="k", lw=0.6, zorder=2)


# ------------------------------------------------------------------------------ drawing
def draw(mech: Mechanism, ax: Axes | None = None, *, operation: Operation | str | None = None,
         pose: Mapping[str, tuple[float, float, float]] | None = None, labels: bool = True,
         dimensions: bool = False, free_lengths: Mapping[str, float] | None = None,
         title: str | None = None, limits: tuple[float, float, float, float] | None = None
         ) -> Axes:
    """Draw ``mech`` at one position into ``ax`` (default: a new figure) and return the axes.

    Parameters
    ----------
    mech: the mechanism.
    ax: a matplotlib ``Axes`` to draw into; None makes a new figure (Agg canvas, the
        user's pyplot backend untouched).
    operation: draw at the assembled start of this operation (name or object); its
        locked bodies are hatched and marked "locked".  None: the drawing position.
    pose: explicit body poses ``{body: (x m, y m, angle rad)}`` of the body frames (as
        :attr:`Body.pose`), e.g. a frame of a motion; bodies left out keep their drawing
        pose.  Overrides the positions of ``operation`` (whose locked bodies still show).
    labels: name the bodies, joints and elements and give the springs' state (force N,
        tension/compression, or slack), the contacts' gap (mm) and the stops' limits.
    dimensions: add the distances between each body's joint points (mm) and the ground
        points' coordinates (mm).
    free_lengths: spring free lengths (m) / free angles (rad) for the spring states
        (default: as the dynamics resolve them at the start of the first operation).
    title: axes title (default: model and position).
    limits: fixed axes limits (xmin, xmax, ymin, ymax) in m (default: every point of the
        mechanism with a margin), e.g. to keep the frames of an animation still.
    """
    op = None
    if operation is not None:
        op = operation if isinstance(operation, Operation) else mech.operation(operation)
    fl: Mapping[str, float] | None = free_lengths
    if pose is not None:
        poses = geo.drawing_poses(mech)
        unknown = sorted(set(pose) - set(poses))
        if unknown:
            from toggledyn.errors import ModelError

            raise ModelError(f"pose names unknown bodies {', '.join(unknown)}; bodies: "
                             f"{', '.join(poses)}", "draw")
        poses.update({k: tuple(map(float, v)) for k, v in pose.items()})  # type: ignore[misc]
        where = "given pose"
    elif op is not None:
        asm = geo.start_poses(mech, op)
        poses, fl = asm.poses, (fl if fl is not None else asm.free_lengths)
        where = f"start of '{op.name}'"
    else:
        poses = geo.drawing_poses(mech)
        where = "drawing position"
    if fl is None and labels:
        fl = geo.first_free_lengths(mech)
    if ax is None:
        ax = new_figure().add_subplot()
    _draw_scene(ax, mech, poses, op, fl or {}, labels, dimensions, limits)
    ax.set_title(title if title is not None else f"{mech.name} — {where}", fontsize=9)
    return ax


def _draw_scene(ax: Axes, mech: Mechanism, poses: Mapping[str, geo.Pose],
                op: Operation | None, fl: Mapping[str, float], labels: bool,
                dimensions: bool, limits: tuple[float, float, float, float] | None) -> None:
    from matplotlib.patches import Circle, Polygon

    S = geo.size(mech)
    s = 0.012 * S  # symbol size
    lab = _Labels(0.02 * S)
    locked = set(op.locked) if op is not None else set()
    pts = geo.all_points(mech, poses)
    P = lambda ref: geo.point(mech, poses, ref)  # noqa: E731

    # ground: fixed pivots and anchors
    pivots: set[str] = set()
    for j in mech.joints:
        if isinstance(j, Revolute):
            for ref in (j.a, j.b):
                if ref.startswith(GROUND + "."):
                    pivots.add(ref)
    anchors: set[str] = set()
    for f in (*mech.forces, *mech.contacts):
        for ref in (getattr(f, "a", None), getattr(f, "b", None)):
            if isinstance(ref, str) and ref.startswith(GROUND + ".") and ref not in pivots:
                anchors.add(ref)
    for ref in sorted(pivots):
        _ground_symbol(ax, P(ref), s, pivot=True)
    for ref in sorted(anchors):
        _ground_symbol(ax, P(ref), 0.6 * s, pivot=False)

    # prismatic guides
    for j in mech.joints:
        if isinstance(j, Prismatic):
            u = geo.guide_axis(mech, poses, j.name)
            g, sl = P(j.guide), P(j.slider)
            t = float(u @ (sl - g))
            lo, hi = min(0.0, t) - 0.15 * S, max(0.0, t) + 0.15 * S
            v = np.array([-u[1], u[0]])
            off = float(v @ (sl - g))
            base = g + v * off
            line = np.array([base + u * lo, base + u * hi])
            for side in (-1.0, 1.0):
                rail = line + v * side * 1.4 * s
                ax.plot(*rail.T, color="0.3", lw=0.9, zorder=1)
                for k in np.linspace(0, 1, 9):
                    p0 = rail[0] + (rail[1] - rail[0]) * k
                    ax.plot(*np.array([p0, p0 + v * side * 0.8 * s + u * 0.6 * s]).T,
                            color="0.3", lw=0.5, zorder=1)
            if labels:
                lab.add(line[1], j.name, "guide", offset=(3.0, -8.0), color="0.35")

    # bodies
    for k, b in enumerate(mech.bodies):
        color = _BODY_COLORS[k % len(_BODY_COLORS)]
        kind, names = geo.body_outline(b.points)
        hatch = "////" if b.name in locked else None
        if kind == "bar":
            xy = np.array([pts[f"{b.name}.{n}"] for n in names])
            ax.plot(*xy.T, color=color, lw=5.0, solid_capstyle="round", alpha=0.85, zorder=4)
            if hatch:
                ax.plot(*xy.T, color="k", lw=1.0, ls=(0, (2, 2)), zorder=5)
            centre = xy.mean(axis=0)
        elif kind == "plate":
            xy = np.array([pts[f"{b.name}.{n}"] for n in names])
            ax.add_patch(Polygon(xy, closed=True, fc=color, ec=color, alpha=0.45, lw=2.0,
                                 hatch=hatch, zorder=4))
            centre = xy.mean(axis=0)
        elif kind == "block":
            c = pts[f"{b.name}.{names[0]}"]
            u = _block_axis(mech, poses, b.name)
            v = np.array([-u[1], u[0]])
            w, h = 2.5 * s, 1.3 * s
            xy = np.array([c + u * w + v * h, c - u * w + v * h, c - u * w - v * h,
                           c + u * w - v * h])
            ax.add_patch(Polygon(xy, closed=True, fc=color, ec="k", alpha=0.8, lw=0.8,
                                 hatch=hatch, zorder=4))
            centre = c
        else:
            centre = geo.point(mech, poses, f"{b.name}.cg")
        # every point of the body, small dots
        for n in b.points:
            ax.plot(*pts[f"{b.name}.{n}"], marker=".", color=color, ms=3, zorder=6)
        if labels:
            text = b.name + (" (locked)" if b.name in locked else "")
            lab.add(centre, text, offset=(5.0, -10.0), color=color, fontweight="bold")

    # springs, dampers
    for f in mech.forces:
        if isinstance(f, Spring):
            a, b = P(f.a), P(f.b)
            L = float(np.hypot(*(b - a)))
            detail = ""
            color = _SPRING_COLOR
            if f.name in fl:
                delta, ften = geo.spring_state(mech, f.name, L, fl)
                stretch = f"δ {_num(delta * 1e3)} mm"  # length − free length
                if ften == 0:
                    detail, color = f"slack ({stretch})", _SLACK_COLOR
                else:
                    detail = (f"{abs(ften):.0f} N {'tension' if ften > 0 else 'compression'}"
                              f" ({stretch})")
            zz = _zigzag(a, b, 0.8 * s)
            ax.plot(*zz.T, color=color, lw=1.1, zorder=3)
            if labels:
                lab.add(a + 0.5 * (b - a), f.name, detail, offset=(6.0, 2.0), color=color)
        elif isinstance(f, Damper):
            a, b = P(f.a), P(f.b)
            _dashpot(ax, a, b, 0.8 * s, "0.25")
            if labels:
                lab.add(a + 0.5 * (b - a), f.name, f"{f.damping:g} N·s/m",
                        offset=(-10.0, -12.0), color="0.25")
        elif isinstance(f, TorsionSpring | RotaryDamper):
            c = geo.joint_position(mech, poses, f.joint)
            th = np.linspace(0.0, 4.0 * math.pi, 60)
            r = s * (1.2 + 0.35 * th / math.pi)
            color = _SPRING_COLOR if isinstance(f, TorsionSpring) else "0.25"
            ax.plot(c[0] + r * np.cos(th), c[1] + r * np.sin(th), color=color, lw=0.8,
                    zorder=3)
            if labels:
                detail = ""
                if isinstance(f, TorsionSpring) and f.name in fl:
                    j = mech.joint(f.joint)
                    rel = (poses[j.b.split(".")[0]][2] if not j.b.startswith(GROUND) else 0.0) \
                        - (poses[j.a.split(".")[0]][2] if not j.a.startswith(GROUND) else 0.0)
                    tau = -f.stiffness * (rel - fl[f.name])
                    detail = f"{tau:+.3g} N·m"
                lab.add(c, f.name, detail, offset=(-30.0, 10.0), color=color)
        elif isinstance(f, Force):
            p = P(f.point)
            F = np.array([f.fx, f.fy])
            n = float(np.hypot(*F))
            if n > 0:
                ax.annotate("", p, xytext=p - F / n * 6 * s,
                            arrowprops={"arrowstyle": "-|>", "color": "#006400"}, zorder=7)
                if labels:
                    lab.add(p - F / n * 6 * s, f.name, f"{n:.3g} N", color="#006400")
        elif isinstance(f, Torque):
            c = geo.point(mech, poses, f"{f.body}.cg")
            th = np.linspace(0.2, 1.6 * math.pi, 40) * (1 if f.torque >= 0 else -1)
            arc = np.column_stack([c[0] + 2.5 * s * np.cos(th), c[1] + 2.5 * s * np.sin(th)])
            ax.plot(*arc.T, color="#006400", lw=1.0, zorder=7)
            ax.annotate("", arc[-1], xytext=arc[-3],
                        arrowprops={"arrowstyle": "-|>", "color": "#006400"})
            if labels:
                lab.add(arc[0], f.name, f"{f.torque:+.3g} N·m", color="#006400")

    # contacts
    for c in mech.contacts:
        a, b = P(c.a), P(c.b)
        if c.axis is not None:
            ax_ = np.array(c.axis, float) / math.hypot(*c.axis)
            gap = float(ax_ @ (b - a)) - c.clearance
        else:
            gap = float(np.hypot(*(b - a))) - c.clearance
        ax.plot(*np.array([a, b]).T, color=_CONTACT_COLOR, lw=0.8, ls=":", zorder=5)
        for p, m in ((a, "v"), (b, "^")):
            ax.plot(*p, marker=m, color=_CONTACT_COLOR, ms=5, zorder=6, mfc="none")
        if labels:
            if abs(gap) < 1e-9:
                state = "touching"
            elif gap > 0:
                state = f"gap {gap * 1e3:.2f} mm"
            else:
                state = f"touching ({-gap * 1e3:.3g} mm in)"
            lab.add(b, c.name, state, offset=(6.0, -2.0), color=_CONTACT_COLOR)

    # pins
    for j in mech.joints:
        if isinstance(j, Revolute):
            c = P(j.a)
            ax.add_patch(Circle(c, 0.7 * s, fc="white", ec="k", lw=1.0, zorder=8))
            if labels:
                lab.add(c, j.name, offset=(-4.0, 6.0), fontsize=6, color="0.35", ha="right")

    # hard stops and latches
    for k, hs in enumerate(mech.hard_stops):
        _draw_stop(ax, mech, poses, hs, s, lab if labels else None,
                   _STOP_OFFSETS[k % len(_STOP_OFFSETS)])

    if dimensions:
        _dimensions(ax, mech, poses, s)

    ax.set_aspect("equal", adjustable="box")
    allp = np.array(list(pts.values()))
    if limits is None:
        lo, hi = allp.min(axis=0), allp.max(axis=0)
        m = 0.08 * max(float(np.max(hi - lo)), 1e-6) + 3 * s
        limits = (lo[0] - m, hi[0] + m, lo[1] - m, hi[1] + m)
    ax.set_xlim(limits[0], limits[1])
    ax.set_ylim(limits[2], limits[3])
    _mm_axes(ax)
    if labels:
        lab.render(ax)  # after the limits: the labels are moved apart on the final axes


def _mm_axes(ax: Axes) -> None:
    from matplotlib.ticker import FuncFormatter

    fmt = FuncFormatter(lambda v, _pos: f"{v * 1e3:g}")
    ax.xaxis.set_major_formatter(fmt)
    ax.yaxis.set_major_formatter(fmt)
    ax.set_xlabel("x [mm]", fontsize=8)
    ax.set_ylabel("y [mm]", fontsize=8)
    ax.tick_params(labelsize=7)
    ax.grid(True, alpha=0.15)


def _block_axis(mech: Mechanism, poses: Mapping[str, geo.Pose], body: str) -> np.ndarray:
    for j in mech.joints:
        if isinstance(j, Prismatic) and j.slider.split(".")[0] == body:
            return geo.guide_axis(mech, poses, j.name)
    return geo._rot(poses[body][2]) @ np.array([1.0, 0.0])


def _pivot_of(mech: Mechanism, body: str) -> str | None:
    """The ground pivot of ``body`` (a revolute joint to ground), if any."""
    for j in mech.joints:
        if isinstance(j, Revolute):
            ends = {j.a.split(".")[0], j.b.split(".")[0]}
            if ends == {body, GROUND}:
                return j.a
    return None


def _far_point(mech: Mechanism, poses: Mapping[str, geo.Pose], body: str,
               centre: np.ndarray) -> np.ndarray | None:
    b = mech.body(body)
    best, dist = None, 0.0
    for n in b.points:
        p = geo.point(mech, poses, f"{body}.{n}")
        d = float(np.hypot(*(p - centre)))
        if d > dist:
            best, dist = p, d
    return best


_STOP_OFFSETS = ((6.0, 6.0), (6.0, -14.0), (-90.0, 8.0), (-90.0, -14.0))


def _num(v: float) -> str:
    """A value for a label: 4 significant digits, round-off shown as 0."""
    return f"{0.0 if abs(v) < 1e-9 else v:.4g}"


def _draw_stop(ax: Axes, mech: Mechanism, poses: Mapping[str, geo.Pose], hs: Any, s: float,
               lab: _Labels | None, offset: tuple[float, float] = (6.0, 6.0)) -> None:
    """A hard stop where the geometry allows: at a revolute joint or a body's angle, a
    ghost of the link at the limit with a stop block; at a prismatic joint a block on the
    guide; otherwise a note."""
    parts = hs.output.split(".")
    kind = "latch" if hs.latch else "stop"
    limits = [(v, "≥" if which == "min" else "≤") for which, v in
              (("min", hs.min), ("max", hs.max)) if v is not None]
    centre = None
    rot_body = None
    current = None
    if parts[0] == "joint" and len(parts) == 3:
        j = mech.joint(parts[1])
        if isinstance(j, Revolute):
            centre = geo.point(mech, poses, j.a)
            rot_body = j.b.split(".")[0]
            ang = lambda ref: 0.0 if ref.startswith(GROUND) else poses[ref.split(".")[0]][2]  # noqa: E731
            current = ang(j.b) - ang(j.a)
            if rot_body == GROUND:
                rot_body = j.a.split(".")[0]
                current = -current
                limits = [(-v, "≤" if op == "≥" else "≥") for v, op in limits]
        else:
            u = geo.guide_axis(mech, poses, j.name)
            g, sl = geo.point(mech, poses, j.guide), geo.point(mech, poses, j.slider)
            current = float(u @ (sl - g))
            v = np.array([-u[1], u[0]])
            for lim, sym in limits:
                p = sl + u * (lim - current)
                ax.plot(*np.array([p + v * 2.2 * s, p - v * 2.2 * s]).T, color=_STOP_COLOR,
                        lw=3.0, zorder=7)
                if lab is not None:
                    lab.add(p, hs.name, f"{kind} {sym} {_num(lim * 1e3)} mm (now "
                            f"{_num(current * 1e3)})", offset=offset, color=_STOP_COLOR)
            return
    elif parts[0] == "body" and len(parts) == 3 and parts[2] == "angle":
        rot_body = parts[1]
        piv = _pivot_of(mech, rot_body)
        centre = geo.point(mech, poses, piv) if piv else geo.point(mech, poses,
                                                                   f"{rot_body}.cg")
        current = poses[rot_body][2]
    if centre is not None and rot_body is not None and current is not None:
        far = _far_point(mech, poses, rot_body, centre)
        for lim, sym in limits:
            if far is None:
                break
            vlim = geo._rot(lim - current) @ (far - centre)
            tip = centre + vlim
            ax.plot(*np.array([centre, tip]).T, color=_STOP_COLOR, lw=1.0, ls=(0, (1, 2)),
                    zorder=6, alpha=0.8)
            n = vlim / max(float(np.hypot(*vlim)), 1e-300)
            w = np.array([-n[1], n[0]])
            side = 1.0 if sym == "≤" else -1.0
            blk = tip + w * side * 1.2 * s
            ax.plot(*np.array([blk - n * 1.5 * s, blk + n * 1.5 * s]).T, color=_STOP_COLOR,
                    lw=3.0, solid_capstyle="butt", zorder=7)
            if lab is not None:
                lab.add(tip, hs.name, f"{kind} {sym} {_num(math.degrees(lim))}° (now "
                        f"{_num(math.degrees(current))}°)", offset=offset, color=_STOP_COLOR)
        return
    if lab is not None:  # a channel without a place in the drawing: note it
        lim_txt = ", ".join(f"{sym} {v:g}" for v, sym in limits)
        ax.text(0.01, 0.01 + 0.04 * len([t for t in ax.texts if t.get_gid() == "stopnote"]),
                f"{kind} {hs.name}: {hs.output} {lim_txt}", transform=ax.transAxes,
                fontsize=6, color=_STOP_COLOR, gid="stopnote")


def _dimensions(ax: Axes, mech: Mechanism, poses: Mapping[str, geo.Pose], s: float) -> None:
    """Distances (mm) between each body's joint points and ground points' coordinates."""
    used: dict[str, list[str]] = {}
    for j in mech.joints:
        for ref in ((j.a, j.b) if isinstance(j, Revolute) else (j.slider,)):
            body, _, name = ref.partition(".")
            if body != GROUND:
                used.setdefault(body, [])
                if name not in used[body]:
                    used[body].append(name)
    done: set[tuple[tuple[float, float], tuple[float, float]]] = set()
    for body, names in used.items():
        for n0, n1 in itertools.pairwise(names):
            a = geo.point(mech, poses, f"{body}.{n0}")
            b = geo.point(mech, poses, f"{body}.{n1}")
            key = tuple(sorted((tuple(np.round(a, 6)), tuple(np.round(b, 6)))))
            L = float(np.hypot(*(b - a)))
            if L == 0 or key in done:
                continue
            done.add(key)  # type: ignore[arg-type]
            u = (b - a) / L
            v = np.array([-u[1], u[0]]) * 3.0 * s
            ax.annotate("", a + v, xytext=b + v,
                        arrowprops={"arrowstyle": "<->", "color": "0.4", "lw": 0.6})
            for p in (a, b):
                ax.plot(*np.array([p, p + 1.3 * v]).T, color="0.6", lw=0.4)
            m = a + 0.5 * (b - a) + 1.4 * v
            rot = math.degrees(math.atan2(u[1], u[0]))
            if rot > 90 or rot < -90:
                rot -= 180 * math.copysign(1, rot)
            ax.text(*m, f"{L * 1e3:.1f}", fontsize=6, color="0.3", rotation=rot,
                    ha="center", va="center", rotation_mode="anchor", zorder=20)
    seen: set[tuple[float, float]] = set()
    for name, xy in mech.ground.items():
        key = (round(xy[0], 7), round(xy[1], 7))
        if key in seen:
            continue
        seen.add(key)
        ax.annotate(f"{name} ({xy[0] * 1e3:.1f}, {xy[1] * 1e3:.1f})", xy, xytext=(4, -10),
                    textcoords="offset points", fontsize=6, color="0.4")


def draw_figure(mech: Mechanism, *, operations: Sequence[str] | None = None,
                drawing: bool = True, dimensions: bool = False) -> Figure:
    """The figure of ``toggledyn draw``: the drawing position (``drawing``) and the
    assembled start of each operation in ``operations`` (default: all), one panel each.
    """
    names = [o.name for o in mech.operations] if operations is None else list(operations)
    ops = [mech.operation(n) for n in names]
    n = int(drawing) + len(ops)
    if n == 0:
        from toggledyn.errors import ModelError

        raise ModelError("nothing to draw: no operation and the drawing position left out",
                         "draw")
    cols = min(n, 2)
    rows = math.ceil(n / cols)
    fig = new_figure((6.5 * cols, 5.8 * rows))
    axes = fig.subplots(rows, cols, squeeze=False).ravel()
    fl = geo.first_free_lengths(mech)
    k = 0
    if drawing:
        draw(mech, axes[0], dimensions=dimensions, free_lengths=fl)
        k = 1
    for op in ops:
        draw(mech, axes[k], operation=op, dimensions=dimensions,
             title=f"{mech.name} — start of '{op.name}'"
                   + (f" ({op.description})" if op.description and len(op.description) < 60
                      else ""))
        k += 1
    for a in axes[k:]:
        a.set_visible(False)
    return fig
