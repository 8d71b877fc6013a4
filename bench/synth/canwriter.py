"""Sample a truth time series onto a DBC's frames, with ECU clocks, bus arbitration and noise.

Per message: the sending ECU's task runs at the DBC's ``GenMsgCycleTime`` with a random
phase, a clock error (σ 30 ppm) and a task jitter (σ 80 µs); it samples the truth 0.5-2 ms
before queueing (ECU latency). Queued frames are serialised on a 500 kbit/s bus with
priority to the lowest identifier and a frame length of 111 bits plus random stuff bits
(0-24); the logger stamps each frame at its end of frame. Signals are packed with vectorised
bit arithmetic (Motorola and Intel) and every frame decodes with cantools.
"""

from __future__ import annotations

import heapq

import can
import numpy as np

BITRATE = 500_000


def frame_schedule(db, rng: np.random.Generator, t_end_s: float, skip=()) -> list[tuple[str, np.ndarray]]:
    """Queue times [s] per message from its cycle time, phase, clock error and jitter."""
    out = []
    for m in db.messages:
        if m.name in skip or not m.cycle_time:
            continue
        p = m.cycle_time / 1000.0 * (1.0 + rng.normal(0.0, 30e-6))
        phase = rng.uniform(0.0, p)
        n = int((t_end_s - phase) / p)
        t = phase + np.arange(n) * p + rng.normal(0.0, 80e-6, n)
        t = np.maximum.accumulate(np.clip(t, 0.0, None))
        out.append((m.name, t[t < t_end_s]))
    return out


def arbitrate(queued: list[tuple[int, np.ndarray]], rng: np.random.Generator) -> tuple:
    """Serialise queued frames on the bus: (sent order, ids, end-of-frame times, message index, frame index)."""
    ids = np.concatenate([np.full(len(t), fid, dtype=np.int64) for fid, t in queued])
    src = np.concatenate([np.arange(len(t)) for _, t in queued])
    which = np.concatenate([np.full(len(t), k) for k, (_, t) in enumerate(queued)])
    tq = np.concatenate([t for _, t in queued])
    order = np.argsort(tq, kind="stable")
    bits = 111 + rng.integers(0, 25, len(tq))
    dur = bits / BITRATE
    eof = np.empty(len(tq))
    sent_order = np.empty(len(tq), dtype=np.int64)
    pending: list = []
    bus_free = 0.0
    j = 0
    n = len(order)
    out_i = 0
    while out_i < n:
        if not pending:
            k = order[j]
            bus_free = max(bus_free, tq[k])
        while j < n and tq[order[j]] <= bus_free:
            k = order[j]
            heapq.heappush(pending, (ids[k], tq[k], k))
            j += 1
        _, _, k = heapq.heappop(pending)
        bus_free = bus_free + dur[k]
        eof[k] = bus_free
        sent_order[out_i] = k
        out_i += 1
    return sent_order, ids, eof, which, src


def pack(message, values: dict[str, np.ndarray]) -> np.ndarray:
    """Pack physical values (arrays) into an (n, length) uint8 array, cantools-compatible."""
    n = len(next(iter(values.values())))
    be = np.zeros(n, dtype=np.uint64)
    le = np.zeros(n, dtype=np.uint64)
    for sig in message.signals:
        phys = np.asarray(values[sig.name], dtype=float)
        lo = sig.minimum if sig.minimum is not None else -np.inf
        hi = sig.maximum if sig.maximum is not None else np.inf
        phys = np.clip(phys, lo, hi)
        raw = np.round((phys - sig.offset) / sig.scale).astype(np.int64)
        if sig.is_signed:
            raw = np.clip(raw, -(1 << (sig.length - 1)), (1 << (sig.length - 1)) - 1)
        else:
            raw = np.clip(raw, 0, (1 << sig.length) - 1)
        u = (raw & ((1 << sig.length) - 1)).astype(np.uint64)
        if sig.byte_order == "big_endian":
            k = (sig.start // 8) * 8 + (7 - sig.start % 8)  # MSB position counted MSB-first
            be |= u << np.uint64(64 - k - sig.length)
        else:
            le |= u << np.uint64(sig.start)
    data = be.astype(">u8").view(np.uint8).reshape(n, 8) | le.astype("<u8").view(np.uint8).reshape(n, 8)
    return data[:, : message.length]


def build_frames(db, rng, t_end_s: float, sample, skip=()) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """All frames of ``db`` for a drive of ``t_end_s``.

    ``sample(message_name, t_sample) -> {signal: array}`` gives the values an ECU would
    send. Returns (timestamps [s, end of frame], frame ids, payloads (n, 8) uint8, payload lengths [bytes])
    in bus order.
    """
    sched = frame_schedule(db, rng, t_end_s, skip)
    queued, payloads = [], []
    for name, tq in sched:
        m = db.get_message_by_name(name)
        latency = rng.uniform(0.0005, 0.002)
        vals = sample(name, np.clip(tq - latency, 0.0, None))
        payloads.append(pack(m, vals))
        queued.append((m.frame_id, tq))
    sent, ids, eof, which, src = arbitrate(queued, rng)
    data = np.zeros((len(ids), 8), dtype=np.uint8)
    lengths = np.zeros(len(ids), dtype=np.int64)
    for k, p in enumerate(payloads):
        sel = which == k
        data[sel, : p.shape[1]] = p[src[sel]]
        lengths[sel] = p.shape[1]
    return eof[sent], ids[sent], data[sent], lengths[sent]


def filler_frames(rng, t_end_s: float, n_ids: int, rate_hz: float, first_id: int = 0x500):
    """Extra traffic for bus-density tests: ``n_ids`` ids from ``first_id`` at ``rate_hz`` each."""
    ts, ids = [], []
    for k in range(n_ids):
        p = 1.0 / rate_hz
        t = rng.uniform(0, p) + np.arange(int(t_end_s * rate_hz)) * p
        ts.append(t[t < t_end_s])
        ids.append(np.full(len(ts[-1]), first_id + k))
    t = np.concatenate(ts) if ts else np.zeros(0)
    i = np.concatenate(ids) if ids else np.zeros(0, dtype=np.int64)
    return t, i, rng.integers(0, 256, (len(t), 8), dtype=np.uint8)


def write_blf(
    path,
    t0_abs_s: float,
    ts: np.ndarray,
    ids: np.ndarray,
    data: np.ndarray,
    lengths: np.ndarray,
    channel: int = 1,
    compression_level: int = 9,
) -> int:
    """Write frames with python-can's BLFWriter at absolute times ``t0_abs_s + ts``; returns the count.

    ``channel`` is the BLF's own 1-based channel number (CAN 1 in Vector tools, as the
    thesis's CANcaseXL logs); python-can's BLFReader reports it 0-based (channel 0).
    """
    n = 0
    with can.BLFWriter(str(path), channel=channel, compression_level=compression_level) as w:
        for t, fid, d, ln in zip(ts.tolist(), ids.tolist(), data, lengths.tolist()):
            # channel=None: BLFWriter writes its own 1-based channel (a message channel would be shifted by +1)
            w.on_message_received(
                can.Message(
                    timestamp=t0_abs_s + t, arbitration_id=fid, is_extended_id=False, dlc=ln, data=bytes(d[:ln])
                )
            )
            n += 1
    return n
