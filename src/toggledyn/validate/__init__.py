"""Validation of toggledyn against an independent multibody engine (Exudyn).

toggledyn integrates the generalized equation of motion I(θ) θ'' + C(θ) θ'² = M(θ)
built from exact kinematic coefficients.  Exudyn solves the full constrained
equations of motion in body coordinates (a differential-algebraic system with
Lagrange multipliers) — a different formulation, which is what makes the agreement
of the two an independent check.

* :mod:`toggledyn.validate.exudyn_model` converts a :class:`~toggledyn.Mechanism` and
  one of its operations into an Exudyn model and runs it;
* :mod:`toggledyn.validate.compare` runs both engines on the same motion and reports
  the largest differences;
* :mod:`toggledyn.validate.cli` is the ``toggledyn validate`` command;
* :mod:`toggledyn.validate.plots` draws the overlay plot (matplotlib, imported lazily).

Exudyn is an optional dependency (the ``validate`` extra): it is imported only inside
the functions that need it, so ``import toggledyn`` and ``import toggledyn.validate``
never load it.
"""

from __future__ import annotations

from toggledyn.validate.compare import Comparison, compare, exudyn_available, exudyn_version
from toggledyn.validate.exudyn_model import ExudynModel, ExudynResult, ExudynSettings, build

__all__ = [
    "Comparison",
    "ExudynModel",
    "ExudynResult",
    "ExudynSettings",
    "build",
    "compare",
    "exudyn_available",
    "exudyn_version",
]
