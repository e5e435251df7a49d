"""Drawings of the mechanism, checked by content: the axes hold every point of the
mechanism in the position drawn; the springs' states read the declared preloads at the
start of the first operation; the assembled start agrees with the simulation's first
sample; locked bodies are marked; bad input is named."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import toggledyn as td
from toggledyn.cli import main

matplotlib = pytest.importorskip("matplotlib")

from matplotlib.patches import Circle  # noqa: E402

from toggledyn.report import geometry as geo  # noqa: E402
from toggledyn.report.draw import draw, draw_figure  # noqa: E402


def _texts(ax: object) -> list[str]:
    return [t.get_text() for t in ax.texts]  # type: ignore[attr-defined]


def _inside(ax: object, pts: dict[str, np.ndarray]) -> None:
    x0, x1 = ax.get_xlim()  # type: ignore[attr-defined]
    y0, y1 = ax.get_ylim()  # type: ignore[attr-defined]
    for name, p in pts.items():
        assert x0 < p[0] < x1, f"{name} at {p} outside the axes"
        assert y0 < p[1] < y1, f"{name} at {p} outside the axes"


@pytest.mark.parametrize("name", td.example_names())
def test_every_point_is_inside_the_drawing_at_every_pose(name: str) -> None:
    mech = td.load_model(name)
    fig = draw_figure(mech)
    axes = [a for a in fig.axes if a.get_visible()]
    assert len(axes) == 1 + len(mech.operations)
    _inside(axes[0], geo.all_points(mech, geo.drawing_poses(mech)))
    for ax, op in zip(axes[1:], mech.operations, strict=True):
        _inside(ax, geo.all_points(mech, geo.start_poses(mech, op).poses))
        assert op.name in ax.get_title()
        # one pin per revolute joint
        pins = [p for p in ax.patches if isinstance(p, Circle)]
        assert len(pins) == sum(isinstance(j, td.Revolute) for j in mech.joints)
        for body in op.locked:
            assert any(t.startswith(f"{body} (locked)") for t in _texts(ax))


def test_spring_labels_read_the_declared_preloads_at_the_start() -> None:
    """The breaker's springs are declared by preload at the start of 'close': the drawing
    of that start shows those forces (1050 N closing, 1600 N opening, 1200 N contacts)."""
    mech = td.load_model("vacuum-breaker")
    ax = draw(mech, operation="close")
    texts = _texts(ax)

    def spring(prefix: str) -> str:
        (text,) = [t for t in texts if t.startswith(prefix)]
        return text
    # the deflection shown is the preload over the stiffness (10, 100, 100 kN/m)
    assert spring("closing: ") == "closing: 1050 N tension (δ 105 mm)"
    assert spring("opening: ") == "opening: 1600 N tension (δ 16 mm)"
    # three coincident poles, one label
    assert spring("contact1/2/3: ") == "contact1/2/3: 1200 N compression (δ -12 mm)"
    # the fixed contacts are open by the gap of the model (10 mm less the equilibrium
    # start of the poles on their cages)
    gap = [t for t in texts if t.startswith("fixed1/2/3: gap")]
    assert len(gap) == 1
    value = float(gap[0].split("gap ")[1].split(" mm")[0])
    assert 9.0 < value < 10.0


def test_assembled_start_is_the_simulations_first_sample() -> None:
    mech = td.load_model("fourbar-toggle")
    asm = geo.start_poses(mech)
    res = td.simulate(mech, t_end=1e-4)
    poses = geo.result_poses(mech, res, np.array([0]))
    for b in mech.bodies:
        np.testing.assert_allclose(asm.poses[b.name], poses[b.name][0], atol=1e-9)


def test_pose_moves_the_bodies_and_unknown_bodies_are_named() -> None:
    mech = td.load_model("toggle-clamp")
    pose = dict(geo.drawing_poses(mech))
    x, y, a = pose["handle"]
    pose["handle"] = (x, y, a + math.radians(10))
    ax = draw(mech, pose=pose, labels=False)
    assert ax.get_title().endswith("given pose")
    with pytest.raises(td.ModelError, match=r"unknown bodies lever.*bodies: handle"):
        draw(mech, pose={"lever": (0.0, 0.0, 0.0)})


def test_dimensions_give_the_link_lengths_in_mm() -> None:
    mech = td.load_model("toggle-clamp")
    texts = _texts(draw(mech, dimensions=True, labels=False))
    assert "40.0" in texts  # handle O-B, 40 mm in the model
    assert "100.0" in texts  # rod B-C, 100 mm


def test_draw_command_writes_svg_and_rejects_other_suffixes(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "clamp.svg"
    assert main(["draw", "toggle-clamp", "--dimensions", "-o", str(out)]) == 0
    assert "<svg" in out.read_text(encoding="utf-8")[:2000]
    assert main(["draw", "toggle-clamp", "-o", str(tmp_path / "clamp.txt")]) == 2
    assert "name it .png or .svg or .pdf" in capsys.readouterr().err
    assert main(["draw", "vacuum-breaker", "--operation", "nope"]) == 2
    assert "no operation named 'nope'" in capsys.readouterr().err


def test_mechanism_plot_delegates_to_draw() -> None:
    mech = td.load_model("fourbar-toggle")
    ax = mech.plot(operation="snap")
    assert "start of 'snap'" in ax.get_title()
