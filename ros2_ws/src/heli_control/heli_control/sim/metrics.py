"""Run metrics (the keys of metrics.json), computed from time series alone.

The same function serves the offline simulator, the node graph and the bag
analyser, so a metric means the same thing everywhere. A run that keeps no time
series (a campaign's) is reduced to the same values as it flies, sample by
sample, by :func:`metrics_step_columns` on columns (the batch's runs, the compiled
loop's traced program), and :func:`metrics_of_sums` makes the dictionary. Errors are taken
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


def chatter_filters(period_s: float, cutoff_hz: float, window_s: float):
    """The two filters the chattering metrics run on each input, sampled at ``period_s``:

    * ``highpass`` (b0, a1, a2): a 2nd-order Butterworth high-pass at ``cutoff_hz`` by the
      bilinear transform with the cutoff prewarped (K = tan(π f_c h); scipy.signal.butter's
      coefficients, tests/test_chattering.py), b = b0·[1, -2, 1], a = [1, a1, a2]; all zero
      when the cutoff is at or above the Nyquist frequency (nothing of the input is above it);
    * ``beta``: the moving mean m_k = m_{k-1} + β (u_k - m_{k-1}), an exponential window of
      time constant window_s / 2 (the delay of a ``window_s`` boxcar), β = 1 - exp(-2h/w).
    """
    beta = -math.expm1(-2.0 * period_s / window_s)
    if cutoff_hz >= 0.5 / period_s:
        return (0.0, 0.0, 0.0), beta
    k = math.tan(math.pi * cutoff_hz * period_s)
    norm = 1.0 / (1.0 + math.sqrt(2.0) * k + k * k)
    return (norm, 2.0 * (k * k - 1.0) * norm, (1.0 - math.sqrt(2.0) * k + k * k) * norm), beta


def _chatter_filtered(v: list[float], b0: float, a1: float, a2: float, beta: float):
    """The high-passed input and its moving mean, sample by sample: the recurrences of
    :func:`metrics_step_columns` (direct form II transposed), on the whole series."""
    y, mean = [0.0] * len(v), [0.0] * len(v)
    s1 = s2 = 0.0
    m = v[0] if v else 0.0
    for k, x in enumerate(v):
        out = b0 * x + s1
        s1, s2 = (-2.0 * b0) * x + s2 - a1 * out, b0 * x - a2 * out
        m = beta * x + (1.0 - beta) * m if k else x
        y[k], mean[k] = out, m
    return np.array(y), np.array(mean)


def chattering_metrics(t: np.ndarray, u: np.ndarray, window: np.ndarray, cutoff_hz: float,
                       window_s: float) -> dict[str, dict[str, float | None]]:
    """How much each input of the series ``t``, ``u`` (n, 4) chatters over the samples
    ``window`` (a mask: the metrics' window), per channel:

    * ``control_hf_power_share``: the power of the input through the high-pass at
      ``cutoff_hz`` over its power about its mean (:func:`chatter_filters`);
    * ``control_std_about_moving_mean_rad``: its RMS about its moving mean over ``window_s``
      (the chatter a servo too slow to follow it would not see).

    The filters run from the first sample; the sums over the window only. The same
    recurrences as the runs reduced as they fly (:func:`metrics_step_columns`). None where
    undefined.
    """
    out: dict[str, dict[str, float | None]] = {"control_hf_power_share": {},
                                               "control_std_about_moving_mean_rad": {}}
    n, count = len(t), int(np.count_nonzero(window))
    period = float(np.median(np.diff(t))) if n > 1 else 0.0
    (b0, a1, a2), beta = (chatter_filters(period, cutoff_hz, window_s) if period > 0
                          else ((0.0, 0.0, 0.0), 0.0))
    for i, c in enumerate(CHANNELS):
        v = u[:, i]
        share = std = None
        if count and period > 0:
            y, mean = _chatter_filtered(v.tolist(), b0, a1, a2, beta)
            w = v[window]
            spread = float(np.sum(w * w) - np.sum(w) ** 2 / count)
            share = float(np.sum(y[window] ** 2)) / spread if spread > 0 else None
            std = math.sqrt(float(np.sum((w - mean[window]) ** 2)) / count)
        out["control_hf_power_share"][c] = share
        out["control_std_about_moving_mean_rad"][c] = std
    return out


def compute_metrics(t: np.ndarray, x: np.ndarray, u: np.ndarray, ref: np.ndarray,
                    ref_paper: np.ndarray, d_true: np.ndarray | None, d_hat: np.ndarray | None,
                    *, metrics_from_s: float = 5.0, chatter_cutoff_hz: float = 20.0,
                    chatter_window_s: float = 0.05) -> dict[str, Any]:
    """Tracking, attitude, control, chattering and observer metrics.

    Parameters
    ----------
    t : (n,) s; x : (n, 12) state; u : (n, 4) commands;
    ref, ref_paper : (n, 12) ReferenceSample arrays (given to the controller / raw scenario);
    d_true, d_hat : (n, 6) or None (no observer);
    chatter_cutoff_hz, chatter_window_s : see :func:`chattering_metrics`.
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
        **chattering_metrics(t, u, win, chatter_cutoff_hz, chatter_window_s),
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


#: The sums a run's metrics reduce to as it flies: the slots of :func:`metrics_step_columns`'
#: accumulator, one column each.
SUMS = ("count", "sq_pos", "max_pos", "final_pos", "sq_paper", "sq_yaw", "max_roll", "max_pitch",
        *(f"tv_{c}" for c in CHANNELS), *(f"max_u_{c}" for c in CHANNELS), "sq_obs_v",
        "sq_obs_w",
        # the chattering filters' coefficients (constant: initial_sums), then per channel the
        # filters' states and the sums of u, u², high-passed u² and (u - moving mean)²
        "hp_b0", "hp_a1", "hp_a2", "mean_beta",
        *(f"{slot}_{c}" for c in CHANNELS
          for slot in ("hp_s1", "hp_s2", "mean", "sum_u", "sq_u", "sq_hp", "sq_about_mean")))
SUM = {name: i for i, name in enumerate(SUMS)}


def initial_sums(zero, cfg) -> list:
    """The accumulator of :func:`metrics_step_columns` before the first sample: zeros (``zero``
    is 0.0 or a column of zeros) and the chattering filters' coefficients for ``cfg``'s control
    period and ``chatter_*`` parameters (a RunConfig)."""
    (b0, a1, a2), beta = chatter_filters(cfg.control_period_s, cfg.chatter_cutoff_hz,
                                         cfg.chatter_window_s)
    acc = [zero] * len(SUMS)
    for slot, value in (("hp_b0", b0), ("hp_a1", a1), ("hp_a2", a2), ("mean_beta", beta)):
        acc[SUM[slot]] = zero + value
    return acc


def _chatter_step(xp, acc, out, u, record, not_first, windowed):
    """The chattering filters and sums of :func:`chattering_metrics` after one more sample."""
    b0, a1, a2, beta = (acc[SUM[s]] for s in ("hp_b0", "hp_a1", "hp_a2", "mean_beta"))
    for i, c in enumerate(CHANNELS):
        def slot(name):
            return SUM[f"{name}_{c}"]
        v, s1, s2, mean = u[i], acc[slot("hp_s1")], acc[slot("hp_s2")], acc[slot("mean")]
        y = b0 * v + s1                          # direct form II transposed
        new_s1, new_s2 = (-2.0 * b0) * v + s2 - a1 * y, b0 * v - a2 * y
        new_mean = xp.where(not_first, beta * v + (1.0 - beta) * mean, v)
        r = v - new_mean
        for name, value, when in (("hp_s1", new_s1, record), ("hp_s2", new_s2, record),
                                  ("mean", new_mean, record),
                                  ("sum_u", acc[slot("sum_u")] + v, windowed),
                                  ("sq_u", acc[slot("sq_u")] + v * v, windowed),
                                  ("sq_hp", acc[slot("sq_hp")] + y * y, windowed),
                                  ("sq_about_mean", acc[slot("sq_about_mean")] + r * r,
                                   windowed)):
            out[slot(name)] = xp.where(when, value, acc[slot(name)])


def _max_keeping_nan(xp, m, v):
    """max(m, v), NaN once either is NaN (as numpy's max over a series holding one)."""
    return xp.where((m != m) | (v != v), math.nan, xp.where(v > m, v, m))


def _distance(xp, a, b, first):
    """|a - b| over entries first .. first+2, as :func:`row_distances` computes each row."""
    e0, e1, e2 = a[first] - b[first], a[first + 1] - b[first + 1], a[first + 2] - b[first + 2]
    return xp.sqrt((e0 * e0 + e1 * e1) + e2 * e2)


def metrics_step_columns(xp, acc, x, ref, paper, u, u_before, d_true, d_hat, flags,
                         with_observer: bool):
    """The accumulator ``acc`` (columns, slots :data:`SUMS`) after one more sample: what
    :func:`compute_metrics` reduces the series to, taken in time order.

    ``flags`` = (record, not first, in window): the run records this sample (a batch's ended
    runs do not); it is not the first sample (the total variation needs ``u_before``, the
    previous command); t >= metrics_from_s (the errors' window). Maxima and the final error
    are exact; the sums of squares differ from numpy's pairwise sums by round-off only.
    """
    record, not_first, in_window = flags
    out = list(acc)

    def keep(slot, value, when=record):
        out[SUM[slot]] = xp.where(when, value, acc[SUM[slot]])

    def add(slot, value, when):
        keep(slot, acc[SUM[slot]] + value, when)

    def peak(slot, value, when=record):
        keep(slot, _max_keeping_nan(xp, acc[SUM[slot]], value), when)

    pos = _distance(xp, x, ref, 0)
    keep("final_pos", pos)
    peak("max_roll", xp.abs(x[6]))
    peak("max_pitch", xp.abs(x[7]))
    for i, c in enumerate(CHANNELS):
        peak(f"max_u_{c}", xp.abs(u[i]))
        add(f"tv_{c}", xp.abs(u[i] - u_before[i]), record & not_first)
    windowed = record & in_window
    add("count", 1.0, windowed)
    add("sq_pos", pos * pos, windowed)
    peak("max_pos", pos, windowed)
    paper_pos = _distance(xp, x, paper, 0)
    add("sq_paper", paper_pos * paper_pos, windowed)
    yaw_diff = ref[9] - x[8]
    yaw = xp.atan2(xp.sin(yaw_diff), xp.cos(yaw_diff))
    add("sq_yaw", yaw * yaw, windowed)
    if with_observer:
        ev, ew = _distance(xp, d_hat, d_true, 0), _distance(xp, d_hat, d_true, 3)
        add("sq_obs_v", ev * ev, windowed)
        add("sq_obs_w", ew * ew, windowed)
    _chatter_step(xp, acc, out, u, record, not_first, windowed)
    return out


def metrics_of_sums(acc, has_observer: bool) -> dict[str, Any]:
    """compute_metrics' dictionary from one run's sums (``acc``, slots :data:`SUMS`)."""
    acc = [float(v) for v in acc]
    n = acc[SUM["count"]]

    def rms(slot: str) -> float | None:
        return math.sqrt(acc[SUM[slot]] / n) if n > 0 else None

    m = {
        "rms_pos_error_m": rms("sq_pos"),
        "rms_pos_error_vs_paper_m": rms("sq_paper"),
        "max_pos_error_m": acc[SUM["max_pos"]] if n > 0 else None,
        "final_pos_error_m": acc[SUM["final_pos"]],
        "rms_yaw_error_rad": rms("sq_yaw"),
        "max_abs_roll_rad": acc[SUM["max_roll"]],
        "max_abs_pitch_rad": acc[SUM["max_pitch"]],
        "control_total_variation": {c: acc[SUM[f"tv_{c}"]] for c in CHANNELS},
        "max_abs_control": {c: acc[SUM[f"max_u_{c}"]] for c in CHANNELS},
        "observer_rms_error": ({"dV": rms("sq_obs_v"), "dOmega": rms("sq_obs_w")}
                               if has_observer else None),
        "control_hf_power_share": {}, "control_std_about_moving_mean_rad": {},
    }
    for c in CHANNELS:
        spread = acc[SUM[f"sq_u_{c}"]] - acc[SUM[f"sum_u_{c}"]] ** 2 / n if n > 0 else 0.0
        m["control_hf_power_share"][c] = (acc[SUM[f"sq_hp_{c}"]] / spread if spread > 0
                                          else None)
        m["control_std_about_moving_mean_rad"][c] = rms(f"sq_about_mean_{c}")
    return finite_or_none(m)
