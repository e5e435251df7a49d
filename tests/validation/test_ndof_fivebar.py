"""A two-degree-of-freedom five-bar linkage with two springs against an independent
Lagrange reference.

The reference is written here with numpy/scipy only (it imports nothing of
toggledyn): Lagrange's equations of the first kind in absolute body coordinates
(x, y, φ of each link), M q'' = Q + Φ_qᵀ λ with the revolute constraints Φ(q) = 0
differentiated twice (Φ_q q'' = γ), integrated by DOP853 at tight tolerances.  The
engine instead integrates the two independent crank angles with the mass matrix
built from the columns of its velocity map.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

# geometry (m), drawn at crank angles 100° and 80°: every body frame is the global frame
O1, O2 = np.array([0.0, 0.0]), np.array([0.1, 0.0])
A = 0.04 * np.array([np.cos(np.radians(100.0)), np.sin(np.radians(100.0))])
B = O2 + 0.04 * np.array([np.cos(np.radians(80.0)), np.sin(np.radians(80.0))])
_mid, _half = 0.5 * (A + B), 0.5 * np.linalg.norm(B - A)
P = _mid + np.array([0.0, np.sqrt(0.08 ** 2 - _half ** 2)])
S1, S2 = np.array([-0.05, 0.15]), np.array([0.2, -0.05])
K1, K2, L01, L02 = 400.0, 250.0, 0.05, 0.08  # springs ground.S1–link2.P, ground.S2–crank2.B
GRAV = np.array([0.0, -9.80665])
# bodies: (name, mass kg, inertia kg·m², cg, {point: global drawn position})
BODIES = [("crank1", 0.05, 2e-5, 0.5 * (O1 + A), {"O": O1, "A": A}),
          ("link1", 0.08, 6e-5, 0.5 * (A + P), {"A": A, "P": P}),
          ("link2", 0.08, 6e-5, 0.5 * (P + B), {"P": P, "B": B}),
          ("crank2", 0.05, 2e-5, 0.5 * (O2 + B), {"O": O2, "B": B})]
JOINTS = [("J1", None, "O1", 0, "O"), ("JA", 0, "A", 1, "A"), ("JP", 1, "P", 2, "P"),
          ("JB", 2, "B", 3, "B"), ("J2", None, "O2", 3, "O")]


def _vec(v: np.ndarray) -> str:
    return f"[{float(v[0])!r}, {float(v[1])!r}]"


def model_text() -> str:
    lines = ['schema_version = 1', 'name = "fivebar"', 'gravity = [0.0, -9.80665]',
             "[ground]", f"O1 = {_vec(O1)}", f"O2 = {_vec(O2)}", f"S1 = {_vec(S1)}",
             f"S2 = {_vec(S2)}"]
    for name, m, j, cg, pts in BODIES:
        pp = ", ".join(f"{k} = {_vec(v)}" for k, v in pts.items())
        lines += [f"[bodies.{name}]", f"mass = {m}", f"inertia = {j}", f"cg = {_vec(cg)}",
                  f"points = {{ {pp} }}"]
    for name, ba, pa, bb, pb in JOINTS:
        a = f"ground.{pa}" if ba is None else f"{BODIES[ba][0]}.{pa}"
        lines += [f"[joints.{name}]", 'type = "revolute"', f'a = "{a}"',
                  f'b = "{BODIES[bb][0]}.{pb}"']
    lines += ["[springs.s1]", 'a = "ground.S1"', 'b = "link2.P"', f"stiffness = {K1}",
              f"free_length = {L01}",
              "[springs.s2]", 'a = "ground.S2"', 'b = "crank2.B"', f"stiffness = {K2}",
              f"free_length = {L02}",
              "[[operations]]", 'name = "swing"', 'coordinate = "J1"', "theta0 = 0.0",
              't_end = 0.06', "[[operations.free_coordinates]]", 'coordinate = "J2"']
    return "\n".join(lines) + "\n"


def _rot(phi: float) -> np.ndarray:
    c, s = np.cos(phi), np.sin(phi)
    return np.array([[c, -s], [s, c]])


def lagrange_reference(t_out: np.ndarray) -> np.ndarray:
    """(crank1 angle, crank2 angle) at ``t_out`` from M q'' = Q + Φ_qᵀ λ, Φ_q q'' = γ."""
    nb = len(BODIES)
    m = np.concatenate([[b[1], b[1], b[2]] for b in BODIES])
    loc = [{k: v - b[3] for k, v in b[4].items()} for b in BODIES]  # CG-relative, drawn

    def rhs(_t: float, y: np.ndarray) -> np.ndarray:
        q, v = y[:3 * nb], y[3 * nb:]
        r = q.reshape(nb, 3)
        w = v.reshape(nb, 3)[:, 2]

        def point(i: int, name: str) -> tuple[np.ndarray, np.ndarray]:
            s = _rot(r[i, 2]) @ loc[i][name]
            return r[i, :2] + s, s
        Q = (m.reshape(nb, 3) * np.array([GRAV[0], GRAV[1], 0.0])).copy()
        for (bi, pn, anchor, k, L0) in ((2, "P", S1, K1, L01), (3, "B", S2, K2, L02)):
            p, s = point(bi, pn)
            d = p - anchor
            L = np.linalg.norm(d)
            F = -k * (L - L0) * d / L
            Q[bi, :2] += F
            Q[bi, 2] += s[0] * F[1] - s[1] * F[0]
        Jc = np.zeros((2 * len(JOINTS), 3 * nb))
        gam = np.zeros(2 * len(JOINTS))
        for row, (_n, ba, pa, bb, pb) in enumerate(JOINTS):
            for sign, bi, pn in ((1.0, ba, pa), (-1.0, bb, pb)):
                if bi is None:
                    continue
                _, s = point(bi, pn)
                Jc[2 * row:2 * row + 2, 3 * bi:3 * bi + 2] += sign * np.eye(2)
                Jc[2 * row:2 * row + 2, 3 * bi + 2] += sign * np.array([-s[1], s[0]])
                gam[2 * row:2 * row + 2] += sign * s * w[bi] ** 2
        n = 3 * nb
        K = np.zeros((n + len(gam), n + len(gam)))
        K[:n, :n] = np.diag(m)
        K[:n, n:] = -Jc.T
        K[n:, :n] = Jc
        acc = np.linalg.solve(K, np.concatenate((Q.ravel(), gam)))[:n]
        return np.concatenate((v, acc))
    q0 = np.concatenate([[b[3][0], b[3][1], 0.0] for b in BODIES])
    sol = solve_ivp(rhs, (0.0, t_out[-1]), np.concatenate((q0, np.zeros_like(q0))),
                    method="DOP853", rtol=1e-13, atol=1e-15, t_eval=t_out)
    assert sol.success
    return sol.y[[2, 11]]


@pytest.fixture(scope="module")
def fivebar(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("fivebar") / "fivebar.toml"
    path.write_text(model_text())
    return path


def test_two_dof_fivebar_matches_lagrange_reference(fivebar: Path) -> None:
    from toggledyn.dynamics.coupled import CoupledSettings, simulate_coupled
    from toggledyn.model.loader import load_model

    t_out = np.linspace(0.0, 0.06, 31)
    mech = load_model(fivebar)
    r = simulate_coupled(mech, "swing", friction="off",
                         settings=CoupledSettings(rtol=1e-12, atol=1e-14, t_out=tuple(t_out)))
    assert r.settings["degrees_of_freedom"] == {"J1": 2}
    ref = lagrange_reference(t_out)
    th1 = r.channels["assembly.J1.theta"]
    th2 = r.channels["assembly.J2.theta"]
    np.testing.assert_array_equal(r.t, t_out)
    assert np.ptp(ref[0]) > 0.3  # it really swings (rad)
    assert np.ptp(ref[1]) > 0.3
    assert np.max(np.abs(th1 - ref[0])) < 1e-8
    assert np.max(np.abs(th2 - ref[1])) < 1e-8
    # books: kinetic + spring + gravity energy constant (conservative model)
    E = r.channels["energy.total"]
    assert np.max(np.abs(r.channels["energy.closure"])) <= 1e-9 * np.ptp(
        r.channels["energy.kinetic"])
    assert np.max(np.abs(E - E[0])) <= 1e-9 * np.max(r.channels["energy.kinetic"])
