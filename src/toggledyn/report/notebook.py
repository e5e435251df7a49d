"""Jupyter displays: a short summary table and a figure for mechanisms and results.

``Mechanism._repr_html_`` and ``SimulationResult._repr_html_`` call these.  The figure is
inlined (SVG drawing of a mechanism, PNG motion plot of a result) when matplotlib is
installed; without it the table alone is shown.  Every user string is HTML-escaped.
"""

from __future__ import annotations

import base64
import io
import math
from html import escape
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from toggledyn.model.elements import Mechanism
    from toggledyn.result import SimulationResult

_STYLE = ("border-collapse:collapse;font-size:12px;margin:2px 0;"
          "font-family:system-ui,sans-serif")


def _table(rows: list[tuple[str, str]], caption: str) -> str:
    cells = "".join(f"<tr><th style='text-align:left;padding:1px 8px 1px 0'>{escape(k)}</th>"
                    f"<td style='padding:1px 0'>{escape(v)}</td></tr>" for k, v in rows)
    return (f"<table style='{_STYLE}'><caption style='text-align:left;font-weight:bold'>"
            f"{escape(caption)}</caption>{cells}</table>")


def _figure(make: Any, fmt: str) -> str:
    """An inline ``<img>`` (PNG) or ``<svg>`` of the figure ``make()`` returns, or "" when
    matplotlib is missing or the figure cannot be made."""
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        return "<p><i>(install matplotlib for the figure)</i></p>"
    try:
        fig = make()
        buf = io.BytesIO()
        fig.savefig(buf, format=fmt, dpi=72)
    except Exception as exc:  # a display must not raise: say why the figure is missing
        return f"<p><i>(no figure: {escape(str(exc))})</i></p>"
    if fmt == "svg":
        svg = buf.getvalue().decode("utf-8")
        return svg[svg.find("<svg"):]
    data = base64.b64encode(buf.getvalue()).decode("ascii")
    return f"<img src='data:image/png;base64,{data}' style='max-width:640px'/>"


def mechanism_html(mech: Mechanism) -> str:
    """Summary table (bodies, joints, elements, operations) and the drawing (PNG)."""
    ops = "; ".join(f"{o.name} (coordinate {o.coordinate}"
                    + (f", locked {', '.join(o.locked)}" if o.locked else "") + ")"
                    for o in mech.operations) or "none"
    rows = [("bodies", ", ".join(b.name for b in mech.bodies)),
            ("joints", f"{len(mech.joints)}: " + ", ".join(j.name for j in mech.joints)),
            ("force elements", ", ".join(f.name for f in mech.forces) or "none"),
            ("contacts", ", ".join(c.name for c in mech.contacts) or "none"),
            ("hard stops", ", ".join(h.name for h in mech.hard_stops) or "none"),
            ("operations", ops)]
    if mech.breaker is not None:
        rows.append(("breaker poles", ", ".join(p.name for p in mech.breaker.poles)))
    if mech.description:
        rows.insert(0, ("description", mech.description))

    def make() -> Any:
        from toggledyn.report.draw import draw

        ax = draw(mech, labels=True)
        ax.figure.set_size_inches(6.0, 5.0)
        return ax.figure
    return ("<div>" + _table(rows, f"Mechanism {mech.name}") + _figure(make, "png")
            + "</div>")


def result_html(res: SimulationResult) -> str:
    """Summary table (status, times, energies, events) and the motion plot (PNG)."""
    import numpy as np

    u = res.coordinate_unit

    def th(v: float) -> str:
        return f"{math.degrees(v):.4f} deg" if u == "rad" else f"{v * 1e3:.4f} mm"
    T = res.channels.get("energy.kinetic")
    rows = [("status", f"{res.status} — {res.message}"),
            ("t_end", f"{res.t_end * 1e3:.4f} ms ({len(res.t)} samples)"),
            ("θ", f"{th(float(res.theta[0]))} → {th(float(res.theta[-1]))}")]
    if T is not None:
        rows.append(("kinetic energy", f"max {float(np.max(T)):.5g} J, end {float(T[-1]):.5g} J"))
    if "energy.potential" in res.channels:
        rows.append(("energy released", f"{res.energy_released:.5g} J"))
    if "energy.friction" in res.channels:
        rows.append(("friction loss", f"{float(res.channels['energy.friction'][-1]):.5g} J"))
    if "energy.impact" in res.channels:
        rows.append(("impact loss", f"{float(res.channels['energy.impact'][-1]):.5g} J "
                     f"({len(res.impacts)} impacts)"))
    if "energy.closure" in res.channels:
        rows.append(("energy books", f"residual {res.closure_residual_rel:.2e} (relative)"))
    evs = [e for e in res.events if e.kind != "impact"][:8]
    if evs:
        rows.append(("events", "; ".join(f"{e.kind} {e.name} at {e.t * 1e3:.3f} ms"
                                          for e in evs)
                     + (" …" if len(res.events) > len(evs) + len(res.impacts) else "")))
    rows.append(("channels", f"{len(res.channels)} (res['NAME'], res.to_dataframe())"))

    def make() -> Any:
        from toggledyn.report.plots import plot_motion

        fig = plot_motion(res)
        fig.set_size_inches(6.0, 4.2)
        return fig
    return ("<div>" + _table(rows, f"{res.model} — {res.operation}") + _figure(make, "png")
            + "</div>")
