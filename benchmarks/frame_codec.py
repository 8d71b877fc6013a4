"""Per-frame cost of the bench's own frame codec (``bench.codec.frames.BenchCodec`` on
``bench.codec.protected.ProtectedMessage``).

Encodes and decodes every message of ``dbc/bench.dbc`` round-robin (values mid-range, a few
saturating) with the precompiled integer path and, for comparison, with the same codec forced
through cantools' ``Message.encode``/``decode`` (the code path BenchCodec used before; same
saturation, counter, CRC and ``can.Message``). Also the floor: building the ``can.Message``
alone. Best of ``--repeat`` runs of ``--frames`` frames each (``time.perf_counter``): on a
shared, loaded machine the minimum is the least disturbed figure.

    python benchmarks/frame_codec.py [--frames 20000] [--repeat 5] [--json]

``--json`` prints one object: ``encode_us``, ``decode_us`` (fast path, per frame),
``cantools_encode_us``, ``cantools_decode_us`` (cantools path), ``encode_speedup``,
``decode_speedup``, ``can_message_us``, ``frames``, ``repeat``, ``loadavg_1min``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

import can

from bench.codec.frames import BenchCodec


def _inputs(codec: BenchCodec) -> list[tuple[str, dict]]:
    out = []
    for k, m in enumerate(codec.db.messages):
        vals = {}
        for j, s in enumerate(m.signals):
            if s.name in ("AliveCounter", "Checksum"):
                continue
            mid = (s.minimum + s.maximum) / 2 + 0.3 * (s.maximum - s.minimum) * ((j % 3) - 1) / 2
            vals[s.name] = s.maximum * 2 if (k + j) % 7 == 0 else mid  # some saturate
        out.append((m.name, vals))
    return out


def _time_per_item(fn, items: list, n: int, repeat: int) -> float:
    """Best per-call time [us] of ``fn(item)`` over ``n`` calls, ``repeat`` times."""
    seq = [items[i % len(items)] for i in range(n)]
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        for it in seq:
            fn(it)
        best = min(best, time.perf_counter() - t0)
    return best / n * 1e6


def measure(frames: int, repeat: int) -> dict:
    fast = BenchCodec()
    slow = BenchCodec(fast.db)
    for pm in slow.by_name.values():  # force cantools' codec: the pre-2026-12-14 code path
        pm._pack = pm._unpack = None
    inputs = _inputs(fast)
    msgs = [fast.encode(name, vals) for name, vals in inputs]
    for m in msgs:  # both paths agree on this workload before timing it
        assert fast.decode(m) == slow.decode(m)
    assert [bytes(fast.encode(n, v, counter=3).data) for n, v in inputs] == [
        bytes(slow.encode(n, v, counter=3).data) for n, v in inputs
    ]
    res = {
        "encode_us": _time_per_item(lambda it: fast.encode(it[0], it[1]), inputs, frames, repeat),
        "decode_us": _time_per_item(fast.decode, msgs, frames, repeat),
        "cantools_encode_us": _time_per_item(lambda it: slow.encode(it[0], it[1]), inputs, frames, repeat),
        "cantools_decode_us": _time_per_item(slow.decode, msgs, frames, repeat),
        "can_message_us": _time_per_item(
            lambda m: can.Message(
                arbitration_id=m.arbitration_id,
                data=bytearray(m.data),
                is_extended_id=False,
                dlc=8,
                timestamp=0.0,
                channel=None,
            ),
            msgs,
            frames,
            repeat,
        ),
    }
    res = {k: round(v, 2) for k, v in res.items()}
    res["encode_speedup"] = round(res["cantools_encode_us"] / res["encode_us"], 1)
    res["decode_speedup"] = round(res["cantools_decode_us"] / res["decode_us"], 1)
    res.update(frames=frames, repeat=repeat, loadavg_1min=round(os.getloadavg()[0], 2))
    return res


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=20000, help="frames per timed run (default 20000)")
    ap.add_argument("--repeat", type=int, default=5, help="timed runs; the best is reported (default 5)")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    from _results import Results  # benchmarks/_results.py: also writes benchmarks/results/frame_codec.json

    result_file = Results("frame_codec", ap)
    a = ap.parse_args()
    r = measure(a.frames, a.repeat)
    result_file.save(r, a)
    if a.json:
        print(json.dumps(r))
        return 0
    print(
        f"bench frame codec, {len(BenchCodec().db.messages)} messages of dbc/bench.dbc round-robin, "
        f"best of {a.repeat} x {a.frames} frames"
    )
    print(f"Python {platform.python_version()}, shared 2-core VM, load average {r['loadavg_1min']}")
    print(f"{'per frame [us]':<16}{'fast':>10}{'cantools':>10}{'speed-up':>10}")
    print(f"{'encode':<16}{r['encode_us']:>10.2f}{r['cantools_encode_us']:>10.2f}{r['encode_speedup']:>9.1f}x")
    print(f"{'decode':<16}{r['decode_us']:>10.2f}{r['cantools_decode_us']:>10.2f}{r['decode_speedup']:>9.1f}x")
    print(f"(of which can.Message() alone: {r['can_message_us']:.2f} us)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
