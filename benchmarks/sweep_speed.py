"""Sweep throughput: drive-hours simulated per wall minute with 1 and 2 local workers (and Dask).

Runs ``bench sweep``'s engine (:func:`bench.orchestrate.sweep.run_sweep`, the real offline simulation)
over a grid of the committed recordings × plants × ``--set`` values, from an empty table,
once per worker count, and reports drive-hours per wall minute. The wall time includes
everything a user waits for: starting the worker processes, loading profiles and plants in
each worker, estimating F_ext, simulating and writing the table.

    .venv/bin/python benchmarks/sweep_speed.py            # human table
    .venv/bin/python benchmarks/sweep_speed.py --json     # one JSON object
    .venv/bin/python benchmarks/sweep_speed.py --dask     # also a 2-worker Dask LocalCluster

JSON keys: ``drive_h_per_wall_min_1_worker``, ``drive_h_per_wall_min_2_workers``,
``drive_h_per_wall_min_dask_2_workers`` (null without --dask), ``speedup_2_workers``,
``drive_h_per_cpu_min`` (1 worker, by the workers' CPU time: what a core does when not
shared), ``combinations``, ``drive_h_per_sweep``, ``wall_s``, ``cpu_s`` and ``failed`` (by
run), ``cpus``, ``load_avg``, ``machine``.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import platform
import sys
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from bench.orchestrate import sweep  # noqa: E402

MACHINE = "shared 2-core x86_64 VM (CPU contended by other work), Python " + platform.python_version()


def drive_hours(rows: list[dict]) -> float:
    """Sum of the drives' durations [h] over the ok rows."""
    total_s = 0.0
    for r in rows:
        if r.get("status") != "ok":
            continue
        d = sweep.drive_duration_s(r)
        if d is None:
            d = _log_duration_s(r["recording"])
        total_s += d
    return total_s / 3600.0


_DUR: dict[str, float] = {}


def _log_duration_s(path: str) -> float:
    if path not in _DUR:
        from bench.recording.reader import read_log

        first = last = None
        for m in read_log(path):
            first = m.timestamp if first is None else first
            last = m.timestamp
        _DUR[path] = (last - first) if first is not None else 0.0
    return _DUR[path]


def run_once(
    combos, workers: int | None, scheduler: str | None = None, prepared=None
) -> tuple[float, float, int, float]:
    """One sweep from an empty table; (wall s, drive h, failed, workers' CPU s)."""
    with tempfile.TemporaryDirectory() as d:
        out = pathlib.Path(d) / "bench.parquet"
        t0 = time.perf_counter()
        report = sweep.run_sweep(
            combos,
            out,
            workers=workers,
            scheduler=scheduler,
            progress=False,
            flush_every=max(10, len(combos) // 10),
            prepared=prepared,
        )
        wall = time.perf_counter() - t0
        rows = sweep.ResultTable(out).read()
    for r in report.error_rows[:3]:
        print(f"warning: failed: {r['recording']} × {r['plant']}: {r['error']}", file=sys.stderr)
    cpu = sum(float(r["cpu_s"]) for r in rows if r.get("cpu_s") is not None)
    return wall, drive_hours(rows), report.errors, cpu


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--recordings", nargs="+", default=None, help="recordings (default: recordings/*.blf)")
    ap.add_argument(
        "--vehicle",
        action="append",
        default=None,
        help="as bench sweep --vehicle (default: N?/S? diesel logs → dbc/c30_diesel.yaml, others → dbc/c30_electric.yaml)",
    )
    ap.add_argument("--plant", nargs="+", default=None, help="plants (default: plants/c30_electric.yaml)")
    ap.add_argument(
        "--set",
        dest="sets",
        action="append",
        default=None,
        help="as bench sweep --set (default: motor.torque_scale=0.9,1.0)",
    )
    ap.add_argument("--dask", action="store_true", help="also run on a 2-worker Dask LocalCluster (127.0.0.1)")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    from _results import Results  # benchmarks/_results.py: also writes benchmarks/results/sweep_speed.json

    result_file = Results("sweep_speed", ap, argv)
    args = ap.parse_args(argv)

    recs = args.recordings or sorted(str(p) for p in (ROOT / "recordings").glob("*.blf"))
    vehicles = args.vehicle or [
        f"N?.blf={ROOT / 'dbc/c30_diesel.yaml'}",
        f"S?.blf={ROOT / 'dbc/c30_diesel.yaml'}",
        str(ROOT / "dbc/c30_electric.yaml"),
    ]
    plants = args.plant or [str(ROOT / "plants/c30_electric.yaml")]
    sets = sweep.parse_sets(args.sets if args.sets is not None else ["motor.torque_scale=0.9,1.0"])
    if not recs:
        print("error: no recordings (recordings/*.blf)", file=sys.stderr)
        return 2
    combos = sweep.build_grid(recs, vehicles, plants, sets)
    sweep.warm_up_local()
    prepared = sweep.prepare_inputs(combos)  # as bench sweep does (outside the timed runs)

    runs: dict[str, tuple[float, float, int, float]] = {}
    for w in (1, 2):
        runs[f"{w} worker{'s' if w > 1 else ''}"] = run_once(combos, w, prepared=prepared)
    if args.dask:
        from dask.distributed import LocalCluster

        with LocalCluster(
            n_workers=2,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            scheduler_port=0,
            dashboard_address="127.0.0.1:0",
        ) as cluster:
            runs["dask, 2 workers"] = run_once(combos, None, cluster.scheduler_address, prepared)

    def rate(name: str) -> float | None:
        if name not in runs:
            return None
        wall, dh, _, _ = runs[name]
        return dh / (wall / 60.0) if wall > 0 else None

    r1, r2 = rate("1 worker"), rate("2 workers")
    out = {
        "drive_h_per_wall_min_1_worker": r1,
        "drive_h_per_wall_min_2_workers": r2,
        "drive_h_per_wall_min_dask_2_workers": rate("dask, 2 workers"),
        "speedup_2_workers": (r2 / r1) if r1 and r2 else None,
        "drive_h_per_cpu_min": runs["1 worker"][1] / (runs["1 worker"][3] / 60.0) if runs["1 worker"][3] else None,
        "combinations": len(combos),
        "drive_h_per_sweep": runs["1 worker"][1],
        "wall_s": {k: v[0] for k, v in runs.items()},
        "failed": {k: v[2] for k, v in runs.items()},
        "cpu_s": {k: v[3] for k, v in runs.items()},
        "cpus": os.cpu_count(),
        "load_avg": os.getloadavg()[0] if hasattr(os, "getloadavg") else None,
        "machine": MACHINE,
    }
    result_file.save(out, args)
    if args.json:
        print(json.dumps(out))
        return 0
    print(
        f"sweep: {len(recs)} recordings × {len(plants)} plants × "
        f"{' × '.join(str(len(v)) for _, v in sets) or '1'} override values = {len(combos)} combinations, "
        f"{out['drive_h_per_sweep']:.2f} drive-hours per sweep"
    )
    print(f"{'run':<18}{'wall [s]':>10}{'drive-h':>10}{'drive-h / wall min':>21}{'worker CPU [s]':>16}{'failed':>8}")
    for name, (wall, dh, failed, cpu) in runs.items():
        print(f"{name:<18}{wall:>10.1f}{dh:>10.2f}{dh / (wall / 60.0):>21.2f}{cpu:>16.1f}{failed:>8}")
    if out["speedup_2_workers"]:
        print(f"2 workers vs 1: ×{out['speedup_2_workers']:.2f}")
    if out["drive_h_per_cpu_min"]:
        print(
            f"per CPU minute of the workers (independent of other load): {out['drive_h_per_cpu_min']:.2f} drive-hours"
        )
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"machine: {MACHINE}; {os.cpu_count()} CPUs; load average at the end {load:.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
