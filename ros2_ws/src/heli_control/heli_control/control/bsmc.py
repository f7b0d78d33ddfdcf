"""Backstepping sliding-mode control (BSMC) baseline: no observer, first-order switching.

The same backstepping structure as the DOBC (:mod:`heli_control.control.backstepping`)
with d̂ = 0 and v = -k sign(s) in each sliding channel, the classic law whose
chattering the paper's Figure 5 shows. The gains k must exceed the bound of the
disturbance each channel sees (‖d‖ of the Section 5 scenario reaches a few
m/s² in w and a few rad/s² in p, q, r); the backstepping gains are Table 2's.
In the corrected variant the Ω1 channel gets the same linear term as the
DOBC's (``corrections.omega1_linear_gain``), so both controllers carry the
same corrections and differ only by observer and sliding law. The thrust T
in (68)/(73) is formed with δ_col,equ: with the switching term in it, T would
jump by ±k_sw_w every sample, and R_1d = (...)/T with it.
"""

from __future__ import annotations

from dataclasses import dataclass

from heli_control.control.backstepping import BacksteppingController, Corrections, GuardRails
from heli_control.control.dobc import DobcGains
from heli_control.control.parameters import CONTROLLER
from heli_control.control.super_twisting import SignLaw
from heli_sim.physics.model import HelicopterParams

_DEFAULTS = CONTROLLER.defaults("bsmc.")


@dataclass(frozen=True)
class BsmcGains:
    """Switching gains of the baseline (the schema's ``bsmc.*``); the others are Table 2's."""

    k_sw_w: float = _DEFAULTS["k_sw_w"]            # m/s², altitude channel (80)
    k_sw_r: float = _DEFAULTS["k_sw_r"]            # rad/s², yaw channel (81)
    k_sw_omega1: float = _DEFAULTS["k_sw_omega1"]  # rad/s², p, q channel (82)


def make_bsmc(params: HelicopterParams, backstepping: DobcGains, gains: BsmcGains, period_s: float,
              corrections: Corrections | None = None, guards: GuardRails | None = None,
              actuator_limit_rad: float | None = None,
              implicit: bool = False) -> BacksteppingController:
    """The BSMC: sign laws in the three sliding channels; call it with d̂ = 0. ``implicit``
    discretises its differentiators (89) as the DOBC's (the sign laws stay the baseline)."""
    corrections = corrections or Corrections()
    return BacksteppingController(
        params, backstepping,
        altitude_law=SignLaw(1, gains.k_sw_w), yaw_law=SignLaw(1, gains.k_sw_r),
        omega1_law=SignLaw(2, gains.k_sw_omega1, corrections.omega1_linear_gain),
        period_s=period_s, corrections=corrections, guards=guards,
        actuator_limit_rad=actuator_limit_rad, horizontal_thrust="equivalent",
        implicit_differentiators=implicit)
