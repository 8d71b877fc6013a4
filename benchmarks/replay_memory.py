"""Replay memory: `bench replay` of a multi-gigabyte BLF at ``--speed max``, RSS sampled.

Writes (seeded, straight into BLF containers with numpy) a BLF of ``--gib`` GiB: one hour of
CAN FD traffic at 10,000 frames/s, 64-byte frames, 200 ids, every frame carrying its sequence
number, in uncompressed LOG_CONTAINERs of 128 KiB (as a logger writing without compression
does: 4 GiB is then ≈ 37 M frames, ≈ 1 hour). Then runs the real command line,
``python -m bench replay FILE --bus virtual:NAME --speed max --quiet --stats-json``, in a
child process and samples its resident set (``VmRSS``) and peak (``VmHWM``) from
``/proc/PID/status`` every ``--interval`` seconds. Constant memory means the last and the
largest sample equal the first one taken after a tenth of the run, once start-up (the imports)
is over, within a few MB, whatever the file's size.

    python benchmarks/replay_memory.py [--gib 4] [--keep PATH] [--interval 10] [--json]

Needs ``--gib`` of free disk in the temporary folder (or at ``--keep``); Linux (/proc).
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import shutil
import subprocess
import sys
import tempfile
import time

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "benchmarks"))
from replay_timing import write_blf_containers  # noqa: E402 -- the BLF container writer, shared

RATE_FPS = 10_000.0

# one CAN_FD_MESSAGE object: base header, v1 header, the FD message with 64 data bytes
OBJ = np.dtype(
    [
        ("sig", "S4"),
        ("hsize", "<u2"),
        ("hver", "<u2"),
        ("osize", "<u4"),
        ("otype", "<u4"),
        ("flags", "<u4"),
        ("client", "<u2"),
        ("over", "<u2"),
        ("ts", "<u8"),
        ("chan", "<u2"),
        ("mflags", "u1"),
        ("dlc", "u1"),
        ("id", "<u4"),
        ("flen", "<u4"),
        ("arb", "u1"),
        ("fdflags", "u1"),
        ("valid", "u1"),
        ("pad", "u1", (5,)),
        ("data", "u1", (64,)),
    ]
)


def write_fd_blf(path: pathlib.Path, size_bytes: float, seed: int = 3) -> int:
    """Write about ``size_bytes`` of uncompressed CAN FD BLF to ``path``; returns the frame count."""
    from can.io import blf

    assert OBJ.itemsize == 116
    per = (128 * 1024) // OBJ.itemsize
    n = int(size_bytes // (OBJ.itemsize + 32 / per))
    rng = np.random.default_rng(seed)
    ids = rng.choice(np.arange(0x080, 0x7F0), 200, replace=False).astype("<u4")
    base = np.zeros(per, dtype=OBJ)
    base["sig"], base["hsize"], base["hver"], base["osize"], base["otype"] = (
        b"LOBJ",
        32,
        1,
        OBJ.itemsize,
        blf.CAN_FD_MESSAGE,
    )
    base["flags"] = blf.TIME_ONE_NANS
    base["chan"], base["dlc"], base["fdflags"], base["valid"] = 1, 15, 1, 64  # DLC 15 = 64 bytes, EDL
    base["data"][:, 8:] = rng.integers(0, 256, (per, 56), dtype="u1")

    def chunks():
        for written in range(0, n, per):
            k = min(per, n - written)
            a = base[:k].copy()
            seq = np.arange(written, written + k, dtype="<u8")
            a["ts"] = (seq * (1e9 / RATE_FPS)).astype("<u8")
            a["id"] = ids[seq % len(ids)]
            a["data"][:, :8] = seq.view("u1").reshape(-1, 8)
            yield a.tobytes()

    write_blf_containers(path, chunks(), n, n / RATE_FPS, compress=False)
    return n


def _status_mb(pid: int) -> dict[str, float]:
    out = {}
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith(("VmRSS:", "VmHWM:")):
                    key, value = line.split(":")
                    out[key] = int(value.split()[0]) / 1024.0
    except FileNotFoundError:
        pass
    return out


def replay_sampled(path: pathlib.Path, interval_s: float) -> dict:
    """Run ``bench replay PATH --speed max`` in a child, sampling its RSS; returns the figures."""
    stats_path = path.with_name(path.stem + ".stats.json")
    cmd = [
        sys.executable,
        "-m",
        "bench",
        "replay",
        str(path),
        "--bus",
        f"virtual:memory-{os.getpid()}",
        "--speed",
        "max",
        "--quiet",
        "--stats-json",
        str(stats_path),
    ]
    t0 = time.perf_counter()
    child = subprocess.Popen(cmd, cwd=ROOT)
    samples: list[tuple[float, float, float]] = []
    while child.poll() is None:
        time.sleep(interval_s)
        st = _status_mb(child.pid)
        if st:
            samples.append((round(time.perf_counter() - t0, 1), round(st["VmRSS"], 1), round(st["VmHWM"], 1)))
    wall_s = time.perf_counter() - t0
    stats = json.loads(stats_path.read_text()) if stats_path.exists() else {}
    return {"rc": child.returncode, "wall_s": round(wall_s, 1), "samples": samples, "stats": stats}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--gib", type=float, default=4.0, help="size of the BLF [GiB] (default 4)")
    ap.add_argument(
        "--keep",
        type=pathlib.Path,
        default=None,
        metavar="PATH",
        help="write the BLF here and keep it (reused if it exists) instead of a temporary folder",
    )
    ap.add_argument("--interval", type=float, default=10.0, help="RSS sampling interval [s] (default 10)")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    from _results import Results  # benchmarks/_results.py: also writes benchmarks/results/replay_memory.json

    result_file = Results("replay_memory", ap)
    args = ap.parse_args()
    tmp = None
    if args.keep is not None:
        path = args.keep
    else:
        tmp = pathlib.Path(tempfile.mkdtemp(prefix="replay-memory-"))
        path = tmp / "big.blf"
    try:
        free = shutil.disk_usage(path.parent).free
        t_write = 0.0
        if not path.exists():
            if free < args.gib * 2**30 * 1.05:
                raise SystemExit(f"error: {path.parent}: {free / 2**30:.1f} GiB free, need {args.gib:.1f} GiB")
            t = time.perf_counter()
            frames = write_fd_blf(path, args.gib * 2**30)
            t_write = time.perf_counter() - t
        else:
            frames = None
        with open("/proc/loadavg") as f:
            load = " ".join(f.read().split()[:3])
        r = replay_sampled(path, args.interval)
        st = r["stats"]
        rss = [s[1] for s in r["samples"]]
        out = {
            "file_gib": round(path.stat().st_size / 2**30, 3),
            "frames": st.get("frames_sent") if frames is None else frames,
            "log_s": st.get("log_time_s"),
            "write_s": round(t_write, 1),
            "replay_wall_s": r["wall_s"],
            "fps": st.get("fps"),
            "frames_sent": st.get("frames_sent"),
            "frames_failed": st.get("frames_failed"),
            # the first sample after a tenth of the run: start-up (imports) is over
            "rss_first_mb": next((s[1] for s in r["samples"] if s[0] >= 0.1 * r["wall_s"]), None),
            "rss_last_mb": rss[-1] if rss else None,
            "rss_max_mb": max(rss) if rss else None,
            "peak_rss_mb": max(s[2] for s in r["samples"]) if r["samples"] else None,
            "rss_samples": r["samples"],
            "rc": r["rc"],
            "load_before": load,
        }
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
    result_file.save(out, args)
    if args.json:
        print(json.dumps(out))
    else:
        print(
            f"bench replay --speed max of a {out['file_gib']:.2f} GiB BLF ({out['frames']:,} CAN FD frames, "
            f"{(out['log_s'] or 0) / 60:.1f} min of log), load {out['load_before']}"
        )
        rows = [
            ("frames sent / failed", f"{out['frames_sent']:,} / {out['frames_failed']}"),
            ("replay wall time [s]", f"{out['replay_wall_s']:.1f}"),
            ("frames/s", f"{out['fps']:,.0f}"),
            (
                "RSS after 10 % / last / max sample [MB]",
                f"{out['rss_first_mb']} / {out['rss_last_mb']} / {out['rss_max_mb']}",
            ),
            ("peak RSS (VmHWM) [MB]", f"{out['peak_rss_mb']}"),
            ("samples", f"{len(out['rss_samples'])} every {args.interval:g} s"),
        ]
        w = max(len(k) for k, _ in rows)
        for k, v in rows:
            print(f"  {k:<{w}}  {v}")
    return 0 if out["rc"] == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
