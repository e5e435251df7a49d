"""The paper's section-6.3 breakdown of an impact loss (its eq. 9), shared by both
integrators."""

from __future__ import annotations

from typing import Any

from toggledyn.model.elements import HardStop, Mechanism, Revolute


def rayleigh_split(mech: Mechanism, hs: HardStop, gap_speed: float, kinetic_before: float,
                   loss: float) -> tuple[dict[str, Any], str]:
    """Rayleigh's estimate of the share of an impact's kinetic energy that goes into
    elastic vibration, fraction (v/c)/50 of the kinetic energy before impact (v the
    contact speed, c the stop's wave speed), at most the loss; the rest deforms.

    ``gap_speed``: the stop channel's rate at impact (m/s, or rad/s for an angular
    channel, turned into a contact speed with the stop's ``radius``).  Returns the
    event data to add and a detail text; empty when the stop has no wave speed (or an
    angular stop no radius).
    """
    if hs.wave_speed is None:
        return {}, ""
    is_angle = hs.output.endswith(".angle") or (
        hs.output.startswith("joint.")
        and isinstance(mech.joint(hs.output.split(".")[1]), Revolute))
    if is_angle and not hs.radius:
        return {}, ""
    speed = abs(gap_speed) * (hs.radius or 0.0) if is_angle else abs(gap_speed)
    frac = min(1.0, (speed / hs.wave_speed) / 50.0)
    e_vib = min(loss, frac * kinetic_before)
    return ({"contact_speed_m_s": speed, "rayleigh_fraction": frac, "vibration_J": e_vib,
             "deformation_J": loss - e_vib},
            f" (vibration {e_vib:.3g} J, deformation {loss - e_vib:.6g} J)")
