"""Plots of results.  The only module (with its package) that imports matplotlib.

Plot functions take an optional ``ax`` (or axes), return the figure, and never call
``show()``.
"""

from __future__ import annotations

import contextlib
from typing import TYPE_CHECKING, Any

import numpy as np

from toggledyn.text import escape_mathtext

if TYPE_CHECKING:
    from toggledyn.result import SimulationResult


def _pyplot() -> Any:
    import matplotlib

    if matplotlib.get_backend().lower() not in ("agg", "module://matplotlib_inline.backend_inline"):
        with contextlib.suppress(Exception):  # a backend the user fixed stays
            matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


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
    plt = _pyplot()
    if ax is None:
        fig, axes = plt.subplots(2, 1, sharex=True, figsize=(7, 6), layout="constrained")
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
        axes[0].annotate(e.name, (e.t * 1e3, axes[0].get_ylim()[1]), fontsize=7, rotation=90,
                         va="top", ha="right", color="0.3")
    axes[-1].set_xlabel("t [ms]")
    for a in axes:
        a.grid(True, alpha=0.3)
    return fig


def save(fig: Any, path: str) -> None:
    """Write a figure to ``path`` (format from the suffix; the file appears only when
    complete) and close it."""
    from pathlib import Path

    from toggledyn.fileio import atomic_write

    plt = _pyplot()
    fmt = Path(path).suffix.lstrip(".") or "png"
    try:
        atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=120, format=fmt))
    finally:
        plt.close(fig)


def plot_torque(inv: Any, direction: float = 1.0, ax: Any = None) -> Any:
    """Quasi-static drive torque along the motion against θ (an InverseResult)."""
    plt = _pyplot()
    if ax is None:
        fig, ax = plt.subplots(figsize=(7, 4), layout="constrained")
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
    plt = _pyplot()
    if ax is None:
        fig, ax = plt.subplots(figsize=(7, 4), layout="constrained")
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
