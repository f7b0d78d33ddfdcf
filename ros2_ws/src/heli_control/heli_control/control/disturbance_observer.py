"""Compounded-disturbance observer: the two super-twisting observers (31) and (32).

The observer sees the measured state x(t_k) and the command u that was held
over each period. One step in the lockstep data flow:

1. :meth:`update` with odometry x(t_k): propagates V̂, Ω̂ from t_{k-1} with the
   stored x(t_{k-1}) and u_{k-1}, then returns d̂(t_k) = [d̂_V d̂_Ω];
2. :meth:`set_command` with u_k, the command answering x(t_k).
"""

from __future__ import annotations

import numpy as np

from heli_control.control.super_twisting import SuperTwistingObserver
from heli_sim.numerics.columns import SCALAR
from heli_sim.physics.model import (
    HelicopterParams,
    ModelCoefficients,
    angular_accel_columns,
    translational_accel_columns,
)


class DisturbanceObserver:
    """d̂_V from (31) (λ_V, α_V) and d̂_Ω from (32) (λ_Ω, α_Ω), at period ``h``; ``implicit``
    discretises both by backward Euler in their signs (heli_control.control.super_twisting)."""

    def __init__(self, params: HelicopterParams, lam_v: float, alpha_v: float,
                 lam_omega: float, alpha_omega: float, period_s: float, implicit: bool = False):
        if not period_s > 0:
            raise ValueError(f"observer period must be > 0, got {period_s}")
        self.params = params
        self.h = period_s
        self.obs_v = SuperTwistingObserver(3, lam_v, alpha_v, implicit)
        self.obs_omega = SuperTwistingObserver(3, lam_omega, alpha_omega, implicit)
        self._state = self.initial_state()
        self._u = np.zeros(4)

    def reset(self) -> None:
        """Forget the estimate: the next update starts again from x̂ = x, z = 0 (as the first
        one)."""
        self._state = self.initial_state()

    def set_command(self, u: np.ndarray) -> None:
        self._u = np.array(u, dtype=float)

    def initial_state(self):
        """Nothing seen yet: the first update initialises x̂ = x (no propagation)."""
        return None

    def update_columns(self, xp, c: ModelCoefficients, state, x, u_prev):
        """(d̂ columns (6), state') for the measured state columns x(t_k).

        ``state`` is None before the first sample, else
        (x(t_{k-1}), V̂, z_V, n_V, d̂_V, Ω̂, z_Ω, n_Ω, d̂_Ω), n the signs z moves along;
        ``u_prev`` is the command held over [t_{k-1}, t_k].
        """
        ov, oo = self.obs_v, self.obs_omega
        if state is None:
            xv_hat, zv = list(x[3:6]), [0.0 * v for v in x[3:6]]
            xo_hat, zo = list(x[9:12]), [0.0 * v for v in x[9:12]]
        else:
            x_prev, xv_hat, zv, ev, dv, xo_hat, zo, eo, do = state
            # Known part of (29)/(30) at the previous sample, held over the period.
            xv_hat, zv = ov.propagate_columns(
                xp, translational_accel_columns(xp, c, x_prev, u_prev), xv_hat, zv, ev, dv,
                self.h)
            xo_hat, zo = oo.propagate_columns(xp, angular_accel_columns(c, x_prev, u_prev),
                                              xo_hat, zo, eo, do, self.h)
        ev, dv = ov.estimate_columns(xp, x[3:6], xv_hat, zv, self.h)
        eo, do = oo.estimate_columns(xp, x[9:12], xo_hat, zo, self.h)
        return [*dv, *do], (list(x), xv_hat, zv, ev, dv, xo_hat, zo, eo, do)

    def update(self, x: np.ndarray) -> np.ndarray:
        """d̂(t_k) (6,) for the measured state x(t_k)."""
        d_hat, self._state = self.update_columns(
            SCALAR, self.params.coefficients, self._state, np.asarray(x, dtype=float).tolist(),
            self._u.tolist())
        return np.array(d_hat)
