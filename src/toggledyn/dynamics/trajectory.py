"""A compiled run as a :class:`~toggledyn.result.SimulationResult` — the one result shape.

The kernel (:mod:`toggledyn.dynamics._kernel`) integrates a design from its tables and,
when asked, keeps its trajectory: every accepted step's end and every arrival at an
event as (t, y, y′, mode), with the step's stages.  :func:`result_of` turns that record
into the pieces the coupled engine produces (stretches of constant mode with a dense
output — here the Dormand–Prince continuous extension of each recorded step), its
events into the coupled engine's events (same kinds, names and data: impacts with
their speeds, loss and Rayleigh split, latching, rest and release, stall and stick,
touch and separation), and records the result's channels at the coupled engine's
samples and in its channel names.  The kernel records them itself
(:func:`~toggledyn.dynamics._kernel.record_samples`): at every sample the forces,
contact, friction, reaction and latch quantities it integrates, from the tables —
about 100× cheaper than the coupled engine's recorder, which solves the exact
kinematics and reactions at every sample and which stays available as the reference
(``recorder="exact"``, and where the tables do not carry a channel).  The two agree to
a few 1e-9 of each channel family's scale, the tables' accuracy
(tests/validation/test_table_recorder.py).
Consumers (the ledger, the breaker results, the plots) see one result type whichever
engine ran; ``settings["recorded_by"]`` says which recorder did.

Units: SI (s, rad or m, J).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from toggledyn.dynamics import _kernel as kern
from toggledyn.result import Event, SimulationResult

if TYPE_CHECKING:
    from toggledyn.dynamics.coupled import CoupledOperation
    from toggledyn.dynamics.tabulated import TabRun, TabulatedOperation


#: the Dormand–Prince 5(4) continuous extension (Dormand & Prince 1986, as in Hairer,
#: Nørsett & Wanner, *Solving ODEs I*, II.6): on a step of length h from y₀ with stages
#: K (7 × ny, the last one f at the step's end), y(t₀ + s h) = y₀ + h Kᵀ P [s, s², s³, s⁴]
_P = np.array([
    [1, -8048581381 / 2820520608, 8663915743 / 2820520608, -12715105075 / 11282082432],
    [0, 0, 0, 0],
    [0, 131558114200 / 32700410799, -68118460800 / 10900136933,
     87487479700 / 32700410799],
    [0, -1754552775 / 470086768, 14199869525 / 1410260304, -10690763975 / 1880347072],
    [0, 127303824393 / 49829197408, -318862633887 / 49829197408,
     701980252875 / 199316789632],
    [0, -282668133 / 205662961, 2019193451 / 616988883, -1453857185 / 822651844],
    [0, 40617522 / 29380423, -110615467 / 29380423, 69997945 / 29380423]])


#: the cubic Hermite interpolant of a fixed RK4 step in the same form: y(t₀ + s h) =
#: y₀ + h [f₀, f₁, Δ]ᵀ P [s, s², s³, s⁴] with f₀, f₁ the slopes at the step's ends (the
#: first and last stage) and Δ = (y₁ − y₀)/h the mean slope
_P_HERMITE = np.array([[1.0, -2.0, 1.0, 0.0], [0.0, -1.0, 1.0, 0.0], [0.0, 3.0, -2.0, 0.0]])


class _DenseDP5:
    """The kernel's dense output over one piece: the continuous extension of each of
    its accepted steps, from the records (t, y) and each step's stages K (of an RK4
    run, ``hermite``: the cubic Hermite interpolant through each step's ends and end
    slopes); ``self(ts)`` → states of shape (ny, len(ts)).  ``lag``: the friction loads
    each step held (the lagged scheme; one row per record, the step ending there)."""

    def __init__(self, t: np.ndarray, y: np.ndarray, K: np.ndarray, *,
                 hermite: bool = False, lag: np.ndarray | None = None) -> None:
        self.t, self.y, self.lag = t, y, lag
        if hermite:
            h = np.diff(t, prepend=t[0])
            mean = np.zeros_like(y)
            mean[1:] = (y[1:] - y[:-1]) / np.where(h[1:] > 0, h[1:], 1.0)[:, None]
            G = np.stack([K[:, 0], K[:, 6], mean], axis=1)  # (steps, 3, ny)
            self.Q = np.einsum("jsn,sp->jnp", G, _P_HERMITE)
        else:
            self.Q = np.einsum("jsn,sp->jnp", K, _P)  # per step: ny × 4 (ends at t[j])

    def _step(self, ts: np.ndarray) -> np.ndarray:
        """The index j of the step (ending at t[j]) each time in ``ts`` falls in."""
        return np.clip(np.searchsorted(self.t, ts, side="left"), 1, len(self.t) - 1)

    def __call__(self, ts: np.ndarray) -> np.ndarray:
        ts = np.atleast_1d(np.asarray(ts, float))
        t, y = self.t, self.y
        j = self._step(ts)
        h = t[j] - t[j - 1]
        s = np.where(h > 0, (ts - t[j - 1]) / np.where(h > 0, h, 1.0), 1.0)
        powers = np.stack([s, s**2, s**3, s**4], axis=-1)  # (m, 4)
        out = y[j - 1] + h[:, None] * np.einsum("mnp,mp->mn", self.Q[j], powers)
        exact = ts == t[j]
        out[exact] = y[j[exact]]
        return out.T

    def lag_at(self, ts: np.ndarray) -> np.ndarray:
        """The held friction loads (one row per time) of the steps the times fall in; at
        a step's end the next step's (the loads the reactions there give, as the
        single-assembly engine records them)."""
        assert self.lag is not None
        ts = np.atleast_1d(np.asarray(ts, float))
        return self.lag[np.clip(np.searchsorted(self.t, ts, side="right"), 1,
                                len(self.t) - 1)]


def _pieces(tab: TabulatedOperation, run: TabRun) -> list[Any]:
    from toggledyn.dynamics.coupled import _Piece

    assert run.trajectory is not None
    T, Y, _DY, MODE, K = run.trajectory
    n, nc = tab.n, tab.model.nc
    flag = 2 * n + nc + kern.REC_NEW
    hermite = float(run.params.h_fixed) > 0.0  # RK4 steps: Hermite, not DP5's extension
    lagged = bool(run.params.lagged)
    # a restart that changes neither the state nor the mode (after a travel mark, which
    # the kernel times as an event) continues the piece, as in the coupled engine
    same = np.r_[False, (T[1:] == T[:-1]) & np.all(Y[1:] == Y[:-1], axis=1)
                 & np.all(MODE[1:, :flag] == MODE[:-1, :flag], axis=1)]
    keep = ~(same & (MODE[:, flag] > 0.5))
    T, Y, MODE, K = T[keep], Y[keep], MODE[keep], K[keep]
    new = MODE[:, flag] > 0.5
    starts = [*list(np.flatnonzero(new)), len(T)]
    pieces = []
    for a, b in itertools.pairwise(starts):
        mode = MODE[a]
        held = [bool(mode[k] > 0.5) for k in range(n)]
        direction = mode[n:2 * n].copy()
        v_in = mode[2 * n:2 * n + nc].copy()
        e_imp = float(mode[2 * n + nc + kern.REC_EIMP])
        lag = MODE[a:b, flag + 1:] if lagged else None
        if b - a >= 2 and T[b - 1] > T[a]:
            sol = _DenseDP5(T[a:b], Y[a:b], K[a:b], hermite=hermite, lag=lag)
            pieces.append(_Piece(float(T[a]), float(T[b - 1]), sol, Y[a].copy(), direction,
                                 held, v_in, e_imp))
        else:
            pieces.append(_Piece(float(T[a]), float(T[a]), None, Y[a].copy(), direction,
                                 held, v_in, e_imp, lag=None if lag is None else lag[0]))
    return pieces


def _table_gap(tab: TabulatedOperation, k: int, si: int,
               hs: Any) -> Callable[[float], tuple[float, float]]:
    """Hard stop ``hs`` (stop row ``si`` of assembly k)'s gap (towards its allowed side,
    rad or m) and its coefficient d gap/dθ, from the tables."""
    sign, limit = (1.0, hs.min) if hs.min is not None else (-1.0, hs.max)
    col = int(tab._ints["s_col"][si])

    def gap(theta: float) -> tuple[float, float]:
        row = tab._row(k, theta)
        return float(row[col]) - sign * float(limit), float(row[col + 1])
    return gap


def _events(tab: TabulatedOperation, co: CoupledOperation, run: TabRun,
            exact: bool = True) -> list[Event]:
    """The kernel's events as the coupled engine reports them (see the module doc);
    an impact's inertia and gap coefficient from the exact provider, or (``exact``
    False) from the tables the kernel ran on."""
    from toggledyn.dynamics.coupled import _gap_fn, _impact

    n = tab.n
    coord = tab.assemblies
    stop_asm = {hs.name: k for k, hs in tab.s_list}
    stop_row = {hs.name: si for si, (_, hs) in enumerate(tab.s_list)}
    out: list[Event] = []
    for kind, name, t, y, v in run.events:
        if kind == "impact":
            k = stop_asm[name]
            hs = next(h for kk, h in tab.s_list if h.name == name)
            w_in = float(y[n + k])
            if exact:
                I = co.dyn[k].I(float(y[k]))
                gap = _gap_fn(co, k, hs)
            else:
                I = float(tab._row(k, float(y[k]))[int(tab._ints["col_I"][k])])
                gap = _table_gap(tab, k, stop_row[name], hs)
            e_in = 0.5 * I * w_in * w_in
            e = math.sqrt(max(0.0, 1.0 - v / e_in)) if e_in > 0 else 0.0
            if abs(e - hs.restitution) <= 1e-6 * max(1.0, hs.restitution):
                e = hs.restitution
            elif e <= 1e-6:
                e = 0.0
            out.append(_impact(co, k, hs, gap, t, y, restitution=e, inertia=I))
        elif kind == "latched":
            k = stop_asm[name]
            out.append(Event("latched", name, t, float(y[k]), float(y[n + k]),
                             f"latch {name} engaged", {"assembly": coord[k]}))
        elif kind == "rest":
            stop = name[len("rests on "):]
            k = stop_asm[stop]
            out.append(Event("rest", name, t, float(y[k]), 0.0,
                             f"{coord[k]} held against the stop", {"assembly": coord[k]}))
        elif kind == "release":
            if name.startswith("breaks away "):  # the kernel names the assembly
                k = coord.index(name[len("breaks away "):])
                name = "breaks away"
            else:
                k = stop_asm[name[len("leaves "):]]
            out.append(Event("release", name, t, float(y[k]), 0.0, f"{coord[k]} released",
                             {"assembly": coord[k]}))
        elif kind == "stall":
            k = coord.index(name)
            out.append(Event("stall", f"stall {name}", t, float(y[k]), 0.0,
                             "the coordinate's rate reached zero", {"assembly": name}))
        elif kind in ("stuck", "stalled"):
            k = coord.index(name)
            a = co.evaluate(y[:n], y[n:2 * n], friction=False).asm[k]
            _, Mabs, cap = co.kin[k].stick_check(a.ks, a.fe)
            out.append(Event(kind, f"{kind} {name}", t, float(y[k]), 0.0,
                             f"drive moment {Mabs:.6g} <= static friction capacity {cap:.6g}",
                             {"assembly": name, "drive_moment": Mabs, "static_capacity": cap,
                              "deficit": cap - Mabs}))
        elif kind == "touch":
            out.append(Event("touch", name, t, float(y[0]), float(y[n]),
                             f"contact {name} touches at {v:.6g} m/s",
                             {"approach_speed_m_s": v}))
        elif kind == "separation":
            out.append(Event("separation", name, t, float(y[0]), float(y[n]),
                             f"contact {name} separates", {}))
        elif kind == "lockup":
            out.append(Event("lockup", "lockup", t, float(y[0]), float(y[n])))
        elif kind in ("stop", "condition"):  # a stop condition: ends the run, or a mark
            out.append(Event("stop" if kind == "stop" else "mark", name, t, float(y[0]),
                             float(y[n])))
        elif kind == "t_end":
            out.append(Event("t_end", "t_end", t, float(y[0]), float(y[n])))
        # travel marks are the kernel's own timing aids: not events of the motion
    out.sort(key=lambda e: e.t)
    return out


def free_lengths_of(tab: TabulatedOperation, p: Any) -> dict[str, float]:
    """The free lengths (m) and free angles (rad) of the springs and torsion springs in
    the kernel parameters ``p`` of a design (as settled from the preloads by
    :meth:`TabulatedOperation.start`)."""
    from toggledyn.model.elements import Spring, TorsionSpring

    fl = {f.name: float(p.e_par[i, 1]) for i, f in enumerate(tab.e_list)
          if isinstance(f, Spring)}
    fl.update({f.name: float(p.r_par[i, 1]) for i, f in enumerate(tab.r_list)
               if isinstance(f, TorsionSpring)})
    return fl


def result_of(tab: TabulatedOperation, run: TabRun, co: CoupledOperation, *,
              n_out: int = 801, friction: str = "coupled",
              recorder: str = "table") -> SimulationResult:
    """The :class:`SimulationResult` of a kernel run that kept its trajectory
    (``tab.run(p, record=...)``); ``co`` is the coupled operation of the same design
    (its force laws and settled free lengths: the events' data, and the channels with
    ``recorder="exact"``); ``recorder``: :data:`RECORDERS`."""
    from toggledyn.dynamics.coupled import CoupledSettings, _record

    if run.trajectory is None:
        raise ValueError("the run kept no trajectory: run it with record > 0")
    co.set_free_lengths(free_lengths_of(tab, run.params))  # the kernel's settled start
    why = recorder_refusal(tab, recorder)
    pieces = _pieces(tab, run)
    events = _events(tab, co, run, exact=why is not None)
    status = run.status
    t = run.t_final
    if status in ("rest", "stuck", "stalled"):
        if status == "rest":
            msg = f"every assembly at rest at t = {t:.6g} s"
        else:
            msg = (f"{'does not start' if status == 'stuck' else 'stalled and sticks'}: "
                   f"static friction holds {tab.assemblies[0]} at t = {t:.6g} s")
        events.append(Event("rest", "rest", t, float(run.y_final[0]), 0.0, msg))
    elif status == "lockup":
        msg = f"stopped by lockup at t = {t:.6g} s"
    elif status == "max_events":
        msg = f"ended after the event limit at t = {t:.6g} s (a decaying oscillation)"
    else:
        msg = f"reached t_end = {run.params.tf:g} s"
    h_fixed = float(run.params.h_fixed)
    opt = CoupledSettings(rtol=float(run.params.rtol), atol=float(run.params.atol),
                          n_out=n_out, method="RK4" if h_fixed > 0 else "DOP853",
                          dt=h_fixed if h_fixed > 0 else None)
    if why is None:
        res = _record_tables(tab, run, co, opt, pieces, events, status, msg, friction)
    else:
        res = _record(co, opt, pieces, events, status, msg, float(run.params.tf), friction)
    res.settings.update({"engine": "tabulated", "provider": "table",
                         "recorded_by": "exact" if why is not None else TABLE_PROVIDER,
                         "integrator": "kernel-rk4" if h_fixed > 0 else "kernel-dopri5",
                         "table_nodes": len(tab.grids[0]), "steps": run.steps,
                         "tables": "periodic" if any(tab.periodic) else "range"})
    if h_fixed > 0:  # the fixed step (s); no error control: the tolerances do not apply
        res.settings.update({"dt": h_fixed, "rtol": None, "atol": None})
    if any(tab.periodic):  # which assemblies' tables were one periodic turn
        res.settings["periodic_tables"] = [c for c, per in zip(tab.assemblies, tab.periodic,
                                                               strict=True) if per]
    if why is not None and recorder != "exact":
        res.settings["recorder_refused"] = why
    return res


#: the recorders of a compiled run: ``table`` — the kernel evaluates every channel
#: from the tables at the samples (the same force, contact, friction and reaction
#: quantities it integrates); ``exact`` — the coupled engine's recorder, a position
#: solve and an exact evaluation at every sample (the reference, about 100× dearer)
RECORDERS = ("table", "exact")


def recorder_refusal(tab: TabulatedOperation, recorder: str = "table") -> str | None:
    """None when ``tab``'s runs are recorded from the tables with ``recorder``
    (:data:`RECORDERS`), else why they are recorded by the exact provider, as a
    phrase: asked for, or a load the tables do not carry (the latch load of a body
    locked by a prismatic joint)."""
    if recorder not in RECORDERS:
        raise ValueError(f"recorder must be one of {', '.join(RECORDERS)}; got {recorder!r}")
    if recorder == "exact":
        return "the exact recorder was asked for"
    if not tab.latch_ok:
        return "a locked body's latch load through a prismatic joint is not tabulated"
    out = tab.op.output
    if out is not None and out != "theta" and output_is_geometric(tab.mech, out) \
            and out not in tab.channels:
        return f"the output channel {out!r} is not tabulated"
    return None


def _element_channels(ch: dict[str, np.ndarray], name: str,
                      where: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]],
                      contact: bool) -> None:
    """A coupling element's channels, as the exact recorder names them: a contact's
    gap (m), force (N) and potential (J); a spring's or damper's length, force and
    potential."""
    length, force, pot = where[name]
    kind = "contact" if contact else "spring"
    ch[f"{kind}.{name}.{'gap' if contact else 'length'}"] = length.copy()
    ch[f"{kind}.{name}.force"] = force.copy()
    ch[f"energy.element.{name}"] = pot.copy()


def output_is_geometric(mech: Any, name: str) -> bool:
    """Whether channel ``name`` of ``mech`` is geometric (a body's, point's or joint's
    coordinate: the tables can carry it) rather than a recorded force or energy
    channel."""
    from toggledyn.kinematics.channels import parse_output

    return parse_output(mech, name).kind in ("body", "point", "joint")


def record_arrays(tab: TabulatedOperation, m: int
                  ) -> tuple[tuple[np.ndarray, ...], tuple[np.ndarray, ...]]:
    """The output arrays of :func:`toggledyn.dynamics._kernel.record_samples` for
    ``m`` samples of ``tab``'s runs: (A, LAM, FJ, LW, RT, E3, R1, C3, VG, CH, KIN) and
    the argument list the kernel takes after the samples' states and modes (E3 and C3
    hold three per-sample arrays each: lengths or gaps, forces, potentials)."""
    n, nc, nj = tab.n, tab.model.nc, tab.model.nj
    ne, nr = len(tab.e_list), len(tab.r_list)
    nlam = int(np.sum(tab._ints["nlam"]))
    A = np.zeros((m, n, 6))
    LAM = np.zeros((m, max(nlam, 1)))
    FJ = np.zeros((m, max(nj, 1)))
    LW = np.zeros((m, max(len(tab.latch_bodies), 1), 3))
    RT = np.zeros((m, max(nr, 1), 2))
    E3 = np.zeros((3, m, ne))
    R1 = np.zeros((m, nr))
    C3 = np.zeros((3, m, nc))
    VG = np.zeros((m, n))
    CH = np.zeros((m, len(tab.channels), 2))
    KIN = np.zeros((m, len(tab.body_names)))
    return ((A, LAM, FJ, LW, RT, E3, R1, C3, VG, CH, KIN),
            (A, LAM, FJ, LW, RT, E3[0], E3[1], E3[2], R1, C3[0], C3[1], C3[2], VG, CH, KIN))


def compile_recorder(tab: TabulatedOperation, p: Any) -> None:
    """Compile (or load) the kernel's recorder for ``tab``'s runs with parameters ``p``
    without recording anything: a call on no samples (see
    :mod:`toggledyn.dynamics.warm`)."""
    w = tab.work()
    ny = tab.model.ny
    args = record_arrays(tab, 0)[1]
    kern.record_samples(tab.model, p, w, np.bool_(True), np.zeros((0, ny)),
                        np.zeros((0, 2 * tab.n + tab.model.nc)), *args)
    tab._report(p, w, np.zeros(ny))


def _record_tables(tab: TabulatedOperation, run: TabRun, co: CoupledOperation, opt: Any,
                   pieces: list[Any], events: list[Event], status: str, msg: str,
                   friction: str) -> SimulationResult:
    """The result of a kernel run with every channel evaluated by the kernel from the
    tables (:func:`toggledyn.dynamics._kernel.record_samples`) at the samples the
    coupled engine's recorder takes (:func:`toggledyn.dynamics.coupled._samples`), in
    its channel names and units; body poses from the tables' node configurations
    (:meth:`TabulatedOperation.poses`)."""
    from toggledyn.dynamics.coupled import _result, _samples
    from toggledyn.model.elements import Contact

    ts, Y, rows_p = _samples(pieces, events, opt)
    m_ = len(ts)
    n, nc = tab.n, tab.model.nc
    # each sample's mode is its piece's: one row per piece, gathered by the samples
    index = {id(pc): j for j, pc in enumerate(pieces)}
    which = np.fromiter((index[id(pc)] for pc in rows_p), np.int64, m_)
    modes = np.empty((len(pieces), 2 * n + nc))
    for j, pc in enumerate(pieces):
        modes[j, :n] = pc.held
        modes[j, n:2 * n] = pc.direction
        modes[j, 2 * n:] = pc.v_in
    MODE = modes[which]
    if run.params.lagged:  # and each sample's friction loads: the ones its step held
        lag = np.empty((m_, tab.model.nj))
        for j, pc in enumerate(pieces):
            sel = np.flatnonzero(which == j)
            if sel.size:
                lag[sel] = pc.sol.lag_at(ts[sel]) if pc.sol is not None else pc.lag
        MODE = np.hstack([MODE, lag])
    p, w = run.params, tab.work()
    (A, LAM, FJ, LW, RT, E3, R1, C3, VG, CH, KIN), args = record_arrays(tab, m_)
    kern.record_samples(tab.model, p, w, np.bool_(friction != "off"),
                        np.ascontiguousarray(Y.T), MODE, *args)
    held = MODE[:, :n] > 0.5
    ch: dict[str, np.ndarray] = {}
    # every element's (length or gap, force, potential) over the samples
    where = {f.name: (E3[0][:, e], E3[1][:, e], E3[2][:, e]) for e, f in enumerate(tab.e_list)}
    where.update({f.name: (RT[:, r_, 0], RT[:, r_, 1], R1[:, r_])
                  for r_, f in enumerate(tab.r_list)})
    where.update({f.name: (C3[0][:, c], C3[1][:, c], C3[2][:, c])
                  for c, f in enumerate(tab.c_list)})
    T_total = KIN.sum(axis=1)
    b0 = 0
    for k, part in enumerate(co.parts):
        coord = part.coordinate
        om = np.where(held[:, k], 0.0, Y[n + k])
        ch[f"assembly.{coord}.theta"] = Y[k].copy()
        ch[f"assembly.{coord}.omega"] = om
        ch[f"assembly.{coord}.alpha"] = A[:, k, 1].copy()
        ch[f"assembly.{coord}.I"] = A[:, k, 2].copy()
        ch[f"assembly.{coord}.M"] = A[:, k, 0].copy()
        q, h = tab.poses(k, Y[k])
        bodies = tab.layout[k]["bodies"]
        for j, b in enumerate(bodies):
            for col, c_ in enumerate(("x", "y", "angle")):
                ch[f"body.{b}.{c_}"] = q[:, 3 * j + col].copy()
            for col, c_ in enumerate(("vx", "vy", "omega")):
                ch[f"body.{b}.{c_}"] = h[:, 3 * j + col] * om
            ch[f"body.{b}.kinetic"] = KIN[:, b0 + j].copy()
        b0 += len(bodies)
        fs = co.dyn[k].forces
        for name in fs.spring_names:
            ch[f"spring.{name}.length"] = where[name][0].copy()
            ch[f"spring.{name}.force"] = where[name][1].copy()
        for f, _ in fs.items:
            ch[f"energy.element.{f.name}"] = where[f.name][2].copy()  # type: ignore[attr-defined]
        if "energy.gravity" not in ch:  # every assembly's, where the exact recorder has it
            ch["energy.gravity"] = VG.sum(axis=1)
        kin = co.kin[k]
        if kin.nj:
            off = int(tab._ints["lam_off"][k])
            lam = LAM[:, off:off + int(tab._ints["nlam"][k])]
            loads = kin.normal_loads(lam)
            j0 = int(co.joint_offset[k])
            for jx, jf in enumerate(kin.joints):
                r = kin.reaction(jf, lam.T).T
                names = ("x", "y") if jf.kind == "revolute" else ("normal", "moment")
                for c_, col in zip(names, range(2), strict=True):
                    ch[f"reaction.{jf.name}.{c_}"] = r[:, col].copy()
                ch[f"reaction.{jf.name}.magnitude"] = loads[:, jx]
                ch[f"friction.{jf.name}.load"] = FJ[:, j0 + jx].copy()
                ch[f"friction.{jf.name}.energy"] = Y[2 * n + 1 + nc + j0 + jx].copy()
            if k == 0:
                for sl, bname in enumerate(tab.latch_bodies):
                    W = LW[:, sl]
                    ch[f"latch.{bname}.fx"], ch[f"latch.{bname}.fy"] = W[:, 0], W[:, 1]
                    ch[f"latch.{bname}.moment"] = W[:, 2]
                    ch[f"latch.{bname}.magnitude"] = np.hypot(W[:, 0], W[:, 1])
                ch["drive_reaction"] = A[:, 0, 5].copy()
                ch["M_friction"] = A[:, 0, 4].copy()
        if k == 0:
            ch["I"], ch["C"], ch["M"] = A[:, 0, 2].copy(), A[:, 0, 3].copy(), A[:, 0, 0].copy()
    for c in co.couplings:  # after the assemblies' own, as the exact recorder has them
        _element_channels(ch, c.element.name, where, isinstance(c.element, Contact))
    for c, f in enumerate(tab.c_list):
        ch[f"contact.{f.name}.dissipated"] = Y[2 * n + 1 + c].copy()
    potential = ch["energy.gravity"] + E3[2].sum(axis=1) + R1.sum(axis=1) + C3[2].sum(axis=1)
    ch["energy.kinetic"] = T_total
    ch["energy.potential"] = potential
    ch["energy.total"] = T_total + potential
    ch["energy.dissipated"] = Y[2 * n].copy()
    ch["energy.contact"] = Y[2 * n + 1:2 * n + 1 + nc].sum(axis=0)
    ch["energy.friction"] = Y[2 * n + 1 + nc:].sum(axis=0)
    ch["energy.impact"] = np.array([pc.e_impact for pc in pieces], float)[which]
    mech = tab.mech
    wanted = [co.op.output] + ([pl.travel for pl in mech.breaker.poles]
                               if mech.breaker is not None else [])
    for out in wanted:
        if out is None or out in ch:
            continue
        if out == "theta":
            ch[out] = Y[0].copy()
            continue
        ch[out] = CH[:, tab.channels.index(out), 0].copy()
    return _result(co, opt, ts, Y, ch, A[:, 0, 1].copy(), events, status, msg,
                   float(run.params.tf), friction)


#: the provider :func:`channels_at` declares: channel values from the tables' splines
TABLE_PROVIDER = "table"


def states_at(tab: TabulatedOperation, run: TabRun, t: np.ndarray) -> np.ndarray:
    """The kernel's state y (shape ``(ny, len(t))``) at the times ``t`` (s) of a run that
    kept its trajectory, from the Dormand–Prince continuous extension of its recorded
    steps (the same pieces :func:`result_of` records from).  A time before the release
    (t < 0) takes the start state, a time after the run's end its final state; at an
    event's instant the state after the event is taken."""
    if run.trajectory is None:
        raise ValueError("the run kept no trajectory: run it with record > 0")
    ts = np.atleast_1d(np.asarray(t, float))
    out = np.empty((len(run.y_start), len(ts)))
    out[:, :] = np.asarray(run.y_final, float)[:, None]
    before = ts < 0.0
    out[:, before] = np.asarray(run.y_start, float)[:, None]
    pieces = _pieces(tab, run)
    starts = np.array([pc.t0 for pc in pieces])
    inside = ~before & (ts <= run.t_final)
    # the last piece that starts at or before each time (after an event: the new one)
    which = np.searchsorted(starts, ts, side="right") - 1
    for j, pc in enumerate(pieces):
        sel = np.flatnonzero(inside & (which == j))
        if not sel.size:
            continue
        if pc.sol is None:
            out[:, sel] = pc.y0[:, None]
        else:
            out[:, sel] = pc.sol(np.clip(ts[sel], pc.t0, pc.t1))
    return out


def channels_at(tab: TabulatedOperation, run: TabRun, names: list[str] | tuple[str, ...],
                t: np.ndarray) -> np.ndarray:
    """Channel values (SI: m or rad; shape ``(len(names), len(t))``) at the times ``t``
    (s) of a kernel run that kept its trajectory, provider :data:`TABLE_PROVIDER`: each
    assembly's coordinate from the dense output (:func:`states_at`), each channel from
    the cubic spline the tables hold of it over its assembly's coordinate (the tables
    reproduce the exact kinematics to about 2e-9 of each column's magnitude, the
    positions and travels far closer: :func:`toggledyn.dynamics.tabulated.table_errors`,
    :data:`~toggledyn.dynamics.tabulated.TABLE_TOL`).  ``names``: channels the tables
    carry (``tab.channels``: the breaker's pole travels and the channels the tables
    were built with), or ``"theta"`` (the first assembly's coordinate).  Costs
    microseconds per sample instead of the exact provider's position solve."""
    y = states_at(tab, run, t)
    out = np.empty((len(names), y.shape[1]))
    ints = tab._ints
    for r, name in enumerate(names):
        if name == "theta":
            out[r] = y[0]
            continue
        if name not in tab.channels:
            raise KeyError(f"channel {name!r} is not tabulated; tabulated: "
                           f"{', '.join(tab.channels) or 'none'}")
        ci = tab.channels.index(name)
        k = int(ints["ch_asm"][ci])
        out[r] = tab.column(k, int(ints["ch_col"][ci]), y[k])
    return out
