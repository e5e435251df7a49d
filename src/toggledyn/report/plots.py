"""Plots of results.  The only module (with its package) that imports matplotlib.

Plot functions take an optional ``ax`` (or axes), return the figure, and never call
``show()``.  Figures are made with the object-oriented API (:class:`matplotlib.figure.Figure`
on an Agg canvas, :func:`new_figure`, :func:`subplots`): pyplot is not imported and the
user's backend is never changed; in Jupyter a returned figure displays as usual.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from toggledyn.text import escape_mathtext

if TYPE_CHECKING:
    from toggledyn.result import SimulationResult


def new_figure(figsize: tuple[float, float] | None = None, *,
               layout: str | None = "constrained") -> Any:
    """A :class:`matplotlib.figure.Figure` on its own Agg canvas, outside pyplot (no
    backend is selected or switched, nothing to close)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, layout=layout)
    FigureCanvasAgg(fig)
    return fig


def subplots(nrows: int = 1, ncols: int = 1, *, figsize: tuple[float, float] | None = None,
             layout: str | None = "constrained", **kw: Any) -> tuple[Any, Any]:
    """``(figure, axes)`` like ``pyplot.subplots``, on a :func:`new_figure`."""
    fig = new_figure(figsize, layout=layout)
    return fig, fig.subplots(nrows, ncols, **kw)


def _display(name: str, values: np.ndarray, unit_hint: str) -> tuple[np.ndarray, str]:
    """Convert an SI series to display units (deg, mm) by its name."""
    if name.endswith(".angle") or (name == "theta" and unit_hint == "rad"):
        return np.degrees(values), "deg"
    if name.endswith((".x", ".y", ".length")) or (name == "theta" and unit_hint == "m"):
        return values * 1e3, "mm"
    return values, ""


def plot_motion(result: SimulationResult, ax: Any = None, output: str | None = None) -> Any:
    """θ(t) and the operation's output travel against time (ms), events marked.

    ``ax``: a pair of axes to draw in (default: a new figure with two panels).
    ``output``: channel to show as travel (default: the operation's ``output``).
    """
    if ax is None:
        fig, axes = subplots(2, 1, sharex=True, figsize=(7, 6))
    else:
        axes = ax
        fig = axes[0].figure
    t_ms = result.t * 1e3
    th, unit = _display("theta", result.theta, result.coordinate_unit)
    axes[0].plot(t_ms, th, color="C0")
    axes[0].set_ylabel(f"θ [{unit}]")
    axes[0].set_title(escape_mathtext(f"{result.model} — {result.operation}"))
    name = output or result.output
    if name and name in result.channels:
        y, u = _display(name, result.channels[name], result.coordinate_unit)
        axes[1].plot(t_ms, y, color="C1")
        axes[1].set_ylabel(f"{name} [{u}]" if u else name)
    else:
        axes[1].plot(t_ms, result.omega, color="C1")
        axes[1].set_ylabel("θ' [rad/s]" if result.coordinate_unit == "rad" else "θ' [m/s]")
    for e in result.events:
        for a in axes:
            a.axvline(e.t * 1e3, color="0.6", lw=0.8, ls="--")
    axes[-1].set_xlabel("t [ms]")
    for a in axes:
        a.grid(True, alpha=0.3)
    labels = merge_events([(e.t, e.kind, e.name) for e in result.events],
                          float(result.t[-1] - result.t[0]))
    from toggledyn.report.breaker_plots import _stagger_event_labels

    _stagger_event_labels(fig, axes[0], labels)
    return fig


def join_names(names: Sequence[str]) -> str:
    """Names joined compactly: ``pole1, pole2, pole3`` → ``pole1/2/3``."""
    import re

    uniq = list(dict.fromkeys(names))
    if len(uniq) == 1:
        return uniq[0]
    stems = list(dict.fromkeys(re.sub(r"\d+$", "", n) for n in uniq))
    if 1 < len(stems) < len(uniq):  # cage1, cage2, fixed1, fixed2 → cage1/2, fixed1/2
        return ", ".join(join_names([n for n in uniq if re.sub(r"\d+$", "", n) == st])
                         for st in stems)
    prefix = uniq[0]
    for n in uniq[1:]:
        while not n.startswith(prefix):
            prefix = prefix[:-1]
    if prefix and all(len(n) > len(prefix) for n in uniq):
        return prefix + "/".join(n[len(prefix):] for n in uniq)
    return "/".join(uniq)


def merge_events(events: Sequence[tuple[float, str, str]], span_s: float,
                 gap_frac: float = 0.015) -> list[tuple[float, str]]:
    """Event labels that do not pile up: ``events`` are ``(t s, kind, name)``; events
    closer than ``gap_frac`` of the time span ``span_s`` (s) to the previous one form a
    cluster, labelled once at its first time, by kind: ``"touch fixed1/2/3"``,
    ``"impact toggle_stop ×7"``.  Returns ``(t s, label)`` pairs in time order."""
    evs = sorted(events, key=lambda e: e[0])
    gap = gap_frac * span_s if span_s > 0 else 0.0
    clusters: list[list[tuple[float, str, str]]] = []
    for e in evs:
        if clusters and e[0] - clusters[-1][-1][0] <= gap:
            clusters[-1].append(e)
        else:
            clusters.append([e])
    out = []
    for c in clusters:
        kinds: dict[str, list[str]] = {}
        for _, kind, name in c:
            kinds.setdefault(kind, []).append(name)
        parts = []
        for kind, names in kinds.items():
            uniq = list(dict.fromkeys(names))
            n = len(names) // len(uniq)
            shown = join_names(uniq)
            text = shown if shown.startswith(kind) or kind in shown.split() else (
                f"{kind} {shown}" if shown != kind else kind)
            parts.append(text + (f" ×{n}" if n > 1 else ""))
        out.append((c[0][0], ", ".join(parts)))
    return out


def save(fig: Any, path: str) -> None:
    """Write a figure to ``path`` (format from the suffix; the file appears only when
    complete); a figure of pyplot's is closed after."""
    import sys
    from pathlib import Path

    from toggledyn.fileio import atomic_write

    fmt = Path(path).suffix.lstrip(".") or "png"
    try:
        atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=120, format=fmt))
    finally:
        plt = sys.modules.get("matplotlib.pyplot")  # the user's, if a figure came from it
        if plt is not None and getattr(fig, "number", None) is not None:
            plt.close(fig)


def plot_torque(inv: Any, direction: float = 1.0, ax: Any = None) -> Any:
    """Quasi-static drive torque along the motion against θ (an InverseResult)."""
    if ax is None:
        fig, ax = subplots(figsize=(7, 4))
    else:
        fig = ax.figure
    x, u = _display("theta", inv.theta, inv.coordinate_unit)
    ax.plot(x, inv.torque_virtual_work * direction, label="virtual work")
    ax.plot(x, inv.torque_matrix * direction, ls="--", label="matrix method")
    ax.axhline(0.0, color="0.5", lw=0.8)
    ax.set_xlabel(f"θ [{u}]")
    ax.set_ylabel("drive torque along the motion [N·m]" if inv.coordinate_unit == "rad"
                  else "drive force along the motion [N]")
    ax.legend()
    ax.grid(True, alpha=0.3)
    return fig


def plot_curve_comparison(cmp: Any, ax: Any = None) -> Any:
    """Simulated against measured travel (a CurveComparison), against time in ms."""
    if ax is None:
        fig, ax = subplots(figsize=(7, 4))
    else:
        fig = ax.figure
    y_m, u = _display(cmp.channel, cmp.measured, "rad")
    y_s, _ = _display(cmp.channel, cmp.simulated, "rad")
    ax.plot(cmp.t * 1e3, y_m, "o", ms=3, label="measured")
    ax.plot(cmp.t * 1e3, y_s, "-", label="simulated")
    ax.set_xlabel("t [ms]")
    ax.set_ylabel(f"{cmp.channel} [{u}]" if u else cmp.channel)
    (rms, mx), _ = _display(cmp.channel, np.array([cmp.rms, cmp.max_abs]), "rad")
    ax.set_title(f"RMS {rms:.3g} {u}, max {mx:.3g} {u}")
    ax.legend()
    ax.grid(True, alpha=0.3)
    return fig
