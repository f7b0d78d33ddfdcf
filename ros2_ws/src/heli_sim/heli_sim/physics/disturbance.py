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


@dataclass(frozen=True)
class CompoundedDisturbance:
    """d(t, x) = uncertainty_scale·Δ x + wind_scale·d_wind(t); ``enabled=False`` gives zero.

    Frozen: Δ is read into floats when the object is made (replace() makes a new one).
    """

    delta: np.ndarray
    enabled: bool = True
    uncertainty_scale: float = 1.0
    wind_scale: float = 1.0

    @classmethod
    def from_seed(cls, seed: int, enabled: bool = True, uncertainty_scale: float = 1.0,
                  wind_scale: float = 1.0) -> "CompoundedDisturbance":
        return cls(draw_uncertainty(seed), enabled, uncertainty_scale, wind_scale)

    def __post_init__(self):
        delta = np.asarray(self.delta, dtype=float)
        if delta.shape != (6, 12):
            raise ValueError(f"the uncertainty matrix must be (6, 12), got {delta.shape}")
        # Δ's rows as floats, copied here: __call__ runs in every RK4 stage, where numpy's
        # per-call cost on a (6, 12) product would be most of the work.
        object.__setattr__(self, "_rows", tuple(tuple(row) for row in delta.tolist()))
        object.__setattr__(self, "_wind", tuple(WIND_AMPLITUDE.tolist()))

    def __call__(self, t: float, x: np.ndarray) -> np.ndarray:
        """d(t, x) (6,), element by element as ``us * uncertainty_product(Δ, x) + ws * wind(t)``
        computes it with arrays: the same operations in the same order, so the same bits."""
        if not self.enabled:
            return np.zeros(6)
        x0, x1, x2, x3, x4, x5, x6, x7, x8, x9, x10, x11 = (
            x.tolist() if isinstance(x, np.ndarray) else x)
        s = math.sin(WIND_OMEGA_RAD_S * t)
        us, ws = self.uncertainty_scale, self.wind_scale
        # Each Δx entry written out: Python adds left to right, as uncertainty_product does.
        return np.array([us * (r0 * x0 + r1 * x1 + r2 * x2 + r3 * x3 + r4 * x4 + r5 * x5
                               + r6 * x6 + r7 * x7 + r8 * x8 + r9 * x9 + r10 * x10 + r11 * x11)
                         + ws * (amp * s)
                         for (r0, r1, r2, r3, r4, r5, r6, r7, r8, r9, r10, r11), amp
                         in zip(self._rows, self._wind)])


def uncertainty_product(delta: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Δx, each entry the sum of its 12 products taken left to right: Δ (..., 6, 12) and
    x (..., 12) give (..., 6) (one run, or N runs at once).

    ``np.add.accumulate`` is a sequential recurrence by definition, so the order is fixed: the
    compiled offline loop's scalar loop and the batch compute the same bits; a BLAS
    ``delta @ x`` would pick its own order.
    """
    return np.add.accumulate(delta * x[..., None, :], axis=-1)[..., -1]
