"""Compounded-disturbance observer: the two super-twisting observers (31) and (32).

The observer sees the measured state x(t_k) and the command u that was held
over each period. One step in the lockstep data flow:

1. :meth:`update` with odometry x(t_k): propagates V̂, Ω̂ from t_{k-1} with the
   stored x(t_{k-1}) and u_{k-1}, then returns d̂(t_k) = [d̂_V d̂_Ω];
2. :meth:`set_command` with u_k, the command answering x(t_k).
"""

from __future__ import annotations

import numpy as np

from heli_control.super_twisting import SuperTwistingObserver
from heli_sim.model import (RATE, VEL, HelicopterParams, angular_accel_nominal,
                            translational_accel_nominal)


class DisturbanceObserver:
    """d̂_V from (31) (λ_V, α_V) and d̂_Ω from (32) (λ_Ω, α_Ω), at period ``h``."""

    def __init__(self, params: HelicopterParams, lam_v: float, alpha_v: float,
                 lam_omega: float, alpha_omega: float, period_s: float):
        if not period_s > 0:
            raise ValueError(f"observer period must be > 0, got {period_s}")
        self.params = params
        self.h = period_s
        self.obs_v = SuperTwistingObserver(3, lam_v, alpha_v)
        self.obs_omega = SuperTwistingObserver(3, lam_omega, alpha_omega)
        self._x_prev: np.ndarray | None = None
        self._u = np.zeros(4)

    def set_command(self, u: np.ndarray) -> None:
        self._u = np.array(u, dtype=float)

    def update(self, x: np.ndarray) -> np.ndarray:
        """d̂(t_k) (6,) for the measured state x(t_k)."""
        if self._x_prev is not None:
            # Known part of (29)/(30) at the previous sample, held over the period.
            self.obs_v.propagate(translational_accel_nominal(self.params, self._x_prev, self._u), self.h)
            self.obs_omega.propagate(angular_accel_nominal(self.params, self._x_prev, self._u), self.h)
        self._x_prev = np.array(x, dtype=float)
        d_v = self.obs_v.estimate(x[VEL])
        d_omega = self.obs_omega.estimate(x[RATE])
        return np.concatenate([d_v, d_omega])
