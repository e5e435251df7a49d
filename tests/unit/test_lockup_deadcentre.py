"""Lock-ups (the input cannot move on) and dead centres (an output's extreme) against
closed-form four-bar and slider-crank geometry.

Four-bar of the bundled example: ground pivots A = (0, 0), D = (d, 0) with d = 100 mm,
crank AB r = 30 mm, coupler BC l = 90 mm, rocker DC c = 60 mm.  With the rocker angle ψ
(the angle of DC), |AC|² = d² + c² + 2 d c cosψ.  Crank and coupler are collinear when
|AC| = r + l (extended) or |AC| = l − r (folded), so

    ψ_ext  = acos(((r + l)² − d² − c²) / (2 d c)) ≈ 86.18°,
    ψ_fold = acos(((l − r)² − d² − c²) / (2 d c)) ≈ 146.44°.

Driven from the crank these are the rocker's extremes (dead centres, at crank angle
atan2(C_y, C_x) of the intersection C of the circles |AC| = r + l and |DC| = c);
driven from the rocker they are lock-ups: the rocker cannot move beyond them.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

import toggledyn as td

D, R, L, C = 0.100, 0.030, 0.090, 0.060


def rocker_limit(ac: float) -> float:
    """Rocker angle at which |AC| = ac (upper assembly branch, C above the ground line)."""
    return math.acos((ac * ac - D * D - C * C) / (2 * D * C))


PSI_EXT = rocker_limit(R + L)
PSI_FOLD = rocker_limit(L - R)


def toggle_crank_angle(ac: float, extended: bool) -> float:
    """Crank angle at which C lies at distance ``ac`` from A (circle intersection, C_y > 0)."""
    cx = (ac * ac - C * C + D * D) / (2 * D)
    cy = math.sqrt(ac * ac - cx * cx)
    phi = math.atan2(cy, cx)
    return phi if extended else phi - math.pi  # folded: the crank points away from C


@pytest.fixture
def rocker_driven(load_example_dict: Callable[[str], dict[str, Any]]) -> td.Dynamics:
    d = load_example_dict("fourbar-toggle")
    d["operations"] = [{"name": "rock", "coordinate": "D", "theta0": "110 deg"}]
    return td.Dynamics(td.model_from_dict(d))


def test_rocker_driven_lockups_match_closed_form(rocker_driven: td.Dynamics) -> None:
    """Scanning the rocker-driven four-bar over [0, π] records a lock-up in each
    direction.  Reference: ψ_ext (crank and coupler stretched out) and ψ_fold (folded)
    from the law of cosines; tolerance 1e-6 rad, and the lock-up lies on the reachable
    side of the true limit."""
    path = rocker_driven.path
    anchors = path.scan(0.0, math.pi)
    assert set(path.limits) == {-1, +1}
    up, down = path.limits[+1], path.limits[-1]
    print(f"\n[lock-up] up {up.theta:.12f} vs {PSI_FOLD:.12f} (Δ {up.theta - PSI_FOLD:.2e}); "
          f"down {down.theta:.12f} vs {PSI_EXT:.12f} (Δ {down.theta - PSI_EXT:.2e})")
    assert up.direction == +1
    assert down.direction == -1
    assert up.theta == pytest.approx(PSI_FOLD, abs=1e-6)
    assert down.theta == pytest.approx(PSI_EXT, abs=1e-6)
    assert up.theta <= PSI_FOLD + 1e-12
    assert down.theta >= PSI_EXT - 1e-12
    # the anchors cover exactly the reachable range
    thetas = [a.theta for a in anchors]
    assert thetas == sorted(thetas)
    assert thetas[0] == pytest.approx(PSI_EXT, abs=1e-6)
    assert thetas[-1] == pytest.approx(PSI_FOLD, abs=1e-6)


def test_state_beyond_lockup_raises(rocker_driven: td.Dynamics) -> None:
    """After a scan has recorded the lock-ups, asking for a state past one raises
    LockupError (an AssemblyError) naming the operation and carrying the lock-up angle
    (reference ψ_fold / ψ_ext, tolerance 1e-6 rad)."""
    path = rocker_driven.path
    path.scan(0.0, math.pi)
    for beyond in (PSI_FOLD + 0.01, PSI_FOLD + 0.5):
        with pytest.raises(td.LockupError) as exc:
            path.state(beyond)
        assert "operation 'rock'" in str(exc.value)
        assert "lock-up" in str(exc.value)
        assert exc.value.theta == pytest.approx(PSI_FOLD, abs=1e-6)
    with pytest.raises(td.LockupError) as exc:
        path.state(PSI_EXT - 0.01)
    assert exc.value.theta == pytest.approx(PSI_EXT, abs=1e-6)
    assert isinstance(exc.value, td.AssemblyError)
    # inside the range the state still works, and the crank speeds up without bound
    # towards the lock-up (h of the crank angle ~ 1/sqrt(distance))
    h_far = abs(path.state(PSI_FOLD - 1e-2).h[2])
    h_near = abs(path.state(PSI_FOLD - 1e-6).h[2])
    assert h_near > 50 * h_far


def test_lockup_without_prior_scan(load_example_dict: Callable[[str], dict[str, Any]]) -> None:
    """state() beyond the lock-up raises even when nothing was scanned before, and records
    the limit."""
    d = load_example_dict("fourbar-toggle")
    d["operations"] = [{"name": "rock", "coordinate": "D", "theta0": "110 deg"}]
    dyn = td.Dynamics(td.model_from_dict(d))
    with pytest.raises(td.LockupError):
        dyn.path.state(math.radians(160))
    assert dyn.path.limits[+1].theta == pytest.approx(PSI_FOLD, abs=1e-6)


def test_fourbar_toggle_dead_centres_match_closed_form() -> None:
    """Crank-driven example: the rocker angle's extremes are the toggles.  Reference:
    crank angle of the circle intersection (|AC| = r + l → minimum rocker angle ψ_ext;
    |AC| = l − r → maximum ψ_fold); tolerance 1e-8 rad on the crank angle and on the
    rocker angle there."""
    dyn = td.Dynamics(td.load_model("fourbar-toggle"))
    dcs = [d for d in dyn.path.dead_centres(-math.pi, math.pi) if d.output == "body.rocker.angle"]
    assert len(dcs) == 2
    by_kind = {d.kind: d for d in dcs}
    ext, fold = by_kind["minimum"], by_kind["maximum"]
    th_ext = toggle_crank_angle(R + L, extended=True)
    th_fold = toggle_crank_angle(L - R, extended=False)
    print(f"\n[dead centre] extended toggle θ = {math.degrees(ext.theta):.9f}° "
          f"(closed form {math.degrees(th_ext):.9f}°, Δ {ext.theta - th_ext:.2e} rad); "
          f"folded Δ {fold.theta - th_fold:.2e} rad")
    assert ext.theta == pytest.approx(th_ext, abs=1e-8)
    assert ext.value == pytest.approx(PSI_EXT, abs=1e-8)
    assert fold.theta == pytest.approx(th_fold, abs=1e-8)
    assert fold.value == pytest.approx(PSI_FOLD, abs=1e-8)
    # the example's comment: the toggle is near crank angle 29.9°
    assert math.degrees(ext.theta) == pytest.approx(29.9, abs=0.05)
    # at the toggle crank B lies on the line A–C at distance r from A
    ks = dyn.path.state(ext.theta)
    rocker_idx = [b.name for b in dyn.system.free].index("rocker")
    assert abs(ks.h[3 * rocker_idx + 2]) < 1e-9


def test_dead_centres_inside_a_subrange_only() -> None:
    """dead_centres(lo, hi) only reports extremes inside [lo, hi]: the operation's range
    120° → 0° contains the extended toggle only."""
    dyn = td.Dynamics(td.load_model("fourbar-toggle"))
    dcs = dyn.path.dead_centres(0.0, math.radians(120))
    rocker = [d for d in dcs if d.output == "body.rocker.angle"]
    assert len(rocker) == 1
    assert rocker[0].kind == "minimum"
    assert rocker[0].theta == pytest.approx(toggle_crank_angle(R + L, True), abs=1e-8)


def test_slider_crank_toggle_dead_centre_at_zero() -> None:
    """Slider-crank example (handle r = 40 mm, rod l = 100 mm, no offset): the plunger x
    is largest, x = r + l = 140 mm, at handle angle 0 (theory: x' = −r sinθ (1 + r cosθ /
    sqrt(l² − r² sin²θ)) vanishes at θ = 0 only, in (−20°, 60°)).  Tolerance 1e-8 rad on
    θ and 1e-11 m on x."""
    dyn = td.Dynamics(td.load_model("slider-crank-toggle"))
    names = [b.name for b in dyn.system.free]
    ix = 3 * names.index("plunger")
    dcs = dyn.path.dead_centres(math.radians(-20), math.radians(60),
                                channels={"body.plunger.x": (ix, 1.0)})
    assert len(dcs) == 1
    dc = dcs[0]
    print(f"\n[dead centre] plunger x max at θ = {dc.theta:.3e} rad, x = {dc.value:.15f} m")
    assert dc.output == "body.plunger.x"
    assert dc.kind == "maximum"
    assert dc.theta == pytest.approx(0.0, abs=1e-8)
    assert dc.value == pytest.approx(0.140, abs=1e-11)
    # and it really is the maximum over the range
    xs = [dyn.path.state(float(t)).q[ix] for t in np.linspace(math.radians(-20),
                                                                math.radians(60), 41)]
    assert max(xs) <= dc.value + 1e-12


def test_lockup_error_theta_just_past_the_limit_without_scan(
        load_example_dict: Callable[[str], dict[str, Any]]) -> None:
    """Reference ψ_fold; tolerance 1e-6 rad — as for a query far past the limit."""
    d = load_example_dict("fourbar-toggle")
    d["operations"] = [{"name": "rock", "coordinate": "D", "theta0": "110 deg"}]
    dyn = td.Dynamics(td.model_from_dict(d))
    with pytest.raises(td.LockupError) as exc:
        dyn.path.state(PSI_FOLD + 0.01)
    assert exc.value.theta == pytest.approx(PSI_FOLD, abs=1e-6)
    assert +1 in dyn.path.limits


def test_every_reachable_state_near_a_lockup_assembles(rocker_driven: td.Dynamics) -> None:
    """Every θ in [ψ_fold − 1.2e-3, ψ_fold − 1e-4] is reachable (theory: the rocker's range
    ends at ψ_fold), so state(θ) must succeed after a scan, on a 2000-point grid."""
    path = rocker_driven.path
    path.scan(0.0, math.pi)
    failures = []
    for th in np.linspace(PSI_FOLD - 1.2e-3, PSI_FOLD - 1e-4, 2000):
        try:
            path.state(float(th))
        except td.LockupError:
            failures.append(float(th))
    assert failures == []


# A motion driven into a limit position of its coordinate (the rocker's fold) is no
# lock-up: the engine continues on a better-conditioned joint
# (tests/validation/test_singular_positions.py::test_a_fold_of_the_driving_coordinate_is_no_lockup).
