"""Breaker plots from plain data: travel, speed, energy stack and energy Sankey diagram.

The functions take numpy arrays, mappings and lists — never simulation objects — so they
do not depend on the engine.  Inputs are in SI units (s, m, m/s, J); the plots show
time in ms, travel in mm, speed in m/s and energy in J.  Like :mod:`toggledyn.report.plots`
they make figures with the object-oriented API (the user's pyplot backend is never
changed), return the figure and never call ``show()``; :func:`save_figure` writes a
figure atomically.

Event markers (:func:`plot_travel`, :func:`plot_speed`) are dashed vertical lines
(``Axes.axvline``, their label starts with ``"_event:"``, so legends skip them) with
a short text label each, staggered in rows at the top of the axes so that no two labels
overlap.  In :func:`plot_sankey` each flow's label is an annotation whose ``xy`` is the
tip of its arrow (the dip, for an input).
"""

from __future__ import annotations

import textwrap
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from toggledyn.report.plots import new_figure, save, subplots

if TYPE_CHECKING:
    import os

    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

__all__ = ["energy_stack_terms", "plot_energy_stack", "plot_sankey", "plot_speed", "plot_travel",
           "save_figure"]

#: Sankey flows smaller than this fraction of the input are grouped into "other".
SANKEY_GROUP_FRACTION = 0.005
#: Flows that miss the input by more than this fraction get an explicit "unaccounted" flow.
SANKEY_BALANCE_RTOL = 1e-6
#: Negative energy terms down to ``-STACK_NEGATIVE_RTOL * scale`` are clipped to zero.
STACK_NEGATIVE_RTOL = 1e-9

_EVENT_COLOR = "0.45"
_EVENT_FONTSIZE = 7.0
_PAD_PX = 4.0  # horizontal clearance between event labels in a row, pixels


# ---------------------------------------------------------------------------- checks


def _time_axis(t_s: np.ndarray) -> np.ndarray:
    t = np.asarray(t_s, dtype=float)
    if t.ndim != 1 or t.size == 0:
        raise ValueError(f"t_s must be a non-empty 1-D array of times in s, got shape {t.shape}")
    if not np.all(np.isfinite(t)):
        raise ValueError("t_s has non-finite values")
    return t


def _series(name: str, values: np.ndarray, n: int, what: str) -> np.ndarray:
    y = np.asarray(values, dtype=float)
    if y.shape != (n,):
        raise ValueError(f"{what} {name!r} has shape {y.shape}, expected ({n},) like t_s")
    return y


def _events(events: Sequence[tuple[float, str]]) -> list[tuple[float, str]]:
    out = []
    for item in events:
        try:
            t, label = item
        except (TypeError, ValueError):
            raise ValueError(f"an event must be a (t_s, label) pair, got {item!r}") from None
        t = float(t)
        if not np.isfinite(t):
            raise ValueError(f"event {label!r} has a non-finite time {t}")
        out.append((t, str(label)))
    return out


# ---------------------------------------------------------------------------- travel, speed


def plot_travel(t_s: np.ndarray, travel_m: Mapping[str, np.ndarray],
                events: Sequence[tuple[float, str]] = (), *,
                measured: tuple[np.ndarray, np.ndarray] | None = None,
                title: str = "") -> Figure:
    """Travel of the moving contacts (mm) against time (ms), one line per contact.

    ``t_s``: times (s); ``travel_m``: contact name -> travel (m) at ``t_s``;
    ``events``: ``(t_s, label)`` pairs (s) drawn as dashed vertical lines with staggered
    labels (touch, latched, bounce, separation, ...); ``measured``: optional measured
    curve ``(t_s, travel_m)`` (s, m) drawn dashed.
    """
    t = _time_axis(t_s)
    if not travel_m:
        raise ValueError("travel_m is empty: give at least one contact's travel")
    ys = {name: _series(name, v, t.size, "travel") * 1e3 for name, v in travel_m.items()}
    fig, ax = _new_axes(title)
    for name, y in ys.items():
        ax.plot(t * 1e3, y, label=name)
    if measured is not None:
        tm = _time_axis(measured[0])
        ym = _series("measured", measured[1], tm.size, "travel")
        ax.plot(tm * 1e3, ym * 1e3, ls="--", color="k", lw=1.0, label="measured")
    ax.set_ylabel("travel [mm]")
    _finish_time_axes(fig, ax, _events(events))
    return fig


def plot_speed(t_s: np.ndarray, speed_m_s: Mapping[str, np.ndarray],
               events: Sequence[tuple[float, str]] = (), title: str = "") -> Figure:
    """Speed of the moving contacts (m/s) against time (ms), one line per contact.

    ``t_s``: times (s); ``speed_m_s``: contact name -> speed (m/s) at ``t_s``;
    ``events``: ``(t_s, label)`` pairs (s) drawn as dashed vertical lines with staggered
    labels.
    """
    t = _time_axis(t_s)
    if not speed_m_s:
        raise ValueError("speed_m_s is empty: give at least one contact's speed")
    ys = {name: _series(name, v, t.size, "speed") for name, v in speed_m_s.items()}
    fig, ax = _new_axes(title)
    ax.axhline(0.0, color="0.5", lw=0.8)
    for name, y in ys.items():
        ax.plot(t * 1e3, y, label=name)
    ax.set_ylabel("speed [m/s]")
    _finish_time_axes(fig, ax, _events(events))
    return fig


def _new_axes(title: str) -> tuple[Figure, Axes]:
    fig, ax = subplots(figsize=(8, 4.5))
    if title:
        ax.set_title(title)
    return fig, ax


def _finish_time_axes(fig: Figure, ax: Axes, events: list[tuple[float, str]]) -> None:
    ax.set_xlabel("t [ms]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    for t, label in events:
        ax.axvline(t * 1e3, color=_EVENT_COLOR, lw=0.8, ls="--", label=f"_event:{label}")
    _stagger_event_labels(fig, ax, events)


def _stagger_event_labels(fig: Figure, ax: Axes, events: list[tuple[float, str]]) -> None:
    """Event labels in rows at the top of ``ax``: a label goes into the first row where it
    overlaps no other label; the y range grows so that the curves stay below the rows."""
    if not events:
        return
    from matplotlib.transforms import blended_transform_factory

    ax.autoscale_view()
    y0, y1 = ax.get_ylim()
    trans = blended_transform_factory(ax.transData, ax.transAxes)
    order = sorted(range(len(events)), key=lambda i: events[i][0])
    texts = {i: ax.annotate(events[i][1], xy=(events[i][0] * 1e3, 1.0), xycoords=trans,
                            xytext=(3, -2), textcoords="offset points", ha="left", va="top",
                            fontsize=_EVENT_FONTSIZE, color="0.25", annotation_clip=False,
                            bbox={"boxstyle": "square,pad=0.1", "fc": "white", "ec": "none",
                                  "alpha": 0.8})
             for i in order}
    previous: tuple[int, ...] | None = None
    for _ in range(4):  # the y ticks (hence the axes width) may change with the y range
        fig.canvas.draw()
        renderer = fig.canvas.get_renderer()  # type: ignore[attr-defined]
        box = ax.get_window_extent(renderer)
        rows: list[list[tuple[float, float]]] = []
        assigned = []
        height = 0.0
        for i in order:
            txt = texts[i]
            txt.set_horizontalalignment("left")
            txt.xyann = (3, txt.xyann[1])
            ext = txt.get_window_extent(renderer)
            height = max(height, ext.height)
            x_line = ax.transData.transform((events[i][0] * 1e3, 0.0))[0]
            lo, hi = x_line + 3 * fig.dpi / 72, x_line + 3 * fig.dpi / 72 + ext.width
            if hi > box.x1 and x_line - ext.width - 3 * fig.dpi / 72 >= box.x0:
                txt.set_horizontalalignment("right")  # no room to the right of the line
                txt.xyann = (-3, txt.xyann[1])
                lo, hi = x_line - 3 * fig.dpi / 72 - ext.width, x_line - 3 * fig.dpi / 72
            for r, row in enumerate(rows):
                if all(hi + _PAD_PX < a or lo > b + _PAD_PX for a, b in row):
                    row.append((lo, hi))
                    assigned.append(r)
                    break
            else:
                rows.append([(lo, hi)])
                assigned.append(len(rows) - 1)
        row_pt = (height * 1.15 + 1) * 72 / fig.dpi
        for i, r in zip(order, assigned, strict=True):
            texts[i].xyann = (texts[i].xyann[0], -2 - r * row_pt)
        band = min(0.6, (len(rows) * row_pt + 4) * fig.dpi / 72 / max(box.height, 1.0))
        span = y1 - y0 if y1 > y0 else 1.0
        ax.set_ylim(y0, y0 + span / (1.0 - band))
        if tuple(assigned) == previous:
            break
        previous = tuple(assigned)


# ---------------------------------------------------------------------------- energy stack


def plot_energy_stack(t_s: np.ndarray, terms: Mapping[str, np.ndarray],
                      released: np.ndarray | None = None, title: str = "", *,
                      signed: bool = False,
                      released_label: str = "released by closing spring") -> Figure:
    """Stacked areas of the non-negative energy terms (J) against time (ms).

    ``t_s``: times (s); ``terms``: name -> energy (J) at ``t_s`` (kinetic, stored in the
    contact springs, stored in the opening springs, friction per joint, impact losses,
    damping, ...), stacked in the given order; ``released``: energy released by the
    closing spring (J), drawn as a black line on top, and the largest gap between it
    and the stack's top is printed in the axes (``released_label`` names the line).

    Raises ``ValueError`` naming the term if a term is negative below
    ``-1e-9 * scale`` (scale: the largest magnitude of any term or of ``released``) or
    not finite; smaller negative values are clipped to zero.  With ``signed`` a term may
    be negative (energy a part gives back, e.g. a pre-loaded contact unloading): its
    negative part is stacked below zero, hatched, and the gap printed is ``released``
    minus the signed sum of the terms.
    """
    t = _time_axis(t_s)
    if not terms:
        raise ValueError("terms is empty: give at least one energy term")
    ys = {name: _series(name, v, t.size, "energy term") for name, v in terms.items()}
    rel = None if released is None else _series("released", released, t.size, "energy")
    for name, y in ys.items():
        if not np.all(np.isfinite(y)):
            raise ValueError(f"energy term {name!r} has non-finite values")
    if rel is not None and not np.all(np.isfinite(rel)):
        raise ValueError("released has non-finite values")
    scale = max(float(np.max(np.abs(y))) for y in ys.values())
    if rel is not None:
        scale = max(scale, float(np.max(np.abs(rel))))
    floor = -STACK_NEGATIVE_RTOL * scale
    net = np.sum(list(ys.values()), axis=0)
    for name, y in ys.items():
        k = int(np.argmin(y))
        if y[k] < floor and not signed:
            raise ValueError(
                f"energy term {name!r} is negative ({y[k]:.6g} J at t = {t[k] * 1e3:.6g} ms); "
                f"a stacked plot needs terms >= 0 (values down to {floor:.3g} J are clipped)"
                "; pass signed=True to stack negative parts below zero")
    negs = {name: np.clip(y, None, 0.0) for name, y in ys.items()
            if signed and float(np.min(y)) < floor}
    ys = {name: np.clip(y, 0.0, None) for name, y in ys.items()}

    fig, ax = _new_axes(title)
    t_ms = t * 1e3
    n = len(ys)
    import matplotlib

    cmap = matplotlib.colormaps["tab10" if n <= 10 else "tab20"]
    colors = [cmap(i % cmap.N) for i in range(n)]
    ax.stackplot(t_ms, *ys.values(), labels=list(ys), colors=colors, alpha=0.85, lw=0.3,
                 edgecolor="white")
    if negs:
        cols = [colors[list(ys).index(k)] for k in negs]
        polys = ax.stackplot(t_ms, *negs.values(), colors=cols, alpha=0.6, lw=0.3,
                             edgecolor="white", hatch="///")
        for poly, name in zip(polys, negs, strict=True):
            poly.set_label(f"_negative:{name}")
        ax.axhline(0.0, color="0.3", lw=0.6)
    if rel is not None:
        ax.plot(t_ms, rel, color="k", lw=1.5, label=released_label)
        gap = rel - net
        k = int(np.argmax(np.abs(gap)))
        ref = float(np.max(np.abs(rel)))
        pct = f"\n({100 * gap[k] / ref:.3g} % of max released)" if ref > 0 else ""
        ax.text(1.01, 0.0, f"released − Σ terms:\nlargest {gap[k]:.4g} J\nat {t_ms[k]:.4g} ms"
                f"{pct}", transform=ax.transAxes, ha="left", va="bottom", fontsize=7,
                color="0.25")
    ax.set_xlabel("t [ms]")
    ax.set_ylabel("energy [J]")
    if t_ms[-1] > t_ms[0]:
        ax.set_xlim(t_ms[0], t_ms[-1])
    low = min((float(np.min(np.sum(list(negs.values()), axis=0))) for _ in (0,) if negs),
              default=0.0)
    ax.set_ylim(bottom=1.1 * low if low < 0 else 0.0)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8,
              title="hatched below 0: given back" if negs else None, title_fontsize=7)
    return fig


def energy_stack_terms(channels: Mapping[str, np.ndarray], roles: Mapping[str, str],
                       contacts: Sequence[str] = (), source_role: str | None = "closing"
                       ) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """The terms of an operation's energy stack and the energy they share out (J, over
    time), from a result's ``energy.*`` channels; the terms sum to the source at every
    instant by the energy books (to the books' residual, ``energy.closure``).

    ``roles``: spring name → role; ``contacts``: names of the compliant contacts;
    ``source_role``: the springs whose release is the source (the closing spring); None,
    or no spring of that role: the source is every element's release, V(0) − V(t).

    The terms: kinetic energy gained; energy stored in the springs of each other role
    (opening, contact); energy held in the compliant contacts (their elastic energy —
    negative while a pre-loaded contact such as a spring cage unloads); energy stored in
    the other elements (springs without role, loads, gravity) when any; friction;
    impacts on hard stops; energy dissipated in the compliant contacts; dampers.
    """
    ch = channels
    t_any = next(iter(ch.values()))
    zero = np.zeros_like(np.asarray(t_any, float))

    def change(name: str) -> np.ndarray:
        v = np.asarray(ch[name], float)
        return v - v[0]
    elements = [k.split(".", 2)[2] for k in ch if k.startswith("energy.element.")]
    if "energy.gravity" in ch and np.any(ch["energy.gravity"]):
        elements.append("gravity")
    key = {e: "energy.gravity" if e == "gravity" else f"energy.element.{e}" for e in elements}
    sources = [e for e in elements if source_role is not None and roles.get(e) == source_role]
    terms: dict[str, np.ndarray] = {"kinetic": change("energy.kinetic")}
    if sources:
        released = -sum((change(key[e]) for e in sources), zero)
        rest = [e for e in elements if e not in sources]
        for role in dict.fromkeys(roles[e] for e in rest if roles.get(e)):
            names = [e for e in rest if roles.get(e) == role]
            terms[f"stored in {role} springs"] = sum((change(key[e]) for e in names), zero)
        held = [e for e in rest if e in set(contacts)]
        if held:
            terms["held in compliant contacts"] = sum((change(key[e]) for e in held), zero)
        other = [e for e in rest if not roles.get(e) and e not in set(contacts)]
        stored_other = sum((change(key[e]) for e in other), zero)
        if np.any(np.abs(stored_other) > 0):
            terms["stored in other elements"] = stored_other
    else:
        released = -change("energy.potential")
    terms["friction"] = change("energy.friction") if "energy.friction" in ch else zero
    terms["impacts"] = change("energy.impact") if "energy.impact" in ch else zero
    if "energy.contact" in ch:
        terms["dissipated in contacts"] = change("energy.contact")
    terms["dampers"] = change("energy.dissipated") if "energy.dissipated" in ch else zero
    return terms, released


# ---------------------------------------------------------------------------- Sankey


def _sankey_flows(source_J: float, flows: Mapping[str, float]
                  ) -> tuple[list[tuple[str, float]], list[tuple[str, float]]]:
    """The flows drawn: (name, J) after grouping the small ones into "other" and adding
    the "unaccounted" residual, and the grouped (name, J) pairs."""
    values = [(str(k), float(v)) for k, v in flows.items()]
    for name, v in values:
        if not np.isfinite(v):
            raise ValueError(f"flow {name!r} is not finite ({v})")
    small = [(k, v) for k, v in values if abs(v) < SANKEY_GROUP_FRACTION * source_J]
    drawn = [(k, v) for k, v in values if abs(v) >= SANKEY_GROUP_FRACTION * source_J]
    if small:
        drawn.append((f"other ({len(small)} flows < {100 * SANKEY_GROUP_FRACTION:g} %)",
                      float(sum(v for _, v in small))))
    residual = source_J - float(sum(v for _, v in values))
    if abs(residual) > SANKEY_BALANCE_RTOL * source_J:
        drawn.append(("unaccounted", residual))
    return drawn, small


def _label(name: str, value: float, source_J: float) -> str:
    return f"{name}\n{value:.4g} J ({100 * value / source_J:.3g} %)"


def _spread(targets: np.ndarray, seps: np.ndarray) -> np.ndarray:
    """Positions p (top to bottom) nearest to ``targets`` in least squares with
    ``p[i] - p[i+1] >= seps[i]`` (pool-adjacent-violators on p + cumulative seps)."""
    c = np.concatenate([[0.0], np.cumsum(seps)])
    q = targets + c  # must become non-increasing
    blocks: list[list[float]] = []  # [mean, count]
    for v in q:
        blocks.append([v, 1.0])
        while len(blocks) > 1 and blocks[-2][0] < blocks[-1][0]:
            m2, n2 = blocks.pop()
            m1, n1 = blocks.pop()
            blocks.append([(m1 * n1 + m2 * n2) / (n1 + n2), n1 + n2])
    fitted = np.concatenate([np.full(int(n), m) for m, n in blocks])
    return fitted - c


def plot_sankey(source_label: str, source_J: float, flows: Mapping[str, float],
                title: str = "") -> Figure:
    """The energy distribution (J) as a Sankey diagram (:class:`matplotlib.sankey.Sankey`).

    ``source_label``/``source_J``: the input, the energy released by the closing spring
    (J, > 0); ``flows``: output name -> energy (J), e.g. stored in the opening springs
    (E2), in the contact springs (E3), kinetic at the end, friction (E5), impact losses
    (E6), margin.  Arrow widths are proportional to J; labels give J and % of the input.
    Flows under 0.5 % of the input are grouped into one "other" flow (their names are
    listed under the diagram).  If the flows miss the input by more than 1e-6 of it, an
    explicit "unaccounted" flow closes the books.  A negative flow (energy the system
    received from that term, or flows exceeding the input) is drawn as an extra input.
    """
    from matplotlib.sankey import Sankey

    source_J = float(source_J)
    if not np.isfinite(source_J) or source_J <= 0.0:
        raise ValueError(f"source_J must be a finite energy > 0 J, got {source_J}")
    drawn, small = _sankey_flows(source_J, flows)
    inputs = [(str(source_label), source_J)] + [(k, v) for k, v in drawn if v < 0]
    outputs = [(k, v) for k, v in drawn if v >= 0]
    total_in = source_J + sum(-v for _, v in inputs[1:])

    fig = new_figure(layout=None)
    ax = fig.add_axes((0.0, 0.0, 1.0, 1.0))
    ax.axis("off")
    sankey = Sankey(ax=ax, scale=1.0 / total_in, unit=None, tolerance=1e-12,
                    shoulder=0.02, gap=0.0, radius=0.0, margin=0.0,
                    head_angle=140)
    signed = [source_J] + [-v for _, v in inputs[1:]] + [-v for _, v in outputs]
    sankey.add(flows=signed, orientations=[0] * len(signed), labels=[""] * len(signed),
               pathlengths=0.3, trunklength=0.8, facecolor="#9ecae1", edgecolor="#3182bd",
               lw=0.8)
    (diagram,) = sankey.finish()
    for txt in [diagram.text, *diagram.texts]:
        txt.remove()
    named = [(k, abs(v), v) for k, v in inputs] + [(k, v, v) for k, v in outputs]
    tips = np.asarray(diagram.tips, dtype=float)
    shown = [a is not None for a in diagram.angles]
    n_in = len(inputs)

    # Layout in points: k points per data unit; labels left of the inputs, right of the
    # outputs, spread vertically so that none overlaps another.
    k_pt = 170.0
    fontsize = 8.0
    renderer = fig.canvas.get_renderer()  # type: ignore[attr-defined]
    sizes = []
    for name, _, v in named:
        probe = ax.text(0, 0, _label(name, v, source_J), fontsize=fontsize)
        ext = probe.get_window_extent(renderer)
        probe.remove()
        sizes.append((ext.width * 72 / fig.dpi, ext.height * 72 / fig.dpi))
    verts = diagram.patch.get_path().vertices
    xmin, xmax = float(np.min(verts[:, 0])), float(np.max(verts[:, 0]))
    ymin, ymax = float(np.min(verts[:, 1])), float(np.max(verts[:, 1]))
    gap_pt, pad_pt = 10.0, 3.0
    places: dict[int, tuple[float, float]] = {}
    bottom = ymin
    for side in (range(n_in), range(n_in, len(named))):
        idx = [i for i in side if shown[i]]
        idx.sort(key=lambda i: -tips[i, 1])
        hidden = [i for i in side if not shown[i]]  # too small to draw: below, no arrow
        for i in hidden:
            tips[i] = (xmin if i < n_in else xmax, ymin)
        idx += hidden
        if not idx:
            continue
        h = np.array([sizes[i][1] for i in idx])
        seps = (h[:-1] + h[1:]) / 2 + pad_pt
        y_pt = _spread(tips[idx, 1] * k_pt, seps)
        x_lab = (xmin - gap_pt / k_pt) if side[0] < n_in else (xmax + gap_pt / k_pt)
        for i, y in zip(idx, y_pt / k_pt, strict=True):
            places[i] = (x_lab, y)
            bottom = min(bottom, y - sizes[i][1] / 2 / k_pt)
            ymax = max(ymax, y + sizes[i][1] / 2 / k_pt)
    for i, (name, _, v) in enumerate(named):
        left = i < n_in
        ann = ax.annotate(_label(name, v, source_J), xy=tuple(tips[i]), xytext=places[i],
                          ha="right" if left else "left", va="center", fontsize=fontsize,
                          arrowprops={"arrowstyle": "-", "lw": 0.5, "color": "0.4",
                                      "relpos": (1.0 if left else 0.0, 0.5),
                                      "shrinkA": 2, "shrinkB": 0} if shown[i] else None)
        ann.set_gid(f"sankey-flow:{i}")
    w_left = max(sizes[i][0] for i in range(n_in))
    w_right = max((sizes[i][0] for i in range(n_in, len(named))), default=0.0)
    margin = 6.0 / k_pt
    x0 = xmin - (gap_pt + w_left) / k_pt - margin
    x1 = xmax + (gap_pt + w_right) / k_pt + margin
    y0, y1 = bottom - margin, ymax + margin

    note = ""
    if small:
        note = textwrap.fill("other: " + ", ".join(f"{k} {v:.3g} J" for k, v in small), 110)
    note_in = (note.count("\n") + 1) * 7 * 1.35 / 72 + 0.1 if note else 0.0
    title_in = 0.45 if title else 0.0
    w_in, h_in = (x1 - x0) * k_pt / 72, (y1 - y0) * k_pt / 72
    fig.set_size_inches(w_in, h_in + note_in + title_in)
    H = h_in + note_in + title_in
    ax.set_position((0.0, note_in / H, 1.0, h_in / H))
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal", adjustable="box")
    if title:
        fig.suptitle(title, y=1.0 - 0.08 / H, va="top")
    if note:
        fig.text(0.01, 0.05 / H, note, fontsize=7, ha="left", va="bottom", color="0.3")
    return fig


# ---------------------------------------------------------------------------- saving


def save_figure(fig: Figure, path: str | os.PathLike[str]) -> Path:
    """Write ``fig`` to ``path`` (format from the suffix, PNG without one; parent folders
    created; the file appears only when complete), close the figure, return the path."""
    target = Path(path)
    save(fig, str(target))
    return target


def plot_trip_free_window(trip_ms: Sequence[float], max_travel_mm: Sequence[float],
                          parting_ms: Sequence[float], parted: Sequence[bool], *,
                          stroke_pct: Sequence[float] | None = None,
                          title: str = "trip-free window") -> Figure:
    """The trip-free window: against the trip instant (ms after release), the largest
    pole travel reached (mm) and the parting time (ms, where the contacts had touched);
    a trip whose contacts do not end open is marked with a red cross."""
    x = np.asarray(trip_ms, float)
    fig, axes = subplots(2, 1, sharex=True, figsize=(7.0, 5.5))
    ax0, ax1 = axes
    ax0.plot(x, np.asarray(max_travel_mm, float), "o-", label="max travel")
    bad = ~np.asarray(parted, bool)
    if bad.any():
        ax0.plot(x[bad], np.asarray(max_travel_mm, float)[bad], "rx", ms=10,
                 label="contacts not open at the end")
    ax0.set_ylabel("max travel [mm]")
    ax0.legend(loc="best")
    ax0.set_title(title)
    ax1.plot(x, np.asarray(parting_ms, float), "s-", color="C1", label="parting time")
    ax1.plot(x, x, ":", color="0.5", label="trip instant")
    ax1.set_ylabel("time after release [ms]")
    ax1.set_xlabel("trip instant [ms after release]")
    ax1.legend(loc="best")
    if stroke_pct is not None:
        sec = ax0.secondary_xaxis("top", functions=(
            lambda v: np.interp(v, x, np.asarray(stroke_pct, float)),
            lambda p: np.interp(p, np.asarray(stroke_pct, float), x)))
        sec.set_xlabel("trip instant [% of the closing stroke]")
    return fig
