"""Reference cases with closed-form answers, built with toggledyn's Python API.

* :func:`offset_slider_crank` — an offset slider-crank driven by a constant crank
  torque; its slider position obeys the loop closure
  x(θ) = r cosθ + sqrt(l² − (r sinθ − e)²) at every instant (:func:`slider_x`).
* :func:`compound_pendulum` — a rigid body swinging about a ground pin under gravity;
  its large-amplitude period is T = 4 sqrt(L_eq/g) K(k), k = sin(θ₀/2), with the
  equivalent length L_eq = J_O/(m d) and K the complete elliptic integral of the first
  kind (:func:`pendulum_period`).  Source: L. D. Landau, E. M. Lifshitz, *Mechanics*,
  3rd ed., §11, Problem 1, and S. T. Thornton, J. B. Marion, *Classical Dynamics of
  Particles and Systems*, 5th ed., §4.4 "The plane pendulum" (the simple pendulum,
  T = 4 sqrt(l/g) K(sin(θ₀/2))).  The compound pendulum's equation J_O θ'' = −m g d sinθ
  is the simple pendulum's with l = J_O/(m d).  The release-to-bottom time is T/4.

All values SI (m, kg, s, rad).
"""

from __future__ import annotations

import math

from toggledyn.model.elements import (
    Body,
    Mechanism,
    Operation,
    Prismatic,
    Revolute,
    StopCondition,
    Torque,
)

G0 = 9.80665  # standard gravity, m/s²


def slider_x(theta: float, r: float, l: float, e: float) -> float:
    """Closed-form slider position (m) of the offset slider-crank at crank angle θ (rad):
    r cosθ + sqrt(l² − (r sinθ − e)²) (the branch with the slider right of the crank)."""
    s = r * math.sin(theta) - e
    return r * math.cos(theta) + math.sqrt(l * l - s * s)


def offset_slider_crank(r: float = 0.04, l: float = 0.12, e: float = 0.015,
                        torque: float = 0.3, theta0: float = 0.3,
                        t_end: float = 0.03) -> Mechanism:
    """An offset slider-crank: crank OB (length r, m) about the ground origin, rod BC
    (length l), slider C on a ground guide along x at height e; a constant crank torque
    (N·m, counter-clockwise) drives it from rest at crank angle ``theta0`` (rad) for
    ``t_end`` s.  Bodies: crank 50 g, rod 80 g, slider 200 g."""
    bx, by = r * math.cos(theta0), r * math.sin(theta0)
    cx = slider_x(theta0, r, l, e)
    psi = math.atan2(e - by, cx - bx)
    crank = Body("crank", 0.05, 0.05 * r * r / 12, cg=(r / 2, 0.0),
                 points={"O": (0.0, 0.0), "B": (r, 0.0)}, pose=(0.0, 0.0, theta0))
    rod = Body("rod", 0.08, 0.08 * l * l / 12, cg=(l / 2, 0.0),
               points={"B": (0.0, 0.0), "C": (l, 0.0)}, pose=(bx, by, psi))
    slider = Body("slider", 0.2, 2e-5, points={"C": (0.0, 0.0)}, pose=(cx, e, 0.0))
    return Mechanism(
        name="offset-slider-crank",
        bodies=(crank, rod, slider),
        joints=(Revolute("O", "ground.O", "crank.O"), Revolute("B", "crank.B", "rod.B"),
                Revolute("C", "rod.C", "slider.C"),
                Prismatic("guide", "ground.G", "slider.C", axis=(1.0, 0.0))),
        ground={"O": (0.0, 0.0), "G": (0.0, e)},
        forces=(Torque("drive", "crank", torque),),
        operations=(Operation("run", "O", theta0, t_end=t_end),),
        description="Offset slider-crank driven by a constant crank torque",
    )


def compound_pendulum(d: float = 0.2, mass: float = 0.5, inertia: float = 2e-3,
                      theta0: float = math.radians(120.0), g: float = G0) -> Mechanism:
    """A compound pendulum: CG at distance ``d`` (m) from a ground pin, ``mass`` kg,
    centroidal ``inertia`` kg·m², released from rest at swing angle ``theta0`` (rad from
    the downward vertical).  The operation's θ is the swing angle (offset π/2 on the body
    angle) and stops when θ first reaches 0 (t = T/4)."""
    body = Body("pendulum", mass, inertia, cg=(d, 0.0), points={"O": (0.0, 0.0)},
                pose=(0.0, 0.0, theta0 - math.pi / 2))
    return Mechanism(
        name="compound-pendulum",
        bodies=(body,),
        joints=(Revolute("O", "ground.O", "pendulum.O"),),
        ground={"O": (0.0, 0.0)},
        gravity=(0.0, -g),
        operations=(Operation("swing", "O", theta0, t_end=10.0, offset=math.pi / 2,
                              stops=(StopCondition("theta", 0.0, -1, name="bottom"),)),),
        description="Compound pendulum, large amplitude",
    )


def pendulum_period(d: float, mass: float, inertia: float, theta0: float,
                    g: float = G0) -> float:
    """Exact period (s) of the compound pendulum: 4 sqrt(L_eq/g) K(sin²(θ₀/2)) with
    L_eq = (J + m d²)/(m d); scipy's ``ellipk`` takes the parameter m = k²."""
    from scipy.special import ellipk

    L_eq = (inertia + mass * d * d) / (mass * d)
    return 4.0 * math.sqrt(L_eq / g) * float(ellipk(math.sin(theta0 / 2) ** 2))


def every_element_fourbar() -> Mechanism:
    """The bundled four-bar with one of every force element added: a constant force, a
    torque with reaction, a linear and a rotary damper, a preloaded torsion spring, a
    tension-only table spring and a linear spring from a locked body, and a torque on
    that locked body (which the latch holds)."""
    from dataclasses import replace

    import toggledyn as td

    mech = td.load_model("fourbar-toggle")
    latch = td.Body("latch", 0.1, 1e-5, points={"P": (0.01, 0.0)}, pose=(0.02, 0.09, 0.3))
    forces = (*mech.forces,
              td.Force("push", "coupler.C", fx=-2.0, fy=1.0),
              td.Torque("motor", "rocker", -0.05, reaction="crank"),
              td.Damper("dash", "ground.S", "rocker.C", 0.5),
              td.RotaryDamper("rd", "B", 1e-4),
              td.TorsionSpring("ts", "D", 0.2, preload=0.02),
              td.Spring("tab", "latch.P", "coupler.B", preload=5.0, mode="tension",
                        table=((0.0, 0.0), (0.01, 3.0), (0.03, 12.0))),
              td.Spring("lin", "latch.cg", "rocker.C", stiffness=100.0, free_length=0.05),
              td.Torque("held", "latch", 1.0, reaction="crank"))
    op = replace(mech.operations[0], locked=("latch",))
    return replace(mech, bodies=(*mech.bodies, latch), forces=forces, operations=(op,))
