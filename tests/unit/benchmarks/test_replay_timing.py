"""benchmarks/replay_timing.py: the logger-shaped recording, the burst floor, and their rendering.

Shapes and arithmetic on small seeded files, not timing.
"""

from __future__ import annotations

import pathlib
import sys

import can
import numpy as np
import pytest

ROOT = pathlib.Path(__file__).resolve().parents[3]
sys.path.insert(0, str(ROOT / "benchmarks"))

import render  # noqa: E402
import replay_timing as rt  # noqa: E402

from bench.core.errors import RecordingError  # noqa: E402


def _blf(path: pathlib.Path, stamps: list[float]) -> pathlib.Path:
    with can.io.BLFWriter(str(path)) as w:
        for i, t in enumerate(stamps):
            w.on_message_received(can.Message(timestamp=rt.T0_UNIX + t, arbitration_id=0x100 + i % 3, data=bytes(8)))
    return path


def test_burst_floor_queues_each_frame_of_a_burst_behind_the_ones_before(tmp_path):
    # three frames at 0 s, then one at 1 s: with 10 µs per frame they leave at 0, 10, 20 µs and 1 s
    p = _blf(tmp_path / "b.blf", [0.0, 0.0, 0.0, 1.0])
    fl = rt.burst_floor(p, 10e-6)
    assert fl["lateness_us_max"] == pytest.approx(20.0, abs=0.2)
    assert fl["lateness_us_p50"] == pytest.approx(5.0, abs=0.2)
    assert fl["send_cost_us"] == 10.0
    # a queue that has not drained by the next deadline carries over: 0, 10, 20 µs, then 5 µs
    p2 = _blf(tmp_path / "c.blf", [0.0, 0.0, 0.0, 25e-6])
    assert rt.burst_floor(p2, 10e-6)["lateness_us_max"] == pytest.approx(20.0, abs=0.2)
    assert rt.burst_floor(p2, 15e-6)["lateness_us_max"] == pytest.approx(30.0, abs=0.2)


def test_equal_stamp_runs():
    assert rt.equal_stamp_runs(np.array([1.0, 1.0, 2.0, 3.0, 3.0, 3.0])).tolist() == [2, 1, 3]
    assert rt.equal_stamp_runs(np.array([])).tolist() == []


def test_logger_shape_follows_the_issue_figures_and_round_trips(tmp_path):
    p = tmp_path / "logger.blf"
    st = rt.write_logger_blf(p, 5.0, rt.ISSUE_LOGGER_SHAPE, seed=3)
    assert 0.33 <= st["equal_stamp_share"] <= 0.41
    assert 20 <= st["max_burst"] <= 40
    assert 2100 <= st["fps"] <= 2450
    shape = rt.shape_of_log(str(p))
    assert shape["equal_stamp_share"] == st["equal_stamp_share"]
    assert shape["max_burst"] == st["max_burst"]
    assert sum(shape["burst_sizes"].values()) == st["bursts"]
    assert len(shape["periods"]) == st["ids"]
    again = rt.write_logger_blf(tmp_path / "again.blf", 5.0, shape, seed=4)  # statistics taken from a log
    assert abs(again["equal_stamp_share"] - shape["equal_stamp_share"]) < 0.04
    assert again["max_burst"] <= shape["max_burst"] and again["ids"] == st["ids"]
    # the generated shape never stamps two frames alike
    g = tmp_path / "gen.blf"
    rt.write_traffic_blf(g, 1.0)
    assert rt.shape_of_log(str(g))["equal_stamp_share"] == 0.0


def test_shape_from_a_log_it_cannot_use_names_the_file(tmp_path):
    p = _blf(tmp_path / "one.blf", [0.0])
    with pytest.raises(RecordingError, match="one.blf"):
        rt.shape_of_log(str(p))


def _tool(p50: float, p99: float) -> dict:
    return {"sent": 10, "received": 10, "lateness_us_p50": p50, "lateness_us_p99": p99, "lateness_us_max": 900.0}


def test_render_shows_the_logger_shape_its_floor_and_the_goals():
    r = {
        "bench": _tool(2.0, 100.0),
        "player": _tool(150.0, 200.0),
        "burst_floor": {"lateness_us_p50": 0.0, "lateness_us_p99": 0.0, "lateness_us_max": 0.0},
        "logger": {
            "bench": _tool(20.0, 300.0),
            "player": _tool(200.0, 1200.0),
            "burst_floor": {"lateness_us_p50": 10.0, "lateness_us_p99": 250.0, "lateness_us_max": 400.0},
            "shape": {"parameters": {"equal_stamp_share": 0.37, "max_burst": 40}, "measured": {"max_burst": 38}},
        },
        "meta": {"send_cost_us": 12.5},
    }
    text = "\n\n".join(render._replay_timing(r))
    assert "| logger-shaped traffic | bench | player | burst floor |" in text
    assert "| lateness p99 [µs] | 300.0 | 1,200.0 | 250.0 |" in text
    assert "| frames stamped as the frame before [%] | 37.0 | – |" in text
    assert "| generated, default priority | 0.50 | – | – |" in text  # a floor of zero: no ratio
    assert "| logger-shaped, default priority | 0.25 | 1.20 | 2.00 |" in text
    assert "| logger shape, lateness p99: bench / player, default priority | ≤ 1/3 | 0.25 | **met** |" in text
    assert "| logger shape, lateness p99: bench / burst floor, default priority | ≤ 1.3 | 1.20 | **met** |" in text
    assert "| burst floor: send cost per frame [µs] | 12.50 |" in text
