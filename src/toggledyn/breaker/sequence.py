"""Operating sequences (O, C, O–C–O, …) run back to back.

Each operation starts from the state the previous one left (``start = "previous"``):
its locked bodies are held where they were, the moving bodies start where they came
to rest.  An operation declared with ``start = "declared"`` follows a *return* — the
charging motor recharges the closing spring and the trip latch resets, bringing the
linkage to the operation's declared start; the work of that return (the change of
every spring's energy between the previous end and the new start) is booked as
``return_work_J``, so the books of the whole sequence close.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from toggledyn.breaker.results import BreakerResults, breaker_of, breaker_results, open_positions
from toggledyn.errors import ModelError
from toggledyn.kinematics.system import rot
from toggledyn.model.elements import Mechanism
from toggledyn.result import SimulationResult


@dataclass(frozen=True)
class Step:
    """One operation of a sequence: its result, breaker results and the return work
    (J) done on the mechanism before it (0 when it starts from the previous state)."""

    letter: str
    operation: str
    result: SimulationResult
    breaker: BreakerResults
    return_work_J: float
    start_potential_J: float
    end_potential_J: float


@dataclass(frozen=True)
class SequenceResult:
    """The steps of a sequence and its overall energy books (J)."""

    steps: tuple[Step, ...]

    @property
    def residual_rel(self) -> float:
        """Largest closure residual of the steps' books."""
        return max(s.breaker.closure_residual_rel for s in self.steps)

    def as_dict(self) -> dict[str, Any]:
        return {"steps": [{"letter": s.letter, "operation": s.operation,
                           "return_work_J": s.return_work_J,
                           "start_potential_J": s.start_potential_J,
                           "end_potential_J": s.end_potential_J,
                           **s.breaker.as_dict()} for s in self.steps]}


def _final_poses(mech: Mechanism, result: SimulationResult) -> Mechanism:
    """``mech`` with every body drawn where ``result`` left it."""
    bodies = []
    for b in mech.bodies:
        kx = f"body.{b.name}.x"
        if kx not in result.channels:
            bodies.append(b)
            continue
        cg = np.array([result[kx][-1], result[f"body.{b.name}.y"][-1]])
        ang = float(result[f"body.{b.name}.angle"][-1])
        origin = cg - rot(ang) @ np.array(b.cg)
        bodies.append(replace(b, pose=(float(origin[0]), float(origin[1]), ang)))
    return replace(mech, bodies=tuple(bodies))


def _spring_potential(result: SimulationResult, k: int) -> float:
    return float(sum(v[k] for name, v in result.channels.items()
                     if name.startswith("energy.element.")))


def run_sequence(mech: Mechanism, sequence: str, *, friction: str = "coupled",
                 settings: Any = None, engine: str = "auto") -> SequenceResult:
    """Run ``sequence`` (letters ``O`` and ``C`` joined by ``-``, e.g. ``"O-C-O"``) on a
    breaker model; O and C are the ``[breaker]`` table's opening and closing operations.
    Every step runs on the engine :mod:`toggledyn.dynamics.engine` picks (``engine``):
    a step with a declared start from that start, a step that starts where the previous
    one left from that state (its coordinate where it was left, the assemblies that
    start in equilibrium settled from where they were left, the free lengths of the
    model's first operation).
    """
    from toggledyn.dynamics.coupled import CoupledOperation, CoupledSettings
    from toggledyn.dynamics.engine import simulate_operation
    from toggledyn.dynamics.tabulated import drawn_coordinates

    br = breaker_of(mech)
    letters = [s.strip().upper() for s in sequence.replace(",", "-").split("-") if s.strip()]
    if not letters or any(c not in ("O", "C") for c in letters):
        raise ModelError(f"a sequence is written with O and C joined by '-', e.g. 'O-C-O'; got "
                         f"{sequence!r}", "sequence")
    names = {"O": br.opening, "C": br.closing}
    for c in set(letters):
        if names[c] is None:
            raise ModelError(f"the [breaker] table names no {'opening' if c == 'O' else 'closing'}"
                             " operation", "sequence")
    base = CoupledOperation(mech, mech.operations[0], friction="off")
    free_lengths = base.free_lengths
    x_open = open_positions(mech)
    opt = settings or CoupledSettings()
    steps: list[Step] = []
    prev: SimulationResult | None = None
    prev_mech = mech
    for c in letters:
        op = mech.operation(names[c])
        if prev is None or op.start == "declared":
            m_used = mech
            r = simulate_operation(mech, op, settings=opt, friction=friction, engine=engine)
        else:  # the state the previous step left
            m_used = _final_poses(prev_mech, prev)
            left = drawn_coordinates(m_used, op)  # every assembly's coordinate there
            r = simulate_operation(mech, op, settings=opt, friction=friction, engine=engine,
                                   theta0s={op.coordinate: left[op.coordinate]},
                                   guesses={k: v for k, v in left.items()
                                            if k != op.coordinate},
                                   free_lengths=free_lengths)
        res = breaker_results(r, m_used, x_open=x_open,
                              kind="closing" if c == "C" else "opening")
        v0 = _spring_potential(r, 0)
        w_ret = 0.0 if prev is None else v0 - _spring_potential(prev, -1)
        steps.append(Step(c, op.name, r, res, w_ret, v0, _spring_potential(r, -1)))
        prev, prev_mech = r, m_used
    return SequenceResult(tuple(steps))
