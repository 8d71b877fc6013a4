"""ECU faults in real time: time to detection and to the safe state, transmit discipline, recovery.

For every fault kind (:data:`bench.ecu.faults.KINDS`) and each emulated ECU (BMS, inverter)
one trial runs, in real time (:class:`bench.core.clock.MonotonicClock`) on python-can virtual buses:

* the bench node (its own thread, 10 ms :class:`~bench.bus.node.PeriodicRunner`): the C30 Electric
  plant (:class:`bench.hil.hil_plant.HilPlant`: the BMS's limits replace the plant's tables, and
  the inverter's actual torque and DC current replace its motor and inverter model) with :class:`bench.hil.adapters.HilNode` supervising both ECUs and sending ``BMS_PackMeas``,
  ``INV_TrqReq``, ``INV_RigState`` and ``BENCH_STATUS_SESSION`` through its allow-list guard;
* a BMS and an inverter emulator (:mod:`bench.ecu`, a thread each, 10 ms steps); one of them
  gets the fault ``--fault-at`` s after its start for ``--fault-for`` s;
* an independent listener (a ``can.Notifier`` thread) that stamps every frame the bench sends.

The two directions run on two virtual channels (bench → ECUs, ECUs → bench) so the listener on
the first sees exactly what the bench transmitted. Figures, from the fault's onset:
``detect_ms`` (the supervisor entered SAFE), ``safe_ms`` (the listener has seen both a zero,
disabled torque request and a status frame with NodeState SAFE), ``recovered`` (the listener
saw NodeState RUN again after the fault ended, and enabled torque requests),
``frames_outside_allowlist`` (bench frames with an id outside its allow-list, from the
listener; must be 0). Each trial also tries to send a foreign id through the guard and
straight on the bus (``tx_refused`` counts the refusals; none may reach the listener).
A fault the supervisor reports *before* the onset is a false alarm for this figure (on a
loaded machine an emulator thread can be starved, and then its ECU really is silent on the
bus for a while); such a trial is repeated (``--attempts``), and ``false_alarms`` counts them
(``false_alarm_events`` says what they were).

    python benchmarks/hil_faults.py [--json] [--kinds silence,babble] [--ecus bms]

``--json``: one object, a key per fault kind holding ``detect_ms``, ``safe_ms`` (worst over the
ECUs), ``recovered`` (all ECUs) and ``by_ecu``; plus ``frames_outside_allowlist``.
Figures depend on the machine's scheduling (a shared 2-core VM here): read them as soft real time.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys
import threading
import time
import uuid

import can

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from bench.bus.node import PeriodicRunner, RxQueue, TxGuard, TxRefused  # noqa: E402
from bench.bus.spec import open_bus  # noqa: E402
from bench.bus.txsafety import TxSafety, make_tx_guard  # noqa: E402
from bench.codec.protected import ProtectedDatabase  # noqa: E402
from bench.core.clock import MonotonicClock  # noqa: E402
from bench.ecu.bms import BmsEmulator  # noqa: E402
from bench.ecu.faults import KINDS, FaultSpec  # noqa: E402
from bench.ecu.inverter import InverterEmulator  # noqa: E402
from bench.hil.adapters import ExternalBms, ExternalInverter, HilNode  # noqa: E402
from bench.hil.hil_plant import HilPlant  # noqa: E402
from bench.hil.session import DEFAULT_DBC  # noqa: E402
from bench.hil.supervise import RUN, SAFE, EventLog  # noqa: E402
from bench.plant.model import Plant  # noqa: E402
from bench.plant.params import load_plant  # noqa: E402

STEP_S = 0.01
V_REF_MPS, F_EXT_N = 15.0, 300.0  # a steady 54 km/h cruise against 300 N


class Stamper(can.Listener):
    """Records (perf_counter time, frame) of everything received; only appends."""

    def __init__(self) -> None:
        self.frames: list[tuple[float, can.Message]] = []

    def on_message_received(self, msg: can.Message) -> None:
        self.frames.append((time.perf_counter(), msg))


def trial(ecu: str, kind: str, dbs: dict, params, *, fault_at_s: float, fault_for_s: float, recover_s: float) -> dict:
    """One fault on one ECU in real time; returns its figures."""
    a, b = f"hil-tx-{uuid.uuid4().hex[:8]}", f"hil-rx-{uuid.uuid4().hex[:8]}"
    buses = []

    def bus(ch):
        x = open_bus(f"virtual:{ch}")
        buses.append(x)
        return x

    clock = MonotonicClock()
    stop = threading.Event()
    notifiers = []
    try:
        bench_tx, bench_rx, listen = bus(a), bus(b), bus(a)
        log = EventLog()
        node = HilNode(
            [ExternalBms(dbs["bms"]), ExternalInverter(dbs["inverter"])],
            dbs["bench"],
            None,
            recover_s=recover_s,
            log=log,
        )
        guard = make_tx_guard(bench_tx, f"virtual:{a}", node.tx_ids, TxSafety(listen_before_tx_s=1.0), name="bench")
        node.tx = guard
        stamper = Stamper()
        notifiers.append(can.Notifier(listen, [stamper], timeout=0.05))
        emus = {}
        for name, cls, node_name in (("bms", BmsEmulator, "BMS"), ("inverter", InverterEmulator, "INV")):
            db = dbs[name]
            etx, erx = bus(b), bus(a)
            faults = [FaultSpec(kind, at_s=fault_at_s, for_s=fault_for_s)] if name == ecu else []
            emu = cls(
                db, TxGuard(etx, [pm.frame_id for pm in db.sent_by(node_name)], name=name), faults=faults, step_s=STEP_S
            )
            emus[name] = (emu, erx)
        rxq = RxQueue()
        notifiers.append(can.Notifier(bench_rx, [rxq], timeout=0.05))
        hp = HilPlant(Plant(params), external_motor=True)
        runner = PeriodicRunner(STEP_S, clock)
        faulty = emus[ecu][0]
        transitions: list[float] = []  # when the session entered SAFE [perf_counter s]

        prev = [node.supervisor.state]
        trace: list[
            tuple[float, float, float, bool, bool]
        ] = []  # (time, v_mps, plant torque, safe, torque from the inverter)

        def bench_step(t: float) -> None:
            hin = node.step(t, rxq.drain(), hp.signals(), late_s=clock.now() - t)
            ps = hp.step(STEP_S, V_REF_MPS, F_EXT_N, 0.0, hin)
            trace.append((clock.now(), ps.v_mps, ps.t_motor_nm, hin.safe, hin.motor is not None and not hin.safe))
            node.deadline_misses = runner.stats.missed_deadlines
            state = node.supervisor.state
            if state == SAFE and prev[0] != SAFE:
                transitions.append(clock.now())
            prev[0] = state

        threads = [threading.Thread(target=runner.run, args=(bench_step, stop), daemon=True)]
        for emu, erx in emus.values():
            threads.append(threading.Thread(target=emu.run, args=(erx, MonotonicClock(), stop), daemon=True))
        for th in threads:
            th.start()
        end_s = fault_at_s + fault_for_s + recover_s + 1.0
        time.sleep(end_s)
        # the bench tries to send what it does not own: refused in code, never on the bus
        refused = 0
        foreign = dbs["bms"]["BMS_Status"].encode({"SOC": 50.0}, 0)
        for send in (guard.send, bench_tx.send):
            try:
                send(foreign)
            except TxRefused:
                refused += 1
        stop.set()
        for th in threads:
            th.join(2.0)
        time.sleep(0.05)
    finally:
        for n in notifiers:
            n.stop()
        for x in buses:
            x.shutdown()

    onset = faulty.t0 + fault_at_s
    fault_end = onset + fault_for_s
    req_pm, st_pm = dbs["inverter"]["INV_TrqReq"], dbs["bench"]["BENCH_STATUS_SESSION"]
    allowed = node.tx_ids
    outside = sum(1 for _t, m in stamper.frames if m.arbitration_id not in allowed)
    outside += sum(1 for _t, m in stamper.frames if m.arbitration_id == foreign.arbitration_id)
    t_req0 = t_st_safe = None
    run_before = False
    last_safe = None  # the last status frame the listener saw in SAFE
    statuses = []
    for t, m in stamper.frames:
        if m.arbitration_id == req_pm.frame_id:
            v = req_pm.check(m.data).values
            if v is not None and t >= onset and t_req0 is None and v["TorqueReq"] == 0 and v["Enable"] == 0:
                t_req0 = t
        elif m.arbitration_id == st_pm.frame_id:
            v = st_pm.check(m.data).values
            if v is None:
                continue
            statuses.append((t, v["NodeState"]))
            if t < onset and v["NodeState"] == RUN:
                run_before = True
            if t >= onset and t_st_safe is None and v["NodeState"] == SAFE and int(v["FaultFlags"]):
                t_st_safe = t
            if v["NodeState"] == SAFE:
                last_safe = t
    # recovered: RUN after the last SAFE (after the fault ended), and enabled torque requests after that
    t_run = next((t for t, st in statuses if last_safe is not None and t > last_safe and st == RUN), None)
    if t_run is not None and t_run < fault_end:
        t_run = None
    t_enabled = None
    if t_run is not None:
        for t, m in stamper.frames:
            if t > t_run and m.arbitration_id == req_pm.frame_id:
                v = req_pm.check(m.data).values
                if v is not None and v["Enable"] == 1:
                    t_enabled = t
                    break
    detect = next((x for x in transitions if x >= onset), None)
    # a fault before the onset is a false alarm (a thread starved on a loaded machine): the trial
    # does not measure the injected fault, and is repeated
    spurious = [e for e in log.of_kind("FAULT") if e.t < onset - 1e-9]
    safe = max(t_req0, t_st_safe) if t_req0 is not None and t_st_safe is not None else None
    st = runner.stats
    before = [x for x in trace if x[0] < onset]
    return {
        "detect_ms": None if detect is None else round((detect - onset) * 1e3, 1),
        "safe_ms": None if safe is None else round((safe - onset) * 1e3, 1),
        "recovered": bool(run_before and t_run is not None and t_enabled is not None),
        "recover_ms_after_fault_end": None if t_run is None else round((t_run - fault_end) * 1e3, 1),
        "fault_flags": next((e.text.split(":")[0] for e in log.of_kind("FAULT")), None),
        "frames_outside_allowlist": outside,
        "bench_frames": len(stamper.frames),
        # the plant runs on the inverter's torque (external motor path): the speed it reached from rest
        # by the onset (reference 15 m/s), and its torque while safe (must be 0)
        "plant_speed_at_onset_mps": None if not before else round(before[-1][1], 2),
        "steps_on_inverter_torque": sum(1 for x in trace if x[4]),
        "plant_torque_max_in_safe_nm": max((abs(x[2]) for x in trace if x[3]), default=0.0),
        "tx_refused": refused,
        "bench_lateness_us_p99": st.lateness.summary()["p99"],
        "bench_missed_deadlines": st.missed_deadlines,
        "spurious_faults": len(spurious),
        "false_alarm_events": [f"{e.t - onset:+.3f} s {e.source}: {e.text}" for e in spurious],
        "events": [f"{e.t - onset:+.3f} s {e.kind} {e.source}: {e.text}" for e in log.events],
    }


def measured(ecu: str, kind: str, dbs: dict, params, *, attempts: int, **kw) -> dict:
    """:func:`trial` until one has no false alarm before the onset (at most ``attempts``)."""
    spurious, events, tried = 0, [], 0
    while True:
        r = trial(ecu, kind, dbs, params, **kw)
        tried += 1
        if not r["spurious_faults"] or tried >= attempts:
            break
        spurious += r["spurious_faults"]
        events += r["false_alarm_events"]
    if r["spurious_faults"]:  # the last attempt had false alarms too
        spurious += r["spurious_faults"]
        events += r["false_alarm_events"]
    r["attempts"] = tried
    r["spurious_faults"] = spurious  # over every attempt (the last one included when all had some)
    r["false_alarm_events"] = events
    return r


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--kinds", default=",".join(KINDS), help="fault kinds, comma-separated (default: all)")
    ap.add_argument("--ecus", default="bms,inverter", help="faulty ECUs, comma-separated (default: bms,inverter)")
    ap.add_argument(
        "--fault-at", type=float, default=1.0, metavar="S", help="fault onset after the ECU starts (default 1)"
    )
    ap.add_argument("--fault-for", type=float, default=1.0, metavar="S", help="fault duration (default 1)")
    ap.add_argument("--recover", type=float, default=0.5, metavar="S", help="healthy time to leave SAFE (default 0.5)")
    ap.add_argument(
        "--attempts",
        type=int,
        default=3,
        metavar="N",
        help="repeat a trial that had a false alarm before the onset, up to N times (default 3)",
    )
    from _results import Results, machine_line  # benchmarks/_results.py: also writes benchmarks/results/hil_faults.json

    result_file = Results("hil_faults", ap)
    args = ap.parse_args()
    kinds = [k for k in args.kinds.split(",") if k]
    ecus = [e for e in args.ecus.split(",") if e]
    for k in kinds:
        if k not in KINDS:
            ap.error(f"unknown fault kind {k!r} (known: {', '.join(KINDS)})")
    for e in ecus:
        if e not in ("bms", "inverter"):
            ap.error(f"unknown ECU {e!r} (bms, inverter)")
    dbs = {k: ProtectedDatabase(v) for k, v in DEFAULT_DBC.items()}
    params = load_plant("c30_electric")
    res: dict[str, dict] = {}
    total_outside = 0
    rows = []
    for kind in kinds:
        by = {}
        for ecu in ecus:
            r = measured(
                ecu,
                kind,
                dbs,
                params,
                attempts=args.attempts,
                fault_at_s=args.fault_at,
                fault_for_s=args.fault_for,
                recover_s=args.recover,
            )
            by[ecu] = r
            total_outside += r["frames_outside_allowlist"]
            rows.append((kind, ecu, r))
        det = [r["detect_ms"] for r in by.values()]
        safe = [r["safe_ms"] for r in by.values()]
        res[kind] = {
            "detect_ms": None if None in det else max(det),
            "safe_ms": None if None in safe else max(safe),
            "recovered": all(r["recovered"] for r in by.values()),
            "by_ecu": by,
        }
    out = dict(res)
    out["frames_outside_allowlist"] = total_outside
    out["false_alarms"] = sum(r["spurious_faults"] for _k, _e, r in rows)
    out["machine"] = machine_line()
    out["settings"] = {
        "step_ms": STEP_S * 1e3,
        "fault_at_s": args.fault_at,
        "fault_for_s": args.fault_for,
        "recover_s": args.recover,
    }
    result_file.save(out, args)
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    print(f"HIL fault handling, real time on virtual buses ({out['machine']}); bench step {STEP_S * 1e3:g} ms,")
    print(
        f"fault {args.fault_for:g} s from {args.fault_at:g} s, healthy time to recover {args.recover:g} s. Times from fault onset."
    )
    print(
        f"{'fault':<14}{'ECU':<10}{'detect ms':>10}{'safe ms':>9}{'recovered':>10}{'recover ms*':>12}{'outside':>8}"
        f"{'refused':>8}{'late p99 us':>12}{'false alarms':>13}{'v@onset m/s':>12}{'T safe Nm':>10}"
    )
    for kind, ecu, r in rows:

        def f(x):
            return "—" if x is None else f"{x:.1f}"

        print(
            f"{kind:<14}{ecu:<10}{f(r['detect_ms']):>10}{f(r['safe_ms']):>9}{('yes' if r['recovered'] else 'NO'):>10}"
            f"{f(r['recover_ms_after_fault_end']):>12}{r['frames_outside_allowlist']:>8}{r['tx_refused']:>8}"
            f"{r['bench_lateness_us_p99']:>12.0f}{r['spurious_faults']:>13}"
            f"{f(r['plant_speed_at_onset_mps']):>12}{r['plant_torque_max_in_safe_nm']:>10.1f}"
        )
    print(f"frames the bench sent outside its allow-list: {total_outside}   (* after the fault ended)")
    print(f"false alarms (faults before the onset, trial repeated): {out['false_alarms']}")
    print(
        "v@onset: the plant's speed at the onset, from rest towards 15 m/s on the inverter's torque;"
        " T safe: its largest torque while safe"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
