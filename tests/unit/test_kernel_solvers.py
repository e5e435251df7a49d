"""The compiled kernel's inner solvers against slower references in the same kernel.

* The friction loads of one evaluation (a fixed point, stopped once its contraction
  bounds the loads' error by ``1e-3 rtol`` of the largest load) against the same fixed
  point iterated to ``1e-13``, from a cold start, at states along the reference
  breaker's closing.
* The event location's one-condition evaluation (``cond_one``, only the table columns a
  condition reads) against the evaluation of every condition on refreshed tables
  (``cond_all``): the same value, to the bit.
"""

from __future__ import annotations

import numpy as np
import pytest

import toggledyn as td
import toggledyn.dynamics._kernel as kern
from toggledyn.dynamics.engine import tables_for
from toggledyn.dynamics.tabulated import TabulatedOperation


@pytest.fixture(scope="module")
def closing() -> tuple[TabulatedOperation, object, tuple[np.ndarray, ...]]:
    """The breaker's closing tables, its parameters (rtol 1e-5) and a recorded run."""
    mech = td.load_model("vacuum-breaker")
    tab = tables_for(mech, "close", friction="coupled")
    p = tab.start(mech)._replace(rtol=1e-5, atol=1e-8)
    run = tab.run(p, record=2000)
    return tab, p, run.trajectory


def _set_mode(tab: TabulatedOperation, w: object, mode: np.ndarray) -> None:
    """The record's mode row (held flags, directions, approach speeds) into w."""
    n, nc = tab.n, tab.model.nc
    w.held[:] = mode[:n] > 0.5
    w.direction[:] = mode[n:2 * n]
    w.v_in[:nc] = mode[2 * n:2 * n + nc]


def test_friction_loads_are_within_their_tolerance_of_the_fixed_point(closing) -> None:
    tab, p, (_t, ys, _dy, modes, _k) = closing
    m = tab.model
    w = tab.work()
    tight = p._replace(rtol=1e-10)  # the loads' tolerance 1e-3 rtol: 1e-13
    dydt = np.zeros(m.ny)
    free = np.flatnonzero(modes[:, 0] < 0.5)  # the crank assembly (with friction) moves
    assert free.size > 100
    worst = 0.0
    for i in free[:: max(1, free.size // 60)]:
        _set_mode(tab, w, modes[i])
        y = np.ascontiguousarray(ys[i])
        w.Flast[:] = 0.0  # a cold start: the iteration has the whole way to go
        V, st = kern.forces(m, p, w, y, np.bool_(True), np.int64(1), dydt, np.bool_(True))
        assert st == 0
        F = w.F[:m.nj].copy()
        V2, st2 = kern.forces(m, tight, w, y, np.bool_(True), np.int64(1), dydt,
                              np.bool_(True))
        assert st2 == 0
        assert V2 == V
        ref = w.F[:m.nj].copy()
        assert ref.max() > 0.0
        worst = max(worst, float(np.max(np.abs(F - ref)) / (1.0 + ref.max())))
    assert worst <= 1e-3 * p.rtol
    assert worst > 0.0  # the two solves are not the same arithmetic


def test_one_condition_evaluation_equals_the_full_one(closing) -> None:
    tab, p, (_t, ys, _dy, modes, _k) = closing
    m = tab.model
    w = tab.work()
    MI = m.MI
    kinds, idx, asm = [], [], []
    for s in range(m.ns):
        for kind in (kern.C_IMPACT, kern.C_ARM):
            kinds.append(kind), idx.append(s), asm.append(MI[m.rs + s, 0])
    for li in range(m.nl):
        kinds.append(kern.C_LOCKUP), idx.append(li), asm.append(MI[m.rl + li, 0])
    for k in range(m.n):
        kinds.append(kern.C_STALL), idx.append(k), asm.append(k)
    for c in range(m.nc):
        for kind in (kern.C_TOUCH, kern.C_PART):
            kinds.append(kind), idx.append(c), asm.append(-1)
    for i in range(m.nmk):
        kinds.append(kern.C_MARK), idx.append(i), asm.append(-1)
    ckind, cidx, casm = (np.array(a, np.int64) for a in (kinds, idx, asm))
    assert {kern.C_IMPACT, kern.C_ARM, kern.C_STALL, kern.C_TOUCH, kern.C_PART,
            kern.C_MARK} <= set(kinds)
    active = np.ones(ckind.size, np.bool_)
    w.mk_base[:m.nmk] = np.linspace(-1e-3, 1e-3, m.nmk)  # marks from some start
    full = np.zeros(ckind.size)
    for i in range(0, len(ys), 7):
        _set_mode(tab, w, modes[i])
        y = np.ascontiguousarray(ys[i])
        kern.forces(m, p, w, y, np.bool_(False), np.int64(0), w.scratch, np.bool_(False))
        kern.cond_all(m, p, w, y, active, ckind, cidx, casm, full)
        for c in range(ckind.size):
            one = kern.cond_one(m, p, w, y, c, ckind, cidx, casm)
            assert one == full[c], (kinds[c], idx[c], i)
