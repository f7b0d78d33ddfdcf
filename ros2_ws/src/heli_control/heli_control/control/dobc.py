"""Disturbance-observer-based controller (DOBC) of Fang et al. (2015), Section 3.2.

The backstepping structure (40)-(82) lives in :mod:`heli_control.control.backstepping`;
the DOBC fills its three sliding channels with the multivariable super-twisting
law (85) and feeds it the observer's estimate d̂ (31)-(32).
"""

from __future__ import annotations

from dataclasses import dataclass

from heli_control.control.backstepping import BacksteppingController, Corrections, GuardRails
from heli_control.control.super_twisting import SuperTwistingLaw
from heli_sim.physics.model import HelicopterParams


@dataclass(frozen=True)
class DobcGains:
    """Table 2 of the paper."""

    k_z: float = 1.0                       # (44)
    k_psi: float = 5.0                     # (52)
    k_p1: tuple[float, float] = (1.0, 1.0)  # (63)
    k_v1: tuple[float, float] = (3.0, 3.0)  # (68)
    k_r1: tuple[float, float] = (5.0, 5.0)  # (73)
    lam_w: float = 0.15                    # (80)
    alpha_w: float = 0.05
    lam_r: float = 0.5                     # (81)
    alpha_r: float = 1.5
    lam_omega1: float = 0.5                # (82)
    alpha_omega1: float = 1.5
    lam_v: float = 1.0                     # observer (31)
    alpha_v: float = 3.0
    lam_omega: float = 2.0                 # observer (32)
    alpha_omega: float = 10.0
    k1_68: float = 20.0                    # differentiator (89) on (68)
    k2_68: float = 30.0
    k1_73: float = 20.0                    # differentiator (89) on (73)
    k2_73: float = 30.0


def make_dobc(params: HelicopterParams, gains: DobcGains, period_s: float,
              corrections: Corrections | None = None, guards: GuardRails | None = None,
              actuator_limit_rad: float | None = None) -> BacksteppingController:
    """The DOBC: super-twisting laws (85) in the altitude, yaw and Ω1 channels."""
    corrections = corrections or Corrections()
    return BacksteppingController(
        params, gains,
        altitude_law=SuperTwistingLaw(1, gains.lam_w, gains.alpha_w),
        yaw_law=SuperTwistingLaw(1, gains.lam_r, gains.alpha_r),
        omega1_law=SuperTwistingLaw(2, gains.lam_omega1, gains.alpha_omega1, corrections.omega1_linear_gain),
        period_s=period_s, corrections=corrections, guards=guards, actuator_limit_rad=actuator_limit_rad)
