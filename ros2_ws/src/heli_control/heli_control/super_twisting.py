"""Super-twisting building blocks of Fang et al. (2015), discretised at a fixed period.

* :class:`SuperTwistingLaw` — multivariable super-twisting control law (85);
* :class:`SuperTwistingObserver` — the state-like observer (31)/(32) for one
  channel group (V or Ω);
* :class:`StaDifferentiator` — the super-twisting exact differentiator (89).

All three are integrated with forward Euler at the period ``h`` they are called
with (the control period), as a discrete-time controller would be. The unit
vector s/‖s‖ and s/‖s‖^{1/2} are defined as 0 at s = 0, so nothing divides by
zero and no NaN appears.
"""

from __future__ import annotations

import math

import numpy as np


def unit(s: np.ndarray) -> np.ndarray:
    """s/‖s‖, and 0 at s = 0 (the multivariable sign of (85))."""
    n = math.sqrt(float(np.dot(s, s)))
    return s / n if n > 0.0 else np.zeros_like(s)


def sqrt_unit(s: np.ndarray) -> np.ndarray:
    """s/‖s‖^{1/2}, and 0 at s = 0."""
    n = math.sqrt(float(np.dot(s, s)))
    return s / math.sqrt(n) if n > 0.0 else np.zeros_like(s)


class SuperTwistingLaw:
    """Multivariable super-twisting law (85)::

        v = -λ s/‖s‖^{1/2} - k_lin s + z,     ż = -α s/‖s‖

    ``k_lin = 0`` is the paper's law; ``k_lin > 0`` restores the linear term of
    the multivariable algorithm of ref. [23] (Nagesh & Edwards), which the paper
    removed (Remark 3, third point).

    Parameters
    ----------
    dim : int
        Size m of s.
    lam, alpha : float
        λ and α of (85), > 0.
    k_lin : float
        Linear gain, >= 0 (1/s).
    """

    def __init__(self, dim: int, lam: float, alpha: float, k_lin: float = 0.0):
        if not (lam > 0 and alpha > 0 and k_lin >= 0):
            raise ValueError(f"super-twisting gains must be λ>0, α>0, k_lin>=0; got {lam}, {alpha}, {k_lin}")
        self.dim, self.lam, self.alpha, self.k_lin = dim, lam, alpha, k_lin
        self.z = np.zeros(dim)

    def reset(self) -> None:
        self.z = np.zeros(self.dim)

    def __call__(self, s: np.ndarray, h: float) -> np.ndarray:
        """v for sliding variable ``s``; advances z by one period ``h``."""
        v = -self.lam * sqrt_unit(s) - self.k_lin * s + self.z
        self.z = self.z - (h * self.alpha) * unit(s)
        return v


class SignLaw:
    """First-order sliding-mode reaching law v = -k sign(s) - k_lin s, component-wise (BSMC baseline).

    ``k_lin = 0`` is the pure switching term; ``k_lin > 0`` is the classic
    "constant plus proportional rate" reaching law.
    """

    def __init__(self, dim: int, k: float, k_lin: float = 0.0):
        if not (k > 0 and k_lin >= 0):
            raise ValueError(f"switching gains must be k>0, k_lin>=0; got {k}, {k_lin}")
        self.dim, self.k, self.k_lin = dim, k, k_lin

    def reset(self) -> None:
        pass

    def __call__(self, s: np.ndarray, h: float) -> np.ndarray:
        return -self.k * np.sign(s) - self.k_lin * s


class SuperTwistingObserver:
    """State-like super-twisting observer (31)/(32) for ẋ = f(·) + d::

        x̂̇ = f + d̂,   d̂ = λ e/‖e‖^{1/2} + z,   ż = α e/‖e‖,   e = x - x̂

    Call :meth:`estimate` with each measurement, then :meth:`propagate` with the
    nominal derivative f over the following period.
    """

    def __init__(self, dim: int, lam: float, alpha: float):
        if not (lam > 0 and alpha > 0):
            raise ValueError(f"observer gains must be > 0, got λ={lam}, α={alpha}")
        self.dim, self.lam, self.alpha = dim, lam, alpha
        self.x_hat: np.ndarray | None = None
        self.z = np.zeros(dim)
        self.e = np.zeros(dim)
        self.d_hat = np.zeros(dim)

    def estimate(self, x_meas: np.ndarray) -> np.ndarray:
        """d̂ at the time of ``x_meas``. The first call initialises x̂ = x."""
        if self.x_hat is None:
            self.x_hat = np.array(x_meas, dtype=float)
        self.e = x_meas - self.x_hat
        self.d_hat = self.lam * sqrt_unit(self.e) + self.z
        return self.d_hat

    def propagate(self, f_nominal: np.ndarray, h: float) -> None:
        """Advance x̂ and z over one period with the last estimate (forward Euler)."""
        if self.x_hat is None:
            raise RuntimeError("propagate() before the first estimate()")
        self.x_hat = self.x_hat + h * (f_nominal + self.d_hat)
        self.z = self.z + (h * self.alpha) * unit(self.e)


class StaDifferentiator:
    """Super-twisting exact differentiator (89), one per component of a vector signal::

        x̂̇ = -k1 |x̂ - x|^{1/2} sign(x̂ - x) + v̂,    v̂̇ = -k2 sign(x̂ - x)

    :meth:`__call__` takes the sample x(t_k) and returns v̂, the estimate of ẋ(t_k).
    The first sample initialises x̂ = x and v̂ = 0.
    """

    def __init__(self, dim: int, k1: float, k2: float):
        if not (k1 > 0 and k2 > 0):
            raise ValueError(f"differentiator gains must be > 0, got k1={k1}, k2={k2}")
        self.dim, self.k1, self.k2 = dim, k1, k2
        self.x_hat: np.ndarray | None = None
        self.v_hat = np.zeros(dim)

    def reset(self) -> None:
        self.x_hat = None
        self.v_hat = np.zeros(self.dim)

    def __call__(self, x: np.ndarray, h: float) -> np.ndarray:
        if self.x_hat is None:
            self.x_hat = np.array(x, dtype=float)
            return self.v_hat.copy()
        err = self.x_hat - x
        sgn = np.sign(err)
        self.x_hat = self.x_hat + h * (-self.k1 * np.sqrt(np.abs(err)) * sgn + self.v_hat)
        self.v_hat = self.v_hat - (h * self.k2) * sgn
        return self.v_hat.copy()
