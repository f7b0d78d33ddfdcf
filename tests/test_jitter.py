"""Loop statistics in fixed memory (heli_msgs_py.runtime.jitter) and the monitor's sample spool
(heli_control.recording.sample_spool): the same numbers as numpy on the same samples, within the
stated resolution, in memory that does not grow with the run."""

from __future__ import annotations

import math
import tracemalloc

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest

from heli_control.recording.sample_spool import SampleSpool, Series
from heli_msgs_py.runtime.jitter import (
    LOWEST_S,
    RELATIVE_RESOLUTION,
    LatencyStats,
    PeriodStats,
    QuantileHistogram,
)


def _close(got: float, exact: float) -> bool:
    """Within the histogram's stated resolution of the exact order statistic."""
    return abs(got - exact) <= max(RELATIVE_RESOLUTION * exact, LOWEST_S / 2) * (1 + 1e-12)


@settings(max_examples=60, deadline=None)
@given(log10=st.lists(st.floats(-7.5, 1.5), min_size=1, max_size=400),
       q=st.sampled_from([0.01, 0.5, 0.9, 0.99, 1.0]))
def test_histogram_quantiles_are_numpys_order_statistic_within_the_resolution(log10, q):
    values = 10.0 ** np.array(log10)
    h = QuantileHistogram()
    for v in values:
        h.add(float(v))
    exact = float(np.quantile(values, q, method="inverted_cdf"))
    assert _close(h.quantile(q), exact), (h.quantile(q), exact)
    assert h.count == values.size and h.max == values.max()
    assert h.mean == pytest.approx(values.mean(), rel=1e-12)


def test_period_stats_agree_with_numpy_over_the_run_and_per_minute():
    rng = np.random.default_rng(7)
    period = 1e-3
    # 150 s of a 1 kHz loop waking late by a few microseconds, with a rare large overrun
    late = rng.exponential(20e-6, 150_000) + (rng.random(150_000) < 1e-3) * 2e-3
    ticks = np.arange(150_000) * period + late
    stats = PeriodStats(period, window_s=60.0)
    for t in ticks:
        stats.add(float(t))
    s = stats.summary()
    err = np.abs(np.diff(ticks) - period)
    assert s["ticks"] == ticks.size
    assert s["achieved_rate_hz"] == pytest.approx((ticks.size - 1) / (ticks[-1] - ticks[0]),
                                                  rel=1e-12)
    assert s["jitter_max_s"] == err.max()
    for key, q in (("jitter_p50_s", 0.5), ("jitter_p99_s", 0.99)):
        assert _close(s[key], np.quantile(err, q, method="inverted_cdf")), key
    assert s["jitter_p99_frac"] == s["jitter_p99_s"] / period
    # Windows, from the rule in PeriodStats.add: a window closes with the first period ending
    # 60 s or more after its start; two closed ones (0-60, 60-120 s) and the open one.
    bounds, start = [0], ticks[0]
    for i in range(1, ticks.size):
        if ticks[i] - start >= 60.0:
            bounds.append(i)
            start = ticks[i]
    bounds.append(ticks.size - 1)
    windows = s["per_minute"]
    assert len(windows) == 3 and [w["periods"] for w in windows] == list(np.diff(bounds))
    for w, a, b in zip(windows, bounds, bounds[1:]):
        assert w["start_s"] == pytest.approx(ticks[a] - ticks[0], abs=1e-12)
        assert _close(w["jitter_p99_s"], np.quantile(err[a:b], 0.99, method="inverted_cdf"))
        assert w["jitter_max_s"] == err[a:b].max()


def _traced_growth(add, first: int, then: int) -> int:
    """Bytes allocated and still held after ``then`` more calls of ``add(i)``, having made
    ``first`` calls before the measurement starts."""
    for i in range(first):
        add(i)
    tracemalloc.start()
    try:
        before = tracemalloc.get_traced_memory()[0]
        for i in range(first, first + then):
            add(i)
        return tracemalloc.get_traced_memory()[0] - before
    finally:
        tracemalloc.stop()


def test_loop_statistics_memory_does_not_grow_with_the_periods():
    period = 1e-3
    stats = PeriodStats(period, window_s=math.inf)
    latency = LatencyStats()

    def add(i):
        stats.add(i * period + (i % 7) * 1e-6)
        latency.add(1e-4 + (i % 13) * 1e-5)
    # 200 000 more periods (200 s at 1 kHz) hold no more memory than a few small objects.
    grown = _traced_growth(add, 1000, 200_000)
    assert grown < 2048, f"{grown} bytes for 200 000 periods"
    assert stats.summary()["ticks"] == 201_000 and latency.summary()["count"] == 201_000
    # With minute windows the memory grows by one summary per minute, not per period.
    per_minute = PeriodStats(period)
    grown = _traced_growth(lambda i: per_minute.add(i * period), 1000, 300_000)
    assert len(per_minute.per_minute) == 5
    assert grown < 5 * 1024 + 2048, f"{grown} bytes for 5 minutes"


def test_latency_stats_agree_with_numpy():
    rng = np.random.default_rng(3)
    values = rng.lognormal(np.log(8e-4), 0.4, 20_000)
    stats = LatencyStats()
    for v in values:
        stats.add(float(v))
    s = stats.summary()
    assert s["count"] == values.size and s["max_s"] == values.max()
    assert s["mean_s"] == pytest.approx(values.mean(), rel=1e-12)
    assert _close(s["p50_s"], np.quantile(values, 0.5, method="inverted_cdf"))
    assert _close(s["p99_s"], np.quantile(values, 0.99, method="inverted_cdf"))
    assert LatencyStats().summary() == {"count": 0}
    assert PeriodStats(1e-3).summary() == {"ticks": 0}


def test_the_spool_gives_back_every_sample_bit_for_bit_the_last_of_a_stamp_winning():
    rng = np.random.default_rng(11)
    spool = SampleSpool(12, block_rows=64)   # 1000 samples: 15 blocks written, one in memory
    expected = {}
    for k in range(1000):
        stamp = 1_000_000 * (k - (k % 10 == 9))   # every tenth repeats the stamp before it
        row = rng.standard_normal(12) * 10.0 ** rng.integers(-300, 300, 12)
        spool.append(stamp, row)
        expected[stamp] = row
    got = spool.series()
    assert len(spool) == 1000 and got.stamps.tolist() == sorted(expected)
    for stamp, row in zip(got.stamps.tolist(), got.values):
        assert row.tobytes() == expected[stamp].tobytes()
    assert got.values.tobytes() == Series.from_dict(expected, 12).values.tobytes()
    spool.append(5, np.full(12, np.nan))        # more after reading: still in order
    again = spool.series()
    assert len(spool) == 1001 and again.stamps[0] == 0 and again.stamps[1] == 5
    assert np.isnan(again.values[1]).all()
    spool.close()


def test_series_at_gives_the_rows_of_the_stamps_it_has_and_nan_elsewhere():
    series = Series(np.array([10, 20, 30]), np.arange(6.0).reshape(3, 2))
    values, found = series.at(np.array([5, 10, 30, 40]))
    assert found.tolist() == [False, True, True, False]
    assert np.array_equal(values, [[np.nan, np.nan], [0, 1], [4, 5], [np.nan, np.nan]],
                          equal_nan=True)
    empty = Series(np.zeros(0, np.int64), np.zeros((0, 2)))
    assert not empty.at(np.array([1]))[1].any()


def test_the_spool_holds_one_block_in_memory_however_many_samples():
    spool = SampleSpool(12)
    row = np.arange(12.0)
    grown = _traced_growth(lambda i: spool.append(i, row), 5000, 100_000)
    assert grown < 4096, f"{grown} bytes for 100 000 samples"
    assert len(spool) == 105_000
    spool.close()
