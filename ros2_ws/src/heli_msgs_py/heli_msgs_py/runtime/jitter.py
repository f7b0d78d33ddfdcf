"""Loop timing statistics: achieved rate, period jitter percentiles, latency percentiles."""

from __future__ import annotations

import numpy as np


def period_stats(tick_times_s, nominal_period_s: float) -> dict:
    """Achieved rate and |period - nominal| percentiles (s and as a fraction of the period)."""
    t = np.asarray(tick_times_s, dtype=float)
    if t.size < 3:
        return {"ticks": int(t.size)}
    dt = np.diff(t)
    err = np.abs(dt - nominal_period_s)
    return {
        "ticks": int(t.size),
        "achieved_rate_hz": float((t.size - 1) / (t[-1] - t[0])),
        "nominal_rate_hz": 1.0 / nominal_period_s,
        "jitter_p50_s": float(np.percentile(err, 50)),
        "jitter_p99_s": float(np.percentile(err, 99)),
        "jitter_max_s": float(err.max()),
        "jitter_p99_frac": float(np.percentile(err, 99) / nominal_period_s),
    }


def latency_stats(latencies_s) -> dict:
    a = np.asarray(latencies_s, dtype=float)
    if a.size == 0:
        return {"count": 0}
    return {"count": int(a.size), "mean_s": float(a.mean()), "p50_s": float(np.percentile(a, 50)),
            "p99_s": float(np.percentile(a, 99)), "max_s": float(a.max())}
