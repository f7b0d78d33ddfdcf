"""The two arithmetic back ends every equation of the core is written against.

Each equation of the plant, observer and controllers is written once, as a
function of *columns* and an operations namespace ``xp``:

* :data:`SCALAR` — a column is a Python float and ``xp`` wraps :mod:`math`:
  the fast path of one run (the nodes and the offline simulator), where
  numpy's per-call cost on 2- and 3-vectors would dominate;
* :data:`BATCH` — a column is a numpy array of shape (N,), one entry per run,
  and ``xp`` wraps numpy: the Monte Carlo engine (:mod:`heli_control.sim.batch`).

Branches of a guard are written as ``xp.where(cond, a, b)`` with both sides
finite, so the same source serves both. Only functions that give the same
bits on floats and on float64 arrays are used where it matters (sin, cos,
sqrt; no tan, no hypot: numpy's differ from libm's in the last bit; atan2 is
libm's in both).
"""

from __future__ import annotations

import math

import numpy as np


class ScalarOps:
    """``xp`` for float columns."""

    name = "scalar"
    sin = staticmethod(math.sin)
    cos = staticmethod(math.cos)
    sqrt = staticmethod(math.sqrt)
    atan2 = staticmethod(math.atan2)
    copysign = staticmethod(math.copysign)
    isfinite = staticmethod(math.isfinite)
    abs = staticmethod(abs)

    @staticmethod
    def where(cond, a, b):
        return a if cond else b

    @staticmethod
    def nonfinite(v: float) -> bool:
        return not math.isfinite(v)

    @staticmethod
    def sign(v: float) -> float:
        """numpy.sign on a float: -1, 0 or 1."""
        return 1.0 if v > 0.0 else (-1.0 if v < 0.0 else 0.0 * v)

    @staticmethod
    def clip(v: float, lo: float, hi: float) -> float:
        return lo if v < lo else (hi if v > hi else v)


class BatchOps:
    """``xp`` for (N,) array columns."""

    name = "batch"
    sin = staticmethod(np.sin)
    cos = staticmethod(np.cos)
    sqrt = staticmethod(np.sqrt)
    copysign = staticmethod(np.copysign)
    isfinite = staticmethod(np.isfinite)
    abs = staticmethod(np.abs)
    where = staticmethod(np.where)
    sign = staticmethod(np.sign)
    clip = staticmethod(np.clip)

    @staticmethod
    def nonfinite(v: np.ndarray) -> np.ndarray:
        return ~np.isfinite(v)

    @staticmethod
    def atan2(y: np.ndarray, x: np.ndarray) -> np.ndarray:
        """libm's atan2 per entry: numpy's differs from libm's in the last bit for some inputs."""
        return _ATAN2(y, x).astype(float)


_ATAN2 = np.frompyfunc(math.atan2, 2, 1)


SCALAR = ScalarOps()
BATCH = BatchOps()
