"""Sweep test inputs: tiny BLF drives, a profile and two plants (fixture ``inputs``), a grid over them,
and two short synthetic electric drives (fixture ``drives``). Registered as a plugin by tests/conftest.py."""

from __future__ import annotations

import pathlib

import can
import pytest

from bench.orchestrate import sweep


def write_blf(path: pathlib.Path, n: int = 200, level: int = 10, dt_s: float = 0.01) -> pathlib.Path:
    with can.BLFWriter(str(path)) as w:
        for i in range(n):
            w.on_message_received(
                can.Message(
                    timestamp=1000.0 + i * dt_s,
                    arbitration_id=0x100,
                    data=[level + i % 5, 0, 0, 0],
                    is_extended_id=False,
                )
            )
    return path


@pytest.fixture
def inputs(tmp_path):
    """Three short drives, a profile, two plants (one referencing a table file)."""
    recs = [write_blf(tmp_path / f"d{i}.blf", n=100 + 50 * i, level=10 * (i + 1)) for i in range(3)]
    (tmp_path / "profile.yaml").write_text("name: c30\n")
    (tmp_path / "tables").mkdir()
    (tmp_path / "tables" / "gain.txt").write_text("1.5\n")
    (tmp_path / "plants").mkdir()
    (tmp_path / "plants" / "a.yaml").write_text(f"mass_kg: 1735\nfail_marker_dir: {tmp_path / 'marker'}\n")
    (tmp_path / "plants" / "b.yaml").write_text("mass_kg: 1900\ntable: ../tables/gain.txt\n")
    (tmp_path / "marker").mkdir()
    return {
        "recs": recs,
        "vehicle": tmp_path / "profile.yaml",
        "plants": [tmp_path / "plants" / "a.yaml", tmp_path / "plants" / "b.yaml"],
        "dir": tmp_path,
    }


def grid(inputs, sets=("motor.torque_scale=0.8,1.0",), recs=None):
    return sweep.build_grid(
        recs or inputs["recs"], str(inputs["vehicle"]), inputs["plants"], sweep.parse_sets(list(sets))
    )


def read_rows(path):
    return sweep.ResultTable(path).read()


@pytest.fixture(scope="module")
def drives(tmp_path_factory):
    """Two short synthetic electric drives (30 s, 20 s) and a truncated copy of the first."""
    from fext_synth import make_drive

    d = tmp_path_factory.mktemp("sweep_drives")
    make_drive(d / "e1.blf", "electric", duration_s=30.0, seed=4)
    make_drive(d / "e2.blf", "electric", duration_s=20.0, seed=7)
    data = (d / "e1.blf").read_bytes()
    (d / "cut.blf").write_bytes(data[: len(data) // 2])
    return d
