"""The energy ledger of an operation, and the paper's energy books (its section 5).

:func:`ledger` reads a :class:`~toggledyn.result.SimulationResult`: the energy every
spring, load and gravity released (J, negative = stored), the kinetic energy of every
body at the end (eq. 6), the friction loss of every joint (eq. 7), every impact's loss
(eq. 10, per stop), the damper losses, and the residual of the books.

:class:`PaperBooks` is the paper's arithmetic on those terms, with its own names:

* E₁ energy released by the closing spring(s);
* E₂ energy stored in the opening spring(s);
* E₃ energy stored in the contact (pole) spring(s);
* E₄ = E₃ + E₆ "K.E. loss in the mechanism";
* E₅ friction loss;
* E₆ impact losses;
* E₇ = E₁ − (E₄ + E₅ + E₂) the energy margin;
* efficiency by eq. 5, (E₂ + E₃ + E₇)/E₁;
* the ratio the paper's Table 2 prints as efficiency, which Table 1's figures reproduce
  as (E₂ + E₃)/E₁ — eq. 5 and Table 2 disagree, and both are reported, named as such.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from toggledyn.model.elements import Mechanism
    from toggledyn.result import SimulationResult


@dataclass(frozen=True)
class PaperBooks:
    """The paper's section-5 energy arithmetic (all terms in J).

    ``E4`` defaults to E₃ + E₆ (the paper's definition); give it explicitly to use a
    figure read elsewhere (Table 1 prints a "total kinetic energy of mechanism" row).
    """

    E1: float
    E2: float
    E3: float
    E5: float
    E6: float
    E4_given: float | None = None

    @property
    def E4(self) -> float:
        """K.E. loss in the mechanism, E₃ + E₆ unless given."""
        return self.E3 + self.E6 if self.E4_given is None else self.E4_given

    @property
    def E7(self) -> float:
        """Energy margin E₁ − (E₄ + E₅ + E₂)."""
        return self.E1 - (self.E4 + self.E5 + self.E2)

    @property
    def margin_pct(self) -> float:
        """Energy margin as a percentage of E₁ (Table 2, row 2)."""
        return 100.0 * self.E7 / self.E1

    @property
    def efficiency_eq5_pct(self) -> float:
        """Efficiency by the paper's eq. 5: (E₂ + E₃ + E₇)/E₁, %."""
        return 100.0 * (self.E2 + self.E3 + self.E7) / self.E1

    @property
    def efficiency_table2_pct(self) -> float:
        """The ratio Table 2 prints as efficiency, (E₂ + E₃)/E₁, %."""
        return 100.0 * (self.E2 + self.E3) / self.E1

    def as_dict(self) -> dict[str, float]:
        return {"E1_J": self.E1, "E2_J": self.E2, "E3_J": self.E3, "E4_J": self.E4,
                "E5_J": self.E5, "E6_J": self.E6, "E7_J": self.E7,
                "energy_margin_pct": self.margin_pct,
                "efficiency_eq5_pct": self.efficiency_eq5_pct,
                "efficiency_table2_pct": self.efficiency_table2_pct}


@dataclass(frozen=True)
class Ledger:
    """Energy books of one simulated operation (J).

    ``released``: element name (and ``"gravity"``) → energy released from start to end
    (negative = stored); ``kinetic_end``: body → kinetic energy at the end, and
    ``kinetic_start`` in total; ``friction``: joint → loss; ``impacts``: stop → loss;
    ``dampers``: total damper loss; ``contacts``: contact → energy dissipated in a
    compliant contact; ``residual``: released − (ΔT + losses), and
    ``residual_rel`` relative to the energy released; ``roles``: element → role.
    """

    released: dict[str, float]
    kinetic_start: float
    kinetic_end: dict[str, float]
    friction: dict[str, float]
    impacts: dict[str, float]
    dampers: float
    roles: dict[str, str] = field(default_factory=dict)
    contacts: dict[str, float] = field(default_factory=dict)
    held: float = 0.0  # energy held at the start (stored + kinetic), J: the books' scale

    @property
    def total_released(self) -> float:
        return sum(self.released.values())

    @property
    def total_losses(self) -> float:
        return (sum(self.friction.values()) + sum(self.impacts.values()) + self.dampers
                + sum(self.contacts.values()))

    @property
    def residual(self) -> float:
        dT = sum(self.kinetic_end.values()) - self.kinetic_start
        return self.total_released - dT - self.total_losses

    @property
    def residual_rel(self) -> float:
        from toggledyn.result import BOOKS_RESOLUTION

        scale = max(abs(self.total_released), sum(abs(v) for v in self.released.values()),
                    self.kinetic_start, sum(self.kinetic_end.values()), self.total_losses,
                    BOOKS_RESOLUTION * self.held, 1e-300)
        return abs(self.residual) / scale

    def by_role(self, role: str) -> float:
        """Energy released by the springs of ``role`` (J)."""
        return sum(v for k, v in self.released.items() if self.roles.get(k) == role)

    def paper(self) -> PaperBooks:
        """The paper's books from this ledger: E₁ closing springs' release, E₂ / E₃ the
        energy stored in opening / contact springs, E₅ friction, E₆ every impact's loss
        (hard-stop impacts and the energy dissipated in compliant contacts)."""
        return PaperBooks(E1=self.by_role("closing"), E2=-self.by_role("opening"),
                          E3=-self.by_role("contact"), E5=sum(self.friction.values()),
                          E6=sum(self.impacts.values()) + sum(self.contacts.values()))

    def as_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "released_J": dict(self.released), "total_released_J": self.total_released,
            "kinetic_start_J": self.kinetic_start, "kinetic_end_J": dict(self.kinetic_end),
            "friction_J": dict(self.friction), "impacts_J": dict(self.impacts),
            "dampers_J": self.dampers, "contacts_J": dict(self.contacts),
            "residual_J": self.residual,
            "closure_residual_rel": self.residual_rel}
        if any(self.roles.values()) and self.by_role("closing") > 0:
            out["paper"] = self.paper().as_dict()
        return out


def books_ledger(mech: Mechanism, potential_start: Mapping[str, float],
                 potential_end: Mapping[str, float], kinetic_start: float,
                 kinetic_end: Mapping[str, float], friction: Mapping[str, float],
                 impacts: Iterable[tuple[str, float]], dampers: float,
                 contacts: Mapping[str, float]) -> Ledger:
    """The energy ledger of one run from its books, whichever engine kept them (the one
    construction of a :class:`Ledger`): the potential energy of each force element and
    compliant contact, and of ``"gravity"``, at the start and at the end (J; each
    releases start − end; gravity is listed only when it changed), the kinetic energy at
    the start (J) and of each body at the end (J), the friction loss of each joint (J),
    the loss of every impact as (name, J) pairs (summed by name), the dampers'
    dissipation (J) and each contact's dissipation (J).  The books' scale ``held`` is the
    energy held at the start, |potential| + kinetic (J)."""
    from toggledyn.model.elements import Spring

    released = {k: float(v) - float(potential_end[k]) for k, v in potential_start.items()
                if k != "gravity" or v != potential_end[k]}
    lost: dict[str, float] = {}
    for name, loss in impacts:
        lost[name] = lost.get(name, 0.0) + float(loss)
    roles = {f.name: f.role for f in mech.forces if isinstance(f, Spring) and f.role}
    held = abs(float(sum(potential_start.values()))) + float(kinetic_start)
    return Ledger(released, float(kinetic_start),
                  {k: float(v) for k, v in kinetic_end.items()},
                  {k: float(v) for k, v in friction.items()}, lost, float(dampers), roles,
                  {k: float(v) for k, v in contacts.items()}, held=held)


def ledger(result: SimulationResult, mech: Mechanism) -> Ledger:
    """The energy ledger of ``result`` (a simulation of ``mech``) from its recorded
    channels (:func:`books_ledger`)."""
    ch = result.channels
    start = {k.split(".", 2)[2]: float(v[0]) for k, v in ch.items()
             if k.startswith("energy.element.")}
    end = {k.split(".", 2)[2]: float(v[-1]) for k, v in ch.items()
           if k.startswith("energy.element.")}
    if "energy.gravity" in ch:
        start["gravity"] = float(ch["energy.gravity"][0])
        end["gravity"] = float(ch["energy.gravity"][-1])
    kin_end = {k.split(".")[1]: float(v[-1]) for k, v in ch.items()
               if k.startswith("body.") and k.endswith(".kinetic")}
    contacts = {k.split(".")[1]: float(v[-1] - v[0]) for k, v in ch.items()
                if k.startswith("contact.") and k.endswith(".dissipated")}
    return books_ledger(
        mech, start, end, float(ch["energy.kinetic"][0]), kin_end,
        {k: v for k, v in result.friction_loss.items() if k != "total"},
        ((e.name, float(e.data.get("loss_J", 0.0))) for e in result.impacts),
        float(ch["energy.dissipated"][-1] - ch["energy.dissipated"][0]), contacts)
