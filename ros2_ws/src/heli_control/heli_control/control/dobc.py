"""Disturbance-observer-based controller (DOBC) of Fang et al. (2015), Section 3.2.

The backstepping structure (40)-(82) lives in :mod:`heli_control.control.backstepping`;
the DOBC fills its three sliding channels with the multivariable super-twisting
law (85) and feeds it the observer's estimate d̂ (31)-(32).
"""

from __future__ import annotations

from dataclasses import dataclass

from heli_control.control.backstepping import BacksteppingController, Corrections, GuardRails
from heli_control.control.parameters import CONTROLLER
from heli_control.control.super_twisting import SuperTwistingLaw
from heli_sim.physics.model import HelicopterParams

#: Table 2 as the controller's schema declares it (``dobc.*``).
_TABLE2 = CONTROLLER.defaults("dobc.")


@dataclass(frozen=True)
class DobcGains:
    """Table 2 of the paper; the defaults are the schema's ``dobc.*``
    (heli_control/control/parameters.py)."""

    k_z: float = _TABLE2["k_z"]                          # (44)
    k_psi: float = _TABLE2["k_psi"]                      # (52)
    k_p1: tuple[float, float] = _TABLE2["k_p1"]          # (63)
    k_v1: tuple[float, float] = _TABLE2["k_v1"]          # (68)
    k_r1: tuple[float, float] = _TABLE2["k_r1"]          # (73)
    lam_w: float = _TABLE2["lam_w"]                      # (80)
    alpha_w: float = _TABLE2["alpha_w"]
    lam_r: float = _TABLE2["lam_r"]                      # (81)
    alpha_r: float = _TABLE2["alpha_r"]
    lam_omega1: float = _TABLE2["lam_omega1"]            # (82)
    alpha_omega1: float = _TABLE2["alpha_omega1"]
    lam_v: float = _TABLE2["lam_v"]                      # observer (31)
    alpha_v: float = _TABLE2["alpha_v"]
    lam_omega: float = _TABLE2["lam_omega"]              # observer (32)
    alpha_omega: float = _TABLE2["alpha_omega"]
    k1_68: float = _TABLE2["k1_68"]                      # differentiator (89) on (68)
    k2_68: float = _TABLE2["k2_68"]
    k1_73: float = _TABLE2["k1_73"]                      # differentiator (89) on (73)
    k2_73: float = _TABLE2["k2_73"]


def make_dobc(params: HelicopterParams, gains: DobcGains, period_s: float,
              corrections: Corrections | None = None, guards: GuardRails | None = None,
              actuator_limit_rad: float | None = None,
              implicit: bool = False) -> BacksteppingController:
    """The DOBC: super-twisting laws (85) in the altitude, yaw and Ω1 channels; ``implicit``
    discretises them and the differentiators (89) by backward Euler in their signs."""
    corrections = corrections or Corrections()
    return BacksteppingController(
        params, gains,
        altitude_law=SuperTwistingLaw(1, gains.lam_w, gains.alpha_w, implicit=implicit),
        yaw_law=SuperTwistingLaw(1, gains.lam_r, gains.alpha_r, implicit=implicit),
        omega1_law=SuperTwistingLaw(2, gains.lam_omega1, gains.alpha_omega1,
                                    corrections.omega1_linear_gain, implicit),
        period_s=period_s, corrections=corrections, guards=guards,
        actuator_limit_rad=actuator_limit_rad, implicit_differentiators=implicit)
