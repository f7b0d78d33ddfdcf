"""Loop timing statistics in fixed memory: achieved rate, period jitter and latency percentiles.

A realtime node runs for hours, so nothing here keeps the samples: each value is counted into a
histogram with fixed geometric bins (:class:`QuantileHistogram`), whose size does not depend on
how many values it saw. Its quantiles have a stated resolution: the reported value lies within
:data:`RELATIVE_RESOLUTION` of the exact order statistic (numpy's ``inverted_cdf`` quantile of
the same samples) for values from :data:`LOWEST_S` to :data:`HIGHEST_S`, and within
``LOWEST_S / 2`` of it below that. Counts, means and maxima are exact.

:class:`PeriodStats` adds the loop's period errors per minute (``per_minute``), so a long run
shows whether its tail grows as it goes on.
"""

from __future__ import annotations

from array import array
import math

import numpy as np

#: Smallest value resolved (s); below it a value is counted as ``LOWEST_S / 2``.
LOWEST_S = 1e-7
#: Values at or above this (s) share the last bin (reported as the exact maximum).
HIGHEST_S = 100.0
#: Ratio of consecutive bin edges.
BIN_RATIO = 1.01
#: A quantile is reported at its bin's geometric centre: within this relative error.
RELATIVE_RESOLUTION = math.sqrt(BIN_RATIO) - 1.0
#: Length of the windows of :attr:`PeriodStats.per_minute` (s).
WINDOW_S = 60.0


class QuantileHistogram:
    """Non-negative values counted in fixed geometric bins: count, mean, maximum and quantiles in
    constant memory (about 17 kB).

    Bin 0 holds values below ``LOWEST_S``, bin i (1 ≤ i ≤ n) values in
    [LOWEST_S·r^(i-1), LOWEST_S·r^i), the last bin values from ``HIGHEST_S`` on.
    """

    _INV_LOG_RATIO = 1.0 / math.log(BIN_RATIO)
    BINS = int(math.ceil(math.log(HIGHEST_S / LOWEST_S) * _INV_LOG_RATIO)) + 2

    _ZEROS = array("q", bytes(8 * BINS))

    def __init__(self) -> None:
        self.counts = array("q", self._ZEROS)
        self.reset()

    def reset(self) -> None:
        """Forget every value (the bins are kept: no allocation)."""
        self.counts[:] = self._ZEROS
        self.count = 0
        self.total = 0.0
        self.max = -math.inf

    def add(self, value: float) -> None:
        """Count one value (a negative one in the lowest bin)."""
        if value < LOWEST_S:
            i = 0
        elif value >= HIGHEST_S:
            i = self.BINS - 1
        else:
            i = min(self.BINS - 2, int(math.log(value / LOWEST_S) * self._INV_LOG_RATIO) + 1)
        self.counts[i] += 1
        self.count += 1
        self.total += value
        if value > self.max:
            self.max = value

    def quantile(self, q: float) -> float:
        """The q-quantile (0 < q ≤ 1) as the order statistic of rank ceil(q·count), at the
        resolution stated in the module's docstring; NaN without values."""
        if self.count == 0:
            return math.nan
        rank = max(1, math.ceil(q * self.count - 1e-9))
        i = int(np.searchsorted(np.cumsum(np.frombuffer(self.counts, dtype=np.int64)), rank))
        if i == 0:
            return min(LOWEST_S / 2, self.max)
        if i == self.BINS - 1:
            return self.max
        # the bin's geometric centre, never above the largest value seen
        return min(LOWEST_S * BIN_RATIO ** (i - 0.5), self.max)

    @property
    def mean(self) -> float:
        return self.total / self.count if self.count else math.nan


class PeriodStats:
    """A periodic loop's timing from its wake-up times: achieved rate and |period − nominal|
    percentiles, over the whole run and per minute, in fixed memory (one entry per minute)."""

    def __init__(self, nominal_period_s: float, window_s: float = WINDOW_S) -> None:
        if not nominal_period_s > 0.0:
            raise ValueError(f"nominal period must be positive, got {nominal_period_s!r}")
        self.nominal_period_s = float(nominal_period_s)
        self.window_s = float(window_s)
        self.ticks = 0
        self.first: float | None = None
        self.last: float | None = None
        self.errors = QuantileHistogram()
        self._window = QuantileHistogram()
        self._window_start = 0.0
        #: One summary per closed window: start (s after the first tick), length, periods, p99,
        #: max.
        self.per_minute: list[dict] = []

    def add(self, t: float) -> None:
        """One wake-up at ``t`` (s, any monotonic clock). A window closes with the first period
        that ends ``window_s`` or more after its start; the next starts there."""
        if self.last is None:
            self.first = self._window_start = t
        else:
            err = abs(t - self.last - self.nominal_period_s)
            self.errors.add(err)
            self._window.add(err)
            if t - self._window_start >= self.window_s:
                self.per_minute.append(self._window_summary(t))
                self._window.reset()
                self._window_start = t
        self.last = t
        self.ticks += 1

    def _window_summary(self, end: float) -> dict:
        p99 = self._window.quantile(0.99)
        return {"start_s": self._window_start - self.first,
                "length_s": end - self._window_start, "periods": self._window.count,
                "jitter_p99_s": p99, "jitter_p99_frac": p99 / self.nominal_period_s,
                "jitter_max_s": self._window.max}

    def summary(self) -> dict:
        """The statistics so far (fewer than 3 ticks: the count only); ``per_minute`` ends with
        the window still open if it holds a period error."""
        if self.ticks < 3:
            return {"ticks": self.ticks}
        p99 = self.errors.quantile(0.99)
        windows = list(self.per_minute)
        if self._window.count:
            windows.append(self._window_summary(self.last))
        return {
            "ticks": self.ticks,
            "achieved_rate_hz": (self.ticks - 1) / (self.last - self.first),
            "nominal_rate_hz": 1.0 / self.nominal_period_s,
            "jitter_p50_s": self.errors.quantile(0.5),
            "jitter_p99_s": p99,
            "jitter_max_s": self.errors.max,
            "jitter_p99_frac": p99 / self.nominal_period_s,
            "jitter_resolution": RELATIVE_RESOLUTION,
            "per_minute": windows,
        }


class LatencyStats:
    """Latencies (s): count, mean, p50, p99 and maximum, in fixed memory."""

    def __init__(self) -> None:
        self.values = QuantileHistogram()

    def add(self, latency_s: float) -> None:
        self.values.add(latency_s)

    def summary(self) -> dict:
        h = self.values
        if h.count == 0:
            return {"count": 0}
        return {"count": h.count, "mean_s": h.mean, "p50_s": h.quantile(0.5),
                "p99_s": h.quantile(0.99), "max_s": h.max}
