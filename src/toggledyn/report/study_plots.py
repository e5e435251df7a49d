"""Plots of design studies (object-oriented matplotlib: the user's backend untouched;
imported only when plotting).

* :func:`plot_sweep` — response curves against a 1-D sweep, heat maps over a 2-D grid,
  scatter panels for Latin-hypercube samples or more variables;
* :func:`plot_tornado` — normalized sensitivities, one tornado per response;
* :func:`plot_histograms` — Monte Carlo distributions of responses;
* :func:`plot_convergence` — objective and constraint violation over an optimization;
* :func:`plot_bracket` — the evaluations of a minimum-energy search;
* the fit study's plots (:mod:`toggledyn.report.fit_plots`): measured and fitted
  curves with residuals, the correlation matrix, the cost around the optimum;
* :func:`plot_margin_curve` — a reliability design's probability of failure against
  the objective (closing energy) and the design value, with its bounds, the target and
  the optimum;
* :func:`plot_design_point` — the importance-sampling draws and the design point in
  the two most important inputs (their own units), and every input's importance;
* :func:`save_study_plots` — every plot of a result into a directory (files appear only
  when complete).

Plot functions return the figure and never call ``show()``.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from toggledyn.report.plots import save as _save
from toggledyn.report.plots import subplots
from toggledyn.text import escape_mathtext, safe_filename

if TYPE_CHECKING:
    from toggledyn.design.study import StudyResult, Variable


def save(fig: Any, path: str | Path) -> None:
    """Write a figure atomically and close it (:func:`toggledyn.report.plots.save`)."""
    _save(fig, str(path))


def _resp_label(result: StudyResult, name: str) -> str:
    unit = result.study.registry.get(name, ("", ""))[0]
    return f"{name} [{unit}]" if unit else name


def _grid(n: int) -> tuple[int, int]:
    cols = min(3, n)
    return math.ceil(n / cols), cols


def _values(result: StudyResult, v: Variable) -> np.ndarray:
    return np.array([v.display(r.inputs[v.path]) for r in result.records])


def _resp(result: StudyResult, name: str) -> np.ndarray:
    return np.array([r.get(name) for r in result.records])


def plot_sweep(result: StudyResult) -> Any:
    """Responses of a sweep: curves (1 variable), heat maps (2-variable grid), or
    scatter panels response × variable (Latin hypercube, more variables)."""
    study = result.study
    names = list(study.responses)
    vs = study.variables
    shape = result.summary.get("grid_shape")
    if len(vs) == 1:
        rows, cols = _grid(len(names))
        fig, axes = subplots(rows, cols, figsize=(4.2 * cols, 3.2 * rows), squeeze=False)
        x = _values(result, vs[0])
        order = np.argsort(x)
        for ax, name in zip(axes.flat, names, strict=False):
            y = _resp(result, name)
            ax.plot(x[order], y[order], "o-", ms=3)
            ax.set_xlabel(vs[0].label)
            ax.set_ylabel(_resp_label(result, name))
            ax.grid(True, alpha=0.3)
        for ax in list(axes.flat)[len(names):]:
            ax.set_visible(False)
    elif len(vs) == 2 and shape and len(shape) == 2 and len(result.records) == shape[0] * shape[1]:
        rows, cols = _grid(len(names))
        fig, axes = subplots(rows, cols, figsize=(4.6 * cols, 3.8 * rows), squeeze=False)
        x = _values(result, vs[0]).reshape(shape)
        y = _values(result, vs[1]).reshape(shape)
        for ax, name in zip(axes.flat, names, strict=False):
            z = _resp(result, name).reshape(shape)
            mesh = ax.pcolormesh(x, y, np.ma.masked_invalid(z), shading="nearest")
            fig.colorbar(mesh, ax=ax, label=_resp_label(result, name))
            ax.set_xlabel(vs[0].label)
            ax.set_ylabel(vs[1].label)
        for ax in list(axes.flat)[len(names):]:
            ax.set_visible(False)
    else:
        fig, axes = subplots(len(names), len(vs), figsize=(3.2 * len(vs), 2.6 * len(names)),
                             squeeze=False)
        for i, name in enumerate(names):
            y = _resp(result, name)
            for j, v in enumerate(vs):
                ax = axes[i, j]
                ax.plot(_values(result, v), y, ".", ms=3)
                if i == len(names) - 1:
                    ax.set_xlabel(v.label)
                if j == 0:
                    ax.set_ylabel(_resp_label(result, name))
    fig.suptitle(escape_mathtext(study.name)
                 + f" — sweep ({result.summary.get('method', '')})")
    return fig


def plot_tornado(result: StudyResult) -> Any:
    """One tornado chart per response: the normalized sensitivity (∂r/∂x)·(x/r) of the
    response to every variable, largest on top."""
    study = result.study
    norm: dict[str, dict[str, float]] = result.summary["normalized"]
    names = list(norm)
    rows, cols = _grid(len(names))
    nv = len(study.variables)
    fig, axes = subplots(rows, cols, figsize=(5.0 * cols, 0.45 * nv * rows + 1.6 * rows),
                         squeeze=False)
    for ax, name in zip(axes.flat, names, strict=False):
        items = sorted(norm[name].items(), key=lambda kv: abs(kv[1])
                       if math.isfinite(kv[1]) else -1.0)
        labels = [k for k, _ in items]
        vals = np.array([v if math.isfinite(v) else 0.0 for _, v in items])
        colors = ["C3" if v < 0 else "C0" for v in vals]
        ax.barh(range(len(vals)), vals, color=colors)
        ax.set_yticks(range(len(vals)), labels, fontsize=8)
        ax.axvline(0.0, color="k", lw=0.8)
        ax.set_title(name, fontsize=10)
        ax.set_xlabel("normalized sensitivity (∂r/∂x)·(x/r)")
        ax.grid(True, axis="x", alpha=0.3)
    for ax in list(axes.flat)[len(names):]:
        ax.set_visible(False)
    fig.suptitle(escape_mathtext(study.name) + f" — sensitivities (relative step "
                 f"{result.summary['relative_step']:g})")
    return fig


def plot_histograms(result: StudyResult, names: list[str] | None = None,
                    bins: int | str = "auto") -> Any:
    """Histograms of Monte Carlo responses (successful evaluations, finite values)."""
    names = names or list(result.summary.get("histograms") or result.study.responses)
    rows, cols = _grid(max(1, len(names)))
    fig, axes = subplots(rows, cols, figsize=(4.2 * cols, 3.2 * rows), squeeze=False)
    for ax, name in zip(axes.flat, names, strict=False):
        y = _resp(result, name)
        y = y[np.isfinite(y)]
        values = np.unique(y) if y.size else y
        discrete = 0 < values.size <= 12 and bool(np.all(values == np.round(values)))
        if discrete:
            # a yes/no or count response: a bar per value with its count (a histogram of
            # a few exact values draws bars too thin to see)
            yes_no = bool(np.all(np.isin(values, (0.0, 1.0))))
            cats = np.array([0.0, 1.0]) if yes_no else values
            counts = [int(np.sum(y == c)) for c in cats]
            labels = ["no (0)", "yes (1)"] if yes_no else [f"{c:g}" for c in cats]
            bars = ax.bar(range(len(cats)), counts, color="C0", alpha=0.8, width=0.6)
            ax.set_xticks(range(len(cats)), labels)
            for b, c in zip(bars, counts, strict=True):
                ax.annotate(f"{c} ({100 * c / y.size:.3g} %)", (b.get_x() + b.get_width() / 2,
                            c), xytext=(0, 2), textcoords="offset points", ha="center",
                            va="bottom", fontsize=8)
            ax.set_ylim(0, max(counts) * 1.15 + 1)
        elif y.size:
            ax.hist(y, bins=bins if np.ptp(y) > 0 else 1, color="C0", alpha=0.8)
            stats = result.summary.get("statistics", {}).get(name, {})
            if "p05" in stats:
                for q in ("p05", "p50", "p95"):
                    ax.axvline(stats[q], color="k", lw=0.8, ls="--" if q != "p50" else "-")
        ax.set_xlabel(_resp_label(result, name))
        ax.set_ylabel("samples")
    for ax in list(axes.flat)[len(names):]:
        ax.set_visible(False)
    s = result.summary
    ci = s.get("ci", [math.nan, math.nan])
    fig.suptitle(escape_mathtext(result.study.name)
                 + f" — {s.get('samples', 0)} samples, P(fail) = "
                 f"{s.get('p_fail', math.nan):.4g} [{ci[0]:.3g}, {ci[1]:.3g}] "
                 f"({100 * s.get('confidence', 0.95):.0f} %)")
    return fig


def plot_convergence(result: StudyResult) -> Any:
    """Objective of every evaluated design (feasible / infeasible) with the best feasible
    so far, and the constraint violation at each optimizer iteration."""
    s = result.summary
    obj = s["objective"]
    fig, (ax1, ax2) = subplots(2, 1, figsize=(7, 6), sharex=False)
    vals = np.array([r.get(obj) for r in result.records])
    cons = result.study.config["constraints"]
    ftol = result.study.config["feasibility_tol"]
    feas = np.array([r.ok and all(m >= -ftol for c in cons for m in c.margins(r.get(c.response)))
                     for r in result.records], dtype=bool)
    k = np.arange(1, len(vals) + 1)
    ax1.plot(k[feas], vals[feas], "o", ms=3, color="C0", label="feasible")
    ax1.plot(k[~feas], vals[~feas], "x", ms=4, color="C3", label="infeasible")
    sign = 1.0 if s["sense"] == "min" else -1.0
    best = np.full(len(vals), np.nan)
    cur = math.inf
    for i, (v, f) in enumerate(zip(vals, feas, strict=True)):
        if f and math.isfinite(v) and sign * v < cur:
            cur = sign * v
        best[i] = sign * cur if math.isfinite(cur) else np.nan
    ax1.plot(k, best, "-", color="k", lw=1, label="best feasible")
    ax1.set_xlabel("evaluation")
    ax1.set_ylabel(_resp_label(result, obj))
    ax1.legend(fontsize=8)
    ax1.grid(True, alpha=0.3)
    hist = s.get("history", [])
    if hist:
        it = [h["iteration"] for h in hist]
        ax2.plot(it, [h["objective"] for h in hist], "o-", ms=3, color="C0")
        ax2.set_ylabel(_resp_label(result, obj), color="C0")
        ax3 = ax2.twinx()
        ax3.semilogy(it, [max(h["max_violation"], 1e-16) for h in hist], "s--", ms=3,
                     color="C3")
        ax3.set_ylabel("max constraint violation (normalized)", color="C3")
    ax2.set_xlabel("optimizer iteration")
    ax2.grid(True, alpha=0.3)
    fig.suptitle(escape_mathtext(result.study.name)
                 + f" — {s['method']} ({s['sense']} {obj})")
    return fig


def plot_bracket(result: StudyResult) -> Any:
    """The closing-energy factors a minimum-energy search evaluated, success or failure,
    and the final bracket."""
    s = result.summary
    fig, ax = subplots(figsize=(7, 3))
    ev = s["evaluations"]
    x = np.array([e["factor"] for e in ev])
    ok = np.array([e["success"] for e in ev], dtype=bool)
    order = np.arange(1, len(x) + 1)
    ax.plot(x[ok], order[ok], "o", color="C2", label="succeeds")
    ax.plot(x[~ok], order[~ok], "x", color="C3", label="fails")
    lo, hi = s["factor_bracket"]
    ax.axvspan(lo, hi, color="C1", alpha=0.3, label=f"bracket [{lo:.5g}, {hi:.5g}]")
    ax.set_xlabel(f"closing-energy factor ({s['mode']})")
    ax.set_ylabel("evaluation")
    ax.legend(fontsize=8)
    ax.grid(True, alpha=0.3)
    fig.suptitle(escape_mathtext(result.study.name) + " — least closing energy")
    return fig


def plot_margin_curve(result: StudyResult) -> Any:
    """P(fail) of a reliability design against the objective (e.g. the closing-spring
    energy, J) and against the design value: the importance-sampling estimate with its
    one-sided upper bound, FORM's Φ(−β), plain Monte Carlo where the study ran it, the
    target and the optimum."""
    s = result.summary
    curve = list(s["curve"])
    fig, axes = subplots(1, 2, figsize=(11, 4))
    obj = np.array([r["objective"] for r in curve], float)
    des = np.array([r["shown"] for r in curve], float)
    p = np.array([r["p_fail"] for r in curve], float)
    up = np.array([r["upper"] for r in curve], float)
    pf = np.array([r["p_form"] for r in curve], float)
    opt = s["optimum"]
    unit = f" [{s['unit']}]" if s.get("unit") else ""
    for ax, x, label in ((axes[0], obj, _resp_label(result, s["objective"])),
                         (axes[1], des, escape_mathtext(s["design_variable"]) + unit)):
        ok = np.isfinite(x)
        pos = ok & (p > 0)
        ax.semilogy(x[pos], p[pos], "o-", color="C0", label="importance sampling")
        fin = ok & np.isfinite(up) & (up > 0)
        ax.semilogy(x[fin], up[fin], "--", color="C0", lw=0.9,
                    label=f"upper bound ({100 * s['confidence']:.0f} %, one-sided)")
        ax.semilogy(x[ok], pf[ok], ":", color="C2", label="FORM Φ(−β)")
        mc = [(xi, r["mc"]) for xi, r in zip(x, curve, strict=True) if "mc" in r and ok.any()]
        if mc:
            xm = np.array([a for a, m in mc if m["failures"] > 0])
            pm = np.array([m["p_fail"] for _a, m in mc if m["failures"] > 0])
            lo = np.array([m["ci"][0] for _a, m in mc if m["failures"] > 0])
            hi = np.array([m["ci"][1] for _a, m in mc if m["failures"] > 0])
            if xm.size:
                ax.errorbar(xm, pm, yerr=[pm - lo, hi - pm], fmt="s", color="C1", ms=4,
                            capsize=2, label="plain Monte Carlo")
        ax.axhline(s["target"], color="C3", lw=1, label=f"target {s['target']:g}")
        if opt.get("reached"):
            xo = opt.get("objective") if ax is axes[0] else opt.get("shown")
            if xo is not None and math.isfinite(xo):
                ax.plot([xo], [max(opt["p_fail"], 1e-300)], "*", color="C3", ms=12,
                        label="optimum")
        ax.set_xlabel(label)
        ax.set_ylabel("P(fail)")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.suptitle(escape_mathtext(result.study.name) + " — margin curve"
                 + (f" at {s['operations']:g} operations" if s.get("operations") else ""))
    return fig


def plot_design_point(result: StudyResult) -> Any:
    """The design point of a reliability design: left, the importance-sampling draws in
    the two most important inputs (own units), failing or not at the optimum, with the
    design point and the medians; right, every input's importance factor α² (sign: the
    direction towards failure)."""
    s = result.summary
    dp = s["design_point"]
    fig, axes = subplots(1, 2, figsize=(11, 4))
    order = sorted(range(len(dp)), key=lambda j: -dp[j]["importance"])
    ax = axes[0]
    isd = s["importance_sampling"]
    if len(dp) >= 2 and isd.get("u"):
        from scipy.stats import norm

        j1, j2 = order[0], order[1]
        u = np.array(isd["u"], float)
        crit = np.array([math.inf if c is None else c for c in isd["critical"]], float)
        d = s["optimum"].get("design", math.nan)
        fails = crit > d if math.isfinite(d) else np.zeros(len(crit), bool)

        def x_of(j: int, uu: np.ndarray) -> np.ndarray:
            r = dp[j]
            # the input's own values, from the marginal's median and design point
            # (linear in u for a normal input, by Φ for a bounded one)
            lo, hi = r.get("support", [None, None])
            if lo is None:
                return r["median"] + r["sd"] * uu
            return lo + (hi - lo) * norm.cdf(uu)

        for mask, color, lab in ((~fails, "C0", "succeeds at the optimum"),
                                 (fails, "C3", "fails at the optimum")):
            ax.plot(x_of(j1, u[mask, j1]), x_of(j2, u[mask, j2]), ".", color=color,
                    ms=3, alpha=0.6, label=lab)
        ax.plot([dp[j1]["shown"]], [dp[j2]["shown"]], "*", color="k", ms=12,
                label="design point")
        ax.plot([dp[j1]["median"]], [dp[j2]["median"]], "+", color="k", ms=10,
                label="median")
        for j, setter in ((j1, ax.set_xlabel), (j2, ax.set_ylabel)):
            unit = f" [{dp[j]['unit']}]" if dp[j]["unit"] else ""
            setter(escape_mathtext(dp[j]["input"]) + unit)
        ax.legend(fontsize=7)
        ax.grid(True, alpha=0.3)
    else:
        ax.set_visible(False)
    ax = axes[1]
    names = [escape_mathtext(dp[j]["input"]) for j in order]
    vals = [dp[j]["importance"] * (1 if dp[j]["alpha"] >= 0 else -1) for j in order]
    ax.barh(range(len(vals)), vals, color=["C3" if v > 0 else "C0" for v in vals])
    ax.set_yticks(range(len(vals)), names, fontsize=8)
    ax.invert_yaxis()
    ax.axvline(0, color="k", lw=0.8)
    ax.set_xlabel("importance α² (sign: + raises the critical design value)")
    ax.grid(True, axis="x", alpha=0.3)
    fig.suptitle(escape_mathtext(result.study.name) + " — design point (most probable "
                 "failure)")
    return fig


def save_study_plots(result: StudyResult, directory: str | Path) -> list[Path]:
    """Write the plots of ``result`` (by kind) as PNG files into ``directory``; returns
    their paths.  An incomplete result gets the plots its finished designs allow."""
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    kind = result.study.kind
    s = result.summary
    figs: list[tuple[str, Any]] = []
    if not result.records:
        return []
    if kind == "sweep":
        figs.append(("sweep", plot_sweep(result)))
    elif kind == "sensitivity" and "normalized" in s:
        figs.append(("tornado", plot_tornado(result)))
    elif kind == "montecarlo" and "statistics" in s:
        figs.append(("histograms", plot_histograms(result)))
    elif kind == "optimize" and "objective" in s:
        figs.append(("convergence", plot_convergence(result)))
    elif kind == "minimum-energy" and "evaluations" in s:
        figs.append(("bracket", plot_bracket(result)))
    elif kind == "fit" and "parameters" in s:
        from toggledyn.report.fit_plots import plot_correlation, plot_fit_curves, plot_profiles

        figs.append(("fit", plot_fit_curves(result)))
        figs.append(("correlation", plot_correlation(result)))
        if s.get("profile"):
            figs.append(("profile", plot_profiles(result)))
    elif kind == "reliability-design" and "curve" in s:
        figs.append(("margin-curve", plot_margin_curve(result)))
        figs.append(("design-point", plot_design_point(result)))
    out = []
    for tag, fig in figs:
        p = d / f"{safe_filename(result.study.name, 'study')}-{tag}.png"
        save(fig, p)
        out.append(p)
    return out
