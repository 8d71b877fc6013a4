"""Throughput and added latency of ``bench hub`` (``bench.bus.socketcand.SocketcandHub``) on loopback.

The hub serves an in-process bus (``bench.bus.hub.LocalBus``, what ``bench hub`` and ``bench run
--serve`` serve); this process sends on it, the clients are separate processes:

* **throughput**: the sender sends 8-byte frames as fast as it can for ``--duration`` s while 1 and
  ``N`` clients (``--clients``) read; a raw client reads the socket and counts frames (the hub's own
  limit), a python-can client is ``can.Bus(interface="socketcand")`` calling ``recv()`` (what
  can.viewer, cantools monitor and scripts get). Per client: frames delivered per second, and the
  share the hub dropped because that client (or the hub) fell behind.
* **latency**: the sender paces frames at ``--rates`` frames/s (in 1-ms batches, as a replay at that
  rate sends them); each client notes ``time.time()`` when a frame arrives, minus the frame's
  timestamp, which the bus stamps with ``time.time()`` when it is sent: what the hub adds between
  the bench's bus and a client's ``recv()`` (formatting, the socket, the client's parsing).

    python benchmarks/hub_speed.py [--duration 5] [--clients 4] [--rates 1000,5000] [--json]

``--json`` prints one object: ``throughput`` (rows of kind, clients, offered_fps, delivered_fps per
client, dropped_pct) and ``latency`` (rows of kind, rate_fps, frames, p50_us, p99_us, max_us,
dropped by the hub, lost_by_client: sent, not dropped, not received), with ``duration_s`` and ``loadavg_1min``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

import can

from bench.bus.hub import LocalBus
from bench.bus.socketcand import HubChannel, SocketcandHub

_CLIENT = r"""
import json, socket, sys, time
kind, port, quiet_s = sys.argv[1], int(sys.argv[2]), float(sys.argv[3])
lat = []
n = 0
if kind == "raw":
    s = socket.create_connection(("127.0.0.1", port))
    def expect(want):
        got = s.recv(256)
        assert got == want, got
    expect(b"< hi >"); s.sendall(b"< open can0 >"); expect(b"< ok >"); s.sendall(b"< rawmode >"); expect(b"< ok >")
    print("ready", flush=True)
    s.settimeout(quiet_s)
    buf = b""
    while True:
        try:
            chunk = s.recv(1 << 16)
        except TimeoutError:
            break
        if not chunk:
            break
        now = time.time()
        buf += chunk
        *done, buf = buf.split(b">")
        for el in done:
            n += 1
            parts = el.split()
            if len(parts) >= 4:
                lat.append(now - float(parts[3]))
else:
    import logging
    import can
    logging.disable(logging.WARNING)  # its "incomplete message" warnings when a read ends mid-frame
    bus = can.Bus(interface="socketcand", host="127.0.0.1", port=port, channel="can0")
    print("ready", flush=True)
    last = time.monotonic()
    while time.monotonic() - last < quiet_s:
        m = bus.recv(0.1)
        if m is None:
            continue
        now = time.time()
        last = time.monotonic()
        n += 1
        lat.append(now - m.timestamp)
    bus.shutdown()
lat.sort()
pick = lambda q: 1e6 * lat[min(len(lat) - 1, int(q * len(lat)))] if lat else None
print(json.dumps({"frames": n, "p50_us": pick(0.50), "p99_us": pick(0.99), "max_us": 1e6 * lat[-1] if lat else None}))
"""


def _start_clients(kind: str, n: int, port: int, quiet_s: float) -> list[subprocess.Popen]:
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", _CLIENT, kind, str(port), str(quiet_s)], stdout=subprocess.PIPE, text=True
        )
        for _ in range(n)
    ]
    for p in procs:
        assert p.stdout is not None
        line = p.stdout.readline().strip()
        if line != "ready":
            raise RuntimeError(f"client did not start: {line!r}")
    return procs


def _finish(procs: list[subprocess.Popen]) -> list[dict]:
    out = []
    for p in procs:
        stdout, _ = p.communicate(timeout=120)
        out.append(json.loads(stdout.strip().splitlines()[-1]))
    return out


def _wait_joined(hub: SocketcandHub, n: int) -> None:
    deadline = time.monotonic() + 30
    while hub.summary()["clients_now"] < n and time.monotonic() < deadline:
        time.sleep(0.02)
    time.sleep(hub.settle_s + 0.1)


def _send(bus: LocalBus, duration_s: float, rate_fps: float | None) -> int:
    """Send 8-byte frames for ``duration_s``: as fast as possible, or ``rate_fps`` in 1-ms batches."""
    data = bytes(8)
    n = 0
    t0 = time.perf_counter()
    end = t0 + duration_s
    if rate_fps is None:
        while True:
            for _ in range(100):
                bus.send(can.Message(arbitration_id=0x100 + (n & 0xFF), data=data, is_extended_id=False))
                n += 1
            if time.perf_counter() >= end:
                return n
    k = 0
    while True:
        deadline = t0 + k * 0.001
        now = time.perf_counter()
        if now >= end:
            return n
        if deadline > now:
            time.sleep(deadline - now)
        due = int((k + 1) * 0.001 * rate_fps) - n
        for _ in range(due):
            bus.send(can.Message(arbitration_id=0x100 + (n & 0xFF), data=data, is_extended_id=False))
            n += 1
        k += 1


def _run(kind: str, clients: int, duration_s: float, rate_fps: float | None) -> tuple[int, list[dict], dict]:
    bus = LocalBus("hub-speed")
    hub = SocketcandHub([HubChannel("can0", bus)], port=0).start()
    try:
        procs = _start_clients(kind, clients, hub.port, quiet_s=2.0)
        _wait_joined(hub, clients)
        sent = _send(bus, duration_s, rate_fps)
        got = _finish(procs)
        summary = hub.summary()
    finally:
        hub.stop()
    return sent, got, summary


def measure(duration_s: float, many: int, rates: list[float]) -> dict:
    thr = []
    for kind in ("raw", "python-can"):
        for n in sorted({1, many}):
            sent, got, summary = _run(kind, n, duration_s, None)
            delivered = [g["frames"] for g in got]
            thr.append(
                {
                    "kind": kind,
                    "clients": n,
                    "offered_fps": round(sent / duration_s),
                    "delivered_fps": round(min(delivered) / duration_s),
                    "delivered_fps_mean": round(sum(delivered) / len(delivered) / duration_s),
                    "dropped_pct": round(100.0 * summary["dropped"] / (sent * n), 2) if sent else None,
                }
            )
    lat = []
    for kind in ("raw", "python-can"):
        for rate in rates:
            sent, got, summary = _run(kind, 1, duration_s, rate)
            g = got[0]
            lat.append(
                {
                    "kind": kind,
                    "rate_fps": rate,
                    "frames": g["frames"],
                    "sent": sent,
                    "p50_us": None if g["p50_us"] is None else round(g["p50_us"], 1),
                    "p99_us": None if g["p99_us"] is None else round(g["p99_us"], 1),
                    "max_us": None if g["max_us"] is None else round(g["max_us"], 1),
                    "dropped": summary["dropped"],
                    "lost_by_client": sent - summary["dropped"] - g["frames"],
                }
            )
    return {
        "duration_s": duration_s,
        "throughput": thr,
        "latency": lat,
        "loadavg_1min": round(os.getloadavg()[0], 2),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=5.0, metavar="S", help="seconds per run (default 5)")
    ap.add_argument("--clients", type=int, default=4, metavar="N", help="the many-clients case (default 4)")
    ap.add_argument(
        "--rates", default="1000,5000", metavar="FPS,…", help="paced rates of the latency runs (default 1000,5000)"
    )
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    from _results import Results, machine_line  # benchmarks/_results.py: also writes benchmarks/results/hub_speed.json

    result_file = Results("hub_speed", ap)
    a = ap.parse_args()
    rates = [float(x) for x in a.rates.split(",") if x.strip()]
    r = measure(a.duration, max(1, a.clients), rates)
    result_file.save(r, a)
    if a.json:
        print(json.dumps(r))
        return 0
    print(f"bench hub on loopback, {a.duration:g} s per run; {machine_line()}; load average {r['loadavg_1min']}")
    print(f"{'throughput':<12}{'clients':>8}{'offered f/s':>13}{'per client f/s':>16}{'dropped %':>11}")
    for t in r["throughput"]:
        print(f"{t['kind']:<12}{t['clients']:>8}{t['offered_fps']:>13,}{t['delivered_fps']:>16,}{t['dropped_pct']:>11}")
    print(
        f"{'latency':<12}{'rate f/s':>9}{'frames':>9}{'p50 µs':>9}{'p99 µs':>9}{'max µs':>10}{'dropped':>9}{'lost':>6}"
    )
    for row in r["latency"]:
        print(
            f"{row['kind']:<12}{row['rate_fps']:>9,.0f}{row['frames']:>9,}{row['p50_us']:>9}{row['p99_us']:>9}"
            f"{row['max_us']:>10}{row['dropped']:>9}{row['lost_by_client']:>6}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
