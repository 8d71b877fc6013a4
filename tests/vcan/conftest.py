"""Fixtures for the SocketCAN tests in this folder (all marked ``vcan``).

Registers :mod:`vcan_support` (native / QEMU guest / skip), unless the top-level conftest
already did. The fixtures give a device that is up and unshaped when a test starts and
is put back that way afterwards, whatever the test did to it.
"""

from __future__ import annotations

import os
import shutil
import subprocess

import pytest

import vcan_support


def pytest_configure(config: pytest.Config) -> None:
    if not config.pluginmanager.has_plugin("vcan_support"):
        config.pluginmanager.register(vcan_support, "vcan_support")


def _ip(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(["ip", *args], capture_output=True, text=True)


def _restore(dev: str) -> None:
    if shutil.which("tc"):
        subprocess.run(["tc", "qdisc", "del", "dev", dev, "root"], capture_output=True)
    _ip("link", "set", dev, "up")


@pytest.fixture
def vcan0() -> str:
    """``vcan0``, up; restored (up, no qdisc) after the test."""
    ok, why = vcan_support.vcan_status("vcan0")
    if not ok:
        pytest.skip(f"vcan0: {why}")
    yield "vcan0"
    if os.geteuid() == 0:
        _restore("vcan0")


@pytest.fixture
def net_admin(vcan0: str) -> str:
    """``vcan0`` where this process may change it (root, ``ip`` and ``tc`` present)."""
    if os.geteuid() != 0 or not shutil.which("ip") or not shutil.which("tc"):
        pytest.skip("changing vcan0 (ip link, tc qdisc) needs root and iproute2: run in the QEMU guest or as root")
    return vcan0


@pytest.fixture
def shaped_vcan0(net_admin: str):
    """A function ``shape(frames_per_s, queue_frames)`` that makes vcan0 drain like a real
    controller: a token-bucket qdisc at that rate with a queue of that many classic frames
    (16 bytes each), so a full queue refuses frames with ENOBUFS as a CAN driver's does."""

    def shape(frames_per_s: int, queue_frames: int = 10) -> None:
        if _ip("link", "set", net_admin, "txqueuelen", str(queue_frames)).returncode:
            pytest.fail(f"cannot set txqueuelen {queue_frames} on {net_admin}")
        rate_bit = frames_per_s * 16 * 8
        q = subprocess.run(
            [
                "tc",
                "qdisc",
                "replace",
                "dev",
                net_admin,
                "root",
                "tbf",
                "rate",
                f"{rate_bit}bit",
                "burst",
                str(16 * queue_frames),
                "limit",
                str(16 * queue_frames),
            ],
            capture_output=True,
            text=True,
        )
        if q.returncode:
            pytest.skip(f"no token-bucket qdisc here (tc: {q.stderr.strip()})")

    return shape
