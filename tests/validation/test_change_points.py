"""Through the change points of a four-bar (issue 12, part 2).

A four-bar of Grashof equality (a + b = c + d) has change points: all four joints in
line, where two assembly branches meet and the constraint Jacobian loses rank.  Driven
through one, the linkage goes on along the branch that keeps its velocities continuous;
the engine must do the same (never jump to the other branch, never create energy) and
report each crossing as an event ``change_point``.

Reference (``benchmarks/linkage_references.py``, numpy/scipy only, nothing from
toggledyn): Lagrange's equation in the crank
angle θ, conservative, solved by quadrature of the energy integral
t(θ) = ∫ dθ / θ'(θ), θ'(θ) = √(2 (E − V(θ)) / I(θ)).  The velocity-continuous branch
is written in a closed form that is smooth through the change points:

* parallelogram (a = c, b = d; change points at θ ≡ 0 and π) and rhombus (all four
  equal; at θ ≡ 0 three branches meet): the coupler keeps its angle, B = A + (b, 0);
* general change point (c − b = a − d; one change point per crank turn, at θ ≡ 0): with
  D = O₄ − A, e = |D| and g the angle between AB and AO₄,
  sin²(g/2) = (c − b + e)(c + b − e) / (4 b e), and c − b + e = e − (d − a) =
  4 a d sin²(θ/2) / (e + d − a), so sin(g/2) = sin(θ/2) √(a d (b + c − e) /
  ((e + d − a) b e)) — the sign of sin(θ/2) carries the branch through θ ≡ 0;
  B = A + (b/e) R(g) D;
* kite (a = d, b = c; at θ ≡ 0 the crank tip meets the rocker pivot): B lies on the
  kite's axis at angle θ/2, |O₂B| = a cos(θ/2) + √(b² − a² sin²(θ/2)).

The velocity coefficients come from the complex-step derivative of B(θ) (exact to
rounding).  A simulated sample (t, θ) is judged by the angle error θ'(θ) · (t(θ) − t).
Expected: θ within 1e-8 rad, energy books closed to 1e-9, the coupler and rocker angles
of the reference's branch, one change-point event per crossing at the reference's time
and coordinate.  Wall times (no run longer than 1 s) are printed by
``benchmarks/change_points.py``, not asserted here.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from benchmark_module import benchmark_module

import toggledyn as td

#: the reference (numpy/scipy only): benchmarks/linkage_references.py, shared with
#: benchmarks/change_points.py
_REF = benchmark_module("linkage_references")
ChangePointFourBar, Quadrature = _REF.ChangePointFourBar, _REF.Quadrature
PARALLELOGRAM, GENERAL, KITE, RHOMBUS = _REF.PARALLELOGRAM, _REF.GENERAL, _REF.KITE, _REF.RHOMBUS


def test_the_reference_is_the_closed_loop_and_regular_at_the_change_point() -> None:
    """The reference's own checks: its B closes the loop (|AB| = b, |O₄B| = c), its
    branch passes the change points smoothly (the coupler's angular coefficient is
    continuous there), and the parallelogram's coupler keeps its angle."""
    for link in (PARALLELOGRAM, GENERAL, KITE, RHOMBUS):
        for th in np.linspace(-1.0, 7.0, 37):
            A, _, B, _ = link.pose(float(th))
            assert abs(math.hypot(*(B - A)) - link.b) < 1e-15
            assert abs(math.hypot(B[0] - link.d, B[1]) - link.c) < 1e-15
        for tc in (0.0, link.change_period):
            w = [link.velocities(tc + s)[1][1] for s in (-1e-6, 1e-6)]
            assert abs(w[1] - w[0]) < 1e-4
    for th in np.linspace(-1.0, 7.0, 37):
        assert abs(math.remainder(PARALLELOGRAM.pose(float(th))[1], 2 * math.pi)) < 1e-14


def _wrapped(x: np.ndarray | float) -> np.ndarray:
    return np.abs(np.remainder(np.asarray(x) + math.pi, 2 * math.pi) - math.pi)


@pytest.mark.parametrize(("link", "coordinate", "th0_deg", "t_end", "n_cp"), [
    (PARALLELOGRAM, "O2", 30.0, 0.05, 4), (GENERAL, "O2", 150.0, 0.06, 2),
    (KITE, "O2", 30.0, 0.035, 2), (GENERAL, "O4", 150.0, 0.06, 2),
    (PARALLELOGRAM, "O4", 30.0, 0.03, 2), (RHOMBUS, "O2", 30.0, 0.03, 3)],
    ids=["parallelogram", "general", "kite", "general-from-rocker", "parallelogram-from-rocker",
         "rhombus"])
def test_driven_through_change_points_on_the_velocity_continuous_branch(
        link: ChangePointFourBar, coordinate: str, th0_deg: float, t_end: float,
        n_cp: int) -> None:
    """Several crank turns through the change points: θ(t) is the reference's, the books
    close, the branch is the velocity-continuous one (the coupler's angle is the
    reference's, not the other branch's), and every crossing is an event at the
    reference's time and change-point angle.  From the rocker (a rocker of the general
    linkage: limit positions too) the engine also switches charts."""
    th0, w0 = math.radians(th0_deg), 300.0
    om0 = w0 if coordinate == "O2" else link.velocities(th0)[1][2] * w0
    mech = td.model_from_dict(link.model(th0_deg, om0, t_end, coordinate=coordinate))
    res = td.simulate(mech, rtol=2e-13, atol=2e-15, friction="off", stops=(),
                      t_out=np.linspace(0.0, t_end, 41))
    assert res.status == "t_end"
    crank = res.channels["body.crank.angle"]
    ref = Quadrature(link, th0, w0)
    err = ref.errors(res.t[1:], crank[1:])
    assert float(np.max(np.abs(err))) < 1e-8
    assert res.closure_residual_rel < 1e-9
    # the branch: coupler and rocker angles are the reference's at the crank angle
    poses = [link.pose(float(x)) for x in crank]
    assert float(np.max(_wrapped(res.channels["body.coupler.angle"]
                                 - [p[1] for p in poses]))) < 1e-9
    rocker = np.array([p[3] for p in poses])
    assert float(np.max(_wrapped(res.channels["body.rocker.angle"] - rocker))) < 1e-9
    own = crank if coordinate == "O2" else rocker
    assert float(np.max(_wrapped(res.theta - own))) < 1e-9
    # an event per crossing, at the change point's time and coordinate
    cps = [e for e in res.events if e.kind == "change_point"]
    period = link.change_period
    expected = np.array([k * period for k in range(math.ceil(th0 / period),
                                                   math.floor(crank[-1] / period) + 1)])
    assert len(cps) == len(expected) >= n_cp
    t_ref = ref.times(expected)
    for e, tc, te in zip(cps, expected, t_ref, strict=True):
        p = link.pose(float(tc))
        assert _wrapped(e.theta - (tc if coordinate == "O2" else p[3])) < 1e-9
        assert abs(e.t - te) * ref.omega(float(tc)) < 1e-8
        assert set(e.data["joints"]) == {"O2", "A", "B", "O4"}
    assert res.settings["change_points"] == len(cps)
    if coordinate == "O4" and link is GENERAL:
        assert sum(e.kind == "switch" for e in res.events) >= 4


def test_a_change_point_needing_an_impulse_is_an_error_naming_the_joint(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """Fault injection: the branch found past the change point is declared not to
    continue the velocities (as if only the other branch assembled there) — the run
    must end just short of it with an error naming the change point and a joint,
    neither jumping to a branch nor creeping into the change point."""
    from toggledyn.dynamics.guards import Limits
    from toggledyn.kinematics.path import Path

    monkeypatch.setattr(Path, "_continues", lambda self, near, far: (False, 1.0))
    mech = td.model_from_dict(PARALLELOGRAM.model(150.0, 300.0, 0.01))
    with pytest.raises(td.BranchChangeError,
                       match=r"change point at θ = 3\.14159.*joint '(O2|A|B|O4)'") as info:
        td.simulate(mech, friction="off", stops=(), limits=Limits(max_wall_s=20.0))
    assert "impulse" in str(info.value)
    assert info.value.joint in {"O2", "A", "B", "O4"}
    assert info.value.theta is not None
    assert abs(info.value.theta - math.pi) < 1e-3


def test_isosceles_slider_crank_through_its_change_points() -> None:
    """A slider-crank with rod = crank (r = l = 20 mm) has a change point wherever the
    slider reaches the crank pivot (θ = 90° + k·180°): there the folded branch (slider
    held at the pivot, the rod turning with the crank) meets the working one.  The
    velocity-continuous branch is the working one in closed form — slider at
    x = 2 r cos θ, rod angle −θ — through every crossing, with an event at each and
    the books closed (no energy created)."""
    r = 0.02
    isosceles = _REF.SliderCrank(masses=(0.003, 0.002, 0.005), inertias=(2.5e-8, 1.5e-7, 1e-8),
                                 k=100.0, L0=0.03, W=(-0.05, 0.0), r=r, l=r, c1=0.01, c2=0.01)
    mech = td.model_from_dict(isosceles.model(30.0, 600.0, 0.012,
                                              name="isosceles-slider-crank"))
    res = td.simulate(mech, rtol=1e-11, atol=1e-13, friction="off", stops=(),
                      t_out=np.linspace(0.0, 0.012, 41))
    assert res.status == "t_end"
    crank = res.theta
    np.testing.assert_allclose(res.channels["body.slider.x"], 2 * r * np.cos(crank), rtol=0,
                               atol=1e-13)
    np.testing.assert_allclose(res.channels["body.rod.angle"], -crank, rtol=0, atol=1e-12)
    assert res.closure_residual_rel < 1e-9
    cps = [e for e in res.events if e.kind == "change_point"]
    expected = [0.5 * math.pi + k * math.pi for k in range(3) if 0.5 * math.pi + k * math.pi
                < crank[-1]]
    assert len(cps) == len(expected) >= 2
    for e, tc in zip(cps, expected, strict=True):
        assert abs(e.theta - tc) < 1e-9
        assert "guide" in e.data["joints"]


def test_joint_friction_locks_the_rigid_linkage_at_a_change_point() -> None:
    """With Coulomb friction in the pins the reactions at a change point grow as
    1/distance and the friction loss ∫ dθ/|θ − θc| diverges: the rigid model cannot
    cross.  The run must end ``stalled`` just short of the change point (within its
    0.6° window), with the books closed — not hang, not jump."""
    d = PARALLELOGRAM.model(150.0, 300.0, 0.01)
    for j in d["joints"].values():
        j["mu"], j["pin_radius"] = 0.1, 0.001
    res = td.simulate(td.model_from_dict(d), friction="coupled", stops=())
    assert res.status == "stalled"
    ev = [e for e in res.events if e.kind == "stalled"]
    assert len(ev) == 1
    assert 0.0 < math.pi - ev[0].theta < math.radians(1.0)
    assert set(ev[0].data["joints"]) == {"O2", "A", "B", "O4"}
    assert res.channels["energy.friction"][-1] > 0
    assert res.closure_residual_rel < 1e-9
