"""Compounded disturbance of Section 5: d = Δ x + d_wind.

Δ ∈ R^{6×12} has entries uniform in (-0.1, 0.1), drawn as
``numpy.random.default_rng(seed).uniform(-0.1, 0.1, size=(6, 12))`` so that a
seed means the same Δ in every tool of the stack; d_wind = [sin(0.1t),
2 sin(0.1t), 0.5 sin(0.1t), 0, 0, 0]. The first three entries of d are d_V
(m/s², world NED), the last three d_Ω (rad/s², body FRD).
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

#: Amplitudes of d_wind per channel (Section 5).
WIND_AMPLITUDE = np.array([1.0, 2.0, 0.5, 0.0, 0.0, 0.0])
WIND_OMEGA_RAD_S = 0.1


def draw_uncertainty(seed: int) -> np.ndarray:
    """The model-uncertainty matrix Δ (6, 12) for ``seed``."""
    return np.random.default_rng(seed).uniform(-0.1, 0.1, size=(6, 12))


def wind(t: float) -> np.ndarray:
    """d_wind(t) (6,)."""
    return WIND_AMPLITUDE * math.sin(WIND_OMEGA_RAD_S * t)


@dataclass
class CompoundedDisturbance:
    """d(t, x) = uncertainty_scale·Δ x + wind_scale·d_wind(t); ``enabled=False`` gives zero."""

    delta: np.ndarray
    enabled: bool = True
    uncertainty_scale: float = 1.0
    wind_scale: float = 1.0

    @classmethod
    def from_seed(cls, seed: int, enabled: bool = True, uncertainty_scale: float = 1.0,
                  wind_scale: float = 1.0) -> "CompoundedDisturbance":
        return cls(draw_uncertainty(seed), enabled, uncertainty_scale, wind_scale)

    def __call__(self, t: float, x: np.ndarray) -> np.ndarray:
        if not self.enabled:
            return np.zeros(6)
        return (self.uncertainty_scale * uncertainty_product(self.delta, x)
                + self.wind_scale * wind(t))


def uncertainty_product(delta: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Δx, each entry the sum of its 12 products taken left to right: Δ (..., 6, 12) and
    x (..., 12) give (..., 6) (one run, or N runs at once).

    ``np.add.accumulate`` is a sequential recurrence by definition, so the order is fixed: the
    compiled offline loop's scalar loop and the batch compute the same bits; a BLAS
    ``delta @ x`` would pick its own order.
    """
    return np.add.accumulate(delta * x[..., None, :], axis=-1)[..., -1]
