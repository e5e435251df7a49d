"""Latch load: the wrench that holds a locked body.

Reference (statics by hand): a latch body L (mass m_L, CG at the origin) is locked;
a crank (mass m_c) hangs from L's point Q = (a, 0) and is at rest straight down, so
nothing moves.  The latch must carry both weights, Fx = 0 and Fy = (m_L + m_c) g, and
cancel the moment of the crank's pull at Q about L's CG, a·(−m_c g): Mz = a·m_c·g.
Tolerance 1e-9 relative.
"""

from __future__ import annotations

import pytest

import toggledyn as td

G = 9.81


def test_latch_carries_the_weights() -> None:
    mL, mc, a, length = 0.3, 0.2, 0.05, 0.08
    latch = td.Body("latch", mL, 1e-4, points={"Q": (a, 0.0)})
    crank = td.Body("crank", mc, 2e-4, cg=(0.0, -length / 2),
                    points={"Q": (0.0, 0.0)}, pose=(a, 0.0, 0.0))
    mech = td.Mechanism(
        "hanging", (latch, crank),
        (td.Revolute("pinL", "ground.O", "latch.cg"), td.Revolute("Q", "latch.Q", "crank.Q")),
        ground={"O": (0.0, 0.0)}, gravity=(0.0, -G),
        operations=(td.Operation("hold", "Q", 0.0, t_end=1e-3, locked=("latch",)),))
    res = td.simulate(mech, friction="off")
    assert max(abs(res.theta - res.theta[0])) <= 1e-12  # hanging straight down: at rest
    fx, fy, mz = (res[f"latch.latch.{c}"][0] for c in ("fx", "fy", "moment"))
    # the crank pulls down on Q with m_c g; its moment about L's CG is a·(−m_c g);
    # the latch supplies the opposite of the total
    assert abs(fx) <= 1e-9 * (mL + mc) * G
    assert fy == pytest.approx((mL + mc) * G, rel=1e-9)
    assert mz == pytest.approx(-(a * (-mc * G)), rel=1e-9)
