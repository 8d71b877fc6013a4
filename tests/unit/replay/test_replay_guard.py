"""The replay's transmit guard: its allow-list, refused frames dropped before the send and
counted per id (never sent, never a crash), ``--allow-tx`` on a real interface checked before
it is opened, listen-before-TX on a bus that is not virtual (python-can's virtual bus standing in)."""

from __future__ import annotations

import threading

import can
import pytest

from bench.bus.spec import BusSettings
from bench.bus.txsafety import TxSafety, seal_bus
from bench.cli.replay import format_summary
from bench.core.clock import FakeClock
from bench.core.errors import SessionError
from bench.recording.idfilter import selector_from_args
from bench.replay.runner import ReplayJob, recording_ids, replay_allow_list, run_replay
from bench.replay.scheduler import Replayer, ReplayOptions


def _frames(ids):
    return [
        can.Message(timestamp=k * 0.01, arbitration_id=i, is_extended_id=False, data=bytes([k % 256]))
        for k, i in enumerate(ids)
    ]


class Sink:
    def __init__(self):
        self.sent = []

    def send(self, msg, timeout=None):
        self.sent.append(msg.arbitration_id)


def _drain(bus):
    out = []
    while (m := bus.recv(0)) is not None:
        out.append(m.arbitration_id)
    return out


def test_allow_list_is_the_recordings_ids_the_filters_pass_minus_the_refused():
    ids = {0x100, 0x200, 0x510, 0x6A0, 0x7FF}
    assert replay_allow_list(ids, {0x510, 0x6A0, 0x123}) == {0x100, 0x200, 0x7FF}
    sel = selector_from_args(None, "0x7FF")  # --exclude: skipped, so not sent either
    assert replay_allow_list(ids, {0x510}, sel) == {0x100, 0x200, 0x6A0}
    assert replay_allow_list(ids, ids) == frozenset()


def test_recording_ids_reads_the_log_through(data_dir):
    with can.BLFReader(str(data_dir / "replay_mixed.blf")) as rd:
        want = {m.arbitration_id for m in rd if not m.is_error_frame}
    assert recording_ids(data_dir / "replay_mixed.blf") == want and want


def test_refused_ids_are_dropped_before_the_send_and_counted_per_id():
    ids = [0x100, 0x510, 0x100, 0x6A0, 0x510, 0x200, 0x510]
    sink = Sink()
    opts = ReplayOptions(speed=float("inf"), refuse_ids=frozenset({0x510, 0x6A0}))
    st = Replayer(lambda: _frames(ids), sink, FakeClock(0.0), opts).run()
    assert sink.sent == [0x100, 0x100, 0x200]
    assert st.frames_sent == 3 and st.frames_failed == 0
    assert st.frames_refused == 4 and st.refused_by_id == {0x510: 3, 0x6A0: 1}
    assert st.frames_skipped == 4  # refused frames are skipped frames, counted apart too
    doc = st.as_dict()
    assert doc["frames_refused"] == 4 and doc["refused_by_id"] == {"0x510": 3, "0x6A0": 1}
    text = format_summary(st, speed=float("inf"))
    assert "tx refused       4 frames outside the transmit allow-list (never sent):" in text
    assert "0x510: 3, 0x6A0: 1" in text


def test_a_filtered_id_is_skipped_not_refused():
    sink = Sink()
    opts = ReplayOptions(speed=float("inf"), selector=selector_from_args(None, "0x510"), refuse_ids=frozenset({0x510}))
    st = Replayer(lambda: _frames([0x510, 0x100]), sink, FakeClock(0.0), opts).run()
    assert sink.sent == [0x100] and st.frames_refused == 0 and st.frames_skipped == 1
    assert "tx refused" not in format_summary(st, speed=1.0)


def test_a_sealed_bus_refusal_is_counted_not_a_crash(vchannel):
    """A bus sealed to an allow-list the replay was not told about: its TxRefused is counted
    per id and the replay goes on (it used to end with an unhandled TxRefused)."""
    with can.Bus(interface="virtual", channel=vchannel) as tx, can.Bus(interface="virtual", channel=vchannel) as rx:
        seal_bus(tx, {0x100}, listen_only=False, name="replay")
        st = Replayer(lambda: _frames([0x100, 0x510, 0x100, 0x518]), tx, FakeClock(0.0), ReplayOptions()).run()
        assert _drain(rx) == [0x100, 0x100]
    assert st.frames_sent == 2 and st.frames_failed == 0 and st.tx_retries == 0
    assert st.refused_by_id == {0x510: 1, 0x518: 1}


def test_run_replay_sends_nothing_outside_its_allow_list(data_dir, vchannel):
    rec = data_dir / "replay_mixed.blf"
    ids = sorted(recording_ids(rec))
    refuse = ids[:2]
    with can.Bus(interface="virtual", channel=vchannel) as rx:
        res = run_replay(
            ReplayJob(
                [str(rec)],
                bus=BusSettings(f"virtual:{vchannel}"),
                speed=float("inf"),
                refuse_ids=refuse,
                commands=False,
                keys=False,
                signals=False,
            )
        )
        seen = _drain(rx)
    assert seen and not set(seen) & set(refuse)
    doc = res.as_dict()
    assert set(doc["refused_by_id"]) == {f"0x{i:X}" for i in refuse}
    assert doc["frames_sent"] == len(seen) and doc["frames_refused"] == sum(doc["refused_by_id"].values())


def _pretend_real(monkeypatch, vchannel, opened):
    """BusSettings.open hands out python-can virtual buses on ``vchannel`` whatever the spec says."""

    def fake_open(self, spec=None, **kw):
        opened.append(spec or self.spec)
        return can.Bus(interface="virtual", channel=vchannel)

    monkeypatch.setattr(BusSettings, "open", fake_open)


def _job(data_dir, spec, tx):
    return ReplayJob(
        [str(data_dir / "replay_mixed.blf")],
        bus=BusSettings(spec),
        speed=float("inf"),
        tx=tx,
        commands=False,
        keys=False,
        signals=False,
    )


def test_a_real_interface_needs_allow_tx_and_is_not_even_opened_without(data_dir, monkeypatch, vchannel):
    opened = []
    _pretend_real(monkeypatch, vchannel, opened)
    with pytest.raises(SessionError, match=r"^replay: refusing to transmit on real interface can0 without --allow-tx"):
        run_replay(_job(data_dir, "socketcan:can0", TxSafety()))
    with pytest.raises(SessionError, match="pcan:PCAN_USBBUS1 without --allow-tx"):
        run_replay(_job(data_dir, "pcan:PCAN_USBBUS1", TxSafety()))
    assert opened == []
    # vcan and virtual are no wire: no --allow-tx needed (vcan0 listens first: nothing there)
    res = run_replay(_job(data_dir, "vcan0", TxSafety(listen_before_tx_s=0.05)))
    assert opened == ["vcan0"] and res.stats.frames_sent > 0


class OtherNode:
    """Another node on the bus, sending ``arbitration_id`` every 20 ms."""

    def __init__(self, vchannel, arbitration_id):
        self.bus = can.Bus(interface="virtual", channel=vchannel)
        self.msg = can.Message(arbitration_id=arbitration_id, is_extended_id=arbitration_id > 0x7FF, data=b"\x01")
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)

    def _run(self):
        while not self.stop.is_set():
            self.bus.send(self.msg)
            self.stop.wait(0.02)

    def __enter__(self):
        self.thread.start()
        return self

    def __exit__(self, *exc):
        self.stop.set()
        self.thread.join(2)
        self.bus.shutdown()


def test_a_real_interface_listens_before_the_first_frame(data_dir, monkeypatch, vchannel):
    opened = []
    _pretend_real(monkeypatch, vchannel, opened)
    owned = min(recording_ids(data_dir / "replay_mixed.blf"))
    tx = TxSafety(allow_tx=True, listen_before_tx_s=0.3)
    with OtherNode(vchannel, owned), pytest.raises(SessionError, match=f"0x{owned:X} already on the bus"):
        run_replay(_job(data_dir, "socketcan:can0", tx))
    # an id the replay must drop is not its own: another node may send it
    job = _job(data_dir, "socketcan:can0", tx)
    job.refuse_ids = [owned]
    with OtherNode(vchannel, owned):
        res = run_replay(job)
    assert opened == ["socketcan:can0", "socketcan:can0"]
    assert res.stats.frames_sent > 0 and set(res.stats.refused_by_id) == {owned}
