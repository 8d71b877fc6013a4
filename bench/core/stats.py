"""Constant-memory latency statistics.

:class:`Histogram` keeps counts in fixed log-spaced buckets (1 % relative width
from 1 µs to ~1000 s), so p50/p99/max of millions of samples cost a few KB and a
``math.log`` per sample: replay lateness, step compute times and frame
latencies all use it.
"""

from __future__ import annotations

import math

_RATIO = 1.01
_LOG_RATIO = math.log(_RATIO)
_N_BUCKETS = int(math.log(1e9) / _LOG_RATIO) + 2  # 1 µs … 1e9 µs


class Histogram:
    """Log-bucketed histogram of non-negative values in microseconds.

    Values below 1 µs land in bucket 0; percentiles are reported as the bucket's
    geometric centre (±0.5 %), ``max_us``/``min_us`` are exact.
    """

    __slots__ = ("_counts", "count", "max_us", "min_us", "nonfinite", "sum_us")

    def __init__(self) -> None:
        self._counts = [0] * _N_BUCKETS
        self.count = 0
        self.sum_us = 0.0
        self.max_us = 0.0
        self.min_us = math.inf
        self.nonfinite = 0  #: NaN/inf values offered and not recorded (a caller's bug, counted)

    def add_us(self, value_us: float) -> None:
        """Record one value [µs]; negative values count as 0, NaN and inf are only counted."""
        if not math.isfinite(value_us):  # don't poison the figures; visible in .nonfinite
            self.nonfinite += 1
            return
        v = value_us if value_us > 0.0 else 0.0
        i = int(math.log(v) / _LOG_RATIO) + 1 if v >= 1.0 else 0
        if i >= _N_BUCKETS:
            i = _N_BUCKETS - 1
        self._counts[i] += 1
        self.count += 1
        self.sum_us += v
        if v > self.max_us:
            self.max_us = v
        if v < self.min_us:
            self.min_us = v

    def add_s(self, value_s: float) -> None:
        """Record one value given in seconds."""
        self.add_us(value_s * 1e6)

    def merge(self, other: Histogram) -> None:
        """Add another histogram's samples to this one."""
        for i, c in enumerate(other._counts):
            if c:
                self._counts[i] += c
        self.count += other.count
        self.nonfinite += other.nonfinite
        self.sum_us += other.sum_us
        self.max_us = max(self.max_us, other.max_us)
        self.min_us = min(self.min_us, other.min_us)

    def percentile_us(self, q: float) -> float:
        """The ``q``-th percentile (0–100) [µs]; 0.0 when empty."""
        if not self.count:
            return 0.0
        if not 0.0 <= q <= 100.0:
            raise ValueError("percentile must be within 0..100")
        rank = max(1, math.ceil(q / 100.0 * self.count))
        seen = 0
        for i, c in enumerate(self._counts):
            seen += c
            if seen >= rank:
                if i == 0:
                    return min(self.max_us, 0.5)
                centre = _RATIO ** (i - 1) * math.sqrt(_RATIO)
                return min(max(centre, self.min_us), self.max_us)
        return self.max_us

    @property
    def mean_us(self) -> float:
        return self.sum_us / self.count if self.count else 0.0

    def summary(self, prefix: str = "") -> dict[str, float]:
        """``{prefix}p50/p99/max`` [µs] and count, rounded for reports."""
        return {
            f"{prefix}p50": round(self.percentile_us(50), 1),
            f"{prefix}p99": round(self.percentile_us(99), 1),
            f"{prefix}max": round(self.max_us, 1),
            f"{prefix}count": self.count,
        }
