"""Overlay plot of a toggledyn–Exudyn comparison (matplotlib, imported lazily)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from toggledyn.errors import ModelError
from toggledyn.text import escape_mathtext

if TYPE_CHECKING:
    from toggledyn.validate.compare import Comparison


def plot_comparison(c: Comparison) -> Any:
    """A figure with three panels against time (ms): θ from both engines; the angle
    differences of every body (rad, log scale); every joint's reaction magnitude (N)
    from both engines (toggledyn solid, Exudyn dashed).  Returns the figure."""
    from toggledyn.report.plots import subplots  # the user's backend stays as it is

    s = c.series
    t = s["t"] * 1e3
    fig, axes = subplots(3, 1, figsize=(8, 9), sharex=True, layout=None)
    k = np.degrees(1.0) if c.coordinate_unit == "rad" else 1e3
    u = "deg" if c.coordinate_unit == "rad" else "mm"
    ax = axes[0]
    ax.plot(t, s["theta.toggledyn"] * k, "-", lw=2, label="toggledyn")
    ax.plot(t, s["theta.exudyn"] * k, "--", lw=1.2, label=f"Exudyn {c.engine_version}")
    ax.set_ylabel(f"θ [{u}]")
    ax.set_title(escape_mathtext(f"{c.model} / {c.operation}: toggledyn vs Exudyn "
                                 f"(friction {c.friction})"))
    ax.legend()
    ax = axes[1]
    for name in sorted(n for n in s if n.endswith(".angle.toggledyn")):
        base = name[: -len(".toggledyn")]
        d = np.abs(s[name] - s[f"{base}.exudyn"])
        ax.semilogy(t, np.maximum(d, 1e-16), label=base.removeprefix("body.").removesuffix(
            ".angle"))
    ax.set_ylabel("|Δ angle| [rad]")
    ax.legend(fontsize="small", ncol=3)
    ax = axes[2]
    joints = sorted({n.split(".")[1] for n in s if n.startswith("reaction.")})
    for i, j in enumerate(joints):
        color = f"C{i % 10}"
        for eng, style in (("toggledyn", "-"), ("exudyn", "--")):
            if f"reaction.{j}.x.{eng}" in s:
                mag = np.hypot(s[f"reaction.{j}.x.{eng}"], s[f"reaction.{j}.y.{eng}"])
            elif f"reaction.{j}.normal.{eng}" in s:
                mag = np.abs(s[f"reaction.{j}.normal.{eng}"])
            else:
                continue
            ax.plot(t, mag, style, color=color, lw=2 if eng == "toggledyn" else 1.2,
                    label=j if eng == "toggledyn" else None)
    ax.set_ylabel("|reaction| [N]")
    ax.set_xlabel("t [ms]")
    ax.legend(fontsize="small", ncol=4, title="solid toggledyn, dashed Exudyn")
    fig.tight_layout()
    return fig


def save_comparison_plot(c: Comparison, path: str | Path) -> Path:
    """Write :func:`plot_comparison` to ``path`` (PNG or any format matplotlib knows)."""
    p = Path(path)
    if p.parent and not p.parent.exists():
        raise ModelError(f"cannot write the plot {str(p)!r}: folder {str(p.parent)!r} does "
                         "not exist")
    fig = plot_comparison(c)
    try:
        fig.savefig(p, dpi=110)
    except (ValueError, OSError) as exc:
        raise ModelError(f"cannot write the plot {str(p)!r}: {exc}") from None
    return p
