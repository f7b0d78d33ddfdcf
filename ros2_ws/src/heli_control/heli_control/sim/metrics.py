"""Run metrics (the keys of metrics.json), computed from time series alone.

The same function serves the offline simulator, the node graph and the bag
analyser, so a metric means the same thing everywhere. Errors are taken
over t ∈ [metrics_from_s, end] (5 s by default, after the start transient).
Values that cannot be computed (a run that ended before 5 s) are ``None``,
never NaN, so the JSON stays valid.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

CHANNELS = ("col", "lon", "lat", "ped")


def _rms(v: np.ndarray) -> float | None:
    return float(np.sqrt(np.mean(v ** 2))) if v.size else None


def row_distances(a: np.ndarray, b: np.ndarray, first: int) -> np.ndarray:
    """|a_k - b_k| over columns first .. first+2 of (n, m) ``a`` and ``b``:
    ``np.linalg.norm(a[:, first:first+3] - b[:, first:first+3], axis=1)``'s values to the bit
    (it adds the three squares left to right), the squares and sums taken column by column,
    which numpy does several times faster than a reduction over rows of three."""
    e = a[:, first:first + 3] - b[:, first:first + 3]
    e0, e1, e2 = e[:, 0], e[:, 1], e[:, 2]
    return np.sqrt((e0 * e0 + e1 * e1) + e2 * e2)


def _max(v: np.ndarray) -> float | None:
    return float(np.max(v)) if v.size else None


def compute_metrics(t: np.ndarray, x: np.ndarray, u: np.ndarray, ref: np.ndarray,
                    ref_paper: np.ndarray, d_true: np.ndarray | None, d_hat: np.ndarray | None,
                    *, metrics_from_s: float = 5.0) -> dict[str, Any]:
    """Tracking, attitude, control and observer metrics.

    Parameters
    ----------
    t : (n,) s; x : (n, 12) state; u : (n, 4) commands;
    ref, ref_paper : (n, 12) ReferenceSample arrays (given to the controller / raw scenario);
    d_true, d_hat : (n, 6) or None (no observer).
    """
    t = np.asarray(t, dtype=float)
    win = t >= metrics_from_s
    pos_err = row_distances(x, ref, 0)
    yaw_diff = (ref[:, 9] - x[:, 8])[win]
    yaw_err = np.arctan2(np.sin(yaw_diff), np.cos(yaw_diff))
    du = np.abs(np.diff(u, axis=0)) if len(u) > 1 else np.zeros((0, 4))
    m: dict[str, Any] = {
        "rms_pos_error_m": _rms(pos_err[win]),
        "rms_pos_error_vs_paper_m": _rms(row_distances(x, ref_paper, 0)[win]),
        "max_pos_error_m": _max(pos_err[win]),
        "final_pos_error_m": float(pos_err[-1]) if len(pos_err) else None,
        "rms_yaw_error_rad": _rms(yaw_err),
        "max_abs_roll_rad": float(np.max(np.abs(x[:, 6]))),
        "max_abs_pitch_rad": float(np.max(np.abs(x[:, 7]))),
        "control_total_variation": {c: float(du[:, i].sum()) for i, c in enumerate(CHANNELS)},
        "max_abs_control": {c: float(np.max(np.abs(u[:, i]))) for i, c in enumerate(CHANNELS)},
        "observer_rms_error": None,
    }
    if d_hat is not None and d_true is not None:
        m["observer_rms_error"] = {"dV": _rms(row_distances(d_hat, d_true, 0)[win]),
                                   "dOmega": _rms(row_distances(d_hat, d_true, 3)[win])}
    return finite_or_none(m)


def finite_or_none(v):
    """NaN/inf → None at any depth, so metrics.json is always valid JSON."""
    if isinstance(v, dict):
        return {k: finite_or_none(x) for k, x in v.items()}
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v
