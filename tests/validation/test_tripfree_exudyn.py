"""A trip-free case against Exudyn: the reference breaker's main linkage with the trip
latch released in the middle of the closing stroke (crank at 45°, turning at −40 rad/s),
two degrees of freedom, frictionless, up to the first impact.

Exudyn integrates the constrained body equations (index-2 trapezoidal rule, its own
mass matrix, constraints and force laws; the converter only hands it the start
configuration, the start velocities H θ'₀ and the spring free lengths); toggledyn
integrates the two independent coordinates with its mass matrix from the velocity-map
columns.  Tolerance: every body angle within 1e-5 rad (issue 16).
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import toggledyn.examples as examples
from toggledyn.dynamics.coupled import CoupledOperation, CoupledSettings, simulate_coupled
from toggledyn.dynamics.tripfree import trip_operation
from toggledyn.model.loader import load_model

pytest.importorskip("exudyn")

LINKAGE = ("crank", "link2", "link6", "link3", "latch", "shaft")


def _linkage():  # type: ignore[no-untyped-def]
    """The reference breaker without its poles (their springs, contacts, guides)."""
    m = load_model(Path(examples.__file__).parent / "vacuum-breaker.toml")
    bodies = tuple(b for b in m.bodies if b.name in LINKAGE)
    joints = tuple(j for j in m.joints if not j.name.startswith("guide"))
    forces = tuple(f for f in m.forces if not f.name.startswith("contact"))
    return replace(m, bodies=bodies, joints=joints, forces=forces, contacts=(), breaker=None,
                   operations=())


def test_trip_free_linkage_matches_exudyn() -> None:
    from toggledyn.validate.exudyn_model import ExudynSettings, build

    full = load_model(Path(examples.__file__).parent / "vacuum-breaker.toml")
    op2, released, _further = trip_operation(full, full.operation("close"))
    assert released == ("latch",)
    mech = _linkage()
    op = replace(op2, theta0=math.radians(45.0), omega0=-40.0, assemblies=(), t_end=0.01,
                 output="body.shaft.angle")
    mech = replace(mech, operations=(op,))
    co = CoupledOperation(mech, op, friction="off", free_lengths=CoupledOperation(
        full, "close", friction="off").free_lengths)
    assert co.multi == [True]
    t_out = tuple(np.linspace(0.0, 0.004, 41))
    r = simulate_coupled(mech, op, compiled=co, friction="off",
                         settings=CoupledSettings(rtol=1e-11, atol=1e-13, t_out=t_out))
    first = min((e.t for e in r.events if e.kind == "impact"), default=math.inf)
    keep = r.t <= first
    assert r.t[keep][-1] >= 0.002  # at least 2 ms of two-DOF motion compared
    x = build(mech, op, settings=ExudynSettings(step=1e-6), dynamics=co.dyn[0]).run(
        float(r.t[keep][-1]))
    worst = 0.0
    for b in LINKAGE:
        ours = r.channels[f"body.{b}.angle"][keep]
        theirs = np.interp(r.t[keep], x.t, x[f"body.{b}.angle"])
        worst = max(worst, float(np.max(np.abs(ours - theirs))))
    lat = r.channels["assembly.latch_pivot.theta"][keep]
    print(f"trip-free linkage vs Exudyn {x.engine_version}: largest body-angle difference "
          f"{worst:.2e} rad over {r.t[keep][-1] * 1e3:.2f} ms (latch swings "
          f"{np.ptp(lat):.3f} rad)")
    assert np.ptp(lat) > 0.01  # the latch really moves: two degrees of freedom
    assert worst <= 1e-5
