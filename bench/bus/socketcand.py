"""A bench bus served over TCP in the socketcand protocol, so other processes can join it.

linux-can's socketcand is a text protocol (``doc/protocol.md`` of github.com/linux-can/socketcand);
python-can's ``socketcand`` interface is a client of it, and so everything built on python-can
(``python -m can.viewer -i socketcand``, ``cantools monitor -i socketcand``, ``bench dash --bus
socketcand:127.0.0.1:29536``, a user's script) can join a bench bus from another process
without vcan and without root. :class:`SocketcandHub` serves one or more buses, each under a
channel name, with what those clients use:

* on connect the server says ``< hi >``; ``< open NAME >`` picks a served channel (``< ok >``,
  or ``< error could not open bus >`` and the connection is closed, as socketcand does);
* ``< rawmode >`` (``< ok >``) starts the stream of every frame on the channel as
  ``< frame ID SEC.USEC DATA >`` (3 hex digits for an 11-bit id, 8 for a 29-bit one, the data as
  padded upper-case hex without spaces) and error frames as ``< error CLASS SEC.USEC >``, each
  left-padded with spaces to a multiple of 64 bytes: python-can's client reads 1024 bytes at a
  time and logs a warning (which can.viewer prints over its screen) for every read that ends
  inside an element, and skips spaces before a ``<`` silently;
  ``< bcmmode >`` stops it. Remote frames are not forwarded (socketcand does not either);
* ``< send ID LEN B0 B1 … >`` (bytes as unpadded hex, an 8-digit id is a 29-bit one) sends a
  frame on the channel, in BCM and raw mode, without an answer (as socketcand); LEN is read as
  hex, as python-can writes it (``0`` to ``8`` read the same in decimal, which is socketcand's), and
  a CAN FD length (12 … 64 bytes) sends a CAN FD frame. CAN FD frames on the bus go out with all
  their bytes, but socketcand's ``< frame >`` has no FD flag, so python-can's client sees a frame
  of that length without ``is_fd``/``bitrate_switch``;
* ``< echo >`` is answered with ``< echo >``; any other command with ``< error unknown command >``
  (socketcand's BCM jobs, filters, control and ISO-TP modes are not served).

A client does not get its own frames back (a SocketCAN raw socket's default), every other
client of the channel and the bench do. Every client has a bounded queue: a client that reads
too slowly loses its oldest frames, counted per client, and never holds up the bus or the other
clients. Frames from clients pass through the channel's transmit guard (:class:`ClientTx`, the
nodes' :class:`~bench.bus.node.TxGuard`); refused frames are dropped and counted, never sent
back as ``< error >`` (python-can's client would fail on one it cannot parse). A malformed
``< send >`` is counted and dropped, as socketcand drops it.

One thread does all the socket work (a selector); the bus side only appends to the clients'
queues (it is an enqueue-only ``can.Listener``) and wakes that thread.
"""

from __future__ import annotations

import collections
import dataclasses
import ipaddress
import math
import os
import selectors
import socket
import threading
import time
from collections.abc import Callable, Iterable
from typing import Any

import can

from bench.bus.hub import LocalBus
from bench.bus.load import FD_LENGTHS
from bench.bus.node import TxGuard, TxRefused
from bench.bus.spec import SOCKETCAND_CHANNEL, BusSettings, parse_bus_spec
from bench.bus.txsafety import TxSafety
from bench.core.errors import BusError, ParameterError

#: socketcand's port (and python-can's examples').
DEFAULT_PORT = 29536
DEFAULT_HOST = "127.0.0.1"
#: Frames queued per client before its oldest are dropped.
DEFAULT_QUEUE_FRAMES = 10_000
#: After ``< rawmode >`` is answered, frames wait this long [s] before they are written:
#: python-can's client reads the ``< ok >`` with one ``recv`` and compares it whole, so a frame
#: in the same TCP read would fail its handshake.
RAW_SETTLE_S = 0.1
#: Bytes formatted ahead into a client's socket buffer before frames stay in its queue.
_OUT_HIGH_WATER = 64 * 1024
#: python-can's client reads this many bytes at a time; writes end on an element within it.
_CLIENT_READ = 1024
#: Frames are written left-padded with spaces to a multiple of this many bytes, a divisor of
#: :data:`_CLIENT_READ` (a classic frame's element is at most 53 bytes).
_UNIT = 64
#: Writes per client per pass of the socket thread (then the other clients get their turn).
_SENDS_PER_FLUSH = 64
#: A command longer than this without its closing ``>`` is discarded.
_MAX_COMMAND = 4096


# ---- addresses -------------------------------------------------------------------------------


def is_loopback(host: str) -> bool:
    """True when ``host`` (an address or ``localhost``) is a loopback address."""
    if host.lower() == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


def parse_serve_address(text: str | None, *, listen_address: str | None = None) -> tuple[str, int]:
    """``[HOST:]PORT`` or ``HOST`` (default ``127.0.0.1:29536``) → ``(host, port)``.

    The hub has no access control, so ``HOST`` must be a loopback address; another address is
    served only when it is given on purpose as ``listen_address`` (``--listen-address``), which
    replaces the host. Port 0 lets the system choose a free port.

    :raises ParameterError: a bad port, or a host that is not loopback without ``listen_address``.
    """
    host, port = DEFAULT_HOST, DEFAULT_PORT
    t = (text or "").strip()
    if t:
        if t.startswith("["):  # [::1]:29536
            h, _, rest = t[1:].partition("]")
            host, port_s = h, rest[1:] if rest.startswith(":") else ""
        elif t.count(":") == 1:
            host, port_s = t.split(":")
        elif t.isdigit():
            port_s = t
        else:
            host, port_s = t, ""
        host = host or DEFAULT_HOST
        if port_s:
            if not port_s.isdigit() or int(port_s) > 65535:
                raise ParameterError(f"{text!r}: the port must be a number 0-65535")
            port = int(port_s)
    if listen_address is not None:
        host = listen_address.strip().strip("[]")
        if not host:
            raise ParameterError("--listen-address: give an address (e.g. 0.0.0.0 for every interface)")
    elif not is_loopback(host):
        raise ParameterError(
            f"{host}: not a loopback address; the hub has no access control, so it serves other hosts "
            f"only when asked on purpose: pass --listen-address {host}"
        )
    return host, port


# ---- frames as text ----------------------------------------------------------------------------


def frame_element(msg: can.Message) -> str | None:
    """``msg`` as socketcand sends it (None for a remote frame, which socketcand does not send)."""
    if msg.is_remote_frame:
        return None
    ts = msg.timestamp if msg.timestamp >= 0 else 0.0
    if msg.is_error_frame:
        return f"< error {msg.arbitration_id & 0x1FFFFFFF:03X} {ts:.6f} >"
    can_id = f"{msg.arbitration_id:08X}" if msg.is_extended_id else f"{msg.arbitration_id:03X}"
    return f"< frame {can_id} {ts:.6f} {bytes(msg.data).hex().upper()} >"


class BadCommand(ValueError):
    """A ``< send >`` that does not parse; the client is not told (as socketcand)."""


def parse_send(tokens: list[str]) -> can.Message:
    """The frame of ``< send ID LEN B… >`` (``tokens`` without the brackets, ``send`` first).

    :raises BadCommand: a bad id, length or byte, or a byte count that is not LEN.
    """
    if len(tokens) < 3:
        raise BadCommand("expected '< send ID LEN DATA… >'")
    id_s, len_s, data_s = tokens[1], tokens[2], tokens[3:]
    try:
        can_id = int(id_s, 16)
        length = int(len_s, 16)
        data = bytes(int(b, 16) for b in data_s)
    except ValueError:
        raise BadCommand(f"not hex in {' '.join(tokens[1:])!r}") from None
    ext = len(id_s) == 8
    if can_id > (0x1FFFFFFF if ext else 0x7FF):
        raise BadCommand(f"id {id_s} too big for a {'29' if ext else '11'}-bit id")
    if len(data) != length:
        raise BadCommand(f"length {len_s} but {len(data)} data byte(s)")
    if length > 8 and length not in FD_LENGTHS:
        raise BadCommand(f"length {length} is neither classic (0-8) nor a CAN FD length")
    return can.Message(arbitration_id=can_id, is_extended_id=ext, data=data, is_fd=length > 8)


# ---- transmit guard of a channel ---------------------------------------------------------------


class ClientTx:
    """What the clients of one channel may send: any id, or through a node's :class:`TxGuard`.

    :param bus: the served bus.
    :param guard: the allow-list guard (``TxGuard(bus, ids)``, ``make_tx_guard``'s, or a
        listen-only one); None lets every id through (a simulated bus without a session).
    """

    def __init__(self, bus: Any, guard: TxGuard | None) -> None:
        self.bus = bus
        self.guard = guard
        self.sent = 0
        self.refused = 0
        self.failed = 0

    @property
    def listen_only(self) -> bool:
        return self.guard is not None and self.guard.listen_only

    def describe(self) -> str:
        g = self.guard
        if g is None:
            return "clients may send any id"
        if g.listen_only:
            return "clients may not send (listen-only)"
        return f"clients may send {len(g.allowed)} id(s) of the allow-list"

    def send(self, msg: can.Message) -> tuple[str, str] | None:
        """Send ``msg``; returns None when sent, else ``("refused" | "failed", why)``."""
        try:
            if self.guard is not None:
                ok = self.guard.send(msg, timeout=0.01)
            else:
                self.bus.send(msg, timeout=0.01)
                ok = True
        except TxRefused as exc:
            self.refused += 1
            return "refused", str(exc)
        except (can.CanError, OSError, ValueError) as exc:
            self.failed += 1
            return "failed", f"the bus did not take it: {exc}"
        if not ok:
            self.failed += 1
            return "failed", "the bus did not take it"
        self.sent += 1
        return None


# ---- the server --------------------------------------------------------------------------------


@dataclasses.dataclass
class ClientStats:
    """One client's figures (frames are counted, bytes are not)."""

    peer: str
    channel: str = ""
    frames_out: int = 0  #: frames written to the client
    dropped: int = 0  #: frames dropped because the client read too slowly
    frames_in: int = 0  #: frames the client sent that reached the bus
    refused: int = 0  #: frames the client sent that the transmit guard refused
    failed: int = 0  #: frames the client sent that the bus did not take
    bad_commands: int = 0  #: malformed or unknown commands

    def as_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


class _Client:
    NOBUS, BCM, RAW = "nobus", "bcm", "raw"

    def __init__(self, sock: socket.socket, peer: str, queue_frames: int) -> None:
        self.sock = sock
        self.stats = ClientStats(peer)
        self.state = self.NOBUS
        self.channel: HubChannel | None = None
        self.queue: collections.deque[can.Message] = collections.deque(maxlen=queue_frames)
        self.maxlen = queue_frames
        self.inbuf = bytearray()
        self.outbuf = bytearray()
        self.write_after = 0.0  #: monotonic time before which queued frames are not written
        self.closing = False  #: close once outbuf is written
        self.want_write = False

    def push(self, msg: can.Message) -> None:
        # the bus's thread: enqueue only
        if len(self.queue) == self.maxlen:
            self.stats.dropped += 1
        self.queue.append(msg)


class HubChannel(can.Listener):
    """A bus the hub serves under ``name``: frames on it go to the channel's raw-mode clients,
    frames from clients go to it through ``tx``.

    :param name: the name clients ``< open >``.
    :param bus: a :class:`~bench.bus.hub.LocalBus` (subscribed to) or a python-can bus (read by
        a ``can.Notifier`` once the hub starts).
    :param tx: the clients' transmit guard (default: any id).
    :param owned: shut ``bus`` down when the hub stops (the hub opened it).
    """

    def __init__(self, name: str, bus: Any, tx: ClientTx | None = None, *, owned: bool = False) -> None:
        self.name = name
        self.bus = bus
        self.tx = tx if tx is not None else ClientTx(bus, None)
        self.owned = owned
        self.local = isinstance(bus, LocalBus)
        self.clients: tuple[_Client, ...] = ()
        self.frames = 0  #: frames seen on the bus (clients' included)
        self.remote_skipped = 0  #: remote frames, which socketcand's protocol does not carry
        self.errors: list[str] = []
        self._hub: SocketcandHub | None = None
        self._notifier: can.Notifier | None = None

    # the bus's thread (a LocalBus sender, or the Notifier)
    def on_message_received(self, msg: can.Message) -> None:
        hub = self._hub
        if hub is None or hub.stopping:
            return
        self.frames += 1
        if msg.is_remote_frame:
            self.remote_skipped += 1
            return
        clients = self.clients
        if not clients:
            return  # nobody in raw mode: no wake-up of the socket thread either
        origin = hub._origin if threading.get_ident() == hub._io_ident else None
        for c in clients:
            if c is not origin:
                c.push(msg)
        hub._wake()

    def on_error(self, exc: Exception) -> None:
        self.errors.append(f"channel {self.name}: bus error: {exc}")

    def _attach(self, hub: SocketcandHub) -> None:
        self._hub = hub
        if self.local:
            self.bus.subscribe(self)
        else:
            self._notifier = can.Notifier(self.bus, [self], timeout=0.1)

    def _detach(self) -> None:
        if self.local:
            self.bus.unsubscribe(self)
        elif self._notifier is not None:
            self._notifier.stop(timeout=1.0)
        if self.owned:
            self.bus.shutdown()

    def transmit(self, msg: can.Message, client: _Client, hub: SocketcandHub) -> tuple[str, str] | None:
        """Send a client's frame (the hub's thread); its other clients get it as the bus would."""
        hub._origin = client
        try:
            why = self.tx.send(msg)
        finally:
            hub._origin = None
        if why is None and not self.local:
            # a python-can bus does not return our own frames: hand it to the other clients here
            msg.timestamp = time.time()
            self.frames += 1
            for c in self.clients:
                if c is not client:
                    c.push(msg)
        return why


class SocketcandHub:
    """Serve ``channels`` on ``host:port`` in the socketcand protocol (see the module docstring).

    Use as a context manager, or :meth:`start` and :meth:`stop`. The bound port is
    :attr:`port` (useful with port 0).

    :param channels: the buses, by name (the first is the default in messages).
    :param host: address to listen on; check it with :func:`parse_serve_address` first.
    :param queue_frames: frames queued per client before its oldest are dropped.
    :param log: called with one line per event (a client joining or leaving, a refused frame).
    :param settle_s: see :data:`RAW_SETTLE_S`.
    :param sndbuf_bytes: the kernel send buffer of each client's socket (None: the system's,
        which grows to megabytes on loopback); it bounds, with ``queue_frames``, what one slow
        client holds.
    :raises BusError: the address cannot be bound (in :meth:`start`).
    """

    def __init__(
        self,
        channels: Iterable[HubChannel],
        host: str = DEFAULT_HOST,
        port: int = DEFAULT_PORT,
        *,
        queue_frames: int = DEFAULT_QUEUE_FRAMES,
        log: Callable[[str], None] | None = None,
        settle_s: float = RAW_SETTLE_S,
        sndbuf_bytes: int | None = None,
    ) -> None:
        self.channels = {c.name: c for c in channels}
        if not self.channels:
            raise ParameterError("the hub needs at least one channel to serve")
        if queue_frames < 1:
            raise ParameterError(f"queue of {queue_frames} frames: must be >= 1")
        self.host = host
        self.port = port
        self.queue_frames = int(queue_frames)
        self.settle_s = float(settle_s)
        self.sndbuf_bytes = sndbuf_bytes
        self.log = log or (lambda _line: None)
        self.stopping = False
        self.clients_total = 0
        self.gone: list[ClientStats] = []  #: clients that left
        self._clients: dict[socket.socket, _Client] = {}
        self._origin: _Client | None = None
        self._io_ident: int | None = None
        self._thread: threading.Thread | None = None
        self._lsock: socket.socket | None = None
        self._sel: selectors.BaseSelector | None = None
        self._wake_r, self._wake_w = os.pipe()
        os.set_blocking(self._wake_r, False)
        os.set_blocking(self._wake_w, False)
        self._wake_pending = False
        self._refusals_logged = 0

    # ---- life ---------------------------------------------------------------------------------
    def start(self) -> SocketcandHub:
        """Bind, attach to the buses and start serving. :raises BusError: cannot bind."""
        try:
            info = socket.getaddrinfo(self.host, self.port, type=socket.SOCK_STREAM)[0]
            lsock = socket.socket(info[0], socket.SOCK_STREAM)
            lsock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            lsock.bind(info[4])
            lsock.listen(16)
        except OSError as exc:
            raise BusError(f"hub: cannot listen on {self.host}:{self.port}: {exc.strerror or exc}") from None
        lsock.setblocking(False)
        self._lsock = lsock
        self.port = lsock.getsockname()[1]
        self._sel = selectors.DefaultSelector()
        self._sel.register(lsock, selectors.EVENT_READ, "accept")
        self._sel.register(self._wake_r, selectors.EVENT_READ, "wake")
        for ch in self.channels.values():
            ch._attach(self)
        self._thread = threading.Thread(target=self._run, name="socketcand-hub", daemon=True)
        self._thread.start()
        return self

    def stop(self, timeout_s: float = 1.0) -> None:
        """Stop serving: every client's connection is closed (after what was already written),
        the buses detached (and shut down where the hub opened them)."""
        if self.stopping:
            return
        self.stopping = True
        self._wake(force=True)
        if self._thread is not None:
            self._thread.join(timeout_s)
        for ch in self.channels.values():
            ch._detach()
        os.close(self._wake_r)
        os.close(self._wake_w)

    def __enter__(self) -> SocketcandHub:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    @property
    def address(self) -> str:
        """``HOST:PORT`` as a client names it (``[::1]:PORT`` for IPv6)."""
        return f"[{self.host}]:{self.port}" if ":" in self.host else f"{self.host}:{self.port}"

    @property
    def errors(self) -> list[str]:
        """Bus errors the channels reported (a bus that went away)."""
        return [e for ch in self.channels.values() for e in ch.errors]

    # ---- figures ------------------------------------------------------------------------------
    def client_stats(self) -> list[ClientStats]:
        """Every client so far, those still connected last."""
        return list(self.gone) + [c.stats for c in list(self._clients.values()) if c.stats.channel]

    def summary(self) -> dict[str, Any]:
        """The hub's figures: clients, frames on the channels, to and from clients, drops."""
        cs = self.client_stats()
        return {
            "address": self.address,
            "channels": {
                n: {"frames": ch.frames, "remote_skipped": ch.remote_skipped} for n, ch in self.channels.items()
            },
            "clients_now": sum(1 for c in list(self._clients.values()) if c.stats.channel),
            "clients_total": self.clients_total,
            "frames_to_clients": sum(c.frames_out for c in cs),
            "dropped": sum(c.dropped for c in cs),
            "frames_from_clients": sum(c.frames_in for c in cs),
            "refused": sum(c.refused for c in cs),
            "failed": sum(c.failed for c in cs),
            "bad_commands": sum(c.bad_commands for c in cs),
            "clients": [c.as_dict() for c in cs],
        }

    def stats_line(self) -> str:
        """One line of the figures (``bench hub`` prints it every so often and at the end)."""
        s = self.summary()
        frames = sum(c["frames"] for c in s["channels"].values())
        line = (
            f"hub {s['address']}: {s['clients_now']} client(s) now, {s['clients_total']} in all; "
            f"{frames} bus frame(s), {s['frames_to_clients']} sent to clients, "
            f"{s['dropped']} dropped for slow clients; {s['frames_from_clients']} from clients, "
            f"{s['refused']} refused"
        )
        if s["failed"]:
            line += f", {s['failed']} not taken by the bus"
        if s["bad_commands"]:
            line += f", {s['bad_commands']} bad command(s)"
        return line

    # ---- the bus side -----------------------------------------------------------------------
    def _wake(self, force: bool = False) -> None:
        if self._wake_pending and not force:
            return
        self._wake_pending = True
        try:
            os.write(self._wake_w, b"x")
        except (BlockingIOError, OSError):
            pass  # the pipe is full (the thread is awake anyway) or closed (stopped)

    # ---- the socket thread ------------------------------------------------------------------
    def _run(self) -> None:
        self._io_ident = threading.get_ident()
        sel = self._sel
        assert sel is not None
        try:
            while not self.stopping:
                now = time.monotonic()
                waits = [c.write_after - now for c in self._clients.values() if c.queue and c.write_after > now]
                timeout = min([0.5, *waits])
                for key, mask in sel.select(max(0.0, timeout)):
                    if key.data == "accept":
                        self._accept()
                    elif key.data == "wake":
                        try:
                            while os.read(self._wake_r, 4096):
                                pass
                        except BlockingIOError:
                            pass
                        # after the pipe is empty: a frame queued from now on writes a new byte,
                        # one queued before is written by the flush below
                        self._wake_pending = False
                    else:
                        c = key.data
                        if mask & selectors.EVENT_READ:
                            self._read(c)
                for c in list(self._clients.values()):
                    self._flush(c)
        finally:
            for c in list(self._clients.values()):
                self._flush(c)
                self._close(c, "hub stopped")
            if self._lsock is not None:
                sel.unregister(self._lsock)
                self._lsock.close()
            sel.close()

    def _accept(self) -> None:
        assert self._lsock is not None and self._sel is not None
        while True:
            try:
                sock, addr = self._lsock.accept()
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return
            sock.setblocking(False)
            if self.sndbuf_bytes:
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, self.sndbuf_bytes)
            if sock.family in (socket.AF_INET, socket.AF_INET6):
                sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            peer = f"{addr[0]}:{addr[1]}" if isinstance(addr, tuple) else str(addr)
            c = _Client(sock, peer, self.queue_frames)
            self._clients[sock] = c
            self._sel.register(sock, selectors.EVENT_READ, c)
            c.outbuf += b"< hi >"

    def _read(self, c: _Client) -> None:
        try:
            data = c.sock.recv(65536)
        except (BlockingIOError, InterruptedError):
            return
        except OSError as exc:
            self._close(c, f"connection error: {exc.strerror or exc}")
            return
        if not data:
            self._close(c, "closed by the client")
            return
        c.inbuf += data
        buf = c.inbuf
        while True:
            start = buf.find(b"<")
            if start < 0:
                if buf.strip():
                    c.stats.bad_commands += 1
                buf.clear()
                return
            end = buf.find(b">", start)
            if end < 0:
                if start:
                    del buf[:start]
                if len(buf) > _MAX_COMMAND:
                    c.stats.bad_commands += 1
                    buf.clear()
                return
            if buf[:start].strip():
                c.stats.bad_commands += 1
            element = bytes(buf[start + 1 : end]).decode("ascii", "replace")
            del buf[: end + 1]
            self._command(c, element.split())
            if c.closing:
                return

    def _command(self, c: _Client, tokens: list[str]) -> None:
        cmd = tokens[0] if tokens else ""
        if c.state == _Client.NOBUS:
            if cmd == "open" and len(tokens) == 2:
                ch = self.channels.get(tokens[1])
                if ch is None:
                    self.log(
                        f"hub: client {c.stats.peer} asked for channel {tokens[1]!r}; serving "
                        f"{', '.join(self.channels)}: refused"
                    )
                    c.outbuf += b"< error could not open bus >"
                    c.closing = True
                    return
                c.channel = ch
                c.stats.channel = ch.name
                c.state = _Client.BCM
                c.outbuf += b"< ok >"
                self.clients_total += 1
                self.log(f"hub: client {c.stats.peer} joined channel {ch.name}")
                return
            c.stats.bad_commands += 1
            c.outbuf += b"< error unknown command >"
            return
        ch = c.channel
        assert ch is not None
        if cmd == "send":
            try:
                msg = parse_send(tokens)
            except BadCommand:
                c.stats.bad_commands += 1
                return
            outcome = ch.transmit(msg, c, self)
            if outcome is None:
                c.stats.frames_in += 1
                return
            kind, why = outcome
            if kind == "refused":
                c.stats.refused += 1
            else:
                c.stats.failed += 1
            if self._refusals_logged < 5:  # the rest are counted (stats line, summary)
                self._refusals_logged += 1
                self.log(f"hub: frame 0x{msg.arbitration_id:X} from {c.stats.peer} dropped: {why}")
        elif cmd == "rawmode":
            if c.state != _Client.RAW:
                c.state = _Client.RAW
                c.write_after = time.monotonic() + self.settle_s
                ch.clients = ch.clients + (c,)
            c.outbuf += b"< ok >"
        elif cmd == "bcmmode":
            self._leave_raw(c)
            c.outbuf += b"< ok >"
        elif cmd == "echo":
            c.outbuf += b"< echo >"
        else:
            c.stats.bad_commands += 1
            c.outbuf += b"< error unknown command >"

    def _leave_raw(self, c: _Client) -> None:
        ch = c.channel
        if c.state == _Client.RAW and ch is not None:
            ch.clients = tuple(x for x in ch.clients if x is not c)
            c.queue.clear()
        if c.state != _Client.NOBUS:
            c.state = _Client.BCM

    def _flush(self, c: _Client) -> None:
        """Format queued frames into the client's buffer (after the settle time) and write what
        the socket takes; whatever it does not take waits for the socket to be writable."""
        if c.sock not in self._clients:
            return
        q, out = c.queue, c.outbuf
        if q and c.state == _Client.RAW and time.monotonic() >= c.write_after:
            parts = []
            size = len(out)
            n = 0
            while q and size < _OUT_HIGH_WATER:
                el = frame_element(q.popleft())
                if el is None:
                    continue
                # left-padded to a multiple of _UNIT bytes, so python-can's 1024-byte reads end
                # between elements (its client skips what precedes a '<' without a word)
                el = el.rjust(-(-len(el) // _UNIT) * _UNIT)
                parts.append(el)
                size += len(el)
                n += 1
            if parts:
                out += "".join(parts).encode("ascii")
                c.stats.frames_out += n
        for _ in range(_SENDS_PER_FLUSH):
            if not out:
                break
            # whole elements, at most one read of python-can's client (recv(1024)): a read that
            # ends inside an element makes it log a warning, which can.viewer shows over its screen
            cut = out.rfind(b">", 0, _CLIENT_READ) + 1 if len(out) > _CLIENT_READ else len(out)
            try:
                sent = c.sock.send(out[: cut or _CLIENT_READ])
            except (BlockingIOError, InterruptedError):
                sent = 0
            except OSError as exc:
                self._close(c, f"connection error: {exc.strerror or exc}")
                return
            del out[:sent]
            if sent < (cut or _CLIENT_READ):
                break  # the socket is full: wait until it is writable
        if c.closing and not out:
            self._close(c, "refused")
            return
        want = bool(out)
        if want != c.want_write and self._sel is not None:
            c.want_write = want
            self._sel.modify(c.sock, selectors.EVENT_READ | (selectors.EVENT_WRITE if want else 0), c)

    def _close(self, c: _Client, why: str) -> None:
        if c.sock not in self._clients:
            return
        self._leave_raw(c)
        del self._clients[c.sock]
        if self._sel is not None:
            try:
                self._sel.unregister(c.sock)
            except (KeyError, ValueError):
                pass
        try:
            c.sock.shutdown(socket.SHUT_RDWR)
        except OSError:
            pass
        c.sock.close()
        s = c.stats
        if s.channel:  # not a connection that never opened a channel (a probe, a refusal)
            self.gone.append(s)
            self.log(
                f"hub: client {s.peer} left channel {s.channel} ({why}): {s.frames_out} frame(s) sent to it, "
                f"{s.dropped} dropped, {s.frames_in} from it, {s.refused} refused"
            )


# ---- building a hub ------------------------------------------------------------------------------


def client_tx(
    bus: Any,
    *,
    simulated: bool,
    allowed_ids: Iterable[int] | None = None,
    listen_only: bool = False,
    name: str = "hub",
) -> ClientTx:
    """The transmit guard for the clients of a bus the hub shares with others (it is not sealed).

    :param simulated: the bus reaches no wire (in-process, ``virtual:``, ``vcan*``): without an
        allow-list every id may be sent; on a real bus clients only listen unless an allow-list
        is given (a session node's).
    :param allowed_ids: the allow-list (None: none given).
    """
    if listen_only or (allowed_ids is None and not simulated):
        return ClientTx(bus, TxGuard(bus, (), listen_only=True, name=name))
    if allowed_ids is None:
        return ClientTx(bus, None)
    return ClientTx(bus, TxGuard(bus, allowed_ids, name=name))


@dataclasses.dataclass
class HubJob:
    """A whole ``bench hub``: what to serve, where, and who may send what (JSON-serialisable).

    :param channels: ``(name, bus spec)``; spec None = a new in-process bus of that name.
    :param bus: the bitrates of the buses opened from a spec (its ``spec`` is not used).
    :param session: with ``node``: clients may send that session node's allow-list only.
    :param duration_s: stop after this long [s] (None: until SIGINT/SIGTERM).
    :param stats_every_s: print the stats line this often [s] (0: only at the end).
    """

    channels: list[tuple[str, str | None]]
    host: str = DEFAULT_HOST
    port: int = DEFAULT_PORT
    bus: BusSettings = dataclasses.field(default_factory=BusSettings)
    tx: TxSafety = dataclasses.field(default_factory=TxSafety)
    session: str | None = None
    node: str | None = None
    queue_frames: int = DEFAULT_QUEUE_FRAMES
    duration_s: float | None = None
    stats_every_s: float = 10.0


def channel_name_for(spec: str | None) -> str:
    """The name a bus is served under when the user names none: a SocketCAN device's own name
    (``vcan0``, as socketcand serves it), else :data:`~bench.bus.spec.SOCKETCAND_CHANNEL`."""
    if spec:
        bs = parse_bus_spec(spec)
        if bs.interface == "socketcan":
            return bs.channel
    return SOCKETCAND_CHANNEL


def _allow_list(job: HubJob) -> tuple[frozenset[int] | None, TxSafety]:
    if job.session is None:
        if job.node is not None:
            raise ParameterError("--node needs --session (the session whose node's allow-list clients get)")
        return None, job.tx
    if job.node is None:
        raise ParameterError("--session needs --node NAME: the session node whose allow-list the clients get")
    from bench.hil.session_file import load_session

    policy = load_session(job.session).tx_policy(job.node)
    return policy.allowed_ids, policy.safety(job.tx)


def build_channels(job: HubJob) -> list[HubChannel]:
    """Open (or create) every channel of ``job`` with its clients' transmit guard.

    :raises ParameterError: duplicate names, ``--allow-tx`` on a real bus without an allow-list.
    :raises BusError: a bus cannot be opened. :raises SessionError: see ``make_tx_guard``.
    """
    from bench.bus.txsafety import make_tx_guard

    names = [n for n, _ in job.channels]
    dup = {n for n in names if names.count(n) > 1}
    if dup:
        raise ParameterError(f"channel {sorted(dup)[0]!r} is served twice: give each bus its own name")
    for n in names:
        if not n or any(ch.isspace() or ch in "<>" for ch in n):
            raise ParameterError(f"channel name {n!r}: must be non-empty, without spaces or '<' '>'")
    allowed, safety = _allow_list(job)
    out: list[HubChannel] = []
    try:
        for name, spec in job.channels:
            if spec is None:
                bus: Any = LocalBus(name)
                out.append(
                    HubChannel(
                        name,
                        bus,
                        client_tx(bus, simulated=True, allowed_ids=allowed, listen_only=safety.listen_only),
                        owned=True,
                    )
                )
                continue
            bs = parse_bus_spec(spec)
            if allowed is None and bs.is_real and safety.allow_tx and not safety.listen_only:
                raise ParameterError(
                    f"--allow-tx on {bs}: clients of a real bus send only the ids of an allow-list; "
                    "give --session FILE --node NAME"
                )
            bus = job.bus.open(spec)
            try:
                if allowed is None:
                    tx = client_tx(bus, simulated=not bs.is_real, listen_only=safety.listen_only)
                else:  # the hub owns this bus object: seal it as a node's
                    tx = ClientTx(bus, make_tx_guard(bus, bs, allowed, safety, name=f"hub {name}"))
            except BaseException:
                bus.shutdown()
                raise
            out.append(HubChannel(name, bus, tx, owned=True))
    except BaseException:
        for ch in out:
            ch.bus.shutdown()
        raise
    return out


def run_hub(job: HubJob, *, log: Callable[[str], None], stop: threading.Event | None = None) -> dict[str, Any]:
    """Serve ``job`` until ``stop`` is set, SIGINT/SIGTERM, or ``duration_s``; returns the summary.

    :param log: where the start line, client events and stats lines go.
    :raises BusError: cannot bind, or a served bus went away.
    """
    from bench.core.signals import stop_on_signals

    stop = stop if stop is not None else threading.Event()
    hub = SocketcandHub(build_channels(job), job.host, job.port, queue_frames=job.queue_frames, log=log)
    try:
        hub.start()
    except BaseException:
        for ch in hub.channels.values():
            ch.bus.shutdown()
        raise
    for ch in hub.channels.values():
        what = "in-process bus" if ch.local else str(ch.bus.channel_info)
        log(f"hub: serving channel {ch.name} ({what}; {ch.tx.describe()}) as socketcand on {hub.address}")
    t0 = time.monotonic()
    next_stats = t0 + job.stats_every_s if job.stats_every_s > 0 else math.inf
    try:
        with stop_on_signals(stop):
            while not stop.wait(0.05):
                now = time.monotonic()
                if hub.errors:
                    raise BusError(hub.errors[0])
                if job.duration_s is not None and now - t0 >= job.duration_s:
                    break
                if now >= next_stats:
                    log(hub.stats_line())
                    next_stats = now + job.stats_every_s
    finally:
        hub.stop()
    log(hub.stats_line())
    return hub.summary()
