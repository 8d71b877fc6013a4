import random

import pytest

from bench.core.stats import Histogram


def test_percentiles_within_one_percent():
    rng = random.Random(1)
    values = [rng.expovariate(1 / 200.0) + 1.0 for _ in range(50_000)]
    h = Histogram()
    for v in values:
        h.add_us(v)
    values.sort()
    for q in (50, 90, 99):
        exact = values[int(q / 100 * len(values)) - 1]
        assert h.percentile_us(q) == pytest.approx(exact, rel=0.011)
    assert h.max_us == max(values)
    assert h.count == len(values)


def test_empty_sub_microsecond_and_negative():
    h = Histogram()
    assert h.percentile_us(99) == 0.0
    h.add_us(-5.0)
    h.add_us(0.2)
    h.add_us(float("inf"))
    h.add_s(float("nan"))
    assert h.nonfinite == 2
    assert h.count == 2 and h.max_us == 0.2 and h.percentile_us(50) <= 0.5
    with pytest.raises(ValueError):
        h.percentile_us(101)


def test_merge_and_summary():
    a, b = Histogram(), Histogram()
    for v in (10, 20, 30):
        a.add_us(v)
    b.add_s(1e-3)
    a.merge(b)
    s = a.summary("lat_us_")
    assert s["lat_us_count"] == 4 and s["lat_us_max"] == 1000.0
    assert s["lat_us_p50"] == pytest.approx(20, rel=0.011)


def test_scaled_clock_runs_factor_times_faster():
    from bench.core.clock import FakeClock, ScaledClock

    base = FakeClock(50.0)
    c = ScaledClock(base, 10.0)
    assert c.now() == 50.0
    base.advance(0.1)
    assert c.now() == pytest.approx(51.0)
    c.sleep_until(53.0)  # 2 s of scaled time = 0.2 s of base time
    assert base.now() == pytest.approx(50.3) and c.now() == pytest.approx(53.0)
    with pytest.raises(ValueError):
        ScaledClock(base, 0)
