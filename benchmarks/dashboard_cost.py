"""What the live dashboard costs: CPU per received frame, and per screen drawn.

Feeds :class:`bench.dashboard.DashboardModel` with 30 s of synthetic bench traffic (every
bench frame at its DBC cycle time plus the C30 Electric's speed, pack and SOC frames, ~450
frames/s) and with the same number of foreign 11-bit frames (an undecoded bus), then takes
snapshots and renders them with rich to an in-memory console at 80×24 and 160×40.

    python benchmarks/dashboard_cost.py [--json]

``--json`` prints one object: ``feed_us_per_frame_bench``, ``feed_us_per_frame_foreign``,
``draw_ms_80x24``, ``draw_ms_160x40``, ``max_fps_one_core`` (frames/s the model alone
could take on one core), ``core_pct_at_10hz_160x40``, ``frame_bits_us_worst`` and
``frame_bits_us_exact`` (one frame length, formula vs. stuffing a new random payload).
"""

from __future__ import annotations

import argparse
import io
import json
import pathlib
import random
import sys
import time

import can
from rich.console import Console

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests" / "support"))

from bench.codec.profile import load_profile  # noqa: E402
from bench.dashboard import DashboardModel, render  # noqa: E402
from dash_frames import synthetic_drive  # noqa: E402  (the tests' synthetic session)


def _feed_us(frames, profile) -> float:
    best = float("inf")
    for _ in range(3):
        model = DashboardModel(profile=profile)
        t = time.process_time()
        model.feed_all(frames)
        best = min(best, (time.process_time() - t) / len(frames) * 1e6)
    return best


def _draw_ms(model: DashboardModel, width: int, height: int, n: int = 30) -> float:
    console = Console(file=io.StringIO(), width=width, height=height, color_system="truecolor", force_terminal=True)
    t = time.process_time()
    for _ in range(n):
        console.print(render(model.snapshot(), width, height))
    return (time.process_time() - t) / n * 1e3


def _bits_us(frames, stuffing: str) -> float:
    from bench.bus.load import message_bits

    t = time.process_time()
    for f in frames:
        message_bits(f, stuffing)
    return (time.process_time() - t) / len(frames) * 1e6


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    from _results import Results  # benchmarks/_results.py: also writes benchmarks/results/dashboard_cost.json

    result_file = Results("dashboard_cost", ap)
    args = ap.parse_args()
    profile = load_profile(ROOT / "dbc" / "c30_electric.yaml")
    frames = synthetic_drive(30.0, profile=profile)
    rnd = random.Random(0)
    foreign = [
        can.Message(
            timestamp=f.timestamp,
            arbitration_id=rnd.randrange(0x100, 0x500),
            is_extended_id=False,
            data=bytes(rnd.getrandbits(8) for _ in range(8)),
        )
        for f in frames
    ]
    feed_bench = _feed_us(frames, profile)
    feed_foreign = _feed_us(foreign, profile)
    bits_worst = _bits_us(foreign, "worst")
    bits_exact = _bits_us(foreign, "exact")  # random payloads: every one is new to the cache
    model = DashboardModel(profile=profile)
    model.feed_all(frames)
    d80 = _draw_ms(model, 80, 24)
    d160 = _draw_ms(model, 160, 40)
    out = {
        "feed_us_per_frame_bench": round(feed_bench, 1),
        "feed_us_per_frame_foreign": round(feed_foreign, 1),
        "draw_ms_80x24": round(d80, 1),
        "draw_ms_160x40": round(d160, 1),
        "max_fps_one_core": round(1e6 / max(feed_bench, feed_foreign)),
        "core_pct_at_10hz_160x40": round(d160 * 10 / 10, 1),
        "frame_bits_us_worst": round(bits_worst, 1),
        "frame_bits_us_exact": round(bits_exact, 1),
    }
    result_file.save(out, args)
    if args.json:
        print(json.dumps(out))
        return 0
    print(f"dashboard cost ({len(frames)} frames, 30 s of bench + C30 Electric traffic; CPU time, best of 3)")
    print(f"  feed, bench frames (CRC + counter check, decode)  {feed_bench:8.1f} µs/frame")
    print(f"  feed, foreign frames (rates, bus load only)        {feed_foreign:8.1f} µs/frame")
    print(f"  snapshot + draw, 80x24                             {d80:8.1f} ms")
    print(f"  snapshot + draw, 160x40                            {d160:8.1f} ms")
    print(f"  frames/s the model alone could take on one core   {out['max_fps_one_core']:8d}")
    print(f"  one core at 10 Hz redraw, 160x40                   {out['core_pct_at_10hz_160x40']:8.1f} %")
    print(f"  frame length, worst-case formula                   {bits_worst:8.1f} µs")
    print(f"  frame length, exact stuffing of a new payload      {bits_exact:8.1f} µs")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
