"""How fast the plant simulates: one drive, a batch of variants, FASTSim 3 beside it, real-time step cost.

Run: ``.venv/bin/python benchmarks/plant_speed.py [--json] [--quick]``

* ``single_rt_factor``: simulated seconds per CPU second for one 30-minute drive at the real-time
  step (10 ms), :func:`bench.plant.offline.simulate_arrays` (pure Python).
* ``batch_vehicle_s_per_cpu_s``: vehicle-seconds simulated per CPU second by
  :func:`bench.plant.batch.simulate_batch` at 10 ms (the faster engine: numpy, core dependencies
  only, or numba if installed); ``batch_numpy_vehicle_s_per_cpu_s`` is the numpy engine's, over
  ``--batch-n`` variants (default 1,000: 220 distinct plants of mass and torque scale, repeated)
  on the first ``--batch-seconds`` of UDDS, median of ``--batch-repeats`` runs, setup included;
  ``batch_numpy_scaling`` the same for each of ``--batch-sizes`` (one run each: how the
  throughput changes with the batch size, cache effects included); and
  (``batch_numpy_vehicle_s_per_cpu_s_dt100ms``) at 0.1 s, the thesis's log rate.
* ``fastsim_vehicle_s_per_cpu_s``: NREL FASTSim 3 (the ``fastsim`` extra) on UDDS with its
  2016 Nissan Leaf at its own 1 s step; its battery energy beside ours on the same trace, our
  C30 Electric drive given the Leaf's road load and mass.
* ``rt_step_us_p99``: the real-time node's step compute time (input drain, plant step, frame
  encoding, send on a virtual bus) over ``--rt-seconds`` on the monotonic clock.

CPU time is ``time.process_time`` (this process only), so other load on the machine changes
the figures less than wall time would; the figures in the README were taken on a shared
2-core VM with other jobs running.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench.plant.batch import simulate_batch  # noqa: E402
from bench.plant.offline import simulate_arrays  # noqa: E402
from bench.plant.params import load_plant  # noqa: E402

# 2016 Nissan Leaf 30 kWh of FASTSim's resources (anchors.md): road load for our plant on the same trace
LEAF = {"mass_kg": 1636.0, "cd": 0.315, "area_m2": 2.755, "crr": 0.008, "aux_w": 250.0, "wheel_radius_m": 0.336}


def cycle(name: str) -> tuple[np.ndarray, np.ndarray]:
    """(time [s], speed [m/s]) of a FASTSim drive cycle; falls back to a synthetic one without FASTSim."""
    try:
        import fastsim as fsim

        d = fsim.Cycle.from_resource(f"{name}.csv").to_dict()
        return np.asarray(d["time_seconds"], float), np.asarray(d["speed_meters_per_second"], float)
    except Exception:  # noqa: BLE001 - benchmark runs without the optional extra
        t = np.arange(0, 1370.0)
        return t, np.clip(12 * np.sin(t / 60.0) ** 2 + 3 * np.sin(t / 7.0), 0, None)


def leaf_f_ext(v: np.ndarray) -> np.ndarray:
    f = LEAF["crr"] * LEAF["mass_kg"] * 9.81 + 0.5 * 1.2 * LEAF["cd"] * LEAF["area_m2"] * v * v
    return np.where(v > 0.05, f, 0.0)


def on_grid(t, v, dt=0.1):
    tg = np.arange(t[0], t[-1] + 1e-9, dt)
    return tg - tg[0], np.interp(tg, t, v)


def drive_30min() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    tu, vu = cycle("udds")
    th, vh = cycle("hwfet")
    t = np.concatenate([tu, th + tu[-1] + 1.0])
    v = np.concatenate([vu, vh])
    t, v = on_grid(t, v)
    keep = t <= 1800.0
    return t[keep], v[keep], leaf_f_ext(v[keep])


def bench_single(repeats: int) -> dict:
    p = load_plant("c30_electric")
    t, v, f = drive_30min()
    cpu = []
    for _ in range(repeats):
        c0 = time.process_time()
        r = simulate_arrays(p, t, v, f, 0.7, dt_s=0.01)
        cpu.append(time.process_time() - c0)
    c = statistics.median(cpu)
    out = {
        "single_rt_factor": r.duration_s / c,
        "single_cpu_s": c,
        "single_steps": r.n_steps,
        "single_duration_s": r.duration_s,
        "single_us_per_step": c / r.n_steps * 1e6,
        "single_balance_err_pct": r.balance_error_pct,
        "single_speed_rms_kmh": r.speed_rms_kmh,
    }
    from bench.plant import accel

    if accel.available():
        simulate_arrays(p, t[:100], v[:100], f[:100], engine="numba")  # compile once, outside the timing
        cpu = []
        for _ in range(repeats):
            c0 = time.process_time()
            rn = simulate_arrays(p, t, v, f, 0.7, dt_s=0.01, engine="numba")
            cpu.append(time.process_time() - c0)
        out["single_rt_factor_numba"] = rn.duration_s / statistics.median(cpu)
        out["single_numba_same_soc"] = abs(rn.soc_final - r.soc_final) < 1e-9
    return out


def bench_batch(n_variants: int, seconds: float, dt_s: float, engine: str = "numpy", repeats: int = 1) -> dict:
    p = load_plant("c30_electric")
    tu, vu = cycle("udds")
    t, v = on_grid(tu, vu)
    keep = t <= seconds
    t, v = t[keep], v[keep]
    variants = [
        p.with_overrides({"chassis.mass_extra_kg": float(k % 20) * 15.0, "motor.torque_scale": 0.8 + 0.02 * (k % 11)})
        for k in range(min(n_variants, 220))
    ]
    variants = (variants * (n_variants // len(variants) + 1))[:n_variants]
    cpu = []
    for _ in range(repeats):
        c0 = time.process_time()
        b = simulate_batch(variants, t, v, leaf_f_ext(v), 0.7, dt_s=dt_s, engine=engine)
        cpu.append(time.process_time() - c0)
    c = statistics.median(cpu)
    dur = b.n_steps * dt_s
    return {
        "vehicle_s_per_cpu_s": n_variants * dur / c,
        "cpu_s": c,
        "n_variants": n_variants,
        "drive_s": dur,
        "balance_err_pct_max": float(b.balance_error_pct.max()),
    }


def bench_fastsim(repeats: int) -> dict:
    try:
        import fastsim as fsim
    except ImportError:
        return {
            "fastsim_vehicle_s_per_cpu_s": None,
            "fastsim_note": "fastsim not installed (pip install 'xev-bench[fastsim]')",
        }
    veh = fsim.Vehicle.from_resource("2016 Nissan Leaf 30 kWh thrml.yaml")
    veh.set_save_interval(1)
    cyc = fsim.Cycle.from_resource("udds.csv")
    cpu = []
    for _ in range(repeats):
        c0 = time.process_time()
        sd = fsim.SimDrive(veh, cyc)
        sd.run()
        cpu.append(time.process_time() - c0)
    c = statistics.median(cpu)
    d = sd.to_dict()
    res = d["veh"]["pt_type"]["BEV"]["res"]["history"]
    e_chem = float(res["energy_out_chemical_joules"][-1])
    e_elec = float(res["energy_out_electrical_joules"][-1])
    dist = float(d["veh"]["history"]["dist_meters"][-1])
    dur = float(np.asarray(d["cyc"]["time_seconds"])[-1])
    # ours on the same trace: the C30 Electric drive under the Leaf's road load, mass and auxiliaries
    p = load_plant(
        "c30_electric",
        {
            "chassis.mass_curb_kg": LEAF["mass_kg"],
            "chassis.mass_driver_kg": 0.0,
            "chassis.wheel_radius_m": LEAF["wheel_radius_m"],
        },
    )
    tu, vu = cycle("udds")
    t, v = on_grid(tu, vu)
    c0 = time.process_time()
    r = simulate_arrays(p, t, v, leaf_f_ext(v), LEAF["aux_w"] / 360.0, dt_s=0.01, soc_initial=0.8)
    ours_cpu = time.process_time() - c0
    return {
        "fastsim_vehicle_s_per_cpu_s": dur / c,
        "fastsim_cpu_s": c,
        "fastsim_udds_s": dur,
        "fastsim_udds_km": dist / 1000,
        "fastsim_batt_chem_kwh": e_chem / 3.6e6,
        "fastsim_batt_elec_kwh": e_elec / 3.6e6,
        "fastsim_wh_per_km": e_chem / 3600 / (dist / 1000),
        "ours_udds_km": r.dist_m / 1000,
        "ours_batt_chem_kwh": r.energies_j["batt_chem_j"] / 3.6e6,
        "ours_batt_terminal_kwh": r.energies_j["batt_terminal_j"] / 3.6e6,
        "ours_wh_per_km": r.energies_j["batt_chem_j"] / 3600 / (r.dist_m / 1000),
        "ours_udds_rt_factor": r.duration_s / ours_cpu,
        "ours_udds_speed_rms_kmh": r.speed_rms_kmh,
    }


def bench_rt(seconds: float) -> dict:
    import can

    from bench.bus.node import TxGuard
    from bench.codec.frames import BenchCodec
    from bench.core.clock import MonotonicClock
    from bench.core.stats import Histogram
    from bench.hil.plant_node import PlantNode

    ch = f"plant_speed_{time.monotonic_ns()}"
    bus = can.Bus(interface="virtual", channel=ch)
    feed = can.Bus(interface="virtual", channel=ch)
    sink = can.Bus(interface="virtual", channel=ch)  # keeps the node's frames flowing somewhere
    stop = threading.Event()
    codec = BenchCodec()

    def feeder():
        clock = MonotonicClock()
        t0 = clock.now()
        k = 0
        while not stop.is_set():
            vk = 50.0 + 30.0 * np.sin(k * 0.01 / 20.0)
            feed.send(
                codec.encode(
                    "BENCH_FEXT", {"FExt": 350.0, "TExt": 107.0, "VehSpdRef": vk, "FExtValid": 1, "StaleMask": 0}
                )
            )
            if k % 10 == 0:
                feed.send(
                    codec.encode(
                        "BENCH_AUX",
                        {
                            "IAux": 8.0,
                            "SocLogged": 80.0,
                            "BattVoltLogged": 360.0,
                            "BattCurrLogged": 40.0,
                            "AuxValid": 1,
                        },
                    )
                )
            k += 1
            clock.sleep_until(t0 + k * 0.01)
            while sink.recv(timeout=0) is not None:
                pass

    th = threading.Thread(target=feeder, daemon=True)
    th.start()
    try:
        node = PlantNode(load_plant("c30_electric"), None, MonotonicClock(), dt_s=0.01)
        node.tx = TxGuard(bus, node.ids(), name="plant")
        # beside the node's own (wall-clock) compute time: the CPU time of the step itself,
        # which other jobs on the machine cannot inflate by preempting the thread
        cpu = Histogram()
        step = node.step

        def timed(now, deadline=None):
            c0 = time.thread_time()
            step(now, deadline)
            cpu.add_s(time.thread_time() - c0)

        node.step = timed
        s = node.run(bus, max_steps=int(seconds / 0.01))
    finally:
        stop.set()
        th.join(2)
        for b in (bus, feed, sink):
            b.shutdown()
    return {
        "rt_step_us_p99": s["compute_us_p99"],
        "rt_step_us_p50": s["compute_us_p50"],
        "rt_step_us_max": s["compute_us_max"],
        "rt_lateness_us_p99": s["lateness_us_p99"],
        "rt_late_steps": s["late_steps"],
        "rt_steps": s["steps"],
        "rt_deadline_misses": s["deadline_misses"],
        "rt_step_cpu_us_p50": cpu.percentile_us(50),
        "rt_step_cpu_us_p99": cpu.percentile_us(99),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--quick", action="store_true", help="shorter runs (smoke test)")
    ap.add_argument("--batch-n", type=int, default=1000, help="variants in the batch (default 1000)")
    ap.add_argument(
        "--batch-seconds", type=float, default=120.0, help="drive length of the batch run [s] (default 120)"
    )
    ap.add_argument("--batch-repeats", type=int, default=3, help="runs of the numpy batch, median taken (default 3)")
    ap.add_argument(
        "--batch-sizes",
        default="1000,5000,10000",
        help="comma-separated batch sizes for the numpy scaling table ('' to skip; default 1000,5000,10000)",
    )
    ap.add_argument("--rt-seconds", type=float, default=20.0, help="real-time node run [s] (default 20)")
    from _results import (  # benchmarks/_results.py: also writes benchmarks/results/plant_speed.json
        Results,
        machine_line,
    )

    result_file = Results("plant_speed", ap)
    a = ap.parse_args()
    if a.quick:
        a.batch_n, a.batch_seconds, a.rt_seconds, a.batch_repeats, a.batch_sizes = 50, 20.0, 2.0, 1, "50,100"
    try:
        sizes = [int(x) for x in a.batch_sizes.split(",") if x.strip()]
    except ValueError:
        ap.error(f"--batch-sizes: expected comma-separated integers, got {a.batch_sizes!r}")
    if a.batch_n < 1 or any(n < 1 for n in sizes) or a.batch_repeats < 1:
        ap.error("--batch-n, --batch-sizes and --batch-repeats must be positive")
    out: dict = {}
    out.update(bench_single(1 if a.quick else 3))
    from bench.plant import accel

    b = bench_batch(a.batch_n, a.batch_seconds, 0.01, repeats=a.batch_repeats)
    out["batch_numpy_vehicle_s_per_cpu_s"] = b["vehicle_s_per_cpu_s"]
    out.update({f"batch_numpy_{k}": v for k, v in b.items() if k != "vehicle_s_per_cpu_s"})
    out["batch_numpy_scaling"] = {str(n): bench_batch(n, a.batch_seconds, 0.01)["vehicle_s_per_cpu_s"] for n in sizes}
    b2 = bench_batch(a.batch_n, a.batch_seconds * 5, 0.1)
    out["batch_numpy_vehicle_s_per_cpu_s_dt100ms"] = b2["vehicle_s_per_cpu_s"]
    out["batch_engine"] = "numpy"
    out["batch_vehicle_s_per_cpu_s"] = b["vehicle_s_per_cpu_s"]
    if accel.available():
        bn = bench_batch(a.batch_n, 60.0 if a.quick else 1369.0, 0.01, engine="numba")  # numba: the whole UDDS
        out["batch_numba_vehicle_s_per_cpu_s"] = bn["vehicle_s_per_cpu_s"]
        out["batch_numba_balance_err_pct_max"] = bn["balance_err_pct_max"]
        if bn["vehicle_s_per_cpu_s"] > b["vehicle_s_per_cpu_s"]:
            out["batch_engine"] = "numba"
            out["batch_vehicle_s_per_cpu_s"] = bn["vehicle_s_per_cpu_s"]
    out.update(bench_fastsim(3 if a.quick else 10))
    out.update(bench_rt(a.rt_seconds))
    out["machine"] = machine_line()
    if out.get("fastsim_vehicle_s_per_cpu_s"):
        out["batch_numpy_over_fastsim"] = out["batch_numpy_vehicle_s_per_cpu_s"] / out["fastsim_vehicle_s_per_cpu_s"]
    out["load_average"] = list(os.getloadavg())
    result_file.save(out, a)
    if a.json:
        print(json.dumps(out, indent=2))
        return 0
    rows = [
        (
            "one 30-min drive at 10 ms (pure Python)",
            f"{out['single_rt_factor']:,.0f}x real time ({out['single_us_per_step']:.2f} us/step)",
        )
    ]
    if "single_rt_factor_numba" in out:
        rows.append(
            ("one 30-min drive at 10 ms (numba, 'fast' extra)", f"{out['single_rt_factor_numba']:,.0f}x real time")
        )
    rows += [
        (
            f"batch of {a.batch_n} variants at 10 ms (numpy)",
            f"{out['batch_numpy_vehicle_s_per_cpu_s']:,.0f} vehicle-s per CPU-s",
        ),
        (
            f"batch of {a.batch_n} variants at 0.1 s (numpy)",
            f"{out['batch_numpy_vehicle_s_per_cpu_s_dt100ms']:,.0f} vehicle-s per CPU-s",
        ),
    ]
    rows += [
        (f"batch of {n} variants at 10 ms (numpy, one run)", f"{x:,.0f} vehicle-s per CPU-s")
        for n, x in out["batch_numpy_scaling"].items()
    ]
    if "batch_numba_vehicle_s_per_cpu_s" in out:
        rows.append(
            (
                f"batch of {a.batch_n} variants at 10 ms (numba)",
                f"{out['batch_numba_vehicle_s_per_cpu_s']:,.0f} vehicle-s per CPU-s",
            )
        )
    if out.get("fastsim_vehicle_s_per_cpu_s"):
        rows += [
            (
                "FASTSim 3.1 UDDS, 2016 Leaf, 1 s step (Rust)",
                f"{out['fastsim_vehicle_s_per_cpu_s']:,.0f} vehicle-s per CPU-s",
            ),
            (
                "UDDS battery energy: FASTSim Leaf",
                f"{out['fastsim_batt_chem_kwh']:.3f} kWh ({out['fastsim_wh_per_km']:.0f} Wh/km)",
            ),
            (
                "UDDS battery energy: ours, C30 drive, Leaf load",
                f"{out['ours_batt_chem_kwh']:.3f} kWh ({out['ours_wh_per_km']:.0f} Wh/km)",
            ),
        ]
    rows.append(
        (
            "real-time node step compute p50 / p99 / max",
            f"{out['rt_step_us_p50']:.0f} / {out['rt_step_us_p99']:.0f} / {out['rt_step_us_max']:.0f} us (budget 1000 us = 10 % of 10 ms)",
        )
    )
    rows.append(
        (
            "real-time step CPU time (thread) p50 / p99",
            f"{out['rt_step_cpu_us_p50']:.0f} / {out['rt_step_cpu_us_p99']:.0f} us",
        )
    )
    rows.append(
        (
            "real-time lateness p99, late steps",
            f"{out['rt_lateness_us_p99']:.0f} us, {out['rt_late_steps']} of {out['rt_steps']}",
        )
    )
    if "batch_numpy_over_fastsim" in out:
        rows.append((f"numpy batch ({a.batch_n} at 10 ms) / FASTSim", f"{out['batch_numpy_over_fastsim']:.2f}x"))
    w = max(len(r[0]) for r in rows)
    la = out["load_average"]
    print(
        f"plant speed ({out['machine']}; load average {la[0]:.2f} {la[1]:.2f} {la[2]:.2f}; figures vary with other load)"
    )
    for k, v in rows:
        print(f"  {k:<{w}}  {v}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
