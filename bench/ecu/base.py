"""What every emulated ECU shares: inputs checked, outputs scheduled, faults injected."""

from __future__ import annotations

import abc
import math
import threading
from collections.abc import Iterable

import can

from bench.bus.node import PeriodicRunner, RunnerStats, RxQueue, TxGuard
from bench.codec.protected import ProtectedDatabase, ProtectedMessage
from bench.core.clock import Clock
from bench.core.errors import ParameterError
from bench.ecu.faults import FaultInjector, FaultSpec

#: DBC node name of the bench side in the ECU databases.
BENCH_NODE = "BENCH_SESSION"


class EcuEmulator(abc.ABC):
    """Base of the emulators. Subclasses set ``node``, ``main_message``, ``main_signal`` and
    implement :meth:`on_input` (a checked input frame) and :meth:`values` (what to send).

    :param db: the ECU's database (its messages are those whose sender is ``node``; its
        inputs those sent by ``BENCH_SESSION``).
    :param tx: transmit guard (allow-list = the ECU's messages).
    :param faults: faults to inject.
    :param step_s: emulator step [s]; every cycle time must be a multiple of it.
    :raises ParameterError: a fault names a message or signal the ECU does not send.
    """

    node = "ECU"
    main_message = ""
    main_signal = ""

    def __init__(
        self, db: ProtectedDatabase, tx: TxGuard | None, *, faults: Iterable[FaultSpec] = (), step_s: float = 0.01
    ) -> None:
        self.db = db
        self.tx = tx
        self.step_s = step_s
        self.outputs: list[ProtectedMessage] = db.sent_by(self.node)
        self.inputs = {pm.frame_id: pm for pm in db.sent_by(BENCH_NODE)}
        names = {pm.name for pm in self.outputs}
        for pm in self.outputs:
            if not pm.cycle_s:
                raise ParameterError(f"{db.path}: message {pm.name} has no GenMsgCycleTime")
        self.faults = list(faults)
        for f in self.faults:
            if f.message not in (None, "all") and f.message not in names:
                raise ParameterError(
                    f"fault {f.kind}: {self.node} does not send {f.message!r} (it sends {', '.join(sorted(names))})"
                )
            if f.signal is not None:
                target = db[f.message if f.message not in (None, "all") else self.main_message]
                if f.signal not in dict((r[0], r) for r in target.ranges):
                    raise ParameterError(f"fault {f.kind}: {target.name} has no ranged signal {f.signal!r}")
        self.injectors = [FaultInjector(f, self.main_message, self.main_signal) for f in self.faults]
        self.t0: float | None = None
        self._due: dict[str, float] = {}
        self._counter: dict[str, int] = {pm.name: 0 for pm in self.outputs}
        self.last_frames: dict[str, can.Message] = {}
        self.last_input_t: dict[str, float] = {}
        self.bad_inputs = 0
        self.sent = 0

    # -- subclass hooks ---------------------------------------------------------------------
    @abc.abstractmethod
    def on_input(self, name: str, values: dict[str, float], t: float) -> None:
        """Subclass hook."""

    @abc.abstractmethod
    def values(self, name: str, t: float) -> dict[str, float]:
        """Subclass hook."""

    def update(self, t: float) -> None:  # noqa: B027 -- an optional hook: most emulators have no model to advance
        """Advance the ECU's own model to ``t`` (called once per step before sending)."""

    # -- runtime ----------------------------------------------------------------------------
    def input_fresh(self, name: str, t: float, cycles: float = 3.0) -> bool:
        """True when input ``name`` arrived within ``cycles`` of its cycle time."""
        last = self.last_input_t.get(name)
        pm = self.db[name]
        return last is not None and t - last <= cycles * (pm.cycle_s or self.step_s) + 1e-9

    def receive(self, msg: can.Message, t: float) -> None:
        pm = self.inputs.get(msg.arbitration_id)
        if pm is None or msg.is_error_frame or msg.is_remote_frame:
            return
        d = pm.check(msg.data)
        if d.values is None:
            self.bad_inputs += 1
            return
        self.last_input_t[pm.name] = t
        self.on_input(pm.name, d.values, t)

    def step(self, t: float, frames: Iterable[can.Message] = ()) -> list[can.Message]:
        """One emulator step at time ``t`` [s]: inputs, model, due outputs; returns what was sent."""
        if self.t0 is None:
            self.t0 = t
            self._due = {pm.name: t for pm in self.outputs}
        for m in frames:
            self.receive(m, t)
        self.update(t)
        rel = t - self.t0
        out: list[can.Message] = []
        eps = 1e-9
        for pm in self.outputs:
            if self._due[pm.name] > t + eps:
                continue
            # absolute schedule; skip whole missed cycles rather than bunching them
            cyc = pm.cycle_s
            assert cyc is not None  # outputs without a cycle time are refused at start
            k = math.floor((t - self._due[pm.name]) / cyc + eps) + 1
            self._due[pm.name] += k * cyc
            ctr = self._counter[pm.name]
            self._counter[pm.name] = (ctr + 1) % (pm.counter_modulo or 1)
            vals = self.values(pm.name, t)
            inj = next(
                (i for i in self.injectors if i.spec.active(rel) and i.spec.applies_to(pm.name, self.main_message)),
                None,
            )
            frames_out = inj.emit(rel, pm, vals, ctr) if inj else [pm.encode(vals, ctr)]
            for f in frames_out:
                self.last_frames[pm.name] = f
            out.extend(frames_out)
        extra: list[can.Message] = []
        for inj in self.injectors:
            extra.extend(inj.tick(rel, self.step_s, self.last_frames))
        for f in out:
            self._send(f)
        # delayed and babbled frames: once the bus refuses one (its transmit queue is full), the
        # rest of this step's are counted as failed unsent, so a step never waits out one send
        # timeout per frame and the emulator keeps its period (and answers SIGTERM at once)
        for i, f in enumerate(extra):
            if not self._send(f):
                if self.tx is not None and not self.tx.listen_only:
                    self.tx.failed += len(extra) - i - 1
                break
        return out + extra

    def _send(self, msg: can.Message) -> bool:
        """Send ``msg`` through the guard; False when the bus did not take it (or nothing is sent)."""
        if self.tx is None:
            return True
        if self.tx.listen_only:  # --listen-only: the emulator runs, nothing leaves (counted by the guard)
            self.tx.refused += 1
            return True
        if self.tx.send(msg):
            self.sent += 1
            return True
        return False

    def run(
        self, bus: can.BusABC, clock: Clock, stop: threading.Event | None = None, *, duration_s: float | None = None
    ) -> RunnerStats:
        """Run in real time on ``bus`` until ``stop`` is set or ``duration_s`` has passed on ``clock``
        (also when steps were skipped on a slow machine)."""
        rxq = RxQueue()
        notifier = can.Notifier(bus, [rxq], timeout=0.05)
        stop = stop or threading.Event()
        try:
            steps = None if duration_s is None else int(round(duration_s / self.step_s))
            runner = PeriodicRunner(self.step_s, clock)
            t_end = None if duration_s is None else clock.now() + duration_s

            def step(t: float) -> None:
                self.step(t, rxq.drain())
                if t_end is not None and clock.now() >= t_end:
                    stop.set()

            return runner.run(step, stop, max_steps=steps)
        finally:
            notifier.stop()
