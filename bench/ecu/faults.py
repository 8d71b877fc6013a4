"""Fault injection for the ECU emulators: what a misbehaving ECU does to its frames.

Kinds (``KINDS``):

* ``silence`` — the message is not sent at all;
* ``stuck_counter`` — the alive counter stops at the value it had when the fault began;
* ``skip_counter`` — the alive counter advances by 2 per frame;
* ``bad_checksum`` — the checksum byte is inverted;
* ``out_of_range`` — one signal is sent at a raw value outside its DBC range;
* ``delay`` — every frame goes out ``delay_s`` late (default 5 cycle times). The gap at the
  onset is a timeout; a stream that then runs steadily late cannot be told from a healthy
  one (these frames carry no timestamp), and when the fault ends old and new frames
  interleave, which the alive counter shows;
* ``babble`` — the id is flooded: the last frame is repeated ``babble_hz`` times a second, on
  the absolute grid ``at_s + k / babble_hz``; each emulator step sends the repeats due before
  the next step. ``babble_hz`` is at most what the bus can carry (:func:`check_fault_rates`;
  :func:`bench.bus.load.max_frame_rate_hz`), and a step never sends more than one step's
  worth: a backlog (a slow machine) is skipped, not queued, so memory stays bounded.

A fault is active for ``at_s <= t - t0 < at_s + for_s`` (``for_s`` None = until the end),
on one message (``message``) or on every message of the ECU (``message="all"``).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable

import can

from bench.bus.load import DEFAULT_BITRATE, MAX_BITRATE, max_frame_rate_hz
from bench.codec.protected import ProtectedMessage
from bench.core.errors import ParameterError

KINDS = ("silence", "stuck_counter", "skip_counter", "bad_checksum", "out_of_range", "delay", "babble")
#: The highest babble rate of any bus: shortest frames back to back at 1 Mbit/s [frames/s].
MAX_BABBLE_HZ = float(math.floor(max_frame_rate_hz(MAX_BITRATE)))


@dataclasses.dataclass
class FaultSpec:
    """One injected fault; times relative to the emulator's start [s].

    :raises ParameterError: unknown kind, negative times, a babble rate that is not > 0 or more
        than any CAN bus carries (:data:`MAX_BABBLE_HZ`).
    """

    kind: str
    at_s: float = 0.0
    for_s: float | None = None
    message: str | None = None  # None: the ECU's main message; "all": every message
    signal: str | None = None  # out_of_range: which signal (default: the ECU's main signal)
    delay_s: float | None = None  # delay: added latency (default 5 cycle times)
    babble_hz: float = 2000.0  # babble: repeated frames per second

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ParameterError(f"fault kind {self.kind!r} unknown (known: {', '.join(KINDS)})")
        if self.at_s < 0 or (self.for_s is not None and self.for_s <= 0):
            raise ParameterError(f"fault {self.kind}: at_s must be >= 0 and for_s > 0")
        if self.delay_s is not None and self.delay_s < 0:
            raise ParameterError(f"fault {self.kind}: delay_s must be >= 0")
        if not 0 < self.babble_hz <= MAX_BABBLE_HZ:
            raise ParameterError(
                f"fault {self.kind}: babble_hz must be > 0 and <= {MAX_BABBLE_HZ:.0f} frames/s "
                f"(the most a CAN bus at {MAX_BITRATE / 1e6:g} Mbit/s carries)"
            )

    def active(self, rel_s: float) -> bool:
        """True while the fault is on, ``rel_s`` seconds after the emulator started."""
        if rel_s < self.at_s:
            return False
        return self.for_s is None or rel_s < self.at_s + self.for_s

    def applies_to(self, message: str, main_message: str) -> bool:
        target = self.message or main_message
        return target == "all" or target == message


def check_fault_rates(faults: Iterable[FaultSpec], bitrate: float | None, *, messages: int = 1) -> None:
    """Refuse a babble fault faster than the bus at ``bitrate`` [bit/s] can carry (None: a bus
    without one, e.g. virtual, taken at :data:`~bench.bus.load.DEFAULT_BITRATE`); a fault on
    ``all`` of the ECU's ``messages`` babbles each of them.

    :raises ParameterError: ``fault babble: babble_hz must be <= 10638 frames/s ...``.
    """
    limit = max_frame_rate_hz(bitrate)
    for f in faults:
        n = messages if f.message == "all" else 1
        if f.kind == "babble" and f.babble_hz * n > limit:
            at = f"{bitrate or DEFAULT_BITRATE:g} bit/s" + ("" if bitrate else " (no --bitrate given)")
            what = "babble_hz" if n == 1 else f"babble_hz x {n} messages"
            raise ParameterError(
                f"fault babble: {what} must be <= {math.floor(limit)} frames/s, the most a bus at {at} "
                "carries (shortest frames, 47 bits, back to back)"
            )


class FaultInjector:
    """Turns the frames an ECU means to send into the frames a faulty ECU sends.

    :meth:`emit` is called once per due frame; :meth:`tick` once per emulator step for
    what does not depend on a due frame (delayed frames coming due, babbling).
    """

    def __init__(self, spec: FaultSpec, main_message: str, main_signal: str) -> None:
        self.spec = spec
        self.main_message = main_message
        self.main_signal = main_signal
        self._stuck: dict[str, int] = {}
        self._skip: dict[str, int] = {}
        self._delayed: list[tuple[float, can.Message]] = []
        self._babbled = 0  # babble grid points at_s + k / babble_hz served (sent or skipped)
        self.injected = 0  # frames altered, dropped, delayed or added

    def emit(self, rel_s: float, pm: ProtectedMessage, values: dict[str, float], counter: int) -> list[can.Message]:
        """The frames to send now for one due frame of ``pm`` (may be none)."""
        sp = self.spec
        on = sp.active(rel_s) and sp.applies_to(pm.name, self.main_message)
        if not on:
            self._stuck.pop(pm.name, None)
            self._skip.pop(pm.name, None)
            return [pm.encode(values, counter)]
        self.injected += 1
        kind = sp.kind
        if kind == "silence":
            return []
        if kind == "stuck_counter":
            counter = self._stuck.setdefault(pm.name, counter)
        elif kind == "skip_counter":
            k = self._skip.get(pm.name, counter - 2) + 2
            self._skip[pm.name] = k
            counter = k
        elif kind == "out_of_range":
            sig = sp.signal or (self.main_signal if pm.name == self.main_message else pm.ranges[0][0])
            values = dict(values)
            values[sig] = pm.raw_out_of_range(sig)
        msg = pm.encode(values, counter, corrupt_checksum=(kind == "bad_checksum"))
        if kind == "delay":
            d = sp.delay_s if sp.delay_s is not None else 5 * (pm.cycle_s or 0.01)
            self._delayed.append((rel_s + d, msg))
            return []
        return [msg]

    def tick(self, rel_s: float, step_s: float, last: dict[str, can.Message]) -> list[can.Message]:
        """Frames due this step regardless of the schedule: delayed ones, and babble
        (repeats of ``last``, the last frame sent per message name)."""
        out: list[can.Message] = []
        if self._delayed:
            eps = 1e-9
            out.extend(m for due, m in self._delayed if due <= rel_s + eps)
            self._delayed = [(due, m) for due, m in self._delayed if due > rel_s + eps]
        sp = self.spec
        if sp.kind == "babble" and sp.active(rel_s):
            targets = [m for n, m in last.items() if sp.applies_to(n, self.main_message)]
            # grid points due before the next step (and before the fault ends)
            end = rel_s + step_s if sp.for_s is None else min(rel_s + step_s, sp.at_s + sp.for_s)
            due = max(0, math.ceil((end - sp.at_s) * sp.babble_hz - 1e-6))
            per_step = math.ceil(step_s * sp.babble_hz) + 1
            self._babbled = max(self._babbled, due - per_step)  # a backlog is skipped, not queued
            n = due - self._babbled if targets else 0
            self._babbled += n
            for _ in range(n):
                out.extend(targets)
            self.injected += n * len(targets)
        return out
