"""Breaker plots from plain data (toggledyn.report.breaker_plots): what the figures show.

The checks read the drawn artists back: event markers are ``axvline`` lines at the event
times in ms, curves are in mm (travel) and m/s (speed), the energy stack's bands are the
cumulative sums of the terms, the Sankey arrows' widths measured on the patch outline
are proportional to the energies, the labels print the energies and percentages given,
labels never overlap, and saved files are PNGs.
"""

from __future__ import annotations

import itertools
import re
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

matplotlib = pytest.importorskip("matplotlib")
matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.text import Text  # noqa: E402

from toggledyn.report import breaker_plots as bp  # noqa: E402

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
LABEL = re.compile(r"^(?P<name>.*)\n(?P<J>-?[0-9.]+(?:e[-+]?\d+)?) J "
                   r"\((?P<pct>-?[0-9.]+(?:e[-+]?\d+)?) %\)$", re.S)


@pytest.fixture(autouse=True)
def _close_figures() -> Iterator[None]:
    yield
    plt.close("all")


def _t() -> np.ndarray:
    return np.linspace(0.0, 0.040, 81)  # s


def _travel() -> dict[str, np.ndarray]:
    t = _t()
    return {"pole A": 0.012 * np.clip(t / 0.030, 0, 1) ** 2,
            "pole B": 0.011 * np.clip(t / 0.031, 0, 1) ** 2}  # m


# close events (touch, bounce and separation within 0.3 ms) must not overlap their labels
EVENTS = [(0.0300, "touch"), (0.0301, "bounce"), (0.0303, "separation"),
          (0.0310, "latched"), (0.0050, "start"), (0.0400, "end of run")]


def _text_boxes(fig: Any, texts: list[Text]) -> list[Any]:
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    return [Text.get_window_extent(t, renderer) for t in texts]  # the text only


def _assert_disjoint(boxes: list[Any], names: list[str]) -> None:
    for (a, na), (b, nb) in itertools.combinations(zip(boxes, names, strict=True), 2):
        w = min(a.x1, b.x1) - max(a.x0, b.x0)
        h = min(a.y1, b.y1) - max(a.y0, b.y0)
        assert w <= 0 or h <= 0, f"labels {na!r} and {nb!r} overlap"


def _event_lines(ax: Any) -> dict[str, Any]:
    return {ln.get_label().removeprefix("_event:"): ln for ln in ax.lines
            if ln.get_label().startswith("_event:")}


# ---------------------------------------------------------------------------- travel, speed


def test_travel_curves_in_mm_against_ms_and_events_as_axvlines() -> None:
    t, tr = _t(), _travel()
    fig = bp.plot_travel(t, tr, EVENTS, title="closing")
    (ax,) = fig.axes
    curves = {ln.get_label(): ln for ln in ax.lines}
    for name, y in tr.items():
        np.testing.assert_allclose(curves[name].get_xdata(), t * 1e3)
        np.testing.assert_allclose(curves[name].get_ydata(), y * 1e3)
    lines = _event_lines(ax)
    assert set(lines) == {label for _, label in EVENTS}
    for t_ev, label in EVENTS:
        ln = lines[label]
        np.testing.assert_allclose(ln.get_xdata(), [t_ev * 1e3, t_ev * 1e3])
        np.testing.assert_allclose(ln.get_ydata(), [0.0, 1.0])  # full height: an axvline
        assert ln.get_linestyle() == "--"
    assert "ms" in ax.get_xlabel()
    assert "mm" in ax.get_ylabel()
    assert ax.get_title() == "closing"


def test_travel_event_labels_at_their_lines_and_not_overlapping() -> None:
    fig = bp.plot_travel(_t(), _travel(), EVENTS)
    (ax,) = fig.axes
    anns = [a for a in ax.texts if a.get_text() in {label for _, label in EVENTS}]
    assert sorted(a.get_text() for a in anns) == sorted(label for _, label in EVENTS)
    for a in anns:
        t_ev = {label: t for t, label in EVENTS}[a.get_text()]
        assert a.xy[0] == pytest.approx(t_ev * 1e3)
    boxes = _text_boxes(fig, anns)
    _assert_disjoint(boxes, [a.get_text() for a in anns])
    # every label inside the axes, above the curves' top (the y range made room)
    frame = ax.get_window_extent()
    top_data = ax.transData.transform((0.0, 12.0))[1]  # 12 mm: the highest curve
    for b, a in zip(boxes, anns, strict=True):
        assert frame.x0 - 1 <= b.x0, a.get_text()
        assert b.x1 <= frame.x1 + 1, a.get_text()
        assert b.y0 >= top_data - 1, a.get_text()


def test_travel_measured_overlay_is_dashed_in_mm() -> None:
    t, tr = _t(), _travel()
    tm, ym = t[::4] + 1e-4, tr["pole A"][::4] * 1.03
    fig = bp.plot_travel(t, tr, [], measured=(tm, ym))
    (ln,) = [ln for ln in fig.axes[0].lines if ln.get_label() == "measured"]
    assert ln.get_linestyle() == "--"
    np.testing.assert_allclose(ln.get_xdata(), tm * 1e3)
    np.testing.assert_allclose(ln.get_ydata(), ym * 1e3)


def test_speed_in_m_per_s_with_events() -> None:
    t = _t()
    v = {name: np.gradient(y, t) for name, y in _travel().items()}
    fig = bp.plot_speed(t, v, EVENTS[:2])
    (ax,) = fig.axes
    curves = {ln.get_label(): ln for ln in ax.lines}
    for name, y in v.items():
        np.testing.assert_allclose(curves[name].get_ydata(), y)  # m/s unchanged
    assert "m/s" in ax.get_ylabel()
    lines = _event_lines(ax)
    np.testing.assert_allclose(lines["bounce"].get_xdata(), [30.1, 30.1])


def test_series_length_mismatch_is_rejected() -> None:
    with pytest.raises(ValueError, match="pole A"):
        bp.plot_travel(_t(), {"pole A": np.zeros(3)}, [])


# ---------------------------------------------------------------------------- energy stack


def _terms() -> dict[str, np.ndarray]:
    t = _t()
    return {"kinetic": 2.0 * np.sin(np.pi * t / 0.04) ** 2,
            "opening springs": 10.0 * t / 0.04,
            "contact springs": 3.0 * np.clip((t - 0.03) / 0.01, 0, 1),
            "friction J1": 0.5 * t / 0.04,
            "impact": 0.7 * (t > 0.03)}


def _band_tops(coll: Any, x: np.ndarray) -> np.ndarray:
    v = np.concatenate([p.vertices for p in coll.get_paths()])
    return np.array([v[np.isclose(v[:, 0], xi), 1].max() for xi in x])


def test_stack_top_is_sum_of_terms_and_released_is_a_line() -> None:
    t, terms = _t(), _terms()
    released = sum(terms.values()) * 1.02
    fig = bp.plot_energy_stack(t, terms, released)
    (ax,) = [a for a in fig.axes if a.collections]
    bands = ax.collections
    assert [c.get_label() for c in bands] == list(terms)
    cum = np.cumsum(list(terms.values()), axis=0)
    for i, coll in enumerate(bands):
        np.testing.assert_allclose(_band_tops(coll, t * 1e3), cum[i], atol=1e-12)
    np.testing.assert_allclose(_band_tops(bands[-1], t * 1e3), sum(terms.values()))
    (line,) = [ln for ln in ax.lines if "released" in ln.get_label()]
    np.testing.assert_allclose(line.get_ydata(), released)
    assert "J" in ax.get_ylabel()


def test_stack_rejects_negative_term_by_name() -> None:
    terms = _terms()
    terms["friction J1"] = terms["friction J1"] - 1e-3  # -1 mJ at t = 0
    with pytest.raises(ValueError, match=r"'friction J1'.*negative"):
        bp.plot_energy_stack(_t(), terms)


def test_stack_clips_round_off_negatives() -> None:
    terms = _terms()
    scale = max(float(np.max(np.abs(y))) for y in terms.values())
    terms["impact"] = terms["impact"] - 0.5e-9 * scale * (terms["impact"] == 0)
    fig = bp.plot_energy_stack(_t(), terms)
    ax = fig.axes[0]
    tops = _band_tops(ax.collections[-1], _t() * 1e3)
    assert np.all(tops >= 0.0)
    terms["impact"] = terms["impact"] - 2e-9 * scale
    with pytest.raises(ValueError, match="'impact'"):
        bp.plot_energy_stack(_t(), terms)


# ---------------------------------------------------------------------------- Sankey

BOOKS = {"opening springs E2": 10.0, "contact springs E3": 3.0, "kinetic at end": 0.3,
         "friction E5": 1.5, "impact E6": 0.7, "damping": 0.05, "friction J3": 0.02,
         "margin E7": 4.0}
E1 = 20.0  # 0.43 J of it is not in BOOKS


def _sankey_labels(fig: Any) -> dict[str, tuple[Any, float, float]]:
    out = {}
    for a in fig.axes[0].texts:
        m = LABEL.match(a.get_text())
        assert m, f"unexpected label {a.get_text()!r}"
        out[m["name"]] = (a, float(m["J"]), float(m["pct"]))
    return out


def _width_at_tip(vertices: np.ndarray, tip: tuple[float, float], is_input: bool) -> float:
    """Width of the arrow whose tip (dip, for an input) is ``tip``, from the outline:
    an output's base corners are two vertices either side of its tip, an input's one."""
    (k,) = np.flatnonzero(np.all(np.isclose(vertices, tip, rtol=0, atol=1e-12), axis=1))
    d = 1 if is_input else 2
    return float(np.hypot(*(vertices[k + d] - vertices[k - d])))


def test_sankey_labels_print_the_energies_grouped_and_unaccounted() -> None:
    fig = bp.plot_sankey("closing spring E1", E1, BOOKS, title="books")
    labels = _sankey_labels(fig)
    big = {k: v for k, v in BOOKS.items() if v >= 0.005 * E1}
    other = [k for k in labels if k.startswith("other")]
    assert set(labels) == {"closing spring E1", *big, "unaccounted", *other}
    assert len(other) == 1
    for name, J in [*big.items(), ("closing spring E1", E1), ("unaccounted", 0.43),
                    (other[0], 0.07)]:
        _, shown, pct = labels[name]
        assert shown == pytest.approx(J, rel=1e-3), name
        assert pct == pytest.approx(100 * J / E1, rel=2e-3), name
    # the outputs drawn add up to the input: nothing hidden
    assert sum(v[1] for k, v in labels.items() if k != "closing spring E1") == \
        pytest.approx(E1, rel=1e-3)
    # the grouped flows are named under the diagram
    notes = " ".join(t.get_text() for t in fig.texts)
    assert "damping" in notes
    assert "friction J3" in notes


def test_sankey_arrow_widths_are_proportional_to_energy() -> None:
    flows = {**BOOKS, "margin E7": -0.5}  # a negative flow: an extra input
    fig = bp.plot_sankey("closing spring E1", E1, flows)
    (patch,) = fig.axes[0].patches
    verts = patch.get_path().vertices
    labels = _sankey_labels(fig)
    exact = {**flows, "closing spring E1": E1}
    exact["unaccounted"] = E1 - sum(flows.values())
    exact[next(k for k in labels if k.startswith("other"))] = 0.07
    ratios = {}
    for name, (ann, _, _) in labels.items():
        is_input = ann.get_horizontalalignment() == "right"
        assert is_input == (name in ("closing spring E1", "margin E7")), name
        ratios[name] = _width_at_tip(verts, ann.xy, is_input) / abs(exact[name])
    total_in = E1 + 0.5
    for name, r in ratios.items():
        assert r == pytest.approx(1.0 / total_in, rel=1e-9), name


def test_sankey_residual_threshold_and_sign() -> None:
    def names(fl: dict[str, float]) -> dict[str, float]:
        return {k: v[1] for k, v in _sankey_labels(bp.plot_sankey("E1", 1.0, fl)).items()}

    assert "unaccounted" not in names({"E2": 0.6, "E3": 0.4 - 5e-7})
    assert names({"E2": 0.6, "E3": 0.4 - 3e-6})["unaccounted"] == pytest.approx(3e-6)
    over = names({"E2": 0.7, "E3": 0.4})  # the flows exceed the input: shown as an input
    assert over["unaccounted"] == pytest.approx(-0.1)


def test_sankey_labels_do_not_overlap() -> None:
    many = {f"joint {i} friction": 0.006 * E1 for i in range(12)} | BOOKS
    fig = bp.plot_sankey("closing spring E1", E1, many)
    anns = list(fig.axes[0].texts)
    _assert_disjoint(_text_boxes(fig, anns), [a.get_text() for a in anns])


def test_sankey_rejects_bad_input() -> None:
    with pytest.raises(ValueError, match="source_J"):
        bp.plot_sankey("E1", 0.0, {"E2": 1.0})
    with pytest.raises(ValueError, match="'E2'"):
        bp.plot_sankey("E1", 1.0, {"E2": float("nan")})


# ---------------------------------------------------------------------------- saving


def test_save_figure_writes_png_and_closes(tmp_path: Path) -> None:
    figs = [bp.plot_travel(_t(), _travel(), EVENTS),
            bp.plot_speed(_t(), _travel(), EVENTS),
            bp.plot_energy_stack(_t(), _terms()),
            bp.plot_sankey("E1", E1, BOOKS)]
    for i, fig in enumerate(figs):
        target = tmp_path / "new" / "dir" / f"fig{i}.png"
        out = bp.save_figure(fig, target)
        assert out == target
        data = target.read_bytes()
        assert data[:8] == PNG_SIGNATURE
        assert len(data) > 1000
        # outside pyplot (the user's backend untouched): nothing left open in pyplot
        assert getattr(fig, "number", None) is None or not plt.fignum_exists(fig.number)
    assert sorted(p.name for p in (tmp_path / "new" / "dir").iterdir()) == \
        [f"fig{i}.png" for i in range(4)]  # no temporary files left
