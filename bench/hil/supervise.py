"""Supervising external ECUs: timeouts, alive counters, checksums, ranges, babbling.

Every external message gets a :class:`MessageMonitor`: a timeout (default 3× its DBC cycle
time, counted from the last frame, or from the start until the first), an alive-counter
check (+1 mod 2^n per frame: a repeat is *stuck*, a jump is *skipped*; the
:class:`~bench.codec.protected.CounterChecker` the bench frames use too), a checksum check
and a range check where its DBC defines them (:mod:`bench.codec.protected`), and a babbling
check (more than ``babble_factor`` × the expected frames within ``babble_window_cycles``
cycle times, plus 2). A bad frame's values are discarded; the last good values are kept.
Arrivals are stamped with the step that drains them, so a step that ran late (the node
says so with ``bunched=True``) bunches frames: the babbling check skips such a step, and
its window is long enough that shorter stalls cannot look like a flood.

The :class:`Supervisor` turns those into the session's state: ``INIT`` (not every message
seen yet), ``RUN``, or ``SAFE``. The first fault latches ``SAFE`` at the step it is seen
(the node then sends a zero torque request and its status frame, see :mod:`bench.hil.adapters`),
writes a line to the :class:`EventLog`, and stays there until every monitored message has
been healthy for ``recover_s`` or the operator clears it (``BENCH_CMD`` ClearFault) while
the ECUs are healthy. Times come from the caller (the node's clock), never from the frames.

Fault bits are those of ``FaultFlags`` in ``BENCH_STATUS_*`` (dbc/bench.dbc), bit 6 is babbling
(bit 7 is the replay's frames refused by the transmit guard).
"""

from __future__ import annotations

import collections
import dataclasses
import sys
from collections.abc import Iterable, Mapping
from typing import IO, cast

import can

from bench.codec.protected import CHECKSUM, LENGTH, RANGE, CounterChecker, CounterStatus, ProtectedMessage

FAULT_TIMEOUT = 0x01
FAULT_COUNTER = 0x02
FAULT_CHECKSUM = 0x04
FAULT_RANGE = 0x08
FAULT_WATCHDOG = 0x10
FAULT_OVERRUN = 0x20
FAULT_BABBLE = 0x40
FAULT_NAMES = {
    FAULT_TIMEOUT: "timeout",
    FAULT_COUNTER: "alive counter",
    FAULT_CHECKSUM: "checksum",
    FAULT_RANGE: "out of range",
    FAULT_WATCHDOG: "ECU watchdog",
    FAULT_OVERRUN: "step overrun",
    FAULT_BABBLE: "babbling",
}

# NodeState / WatchdogState values of BENCH_STATUS_SESSION
INIT, RUN, SAFE = 0, 1, 2
STATE_NAMES = {INIT: "INIT", RUN: "RUN", SAFE: "SAFE"}
WD_OK, WD_WARN, WD_EXPIRED, WD_DISABLED = 0, 1, 2, 3


def fault_names(bits: int) -> str:
    """``"timeout+checksum"`` for a FaultFlags value."""
    return "+".join(n for b, n in FAULT_NAMES.items() if bits & b) or "none"


@dataclasses.dataclass(frozen=True)
class MonitorConfig:
    """Per-message supervision settings (what a session file may override).

    :param timeout_s: silence that is a fault [s]; None = ``timeout_cycles`` × cycle time.
    :param babble_factor: more than this many times the expected frames over
        ``babble_window_cycles`` cycle times (plus 2) is babbling.
    """

    timeout_s: float | None = None
    timeout_cycles: float = 3.0
    check_counter: bool = True
    check_checksum: bool = True
    check_range: bool = True
    babble_factor: float = 2.0
    babble_window_cycles: int = 10


class MessageMonitor:
    """Checks one external message; :meth:`on_frame` per frame, :meth:`poll` per step.

    :raises ValueError: the message has no cycle time and no ``timeout_s`` was given.
    """

    def __init__(self, pm: ProtectedMessage, ecu: str, cfg: MonitorConfig = MonitorConfig()) -> None:
        self.pm = pm
        self.ecu = ecu
        self.cfg = cfg
        if cfg.timeout_s is not None:
            self.timeout_s = float(cfg.timeout_s)
        elif pm.cycle_s:
            self.timeout_s = cfg.timeout_cycles * pm.cycle_s
        else:
            raise ValueError(f"message {pm.name} has no GenMsgCycleTime: give its timeout_ms")
        cyc = pm.cycle_s or self.timeout_s / 3
        self.window_s = cfg.babble_window_cycles * cyc
        self.babble_limit = int(cfg.babble_factor * cfg.babble_window_cycles) + 2
        self.values: dict[str, float] | None = None
        self.last_rx_t: float | None = None
        self.last_good_t: float | None = None
        # the alive counter (+1 mod 2^n per frame), reset to resynchronise
        self.counters = CounterChecker(pm.counter_modulo) if pm.counter_signal else None
        self.last_frame_bad = False
        self.frames = 0
        self.bad_frames = 0
        self._arrivals: collections.deque[float] = collections.deque()
        self._start_t: float | None = None

    @property
    def name(self) -> str:
        return self.pm.name

    def start(self, t: float) -> None:
        self._start_t = t

    def on_frame(self, msg: can.Message, t: float, *, bunched: bool = False) -> tuple[int, str]:
        """Check one frame received by ``t`` [s]; returns (fault bits, reason text).

        :param bunched: the step draining this frame ran late, so arrivals are bunched
            (no babbling verdict from this step).
        """
        self.frames += 1
        self.last_rx_t = t
        bits, why = 0, []
        arr = self._arrivals
        if bunched:
            arr.clear()  # a late step's arrivals say nothing about the sender's rate: start afresh
        else:
            arr.append(t)
        while arr and arr[0] <= t - self.window_s:
            arr.popleft()
        if len(arr) > self.babble_limit:
            bits |= FAULT_BABBLE
            why.append(f"{len(arr)} frames within {self.window_s * 1e3:.0f} ms")
        d = self.pm.check(msg.data)
        if LENGTH in d.problems:
            bits |= FAULT_CHECKSUM
            why.append(f"length {len(msg.data)}, expected {self.pm.length}")
        if CHECKSUM in d.problems and self.cfg.check_checksum:
            bits |= FAULT_CHECKSUM
            why.append("checksum mismatch")
        if RANGE in d.problems and self.cfg.check_range:
            bits |= FAULT_RANGE
            why.append(self._range_reason(msg.data))
        cc = self.counters
        if cc is not None and (CHECKSUM in d.problems or LENGTH in d.problems):
            cc.reset()  # the counter of a corrupt frame means nothing: resync on the next
        elif cc is not None and self.cfg.check_counter and d.counter is not None:
            exp = cc.expected(self.name)
            st = cc.check(self.name, d.counter)
            if st in (CounterStatus.STUCK, CounterStatus.SKIPPED):
                bits |= FAULT_COUNTER
                why.append(f"{st.value} (got {d.counter}, expected {exp})")
        ok = bits == 0
        if d.values is not None and not (bits & (FAULT_CHECKSUM | FAULT_RANGE)):
            if ok:
                self.values = d.values
                self.last_good_t = t
        if not ok:
            self.bad_frames += 1
        self.last_frame_bad = not ok
        return bits, "; ".join(why)

    def _range_reason(self, data: bytes | bytearray) -> str:
        try:
            # decode_choices=False: numbers only
            vals = cast(Mapping[str, float], self.pm.msg.decode(bytes(data), decode_choices=False))
        except Exception:
            return "undecodable"
        for name, lo, hi in self.pm.ranges:
            if not lo <= vals[name] <= hi:
                return f"{name}={vals[name]:g} outside [{lo:g}, {hi:g}]"
        return "out of range"

    def poll(self, t: float) -> bool:
        """True when the message is timed out at ``t`` [s]."""
        ref = self.last_rx_t if self.last_rx_t is not None else self._start_t
        if ref is None:
            self._start_t = ref = t
        if t - ref > self.timeout_s + 1e-9:
            if self.counters is not None:
                self.counters.reset()  # resync after silence
            return True
        return False

    def healthy_now(self, t: float) -> bool:
        return self.values is not None and not self.last_frame_bad and not self.poll(t)


@dataclasses.dataclass
class Event:
    """One line of the event log."""

    t: float
    kind: str  # FAULT, SAFE, RECOVERED, CLEARED, CLEAR_REFUSED, RUN
    source: str
    text: str

    def line(self) -> str:
        return f"{self.t:10.3f} {self.kind:<13} {self.source}: {self.text}"


class EventLog:
    """The session's event log: kept in memory and written, one line per event, to ``stream``."""

    def __init__(self, stream: IO[str] | None = None) -> None:
        self.stream = stream
        self.events: list[Event] = []

    def add(self, t: float, kind: str, source: str, text: str) -> Event:
        ev = Event(t, kind, source, text)
        self.events.append(ev)
        if self.stream is not None:
            self.stream.write(ev.line() + "\n")
            self.stream.flush()
        return ev

    def of_kind(self, kind: str) -> list[Event]:
        return [e for e in self.events if e.kind == kind]


class Supervisor:
    """The safe-state machine over a set of :class:`MessageMonitor`.

    :param recover_s: how long every message must be healthy before leaving SAFE [s].
    :param log: event log (default: a new one writing to stderr).
    """

    def __init__(
        self, monitors: Iterable[MessageMonitor], *, recover_s: float = 1.0, log: EventLog | None = None
    ) -> None:
        self.monitors = list(monitors)
        self.by_id = {m.pm.frame_id: m for m in self.monitors}
        if recover_s < 0:
            raise ValueError("recover_s must be >= 0")
        self.recover_s = recover_s
        self.log = log if log is not None else EventLog(sys.stderr)
        self.state = INIT
        self.latched = 0  # fault bits since entering SAFE
        self.active = 0  # fault bits seen in the current step
        self.last_bad_t: float | None = None
        self.safe_since: float | None = None
        self.faults_total = 0
        self._reported: set[tuple[str, int]] = set()
        self._started = False

    def start(self, t: float) -> None:
        for m in self.monitors:
            m.start(t)
        self._started = True

    def feed(self, msg: can.Message, t: float, *, bunched: bool = False) -> MessageMonitor | None:
        """Check one received frame (ignored unless it is a monitored id); returns its monitor."""
        m = self.by_id.get(msg.arbitration_id)
        if m is None or msg.is_error_frame or msg.is_remote_frame:
            return None
        if not self._started:
            self.start(t)
        bits, why = m.on_frame(msg, t, bunched=bunched)
        if bits:
            self._fault(t, m, bits, why)
        return m

    def _fault(self, t: float, m: MessageMonitor, bits: int, why: str) -> None:
        self.active |= bits
        self.last_bad_t = t
        new = [b for b in FAULT_NAMES if bits & b and (m.name, b) not in self._reported]
        if new:
            for b in new:
                self._reported.add((m.name, b))
            self.log.add(t, "FAULT", f"{m.ecu}/{m.name}", f"{fault_names(bits)}: {why}")
        if self.state != SAFE:
            self.state = SAFE
            self.safe_since = t
            self.faults_total += 1
            self.log.add(t, "SAFE", "session", "safe state: torque request 0")
        self.latched |= bits

    def update(self, t: float) -> int:
        """Once per step after feeding that step's frames: timeouts, recovery; returns the state."""
        if not self._started:
            self.start(t)
        for m in self.monitors:
            if m.poll(t):
                ref = m.last_rx_t if m.last_rx_t is not None else m._start_t
                assert ref is not None  # started above
                self._fault(
                    t, m, FAULT_TIMEOUT, f"no frame for {(t - ref) * 1e3:.0f} ms (timeout {m.timeout_s * 1e3:.0f} ms)"
                )
        all_seen = all(m.values is not None for m in self.monitors)
        if self.state == INIT and all_seen and not self.active:
            self.state = RUN
            self.log.add(t, "RUN", "session", "all external ECUs healthy")
        elif self.state == SAFE and self.healthy_for(t) >= self.recover_s and self._healthy_now(t):
            self._leave(t, "RECOVERED", f"healthy for {self.healthy_for(t):.3f} s (needs {self.recover_s:g} s)")
        self.active = 0
        return self.state

    def _healthy_now(self, t: float) -> bool:
        return all(m.healthy_now(t) for m in self.monitors)

    def healthy_for(self, t: float) -> float:
        """How long no monitored message has had a fault [s] (0 while one is active)."""
        if not self._healthy_now(t):
            return 0.0
        if self.last_bad_t is None:
            return float("inf")
        return t - self.last_bad_t

    def _leave(self, t: float, kind: str, why: str) -> None:
        self.log.add(t, kind, "session", f"{why}; faults were {fault_names(self.latched)}")
        self.state = RUN
        self.latched = 0
        self.safe_since = None
        self._reported.clear()

    def clear_fault(self, t: float) -> bool:
        """Operator's ClearFault: leave SAFE now if every ECU is healthy now; returns whether it did."""
        if self.state != SAFE:
            return False
        if not self._healthy_now(t):
            bad = [m.name for m in self.monitors if not m.healthy_now(t)]
            self.log.add(t, "CLEAR_REFUSED", "session", f"ClearFault refused: still faulty: {', '.join(bad)}")
            return False
        self._leave(t, "CLEARED", "cleared by operator (ClearFault)")
        return True

    @property
    def safe(self) -> bool:
        """True unless RUN: the node must hold its outputs safe (zero torque)."""
        return self.state != RUN

    @property
    def fault_flags(self) -> int:
        return self.latched | self.active

    def watchdog_state(self, t: float) -> int:
        if not self.monitors:
            return WD_DISABLED
        if self.state == RUN:
            return WD_OK
        return WD_WARN if self._healthy_now(t) else WD_EXPIRED
