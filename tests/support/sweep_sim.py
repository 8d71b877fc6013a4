"""A small, real simulation with the shape of bench.orchestrate.sweep.simulate_summary, for the sweep tests.

It reads the recording with python-can, takes the plant's mass from its YAML and the
override ``motor.torque_scale``, and computes a few figures from them, so that results
really depend on every input. Lives in its own module so worker processes import it by name.
"""

from __future__ import annotations

import os
import pathlib
import time

import can
import yaml

from bench.core.errors import ParameterError, RecordingError

KNOWN_KEYS = {"motor.torque_scale", "test.crash", "test.sleep_s"}


def simulate(
    recording: pathlib.Path, vehicle: pathlib.Path, plant: pathlib.Path, overrides: dict, options: dict | None = None
) -> dict:
    """Figures from one combination; raises RecordingError/ParameterError like the real one."""
    for key in overrides:
        if key not in KNOWN_KEYS:
            raise ParameterError(f"{plant}: unknown parameter {key!r}")
    doc = yaml.safe_load(plant.read_text())
    marker = doc.get("fail_marker_dir")
    if marker and (pathlib.Path(marker) / "FAIL").exists():
        raise ParameterError(f"{plant}: fail marker present")
    if overrides.get("test.sleep_s"):
        time.sleep(float(overrides["test.sleep_s"]))  # a simulation that hangs
    if overrides.get("test.crash"):
        os._exit(3)  # a worker that dies (segfault, OOM kill)
    scale = float(overrides.get("motor.torque_scale", 1.0))
    scale *= 1.0 + float((options or {}).get("mass_compensate_kg", 0.0)) / 1000.0
    table = pathlib.Path(plant.parent / doc["table"]) if "table" in doc else None
    gain = float(table.read_text().strip()) if table else 1.0
    profile = yaml.safe_load(vehicle.read_text())
    try:
        frames = list(can.LogReader(str(recording)))
    except Exception as exc:  # noqa: BLE001
        raise RecordingError(f"{recording}: unreadable ({type(exc).__name__})") from None
    if not frames:
        raise RecordingError(f"{recording}: no frames")
    duration_s = frames[-1].timestamp - frames[0].timestamp
    load = sum(m.data[0] for m in frames if m.dlc) / len(frames)
    return {
        "duration_s": duration_s,
        "frames": len(frames),
        "energy_wh": load * float(doc["mass_kg"]) * scale * gain * duration_s / 3600.0,
        "profile_name": profile.get("name"),
        "losses": {"motor_wh": 0.1 * load * scale, "battery_wh": 0.05 * load},
        "recording_dir": str(recording.parent),
    }
