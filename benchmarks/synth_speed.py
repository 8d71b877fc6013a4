"""How fast ``bench synth`` makes a drive: truth model, frame building, BLF writing.

Runs the C30 Electric and C30 Diesel truth models over the first 5 km of the
Torslanda–Särö route (direction S), builds their CAN frames and writes them to a BLF
in a temporary directory. CPU time (``time.process_time``), best of ``--repeat``.

    python benchmarks/synth_speed.py [--km 5] [--repeat 2] [--json]

``--json`` prints one object with, per vehicle: ``sim_s`` (simulated seconds),
``model_cpu_s``, ``realtime_factor`` (simulated s per CPU s of the truth model),
``us_per_step`` (5 ms steps), ``frames``, ``frames_cpu_s`` (sampling, arbitration,
packing), ``blf_cpu_s``, ``blf_frames_per_s``, ``blf_bytes_per_frame``, ``energy_residual_rel``.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time

import cantools
import numpy as np

from bench.synth.canwriter import build_frames, write_blf
from bench.synth.diesel import DieselTruth
from bench.synth.drive import DBC_DIR, _diesel_sampler, _electric_sampler
from bench.synth.driver import HumanDriver
from bench.synth.electric import ElectricTruth
from bench.synth.route import get_route
from bench.synth.weather import draw_weather


def one(vehicle: str, km: float) -> dict:
    route = get_route("torslanda-saro", "S").truncated(km * 1000)
    weather = draw_weather(np.random.default_rng(1))
    car = (
        ElectricTruth(route, weather, np.random.default_rng(2), soc0=0.9)
        if vehicle == "electric"
        else DieselTruth(route, weather, np.random.default_rng(2))
    )
    driver = HumanDriver(route, np.random.default_rng(3), car.body.mass_kg, car.feel, dt_s=2 * car.dt)
    c0 = time.process_time()
    h = car.run(driver)
    c1 = time.process_time()
    db = cantools.database.load_file(str(DBC_DIR / f"c30_{vehicle}.dbc"), strict=True)
    rng = np.random.default_rng(4)
    sampler = (
        _electric_sampler(h, rng, car.body.r_wheel_m)
        if vehicle == "electric"
        else _diesel_sampler(h, rng, car.body.r_wheel_m, weather.temp_c)
    )
    ts, ids, data, lengths = build_frames(db, rng, float(h["t"][-1]), sampler)
    c2 = time.process_time()
    with tempfile.TemporaryDirectory() as d:
        p = os.path.join(d, "x.blf")
        n = write_blf(p, 1.365e9, ts, ids, data, lengths)
        c3 = time.process_time()
        size = os.path.getsize(p)
    sim_s = float(h["t"][-1])
    return {
        "sim_s": round(sim_s, 1),
        "model_cpu_s": round(c1 - c0, 3),
        "realtime_factor": round(sim_s / (c1 - c0), 1),
        "us_per_step": round((c1 - c0) / (sim_s / car.dt) * 1e6, 1),
        "frames": n,
        "frames_cpu_s": round(c2 - c1, 3),
        "blf_cpu_s": round(c3 - c2, 3),
        "blf_frames_per_s": round(n / (c3 - c2)),
        "blf_bytes_per_frame": round(size / n, 2),
        "energy_residual_rel": car.balance()["residual_rel"],
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--km", type=float, default=5.0)
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--json", action="store_true")
    from _results import (  # benchmarks/_results.py: also writes benchmarks/results/synth_speed.json
        Results,
        machine_line,
    )

    result_file = Results("synth_speed", ap)
    a = ap.parse_args()
    res = {}
    for v in ("electric", "diesel"):
        runs = [one(v, a.km) for _ in range(max(1, a.repeat))]
        res[v] = min(runs, key=lambda r: r["model_cpu_s"] + r["frames_cpu_s"] + r["blf_cpu_s"])
    result_file.save(res, a)
    if a.json:
        print(json.dumps(res))
        return
    print(f"bench synth speed, first {a.km:g} km of torslanda-saro S (CPU time, best of {a.repeat}; {machine_line()})")
    keys = list(res["electric"])
    print(f"{'':24s}{'electric':>14s}{'diesel':>14s}")
    for k in keys:
        print(f"{k:24s}{res['electric'][k]!s:>14s}{res['diesel'][k]!s:>14s}")


if __name__ == "__main__":
    main()
