"""Fixed-step RK4 with a zero-order-hold input, and the plant that uses it.

The plant owns simulated time. Between two control samples the input is held
constant (ZOH), and the model is integrated with ``substeps`` RK4 steps of
``dt = period / substeps``; the disturbance d(t, x) is evaluated inside every
RK4 stage, so it is integrated as part of the dynamics.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from heli_sim.numerics.columns import SCALAR
from heli_sim.physics.disturbance import CompoundedDisturbance
from heli_sim.physics.model import STATE_DIM, HelicopterParams, derivative_columns
from heli_sim.physics.safety import all_finite

Rhs = Callable[[float, np.ndarray], np.ndarray]


def rk4_step(f: Rhs, t: float, x: np.ndarray, dt: float) -> np.ndarray:
    """One classical Runge-Kutta step of ẋ = f(t, x)."""
    k1 = f(t, x)
    k2 = f(t + 0.5 * dt, x + (0.5 * dt) * k1)
    k3 = f(t + 0.5 * dt, x + (0.5 * dt) * k2)
    k4 = f(t + dt, x + dt * k3)
    return x + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def integrate_held(f: Rhs, t0: float, x: np.ndarray, period_s: float,
                   substeps: int) -> tuple[np.ndarray, float]:
    """``substeps`` RK4 steps of ẋ = f(t, x) over ``period_s`` from t0 (the input held in f).

    Returns (x, t). Works on a state (12,) and on a batch (12, N) alike; the plant and the batch
    engine both call it.
    """
    dt = period_s / substeps
    t = t0
    for i in range(substeps):
        x = rk4_step(f, t, x, dt)
        t = t0 + (i + 1) * dt
    return x, t


class HelicopterPlant:
    """The simulated helicopter: state, simulated time, RK4 with ZOH input.

    Parameters
    ----------
    params : HelicopterParams
        Table 1 of the plant (may differ from the controller's model).
    disturbance : CompoundedDisturbance
        d(t, x) of Section 5.
    x0 : (12,) array
        Initial state [P V Θ Ω], NED/FRD.
    integration_step_s : float
        Largest RK4 step; a control period is split into whole substeps.
    """

    def __init__(self, params: HelicopterParams, disturbance: CompoundedDisturbance,
                 x0: np.ndarray, integration_step_s: float = 1e-3, t0: float = 0.0):
        if not integration_step_s > 0.0:
            raise ValueError(f"integration_step_s must be > 0, got {integration_step_s}")
        x0 = np.asarray(x0, dtype=float)
        if x0.shape != (STATE_DIM,) or not np.all(np.isfinite(x0)):
            raise ValueError(f"initial state must be 12 finite numbers, got {x0!r}")
        self.params = params
        self.disturbance = disturbance
        self.integration_step_s = integration_step_s
        self.x = x0.copy()
        self.t = float(t0)

    def rhs(self, u: np.ndarray) -> Rhs:
        """ẋ = f(t, x) with ``u`` held: ``model.derivatives`` with d(t, x) inside (u and the
        coefficients taken as floats once, not in each of the four RK4 stages)."""
        coefficients, dist, u_cols = self.params.coefficients, self.disturbance, u.tolist()
        return lambda t, x: np.array(derivative_columns(SCALAR, coefficients, x.tolist(), u_cols,
                                                        dist(t, x).tolist()))

    def substeps_for(self, period_s: float) -> int:
        """Whole RK4 substeps per control period, none longer than integration_step_s."""
        return max(1, int(np.ceil(period_s / self.integration_step_s - 1e-9)))

    def step(self, u: np.ndarray, period_s: float) -> np.ndarray:
        """Hold ``u`` for ``period_s`` and integrate; returns the new state."""
        u = np.asarray(u, dtype=float)
        if u.shape != (4,) or not all_finite(u):
            raise ValueError(f"command must be 4 finite numbers, got {u!r}")
        self.x, self.t = integrate_held(self.rhs(u), self.t, self.x, period_s,
                                        self.substeps_for(period_s))
        return self.x

    def disturbance_now(self) -> np.ndarray:
        """The true d(t, x) at the current state (for observer evaluation)."""
        return self.disturbance(self.t, self.x)
