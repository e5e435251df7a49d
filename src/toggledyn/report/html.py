"""The self-contained HTML report of a model's operations or of a design study.

One HTML file that needs no network to view: plotly's JavaScript is inlined once, the
drawings are inline SVG (:func:`toggledyn.report.draw.draw`), the animation is a small
script driven by :func:`toggledyn.report.animate.frame_geometry`.  Every figure's data
is embedded as JSON in ``<script type="application/json">`` blocks; every user string
(model, element, operation, study names, descriptions, file names) is escaped.

* :func:`operation_report` — what the report shows of one simulated operation, read
  from the project's own results (ledger, breaker results, analyser report);
* :func:`model_report_html` — the report of a model: drawing, and per operation the
  animation, travel / speed / energy plots, ledger and Sankey, breaker results, margins,
  analyser test report, events, settings and validation status;
* :func:`study_report_html` — the report of a study: summary, its kind's plots
  (sweep curves, tornado, distributions, convergence, bracket), designs, best design;
* :func:`write_html` — write a report atomically.

Browser-side, each plot is a ``div.td-plot`` (rendered by ``Plotly.newPlot``), each
animation a ``div.td-anim`` whose ``data-frame`` attribute is the frame shown; the
script sets ``window.toggledynReport = {plots, plotsRendered, animations, errors}``.
"""

from __future__ import annotations

import html
import io
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from toggledyn.breaker.analyser import AnalyserReport
    from toggledyn.breaker.results import BreakerResults
    from toggledyn.design.study import StudyResult
    from toggledyn.energy import Ledger
    from toggledyn.model.elements import Mechanism
    from toggledyn.result import SimulationResult

__all__ = ["OperationReport", "check_dependencies", "model_report_html", "operation_report",
           "study_report_html", "write_html"]

esc = html.escape


# =============================================================================== content
@dataclass
class OperationReport:
    """What the report shows of one operation (every figure from the project's results).

    ``validation``: None (not run) or the comparison with Exudyn (``as_dict()`` of
    :class:`toggledyn.validate.compare.Comparison`), or ``{"error": message}``."""

    result: SimulationResult
    ledger: Ledger
    breaker: BreakerResults | None = None
    analyser: AnalyserReport | None = None
    x_open: dict[str, float] | None = None
    validation: dict[str, Any] | None = None
    settings: dict[str, Any] = field(default_factory=dict)


def operation_report(mech: Mechanism, result: SimulationResult, *,
                     breaker: BreakerResults | None = None,
                     analyser: AnalyserReport | None = None,
                     x_open: Mapping[str, float] | None = None,
                     validation: dict[str, Any] | None = None,
                     settings: Mapping[str, Any] | None = None) -> OperationReport:
    """Collect the report content of one simulated operation of ``mech``."""
    from toggledyn.energy import ledger

    led = breaker.ledger if breaker is not None and breaker.ledger is not None else ledger(
        result, mech)
    return OperationReport(result, led, breaker, analyser,
                           dict(x_open) if x_open is not None else None, validation,
                           dict(settings or {}))


# =============================================================================== helpers
def _clean(o: Any) -> Any:
    """JSON-ready: NaN/inf → None, numpy → Python."""
    if isinstance(o, Mapping):
        return {str(k): _clean(v) for k, v in o.items()}
    if isinstance(o, np.ndarray):
        return _clean(o.tolist())
    if isinstance(o, list | tuple):
        return [_clean(v) for v in o]
    if isinstance(o, np.generic):
        o = o.item()
    if isinstance(o, float) and not math.isfinite(o):
        return None
    return o


def _json_script(obj: Any, ident: str) -> str:
    """``obj`` as JSON in a script block that no string inside can break out of."""
    text = json.dumps(_clean(obj), allow_nan=False, separators=(",", ":"))
    text = text.replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026")
    return f'<script type="application/json" id="{esc(ident)}">{text}</script>'


class _Page:
    """Collects the page's sections, plots and animations."""

    def __init__(self, title: str) -> None:
        self.title = title
        self.parts: list[str] = []
        self.n = 0
        self.toc: list[tuple[str, str]] = []

    def ident(self, stem: str) -> str:
        self.n += 1
        safe = "".join(c if c.isalnum() else "-" for c in stem)[:40]
        return f"td-{safe}-{self.n}"

    def h2(self, text: str) -> None:
        i = self.ident(text)
        self.toc.append((i, text))
        self.parts.append(f'<h2 id="{i}">{esc(text)}</h2>')

    def h3(self, text: str) -> None:
        self.parts.append(f"<h3>{esc(text)}</h3>")

    def p(self, text: str, cls: str = "") -> None:
        c = f' class="{cls}"' if cls else ""
        self.parts.append(f"<p{c}>{esc(text)}</p>")

    def pre(self, text: str) -> None:
        self.parts.append(f"<pre>{esc(text)}</pre>")

    def raw(self, markup: str) -> None:
        self.parts.append(markup)

    def table(self, header: Sequence[str], rows: Sequence[Sequence[Any]],
              cls: str = "", row_classes: Sequence[str] | None = None) -> None:
        out = [f'<table class="{cls}">' if cls else "<table>"]
        if any(header):
            out += ["<thead><tr>", *(f"<th>{esc(str(h))}</th>" for h in header),
                    "</tr></thead>"]
        out.append("<tbody>")
        for k, r in enumerate(rows):
            rc = row_classes[k] if row_classes else ""
            out.append(f'<tr class="{rc}">' if rc else "<tr>")
            for c in r:
                if isinstance(c, _Cell):
                    out.append(f'<td class="{c.cls}">{esc(c.text)}</td>')
                else:
                    out.append(f"<td>{esc(_fmt(c))}</td>")
            out.append("</tr>")
        out.append("</tbody></table>")
        self.parts.append("".join(out))

    def plot(self, fig: Mapping[str, Any], stem: str, height: int = 360) -> None:
        i = self.ident(stem)
        self.parts.append(f'<div class="td-plot" id="{i}" style="height:{height}px"></div>'
                          + _json_script(fig, i + "-data"))

    def animation(self, geo: Mapping[str, Any], stem: str) -> None:
        i = self.ident(stem)
        self.parts.append(
            f'<div class="td-anim" id="{i}" data-frame="0">'
            '<div class="td-anim-controls"><button type="button" class="td-play">play</button>'
            ' <input type="range" class="td-slider" min="0" value="0"> '
            '<span class="td-counter"></span></div>'
            '<svg class="td-anim-svg" xmlns="http://www.w3.org/2000/svg"></svg>'
            '<svg class="td-anim-travel" xmlns="http://www.w3.org/2000/svg"></svg>'
            '<svg class="td-anim-bars" xmlns="http://www.w3.org/2000/svg"></svg></div>'
            + _json_script(geo, i + "-data"))

    def render(self) -> str:
        from toggledyn import __version__

        toc = "".join(f'<li><a href="#{i}">{esc(t)}</a></li>' for i, t in self.toc)
        return (f'<!DOCTYPE html><html lang="en"><head><meta charset="utf-8">'
                f'<meta name="viewport" content="width=device-width, initial-scale=1">'
                f"<title>{esc(self.title)}</title><style>{_CSS}</style>"
                f"<script>{_plotly_js()}</script></head><body>"
                f"<header><h1>{esc(self.title)}</h1><p class=\"td-meta\">toggledyn "
                f"{esc(__version__)}</p><nav><ul>{toc}</ul></nav></header><main>"
                + "\n".join(self.parts)
                + f"</main><script>{_script()}</script></body></html>")


@dataclass(frozen=True)
class _Cell:
    text: str
    cls: str = ""


def _fmt(v: Any) -> str:
    if v is None:
        return "—"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float | np.floating):
        v = float(v)
        if not math.isfinite(v):
            return "—"
        return f"{v:.6g}"
    return str(v)


def _script() -> str:
    """The report's own script (``report.js`` beside this module)."""
    from importlib import resources

    return resources.files("toggledyn.report").joinpath("report.js").read_text(
        encoding="utf-8").replace("</script", "<\\/script")


def check_dependencies() -> None:
    """Raise a clear error when plotly or matplotlib (the report's figures) is missing."""
    import importlib.util

    from toggledyn.errors import ToggledynError

    missing = [m for m in ("plotly", "matplotlib") if importlib.util.find_spec(m) is None]
    if missing:
        raise ToggledynError(f"the HTML report needs {' and '.join(missing)}: "
                             "pip install 'toggledyn[plot]'")


def _plotly_js() -> str:
    check_dependencies()
    from plotly.offline import get_plotlyjs

    return str(get_plotlyjs()).replace("</script", "<\\/script")


def _svg(fig: Any) -> str:
    """A matplotlib figure as inline SVG markup (text kept as text, escaped by matplotlib)."""
    import matplotlib as mpl

    buf = io.StringIO()
    with mpl.rc_context({"svg.fonttype": "none"}):
        fig.savefig(buf, format="svg", bbox_inches="tight")
    s = buf.getvalue()
    return s[s.index("<svg"):]


def _drawing(mech: Mechanism, operation: str | None = None) -> str:
    """The mechanism drawn (14A's :func:`toggledyn.report.draw.draw`) as inline SVG."""
    from toggledyn.report.draw import draw

    ax = draw(mech, operation=operation)
    try:
        return f'<figure class="td-drawing">{_svg(ax.figure)}</figure>'
    finally:
        ax.figure.clear()


def _layout(title: str, xtitle: str, ytitle: str, **kw: Any) -> dict[str, Any]:
    lay: dict[str, Any] = {"title": {"text": esc(title), "font": {"size": 14}},
                           "xaxis": {"title": {"text": esc(xtitle)}},
                           "yaxis": {"title": {"text": esc(ytitle)}},
                           "margin": {"l": 60, "r": 20, "t": 40, "b": 50},
                           "legend": {"orientation": "h", "y": -0.2}}
    lay.update(kw)
    return lay


def _line(x: Any, y: Any, name: str, **kw: Any) -> dict[str, Any]:
    d = {"type": "scatter", "mode": "lines", "x": x, "y": y, "name": esc(name)}
    d.update(kw)
    return d


def _decimate(t: np.ndarray, *ys: np.ndarray, n: int = 1500) -> list[np.ndarray]:
    """At most about ``n`` samples per series (every k-th plus the last)."""
    if len(t) <= n:
        return [t, *ys]
    k = math.ceil(len(t) / n)
    idx = np.unique(np.r_[np.arange(0, len(t), k), len(t) - 1])
    return [t[idx], *(y[idx] for y in ys)]


def _event_shapes(events: Sequence[tuple[float, str]]) -> tuple[list[dict], list[dict]]:
    shapes, notes = [], []
    for k, (t, label) in enumerate(events):
        shapes.append({"type": "line", "xref": "x", "yref": "paper", "x0": t * 1e3,
                       "x1": t * 1e3, "y0": 0, "y1": 1,
                       "line": {"color": "#888", "width": 1, "dash": "dot"}})
        notes.append({"x": t * 1e3, "xref": "x", "yref": "paper", "y": 1.0 - 0.07 * (k % 4),
                      "text": esc(label), "showarrow": False, "font": {"size": 9},
                      "xanchor": "left", "bgcolor": "rgba(255,255,255,0.7)"})
    return shapes, notes


def _key_events(mech: Mechanism, r: SimulationResult) -> list[tuple[float, str]]:
    """Events worth a line on the time plots: the poles' touch and separation (first of
    each), latched, rest, lock-up and stops; at most 8."""
    seen: set[tuple[str, str]] = set()
    out = []
    touch = {p.touch for p in mech.breaker.poles} if mech.breaker is not None else set()
    for e in r.events:
        if e.kind in ("touch", "separation") and (touch and e.name not in touch):
            continue
        if e.kind not in ("touch", "separation", "latched", "rest", "lockup", "stop"):
            continue
        key = (e.kind, "" if e.name in touch else e.name)
        if key in seen:
            continue
        seen.add(key)
        label = e.kind if e.name in touch else (
            e.name if e.name.startswith(e.kind) else f"{e.kind} {e.name}")
        out.append((e.t, label))
    return out[:8]


# =============================================================================== figures
def _travel_figures(mech: Mechanism, op: OperationReport) -> list[tuple[str, dict]]:
    """Travel and speed over time: each pole's (breaker) or the operation's output."""
    r = op.result
    ev = _key_events(mech, r)
    shapes, notes = _event_shapes(ev)
    figs = []
    if mech.breaker is not None and op.x_open is not None:
        from toggledyn.breaker.results import _speed

        tr, sp = [], []
        for p in mech.breaker.poles:
            t, x, v = _decimate(r.t, r[p.travel] - op.x_open[p.name], _speed(r, p.travel))
            tr.append(_line(t * 1e3, x * 1e3, p.name))
            sp.append(_line(t * 1e3, v, p.name))
        w = op.breaker.window_m if op.breaker is not None else None
        if op.breaker is not None and w is not None and all(map(math.isfinite, w)):
            if op.breaker.kind == "closing":
                ys = (w[0] * 1e3, w[1] * 1e3)
            else:  # the opening window is travel from the closed position
                p0 = mech.breaker.poles[0]
                x0 = float(r[p0.travel][0] - op.x_open[p0.name])
                ys = ((x0 - w[1]) * 1e3, (x0 - w[0]) * 1e3)
            band = [{"type": "rect", "xref": "paper", "yref": "y", "x0": 0, "x1": 1,
                     "y0": ys[0], "y1": ys[1], "fillcolor": "rgba(255,200,0,0.12)",
                     "line": {"width": 0}}]
        else:
            band = []
        if op.analyser is not None:  # the analyser's calculation points, first pole
            p0 = mech.breaker.poles[0]
            x0 = float(r[p0.travel][0] - op.x_open[p0.name])
            for c in op.analyser.checks:
                if p0.name not in c.points:
                    continue
                (ta, sa), (tb, sb) = c.points[p0.name]
                xa, xb = (sa, sb) if op.analyser.kind == "closing" else (x0 - sa, x0 - sb)
                tr.append(_line([ta * 1e3, tb * 1e3], [xa * 1e3, xb * 1e3],
                                f"calculation points: {c.quantity} ({p0.name})",
                                mode="lines+markers", line={"dash": "dash", "width": 1},
                                marker={"size": 8, "symbol": "diamond"}))
        figs.append(("travel", {"data": tr, "layout": _layout(
            f"{mech.name}: {r.operation} — contact travel from the open position",
            "t [ms]", "travel [mm]", shapes=shapes + band, annotations=notes)}))
        figs.append(("speed", {"data": sp, "layout": _layout(
            f"{mech.name}: {r.operation} — contact speed", "t [ms]", "speed [m/s]",
            shapes=shapes, annotations=notes)}))
        return figs
    name = r.output if r.output and r.output in r.channels else "theta"
    y = r[name]
    unit, k = ("deg", math.degrees(1)) if (name.endswith("angle") or (
        name == "theta" and r.coordinate_unit == "rad")) else ("mm", 1e3)
    t, y, w = _decimate(r.t, y, r.omega)
    figs.append(("travel", {"data": [_line(t * 1e3, y * k, name)], "layout": _layout(
        f"{mech.name}: {r.operation} — {name}", "t [ms]", f"{name} [{unit}]",
        shapes=shapes, annotations=notes)}))
    ru = "rad/s" if r.coordinate_unit == "rad" else "m/s"
    figs.append(("speed", {"data": [_line(t * 1e3, w, "θ'")], "layout": _layout(
        f"{mech.name}: {r.operation} — rate of the coordinate θ'", "t [ms]", f"θ' [{ru}]",
        shapes=shapes, annotations=notes)}))
    return figs


def _energy_figure(mech: Mechanism, op: OperationReport) -> dict[str, Any]:
    """The animation's energy terms over time (``animate.energy_bars``), J."""
    from toggledyn.report.animate import energy_bars

    r = op.result
    bars = energy_bars(r)
    names = list(bars)
    t, *ys = _decimate(r.t, *(bars[n] for n in names))
    data = [_line(t * 1e3, y, n) for n, y in zip(names, ys, strict=True)]
    return {"data": data, "layout": _layout(
        f"{mech.name}: {r.operation} — energy (released by springs, loads and gravity = "
        "kinetic + losses)", "t [ms]", "energy [J]")}


def _sankey(mech: Mechanism, op: OperationReport) -> dict[str, Any] | None:
    """The ledger as a Sankey: what the springs released → where it went (J)."""
    L = op.ledger
    labels: list[str] = ["mechanism"]
    src: list[int] = []
    dst: list[int] = []
    val: list[float] = []

    def node(label: str) -> int:
        labels.append(label)
        return len(labels) - 1

    for k, v in L.released.items():
        role = L.roles.get(k, "")
        if v > 1e-12:
            src.append(node(f"released by {k}" + (f" ({role})" if role else "")))
            dst.append(0)
            val.append(v)
    if L.kinetic_start > 1e-12:
        src.append(node("kinetic at the start"))
        dst.append(0)
        val.append(L.kinetic_start)
    sinks: list[tuple[str, float]] = []
    for k, v in L.released.items():
        if v < -1e-12:
            role = L.roles.get(k, "")
            sinks.append((f"stored in {k}" + (f" ({role})" if role else ""), -v))
    sinks += [(f"friction at {k}", v) for k, v in L.friction.items() if v > 1e-12]
    sinks += [(f"impacts on {k}", v) for k, v in L.impacts.items() if v > 1e-12]
    sinks += [(f"dissipated in contact {k}", v) for k, v in L.contacts.items() if v > 1e-12]
    if L.dampers > 1e-12:
        sinks.append(("dampers", L.dampers))
    ke = sum(L.kinetic_end.values())
    if ke > 1e-12:
        sinks.append(("kinetic at the end", ke))
    for lab, v in sinks:
        src.append(0)
        dst.append(node(lab))
        val.append(v)
    if not val:
        return None
    return {"data": [{"type": "sankey", "valueformat": ".4f", "valuesuffix": " J",
                      "node": {"label": [esc(x) for x in labels], "pad": 12},
                      "link": {"source": src, "target": dst, "value": val}}],
            "layout": {"title": {"text": esc(f"{mech.name}: {op.result.operation} — energy "
                                             f"ledger (residual {L.residual:.3g} J)"),
                                 "font": {"size": 14}},
                       "margin": {"l": 20, "r": 20, "t": 40, "b": 20}}}


# =============================================================================== sections
def _ledger_rows(L: Ledger) -> list[list[Any]]:
    rows: list[list[Any]] = []
    for k, v in L.released.items():
        rows.append(["released by", k, L.roles.get(k, ""), v])
    for k, v in L.friction.items():
        rows.append(["friction at joint", k, "", v])
    for k, v in L.impacts.items():
        rows.append(["impacts on stop", k, "", v])
    for k, v in L.contacts.items():
        rows.append(["dissipated in contact", k, "", v])
    rows.append(["dampers", "", "", L.dampers])
    rows.append(["kinetic energy at the start", "", "", L.kinetic_start])
    for k, v in L.kinetic_end.items():
        rows.append(["kinetic energy at the end", k, "", v])
    rows.append(["residual of the books", "", f"relative {L.residual_rel:.2e}", L.residual])
    return rows


def _analyser_section(page: _Page, rep: AnalyserReport) -> None:
    verdict = "PASS" if rep.passed else "FAIL"
    page.raw(f'<p class="td-verdict td-{verdict.lower()}" data-verdict="{verdict}">'
             f"Analyser test report, operation {esc(rep.operation)} ({esc(rep.kind)})"
             + (f", spec {esc(rep.spec)}" if rep.spec else "") + f": <b>{verdict}</b></p>")
    header = ["quantity", "unit", "min", "max", *rep.poles, "breaker", "verdict"]
    rows = []
    for c in rep.checks:
        def num(v: float | None, c: Any = c) -> str:
            if v is None or not math.isfinite(v):
                return "—"
            nd = 0 if c.unit in ("", "N") else 3
            return f"{v * c.scale:.{nd}f}"
        row: list[Any] = [c.label, c.unit, num(c.window.min), num(c.window.max)]
        for p in rep.poles:
            if p in c.poles:
                row.append(_Cell(num(c.poles[p]), "td-pass" if c.pole_passed[p] else "td-fail"))
            else:
                row.append("")
        row.append(num(c.value))
        row.append(_Cell(("PASS" if c.passed else "FAIL") + (f" ({c.note})" if c.note else ""),
                         "td-pass" if c.passed else "td-fail"))
        rows.append(row)
    page.table(header, rows, cls="td-analyser")
    page.p("Per pole: " + ", ".join(f"{p} {'PASS' if ok else 'FAIL'}"
                                    for p, ok in rep.pole_passed.items()))


def _breaker_section(page: _Page, b: BreakerResults) -> None:
    from toggledyn.breaker.cli import format_results

    page.pre(format_results(b))
    fields = [("touch_time_s", "touch time", 1e3, "ms"), ("touch_speed_m_s", "speed at touch",
                                                          1.0, "m/s"),
              ("average_speed_m_s", "average speed", 1.0, "m/s"), ("wipe_m", "wipe", 1e3, "mm"),
              ("overtravel_m", "overtravel", 1e3, "mm"), ("bounce_count", "bounces", 1.0, ""),
              ("bounce_duration_s", "bounce duration", 1e3, "ms"),
              ("separation_time_s", "separation time", 1e3, "ms"),
              ("separation_speed_m_s", "speed at separation", 1.0, "m/s"),
              ("contact_force_N", "contact force at the end", 1.0, "N")]
    shown = [f for f in fields if any(
        isinstance(getattr(p, f[0]), int | float) and math.isfinite(getattr(p, f[0]))
        for p in b.poles)]
    rows = [[f"{lab} [{u}]" if u else lab, *(getattr(p, k) * s for p in b.poles)]
            for k, lab, s, u in shown]
    page.table(["per pole", *(p.name for p in b.poles)], rows)


def _margins_section(page: _Page, op: OperationReport, margin_asked: bool) -> None:
    L = op.ledger
    rows: list[list[Any]] = []
    if L.by_role("closing") > 0:
        pb = L.paper()
        rows.append(["energy margin E7 (the paper's books)", f"{pb.E7:.4f} J",
                     f"{pb.margin_pct:.2f} % of E1"])
    b = op.breaker
    if b is not None and b.kind == "closing":
        if b.dynamic_margin_bracket is not None:
            lo, hi = b.dynamic_margin_bracket
            rows.append(["dynamic margin", f"{b.dynamic_margin_pct:.2f} % of the closing "
                         "spring's energy", f"closes at preload ×{hi:.4f}, fails at ×{lo:.4f}"])
        else:
            rows.append(["dynamic margin", "not computed" + (
                "" if margin_asked else " (give --margin; it takes about a minute)"), ""])
    if not rows:
        page.p("No margins for this operation (no closing springs).")
        return
    page.table(["margin", "value", "note"], rows)


def _validation_section(page: _Page, op: OperationReport) -> None:
    v = op.validation
    if v is None:
        page.p("Validation against Exudyn: not run (give --validate to run it).",
               "td-validation")
        return
    if "error" in v:
        page.p(f"Validation against Exudyn: could not run — {v['error']}", "td-validation")
        return
    keys = [k for k, x in v.items() if isinstance(x, int | float | str | bool) or x is None]
    page.p("Validation against Exudyn: run.", "td-validation")
    page.table(["quantity", "value"], [[k, v[k]] for k in keys])


def _events_section(page: _Page, r: SimulationResult, limit: int = 200) -> None:
    rows = [[e.kind, e.name, e.t * 1e3, e.detail] for e in r.events[:limit]]
    page.table(["kind", "name", "t [ms]", "detail"], rows, cls="td-events")
    if len(r.events) > limit:
        page.p(f"… {len(r.events) - limit} more events")


def _frames(mech: Mechanism, r: SimulationResult, n: int) -> dict[str, Any]:
    from toggledyn.report.animate import frame_geometry

    return frame_geometry(mech, r, n_frames=n)


def model_report_html(mech: Mechanism, operations: Sequence[OperationReport], *,
                      source: str = "", margin_asked: bool = False, n_frames: int = 60,
                      settings: Mapping[str, Any] | None = None) -> str:
    """The HTML report of ``mech``'s simulated ``operations`` (see the module doc)."""
    page = _Page(f"toggledyn report: {mech.name}")
    page.h2("Model")
    rows = [["name", mech.name], ["description", mech.description or "—"],
            ["file", source or "—"], ["bodies", len(mech.bodies)], ["joints", len(mech.joints)],
            ["force elements", len(mech.forces)], ["contacts", len(mech.contacts)],
            ["hard stops", len(mech.hard_stops)],
            ["operations simulated", ", ".join(o.result.operation for o in operations)]]
    if mech.breaker is not None:
        rows.append(["breaker poles", ", ".join(p.name for p in mech.breaker.poles)])
    page.table(["", ""], rows, cls="td-kv")
    page.h3("Drawing (the model's drawing position)")
    page.raw(_drawing(mech))
    for op in operations:
        r = op.result
        page.h2(f"Operation {r.operation}")
        page.p(f"status: {r.status} — {r.message}")
        page.h3("Animation")
        page.animation(_frames(mech, r, n_frames), f"anim-{r.operation}")
        page.h3("Start of the operation")
        page.raw(_drawing(mech, r.operation))
        for stem, fig in _travel_figures(mech, op):
            page.plot(fig, f"{stem}-{r.operation}")
        page.plot(_energy_figure(mech, op), f"energy-{r.operation}")
        if op.analyser is not None:
            page.h3("Simulated analyser test report")
            _analyser_section(page, op.analyser)
        if op.breaker is not None:
            page.h3("Breaker results")
            _breaker_section(page, op.breaker)
        page.h3("Energy ledger (J)")
        page.table(["term", "element", "role / note", "energy [J]"], _ledger_rows(op.ledger))
        if op.ledger.by_role("closing") > 0:
            pb = op.ledger.paper()
            page.table(["the paper's books", "value"],
                       [[k, v] for k, v in pb.as_dict().items()])
        sk = _sankey(mech, op)
        if sk is not None:
            page.plot(sk, f"sankey-{r.operation}", height=420)
        page.h3("Margins")
        _margins_section(page, op, margin_asked)
        page.h3("Events")
        _events_section(page, r)
        page.h3("Settings")
        s = {**dict(settings or {}), **op.settings, **r.settings}
        page.table(["setting", "value"], [[k, json.dumps(_clean(v)) if isinstance(
            v, list | dict | tuple) else v] for k, v in s.items()], cls="td-kv")
        page.h3("Validation")
        _validation_section(page, op)
    return page.render()


# =============================================================================== study
def _study_figures(result: StudyResult) -> list[tuple[str, dict[str, Any]]]:
    s = result.study
    su = result.summary
    recs = result.records
    kind = s.kind

    def unit(n: str) -> str:
        u = s.registry.get(n, ("", ""))[0]
        return f"{n} [{u}]" if u else n

    figs: list[tuple[str, dict[str, Any]]] = []
    if not recs:
        return figs
    if kind == "sweep":
        for v in s.variables:
            x = np.array([v.display(r.inputs[v.path]) for r in recs])
            order = np.argsort(x, kind="stable")
            for n in s.responses:
                y = np.array([r.get(n) for r in recs], float)
                figs.append((f"sweep-{n}", {"data": [_line(
                    x[order], y[order], n, mode="lines+markers" if len(s.variables) == 1
                    else "markers")], "layout": _layout(f"{s.name}: {n} against {v.label}",
                                                        v.label, unit(n))}))
    elif kind == "sensitivity" and "normalized" in su:
        for n, sens in su["normalized"].items():
            items = sorted(sens.items(), key=lambda kv: abs(kv[1]) if kv[1] is not None
                           and math.isfinite(kv[1]) else -1.0)
            figs.append((f"tornado-{n}", {"data": [{
                "type": "bar", "orientation": "h", "x": [v for _, v in items],
                "y": [esc(k) for k, _ in items], "name": esc(n)}], "layout": _layout(
                    f"{s.name}: normalized sensitivity of {n}", "(∂r/∂x)·(x/r)", "")}))
    elif kind == "montecarlo" and "statistics" in su:
        for n in s.responses:
            y = np.array([r.get(n) for r in recs], float)
            y = y[np.isfinite(y)]
            figs.append((f"hist-{n}", {"data": [{"type": "histogram", "x": y, "name": esc(n)}],
                                       "layout": _layout(f"{s.name}: distribution of {n} "
                                                         f"({len(y)} samples)", unit(n),
                                                         "samples")}))
    elif kind == "optimize" and "objective" in su:
        obj = su["objective"]
        vals = np.array([r.get(obj) for r in recs], float)
        cons = s.config["constraints"]
        ftol = s.config["feasibility_tol"]
        feas = np.array([r.ok and all(m >= -ftol for c in cons
                                      for m in c.margins(r.get(c.response))) for r in recs],
                        dtype=bool)
        k = np.arange(1, len(vals) + 1)
        sign = 1.0 if su["sense"] == "min" else -1.0
        best, cur = [], math.inf
        for v, f in zip(vals, feas, strict=True):
            if f and math.isfinite(v) and sign * v < cur:
                cur = sign * v
            best.append(sign * cur if math.isfinite(cur) else None)
        data = [_line(k[feas], vals[feas], "feasible design", mode="markers"),
                _line(k[~feas], vals[~feas], "infeasible design", mode="markers",
                      marker={"symbol": "x", "color": "#c33"}),
                _line(k, best, "best feasible so far", line={"color": "#222", "width": 1})]
        hist = su.get("history", [])
        if hist:
            data.append(_line([h["iteration"] for h in hist], [h["objective"] for h in hist],
                              f"{obj} at each optimizer iteration", mode="lines+markers",
                              xaxis="x2", yaxis="y2"))
        lay = _layout(f"{s.name}: convergence ({su.get('method', '')}, {su['sense']} {obj})",
                      "evaluation", unit(obj))
        lay["yaxis"]["domain"] = [0.58, 1.0]
        lay["xaxis"]["anchor"] = "y"
        lay["xaxis2"] = {"title": {"text": "optimizer iteration"}, "anchor": "y2"}
        lay["yaxis2"] = {"title": {"text": esc(unit(obj))}, "domain": [0.0, 0.38],
                         "anchor": "x2"}
        lay["legend"] = {"orientation": "h", "y": -0.15}
        figs.append(("convergence", {"data": data, "layout": lay, "height": 560}))
    elif kind == "minimum-energy" and "evaluations" in su:
        ev = su["evaluations"]
        ok = [e for e in ev if e["success"]]
        bad = [e for e in ev if not e["success"]]
        idx = {id(e): i + 1 for i, e in enumerate(ev)}
        figs.append(("bracket", {"data": [
            _line([e["factor"] for e in ok], [idx[id(e)] for e in ok], "succeeds",
                  mode="markers"),
            _line([e["factor"] for e in bad], [idx[id(e)] for e in bad], "fails",
                  mode="markers")], "layout": _layout(
                f"{s.name}: least closing energy, bracket {su['factor_bracket']}",
                f"closing-energy factor ({su.get('mode', '')})", "evaluation")}))
    elif kind == "fit" and "curves" in su:
        angles = {c.name: c.quantity == "angle" for c in s.config["measured"]}
        for c in su["curves"]:
            k, u = (180.0 / math.pi, "deg") if angles.get(c["name"]) else (1e3, "mm")
            t = np.asarray(c["t"]) * 1e3
            meas = np.asarray(c["measured"]) * k
            fit = np.asarray(c["fitted"]) * k
            figs.append((f"fit-{c['name']}", {"data": [
                _line(t, meas, "measured", mode="markers", marker={"size": 3}),
                _line(t, fit, "fitted", line={"width": 2}),
                _line(t, fit - meas, "residual (fitted − measured)", mode="markers",
                      marker={"size": 3, "color": "#c33"}, yaxis="y2")],
                "layout": {**_layout(f"{s.name}: {c['name']} ({c['channel']}), RMS "
                                     f"{c['rms'] * k:.3g} {u}", "t [ms] (measurement)",
                                     f"{c['channel']} [{u}]"),
                           "yaxis2": {"title": {"text": f"residual [{u}]"},
                                      "overlaying": "y", "side": "right"}}}))
    elif kind == "reliability-design" and "curve" in su:
        cv = su["curve"]
        x = [r["objective"] for r in cv]
        pos = [r for r in cv if r["p_fail"] > 0]
        data = [_line([r["objective"] for r in pos], [r["p_fail"] for r in pos],
                      "importance sampling", mode="lines+markers"),
                _line([r["objective"] for r in pos], [r["upper"] for r in pos],
                      f"upper bound ({100 * su['confidence']:.0f} %)",
                      line={"dash": "dash"}),
                _line(x, [r["p_form"] for r in cv], "FORM Φ(−β)", line={"dash": "dot"}),
                _line([min(x), max(x)], [su["target"]] * 2, f"target {su['target']:g}",
                      line={"color": "#c33", "width": 1})]
        opt = su["optimum"]
        if opt.get("reached") and opt.get("objective") is not None:
            data.append(_line([opt["objective"]], [opt["p_fail"]], "optimum",
                              mode="markers", marker={"symbol": "star", "size": 14}))
        lay = _layout(f"{s.name}: margin curve at {su['operations']:g} operations",
                      unit(su["objective"]), "P(fail)")
        lay["yaxis"]["type"] = "log"
        figs.append(("margin-curve", {"data": data, "layout": lay}))
    return figs


def _best_design(result: StudyResult) -> tuple[str, dict[str, float]] | None:
    su = result.summary
    if result.study.kind == "reliability-design" and su.get("optimum", {}).get("reached"):
        return "the reliability optimum", {su["design_variable"]: su["optimum"]["design"]}
    if result.study.kind == "optimize" and "optimum" in su:
        return "the optimum", dict(su["optimum"]["inputs"])
    if result.study.kind == "minimum-energy" and "factor_bracket" in su:
        return "the least closing-energy factor that succeeds", {
            "@closing_energy": float(su["factor_bracket"][1])}
    if result.study.kind == "fit" and "parameters" in su:
        return "the fitted parameters", {k: float(p["value"])
                                         for k, p in su["parameters"].items()}
    return None


def study_report_html(result: StudyResult, *, max_rows: int = 500) -> str:
    """The HTML report of a design study's result (see the module doc)."""
    from toggledyn.study_cli import format_result

    s = result.study
    page = _Page(f"toggledyn study report: {s.name}")
    page.h2("Study")
    page.table(["", ""], [["name", s.name], ["kind", s.kind], ["model", str(s.model)],
                          ["operation", s.operation or "(the model's first)"],
                          ["designs", len(result.records)], ["failed", len(result.failed)],
                          ["complete", result.complete],
                          ["elapsed", f"{result.elapsed_s:.1f} s ({result.runner})"]],
               cls="td-kv")
    page.pre("\n".join(format_result(result, max_rows=20)))
    figs = _study_figures(result)
    if figs:
        page.h2({"sweep": "Responses", "sensitivity": "Tornado", "montecarlo": "Distributions",
                 "optimize": "Convergence", "minimum-energy": "Bracket",
                 "fit": "Measured and fitted"}.get(s.kind, "Plots"))
        for stem, fig in figs:
            page.plot(fig, stem, height=int(fig.get("height", 360)))
    page.h2("Designs")
    names = list(s.evaluated_responses)
    header = ["#", *(v.label for v in s.variables), *(
        f"{n} [{s.registry[n][0]}]" if s.registry.get(n, ("", ""))[0] else n for n in names),
        "status"]
    rows = [[r.index, *(v.display(r.inputs[v.path]) for v in s.variables),
             *(r.get(n) for n in names), r.status if r.ok else f"failed: {r.error}"]
            for r in result.records[:max_rows]]
    page.table(header, rows, cls="td-designs")
    if len(result.records) > max_rows:
        page.p(f"… {len(result.records) - max_rows} more designs (toggledyn study --json)")
    best = _best_design(result)
    page.h2("Best design")
    if best is None:
        page.p(f"A {s.kind} study has no single best design; the base design is drawn.")
        mech = s.base_mechanism()
    else:
        what, inputs = best
        page.p(f"{what}: " + ", ".join(f"{k} = {v:.6g}" for k, v in inputs.items()))
        resp = result.summary.get("optimum", {}).get("responses") if s.kind == "optimize" \
            else None
        if resp:
            page.table(["response", "unit", "value"],
                       [[n, s.registry.get(n, ("", ""))[0], v] for n, v in resp.items()])
        from toggledyn.design.execute import apply_design

        mech = apply_design(s.base_mechanism(), inputs, closing_mode=s.closing_mode,
                            relaxation_mode=s.relaxation_mode,
                            closing_springs=s.closing_springs)
    page.raw(_drawing(mech))
    return page.render()


def write_html(text: str, path: str | Path) -> Path:
    """Write the report ``text`` to ``path`` (atomically: the file appears complete)."""
    from toggledyn.fileio import atomic_write

    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(str(p), lambda f: Path(f).write_text(text, encoding="utf-8"))
    return p


# =============================================================================== assets
_CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Helvetica,Arial,sans-serif;margin:0;
color:#222;background:#fff}
header{background:#f3f5f8;padding:12px 24px;border-bottom:1px solid #dde}
header h1{margin:0;font-size:22px}.td-meta{margin:2px 0;color:#667;font-size:12px}
nav ul{display:flex;flex-wrap:wrap;gap:4px 16px;padding:0;margin:6px 0 0;list-style:none}
nav a{font-size:13px}
main{padding:8px 24px 48px;max-width:1200px}
h2{border-bottom:2px solid #cdd;padding-bottom:4px;margin-top:32px}
table{border-collapse:collapse;margin:8px 0;font-size:13px}
th,td{border:1px solid #ccd;padding:3px 8px;text-align:right}
th{background:#eef1f5}td:first-child,th:first-child{text-align:left}
.td-kv td{text-align:left}
td.td-pass{background:#e3f6e3}td.td-fail{background:#fbe0e0;font-weight:600}
.td-verdict{font-size:16px;padding:6px 10px;display:inline-block;border-radius:4px}
.td-verdict.td-pass{background:#e3f6e3}.td-verdict.td-fail{background:#fbe0e0}
pre{background:#f7f7f9;padding:8px;font-size:12px;overflow-x:auto}
.td-plot{width:100%;max-width:1100px;margin:10px 0}
.td-drawing svg{max-width:760px;height:auto}
.td-anim{border:1px solid #dde;padding:8px;max-width:900px}
.td-anim-svg{width:100%;height:440px;background:#fcfcfd}
.td-anim-bars{width:100%;height:150px}
.td-anim-travel{width:100%;height:160px}
.td-counter{font-family:monospace;font-size:12px}.td-slider{width:50%}
"""
