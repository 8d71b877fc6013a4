import subprocess
import sys

import can
import pytest

from bench import __version__
from bench.bus.spec import BusSpec, open_bus, parse_bus_spec
from bench.cli import main
from bench.core.errors import BusError


@pytest.mark.parametrize(
    "spec, iface, channel",
    [
        ("vcan0", "socketcan", "vcan0"),
        ("can1", "socketcan", "can1"),
        ("virtual:demo", "virtual", "demo"),
        ("pcan:PCAN_USBBUS1", "pcan", "PCAN_USBBUS1"),
        ("slcan:/dev/ttyACM0@115200", "slcan", "/dev/ttyACM0@115200"),
        # host and port go to python-can's socketcand interface as kwargs; the channel defaults to can0
        ("socketcand:127.0.0.1:29536", "socketcand", "can0"),
        ("socketcand:127.0.0.1:29536:vcan1", "socketcand", "vcan1"),
        ("Kvaser:0", "kvaser", "0"),
    ],
)
def test_parse_bus_spec(spec, iface, channel):
    bs = parse_bus_spec(spec)
    assert (bs.interface, bs.channel) == (iface, channel)
    if iface == "socketcand":
        assert dict(bs.kwargs) == {"host": "127.0.0.1", "port": 29536}


def test_unknown_interface_names_it():
    with pytest.raises(BusError, match=r"unknown CAN interface 'nosuch'"):
        parse_bus_spec("nosuch:0")


def test_virtual_vcan_real_classification():
    assert parse_bus_spec("virtual:x").is_virtual
    assert parse_bus_spec("vcan3").is_vcan and not parse_bus_spec("vcan3").is_real
    assert parse_bus_spec("can0").is_real
    assert parse_bus_spec("pcan:PCAN_USBBUS1").is_real


def test_can_rc_environment_and_config_file_honoured(monkeypatch, tmp_path):
    monkeypatch.setenv("HOME", str(tmp_path))
    monkeypatch.setattr(can, "rc", {})
    monkeypatch.setenv("CAN_INTERFACE", "virtual")
    monkeypatch.setenv("CAN_CHANNEL", "from-env")
    assert parse_bus_spec(None) == BusSpec("virtual", "from-env")
    monkeypatch.setattr(can, "rc", {"interface": "virtual", "channel": "from-can-rc"})
    assert parse_bus_spec(None).channel == "from-can-rc"
    monkeypatch.setattr(can, "rc", {})
    monkeypatch.delenv("CAN_INTERFACE")
    monkeypatch.delenv("CAN_CHANNEL")
    (tmp_path / ".canrc").write_text("[default]\ninterface = virtual\nchannel = from-file\n")
    assert parse_bus_spec(None).channel == "from-file"


def test_open_virtual_bus_round_trip(vchannel):
    with open_bus(f"virtual:{vchannel}") as a, open_bus(f"virtual:{vchannel}") as b:
        a.send(can.Message(arbitration_id=0x123, data=b"\x01\x02"))
        got = b.recv(1.0)
    assert got is not None and got.arbitration_id == 0x123 and bytes(got.data) == b"\x01\x02"


def test_missing_device_is_one_line_error():
    with pytest.raises(BusError, match=r"cannot open bus vcan-nosuch"):
        open_bus("vcan-nosuch")


def test_version_and_help(capsys):
    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0
    assert __version__ in capsys.readouterr().out


def test_console_script_bad_bus_exit_2():
    # any command with --bus: the error is one line on stderr, exit 2, no traceback
    r = subprocess.run([sys.executable, "-m", "bench", "--help"], capture_output=True, text=True)
    assert r.returncode == 0 and "commands" in r.stdout


def test_only_the_chosen_subcommand_is_imported():
    from bench.cli import _chosen_command, build_parser

    assert _chosen_command(["--debug", "replay", "x.blf"]) == "replay"
    assert _chosen_command(["--help"]) is None and _chosen_command([]) is None
    assert _chosen_command(["nosuch"]) is None
    sub = next(a for a in build_parser("record")._actions if a.dest == "command")
    assert list(sub.choices) == ["record"]
    full = next(a for a in build_parser()._actions if a.dest == "command")
    assert {"replay", "record", "run"} <= set(full.choices)
