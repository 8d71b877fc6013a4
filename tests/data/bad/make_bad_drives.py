"""Regenerate the implausible and gapped drives in this folder (issue 15, items 4 and 5; deterministic).

Each starts from the same short C30 diesel drive, the one

    bench synth --route city --vehicle diesel --seed 3 --max-distance-km 0.4 --no-truth --out base.blf

writes (60 s, 0.4 km; the tests make it again as the clean reference), and damages one thing:

- ``speed_raw_max_spikes.blf``: every 10th ABS_VehSpd frame reads raw 0xFFFF (655.35 km/h, the
  raw maximum of the shipped DBC's VehSpd);
- ``speed_raw_max_stuck.blf``: VehSpd stuck at 0xFFFF from 20 % to 90 % of the drive;
- ``speed_step_accel.blf``: five VehSpd frames (0.1 s) 80 km/h above the truth, inside the DBC range;
- ``engine_speed_out_of_range.blf``: fifty ECM_Engine frames with EngSpd at 9000 rpm (DBC maximum 8000);
- ``frame_one_year_later.blf``: one more VehSpd frame 365 days after the rest;
- ``gap_ten_minutes.blf``: every frame after 30 s of the drive 600 s later;
- ``segments_too_short.blf``: the first 0.1 s of the drive, and the same again a year later;
- ``speed_sna_code.blf``: every 10th VehSpd frame at raw 0xFFFE, which ``speed_sna.dbc`` (the
  shipped diesel DBC with ``VAL_ 304 VehSpd 65534 "SNA"``) names; ``profile_speed_sna.yaml`` is
  the shipped diesel profile on that DBC.

    .venv/bin/python tests/data/bad/make_bad_drives.py
"""

from __future__ import annotations

import pathlib

import numpy as np

from bench.synth.canwriter import write_blf
from bench.synth.drive import DriveSpec, synthesize

HERE = pathlib.Path(__file__).resolve().parent
DBC = HERE.parents[2] / "dbc"
#: the base drive, as `bench synth` takes it (see the module docstring)
SPEC = DriveSpec("city", None, "diesel", 3, "2013-04-09T08:00:00Z", 0.9)
MAX_DISTANCE_M = 400.0
SPEED_ID, ENGINE_ID = 0x130, 0x1C0  # ABS_VehSpd, ECM_Engine (dbc/c30_diesel.dbc)
YEAR_S = 365 * 86400.0


def _set_u16_be(data: np.ndarray, rows: np.ndarray, raw: int | np.ndarray) -> None:
    """Bytes 0-1 of ``rows`` (a Motorola 16-bit signal at start bit 7) to ``raw``."""
    raw = np.asarray(raw, dtype=np.int64)
    data[rows, 0] = (raw >> 8) & 0xFF
    data[rows, 1] = raw & 0xFF


def main() -> None:
    d = synthesize(SPEC, "base", max_distance_m=MAX_DISTANCE_M)
    ts, ids, data, lengths = d.ts, d.ids, d.data, d.lengths
    speed_rows = np.flatnonzero(ids == SPEED_ID)

    def write(name: str, ts_=ts, ids_=ids, data_=data, lengths_=lengths) -> None:
        n = write_blf(HERE / name, d.t0_abs_s, ts_, ids_, data_, lengths_)
        print(f"{name}: {n} frames")

    spikes = data.copy()
    _set_u16_be(spikes, speed_rows[9::10], 0xFFFF)
    write("speed_raw_max_spikes.blf", data_=spikes)

    stuck = data.copy()
    k = len(speed_rows)
    _set_u16_be(stuck, speed_rows[int(0.2 * k) : int(0.9 * k)], 0xFFFF)
    write("speed_raw_max_stuck.blf", data_=stuck)

    step = data.copy()
    rows = speed_rows[k // 2 : k // 2 + 5]
    raw = (step[rows, 0].astype(np.int64) << 8) | step[rows, 1]
    _set_u16_be(step, rows, raw + 8000)  # + 80 km/h at 0.01 km/h per bit
    write("speed_step_accel.blf", data_=step)

    rpm = data.copy()
    engine_rows = np.flatnonzero(ids == ENGINE_ID)
    _set_u16_be(rpm, engine_rows[1000:1050], 9000 * 4)  # 0.25 rpm per bit
    write("engine_speed_out_of_range.blf", data_=rpm)

    late = speed_rows[-1]
    write(
        "frame_one_year_later.blf",
        ts_=np.append(ts, ts[late] + YEAR_S),
        ids_=np.append(ids, SPEED_ID),
        data_=np.vstack([data, data[late : late + 1]]),
        lengths_=np.append(lengths, lengths[late]),
    )

    write("gap_ten_minutes.blf", ts_=np.where(ts > ts[0] + 30.0, ts + 600.0, ts))

    first = np.flatnonzero(ts < ts[0] + 0.1)
    write(
        "segments_too_short.blf",
        ts_=np.concatenate([ts[first], ts[first] + YEAR_S]),
        ids_=np.concatenate([ids[first], ids[first]]),
        data_=np.vstack([data[first], data[first]]),
        lengths_=np.concatenate([lengths[first], lengths[first]]),
    )

    sna = data.copy()
    _set_u16_be(sna, speed_rows[9::10], 0xFFFE)
    write("speed_sna_code.blf", data_=sna)
    dbc = (DBC / "c30_diesel.dbc").read_text(encoding="utf-8")
    (HERE / "speed_sna.dbc").write_text(dbc + 'VAL_ 304 VehSpd 65534 "SNA" ;\n', encoding="utf-8")
    yml = (DBC / "c30_diesel.yaml").read_text(encoding="utf-8").replace("dbc: c30_diesel.dbc", "dbc: speed_sna.dbc")
    (HERE / "profile_speed_sna.yaml").write_text(yml, encoding="utf-8")


if __name__ == "__main__":
    main()
