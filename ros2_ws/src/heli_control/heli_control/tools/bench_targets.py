"""The targets the bench reports its figures against, and the realtime loops' target rule."""

from __future__ import annotations

FLOOR_RATIO_TARGET = 1.5        # lockstep step cost within 1.5x of the bare round-trip floor
OFFLINE_RTF_TARGET = 300.0      # one offline run at 1 kHz at least 300x faster than real time
JITTER_P99_TARGET = 0.10        # realtime p99 period error under 10 % of the period, or
JITTER_OVER_FLOOR_TARGET = 1.5  # within 1.5x of the floor's where the floor is above 10 %
RATE_TOLERANCE = 0.02           # "holds its rates": achieved within 2 % of nominal
CAMPAIGN_RUNS_PER_S_TARGET = 33.0  # 10 000 runs of the 25 s slalom in 5 minutes
FAULT_CAMPAIGN_RATIO_TARGET = 0.5  # a faulted campaign at least half the fault-free one's rate


def jitter_target_met(st: dict, floor: dict | None) -> bool:
    """Rate held and p99 < JITTER_P99_TARGET of the period, or within JITTER_OVER_FLOOR_TARGET
    of the floor where the floor's own p99 is above that."""
    held = abs(st["achieved_rate_hz"] / st["nominal_rate_hz"] - 1.0) <= RATE_TOLERANCE
    if st["jitter_p99_frac"] < JITTER_P99_TARGET:
        return held
    return (held and floor is not None and floor["jitter_p99_frac"] >= JITTER_P99_TARGET
            and st["jitter_p99_s"] <= JITTER_OVER_FLOOR_TARGET * floor["jitter_p99_s"])
