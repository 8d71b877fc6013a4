#!/usr/bin/env python3
"""How fast python-can moves frames over a SocketCAN device (run it in the guest).

    tests/vm/run-in-guest -v .venv/bin/python tests/vm/guest_speed.py [--frames N] [--json]

Sends N classic frames on one python-can socketcan bus as fast as it accepts them while a
second bus on the same device receives them in another process; reports the import time of
python-can, the send rate and the receive rate [frames/s] and how many arrived. This is
what the SocketCAN tests have to work with inside the TCG guest (not a timing benchmark
of the bench: the CPU there is emulated).
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import sys
import time


def _receiver(channel: str, n: int, ready, out) -> None:
    import can

    bus = can.Bus(interface="socketcan", channel=channel, receive_own_messages=False)
    try:
        ready.set()
        got = 0
        t_first = t_last = None
        while got < n:
            msg = bus.recv(timeout=5.0)
            if msg is None:
                break
            t_last = time.perf_counter()
            if t_first is None:
                t_first = t_last
            got += 1
        out.put((got, t_first, t_last))
    finally:
        bus.shutdown()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--channel", default="vcan0")
    ap.add_argument("--frames", type=int, default=5000)
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    import can

    import_s = time.perf_counter() - t0
    ready, out = multiprocessing.Event(), multiprocessing.Queue()
    rx = multiprocessing.Process(target=_receiver, args=(args.channel, args.frames, ready, out))
    rx.start()
    if not ready.wait(120):
        print("receiver did not start", file=sys.stderr)
        return 1
    bus = can.Bus(interface="socketcan", channel=args.channel)
    retries = 0
    try:
        msg = can.Message(arbitration_id=0x123, data=bytes(8), is_extended_id=False)
        t_send = time.perf_counter()
        for i in range(args.frames):
            msg.data[0] = i & 0xFF
            while True:
                try:
                    bus.send(msg)
                    break
                except can.CanOperationError:
                    retries += 1
                    time.sleep(0.0002)
        send_s = time.perf_counter() - t_send
    finally:
        bus.shutdown()
    got, t_first, t_last = out.get(timeout=300)
    rx.join(60)
    res = {
        "frames": args.frames,
        "received": got,
        "import_can_s": round(import_s, 2),
        "send_fps": round(args.frames / send_s),
        "recv_fps": round(got / (t_last - t_first)) if got > 1 and t_last > t_first else None,
        "send_retries": retries,
    }
    if args.json:
        print(json.dumps(res))
    else:
        for k, v in res.items():
            print(f"{k:>14}  {v}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
