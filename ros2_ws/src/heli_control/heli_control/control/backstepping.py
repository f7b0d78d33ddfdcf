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

from dataclasses import dataclass, field
import math
from typing import Any, NamedTuple, Sequence

import numpy as np

from heli_control.control.step_guard import any_nonfinite, guarded_step_columns, held
from heli_control.control.super_twisting import StaDifferentiator
from heli_control.control.trajectories import ReferenceSample
from heli_sim.numerics.columns import SCALAR
from heli_sim.physics.model import (
    HelicopterParams,
    ModelCoefficients,
    angular_accel_columns,
    euler_rate_columns,
    rotation_columns,
)
from heli_sim.physics.safety import MAX_TILT_RAD


@dataclass
class GuardRails:
    """Limits that keep the controller finite near singularities (Assumption 5, invertibility)."""

    min_abs_r33: float = math.cos(MAX_TILT_RAD)   # r33 = cosφ cosθ = det Π1
    min_abs_thrust_m_s2: float = 0.05 * HelicopterParams.gravity_m_s2   # |T| in (68): 5 % of g
    max_abs_tilt_rad: float = MAX_TILT_RAD        # |φ|, |θ| before Π is treated as singular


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


class BacksteppingCoefficients(NamedTuple):
    """The controller's model (Table 1) as its column equations use it: floats, or (N,) arrays
    for a batch."""

    model: ModelCoefficients
    b1_inv: tuple          # B_1⁻¹ (2x2, rows) of (77), (82)
    n_col: Any             # B[2, 0]
    n_ped: Any             # B[2, 3], N_ped of (56), (81)
    n_r: Any               # A[2, 2], N_r of (56)

    @classmethod
    def of(cls, params: HelicopterParams) -> "BacksteppingCoefficients":
        b1_inv = np.linalg.inv(params.B[:2, 1:3])
        return cls(params.coefficients, tuple(tuple(float(v) for v in row) for row in b1_inv),
                   float(params.B[2, 0]), float(params.B[2, 3]), float(params.A[2, 2]))

    @classmethod
    def stack(cls, params: Sequence[HelicopterParams]) -> "BacksteppingCoefficients":
        each = [cls.of(p) for p in params]
        col = lambda get: np.array([get(c) for c in each])  # noqa: E731
        return cls(ModelCoefficients.stack(params),
                   tuple(tuple(col(lambda c, i=i, j=j: c.b1_inv[i][j]) for j in range(2))
                         for i in range(2)),
                   col(lambda c: c.n_col), col(lambda c: c.n_ped), col(lambda c: c.n_r))


class _Attitude(NamedTuple):
    """The attitude one control step computes with: ψ, the state with the guarded angles,
    cos/sin of φ and θ, the first two rows of R(Θ) and the guarded r33."""

    psi: Any
    x_c: list
    cf: Any
    sf: Any
    ct: Any
    st: Any
    rotation: tuple
    r33: Any


class BacksteppingController:
    """u = u_equ + u_smc (88) for the state x, the reference ``ref`` and the estimate ``d_hat``.

    Parameters
    ----------
    params : HelicopterParams
        The controller's model (Table 1).
    gains : mapping
        k_z, k_psi, k_p1 (2,), k_v1 (2,), k_r1 (2,), k1_68, k2_68, k1_73, k2_73.
    altitude_law, yaw_law, omega1_law : laws with ``advance(xp, s, z, h)``
        Sliding laws for (80), (81), (82).
    period_s : float
        Control period h (the differentiators and laws are discretised with it).
    horizontal_thrust : "commanded" | "equivalent"
        Which δ_col forms the thrust T of (68)/(73): the full command (paper) or
        its equivalent part δ_col,equ (for discontinuous sliding laws).
    implicit_differentiators : bool
        Discretise the differentiators (89) by backward Euler in their signs
        (heli_control.control.super_twisting).

    The law itself is :meth:`compute_columns`, written once on columns; every caller reaches it
    through :func:`heli_control.control.step_guard.guarded_step_columns` (non-finite inputs):
    the scalar :meth:`compute` on floats, :mod:`heli_control.sim.batch` on (N,) arrays of N
    runs, the compiled loop on traced symbols.
    """

    def __init__(self, params: HelicopterParams, gains, altitude_law, yaw_law, omega1_law,
                 period_s: float, corrections: Corrections | None = None,
                 guards: GuardRails | None = None, actuator_limit_rad: float | None = None,
                 horizontal_thrust: str = "commanded", implicit_differentiators: bool = False):
        if horizontal_thrust not in ("commanded", "equivalent"):
            raise ValueError("horizontal_thrust must be 'commanded' or 'equivalent', "
                             f"got {horizontal_thrust!r}")
        self.horizontal_thrust = horizontal_thrust
        self.params = params
        self.h = period_s
        self.k_z = float(gains.k_z)
        self.k_psi = float(gains.k_psi)
        self.k_p1 = np.asarray(gains.k_p1, dtype=float)
        self.k_v1 = np.asarray(gains.k_v1, dtype=float)
        self.k_r1 = np.asarray(gains.k_r1, dtype=float)
        self.altitude_law, self.yaw_law, self.omega1_law = altitude_law, yaw_law, omega1_law
        implicit = implicit_differentiators
        self.diff_r1d = StaDifferentiator(2, gains.k1_68, gains.k2_68, implicit)      # (68)
        self.diff_omega1d = StaDifferentiator(2, gains.k1_73, gains.k2_73, implicit)  # (73)
        self.corrections = corrections or Corrections()
        self.guards = guards or GuardRails()
        self.actuator_limit_rad = actuator_limit_rad
        B = params.B
        self.B1 = B[:2, 1:3]                   # [[L_lon L_lat] [M_lon M_lat]]
        self.B1_inv = np.linalg.inv(self.B1)
        self.A1 = params.A[:2, :2]
        self.n_col, self.n_ped = B[2, 0], B[2, 3]
        self.n_r = params.A[2, 2]
        self.coefficients = BacksteppingCoefficients.of(params)
        self.u_prev = np.zeros(4)
        self.status = ControllerStatus()
        self._state = self.initial_state(0.0)

    def initial_state(self, zero):
        """States of the three laws and the two differentiators, as columns (``zero``: 0.0 or (N,)
        zeros)."""
        return (self.altitude_law.initial_state(zero), self.yaw_law.initial_state(zero),
                self.omega1_law.initial_state(zero), None, None)

    def reset(self) -> None:
        for law in (self.altitude_law, self.yaw_law, self.omega1_law):
            law.reset()
        self.diff_r1d.reset()
        self.diff_omega1d.reset()
        self._state = self.initial_state(0.0)
        self.u_prev = np.zeros(4)

    def compute(self, x: np.ndarray, ref: ReferenceSample, d_hat: np.ndarray) -> np.ndarray:
        xs, ds = np.asarray(x, dtype=float).tolist(), np.asarray(d_hat, dtype=float).tolist()
        # a non-finite input: the last command held, the states kept (step_guard)
        u, self._state, flags, r1d, omega1d = guarded_step_columns(
            SCALAR, self, self.coefficients, self._state, xs, ref.as_array().tolist(), ds,
            self.u_prev.tolist())
        self.status = ControllerStatus([name for name, f in flags if f], np.array(r1d),
                                       np.array(omega1d))
        self.u_prev = np.array(u)
        return self.u_prev.copy()

    def compute_columns(self, xp, c: BacksteppingCoefficients, state, x, ref, d_hat, u_prev):
        """One control step on columns: (u (4), state', [(guard name, flag)], R_1d (2), Ω_1d (2)).

        ``x``: 12 state columns; ``ref``: the 12 entries of ReferenceSample.as_array (floats);
        ``d_hat``: 6 columns; ``u_prev``: the last command (4 columns); ``state``: from
        :meth:`initial_state` or the previous call. The subsystems in the paper's order, each
        its own method: altitude (40)-(50), horizontal (59)-(79), yaw (51)-(58).
        """
        z_alt, z_yaw, z_om1, s_r1d, s_om1d = state
        flags: list = []
        att = self._attitude(xp, x, flags)
        d_col, thrust, z_alt = self._altitude(xp, c, att, x, ref, d_hat, z_alt, flags)
        u_lon, u_lat, r1d, omega1d, omega1d_dot, s_r1d, s_om1d, z_om1 = self._horizontal(
            xp, c, att, x, ref, d_hat, thrust, (s_r1d, s_om1d, z_om1), flags)
        d_ped, z_yaw = self._yaw(xp, c, att, x, ref, d_hat, d_col, omega1d_dot, z_yaw)
        u = self._command_guards(xp, [d_col, u_lon, u_lat, d_ped], u_prev, flags)
        return u, (z_alt, z_yaw, z_om1, s_r1d, s_om1d), flags, r1d, omega1d

    def _attitude(self, xp, x, flags) -> "_Attitude":
        """The attitude the controller's own algebra uses (guarded) and R(Θ) of (2)."""
        # Guard: Assumption 5. Beyond the limit the angles are clipped for the
        # controller's own algebra (Π, 1/cosθ), never for the plant.
        lim = self.guards.max_abs_tilt_rad
        phi, th, psi = x[6], x[7], x[8]
        flags.append(("attitude_beyond_assumption_5", (xp.abs(phi) > lim) | (xp.abs(th) > lim)))
        phi, th = xp.clip(phi, -lim, lim), xp.clip(th, -lim, lim)
        x_c = [*x[0:6], phi, th, psi, *x[9:12]]
        cf, sf, ct, st = xp.cos(phi), xp.sin(phi), xp.cos(th), xp.sin(th)
        R00, R01, R02, R10, R11, R12, _, _, r33 = rotation_columns(xp, phi, th, psi)   # R(Θ), (2)
        min_r33 = self.guards.min_abs_r33
        low = xp.abs(r33) < min_r33
        flags.append(("r33", low))
        r33 = xp.where(low, xp.copysign(min_r33, r33), r33)
        return _Attitude(psi, x_c, cf, sf, ct, st, (R00, R01, R02, R10, R11, R12), r33)

    def _altitude(self, xp, c, att: "_Attitude", x, ref, d_hat, z_alt, flags):
        """δ_col of (47), (80) and the thrust T of (13) the horizontal loop divides by:
        (δ_col, T, the altitude law's state')."""
        m, h, g = c.model, self.h, c.model.g
        w, d_V, r33 = x[5], d_hat[0:3], att.r33
        e_z = ref[2] - x[2]                                       # (40)
        w_d = ref[5] + self.k_z * e_z                             # (44)
        e_w = w_d - w                                             # (41)
        w_d_dot = ref[8] + self.k_z * (ref[5] - w)                # d/dt of (44)
        denom = r33 * m.z_col
        d_col_equ = (w_d_dot - g - r33 * (-g + m.z_w * w) - d_V[2]) / denom   # (48)
        v_w, z_alt = self.altitude_law.advance(xp, [e_w], z_alt, h)  # (85) on s_w = e_w (50)
        d_col = d_col_equ - v_w[0] / denom                        # (47), (80)
        # T = -g + Z_w w + Z_col δ_col (13) for (56), (68), (73). A discontinuous
        # switching term (BSMC) would make T, and so R_1d, jump every sample:
        # such a controller uses the equivalent part of δ_col here instead.
        thrust = -g + m.z_w * w + m.z_col * (d_col if self.horizontal_thrust == "commanded"
                                             else d_col_equ)
        min_t = self.guards.min_abs_thrust_m_s2
        low = xp.abs(thrust) < min_t
        flags.append(("thrust", low))
        thrust = xp.where(low, xp.copysign(min_t, xp.where(thrust != 0.0, thrust, -1.0)), thrust)
        return d_col, thrust, z_alt

    def _horizontal(self, xp, c, att: "_Attitude", x, ref, d_hat, thrust, states, flags):
        """δ_lon, δ_lat of (76)-(77), (82), with R_1d (68), Ω_1d (73) and its derivative (89):
        (δ_lon, δ_lat, R_1d, Ω_1d, Ω̇_1d, the differentiators' and the Ω1 law's states')."""
        s_r1d, s_om1d, z_om1 = states
        m, h = c.model, self.h
        P, V, Omega, d_V, d_Om = x[0:3], x[3:6], x[9:12], d_hat[0:3], d_hat[3:6]
        R00, R01, R02, R10, R11, R12 = att.rotation
        k_p1, k_v1, k_r1 = self.k_p1.tolist(), self.k_v1.tolist(), self.k_r1.tolist()
        e_p1 = [ref[i] - P[i] for i in (0, 1)]                                    # (59)
        v1d = [ref[3 + i] + k_p1[i] * e_p1[i] for i in (0, 1)]                    # (63)
        e_v1 = [v1d[i] - V[i] for i in (0, 1)]                                    # (60)
        v1d_dot = [ref[6 + i] + k_p1[i] * (ref[3 + i] - V[i]) for i in (0, 1)]
        r1d = [(v1d_dot[i] - d_V[i] + k_v1[i] * e_v1[i] + e_p1[i]) / thrust
               for i in (0, 1)]                                                   # (68)
        tl = self.corrections.tilt_limit_rad
        if tl > 0.0:
            n = xp.sqrt(r1d[0] * r1d[0] + r1d[1] * r1d[1])
            over = n > math.sin(tl)
            flags.append(("r1d", over))
            scale = math.sin(tl) / xp.where(over, n, 1.0)
            r1d = [xp.where(over, v * scale, v) for v in r1d]
        e_r1 = [r1d[0] - R02, r1d[1] - R12]                      # (66), r1 = [r13 r23]
        r1d_dot, s_r1d = self.diff_r1d.advance(xp, r1d, s_r1d, h)    # (89) on (68)
        # Π1 = [[-r12, r11], [-r22, r21]]; det Π1 = r33 (up to round-off)
        min_r33 = self.guards.min_abs_r33
        det = (-R01) * R10 - R00 * (-R11)
        low = xp.abs(det) < min_r33
        flags.append(("pi1", low))
        det = xp.where(low, xp.copysign(min_r33, xp.where(det != 0.0, det, 1.0)), det)
        cts = self.corrections.cross_term_scale
        rhs = [r1d_dot[i] + cts * e_v1[i] * thrust + k_r1[i] * e_r1[i] for i in (0, 1)]
        omega1d = [R10 / det * rhs[0] + (-R00) / det * rhs[1],   # (73): Π1⁻¹ (...)
                   R11 / det * rhs[0] + (-R01) / det * rhs[1]]
        omega1d_dot, s_om1d = self.diff_omega1d.advance(xp, omega1d, s_om1d, h)   # (89) on (73)
        e_om1 = [omega1d[0] - Omega[0], omega1d[1] - Omega[1]]   # (71)
        f1 = angular_accel_columns(m, x, (0.0, 0.0, 0.0, 0.0))   # -J⁻¹ Ω × JΩ + AΩ of (15)
        inner = [omega1d_dot[i] - f1[i] - d_Om[i] for i in (0, 1)]
        (bi00, bi01), (bi10, bi11) = c.b1_inv
        v_om1, z_om1 = self.omega1_law.advance(xp, e_om1, z_om1, h)   # (85) on s_Ω1 = e_Ω1 (79)
        # (77), (76), (82)
        u_lon = (bi00 * inner[0] + bi01 * inner[1]) - (bi00 * v_om1[0] + bi01 * v_om1[1])
        u_lat = (bi10 * inner[0] + bi11 * inner[1]) - (bi10 * v_om1[0] + bi11 * v_om1[1])
        return u_lon, u_lat, r1d, omega1d, omega1d_dot, s_r1d, s_om1d, z_om1

    def _yaw(self, xp, c, att: "_Attitude", x, ref, d_hat, d_col, omega1d_dot, z_yaw):
        """δ_ped of (55), (81): (δ_ped, the yaw law's state')."""
        m, h = c.model, self.h
        psi, cf, sf, ct, st = att.psi, att.cf, att.sf, att.ct, att.st
        ref_yaw, ref_yaw_rate, ref_yaw_acc = ref[9], ref[10], ref[11]
        theta_dot = euler_rate_columns(xp, att.x_c)              # Π(Θ) Ω, (14)
        p_, q, r = x[9:12]
        e_psi = xp.atan2(xp.sin(ref_yaw - psi), xp.cos(ref_yaw - psi))   # wrapped to (-π, π]
        a_yaw = ref_yaw_rate + self.k_psi * e_psi
        r_d = (ct / cf) * a_yaw - (sf / cf) * q                   # (52)
        e_r = r_d - r
        # ṙ_d, analytic; its q̇ is taken as Ω̇_1d,q, the rate the horizontal
        # channel has just commanded (the inner loop makes q follow q_d).
        a_yaw_dot = ref_yaw_acc + self.k_psi * (ref_yaw_rate - theta_dot[2])
        ct_cf_dot = (-st * theta_dot[1] * cf + ct * sf * theta_dot[0]) / (cf * cf)
        r_d_dot = (ct_cf_dot * a_yaw + (ct / cf) * a_yaw_dot
                   - theta_dot[0] / (cf * cf) * q - (sf / cf) * omega1d_dot[1])
        coupling = (m.jy - m.jx) / m.jz * p_ * q
        d_ped_equ = (r_d_dot + coupling - c.n_r * r - c.n_col * d_col - d_hat[5]) / c.n_ped  # (56)
        v_r, z_yaw = self.yaw_law.advance(xp, [e_r], z_yaw, h)   # (85) on s_r = e_r (58)
        return d_ped_equ - v_r[0] / c.n_ped, z_yaw                # (55), (81)

    def _command_guards(self, xp, u, u_prev, flags):
        """u (88) = [δ_col δ_lon δ_lat δ_ped], never NaN (the last command held, and said), held
        to the controller's actuator limit when it has one."""
        bad = any_nonfinite(xp, u)
        flags.append(("non_finite_command", bad))
        u = held(xp, bad, u, u_prev)
        lim_u = self.actuator_limit_rad
        if lim_u is not None:
            clipped = [xp.clip(v, -lim_u, lim_u) for v in u]
            flags.append(("actuator", (clipped[0] != u[0]) | (clipped[1] != u[1])
                          | (clipped[2] != u[2]) | (clipped[3] != u[3])))
            u = clipped
        return u
