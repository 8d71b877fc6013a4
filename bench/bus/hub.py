"""An in-process bus: frames sent by one node reach every subscribed listener at once.

python-can's ``virtual`` interface gives every bus instance its own queue and every
reader its own Notifier thread, so five nodes in one process cost five thread wake-ups
(and GIL hand-overs) per frame, and a bus instance nobody reads grows without bound.
:class:`LocalBus` instead calls each subscriber's ``on_message_received`` in the
sender's thread; subscribers are listeners that only enqueue (``RxQueue``, the
recorder, the estimator's stamped queue), so a send costs a few appends. It has the
part of python-can's bus interface that senders use (``send``, ``channel_info``,
``shutdown``), so :class:`~bench.bus.node.TxGuard` and the replayer use it unchanged.
"""

from __future__ import annotations

import threading
import time

import can


class LocalBus:
    """Fan-out of frames to listeners within one process.

    Every sent frame is stamped with the wall-clock time (``time.time()``, as a bus
    stamps received frames) and handed, the same object, to every subscriber. Sends are
    serialised: every subscriber sees the frames of all senders in one order, with
    non-decreasing timestamps.

    :param name: shown in reports (``channel_info``).
    """

    def __init__(self, name: str = "local") -> None:
        self.channel_info = f"in-process bus {name}"
        self._subs: tuple[can.Listener, ...] = ()
        self._lock = threading.Lock()
        self._send_lock = threading.RLock()  # re-entrant: a subscriber may send from its callback
        self.sent = 0
        self._closed = False

    def subscribe(self, listener: can.Listener) -> None:
        """Deliver every later frame to ``listener`` (whose callback must only enqueue)."""
        with self._lock:
            self._subs = self._subs + (listener,)

    def unsubscribe(self, listener: can.Listener) -> None:
        """Stop delivering frames to ``listener`` (nothing happens if it was not subscribed)."""
        with self._lock:
            self._subs = tuple(s for s in self._subs if s is not listener)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        """Stamp ``msg`` and hand it to every subscriber.

        :raises can.CanOperationError: the bus was shut down.
        """
        if self._closed:
            raise can.CanOperationError(f"{self.channel_info}: shut down")
        # one frame at a time, as on a wire: senders in several threads (replay, plant, estimator,
        # a hub client) would otherwise reach the subscribers in different orders, and a recorder
        # could get a frame stamped earlier after one stamped later
        with self._send_lock:
            msg.timestamp = time.time()
            for s in self._subs:
                s.on_message_received(msg)
            self.sent += 1

    def shutdown(self) -> None:
        self._closed = True

    def __str__(self) -> str:
        return self.channel_info
