"""The channel grammar: the names stop conditions, events and results refer to.

Parsing and checking a name against a mechanism is a model concern (this module);
evaluating a channel at a kinematic state is :mod:`toggledyn.kinematics.channels`.

Channel names:

* ``theta``, ``omega`` — the generalized coordinate (rad or m) and its rate;
* ``body.NAME.angle`` (rad), ``body.NAME.x``, ``body.NAME.y`` (CG, m);
* ``point.BODY.POINT.x`` / ``.y`` (m) — any named point, ``BODY`` may be ``ground``;
* ``spring.NAME.length`` (m, rad for a torsion spring), ``spring.NAME.force``
  (N tension, N·m for torques) — springs and dampers;
* ``joint.NAME.coordinate`` — a revolute joint's relative angle (rad, body b minus
  body a) or a prismatic joint's displacement (m).
"""

from __future__ import annotations

from dataclasses import dataclass

from toggledyn.errors import ModelError
from toggledyn.model.elements import (
    Damper,
    Mechanism,
    RotaryDamper,
    Spring,
    TorsionSpring,
)


@dataclass(frozen=True)
class Channel:
    """A parsed output channel: ``kind`` and its arguments."""

    name: str
    kind: str
    args: tuple[str, ...]


def parse_output(mech: Mechanism, name: str, where: str = "output") -> Channel:
    """Parse and check an output channel name against ``mech``."""
    parts = name.split(".") if isinstance(name, str) else []
    bad = ModelError(
        f"unknown output {name!r}; use theta, omega, body.NAME.angle|x|y, "
        "point.BODY.POINT.x|y, spring.NAME.length|force or joint.NAME.coordinate", where)
    if parts in (["theta"], ["omega"]):
        return Channel(name, parts[0], ())
    if len(parts) == 3 and parts[0] == "body":
        if parts[1] not in {b.name for b in mech.bodies} or parts[2] not in ("angle", "x", "y"):
            raise bad
        return Channel(name, "body", (parts[1], parts[2]))
    if len(parts) == 4 and parts[0] == "point":
        from toggledyn.model.validation import check_point

        check_point(mech, f"{parts[1]}.{parts[2]}", where)
        if parts[3] not in ("x", "y"):
            raise bad
        return Channel(name, "point", (parts[1], parts[2], parts[3]))
    if len(parts) == 3 and parts[0] == "spring":
        names = {f.name for f in mech.forces
                 if isinstance(f, Spring | Damper | TorsionSpring | RotaryDamper)}
        if parts[1] not in names or parts[2] not in ("length", "force"):
            raise bad
        return Channel(name, "spring", (parts[1], parts[2]))
    if len(parts) == 3 and parts[0] == "joint":
        if parts[1] not in {j.name for j in mech.joints} or parts[2] != "coordinate":
            raise bad
        return Channel(name, "joint", (parts[1],))
    raise bad
