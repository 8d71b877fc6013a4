"""The socketcand hub: protocol text, addresses, python-can clients, slow clients, the transmit guard."""

from __future__ import annotations

import socket
import threading
import time

import can
import pytest

from bench.bus.hub import LocalBus
from bench.bus.node import RxQueue
from bench.bus.socketcand import (
    BadCommand,
    HubChannel,
    HubJob,
    SocketcandHub,
    build_channels,
    channel_name_for,
    client_tx,
    frame_element,
    is_loopback,
    parse_send,
    parse_serve_address,
)
from bench.bus.spec import parse_bus_spec
from bench.core.errors import BusError, ParameterError


def _client(hub: SocketcandHub, channel: str = "can0") -> can.BusABC:
    return can.Bus(interface="socketcand", host="127.0.0.1", port=hub.port, channel=channel)


def _recv_all(bus: can.BusABC, n: int, timeout_s: float = 5.0) -> list[can.Message]:
    out: list[can.Message] = []
    end = time.monotonic() + timeout_s
    while len(out) < n and time.monotonic() < end:
        m = bus.recv(0.1)
        if m is not None:
            out.append(m)
    return out


def _quiet(bus: can.BusABC, wait_s: float = 0.3) -> list[can.Message]:
    return _recv_all(bus, 10**9, wait_s)


class _Raw:
    """A bare TCP client that speaks the protocol by hand."""

    def __init__(self, port: int, rcvbuf: int | None = None) -> None:
        self.s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        if rcvbuf:
            self.s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf)
        self.s.connect(("127.0.0.1", port))
        self.s.settimeout(2.0)
        self.buf = b""

    def element(self) -> str:
        while b">" not in self.buf:
            chunk = self.s.recv(4096)
            if not chunk:
                raise EOFError(self.buf)
            self.buf += chunk
        el, _, self.buf = self.buf.partition(b">")
        return (el + b">").decode().strip()

    def send(self, text: str) -> None:
        self.s.sendall(text.encode())

    def close(self) -> None:
        self.s.close()


@pytest.fixture
def local_hub():
    bus = LocalBus("test")
    hub = SocketcandHub([HubChannel("can0", bus)], port=0, settle_s=0.1).start()
    yield bus, hub
    hub.stop()


# ---- text ------------------------------------------------------------------------------------


def test_frame_element_is_socketcands_format():
    m = can.Message(
        arbitration_id=0x123, data=bytes([0x1A, 0x22, 0x03, 0x44]), is_extended_id=False, timestamp=23.424242
    )
    assert frame_element(m) == "< frame 123 23.424242 1A220344 >"
    m = can.Message(arbitration_id=0x1AAAAAAA, data=b"", is_extended_id=True, timestamp=1.5)
    assert frame_element(m) == "< frame 1AAAAAAA 1.500000  >"
    assert frame_element(can.Message(arbitration_id=0x7, is_remote_frame=True, is_extended_id=False)) is None
    err = can.Message(arbitration_id=0x4, is_error_frame=True, timestamp=2.0)
    assert frame_element(err) == "< error 004 2.000000 >"


def test_parse_send_reads_pythoncans_and_socketcands_spelling():
    m = parse_send("send 123 3 1 a ff".split())
    assert (m.arbitration_id, m.is_extended_id, bytes(m.data), m.is_fd) == (0x123, False, b"\x01\x0a\xff", False)
    m = parse_send("send 1AAAAAAA 2 1 f1".split())
    assert (m.arbitration_id, m.is_extended_id, bytes(m.data)) == (0x1AAAAAAA, True, b"\x01\xf1")
    assert parse_send("send 123 0".split()).data == bytearray()
    fd = parse_send(["send", "456", "C"] + ["0"] * 12)  # python-can writes the length in hex
    assert fd.is_fd and len(fd.data) == 12
    for bad in ("send 123 3 1 2", "send 800 1 0", "send 20000000 0", "send 12G 0", "send 123 9 " + "0 " * 9, "send"):
        with pytest.raises(BadCommand):
            parse_send(bad.split())


# ---- addresses -------------------------------------------------------------------------------


def test_serve_address_is_loopback_unless_asked_on_purpose():
    assert parse_serve_address(None) == ("127.0.0.1", 29536)
    assert parse_serve_address("29537") == ("127.0.0.1", 29537)
    assert parse_serve_address("127.0.0.2:0") == ("127.0.0.2", 0)
    assert parse_serve_address("localhost") == ("localhost", 29536)
    assert parse_serve_address("[::1]:5") == ("::1", 5)
    with pytest.raises(ParameterError, match=r"0\.0\.0\.0: not a loopback address.*--listen-address 0\.0\.0\.0"):
        parse_serve_address("0.0.0.0:29536")
    with pytest.raises(ParameterError, match="not a loopback"):
        parse_serve_address("192.168.1.7")
    assert parse_serve_address("8000", listen_address="0.0.0.0") == ("0.0.0.0", 8000)
    with pytest.raises(ParameterError, match="port"):
        parse_serve_address("127.0.0.1:99999")
    assert is_loopback("::1") and not is_loopback("10.0.0.1") and not is_loopback("example.org")


def test_socketcand_bus_spec():
    bs = parse_bus_spec("socketcand:127.0.0.1:29536")
    assert (bs.interface, bs.channel, dict(bs.kwargs)) == ("socketcand", "can0", {"host": "127.0.0.1", "port": 29536})
    assert str(bs) == "socketcand:127.0.0.1:29536:can0"
    bs = parse_bus_spec("socketcand:[::1]:7:vcan1")
    assert (bs.channel, dict(bs.kwargs)) == ("vcan1", {"host": "::1", "port": 7})
    for bad in ("socketcand:127.0.0.1", "socketcand:host:port", "socketcand:h:1:c:d", "socketcand:h:0"):
        with pytest.raises(BusError, match="socketcand:"):
            parse_bus_spec(bad)


def test_opening_a_socketcand_spec_where_nothing_listens_fails_at_once():
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    from bench.bus.spec import open_bus

    t0 = time.monotonic()
    with pytest.raises(BusError, match=rf"socketcand:127\.0\.0\.1:{port}:can0.*bench hub"):
        open_bus(f"socketcand:127.0.0.1:{port}")
    assert time.monotonic() - t0 < 5  # not python-can's 10 s of retries


# ---- the protocol by hand ---------------------------------------------------------------------


def test_handshake_echo_unknown_and_refused_channel(local_hub):
    bus, hub = local_hub
    r = _Raw(hub.port)
    assert r.element() == "< hi >"
    r.send("< open nosuch >")
    assert r.element() == "< error could not open bus >"
    with pytest.raises((EOFError, ConnectionResetError)):
        r.element()  # the hub closed the connection, as socketcand does
    r.close()
    r = _Raw(hub.port)
    assert r.element() == "< hi >"
    r.send("< open can0 >")
    assert r.element() == "< ok >"
    r.send("< echo >")
    assert r.element() == "< echo >"
    r.send("< subscribe 0 0 123 >")
    assert r.element() == "< error unknown command >"
    r.send("< rawmode >")
    assert r.element() == "< ok >"
    bus.send(can.Message(arbitration_id=0x321, data=b"\x01\x02", is_extended_id=False))
    el = r.element()
    assert el.startswith("< frame 321 ") and el.endswith(" 0102 >")
    r.send("< send 123 9 0 0 0 0 0 0 0 0 0 >")  # malformed: counted, nothing answered
    r.send("< bcmmode >")
    assert r.element() == "< ok >"
    bus.send(can.Message(arbitration_id=0x322, data=b"", is_extended_id=False))
    r.send("< echo >")
    assert r.element() == "< echo >"  # no frame in BCM mode before it
    r.close()
    time.sleep(0.2)
    s = hub.summary()
    assert s["bad_commands"] == 2 and s["clients_total"] == 1


def test_frames_wait_for_the_rawmode_ok_to_be_read_alone():
    bus = LocalBus("settle")
    with SocketcandHub([HubChannel("can0", bus)], port=0, settle_s=0.6) as hub:
        r = _Raw(hub.port)
        r.element()
        r.send("< open can0 >")
        r.element()
        r.send("< rawmode >")
        time.sleep(0.15)  # the hub has taken the rawmode; still inside the settle time
        bus.send(can.Message(arbitration_id=0x100, data=b"\x00", is_extended_id=False))
        time.sleep(0.05)
        assert r.s.recv(256) == b"< ok >"  # alone, as python-can's client compares it
        assert r.element().startswith("< frame 100 ")
        r.close()


# ---- python-can clients ---------------------------------------------------------------------


def test_pythoncan_clients_see_each_other_and_the_bench(local_hub):
    bus, hub = local_hub
    bench_q = RxQueue()
    bus.subscribe(bench_q)
    a, b = _client(hub), _client(hub)
    try:
        a.send(can.Message(arbitration_id=0x123, data=[1, 2, 3], is_extended_id=False))
        b.send(can.Message(arbitration_id=0x1ABCDEF0, data=[0xFF] * 8, is_extended_id=True))
        bus.send(can.Message(arbitration_id=0x7FF, data=b"", is_extended_id=False))
        got_a = _recv_all(a, 2)
        got_b = _recv_all(b, 2)
        assert {(m.arbitration_id, m.is_extended_id, bytes(m.data)) for m in got_a} == {
            (0x1ABCDEF0, True, b"\xff" * 8),
            (0x7FF, False, b""),
        }
        assert {(m.arbitration_id, bytes(m.data)) for m in got_b} == {(0x123, b"\x01\x02\x03"), (0x7FF, b"")}
        assert not _quiet(a) and not _quiet(b)  # nobody gets its own frame back
        assert sorted(m.arbitration_id for m in bench_q.drain()) == [0x123, 0x7FF, 0x1ABCDEF0]
        got = [m for m in got_a if m.arbitration_id == 0x7FF][0]
        assert got.channel == "can0"
    finally:
        a.shutdown()
        b.shutdown()
    time.sleep(0.2)
    s = hub.summary()
    assert s["frames_from_clients"] == 2 and s["frames_to_clients"] == 4 and s["dropped"] == 0


def test_two_channels_are_two_buses():
    b0, b1 = LocalBus("a"), LocalBus("b")
    with SocketcandHub([HubChannel("can0", b0), HubChannel("can1", b1)], port=0) as hub:
        c0, c1 = _client(hub, "can0"), _client(hub, "can1")
        try:
            b1.send(can.Message(arbitration_id=0x11, data=b"\x01", is_extended_id=False))
            b0.send(can.Message(arbitration_id=0x10, data=b"\x00", is_extended_id=False))
            assert [m.arbitration_id for m in _recv_all(c0, 1)] == [0x10]
            assert [m.arbitration_id for m in _recv_all(c1, 1)] == [0x11]
            assert not _quiet(c0) and not _quiet(c1)
        finally:
            c0.shutdown()
            c1.shutdown()


def test_a_pythoncan_bus_is_bridged_both_ways(vchannel):
    served = can.Bus(interface="virtual", channel=vchannel)
    other = can.Bus(interface="virtual", channel=vchannel)
    hub = SocketcandHub([HubChannel("vbus", served, client_tx(served, simulated=True), owned=True)], port=0).start()
    a, b = _client(hub, "vbus"), _client(hub, "vbus")
    try:
        other.send(can.Message(arbitration_id=0x55, data=b"\x05", is_extended_id=False))
        assert [m.arbitration_id for m in _recv_all(a, 1)] == [0x55]
        assert [m.arbitration_id for m in _recv_all(b, 1)] == [0x55]
        a.send(can.Message(arbitration_id=0x66, data=b"\x06", is_extended_id=False))
        assert other.recv(2.0).arbitration_id == 0x66
        assert [m.arbitration_id for m in _recv_all(b, 1)] == [0x66]  # the other client too
        assert not _quiet(a)
    finally:
        a.shutdown()
        b.shutdown()
        hub.stop()  # shuts the served bus down (owned)
        other.shutdown()


# ---- slow clients -----------------------------------------------------------------------------


def test_a_slow_client_loses_its_oldest_frames_and_holds_nobody_up():
    bus = LocalBus("slow")
    hub = SocketcandHub([HubChannel("can0", bus)], port=0, queue_frames=2000, settle_s=0.0, sndbuf_bytes=4096)
    hub.start()
    slow = _Raw(hub.port, rcvbuf=4096)  # never reads after the handshake
    fast = _Raw(hub.port)
    for r in (slow, fast):
        r.element()
        r.send("< open can0 >")
        r.element()
        r.send("< rawmode >")
        r.element()
    chunks: list[bytes] = []
    done = threading.Event()

    def read_fast():
        fast.s.settimeout(0.2)
        while True:
            try:
                chunk = fast.s.recv(1 << 16)
            except TimeoutError:
                if done.is_set():
                    return
                continue
            if not chunk:
                return
            chunks.append(chunk)

    t = threading.Thread(target=read_fast)
    t.start()
    n = 20_000
    try:
        for i in range(n):  # about 10,000 frames/s, a busy 1 Mbit/s bus
            bus.send(can.Message(arbitration_id=0x100, data=i.to_bytes(8, "big"), is_extended_id=False))
            if i % 10 == 9:
                time.sleep(0.001)
        time.sleep(1.0)
        done.set()
        t.join(10)
        st_slow, st_fast = hub.client_stats()
        queued = [len(c.queue) for c in hub._clients.values()]
        # every frame is accounted for: written, dropped or still queued
        assert st_slow.frames_out + st_slow.dropped + queued[0] == n
        assert st_slow.dropped > n // 2
        assert (st_fast.frames_out, st_fast.dropped, queued[1]) == (n, 0, 0)
        got = b"".join(chunks).split(b">")[:-1]
        assert len(got) == n and got[-1].endswith(f" {n - 1:016X} ".encode())
        assert f"{st_slow.dropped} dropped for slow clients" in hub.stats_line()
    finally:
        slow.close()
        fast.close()
        hub.stop()
    assert hub.summary()["dropped"] == st_slow.dropped


# ---- the transmit guard -----------------------------------------------------------------------


def test_clients_send_only_what_the_guard_allows():
    bus = LocalBus("guarded")
    q = RxQueue()
    bus.subscribe(q)
    lines: list[str] = []
    ch = HubChannel("can0", bus, client_tx(bus, simulated=True, allowed_ids=[0x6BF]))
    with SocketcandHub([ch], port=0, log=lines.append) as hub:
        c = _client(hub)
        try:
            c.send(can.Message(arbitration_id=0x6BF, data=b"\x01", is_extended_id=False))
            c.send(can.Message(arbitration_id=0x100, data=b"\x02", is_extended_id=False))
            c.send(can.Message(arbitration_id=0x6BF, data=b"\x03", is_extended_id=False))
            time.sleep(0.3)
            assert [bytes(m.data) for m in q.drain()] == [b"\x01", b"\x03"]
            assert c.recv(0.2) is None  # no < error > the client could not parse
        finally:
            c.shutdown()
        time.sleep(0.1)
    s = hub.summary()
    assert (s["frames_from_clients"], s["refused"]) == (2, 1)
    assert any("0x100" in ln and "allow-list" in ln for ln in lines)


def test_listen_only_and_real_buses_refuse_clients():
    bus = LocalBus("lo")
    assert client_tx(bus, simulated=True, listen_only=True).listen_only
    assert client_tx(bus, simulated=False).listen_only  # a real bus without an allow-list
    assert client_tx(bus, simulated=True).guard is None
    assert not client_tx(bus, simulated=False, allowed_ids=[1]).listen_only


def test_hub_job_channels(vchannel):
    assert channel_name_for("vcan3") == "vcan3"
    assert channel_name_for(f"virtual:{vchannel}") == "can0"
    assert channel_name_for(None) == "can0"
    with pytest.raises(ParameterError, match="served twice"):
        build_channels(HubJob(channels=[("can0", None), ("can0", None)]))
    with pytest.raises(ParameterError, match="without spaces"):
        build_channels(HubJob(channels=[("a<b", None)]))
    with pytest.raises(ParameterError, match="--session needs --node"):
        build_channels(HubJob(channels=[("can0", None)], session="x.yaml"))
    chans = build_channels(HubJob(channels=[("can0", None), ("v", f"virtual:{vchannel}")]))
    try:
        assert [c.name for c in chans] == ["can0", "v"] and chans[0].local and not chans[1].local
    finally:
        for c in chans:
            c.bus.shutdown()


def test_a_taken_port_is_one_error():
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    s.listen(1)
    try:
        hub = SocketcandHub([HubChannel("can0", LocalBus())], port=s.getsockname()[1])
        with pytest.raises(BusError, match="cannot listen on 127.0.0.1"):
            hub.start()
    finally:
        s.close()


def test_stop_closes_clients_within_a_second(local_hub):
    bus, hub = local_hub
    r = _Raw(hub.port)
    r.element()
    r.send("< open can0 >")
    r.element()
    t0 = time.monotonic()
    hub.stop()
    assert time.monotonic() - t0 < 1.0
    with pytest.raises((EOFError, ConnectionResetError)):
        r.element()
    r.close()


def test_pythoncans_reads_end_between_frames(local_hub, caplog):
    """python-can's client reads 1024 bytes at a time and warns for each read that ends inside
    a frame (can.viewer shows those warnings over its screen): the hub's padding prevents that,
    also when the client falls behind and reads full buffers."""
    import logging

    bus, hub = local_hub
    c = _client(hub)
    try:
        with caplog.at_level(logging.WARNING, logger="can.interfaces.socketcand"):
            for i in range(3000):
                ext = i % 3 == 0
                bus.send(
                    can.Message(
                        arbitration_id=(0x18DA0000 if ext else 0x100) + i % 7, data=bytes(i % 9), is_extended_id=ext
                    )
                )
            time.sleep(0.5)  # the client is behind: its reads are full 1024-byte ones
            got = _recv_all(c, 3000, timeout_s=20)
        assert len(got) == 3000
        assert [len(m.data) for m in got[:9]] == list(range(9))
        assert not [r for r in caplog.records if "incomplete" in r.getMessage().lower()]
    finally:
        c.shutdown()


def test_pythoncans_configuration_names_a_hub(tmp_path, monkeypatch):
    # ~/.canrc with interface = socketcand: host and port are kept for open_bus
    rc = tmp_path / ".canrc"
    rc.write_text("[default]\ninterface = socketcand\nhost = 127.0.0.1\nport = 29536\nchannel = can1\n")
    monkeypatch.setenv("HOME", str(tmp_path))
    for var in ("CAN_INTERFACE", "CAN_CHANNEL", "CAN_BITRATE", "CAN_CONFIG"):
        monkeypatch.delenv(var, raising=False)
    bs = parse_bus_spec(None)
    assert str(bs) == "socketcand:127.0.0.1:29536:can1"


def test_a_session_nodes_allow_list_guards_the_clients(root, vchannel):
    from bench.codec.frames import BenchCodec

    cmd_id = BenchCodec().frame_id("BENCH_CMD")
    job = HubJob(
        channels=[("can0", None), ("v", f"virtual:{vchannel}")],
        session=str(root / "sessions/bench_bms_hil.yaml"),
        node="dashboard",  # commands: true -> BENCH_CMD only
    )
    chans = build_channels(job)
    try:
        for ch in chans:
            assert ch.tx.guard is not None and ch.tx.guard.allowed == frozenset([cmd_id])
        # the bus the hub opened itself is sealed as a node's: nothing else leaves it, whoever sends
        with pytest.raises(Exception, match="allow-list"):
            chans[1].bus.send(can.Message(arbitration_id=0x100, data=b"", is_extended_id=False))
    finally:
        for ch in chans:
            ch.bus.shutdown()
    with pytest.raises(ParameterError, match="--node needs --session"):
        build_channels(HubJob(channels=[("can0", None)], node="dashboard"))


def test_allow_tx_on_a_real_bus_needs_an_allow_list():
    with pytest.raises(ParameterError, match="--session FILE --node NAME"):
        from bench.bus.txsafety import TxSafety

        build_channels(HubJob(channels=[("car", "pcan:PCAN_USBBUS1")], tx=TxSafety(allow_tx=True)))


def test_bench_run_serve_refuses_a_non_loopback_address(root, tmp_path):
    from bench.orchestrate.run import RunConfig

    rec = tmp_path / "x.blf"
    rec.write_bytes(b"x")
    cfg = RunConfig([str(rec)], "c30_electric", "c30_electric", serve="0.0.0.0:29536")
    with pytest.raises(ParameterError, match="not a loopback address"):
        cfg.check()
    with pytest.raises(ParameterError, match="--listen-address needs --serve"):
        RunConfig([str(rec)], "c30_electric", "c30_electric", serve_listen_address="0.0.0.0").check()
    RunConfig([str(rec)], "c30_electric", "c30_electric", serve="0.0.0.0:1", serve_listen_address="0.0.0.0").check()
