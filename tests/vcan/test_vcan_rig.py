"""tests/vm/run-in-guest itself, on the host: one boot checks what a command gets inside
(vcan0/vcan1 up with the asked txqueuelen, same directory, PATH and venv, root, a writable
--rw share, blocked modules) and what comes back (stdout and stderr apart, the exit code);
a second, cut short, checks the timeout. Skipped where the rig is not set up."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

import vcan_support

pytestmark = pytest.mark.slow


@pytest.fixture
def rig():
    if vcan_support.IN_GUEST:
        pytest.skip("already in the guest")
    ready, why = vcan_support.guest_status()
    if not ready:
        pytest.skip(why)
    # with this interpreter, as the plugin runs it (a pyenv shim on '#!/usr/bin/env python3' changes PATH)
    return [sys.executable, str(vcan_support.RUN_IN_GUEST)]


INSIDE = r"""
import json, os, socket, sys
print("to stdout")
print("to stderr", file=sys.stderr)
info = {
    "cwd": os.getcwd(), "uid": os.getuid(), "in_guest": os.environ.get("XEV_IN_GUEST"),
    "executable": sys.executable, "path_head": os.environ["PATH"].split(":")[0],
    "qlen": {d: open(f"/sys/class/net/{d}/tx_queue_len").read().strip() for d in ("vcan0", "vcan1")},
    "up": {d: bool(int(open(f"/sys/class/net/{d}/flags").read(), 16) & 1) for d in ("vcan0", "vcan1")},
}
try:
    import asammdf  # noqa: F401
    info["asammdf"] = "imported"
except ImportError as exc:
    info["asammdf"] = str(exc)
s = socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW)
s.bind(("vcan0",))
s.send(b"\x23\x01\x00\x00\x02\x00\x00\x00\xbe\xef\x00\x00\x00\x00\x00\x00")
info["sent"] = True
open(os.path.join(sys.argv[1], "info.json"), "w").write(json.dumps(info))
open("/usr/written-in-overlay", "w").write("x")   # the host's / is read-only: stays in the guest
sys.exit(3)
"""


def test_a_command_in_the_guest(rig, tmp_path):
    share = tmp_path / "share"
    share.mkdir()
    res = subprocess.run(
        [
            *rig,
            "--timeout",
            "300",
            "--txqueuelen",
            "10",
            "--rw",
            str(share),
            "--block-module",
            "asammdf",
            sys.executable,
            "-c",
            INSIDE,
            str(share),
        ],
        capture_output=True,
        text=True,
        timeout=360,
        cwd=tmp_path,
    )
    assert res.returncode == 3, res.stderr
    assert res.stdout == "to stdout\n"
    assert "to stderr" in res.stderr
    info = json.loads((share / "info.json").read_text())
    assert info["cwd"] == str(tmp_path)
    assert info["uid"] == 0 and info["in_guest"] == "1"
    assert info["executable"] == sys.executable
    assert info["path_head"] == os.environ["PATH"].split(":")[0]
    assert info["qlen"] == {"vcan0": "10", "vcan1": "10"} and info["up"] == {"vcan0": True, "vcan1": True}
    assert "blocked in the SocketCAN guest" in info["asammdf"]
    assert info["sent"]
    assert not os.path.exists("/usr/written-in-overlay")


def test_a_guest_that_does_not_finish_is_killed_with_exit_124(rig):
    res = subprocess.run([*rig, "--timeout", "1.5", "sleep", "600"], capture_output=True, text=True, timeout=120)
    assert res.returncode == 124
    assert "did not finish within 1.5 s" in res.stderr


def test_a_rig_that_is_not_set_up_is_one_clear_error(tmp_path):
    res = subprocess.run(
        [sys.executable, str(vcan_support.ROOT / "tests" / "vm" / "run-in-guest"), "--cache", str(tmp_path), "true"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert res.returncode == 125
    assert res.stderr.startswith("run-in-guest: error: the guest rig is not set up") and "tests/vm/setup" in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1
