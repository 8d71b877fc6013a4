"""Shared fixtures: the repository root, and a guard that no test leaks a bus."""

from __future__ import annotations

import pathlib
import sys
import uuid

import pytest

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent / "support"))  # tests/support: shared helpers

# vcan_support: -m vcan tests anywhere in tests/ run natively or in the QEMU guest; sweep_inputs: sweep fixtures
pytest_plugins = ["vcan_support", "sweep_inputs"]

ROOT = pathlib.Path(__file__).resolve().parent.parent
DATA = ROOT / "tests" / "data"


@pytest.fixture
def root() -> pathlib.Path:
    return ROOT


@pytest.fixture
def data_dir() -> pathlib.Path:
    return DATA


@pytest.fixture
def vchannel() -> str:
    """A fresh python-can virtual channel name, unique per test."""
    return f"test-{uuid.uuid4().hex[:10]}"


@pytest.fixture(autouse=True)
def _no_leaked_virtual_bus():
    """Every virtual bus a test opens must be shut down by the end of the test."""
    from can.interfaces import virtual

    before = {k: len(v) for k, v in virtual.channels.items()}
    yield
    leaked = {k: len(v) - before.get(k, 0) for k, v in virtual.channels.items() if len(v) > before.get(k, 0)}
    if leaked:
        for ch in list(virtual.channels):
            if ch not in before:
                virtual.channels[ch].clear()
        pytest.fail(f"virtual buses left open: {leaked}")


@pytest.fixture(scope="session")
def short_drives(tmp_path_factory):
    """Two short synthetic city drives shared by the whole session: ``{"electric": Path, "diesel": Path}``.

    Made with bench.synth (seeded, so the same bytes every run) and written as BLF with
    their truth files beside them.
    """
    from bench.synth.drive import DriveSpec, synthesize, write_drive

    d = tmp_path_factory.mktemp("short_drives")
    out = {}
    for kind, seed, km in (("electric", 21, 0.6), ("diesel", 22, 0.8)):
        spec = DriveSpec("city", None, kind, seed, "2013-04-09T08:00:00Z", 0.8)
        drive = synthesize(spec, f"short_{kind}", max_distance_m=km * 1000)
        path = d / f"short_{kind}.blf"
        write_drive(drive, path)
        out[kind] = path
    return out


@pytest.fixture(scope="module")
def c30():
    """The shipped C30 Electric plant (plants/c30_electric.yaml), loaded once per module."""
    from bench.plant.params import load_plant

    return load_plant("c30_electric")
