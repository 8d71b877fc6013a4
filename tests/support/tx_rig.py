"""The transmit-safety rig for the replay: a recording that carries frames other nodes own, a
session that owns them, and the check of what an independent listener saw.

The stale frames carry :data:`STALE` as their first bytes, data no live node ever sends (bench
frames end in a CRC-8 and an alive counter; the BMS frames in theirs), so a listener can tell a
replayed stale frame from a live one of the same id.
"""

from __future__ import annotations

import pathlib
from collections.abc import Iterable

import can

from bench.codec.frames import BenchCodec
from bench.estimator.realtime import NODE_MESSAGES

STALE = b"STALE"
#: Ids the rig's recording carries beside the vehicle's: the estimator's BENCH_FEXT and
#: BENCH_STATUS_EST, the plant's BENCH_SOC, the BMS's BMS_Status and the plant's BMS_PackMeas.
OWNED = {0x6A0: "BENCH_FEXT", 0x6B0: "BENCH_STATUS_EST", 0x6A4: "BENCH_SOC", 0x510: "BMS_Status", 0x518: "BMS_PackMeas"}

SESSION = """\
format: xev-bench-session/1
name: replay beside an emulated BMS (transmit-safety test)
step_ms: 10
buses:
  bench: {{spec: {spec}, listen_before_tx_s: {listen_s}}}
nodes:
  plant: {{bus: bench, plant: {root}/plants/c30_electric.yaml}}
  bms_emulator: {{kind: ecu, bus: bench, ecu: bms}}
plant:
  battery: {{source: external, ecu: bms}}
  motor: simulated
ecus:
  bms: {{kind: bms, bus: bench}}
"""


def write_session(path: pathlib.Path, spec: str, root: pathlib.Path, listen_s: float = 0.0) -> pathlib.Path:
    """A session whose plant has the BMS in the loop, emulated by node ``bms_emulator``, on ``spec``."""
    path.write_text(SESSION.format(spec=spec, root=root, listen_s=listen_s))
    return path


def with_stale_frames(src: pathlib.Path, out: pathlib.Path, *, until_s: float | None = None, every: int = 5) -> dict:
    """Copy ``src`` (up to ``until_s`` into it) to BLF ``out`` with a stale frame of every id in
    :data:`OWNED` after every ``every``-th frame; ``{id: stale frames written}``."""
    counts = dict.fromkeys(OWNED, 0)
    t0 = None
    with can.BLFWriter(str(out)) as w:
        for k, m in enumerate(can.LogReader(str(src))):
            t0 = m.timestamp if t0 is None else t0
            if until_s is not None and m.timestamp - t0 > until_s:
                break
            w.on_message_received(m)
            if k % every == 0:
                for aid in OWNED:
                    w.on_message_received(
                        can.Message(
                            timestamp=m.timestamp,
                            arbitration_id=aid,
                            is_extended_id=False,
                            data=STALE + bytes([k & 0xFF, 0, 0]),
                            channel=m.channel,
                        )
                    )
                    counts[aid] += 1
    return counts


def allowed_on_bus(session, recording_ids: Iterable[int]) -> dict[str, frozenset[int]]:
    """What each sender of the run may send: the replay (the recording's ids minus every bench.dbc
    id and everything the session's others own), the estimator, the plant, the emulator."""
    codec = BenchCodec()
    replay = frozenset(recording_ids) - set(codec.by_id) - session.owned_ids("bench")
    return {
        "replay": replay,
        "estimate": frozenset(codec.frame_id(n) for n in NODE_MESSAGES),
        "plant": session.allow_list("plant"),
        "bms_emulator": session.allow_list("bms_emulator"),
    }


def outside(frames: Iterable[tuple[int, bytes]], allowed: dict[str, frozenset[int]]) -> list[tuple[int, bytes]]:
    """The ``(id, data)`` frames no sender's allow-list covers, and every stale frame (a stale
    frame on the bus came from the replay, whose allow-list must not hold its id)."""
    every = frozenset().union(*allowed.values())
    return [(i, d) for i, d in frames if i not in every or d.startswith(STALE)]
