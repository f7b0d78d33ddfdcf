"""Backstepping structure shared by the DOBC and the BSMC baseline, eqs (40)-(82), (88).

The three subsystems of (18)-(20) are handled in this order, which also
resolves the algebraic coupling through δ_col: δ_col appears in the specific
thrust T = -g + Z_w w + Z_col δ_col used by (56), (68) and (73), but δ_col
itself, from (47)-(48), depends only on the state, the altitude reference and
d̂_w. So the altitude channel is computed first, T is formed with the δ_col
just computed, and the yaw and horizontal channels use that T: there is no
loop to iterate.

1. altitude (40)-(50): w_d (44), δ_col = δ_col,equ (48) + δ_col,smc with
   v_w = -r33 Z_col δ_col,smc (80), i.e. δ_col,smc = -v_w/(r33 Z_col);
2. horizontal (59)-(79): V_1d (63), R_1d (68), Ω_1d (73), u_1,equ (77),
   u_1,smc = -B_1⁻¹ v_Ω1 (82). Ṙ_1d and Ω̇_1d come from differentiators (89);
3. yaw (51)-(58): r_d (52), δ_ped,equ (56), δ_ped,smc = -v_r/N_ped (81).

The sliding laws v = law(s) are passed in: super-twisting (85) for the DOBC,
sign for the BSMC. ṙ_d of (56) is computed analytically from the kinematics;
the q̇ it contains is taken as Ω̇_1d,q, the estimate the horizontal channel has
just formed (so the horizontal channel is computed before the yaw channel).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from heli_control.super_twisting import StaDifferentiator
from heli_control.trajectories import ReferenceSample
from heli_sim.model import (ATT, POS, RATE, VEL, HelicopterParams, euler_rate_matrix, gyroscopic,
                            rotation_matrix, specific_thrust)


@dataclass
class GuardRails:
    """Limits that keep the controller finite near singularities (Assumption 5 and invertibility)."""

    min_abs_r33: float = math.cos(math.radians(85.0))   # r33 = cosφ cosθ = det Π1
    min_abs_thrust_m_s2: float = 0.05 * 9.81            # |T| in (68)
    max_abs_tilt_rad: float = math.radians(85.0)        # |φ|, |θ| before Π is treated as singular


@dataclass
class Corrections:
    """Minimal, individually switchable corrections of the paper's design (all off = paper).

    omega1_linear_gain : float
        Linear term k s of ref. [23] added to the Ω1 super-twisting law (1/s).
    tilt_limit_rad : float
        If > 0, R_1d (68) is saturated to ‖R_1d‖ <= sin(tilt_limit): |R_1| <= 1 by
        construction, so a larger demand cannot be met by any attitude.
    cross_term_scale : float
        Scale c of the e_V1·T cross term of (73) (1 = paper). With
        V3 = ½‖e_P1‖² + ½‖e_V1‖² + (1/2c)‖e_R1‖² in place of (93), the cross
        term that cancels e_V1ᵀ e_R1 T in V̇ is c·e_V1·T, so any c > 0 keeps the
        proof of (94); c < 1 slows the e_V1/e_R1 exchange (|T| ≈ 10 rad/s at c = 1)
        that the differentiator lag otherwise destabilises.
    """

    omega1_linear_gain: float = 0.0
    tilt_limit_rad: float = 0.0
    cross_term_scale: float = 1.0


@dataclass
class ControllerStatus:
    """What the last call had to do beyond the nominal law."""

    saturated: list[str] = field(default_factory=list)
    r1d: np.ndarray = field(default_factory=lambda: np.zeros(2))
    omega1d: np.ndarray = field(default_factory=lambda: np.zeros(2))


class BacksteppingController:
    """u = u_equ + u_smc (88) for the state x, reference ``ref`` and disturbance estimate ``d_hat``.

    Parameters
    ----------
    params : HelicopterParams
        The controller's model (Table 1).
    gains : mapping
        k_z, k_psi, k_p1 (2,), k_v1 (2,), k_r1 (2,), k1_68, k2_68, k1_73, k2_73.
    altitude_law, yaw_law, omega1_law : callables (s, h) -> v
        Sliding laws for (80), (81), (82).
    period_s : float
        Control period h (the differentiators and laws are discretised with it).
    horizontal_thrust : "commanded" | "equivalent"
        Which δ_col forms the thrust T of (68)/(73): the full command (paper) or
        its equivalent part δ_col,equ (for discontinuous sliding laws).
    """

    def __init__(self, params: HelicopterParams, gains, altitude_law, yaw_law, omega1_law,
                 period_s: float, corrections: Corrections | None = None,
                 guards: GuardRails | None = None, actuator_limit_rad: float | None = None,
                 horizontal_thrust: str = "commanded"):
        if horizontal_thrust not in ("commanded", "equivalent"):
            raise ValueError(f"horizontal_thrust must be 'commanded' or 'equivalent', got {horizontal_thrust!r}")
        self.horizontal_thrust = horizontal_thrust
        self.params = params
        self.h = period_s
        self.k_z = gains.k_z
        self.k_psi = gains.k_psi
        self.k_p1 = np.asarray(gains.k_p1, dtype=float)
        self.k_v1 = np.asarray(gains.k_v1, dtype=float)
        self.k_r1 = np.asarray(gains.k_r1, dtype=float)
        self.altitude_law, self.yaw_law, self.omega1_law = altitude_law, yaw_law, omega1_law
        self.diff_r1d = StaDifferentiator(2, gains.k1_68, gains.k2_68)      # Ṙ_1d of (68)
        self.diff_omega1d = StaDifferentiator(2, gains.k1_73, gains.k2_73)  # Ω̇_1d of (73)
        self.corrections = corrections or Corrections()
        self.guards = guards or GuardRails()
        self.actuator_limit_rad = actuator_limit_rad
        B = params.B
        self.B1 = B[:2, 1:3]                   # [[L_lon L_lat] [M_lon M_lat]]
        self.B1_inv = np.linalg.inv(self.B1)
        self.A1 = params.A[:2, :2]
        self.n_col, self.n_ped = B[2, 0], B[2, 3]
        self.n_r = params.A[2, 2]
        self.u_prev = np.zeros(4)
        self.status = ControllerStatus()

    def reset(self) -> None:
        for law in (self.altitude_law, self.yaw_law, self.omega1_law):
            law.reset()
        self.diff_r1d.reset()
        self.diff_omega1d.reset()
        self.u_prev = np.zeros(4)

    def compute(self, x: np.ndarray, ref: ReferenceSample, d_hat: np.ndarray) -> np.ndarray:
        p, h, g = self.params, self.h, self.params.gravity_m_s2
        status = ControllerStatus()
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(d_hat)) and np.all(np.isfinite(ref.as_array()))):
            # Never let a NaN into the laws' or differentiators' states (it would stay
            # there for good): hold the last command and report it.
            status.saturated.append("non_finite_input")
            self.status = status
            return self.u_prev.copy()
        P, V, Theta, Omega = x[POS], x[VEL], x[ATT].copy(), x[RATE]
        # Guard: Assumption 5. Beyond the limit the angles are clipped for the
        # controller's own algebra (Π, 1/cosθ), never for the plant.
        lim = self.guards.max_abs_tilt_rad
        if abs(Theta[0]) > lim or abs(Theta[1]) > lim:
            status.saturated.append("attitude_beyond_assumption_5")
            Theta[0:2] = np.clip(Theta[0:2], -lim, lim)
        R = rotation_matrix(Theta)
        Pi = euler_rate_matrix(Theta)
        r33 = R[2, 2]
        if abs(r33) < self.guards.min_abs_r33:
            status.saturated.append("r33")
            r33 = math.copysign(self.guards.min_abs_r33, r33)
        w = V[2]
        d_V, d_Om = d_hat[:3], d_hat[3:]

        # --- Altitude subsystem (40)-(50) ---------------------------------
        e_z = ref.pos[2] - P[2]                                   # (40)
        w_d = ref.vel[2] + self.k_z * e_z                         # (44)
        e_w = w_d - w                                             # (41)
        w_d_dot = ref.acc[2] + self.k_z * (ref.vel[2] - w)        # d/dt of (44)
        denom = r33 * p.z_col
        d_col_equ = (w_d_dot - g - r33 * (-g + p.z_w * w) - d_V[2]) / denom   # (48)
        v_w = self.altitude_law(np.array([e_w]), h)[0]            # (85) on s_w = e_w (50)
        d_col = d_col_equ - v_w / denom                           # (47), (80)
        # T = -g + Z_w w + Z_col δ_col for (56), (68), (73). A discontinuous
        # switching term (BSMC) would make T, and so R_1d, jump every sample:
        # such a controller uses the equivalent part of δ_col here instead.
        thrust = specific_thrust(p, w, d_col if self.horizontal_thrust == "commanded" else d_col_equ)
        if abs(thrust) < self.guards.min_abs_thrust_m_s2:
            status.saturated.append("thrust")
            thrust = math.copysign(self.guards.min_abs_thrust_m_s2, thrust if thrust != 0 else -1.0)

        # --- Horizontal subsystem (59)-(79) ----------------------------------
        e_p1 = ref.pos[:2] - P[:2]                                # (59)
        v1d = ref.vel[:2] + self.k_p1 * e_p1                      # (63)
        e_v1 = v1d - V[:2]                                        # (60)
        v1d_dot = ref.acc[:2] + self.k_p1 * (ref.vel[:2] - V[:2])
        r1d = (v1d_dot - d_V[:2] + self.k_v1 * e_v1 + e_p1) / thrust          # (68)
        tl = self.corrections.tilt_limit_rad
        if tl > 0.0:
            n = float(np.hypot(r1d[0], r1d[1]))
            if n > math.sin(tl):
                status.saturated.append("r1d")
                r1d = r1d * (math.sin(tl) / n)
        r1 = R[:2, 2]                                             # [r13 r23]
        e_r1 = r1d - r1                                           # (66)
        r1d_dot = self.diff_r1d(r1d, h)                           # (89) on (68)
        Pi1 = np.array([[-R[0, 1], R[0, 0]], [-R[1, 1], R[1, 0]]])
        det = Pi1[0, 0] * Pi1[1, 1] - Pi1[0, 1] * Pi1[1, 0]       # equals r33
        if abs(det) < self.guards.min_abs_r33:
            status.saturated.append("pi1")
            det = math.copysign(self.guards.min_abs_r33, det if det != 0 else 1.0)
        Pi1_inv = np.array([[Pi1[1, 1], -Pi1[0, 1]], [-Pi1[1, 0], Pi1[0, 0]]]) / det
        omega1d = Pi1_inv @ (r1d_dot + self.corrections.cross_term_scale * e_v1 * thrust
                             + self.k_r1 * e_r1)                  # (73)
        omega1d_dot = self.diff_omega1d(omega1d, h)               # (89) on (73)
        omega1 = Omega[:2]
        e_om1 = omega1d - omega1                                  # (71)
        f1 = gyroscopic(p, Omega)[:2]
        u1_equ = self.B1_inv @ (omega1d_dot - f1 - self.A1 @ omega1 - d_Om[:2])   # (77)
        v_om1 = self.omega1_law(e_om1, h)                         # (85) on s_Ω1 = e_Ω1 (79)
        u1 = u1_equ - self.B1_inv @ v_om1                         # (76), (82)

        # --- Yaw subsystem (51)-(58) ---------------------------------------
        phi, th = Theta[0], Theta[1]
        cf, sf, ct, st = math.cos(phi), math.sin(phi), math.cos(th), math.sin(th)
        theta_dot = Pi @ Omega
        q, r = Omega[1], Omega[2]
        e_psi = _wrap(ref.yaw - Theta[2])
        a_yaw = ref.yaw_rate + self.k_psi * e_psi
        r_d = (ct / cf) * a_yaw - (sf / cf) * q                   # (52)
        e_r = r_d - r
        # ṙ_d, analytic; its q̇ is taken as Ω̇_1d,q, the rate the horizontal
        # channel has just commanded (the inner loop makes q follow q_d).
        a_yaw_dot = ref.yaw_acc + self.k_psi * (ref.yaw_rate - theta_dot[2])
        ct_cf_dot = (-st * theta_dot[1] * cf + ct * sf * theta_dot[0]) / (cf * cf)
        r_d_dot = (ct_cf_dot * a_yaw + (ct / cf) * a_yaw_dot
                   - theta_dot[0] / (cf * cf) * q - (sf / cf) * omega1d_dot[1])
        jx, jy, jz = p.inertia_kg_m2
        coupling = (jy - jx) / jz * Omega[0] * q
        d_ped_equ = (r_d_dot + coupling - self.n_r * r - self.n_col * d_col - d_Om[2]) / self.n_ped  # (56)
        v_r = self.yaw_law(np.array([e_r]), h)[0]                 # (85) on s_r = e_r (58)
        d_ped = d_ped_equ - v_r / self.n_ped                      # (55), (81)

        u = np.array([d_col, u1[0], u1[1], d_ped])                # (88): [δ_col δ_lon δ_lat δ_ped]
        if not np.all(np.isfinite(u)):
            # Never hand a NaN to the plant: hold the last command and say so.
            status.saturated.append("non_finite_command")
            u = self.u_prev.copy()
        if self.actuator_limit_rad is not None:
            clipped = np.clip(u, -self.actuator_limit_rad, self.actuator_limit_rad)
            if np.any(clipped != u):
                status.saturated.append("actuator")
            u = clipped
        status.r1d, status.omega1d = r1d, omega1d
        self.status = status
        self.u_prev = u
        return u


def _wrap(angle: float) -> float:
    """Angle to (-π, π]."""
    return math.atan2(math.sin(angle), math.cos(angle))
