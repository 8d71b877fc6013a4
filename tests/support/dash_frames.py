"""Synthetic bench and vehicle frames for the dashboard tests (no bus, no clock)."""

from __future__ import annotations

import can

from bench.codec.frames import BenchCodec

T0 = 1_000_000.0  # frame timestamps [s]


def synthetic_drive(
    duration_s: float = 10.0,
    *,
    codec: BenchCodec | None = None,
    profile=None,
    t0: float = T0,
    plant_faults: int = 0,
    speed_kmh: float = 72.0,
) -> list[can.Message]:
    """Bench frames at their DBC cycle times (and, with ``profile``, the logged car's speed,
    pack and SOC frames) for a car cruising at ``speed_kmh``: F_ext 480 N, battery 52 A × 370 V."""
    codec = codec or BenchCodec()
    out: list[can.Message] = []
    n = int(round(duration_s / 0.01))
    v_mps = speed_kmh / 3.6
    for k in range(n):
        ts = t0 + k * 0.01
        t = k * 0.01
        dist_km = v_mps * t / 1000
        e_kwh = 52.0 * 370.0 * t / 3.6e6
        out.append(
            codec.encode(
                "BENCH_FEXT",
                {"FExt": 480.0, "TExt": 147.2, "VehSpdRef": speed_kmh, "FExtValid": 1, "StaleMask": 0},
                timestamp=ts,
            )
        )
        out.append(
            codec.encode(
                "BENCH_DRIVER",
                {"ThrottlePos": 0.35, "BrakePos": 0.0, "VehSpdSim": speed_kmh - 0.3, "VehSpdRef": speed_kmh},
                timestamp=ts,
            )
        )
        out.append(
            codec.encode("BENCH_MOTOR", {"MotorTrq": 120.5, "MotorSpd": 4520, "MotorTrqReq": 121.0}, timestamp=ts)
        )
        if k % 2 == 0:
            out.append(
                codec.encode(
                    "BENCH_BATT", {"BattCurrent": 52.0, "BattVoltage": 370.0, "BattPower": 19.24}, timestamp=ts
                )
            )
        if k % 10 == 0:
            out.append(
                codec.encode(
                    "BENCH_SOC", {"SocSim": 85.0 - 0.01 * t, "EnergyUsed": e_kwh, "Distance": dist_km}, timestamp=ts
                )
            )
            for name in ("BENCH_STATUS_REPLAY", "BENCH_STATUS_EST", "BENCH_STATUS_PLANT"):
                flags = plant_faults if name == "BENCH_STATUS_PLANT" else 0
                out.append(
                    codec.encode(
                        name,
                        {
                            "NodeState": 1,
                            "FaultFlags": flags,
                            "StepLateness": 85,
                            "DeadlineMisses": 0,
                            "WatchdogState": 0,
                        },
                        timestamp=ts,
                    )
                )
        if profile is not None:
            db = profile.db
            if k % 2 == 0:
                out.append(
                    vehicle_frame(db, "ABS_VehSpd", {"VehSpd": speed_kmh + 0.1, "VehSpdQF": 0, "LongAccel": 0.0}, ts)
                )
            if k % 10 == 0:
                out.append(
                    vehicle_frame(
                        db, "BMS_Pack", {"BattVolt": 371.0, "BattCurr": 50.0, "BattTempMax": 25, "BmsState": 1}, ts
                    )
                )
            if k % 100 == 0:
                out.append(
                    vehicle_frame(db, "BMS_Soc", {"BattDOD": 15.2, "BattSOC": 84.8, "BattEnergyAvail": 19.0}, ts)
                )
    return out


def vehicle_frame(db, name, values, ts):
    m = db.get_message_by_name(name)
    return can.Message(
        timestamp=ts, arbitration_id=m.frame_id, is_extended_id=m.is_extended_frame, data=m.encode(values)
    )
