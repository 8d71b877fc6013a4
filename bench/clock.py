"""Clocks for everything that keeps time: replay, estimator, plant, ECU emulators.

Nodes never call ``time`` directly; they are handed a :class:`Clock` so tests
can drive them with :class:`FakeClock` deterministically. Deadlines are
absolute (seconds on the clock's monotonic timeline), so error never
accumulates: a loop computes ``t0 + k * period`` and sleeps until it.

:class:`MonotonicClock.sleep_until` sleeps coarsely with ``time.sleep`` until
``spin_s`` before the deadline, then spins on ``time.perf_counter``. Each spin
iteration calls ``time.sleep(0)``, which releases the GIL, so other threads of
the process (python-can's virtual bus delivers frames in the sender's thread,
a receiver thread drains them) are never starved by a spinning scheduler.
"""

from __future__ import annotations

import time
from typing import Protocol


class Clock(Protocol):
    """A monotonic time source with absolute-deadline sleeping [s]."""

    def now(self) -> float:
        """Current time on a monotonic timeline [s]."""

    def sleep_until(self, deadline: float) -> None:
        """Return at (or as soon as possible after) ``deadline`` [s]."""


class MonotonicClock:
    """The real clock: ``time.perf_counter`` with coarse sleep plus a short final spin.

    :param spin_s: how long before a deadline to stop sleeping and spin [s]. The
        default (1.5 ms) covers this machine's measured ``time.sleep`` overshoot
        (p99 ≈ 0.8 ms, see benchmarks/replay_timing.py).
    """

    def __init__(self, spin_s: float = 0.0015) -> None:
        if spin_s < 0:
            raise ValueError("spin_s must be >= 0")
        self.spin_s = spin_s

    def now(self) -> float:
        return time.perf_counter()

    def sleep_until(self, deadline: float) -> None:
        remaining = deadline - time.perf_counter()
        if remaining > self.spin_s:
            time.sleep(remaining - self.spin_s)
        while time.perf_counter() < deadline:
            time.sleep(0)  # yields the GIL; see module docstring


class FakeClock:
    """A deterministic clock for tests: time moves only when someone sleeps or advances it.

    ``sleep_until`` jumps straight to the deadline (never backwards) and records it
    in :attr:`sleeps`, so a test can assert on the exact schedule.
    """

    def __init__(self, start: float = 0.0) -> None:
        self._t = float(start)
        self.sleeps: list[float] = []

    def now(self) -> float:
        return self._t

    def advance(self, dt: float) -> None:
        """Move time forward by ``dt`` [s] (e.g. to simulate a slow send)."""
        if dt < 0:
            raise ValueError("time cannot go backwards")
        self._t += dt

    def sleep_until(self, deadline: float) -> None:
        self.sleeps.append(deadline)
        if deadline > self._t:
            self._t = deadline


class ScaledClock:
    """A clock that runs ``factor`` times faster than ``base`` (replay time at ``--speed F``).

    Nodes that follow a replay at speed F (``bench run --speed 10``) step in the
    recording's time, not in wall time: a 10 ms plant step then takes 1 ms of wall
    time and derivatives of logged speed stay physical.

    :param base: the underlying clock (a :class:`MonotonicClock` in production).
    :param factor: how many seconds of this clock pass per second of ``base`` (> 0).
    """

    def __init__(self, base: Clock, factor: float) -> None:
        if not factor > 0:
            raise ValueError("factor must be > 0")
        self.base = base
        self.factor = float(factor)
        self._origin = base.now()

    def now(self) -> float:
        return self._origin + (self.base.now() - self._origin) * self.factor

    def sleep_until(self, deadline: float) -> None:
        self.base.sleep_until(self._origin + (deadline - self._origin) / self.factor)
