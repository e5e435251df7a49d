"""Compiled kernel of the tabulated coupled engine (:mod:`toggledyn.dynamics.tabulated`).

Everything here is plain numbers and arrays, compiled by numba: the coupled equations
of motion of the assemblies from their tabulated kinematic coefficients (cubic splines
in each assembly's coordinate), the force laws of springs, dampers, torsion springs and
compliant contacts, Coulomb joint friction from the tabulated reaction maps, and an
adaptive Dormand–Prince 5(4) integrator with event location (impacts, latches, rest on a
stop and release, friction stall and stick, contact touch and separation, travel marks,
lock-up, stop conditions).  The physics and the event rules are those of
:mod:`toggledyn.dynamics.coupled`; this module only makes them fast.

Units: SI throughout (m, rad, s, N, N·m, J).
"""

from __future__ import annotations

import math
import os
import pickle
from collections import namedtuple

import numpy as np
from numba import njit

#: the compiled model shared by every design (geometry, tables, topology)
#: (counts; first rows of each block in MI/MF; MI int table, MF float table, spline
#: coefficients).  Blocks and their columns: see :data:`BLOCKS`.
Model = namedtuple("Model", [
    "n", "nc", "nj", "ny", "ne", "nr", "ns", "nl", "nmk", "nch", "np_", "nlq", "nls",
    "ra", "rp", "re", "rr", "rc", "rs", "rj", "rl", "rk", "rh", "rq",
    "MI", "MF", "coef",
])

#: row block → (int columns, float columns) of :class:`Model`'s tables (one model array
#: per field would cost a reference-count update per field on every call)
BLOCKS = {
    "ra": (("tab_off", "tab_nint", "tab_ncol", "ncol_rhs", "col_I", "col_C", "col_Vg",
            "col_Mg", "nlam", "lam_off", "col_Lg", "col_La", "col_Lw", "fric", "ncol_nofric",
            "j_first", "j_end", "col_kin", "nbody", "tab_periodic"),
           ("tab_lo", "tab_h")),
    "rp": (("p_asm", "p_col", "p_lam"), ("p_fix_x", "p_fix_y")),
    "re": (("e_kind", "e_mode", "e_pa", "e_pb"), ()),
    "rr": (("r_kind", "r_asm", "r_col", "r_lam"), ("r_const",)),
    "rc": (("c_pa", "c_pb", "c_hasaxis"), ("c_axis_x", "c_axis_y")),
    "rs": (("s_asm", "s_col"), ()),
    "rj": (("j_asm", "j_col", "j_row", "j_kind", "j_G"), ()),
    "rl": (("l_asm", "l_dir"), ("l_theta",)),
    "rk": (("ch_asm", "ch_col"), ()),
    # travel marks (level from the start value) and stop conditions (absolute level,
    # mk_abs 1; mk_term 1: a terminal one ends the run with status ST_STOP)
    "rh": (("mk_ch", "mk_dir", "mk_abs", "mk_term"), ("mk_level",)),
    # the latch load of each locked body (slot) of the first assembly: its weight
    # (kind 2, force in the float columns), the net applied force at each of its points
    # (kind 0, the point; the CG in columns ax, ay), each joint's force on it (kind 1,
    # the joint, sign; its arm from the CG in ax, ay) and each joint element's torque on
    # it (kind 3, the element, sign): see :func:`latch_wrench`
    "rq": (("lq_slot", "lq_kind", "lq_index", "lq_sign"),
           ("lq_fx", "lq_fy", "lq_ax", "lq_ay")),
}

#: the parameters of one design (force laws, friction, stops, start, settings)
Params = namedtuple("Params", [
    "e_par", "r_par", "c_par", "j_par", "s_par", "theta0", "omega0", "tf",
    "rtol", "atol", "max_events", "max_steps", "h_fixed", "lagged",
])

# event kinds recorded by the kernel
EV_IMPACT, EV_LATCHED, EV_REST, EV_RELEASE, EV_STALL, EV_STUCK = 0, 1, 2, 3, 4, 5
EV_TOUCH, EV_SEPARATION, EV_MARK, EV_LOCKUP, EV_TEND, EV_BREAKAWAY = 6, 7, 8, 9, 10, 11
EV_STALLED = 12
# run status
ST_TEND, ST_REST, ST_LOCKUP, ST_STUCK, ST_STALLED, ST_MAXEV = 0, 1, 2, 3, 4, 5
ST_RANGE, ST_SELFLOCK, ST_START, ST_MAXSTEP, ST_FAILED, ST_WALL = 6, 7, 8, 9, 10, 11
ST_STOP = 12
# condition kinds
C_IMPACT, C_ARM, C_LOCKUP, C_STALL, C_TOUCH, C_PART, C_MARK, C_RELEASE = 0, 1, 2, 3, 4, 5, 6, 7

MAX_EV = 512

#: the functions that allocate nothing are compiled without numba's reference counting
#: (``_nrt=False``): each call of a compiled function otherwise increments and later
#: decrements (atomically) the count of every array in the Model / Params / Work tuples it
#: is handed, about a quarter of the integrator's time.  Their arrays are owned by the
#: caller for the whole call, so nothing can be freed under them.
_REFCOUNT = False

#: The thin wrappers of :func:`forces` (``moment_nofric``, ``stick_check``, ``refresh``,
#: ``_track_loads``) are inlined into their callers (``inline="always"``).  numba gives
#: every compiled function a library of its own, into which the machine code of every
#: function it calls is linked, optimized and generated again; as separate functions these
#: four added four more copies of ``forces`` to compile, about a fifth of the first
#: compile (cold start 70.0 → 55.9 s and 66.6 → 59.0 s of CPU, loaded machine; the
#: trajectories are bit-identical).  Inlining the larger ``_dp_step`` and ``cond_all``
#: too made it slower (81 s): their bodies then are compiled once per call site.  For the
#: same reason the starting step (``_first_step``) is inlined and the one-condition
#: evaluation of the event location (``cond_one``) calls no ``forces`` (as separate
#: functions calling it they took the cold start from 46 to 50 s; so, 42 s against 42 s).


def needs_compile() -> bool:
    """Whether the integrator's machine code for this processor is neither loaded in
    this process nor in numba's on-disk cache: the next kernel call compiles it (about
    30–60 s, once per install; a cache built on another processor, by another numba or
    for another source does not count).  False when the cache cannot be inspected."""
    if simulate.signatures:
        return False
    cache = getattr(simulate, "_cache", None)
    cfile = getattr(cache, "_cache_file", None)
    index = getattr(cfile, "_index_path", None)
    if index is None:
        return False
    if not os.path.exists(index):
        return True
    try:  # numba's index: {(signature, processor, code hashes): data file}
        magic = simulate.targetctx.codegen().magic_tuple()
        return not any(key[1] == magic for key in cfile._load_index())
    except (AttributeError, OSError, EOFError, TypeError, ValueError,
            pickle.UnpicklingError):  # another numba's layout, an unreadable index
        return False


@njit(cache=True, _nrt=_REFCOUNT, error_model="numpy", boundscheck=False, inline="always")
def _wrapped(MI, MF, ra, k, theta):
    """(spline piece, offset from its start (rad), whole turns) of assembly k's
    periodic table at the accumulated angle theta (rad): theta wrapped into the period
    [lo, lo + nint h) — the one wrap every reader of a periodic table takes."""
    h = MF[ra + k, 1]
    lo = MF[ra + k, 0]
    nint = MI[ra + k, 1]
    turns = math.floor((theta - lo) / (nint * h))
    th = theta - turns * (nint * h)
    i = math.floor((th - lo) / h)
    if i >= nint:
        i = nint - 1
    if i < 0:
        i = 0
    return i, th - (lo + i * h), turns


@njit(cache=True, _nrt=_REFCOUNT, error_model="numpy", boundscheck=False)
def _periodic_row(MI, MF, coef, ra, k, theta, ncol, out):
    """Columns 0..ncol-1 of assembly k's periodic table (flag ``tab_periodic``: one
    full turn of the crank, see :meth:`TabulatedOperation` ``periodic``) at an
    accumulated theta outside the period into out[k, :]: theta wrapped into the
    period [lo, lo + nint h), plus each column's jump per turn (stored after the
    table's coefficients) times the whole turns wrapped off — a body's angle keeps
    turning with the crank, everything else repeats.  Only read off the period: in
    it, :func:`interp` and :func:`forces` read the table as any other."""
    i, dx, turns = _wrapped(MI, MF, ra, k, theta)
    nint = MI[ra + k, 1]
    nc = MI[ra + k, 2]
    base = MI[ra + k, 0] + i * 4 * nc
    jb = MI[ra + k, 0] + nint * 4 * nc
    c0, c1 = coef[base:base + ncol], coef[base + nc:base + nc + ncol]
    c2, c3 = coef[base + 2 * nc:base + 2 * nc + ncol], coef[base + 3 * nc:base + 3 * nc + ncol]
    jump = coef[jb:jb + ncol]
    row = out[k]
    for j in range(ncol):
        row[j] = (((c0[j] * dx + c1[j]) * dx + c2[j]) * dx + c3[j]) + turns * jump[j]


@njit(cache=True, _nrt=_REFCOUNT, error_model="numpy", boundscheck=False, fastmath=True)
def interp(MI, MF, coef, ra, k, theta, ncol, out):
    """Columns 0..ncol-1 of assembly k's table at theta into out[k, :]; False when
    theta lies outside the tabulated range (a periodic table has none:
    :func:`_periodic_row`)."""
    h = MF[ra + k, 1]
    x = (theta - MF[ra + k, 0]) / h
    nint = MI[ra + k, 1]
    ok = True
    if not (x >= 0.0 and x <= nint):
        if MI[ra + k, 19]:
            _periodic_row(MI, MF, coef, ra, k, theta, ncol, out)
            return True
        ok = False
    i = math.floor(x) if ok else 0
    if i >= nint:
        i = nint - 1
    if i < 0:
        i = 0
    dx = theta - (MF[ra + k, 0] + i * h)
    nc = MI[ra + k, 2]
    base = MI[ra + k, 0] + i * 4 * nc
    c0, c1 = coef[base:base + ncol], coef[base + nc:base + nc + ncol]
    c2, c3 = coef[base + 2 * nc:base + 2 * nc + ncol], coef[base + 3 * nc:base + 3 * nc + ncol]
    row = out[k]
    for j in range(ncol):  # one-dimensional views: the loop vectorizes
        row[j] = ((c0[j] * dx + c1[j]) * dx + c2[j]) * dx + c3[j]
    return ok


@njit(cache=True, _nrt=_REFCOUNT, error_model="numpy", boundscheck=False)
def _point(MI, MF, rp, vals, ip, omega):
    """Position, velocity (m, m/s) and dP/dθ of point ip."""
    k = MI[rp + ip, 0]
    if k < 0:
        return MF[rp + ip, 0], MF[rp + ip, 1], 0.0, 0.0, 0.0, 0.0
    c = MI[rp + ip, 1]
    dx, dy = vals[k, c + 2], vals[k, c + 3]
    return vals[k, c], vals[k, c + 1], dx * omega[k], dy * omega[k], dx, dy


@njit(cache=True, _nrt=_REFCOUNT, error_model="numpy", boundscheck=False)
def spring_law(mode, k, L0, gap, delta_len):
    """(tension N, potential J) of a linear spring at length L (delta_len = L − L0)."""
    if mode == 0:
        x = delta_len
        return k * x, 0.5 * k * x * x
    if mode == 1:
        x = delta_len - gap
        if x <= 0.0:
            return 0.0, 0.0
        return k * x, 0.5 * k * x * x
    x = -delta_len - gap
    if x <= 0.0:
        return 0.0, 0.0
    return -k * x, 0.5 * k * x * x


@njit(cache=True, _nrt=_REFCOUNT, error_model="numpy", boundscheck=False, inline="always")
def torsion_law(kind, stiffness, free_angle, damping, angle, rate):
    """A joint element's law: (torque on its joint's body b, N·m; potential, J;
    dissipated power, W) at the joint's relative ``angle`` (rad) and relative ``rate``
    (rad/s) — a torsion spring (kind 0) or a rotary damper (kind 1)."""
    if kind == 0:
        d = angle - free_angle
        return -stiffness * d, 0.5 * stiffness * d * d, 0.0
    tau = -damping * rate
    return tau, 0.0, -tau * rate


@njit(cache=True, _nrt=_REFCOUNT, error_model="numpy", boundscheck=False, inline="always")
def contact_gap_law(MI, MF, rc, c_par, c, dx, dy):
    """The gap of compliant contact c (m) and its normal (ex, ey) from the position
    (dx, dy) (m) of its point b relative to its point a: along the contact's axis when it
    has one (gap = e·d − clearance), else the distance less the clearance (the normal
    along d).  The one definition of a contact's gap: forces, the touch and separation
    conditions and the gap rate all take it."""
    if MI[rc + c, 2]:
        ex, ey = MF[rc + c, 0], MF[rc + c, 1]
        return ex * dx + ey * dy - c_par[c, 3], ex, ey
    L = math.sqrt(dx * dx + dy * dy)
    if L > 0:
        return L - c_par[c, 3], dx / L, dy / L
    return L - c_par[c, 3], 1.0, 0.0


@njit(cache=True, _nrt=_REFCOUNT, error_model="numpy", boundscheck=False)
def forces(m, p, w, y, friction, want_lam, dydt, fill):
    """Everything at state y: generalized moments Mg (with the coupling forces), θ''
    per assembly (alpha; with friction when ``friction``), multipliers lam, friction
    magnitudes F, contact dissipation powers Pc; returns (potential J, damper power W,
    status: 0 ok, 1 outside the tables, 2 friction self-lock)."""
    MI, MF, coef = m.MI, m.MF, m.coef
    e_par, r_par, c_par, j_par = p.e_par, p.r_par, p.c_par, p.j_par
    held, direction, v_in, vals, Mg, lamQ = w.held, w.direction, w.v_in, w.vals, w.Mg, w.lamQ
    lam, F, Flast, alpha, Ivec, Pc, out_power = w.lam, w.F, w.Flast, w.alpha, w.Ivec, w.Pc, w.pw
    w.calls[0] += 1
    fp = w.fp
    lk = w.lk
    # per assembly: are its multipliers wanted (want_lam 1: friction, but not for an
    # assembly held while friction is on, which has no friction loop; 2: all)
    for i in range(fp.shape[0]):
        fp[i] = 0.0
    n = m.n
    omega = y[n:2 * n]
    status = 0
    ra = m.ra
    for k in range(n):  # the tables at each assembly's coordinate (interp, inline)
        lk[k] = want_lam == 2 or (want_lam == 1 and MI[ra + k, 13] == 1
                                  and not (friction and held[k]))
        ncol = MI[ra + k, 3] if lk[k] else MI[ra + k, 14]
        hk = MF[ra + k, 1]
        x = (y[k] - MF[ra + k, 0]) / hk
        nint = MI[ra + k, 1]
        if not (x >= 0.0 and x <= nint):
            if MI[ra + k, 19]:  # a periodic table, off its period: wrapped
                _periodic_row(MI, MF, coef, ra, k, y[k], ncol, vals)
                Mg[k] = vals[k, MI[m.ra + k, 7]]
                Ivec[k] = vals[k, MI[m.ra + k, 4]]
                continue
            status = 1
            i = 0
        else:
            i = min(math.floor(x), nint - 1)
        dxk = y[k] - (MF[ra + k, 0] + i * hk)
        nck = MI[ra + k, 2]
        base = MI[ra + k, 0] + i * 4 * nck
        # contiguous one-dimensional views: the loop vectorizes (indexing vals[k, j] and
        # coef[base + ...] directly does not, about nine times slower)
        c0, c1 = coef[base:base + ncol], coef[base + nck:base + nck + ncol]
        c2 = coef[base + 2 * nck:base + 2 * nck + ncol]
        c3 = coef[base + 3 * nck:base + 3 * nck + ncol]
        row = vals[k]
        for j in range(ncol):
            row[j] = ((c0[j] * dxk + c1[j]) * dxk + c2[j]) * dxk + c3[j]
        Mg[k] = vals[k, MI[m.ra + k, 7]]
        Ivec[k] = vals[k, MI[m.ra + k, 4]]
    V = 0.0
    for k in range(n):
        V += vals[k, MI[m.ra + k, 6]]
    nl = lamQ.shape[0]
    for r in range(nl):
        lamQ[r] = 0.0
    for k in range(n):
        if lk[k] and MI[m.ra + k, 10] >= 0:
            off = MI[m.ra + k, 9]
            for r in range(MI[m.ra + k, 8]):
                lamQ[off + r] = vals[k, MI[m.ra + k, 10] + r]
    Pd = 0.0
    # every force point's position, velocity and coefficient, once
    pt = w.pt
    rp = m.rp
    for ip in range(m.np_):
        k = MI[rp + ip, 0]
        if k < 0:
            pt[ip, 0], pt[ip, 1] = MF[rp + ip, 0], MF[rp + ip, 1]
            pt[ip, 2] = pt[ip, 3] = pt[ip, 4] = pt[ip, 5] = 0.0
        else:
            c = MI[rp + ip, 1]
            pt[ip, 0], pt[ip, 1] = vals[k, c], vals[k, c + 1]
            pt[ip, 4], pt[ip, 5] = vals[k, c + 2], vals[k, c + 3]
            pt[ip, 2], pt[ip, 3] = pt[ip, 4] * omega[k], pt[ip, 5] * omega[k]
    # two-point springs and dampers
    for e in range(m.ne):
        ia, ib = MI[m.re + e, 2], MI[m.re + e, 3]
        dx, dy = pt[ib, 0] - pt[ia, 0], pt[ib, 1] - pt[ia, 1]
        L = math.sqrt(dx * dx + dy * dy)
        ex, ey = dx / L, dy / L
        rate = ex * (pt[ib, 2] - pt[ia, 2]) + ey * (pt[ib, 3] - pt[ia, 3])
        if MI[m.re + e, 0] == 0:
            mode = MI[m.re + e, 1]
            kk = e_par[e, 0]
            x = L - e_par[e, 1]
            if mode == 1:
                x -= e_par[e, 2]
            elif mode == 2:
                x = -x - e_par[e, 2]
            if mode != 0 and x <= 0.0:
                ften = 0.0
            else:
                ften = kk * x if mode != 2 else -kk * x
                V += 0.5 * kk * x * x
        else:
            ften = e_par[e, 3] * rate
            Pd += ften * rate
        # tension pulls b towards a: force on a along +e, on b along -e
        fx, fy = ften * ex, ften * ey
        ka, kb = MI[rp + ia, 0], MI[rp + ib, 0]
        if ka >= 0:
            Mg[ka] += fx * pt[ia, 4] + fy * pt[ia, 5]
        if kb >= 0:
            Mg[kb] -= fx * pt[ib, 4] + fy * pt[ib, 5]
        fp[2 * ia] += fx  # every point's net force, fixed ones too (latch loads)
        fp[2 * ia + 1] += fy
        fp[2 * ib] -= fx
        fp[2 * ib + 1] -= fy
    # torsion springs and rotary dampers on joints
    for r_ in range(m.nr):
        k = MI[m.rr + r_, 1]
        if k < 0:
            ang, rc = MF[m.rr + r_, 0], 0.0
        else:
            ang, rc = vals[k, MI[m.rr + r_, 2]], vals[k, MI[m.rr + r_, 2] + 1]
        wr = rc * omega[k] if k >= 0 else 0.0
        tau, pot, pw = torsion_law(MI[m.rr + r_, 0], r_par[r_, 0], r_par[r_, 1],
                                   r_par[r_, 2], ang, wr)
        V += pot
        Pd += pw
        if k >= 0:
            Mg[k] += tau * rc
            cl = MI[m.rr + r_, 3]
            if cl >= 0 and lk[k]:
                off = MI[m.ra + k, 9]
                for r in range(MI[m.ra + k, 8]):
                    lamQ[off + r] += tau * vals[k, cl + r]
    # compliant contacts
    for c in range(m.nc):
        ia, ib = MI[m.rc + c, 0], MI[m.rc + c, 1]
        gap, ex, ey = contact_gap_law(MI, MF, m.rc, c_par, c, pt[ib, 0] - pt[ia, 0],
                                      pt[ib, 1] - pt[ia, 1])
        pen = -gap
        Fc = 0.0
        pw = 0.0
        if pen > 0:
            rate = ex * (pt[ib, 2] - pt[ia, 2]) + ey * (pt[ib, 3] - pt[ia, 3])
            kk, ne, chi = c_par[c, 0], c_par[c, 1], c_par[c, 2]
            # (the linear and the Hertz law without a power function)
            kd = kk * (pen if ne == 1.0 else (pen * math.sqrt(pen) if ne == 1.5 else pen ** ne))
            Fc = kd * (1.0 + chi * (-rate) / v_in[c])
            if Fc < 0.0:
                Fc = 0.0
            V += kd * pen / (ne + 1.0)
            pw = (Fc - kd) * (-rate)
            if pw < 0.0:
                pw = 0.0
        Pc[c] = pw
        if Fc != 0.0:
            fx, fy = Fc * ex, Fc * ey  # on b along +e (apart), on a the opposite
            ka, kb = MI[rp + ia, 0], MI[rp + ib, 0]
            if ka >= 0:
                Mg[ka] -= fx * pt[ia, 4] + fy * pt[ia, 5]
            if kb >= 0:
                Mg[kb] += fx * pt[ib, 4] + fy * pt[ib, 5]
            fp[2 * ia] -= fx
            fp[2 * ia + 1] -= fy
            fp[2 * ib] += fx
            fp[2 * ib + 1] += fy
    if want_lam:  # the net force at each point through its reaction map
        for ip in range(m.np_):
            k = MI[m.rp + ip, 0]
            cl = MI[m.rp + ip, 2]
            if k < 0 or cl < 0 or not lk[k]:
                continue
            fx, fy = fp[2 * ip], fp[2 * ip + 1]
            if fx == 0.0 and fy == 0.0:
                continue
            off = MI[m.ra + k, 9]
            nlk = MI[m.ra + k, 8]
            lqk = lamQ[off:off + nlk]
            Rx = vals[k, cl:cl + nlk]
            Ry = vals[k, cl + nlk:cl + 2 * nlk]
            for r in range(nlk):
                lqk[r] += fx * Rx[r] + fy * Ry[r]
    # accelerations (with friction: the consistent Coulomb loads by fixed point)
    for k in range(n):
        I = Ivec[k]
        C = vals[k, MI[m.ra + k, 5]]
        om = omega[k]
        a0 = (Mg[k] - C * om * om) / I
        alpha[k] = a0
        if not (friction and MI[m.ra + k, 13]) or held[k]:
            if want_lam == 2 and MI[m.ra + k, 10] >= 0:  # the multipliers, no friction
                off = MI[m.ra + k, 9]
                cLa, cLw = MI[m.ra + k, 11], MI[m.ra + k, 12]
                ak = 0.0 if held[k] else a0
                omk = 0.0 if held[k] else om
                for r in range(MI[m.ra + k, 8]):
                    lam[off + r] = (lamQ[off + r] + vals[k, cLa + r] * ak
                                    + vals[k, cLw + r] * omk * omk)
            continue
        off = MI[m.ra + k, 9]
        nlk = MI[m.ra + k, 8]
        cLa, cLw = MI[m.ra + k, 11], MI[m.ra + k, 12]
        j0, j1 = MI[m.ra + k, 15], MI[m.ra + k, 16]
        sgn = w.sg
        rtj = w.rt  # per joint: its relative rate per unit θ', the load factor, the
        cfj = w.jc  # viscous part (fixed in the loop below)
        vsj = w.jv
        rowk = vals[k]
        for j in range(j0, j1):  # friction opposes each joint's relative motion
            rt = rowk[MI[m.rj + j, 1]]
            rtj[j] = rt
            s_ = rt * direction[k]
            sgn[j] = -1.0 if s_ > 0 else (1.0 if s_ < 0 else 0.0)
            cfj[j] = j_par[j, 0] * j_par[j, 2]
            vsj[j] = j_par[j, 3] * abs(rt * om) if j_par[j, 3] != 0.0 else 0.0
        om2 = om * om
        lag = p.lagged  # the paper's scheme: the loads held at Flast, no iteration
        ftol = 1e-3 * p.rtol  # the loads' consistency, well below the integrator's
        # one-dimensional views (the loops over the multipliers vectorize)
        lamk = lam[off:off + nlk]
        lqk = lamQ[off:off + nlk]
        Lak = rowk[cLa:cLa + nlk]
        Lwk = rowk[cLw:cLw + nlk]
        it = 0
        dprev = 0.0
        while True:
            it += 1
            Mf = 0.0
            for j in range(j0, j1):
                Mf += rtj[j] * sgn[j] * Flast[j]
            a = a0 + Mf / I
            for r in range(nlk):
                lamk[r] = lqk[r] + Lak[r] * a + Lwk[r] * om2
            for j in range(j0, j1):
                fs = sgn[j] * Flast[j]
                if fs != 0.0:
                    cg = MI[m.rj + j, 4]
                    Gk = rowk[cg:cg + nlk]
                    for r in range(nlk):
                        lamk[r] += Gk[r] * fs
            dmax = 0.0
            fmax = 0.0
            for j in range(j0, j1):
                row = MI[m.rj + j, 2]
                if MI[m.rj + j, 3] == 0:
                    load = math.sqrt(lamk[row] * lamk[row] + lamk[row + 1] * lamk[row + 1])
                else:
                    load = abs(lamk[row])
                    ln = j_par[j, 4]
                    if ln > 0:
                        lm = 2.0 * abs(lamk[row + 1]) / ln
                        if lm > load:
                            load = lm
                Fn = cfj[j] * load
                if j_par[j, 3] != 0.0:
                    Fn += vsj[j]
                if lag:  # the next step's loads; this step keeps Flast
                    w.Fnext[j] = Fn
                    continue
                dd = abs(Fn - Flast[j])
                if dd > dmax:
                    dmax = dd
                if Fn > fmax:
                    fmax = Fn
                Flast[j] = Fn
            if lag or dmax <= ftol * (1.0 + fmax):
                break
            # the iteration contracts (ratio q of successive changes): the loads just
            # computed lie about q/(1 - q) of their last change from the fixed point;
            # stop when five times that is within the tolerance (the ratio of the last
            # two changes can underestimate the contraction by about two)
            if dprev > 0.0 and dmax < 0.5 * dprev \
                    and 5.0 * dmax * dmax / (dprev - dmax) <= ftol * (1.0 + fmax):
                break
            dprev = dmax
            if it > 200 or fmax > 1e12:
                if status == 0:  # a state beyond the tables stays "range": its loads
                    status = 2   # are no evidence of self-locking
                break
        # final consistent acceleration with the converged loads
        Mf = 0.0
        for j in range(j0, j1):
            Mf += rtj[j] * sgn[j] * Flast[j]
            F[j] = Flast[j]
        alpha[k] = a0 + Mf / I
        w.calls[1] += it
    for k in range(n):
        if held[k]:
            alpha[k] = 0.0
    out_power[0] = Pd
    out_power[1] = V
    if fill:  # dy/dt (the right-hand side) at y
        for i in range(dydt.shape[0]):
            dydt[i] = 0.0
        for k in range(n):
            if held[k]:
                continue
            dydt[k] = y[n + k]
            dydt[n + k] = alpha[k]
        dydt[2 * n] = Pd
        for c in range(m.nc):
            dydt[2 * n + 1 + c] = Pc[c]
        if friction:
            for j in range(m.nj):
                k = MI[m.rj + j, 0]
                if MI[ra + k, 13] and not held[k]:
                    dydt[2 * n + 1 + m.nc + j] = F[j] * abs(vals[k, MI[m.rj + j, 1]] * y[n + k])
    return V, status


Work = namedtuple("Work", ["vals", "Mg", "lamQ", "lam", "F", "Flast", "alpha", "Ivec", "Pc",
                           "pw", "held", "direction", "v_in", "mk_base", "fp", "sg", "pt",
                           "scratch", "lk", "stop", "fs", "calls", "rt", "jc", "jv",
                           "Fnext"])
# ``stop``: a one-element int array; a nonzero value set from outside (the wall-time
# watchdog of :meth:`TabulatedOperation.run`, another thread: the integrator releases the
# GIL) ends the run with status ST_WALL at the next check (every 64 attempted steps)
# ``fs``: scratch of the static friction loads (one per joint, :func:`stick_check`);
# ``calls``: two counters, the right-hand-side evaluations (:func:`forces` calls) and the
# friction fixed-point iterations in them (benchmarks/bench_kernel.py reads them);
# ``rt``, ``jc``, ``jv``: per joint, scratch of the friction loop of :func:`forces`;
# ``Fnext``: per joint, the kinetic friction load at the last state evaluated with the
# lagged scheme (the loads from the reactions under the lagged loads: the next step's)


@njit(cache=True, _nrt=_REFCOUNT, error_model="numpy", boundscheck=False, inline="always")
def moment_nofric(m, p, w, y, k):
    """Generalized moment of assembly k at y without friction (N·m or N)."""
    forces(m, p, w, y, np.bool_(False), np.int64(0), w.scratch, np.bool_(False))
    return w.Mg[k]


@njit(cache=True, _nrt=_REFCOUNT, error_model="numpy", boundscheck=False)
def _joint_load(m, lam, j_par, j, off):
    """The load friction acts on at joint j from its multipliers (assembly offset
    off): |R| of a revolute joint, N; the larger of the normal force and the edge load
    2|M|/length of a prismatic one, N.  (The friction loop of :func:`forces` carries its
    own inline copy: a call there costs more than the formula.)"""
    row = off + m.MI[m.rj + j, 2]
    if m.MI[m.rj + j, 3] == 0:
        return math.sqrt(lam[row] * lam[row] + lam[row + 1] * lam[row + 1])
    load = abs(lam[row])
    ln = j_par[j, 4]
    if ln > 0:
        load = max(load, 2.0 * abs(lam[row + 1]) / ln)
    return load


@njit(cache=True, _nrt=_REFCOUNT, error_model="numpy", boundscheck=False, inline="always")
def stick_check(m, p, w, y, k):
    """(sticks, |M|, static capacity) of assembly k at rest at y."""
    MI = m.MI
    j_par = p.j_par
    forces(m, p, w, y, np.bool_(False), np.int64(1), w.scratch, np.bool_(False))
    M = w.Mg[k]
    if M == 0.0:
        return True, 0.0, 0.0
    d = 1.0 if M > 0 else -1.0
    if not MI[m.ra + k, 13]:
        return False, abs(M), 0.0
    off = MI[m.ra + k, 9]
    nlk = MI[m.ra + k, 8]
    # at rest (θ'' = 0, θ' = 0) with friction opposing the tendency d, static coefficients
    Fs = w.fs
    for j in range(m.nj):
        Fs[j] = 0.0
    for _it in range(300):
        for r in range(nlk):
            w.lam[off + r] = w.lamQ[off + r]
        for j in range(m.nj):
            if MI[m.rj + j, 0] != k:
                continue
            rt = w.vals[k, MI[m.rj + j, 1]]
            s = rt * d
            sg = -1.0 if s > 0 else (1.0 if s < 0 else 0.0)
            if sg != 0.0 and Fs[j] != 0.0:
                for r in range(nlk):
                    w.lam[off + r] += w.vals[k, MI[m.rj + j, 4] + r] * sg * Fs[j]
        dmax = 0.0
        fmax = 0.0
        for j in range(m.nj):
            if MI[m.rj + j, 0] != k:
                continue
            Fn = j_par[j, 1] * j_par[j, 2] * _joint_load(m, w.lam, j_par, j, off)
            dd = abs(Fn - Fs[j])
            if dd > dmax:
                dmax = dd
            if Fn > fmax:
                fmax = Fn
            Fs[j] = Fn
        if dmax <= 1e-12 * (1.0 + fmax):
            break
    cap = 0.0
    for j in range(m.nj):
        if MI[m.rj + j, 0] == k:
            cap += Fs[j] * abs(w.vals[k, MI[m.rj + j, 1]])
    return abs(M) <= cap, abs(M), cap


@njit(cache=True, _nrt=_REFCOUNT, error_model="numpy", boundscheck=False, inline="always")
def refresh(m, p, w, y):
    """Bring the tables (w.vals) and the frictionless moments (w.Mg) up to state y."""
    forces(m, p, w, y, np.bool_(False), np.int64(0), w.scratch, np.bool_(False))


@njit(cache=True, _nrt=_REFCOUNT, error_model="numpy", boundscheck=False)
def cond_all(m, p, w, y, active, ckind, cidx, casm, out):
    """The value of every active event condition at y into out; w.vals and w.Mg must
    be current for y (the last right-hand side evaluated, or :func:`refresh`)."""
    MI, MF = m.MI, m.MF
    c_par, s_par = p.c_par, p.s_par
    n = m.n
    vals = w.vals
    for i in range(ckind.shape[0]):
        if not active[i]:
            continue
        kind, idx, k = ckind[i], cidx[i], casm[i]
        if kind in (C_IMPACT, C_ARM):
            out[i] = vals[k, MI[m.rs + idx, 1]] - s_par[idx, 3]
        elif kind == C_LOCKUP:
            out[i] = y[k] - MF[m.rl + idx, 0]
        elif kind == C_STALL:
            out[i] = y[n + k]
        elif kind in (C_TOUCH, C_PART):
            pa, pb = MI[m.rc + idx, 0], MI[m.rc + idx, 1]
            ka, kb = MI[m.rp + pa, 0], MI[m.rp + pb, 0]
            if ka < 0:
                xa, ya = MF[m.rp + pa, 0], MF[m.rp + pa, 1]
            else:
                cc = MI[m.rp + pa, 1]
                xa, ya = vals[ka, cc], vals[ka, cc + 1]
            if kb < 0:
                xb, yb = MF[m.rp + pb, 0], MF[m.rp + pb, 1]
            else:
                cc = MI[m.rp + pb, 1]
                xb, yb = vals[kb, cc], vals[kb, cc + 1]
            out[i] = contact_gap_law(MI, MF, m.rc, c_par, idx, xb - xa, yb - ya)[0]
        elif kind == C_MARK:
            ch = MI[m.rh + idx, 0]
            kk = MI[m.rk + ch, 0]
            out[i] = vals[kk, MI[m.rk + ch, 1]] - w.mk_base[idx] - MF[m.rh + idx, 0]
        elif idx >= 0:
            out[i] = vals[k, MI[m.rs + idx, 1] + 1] * w.Mg[k]
        else:  # (stick_check's evaluation at y leaves the tables and w.Mg current)
            _sticks, Mabs, cap = stick_check(m, p, w, y, k)
            out[i] = Mabs - cap


@njit(cache=True, _nrt=_REFCOUNT, error_model="numpy", boundscheck=False)
def _column(MI, MF, coef, ra, k, theta, j):
    """Column j of assembly k's table at theta: the same spline piece and the same
    arithmetic as the table rows of :func:`forces` (so the same value, to the bit; off
    a periodic table's period, :func:`_periodic_row`'s)."""
    hk = MF[ra + k, 1]
    x = (theta - MF[ra + k, 0]) / hk
    nint = MI[ra + k, 1]
    if not (x >= 0.0 and x <= nint) and MI[ra + k, 19]:
        i, dx, turns = _wrapped(MI, MF, ra, k, theta)
        nck = MI[ra + k, 2]
        base = MI[ra + k, 0] + i * 4 * nck + j
        return (((coef[base] * dx + coef[base + nck]) * dx + coef[base + 2 * nck]) * dx
                + coef[base + 3 * nck]) + turns * coef[MI[ra + k, 0] + nint * 4 * nck + j]
    i = min(math.floor(x), nint - 1) if x >= 0.0 and x <= nint else 0
    dx = theta - (MF[ra + k, 0] + i * hk)
    nck = MI[ra + k, 2]
    base = MI[ra + k, 0] + i * 4 * nck + j
    return ((coef[base] * dx + coef[base + nck]) * dx + coef[base + 2 * nck]) * dx \
        + coef[base + 3 * nck]


@njit(cache=True, _nrt=_REFCOUNT, error_model="numpy", boundscheck=False)
def cond_one(m, p, w, y, i, ckind, cidx, casm):
    """The value of event condition i at y, the same as :func:`cond_all`'s, from only
    the table columns it reads (the event location evaluates one condition at a time);
    not for a release condition, which needs the moments or the friction capacity (NaN:
    the caller refreshes the tables and evaluates it with :func:`cond_all`; calling
    :func:`forces` here would compile another copy of it)."""
    MI, MF, coef = m.MI, m.MF, m.coef
    ra = m.ra
    n = m.n
    kind, idx, k = ckind[i], cidx[i], casm[i]
    if kind in (C_IMPACT, C_ARM):
        return _column(MI, MF, coef, ra, k, y[k], MI[m.rs + idx, 1]) - p.s_par[idx, 3]
    if kind == C_LOCKUP:
        return y[k] - MF[m.rl + idx, 0]
    if kind == C_STALL:
        return y[n + k]
    if kind in (C_TOUCH, C_PART):
        pa, pb = MI[m.rc + idx, 0], MI[m.rc + idx, 1]
        ka, kb = MI[m.rp + pa, 0], MI[m.rp + pb, 0]
        if ka < 0:
            xa, ya = MF[m.rp + pa, 0], MF[m.rp + pa, 1]
        else:
            cc = MI[m.rp + pa, 1]
            xa = _column(MI, MF, coef, ra, ka, y[ka], cc)
            ya = _column(MI, MF, coef, ra, ka, y[ka], cc + 1)
        if kb < 0:
            xb, yb = MF[m.rp + pb, 0], MF[m.rp + pb, 1]
        else:
            cc = MI[m.rp + pb, 1]
            xb = _column(MI, MF, coef, ra, kb, y[kb], cc)
            yb = _column(MI, MF, coef, ra, kb, y[kb], cc + 1)
        return contact_gap_law(MI, MF, m.rc, p.c_par, idx, xb - xa, yb - ya)[0]
    if kind == C_MARK:
        ch = MI[m.rh + idx, 0]
        kk = MI[m.rk + ch, 0]
        return _column(MI, MF, coef, ra, kk, y[kk], MI[m.rk + ch, 1]) - w.mk_base[idx] \
            - MF[m.rh + idx, 0]
    return math.nan


@njit(cache=True, _nrt=_REFCOUNT, error_model="numpy", boundscheck=False)
def contact_gap_vals(m, p, vals, y, c):
    """(gap m, rate m/s) of contact c at y, the tables in vals current for y."""
    MI, MF = m.MI, m.MF
    c_par = p.c_par
    n = m.n
    omega = y[n:2 * n]
    xa, ya, vxa, vya, _, _ = _point(MI, MF, m.rp, vals, MI[m.rc + c, 0], omega)
    xb, yb, vxb, vyb, _, _ = _point(MI, MF, m.rp, vals, MI[m.rc + c, 1], omega)
    gap, ex, ey = contact_gap_law(MI, MF, m.rc, c_par, c, xb - xa, yb - ya)
    return gap, ex * (vxb - vxa) + ey * (vyb - vya)


@njit(cache=True, _nrt=_REFCOUNT, error_model="numpy", boundscheck=False)
def contact_gap(m, p, w, y, c):
    """(gap m, rate m/s) of contact c at y."""
    MI, MF, coef = m.MI, m.MF, m.coef
    for k in range(m.n):
        interp(MI, MF, coef, m.ra, k, y[k], MI[m.ra + k, 3], w.vals)
    return contact_gap_vals(m, p, w.vals, y, c)


# Dormand–Prince 5(4) tableau
A21 = 1 / 5
A31, A32 = 3 / 40, 9 / 40
A41, A42, A43 = 44 / 45, -56 / 15, 32 / 9
A51, A52, A53, A54 = 19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729
A61, A62, A63, A64, A65 = 9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656
B1, B3, B4, B5, B6 = 35 / 384, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84
E1, E3, E4, E5, E6, E7 = (71 / 57600, -71 / 16695, 71 / 1920, -17253 / 339200, 22 / 525,
                          -1 / 40)


@njit(cache=True, _nrt=_REFCOUNT, error_model="numpy", boundscheck=False, inline="always")
def _put_row(a, i, v):
    """a[i, :] = v, element by element: a slice assignment from an array makes numba
    compile its shape-mismatch error message (string formatting) into the caller, about
    3 s of a cold start for nothing (the shapes match by construction)."""
    for j in range(v.shape[0]):
        a[i, j] = v[j]


@njit(cache=True, _nrt=_REFCOUNT, error_model="numpy", boundscheck=False)
def _hermite(y0, f0, y1, f1, h, s, out):
    """Cubic Hermite interpolant on a step of length h at fraction s."""
    s2 = s * s
    s3 = s2 * s
    h00 = 2 * s3 - 3 * s2 + 1
    h10 = s3 - 2 * s2 + s
    h01 = -2 * s3 + 3 * s2
    h11 = s3 - s2
    for i in range(out.shape[0]):
        out[i] = h00 * y0[i] + h10 * h * f0[i] + h01 * y1[i] + h11 * h * f1[i]


@njit(cache=True, _nrt=_REFCOUNT, error_model="numpy", boundscheck=False, inline="always")
def _first_step(m, p, w, friction, y, f0, yt, f1):
    """The first step size (s) from y with derivative f0: Hairer's starting step (a
    step h0 = 0.01 ‖y‖/‖f0‖, then the second derivative estimated on an explicit Euler
    step of that size sets h = (0.01 / max(‖f0‖, ‖f'‖))^(1/5), at most 100 h0;
    Hairer, Nørsett & Wanner, Solving ODEs I, §II.4), at most 1e-4 of the operation's
    duration.  yt, f1: scratch."""
    ny = y.shape[0]
    tf = p.tf
    sc = 0.0
    fn = 0.0
    for i in range(ny):
        s_ = p.atol + p.rtol * abs(y[i])
        sc += (y[i] / s_) ** 2
        fn += (f0[i] / s_) ** 2
    sc = math.sqrt(sc / ny)
    fn = math.sqrt(fn / ny)
    h0 = 0.01 * sc / fn if fn > 1e-5 and sc > 1e-5 else 1e-6
    if h0 > 1e-4 * tf:
        h0 = 1e-4 * tf
    for i in range(ny):
        yt[i] = y[i] + h0 * f0[i]
    st = forces(m, p, w, yt, friction, 1 if friction else 0, f1, np.bool_(True))[1]
    if st != 0:  # the trial left the tables (or self-locks): keep the cautious guess
        return h0
    d2 = 0.0
    for i in range(ny):
        s_ = p.atol + p.rtol * abs(y[i])
        d2 += ((f1[i] - f0[i]) / s_) ** 2
    d2 = math.sqrt(d2 / ny) / h0
    d = max(d2, fn)
    h = (0.01 / d) ** 0.2 if d > 1e-15 else max(1e-6, 1e-3 * h0)
    return min(100.0 * h0, h, 1e-4 * tf)


@njit(cache=True, _nrt=_REFCOUNT, error_model="numpy", boundscheck=False)
def _grow(err, err_old, rejected):
    """The factor on the step size after an accepted step of error norm err: the
    proportional-integral control of Hairer's DOPRI5 (exponents 0.17 on err and 0.04 on
    err_old, the previous accepted step's), safety 0.9, within [0.2, 5]; no growth right
    after a rejected trial (Hairer, Nørsett & Wanner, Solving ODEs I, §II.4)."""
    fac = 0.9 * err ** -0.17 * err_old ** 0.04 if err > 0 else 5.0
    fac = min(5.0, max(0.2, fac))
    if rejected and fac > 1.0:
        fac = 1.0
    return fac


@njit(cache=True, _nrt=_REFCOUNT, error_model="numpy", boundscheck=False)
def _dp_step(m, p, w, friction, y, h, k1, k2, k3, k4, k5, k6, k7, yt, y1):
    """One Dormand–Prince 5(4) step of size h from y (k1 = f(y)) into y1 (k7 = f(y1));
    returns (scaled error norm, forces' status at y1)."""
    ny = y.shape[0]
    for i in range(ny):
        yt[i] = y[i] + h * A21 * k1[i]
    forces(m, p, w, yt, friction, 1 if friction else 0, k2, np.bool_(True))[1]
    for i in range(ny):
        yt[i] = y[i] + h * (A31 * k1[i] + A32 * k2[i])
    forces(m, p, w, yt, friction, 1 if friction else 0, k3, np.bool_(True))[1]
    for i in range(ny):
        yt[i] = y[i] + h * (A41 * k1[i] + A42 * k2[i] + A43 * k3[i])
    forces(m, p, w, yt, friction, 1 if friction else 0, k4, np.bool_(True))[1]
    for i in range(ny):
        yt[i] = y[i] + h * (A51 * k1[i] + A52 * k2[i] + A53 * k3[i] + A54 * k4[i])
    forces(m, p, w, yt, friction, 1 if friction else 0, k5, np.bool_(True))[1]
    for i in range(ny):
        yt[i] = y[i] + h * (A61 * k1[i] + A62 * k2[i] + A63 * k3[i] + A64 * k4[i]
                            + A65 * k5[i])
    forces(m, p, w, yt, friction, 1 if friction else 0, k6, np.bool_(True))[1]
    for i in range(ny):
        y1[i] = y[i] + h * (B1 * k1[i] + B3 * k3[i] + B4 * k4[i] + B5 * k5[i] + B6 * k6[i])
    st = forces(m, p, w, y1, friction, 1 if friction else 0, k7, np.bool_(True))[1]
    err = 0.0
    for i in range(ny):
        e_ = h * (E1 * k1[i] + E3 * k3[i] + E4 * k4[i] + E5 * k5[i] + E6 * k6[i] + E7 * k7[i])
        s_ = p.atol + p.rtol * max(abs(y[i]), abs(y1[i]))
        err += (e_ / s_) ** 2
    return math.sqrt(err / ny), st


@njit(cache=True, _nrt=_REFCOUNT, error_model="numpy", boundscheck=False)
def _rk4_step(m, p, w, friction, y, h, k1, k2, k3, k4, k7, yt, y1):
    """One classical fourth-order Runge–Kutta step of size h from y (k1 = f(y)) into y1
    (k7 = f(y1), the end's slope for the cubic Hermite interpolant); returns (0, the
    first nonzero forces' status of its stages: a stage beyond the tables or without a
    friction solution, which halves the step)."""
    ny = y.shape[0]
    wl = 1 if friction else 0
    for i in range(ny):
        yt[i] = y[i] + 0.5 * h * k1[i]
    st = forces(m, p, w, yt, friction, wl, k2, np.bool_(True))[1]
    for i in range(ny):
        yt[i] = y[i] + 0.5 * h * k2[i]
    s_ = forces(m, p, w, yt, friction, wl, k3, np.bool_(True))[1]
    if st == 0:
        st = s_
    for i in range(ny):
        yt[i] = y[i] + h * k3[i]
    s_ = forces(m, p, w, yt, friction, wl, k4, np.bool_(True))[1]
    if st == 0:
        st = s_
    for i in range(ny):
        y1[i] = y[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    s_ = forces(m, p, w, y1, friction, wl, k7, np.bool_(True))[1]
    if st == 0:
        st = s_
    return 0.0, st


@njit(cache=True, _nrt=_REFCOUNT, error_model="numpy", boundscheck=False, inline="always")
def latch_wrench(m, p, w, y, W):
    """The wrench the latch exerts on each locked body (slot) of the first assembly to
    hold it — (Fx N, Fy N, Mz N·m about the body's CG) into W (nls, 3): minus the sum of
    its weight (row kind 2), the net element force at each of its points (kind 0: the
    point; its arm from the CG is the point's position less the CG's, in the float
    columns 2-3), each joint's force on it (kind 1: the joint, sign; arm in the float
    columns) and each joint element's torque on it (kind 3: the element, sign) — at the
    state y of the last :func:`forces` call with the multipliers (``w.fp``, ``w.lam``,
    ``w.vals``)."""
    MI, MF = m.MI, m.MF
    n = m.n
    for sl in range(m.nls):
        W[sl, 0] = W[sl, 1] = W[sl, 2] = 0.0
    for q in range(m.nlq):
        rq = m.rq + q
        sl, kind, idx = MI[rq, 0], MI[rq, 1], MI[rq, 2]
        if kind == 3:
            k = MI[m.rr + idx, 1]
            if k < 0:
                ang, wr = MF[m.rr + idx, 0], 0.0
            else:
                c = MI[m.rr + idx, 2]
                ang, wr = w.vals[k, c], w.vals[k, c + 1] * y[n + k]
            tau = torsion_law(MI[m.rr + idx, 0], p.r_par[idx, 0], p.r_par[idx, 1],
                              p.r_par[idx, 2], ang, wr)[0]
            W[sl, 2] += MI[rq, 3] * tau
            continue
        if kind == 2:
            fx, fy, ax, ay = MF[rq, 0], MF[rq, 1], 0.0, 0.0
        elif kind == 0:
            fx, fy = w.fp[2 * idx], w.fp[2 * idx + 1]
            ax, ay = w.pt[idx, 0] - MF[rq, 2], w.pt[idx, 1] - MF[rq, 3]
        else:
            k = MI[m.rj + idx, 0]
            row = MI[m.ra + k, 9] + MI[m.rj + idx, 2]
            sg = MI[rq, 3]
            fx, fy = sg * w.lam[row], sg * w.lam[row + 1]
            ax, ay = MF[rq, 2], MF[rq, 3]
        W[sl, 0] += fx
        W[sl, 1] += fy
        W[sl, 2] += ax * fy - ay * fx
    for sl in range(m.nls):
        W[sl, 0], W[sl, 1], W[sl, 2] = -W[sl, 0], -W[sl, 1], -W[sl, 2]


@njit(cache=True, error_model="numpy", boundscheck=False, inline="always")
def _track_loads(m, p, w, y, friction, track):
    """The load of every joint at y (|R| of a revolute joint; the larger of the normal
    force and the edge load 2|M|/length of a prismatic one, N) into the maxima
    track[3 + j]."""
    MI = m.MI
    forces(m, p, w, y, friction, np.int64(2), w.scratch, np.bool_(False))
    for j in range(m.nj):
        k = MI[m.rj + j, 0]
        if MI[m.ra + k, 10] < 0:
            continue
        ld = _joint_load(m, w.lam, p.j_par, j, MI[m.ra + k, 9])
        if ld > track[3 + j]:
            track[3 + j] = ld
    if m.nls:
        W = np.zeros((m.nls, 3))
        latch_wrench(m, p, w, y, W)
        for sl in range(m.nls):
            ld = math.sqrt(W[sl, 0] ** 2 + W[sl, 1] ** 2)
            if ld > track[3 + m.nj + sl]:
                track[3 + m.nj + sl] = ld


#: columns of a trajectory record's mode row (after the held flags, directions and
#: contact approach speeds): the impact losses so far (J) and the piece flag
REC_EIMP, REC_NEW = 0, 1


@njit(cache=True, _nrt=_REFCOUNT, error_model="numpy", boundscheck=False)
def _record(rec_t, rec_y, rec_dy, rec_m, rec_n, t, y, dy, w, n, nc, e_imp, new):
    """Append the state (t, y, y') and the mode to the trajectory record (when one is
    kept: ``rec_t`` has room); ``new`` marks the first record of a piece (after a jump
    of the state or of the mode).  Columns of ``rec_m`` past the mode take each joint's
    held friction load (the lagged scheme's loads of the step that ended here)."""
    i = rec_n[0]
    if i >= rec_t.shape[0]:
        if rec_t.shape[0] > 0:
            rec_n[1] = 1  # overflow: the caller records again with more room
        return
    rec_t[i] = t
    for j in range(y.shape[0]):
        rec_y[i, j] = y[j]
        rec_dy[i, j] = dy[j]
    for k in range(n):
        rec_m[i, k] = 1.0 if w.held[k] else 0.0
        rec_m[i, n + k] = w.direction[k]
    for c in range(nc):
        rec_m[i, 2 * n + c] = w.v_in[c]
    rec_m[i, 2 * n + nc + REC_EIMP] = e_imp
    rec_m[i, 2 * n + nc + REC_NEW] = 1.0 if new else 0.0
    base = 2 * n + nc + 2
    for j in range(rec_m.shape[1] - base):  # the friction loads the step held (lagged)
        rec_m[i, base + j] = w.Flast[j]
    rec_n[0] = i + 1


@njit(cache=True, _nrt=_REFCOUNT, error_model="numpy", boundscheck=False)
def _stages(rec_k, rec_n, k1, k2, k3, k4, k5, k6, k7):
    """The seven stages of the step that ended at the last record (for the
    Dormand–Prince continuous extension of that step)."""
    i = rec_n[0] - 1
    if i < 0 or i >= rec_k.shape[0] or rec_n[1]:
        return
    for j in range(k1.shape[0]):
        rec_k[i, 0, j] = k1[j]
        rec_k[i, 1, j] = k2[j]
        rec_k[i, 2, j] = k3[j]
        rec_k[i, 3, j] = k4[j]
        rec_k[i, 4, j] = k5[j]
        rec_k[i, 5, j] = k6[j]
        rec_k[i, 6, j] = k7[j]


@njit(cache=True, error_model="numpy", boundscheck=False, nogil=True)
def simulate(m, p, w, friction, ev_kind, ev_idx, ev_t, ev_y, ev_v, track, reactions,
             rec_t, rec_y, rec_dy, rec_m, rec_n, rec_k):
    """Integrate one operation of one design.

    Fills the event log (kind, index, t, state, value) and ``track`` (0: largest kinetic
    energy J, 1: largest |energy closure| J, 2: total energy at the start J; with
    ``reactions``, 3 + j: largest load of joint j, N — at every step's end and middle and
    on arrival at every event); with room in ``rec_t`` also the trajectory: every
    accepted step's end and every arrival at an event, (t, y, y', mode) — see
    :func:`_record` — with the step's seven stages in ``rec_k`` for the dense output
    (the Dormand–Prince continuous extension); returns
    (status, number of events, t_final, final state, accepted steps)."""
    MI, MF, coef = m.MI, m.MF, m.coef
    c_par, s_par = p.c_par, p.s_par
    n = m.n
    ny = m.ny
    nc = m.nc
    y = np.zeros(ny)
    for k in range(n):
        y[k] = p.theta0[k]
        y[n + k] = p.omega0[k]
        w.held[k] = False
        w.direction[k] = 1.0
    for c in range(nc):
        w.v_in[c] = c_par[c, 4]
    for j in range(m.nj):
        w.Flast[j] = 0.0
    ns = m.ns
    armed = np.zeros(ns, np.bool_)
    held_stop = np.full(n, -2)  # -2 free, -1 held by friction, s ≥ 0 held on stop s
    nev = 0
    # ---- conditions
    nl = m.nl
    nmk = m.nmk
    ncond = 2 * ns + nl + n + 2 * nc + nmk + n
    ckind = np.zeros(ncond, np.int64)
    cidx = np.zeros(ncond, np.int64)
    casm = np.zeros(ncond, np.int64)
    cdir = np.zeros(ncond, np.int64)
    q = 0
    for s in range(ns):
        ckind[q], cidx[q], casm[q], cdir[q] = C_IMPACT, s, MI[m.rs + s, 0], -1
        q += 1
        ckind[q], cidx[q], casm[q], cdir[q] = C_ARM, s, MI[m.rs + s, 0], 1
        q += 1
    for li in range(nl):
        ckind[q], cidx[q], casm[q], cdir[q] = C_LOCKUP, li, MI[m.rl + li, 0], MI[m.rl + li, 1]
        q += 1
    for k in range(n):
        ckind[q], cidx[q], casm[q], cdir[q] = C_STALL, k, k, 0
        q += 1
    for c in range(nc):
        ckind[q], cidx[q], casm[q], cdir[q] = C_TOUCH, c, -1, -1
        q += 1
        ckind[q], cidx[q], casm[q], cdir[q] = C_PART, c, -1, 1
        q += 1
    for i in range(nmk):
        ckind[q], cidx[q], casm[q], cdir[q] = C_MARK, i, -1, MI[m.rh + i, 1]
        q += 1
    for k in range(n):
        ckind[q], cidx[q], casm[q], cdir[q] = C_RELEASE, -1, k, 1
        q += 1
    marked = np.zeros(nmk, np.bool_)
    side = np.zeros(ncond)  # forced start side after an event (0: none)
    gs = np.zeros(ncond)
    ge = np.zeros(ncond)
    active = np.zeros(ncond, np.bool_)
    onehot = np.zeros(ncond, np.bool_)
    gi = np.zeros(ncond)
    # ---- start on a stop / latch state
    refresh(m, p, w, y)
    for i in range(m.nmk):  # travel marks are measured from the start, stops absolute
        ch = MI[m.rh + i, 0]
        w.mk_base[i] = 0.0 if MI[m.rh + i, 2] else w.vals[MI[m.rk + ch, 0], MI[m.rk + ch, 1]]
    for s in range(ns):
        k = MI[m.rs + s, 0]
        g0 = w.vals[k, MI[m.rs + s, 1]] - s_par[s, 3]
        armed[s] = s_par[s, 2] == 0.0
        if armed[s] and g0 < -1e-12:
            return ST_START, nev, 0.0, y, 0
        if not armed[s] and g0 >= 0:
            armed[s] = True
    dy0 = np.zeros(ny)
    k1 = np.zeros(ny)
    k2 = np.zeros(ny)
    k3 = np.zeros(ny)
    k4 = np.zeros(ny)
    k5 = np.zeros(ny)
    k6 = np.zeros(ny)
    k7 = np.zeros(ny)
    yt = np.zeros(ny)
    y1 = np.zeros(ny)
    q2, q3, q4, q5, q6, q7, yq = (np.zeros(ny), np.zeros(ny), np.zeros(ny), np.zeros(ny),
                                  np.zeros(ny), np.zeros(ny), np.zeros(ny))
    yi = np.zeros(ny)
    yprev = np.zeros(ny)
    yt2 = np.zeros((n, 1))
    t = 0.0
    tf = p.tf
    status = ST_TEND
    released_now = np.zeros(n, np.bool_)
    h = 0.0
    steps = 0
    E0 = 0.0
    first_piece = True
    e_imp = 0.0
    integrated = False
    err_old = 1e-4  # the step-size controller's memory: the last accepted error norm
    rejected = False  # and whether a trial was rejected since
    fixed = p.h_fixed > 0.0  # the fixed-step RK4 stepper (else adaptive Dormand–Prince)
    halved = False  # a fixed step halved after a stage left the tables
    for _round in range(p.max_events):
        # ---- held / stalled assemblies at zero speed
        for k in range(n):
            if released_now[k]:
                continue
            if MI[m.ra + k, 13] and friction and y[n + k] == 0.0 and not w.held[k]:
                sticks, Mabs, cap = stick_check(m, p, w, y, k)
                if sticks:
                    w.held[k] = True
                    held_stop[k] = -1
                    if nev < MAX_EV:
                        ev_kind[nev] = EV_STUCK if t == 0.0 else EV_STALLED
                        ev_idx[nev] = k
                        ev_t[nev] = t
                        _put_row(ev_y, nev, y)
                        ev_v[nev] = cap - Mabs
                        nev += 1
                else:
                    w.direction[k] = 1.0 if moment_nofric(m, p, w, y, k) > 0 else -1.0
            elif y[n + k] != 0.0:
                w.direction[k] = 1.0 if y[n + k] > 0 else -1.0
        for k in range(n):
            released_now[k] = False
        allheld = True
        for k in range(n):
            if not w.held[k]:
                allheld = False
        if allheld:
            status = (ST_STUCK if not integrated else ST_STALLED) if held_stop[0] == -1 \
                else ST_REST
            break
        # ---- active conditions and their start values (on the tables and moments of
        # the first derivative's evaluation, here)
        Vs, st = forces(m, p, w, y, friction, 1 if friction else 0, dy0, np.bool_(True))
        for i in range(ncond):
            kd = ckind[i]
            ka = casm[i]
            act = True
            if ka >= 0 and w.held[ka] and kd != C_RELEASE:
                act = False
            if kd == C_IMPACT and not armed[cidx[i]]:
                act = False
            if kd == C_ARM and (armed[cidx[i]] or s_par[cidx[i], 2] == 0.0):
                act = False
            if kd == C_STALL and not (MI[m.ra + ka, 13] and friction):
                act = False
            if kd == C_MARK and marked[cidx[i]]:
                act = False
            if kd == C_RELEASE:
                if not w.held[ka]:
                    act = False
                else:
                    cidx[i] = held_stop[ka]
            active[i] = act
        cond_all(m, p, w, y, active, ckind, cidx, casm, gs)
        for i in range(ncond):
            if active[i]:
                if side[i] != 0.0:
                    gs[i] = side[i] * 1e-300
                elif gs[i] == 0.0:
                    if ckind[i] == C_STALL:
                        gs[i] = w.direction[casm[i]] * 1e-300
                    elif cdir[i] != 0:
                        gs[i] = -cdir[i] * 1e-300
        for i in range(ncond):
            side[i] = 0.0
        # ---- E0 and the first derivative (evaluated above)
        if st == 1:
            return ST_RANGE, nev, t, y, steps
        if st == 2:
            return ST_SELFLOCK, nev, t, y, steps
        _record(rec_t, rec_y, rec_dy, rec_m, rec_n, t, y, dy0, w, n, nc, e_imp, np.bool_(True))
        if first_piece:
            T0 = 0.0
            for k in range(n):
                T0 += 0.5 * w.Ivec[k] * y[n + k] ** 2
            E0 = T0 + Vs
            track[2] = E0
            first_piece = False
        if h == 0.0 and not fixed:
            h = _first_step(m, p, w, friction, y, dy0, yt, k2)
        # ---- steps up to the next event
        fired_t = -1.0
        ended = False
        while True:
            if t >= tf:
                ended = True
                break
            if fixed and not halved:
                h = p.h_fixed
            if h > tf - t:
                h = tf - t
            if h > 0.02 * tf and not fixed:
                h = 0.02 * tf
            if steps > p.max_steps:
                return ST_MAXSTEP, nev, t, y, steps
            if (steps & 63) == 0 and w.stop[0] != 0:
                return ST_WALL, nev, t, y, steps
            for i in range(ny):
                k1[i] = dy0[i]
            if fixed:
                err, st = _rk4_step(m, p, w, friction, y, h, k1, k2, k3, k4, k7, yt, y1)
                if st == 0:  # the fixed step's state blew up: no step control to catch it
                    for i in range(ny):
                        if not math.isfinite(y1[i]):
                            return ST_FAILED, nev, t, y, steps
            else:
                err, st = _dp_step(m, p, w, friction, y, h, k1, k2, k3, k4, k5, k6, k7, yt,
                                   y1)
            steps += 1
            if st == 2 or not (err <= 1.0) or st == 1:
                if st == 1 and h < 1e-14 * max(1.0, t):
                    return ST_RANGE, nev, t, y, steps
                if st == 2 and h < 1e-14 * max(1.0, t):
                    return ST_SELFLOCK, nev, t, y, steps
                fac = 0.9 * err ** -0.2 if err > 0 and math.isfinite(err) else 0.2
                if fac < 0.2 or st != 0:  # a trial beyond the tables (or self-locking) shrinks
                    fac = 0.2
                if fixed:  # RK4 halves its step (and takes the full step again after)
                    fac = 0.5
                    halved = True
                h *= fac
                rejected = True
                if h < 1e-15 * max(1.0, t):
                    return ST_FAILED, nev, t, y, steps
                continue
            integrated = True
            # ---- event detection on the accepted step
            tmin = 2.0 * tf + 1.0
            anyc = False
            cond_all(m, p, w, y1, active, ckind, cidx, casm, ge)
            for i in range(ncond):
                if not active[i]:
                    continue
                g1 = ge[i]
                g0 = gs[i]
                d = cdir[i]
                cr = False
                if d < 0:
                    cr = g0 > 0 and g1 <= 0
                elif d > 0:
                    cr = g0 < 0 and g1 >= 0
                else:
                    cr = (g0 > 0 and g1 <= 0) or (g0 < 0 and g1 >= 0)
                if cr:
                    anyc = True
            if anyc:
                # locate each crossing on the Hermite interpolant (Illinois)
                for i in range(ncond):
                    if not active[i]:
                        continue
                    g0, g1 = gs[i], ge[i]
                    d = cdir[i]
                    cr = (g0 > 0 and g1 <= 0) if d < 0 else (
                        (g0 < 0 and g1 >= 0) if d > 0 else (
                            (g0 > 0 and g1 <= 0) or (g0 < 0 and g1 >= 0)))
                    if not cr:
                        ge[i] = math.nan
                        continue
                    a_, b_ = 0.0, 1.0
                    fa, fb = g0, g1
                    sidek = 0
                    stopc = ckind[i] == C_MARK and MI[m.rh + cidx[i], 2] == 1
                    for _it in range(100):
                        s = 0.5 * (a_ + b_) if fb == fa else b_ - fb * (b_ - a_) / (fb - fa)
                        if not (s > a_ and s < b_):
                            s = 0.5 * (a_ + b_)
                        if stopc and fixed:
                            _rk4_step(m, p, w, friction, y, s * h, k1, q2, q3, q4, q7, yq, yi)
                        elif stopc:
                            # a stop condition: on the state a step of length s h lands
                            # on, so that the event's state (landed on by such a step,
                            # below) lies on the condition's level, not O(h⁴) off it
                            _dp_step(m, p, w, friction, y, s * h, k1, q2, q3, q4, q5, q6,
                                     q7, yq, yi)
                        else:
                            _hermite(y, k1, y1, k7, h, s, yi)
                        if ckind[i] == C_RELEASE:
                            refresh(m, p, w, yi)
                            onehot[i] = True
                            cond_all(m, p, w, yi, onehot, ckind, cidx, casm, gi)
                            onehot[i] = False
                            fs = gi[i]
                        else:
                            fs = cond_one(m, p, w, yi, i, ckind, cidx, casm)
                        # the near end keeps the side before the event (fa ≠ 0); a
                        # value exactly on the level counts as crossed (the detection's
                        # rule), so the search goes on (by bisection once fb is 0) to
                        # the earliest instant on the event's side
                        if fs != 0 and (fs > 0) == (fa > 0):
                            a_, fa = s, fs
                            if sidek == 1:
                                fb *= 0.5
                            sidek = 1
                        else:
                            b_, fb = s, fs
                            if sidek == -1:
                                fa *= 0.5
                            sidek = -1
                        if (b_ - a_) * h <= 1e-14 * max(1.0, t):
                            break
                    # the root: the far end of the bracket (on the event's side)
                    ge[i] = t + b_ * h
                    if ge[i] < tmin:
                        tmin = ge[i]
                fired_t = tmin
                # land on the event with a Runge–Kutta step of its own (the interpolant
                # located it; the state there gets the step's accuracy)
                if fixed:
                    _rk4_step(m, p, w, friction, y, tmin - t, k1, k2, k3, k4, k7, yt, yi)
                    halved = False
                else:
                    _dp_step(m, p, w, friction, y, tmin - t, k1, k2, k3, k4, k5, k6, k7, yt,
                             yi)
                _record(rec_t, rec_y, rec_dy, rec_m, rec_n, tmin, yi, k7, w, n, nc, e_imp,
                        np.bool_(False))
                _stages(rec_k, rec_n, k1, k2, k3, k4, k5, k6, k7)
                T = 0.0  # the kinetic energy on arrival (before an impact takes it)
                for k in range(n):
                    T += 0.5 * w.Ivec[k] * (0.0 if w.held[k] else yi[n + k] ** 2)
                if track[0] < T:
                    track[0] = T
                if reactions:
                    _track_loads(m, p, w, yi, friction, track)
                # grow the step guess as after an accepted step
                h = h * _grow(err, err_old, rejected)
                err_old = max(err, 1e-4)
                rejected = False
                break
            # accept
            t += h
            for i in range(ny):
                yprev[i] = y[i]
                y[i] = y1[i]
                dy0[i] = k7[i]
            _record(rec_t, rec_y, rec_dy, rec_m, rec_n, t, y, dy0, w, n, nc, e_imp, np.bool_(False))
            _stages(rec_k, rec_n, k1, k2, k3, k4, k5, k6, k7)
            halved = False
            if p.lagged and friction:
                # the paper's scheme: the next step's friction loads are the ones the
                # reactions at this step's end give under this step's loads (the last
                # stage's, at y); a held assembly's joints carry none
                for j in range(m.nj):
                    w.Flast[j] = 0.0 if w.held[MI[m.rj + j, 0]] else w.Fnext[j]
                forces(m, p, w, y, friction, np.int64(1), dy0, np.bool_(True))
            for i in range(ncond):
                gs[i] = ge[i]
            # tracking at the step end (the last stage evaluated here)
            T = 0.0
            for k in range(n):
                T += 0.5 * w.Ivec[k] * (0.0 if w.held[k] else y[n + k] ** 2)
            if track[0] < T:
                track[0] = T
            # and the kinetic energy at the step's middle (interpolated state)
            _hermite(yprev, k1, y, k7, h, 0.5, yi)
            Tm = 0.0
            for k in range(n):
                if not w.held[k]:
                    interp(MI, MF, coef, m.ra, k, yi[k], np.int64(1), yt2)
                    Tm += 0.5 * yt2[k, 0] * yi[n + k] ** 2
            if track[0] < Tm:
                track[0] = Tm
            E = T + w.pw[1] + e_imp
            for i in range(2 * n, ny):
                E += y[i]
            if abs(E - E0) > track[1]:
                track[1] = abs(E - E0)
            if reactions:
                _track_loads(m, p, w, y, friction, track)
                _track_loads(m, p, w, yi, friction, track)  # the step's middle (above)
            h = h * _grow(err, err_old, rejected)
            err_old = max(err, 1e-4)
            rejected = False
        if ended:
            status = ST_TEND
            if nev < MAX_EV:
                ev_kind[nev], ev_idx[nev], ev_t[nev] = EV_TEND, 0, t
                _put_row(ev_y, nev, y)
                nev += 1
            break
        # ---- handle what fired at fired_t
        t = fired_t
        for i in range(ny):
            y[i] = yi[i]
        # which conditions fire at this instant (their own root within a tolerance)
        tol_t = 1e-12 * max(1.0, t) + 1e-13
        stop_run = False
        stop_cond = False
        impacted = np.zeros(n, np.bool_)
        for order in range(8):
            for i in range(ncond):
                if not active[i]:
                    continue
                r_ = ge[i]
                if r_ != r_ or r_ > fired_t + tol_t:
                    continue
                kd = ckind[i]
                want = (C_IMPACT, C_ARM, C_RELEASE, C_STALL, C_TOUCH, C_PART, C_MARK,
                        C_LOCKUP)[order]
                if kd != want:
                    continue
                k = casm[i]
                if kd == C_LOCKUP:
                    if nev < MAX_EV:
                        ev_kind[nev], ev_idx[nev], ev_t[nev] = EV_LOCKUP, cidx[i], t
                        _put_row(ev_y, nev, y)
                        nev += 1
                    stop_run = True
                elif kd == C_IMPACT and not impacted[k]:
                    impacted[k] = True
                    s = cidx[i]
                    interp(MI, MF, coef, m.ra, k, y[k], MI[m.ra + k, 3], w.vals)
                    gp = w.vals[k, MI[m.rs + s, 1] + 1]
                    I = w.vals[k, MI[m.ra + k, 4]]
                    w_in = y[n + k]
                    e = s_par[s, 0]
                    v_after = gp * (-e * w_in)
                    settle = abs(v_after) < s_par[s, 1]
                    if not settle:
                        y[n + k] = -e * w_in
                        forces(m, p, w, y, friction, 1 if friction else 0, k2, np.bool_(True))[1]
                        acc = gp * w.alpha[k]
                        settle = acc < 0 and 2.0 * abs(v_after) / -acc < 1e-6 * tf
                        y[n + k] = w_in
                    if settle:
                        e = 0.0
                    w_out = -e * w_in
                    loss = 0.5 * I * (w_in * w_in - w_out * w_out)
                    e_imp += loss
                    if nev < MAX_EV:
                        ev_kind[nev], ev_idx[nev], ev_t[nev] = EV_IMPACT, s, t
                        _put_row(ev_y, nev, y)
                        ev_v[nev] = loss
                        nev += 1
                    y[n + k] = w_out
                    side[i] = 1.0
                    if abs(gp * w_out) < s_par[s, 1]:
                        y[n + k] = 0.0
                        M = moment_nofric(m, p, w, y, k)
                        if gp * M <= 0:
                            w.held[k] = True
                            held_stop[k] = s
                            if nev < MAX_EV:
                                ev_kind[nev], ev_idx[nev], ev_t[nev] = EV_REST, s, t
                                _put_row(ev_y, nev, y)
                                nev += 1
                elif kd == C_ARM:
                    s = cidx[i]
                    armed[s] = True
                    if nev < MAX_EV:
                        ev_kind[nev], ev_idx[nev], ev_t[nev] = EV_LATCHED, s, t
                        _put_row(ev_y, nev, y)
                        nev += 1
                    for i2 in range(ncond):
                        if ckind[i2] == C_IMPACT and cidx[i2] == s:
                            side[i2] = 1.0
                elif kd == C_RELEASE and w.held[k]:
                    w.held[k] = False
                    released_now[k] = True
                    hs = held_stop[k]
                    held_stop[k] = -2
                    M = moment_nofric(m, p, w, y, k)
                    w.direction[k] = 1.0 if M >= 0 else -1.0
                    if nev < MAX_EV:
                        ev_kind[nev] = EV_RELEASE if hs >= 0 else EV_BREAKAWAY
                        ev_idx[nev], ev_t[nev] = (hs if hs >= 0 else k), t
                        _put_row(ev_y, nev, y)
                        nev += 1
                    if hs >= 0:
                        for i2 in range(ncond):
                            if ckind[i2] == C_IMPACT and cidx[i2] == hs:
                                side[i2] = 1.0
                elif kd == C_STALL and not w.held[k]:
                    y[n + k] = 0.0
                    if nev < MAX_EV:
                        ev_kind[nev], ev_idx[nev], ev_t[nev] = EV_STALL, k, t
                        _put_row(ev_y, nev, y)
                        nev += 1
                elif kd == C_TOUCH:
                    c = cidx[i]
                    rate = contact_gap(m, p, w, y, c)[1]
                    w.v_in[c] = max(abs(rate), c_par[c, 4])
                    side[i] = -1.0
                    if nev < MAX_EV:
                        ev_kind[nev], ev_idx[nev], ev_t[nev] = EV_TOUCH, c, t
                        _put_row(ev_y, nev, y)
                        ev_v[nev] = abs(rate)
                        nev += 1
                elif kd == C_PART:
                    c = cidx[i]
                    side[i] = 1.0
                    if nev < MAX_EV:
                        ev_kind[nev], ev_idx[nev], ev_t[nev] = EV_SEPARATION, c, t
                        _put_row(ev_y, nev, y)
                        nev += 1
                elif kd == C_MARK:
                    if MI[m.rh + cidx[i], 3]:  # a terminal stop condition ends the run
                        stop_run = True
                        stop_cond = True
                    elif MI[m.rh + cidx[i], 2]:  # a stop condition marks every crossing
                        side[i] = 1.0 if gs[i] < 0 else -1.0
                    else:  # a travel mark times its first crossing
                        marked[cidx[i]] = True
                    if nev < MAX_EV:
                        ev_kind[nev], ev_idx[nev], ev_t[nev] = EV_MARK, cidx[i], t
                        _put_row(ev_y, nev, y)
                        nev += 1
        # conditions that did not fire but sit exactly on zero keep their side
        for i in range(ncond):
            if active[i] and side[i] == 0.0 and ckind[i] in (C_TOUCH, C_PART):
                r_ = ge[i]
                if r_ == r_ and r_ <= fired_t + tol_t:
                    side[i] = float(cdir[i])
        if stop_run:
            status = ST_STOP if stop_cond else ST_LOCKUP
            break
    else:
        status = ST_MAXEV
    # final tracking: closure
    forces(m, p, w, y, np.bool_(False), np.int64(0), w.scratch, np.bool_(False))
    _record(rec_t, rec_y, rec_dy, rec_m, rec_n, t, y, w.scratch, w, n, nc, e_imp, np.bool_(True))
    return status, nev, t, y, steps


@njit(cache=True, error_model="numpy", boundscheck=False)
def report(m, p, w, y, e_len, e_force, e_pot, r_pot, c_gap, c_force, c_pot, vg, chans, kin):
    """Per-element state at y for the books and the responses: spring lengths (m),
    tensions (N) and potentials (J); torsion potentials; contact gaps (m), forces (N)
    and potentials; gravity potential per assembly; every channel's value; the kinetic
    energy of every body (J, in table order, per assembly)."""
    MI, MF, coef = m.MI, m.MF, m.coef
    e_par, r_par, c_par = p.e_par, p.r_par, p.c_par
    n = m.n
    omega = y[n:2 * n]
    for k in range(n):
        interp(MI, MF, coef, m.ra, k, y[k], MI[m.ra + k, 2], w.vals)
        vg[k] = w.vals[k, MI[m.ra + k, 6]]
    for e in range(m.ne):
        xa, ya, vxa, vya, _, _ = _point(MI, MF, m.rp, w.vals, MI[m.re + e, 2], omega)
        xb, yb, vxb, vyb, _, _ = _point(MI, MF, m.rp, w.vals, MI[m.re + e, 3], omega)
        dx, dy = xb - xa, yb - ya
        L = math.sqrt(dx * dx + dy * dy)
        e_len[e] = L
        if MI[m.re + e, 0] == 0:
            f, pot = spring_law(MI[m.re + e, 1], e_par[e, 0], e_par[e, 1], e_par[e, 2],
                                L - e_par[e, 1])
            e_force[e] = f
            e_pot[e] = pot
        else:
            rate = (dx * (vxb - vxa) + dy * (vyb - vya)) / L
            e_force[e] = e_par[e, 3] * rate
            e_pot[e] = 0.0
    for r_ in range(m.nr):
        k = MI[m.rr + r_, 1]
        ang = MF[m.rr + r_, 0] if k < 0 else w.vals[k, MI[m.rr + r_, 2]]
        r_pot[r_] = torsion_law(MI[m.rr + r_, 0], r_par[r_, 0], r_par[r_, 1], r_par[r_, 2],
                                ang, 0.0)[1]
    for c in range(m.nc):
        gap, rate = contact_gap(m, p, w, y, c)
        c_gap[c] = gap
        pen = -gap
        if pen > 0:
            kk, ne, chi = c_par[c, 0], c_par[c, 1], c_par[c, 2]
            kd = kk * pen ** ne
            f = kd * (1.0 + chi * (-rate) / w.v_in[c])
            c_force[c] = f if f > 0 else 0.0
            c_pot[c] = kk * pen ** (ne + 1.0) / (ne + 1.0)
        else:
            c_force[c] = 0.0
            c_pot[c] = 0.0
    for k in range(n):
        interp(MI, MF, coef, m.ra, k, y[k], MI[m.ra + k, 2], w.vals)
    for ch in range(m.nch):
        k = MI[m.rk + ch, 0]
        chans[ch, 0] = w.vals[k, MI[m.rk + ch, 1]]
        chans[ch, 1] = w.vals[k, MI[m.rk + ch, 1] + 1] * (0.0 if w.held[k] else omega[k])
    b = 0
    for k in range(n):
        om = 0.0 if w.held[k] else omega[k]
        for j in range(MI[m.ra + k, 18]):
            kin[b] = w.vals[k, MI[m.ra + k, 17] + j] * om * om
            b += 1
    return 0


@njit(cache=True, error_model="numpy", boundscheck=False)
def record_samples(m, p, w, friction, Y, MODE, A, LAM, FJ, LW, RT, e_len, e_force, e_pot,
                   r_pot, c_gap, c_force, c_pot, vg, chans, kin):
    """The recorded channels of a run at its samples, from the tables: sample i has the
    state Y[i] and the mode MODE[i] (held flags, directions, contact approach speeds, as
    the trajectory record's mode row).  Per sample and assembly k, A[i, k] = (generalized
    moment Mg with the couplings N·m or N, θ'' rad/s² or m/s² (0 where held), I, C, the
    friction moment M_f, the driver's reaction Mg + M_f − I θ'' − C θ'² of the solution);
    LAM[i] every assembly's multipliers (N or N·m), FJ[i] each joint's kinetic
    friction load (0 where the assembly is held or frictionless; with the lagged scheme
    the loads the step held, MODE[i]'s columns past the contacts' speeds), LW[i] the latch's
    wrench on each locked body (:func:`latch_wrench`), RT[i] each joint element's
    (relative angle rad, torque N·m); the rest per sample as :func:`report` gives them.
    Every quantity is the one :func:`forces` integrates (the multipliers consistent with
    the friction loads, want_lam 2)."""
    MI = m.MI
    n, nc = m.n, m.nc
    held = np.zeros(n, np.bool_)
    for i in range(Y.shape[0]):
        y = Y[i]
        for k in range(n):
            held[k] = MODE[i, k] > 0.5
            # an assembly with friction is evaluated as the exact engines record it even
            # where it is held: the kinetic friction solution at its state and direction
            w.held[k] = held[k] and not (friction and MI[m.ra + k, 13] == 1)
            w.direction[k] = MODE[i, n + k]
        for c in range(nc):
            w.v_in[c] = MODE[i, 2 * n + c]
        for j in range(MODE.shape[1] - 2 * n - nc):  # the lagged scheme's held loads
            w.Flast[j] = MODE[i, 2 * n + nc + j]
        forces(m, p, w, y, friction, np.int64(2), w.scratch, np.bool_(False))
        for k in range(n):
            om = 0.0 if w.held[k] else y[n + k]
            C = w.vals[k, MI[m.ra + k, 5]]
            a = w.alpha[k]
            Mf = w.Ivec[k] * a - (w.Mg[k] - C * om * om) if friction and MI[m.ra + k, 13] == 1 \
                else 0.0
            A[i, k, 0] = w.Mg[k]
            A[i, k, 1] = 0.0 if held[k] else a
            A[i, k, 2] = w.Ivec[k]
            A[i, k, 3] = C
            A[i, k, 4] = Mf
            A[i, k, 5] = w.Mg[k] + Mf - w.Ivec[k] * a - C * om * om
        for r in range(LAM.shape[1]):
            LAM[i, r] = w.lam[r]
        for j in range(m.nj):
            k = MI[m.rj + j, 0]
            FJ[i, j] = w.F[j] if friction and MI[m.ra + k, 13] == 1 else 0.0
        for k in range(n):
            w.held[k] = held[k]
        if m.nls:
            latch_wrench(m, p, w, y, LW[i])
        for r_ in range(m.nr):
            k = MI[m.rr + r_, 1]
            if k < 0:
                ang, wr = m.MF[m.rr + r_, 0], 0.0
            else:
                c = MI[m.rr + r_, 2]
                ang = w.vals[k, c]
                wr = w.vals[k, c + 1] * (0.0 if w.held[k] else y[n + k])
            RT[i, r_, 0] = ang
            RT[i, r_, 1] = torsion_law(MI[m.rr + r_, 0], p.r_par[r_, 0], p.r_par[r_, 1],
                                       p.r_par[r_, 2], ang, wr)[0]
        report(m, p, w, y, e_len[i], e_force[i], e_pot[i], r_pot[i], c_gap[i], c_force[i],
               c_pot[i], vg[i], chans[i], kin[i])
    return 0


@njit(cache=True, error_model="numpy", boundscheck=False)
def _solve_small(A, b):
    """x with A x = b for a small dense system (Gaussian elimination, partial pivoting;
    no LAPACK call, whose threads would spin beside the study's worker processes)."""
    n = b.shape[0]
    M = A.copy()
    x = b.copy()
    for c in range(n):
        piv = c
        for r in range(c + 1, n):
            if abs(M[r, c]) > abs(M[piv, c]):
                piv = r
        if piv != c:
            for k in range(n):
                M[c, k], M[piv, k] = M[piv, k], M[c, k]
            x[c], x[piv] = x[piv], x[c]
        d = M[c, c]
        if d == 0.0:
            d = 1e-300
        for r in range(c + 1, n):
            f = M[r, c] / d
            for k in range(c, n):
                M[r, k] -= f * M[c, k]
            x[r] -= f * x[c]
    for c in range(n - 1, -1, -1):
        acc = x[c]
        for k in range(c + 1, n):
            acc -= M[c, k] * x[k]
        x[c] = acc / (M[c, c] if M[c, c] != 0.0 else 1e-300)
    return x


@njit(cache=True, error_model="numpy", boundscheck=False, nogil=True)
def settle(m, p, w, eq, update, e_pre, r_pre, scale):
    """Start of an operation: the assemblies flagged in ``eq`` in static equilibrium
    (damped Newton on their moments without friction, the others at theta0), and with
    ``update`` the free lengths of the springs given by preload (e_pre / r_pre:
    preload, or NaN for a given free length) re-derived at that start until they
    settle.  Writes p.theta0 and the free lengths in p.e_par / p.r_par; returns the
    largest scaled residual."""
    MI, MF, coef = m.MI, m.MF, m.coef
    e_par, r_par = p.e_par, p.r_par
    n = m.n
    ne = m.ne
    nr = m.nr
    y = np.zeros(m.ny)
    for k in range(n):
        y[k] = p.theta0[k]
    idx = np.zeros(n, np.int64)
    ni = 0
    for k in range(n):
        if eq[k]:
            idx[ni] = k
            ni += 1
    for k in range(n):
        w.held[k] = False
    res = 0.0
    for outer in range(60):
        if update:
            change = 0.0
            for k in range(n):
                interp(MI, MF, coef, m.ra, k, y[k], MI[m.ra + k, 2], w.vals)
            zero = np.zeros(n)
            for e in range(ne):
                if MI[m.re + e, 0] != 0 or e_pre[e] != e_pre[e]:
                    continue
                xa, ya, _, _, _, _ = _point(MI, MF, m.rp, w.vals, MI[m.re + e, 2], zero)
                xb, yb, _, _, _, _ = _point(MI, MF, m.rp, w.vals, MI[m.re + e, 3], zero)
                L = math.sqrt((xb - xa) ** 2 + (yb - ya) ** 2)
                kk, gap, pre = e_par[e, 0], e_par[e, 2], e_pre[e]
                if MI[m.re + e, 1] == 0:
                    L0 = L - pre / kk
                else:
                    x = pre / kk if pre > 0 else 0.0
                    L0 = L - (x + gap) if MI[m.re + e, 1] == 1 else L + (x + gap)
                d = abs(L0 - e_par[e, 1])
                if d > change:
                    change = d
                e_par[e, 1] = L0
            for r_ in range(nr):
                if MI[m.rr + r_, 0] != 0 or r_pre[r_] != r_pre[r_]:
                    continue
                k = MI[m.rr + r_, 1]
                ang = MF[m.rr + r_, 0] if k < 0 else w.vals[k, MI[m.rr + r_, 2]]
                a0 = ang + r_pre[r_] / r_par[r_, 0]
                d = abs(a0 - r_par[r_, 1])
                if d > change:
                    change = d
                r_par[r_, 1] = a0
            if outer > 0 and change < 1e-13:
                break
        if ni == 0:
            break
        # damped Newton on the equilibrium assemblies
        R = np.zeros(ni)
        J = np.zeros((ni, ni))
        yy = y.copy()
        # (one evaluation gives every assembly's moment: forces at y, then w.Mg)
        for _it in range(60):
            refresh(m, p, w, y)
            for a in range(ni):
                R[a] = w.Mg[idx[a]] * scale[idx[a]]
            res = 0.0
            for a in range(ni):
                res = max(res, abs(R[a]))
            if res <= 1e-10:
                break
            for b in range(ni):
                kb = idx[b]
                dth = 1e-7 * scale[kb]
                for i in range(m.ny):
                    yy[i] = y[i]
                yy[kb] += dth
                refresh(m, p, w, yy)
                for a in range(ni):
                    J[a, b] = (w.Mg[idx[a]] * scale[idx[a]] - R[a]) / dth
            step = _solve_small(J, -R)
            lam = 1.0
            for _ls in range(30):
                for i in range(m.ny):
                    yy[i] = y[i]
                for b in range(ni):
                    yy[idx[b]] += lam * step[b]
                r2 = 0.0
                refresh(m, p, w, yy)
                for a in range(ni):
                    r2 = max(r2, abs(w.Mg[idx[a]] * scale[idx[a]]))
                if r2 < res:
                    break
                lam *= 0.5
            for b in range(ni):
                y[idx[b]] = yy[idx[b]]
        if not update:
            break
    for k in range(n):
        p.theta0[k] = y[k]
    return res
