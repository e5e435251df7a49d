"""Plots of fit studies (:mod:`toggledyn.design.fit`; object-oriented matplotlib, the
user's backend untouched, imported only when plotting):

* :func:`plot_fit_curves` — each measured curve with the fitted simulation over it, and
  the residuals below;
* :func:`plot_correlation` — the parameters' correlation matrix;
* :func:`plot_profiles` — the cost ½Σr² against each parameter through the optimum
  (the others held), with the linearised model's parabola.

Everything plotted is in the study's summary (computed by the study, not here).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from toggledyn.report.plots import subplots
from toggledyn.text import escape_mathtext

if TYPE_CHECKING:
    from toggledyn.design.study import StudyResult


def _value_scale(channel: str, quantity_is_angle: bool) -> tuple[float, str]:
    if quantity_is_angle:
        return 180.0 / math.pi, "deg"
    return 1e3, "mm"


def _is_angle(result: StudyResult, name: str) -> bool:
    curves = result.study.config["measured"]
    return next((c.quantity == "angle" for c in curves if c.name == name), False)


def plot_fit_curves(result: StudyResult) -> Any:
    """Measured (dots) and fitted (line) curves against the measurement's time (ms),
    one column per curve, the residuals (fitted − measured) in the row below."""
    s = result.summary
    curves = s["curves"]
    n = len(curves)
    fig, axes = subplots(2, n, figsize=(5.5 * n, 5.5), squeeze=False,
                         gridspec_kw={"height_ratios": [3, 1.4]}, sharex="col")
    for j, c in enumerate(curves):
        k, unit = _value_scale(c["channel"], _is_angle(result, c["name"]))
        t = np.asarray(c["t"]) * 1e3
        meas = np.asarray(c["measured"]) * k
        fit = np.asarray(c["fitted"]) * k
        ax, axr = axes[0, j], axes[1, j]
        ax.plot(t, meas, ".", ms=2.5, color="0.45", label="measured")
        ax.plot(t, fit, "-", lw=1.3, color="C0", label="fitted")
        ax.set_title(escape_mathtext(f"{c['name']} ({c['channel']})"), fontsize=10)
        ax.set_ylabel(f"{escape_mathtext(c['channel'])} [{unit}]")
        ax.legend(fontsize=8, loc="best")
        ax.grid(True, alpha=0.3)
        axr.plot(t, fit - meas, ".", ms=2.5, color="C3")
        axr.axhline(0.0, color="k", lw=0.8)
        axr.set_xlabel("t [ms] (measurement)")
        axr.set_ylabel(f"residual [{unit}]")
        axr.set_title(f"RMS {c['rms'] * k:.3g} {unit}, max {c['max_abs'] * k:.3g} {unit}",
                      fontsize=9)
        axr.grid(True, alpha=0.3)
    fig.suptitle(escape_mathtext(result.study.name) + " — measured and fitted")
    return fig


def plot_correlation(result: StudyResult) -> Any:
    """The correlation matrix of the estimates (−1 … 1), values written in."""
    corr = result.summary["correlation"]
    names = list(corr)
    n = len(names)
    M = np.array([[corr[a][b] if corr[a][b] is not None else np.nan for b in names]
                  for a in names], float)
    fig, axes = subplots(1, 1, figsize=(2.2 + 1.1 * n, 1.6 + 0.9 * n), squeeze=False)
    ax = axes[0, 0]
    im = ax.imshow(M, vmin=-1.0, vmax=1.0, cmap="RdBu_r")
    labels = [escape_mathtext(p) for p in names]
    ax.set_xticks(range(n), labels, rotation=30, ha="right", fontsize=8)
    ax.set_yticks(range(n), labels, fontsize=8)
    for a in range(n):
        for b in range(n):
            v = M[a, b]
            ax.text(b, a, "—" if not np.isfinite(v) else f"{v:.3f}", ha="center",
                    va="center", fontsize=9, color="white" if abs(v) > 0.6 else "black")
    fig.colorbar(im, ax=ax, shrink=0.8, label="correlation")
    ax.set_title(escape_mathtext(result.study.name) + " — correlation of the estimates",
                 fontsize=10)
    return fig


def plot_profiles(result: StudyResult) -> Any:
    """The cost against each parameter through the optimum (dots: simulated; line: the
    linearised model J), the estimate and its interval marked."""
    s = result.summary
    prof = s.get("profile") or {}
    names = list(prof)
    by_path = {v.path: v for v in result.study.variables}
    n = max(1, len(names))
    cols = min(3, n)
    rows = math.ceil(n / cols)
    fig, axes = subplots(rows, cols, figsize=(4.6 * cols, 3.6 * rows), squeeze=False)
    for ax, name in zip(axes.flat, names, strict=False):
        v = by_path[name]
        pr = prof[name]
        x = np.array([v.display(u) for u in pr["values"]])
        ax.plot(x, pr["cost"], "o", ms=4, color="C0", label="simulated")
        ax.plot(x, pr["linearized"], "-", lw=1.0, color="C1", label="linearised")
        p = s["parameters"][name]
        ax.axvline(v.display(p["value"]), color="k", lw=0.8)
        if np.isfinite(p["lower95"]) and np.isfinite(p["upper95"]):
            ax.axvspan(v.display(p["lower95"]), v.display(p["upper95"]), color="0.85",
                       zorder=0, label=f"{round(100 * s['confidence'])} % interval")
        ax.set_xlabel(escape_mathtext(v.label))
        ax.set_ylabel("cost ½Σr²")
        ax.legend(fontsize=7)
        ax.grid(True, alpha=0.3)
    for ax in list(axes.flat)[len(names):]:
        ax.set_visible(False)
    fig.suptitle(escape_mathtext(result.study.name) + " — cost around the optimum")
    return fig
