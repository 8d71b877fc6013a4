"""python-can's bus flags: -i/-c as --bus, --bus-kwargs parsed as can.logger does, conflicts refused."""

from __future__ import annotations

import argparse

import can
import pytest

from bench.bus.spec import BusSettings, parse_bus_kwargs, parse_bus_spec, spec_from_flags
from bench.cli import main
from bench.cli.options import add_bus_arguments, bus_settings
from bench.core.errors import BusError


def _settings(argv: list[str]) -> BusSettings:
    p = argparse.ArgumentParser()
    add_bus_arguments(p)
    return bus_settings(p.parse_args(argv))


@pytest.mark.parametrize(
    "argv, spec",
    [
        (["-i", "socketcan", "-c", "vcan0"], "vcan0"),
        (["--interface", "virtual", "--channel", "x"], "virtual:x"),
        (["-i", "PCAN", "-c", "PCAN_USBBUS1"], "pcan:PCAN_USBBUS1"),
        (["-i", "socketcand", "-c", "127.0.0.1:29536"], "socketcand:127.0.0.1:29536"),
        (["--bus", "vcan0", "-i", "socketcan", "-c", "vcan0"], "vcan0"),  # the same bus twice is no conflict
        (["--bus", "virtual:x", "-c", "x"], "virtual:x"),
        (["--bus", "vcan1"], "vcan1"),
    ],
)
def test_interface_and_channel_name_the_same_bus_as_bus_spec(argv, spec):
    assert _settings(argv).spec == spec
    assert parse_bus_spec(_settings(argv).spec) == parse_bus_spec(spec)


def test_socketcan_flags_equal_bus_spec():
    assert _settings(["-i", "socketcan", "-c", "vcan0"]) == _settings(["--bus", "vcan0"])


@pytest.mark.parametrize(
    "argv, msg",
    [
        (["--bus", "virtual:x", "-i", "socketcan"], r"--bus virtual:x and -i socketcan name different buses"),
        (["--bus", "vcan0", "-c", "vcan1"], r"--bus vcan0 and -c vcan1 name different buses"),
        (["-i", "nosuch", "-c", "0"], r"unknown CAN interface 'nosuch'"),
    ],
)
def test_conflicts_and_bad_interfaces_are_one_bus_error(argv, msg):
    with pytest.raises(BusError, match=msg):
        _settings(argv)


def test_half_of_interface_channel_comes_from_python_can_config(monkeypatch, tmp_path):
    monkeypatch.setenv("HOME", str(tmp_path))
    monkeypatch.setattr(can, "rc", {})
    monkeypatch.delenv("CAN_INTERFACE", raising=False)
    monkeypatch.delenv("CAN_CHANNEL", raising=False)
    with pytest.raises(BusError, match=r"-c vcan0: give -i INTERFACE too"):
        spec_from_flags(None, channel="vcan0")
    monkeypatch.setenv("CAN_INTERFACE", "virtual")
    assert spec_from_flags(None, channel="abc") == "virtual:abc"
    monkeypatch.setenv("CAN_CHANNEL", "from-env")
    assert spec_from_flags(None, interface="virtual") == "virtual:from-env"
    # no flags at all: None, python-can's configuration decides when the bus opens
    assert spec_from_flags(None) is None


def test_bus_kwargs_cast_like_python_can():
    kw = dict(parse_bus_kwargs(["app_name=MyCanApp", "serial=1234", "receive_own_messages=true", "timeout=0.5"]))
    assert kw == {"app_name": "MyCanApp", "serial": 1234, "receive_own_messages": True, "timeout": 0.5}
    assert type(kw["serial"]) is int and type(kw["timeout"]) is float
    # dashes become underscores; True/FALSE any case; a value that is none of those stays a string
    kw = dict(parse_bus_kwargs(["poll-interval=-2", "x=FALSE", "y=0x10", "z="]))
    assert kw == {"poll_interval": -2, "x": False, "y": "0x10", "z": ""}
    # the same conversion as python-can's own parser
    for v in ("1234", "-2", "0.5", "1.5e3", "true", "False", "0x10", "abc"):
        assert dict(parse_bus_kwargs([f"k={v}"]))["k"] == can.util.cast_from_string(v)


@pytest.mark.parametrize(
    "item, msg",
    [
        ("noequals", r"expected KEY=VALUE"),
        ("1bad=2", r"expected KEY=VALUE"),
        ("channel=2", r"use -c/--channel for channel"),
        ("bitrate=500000", r"use -b/--bitrate for bitrate"),
    ],
)
def test_bad_bus_kwargs_are_one_bus_error(item, msg):
    with pytest.raises(BusError, match=msg):
        parse_bus_kwargs([item])


def test_bus_kwargs_given_twice_refused():
    with pytest.raises(BusError, match=r"serial given twice"):
        parse_bus_kwargs(["serial=1", "serial=2"])


def test_bus_kwargs_and_short_bitrate_reach_can_bus(monkeypatch, vchannel):
    seen: list[dict] = []
    real_bus = can.Bus

    def spy(**kwargs):
        seen.append(kwargs)
        return real_bus(**kwargs)

    monkeypatch.setattr(can, "Bus", spy)
    bs = _settings(["-i", "virtual", "-c", vchannel, "-b", "250000", "--bus-kwargs", "receive_own_messages=true"])
    assert bs.bitrate == 250000
    with bs.open() as bus:
        bus.send(can.Message(arbitration_id=0x123, data=b"\x01", is_extended_id=False))
        assert bus.recv(1.0) is not None  # receive_own_messages=True reached the virtual bus
    assert seen == [{"interface": "virtual", "channel": vchannel, "receive_own_messages": True}]


def test_cli_replay_with_python_can_flags(data_dir, vchannel, monkeypatch, capsys):
    seen: list[dict] = []
    real_bus = can.Bus

    def spy(**kwargs):
        seen.append(kwargs)
        return real_bus(**kwargs)

    with can.Bus(interface="virtual", channel=vchannel) as rx:
        monkeypatch.setattr(can, "Bus", spy)
        argv = ["replay", str(data_dir / "replay_mixed.blf"), "-i", "virtual", "-c", vchannel, "--speed", "max"]
        rc = main([*argv, "--bus-kwargs", "receive_own_messages=true", "preserve_timestamps=false"])
        got = 0
        while rx.recv(0) is not None:
            got += 1
    assert rc == 0, capsys.readouterr().err
    assert got > 0
    assert seen == [
        {"interface": "virtual", "channel": vchannel, "receive_own_messages": True, "preserve_timestamps": False}
    ]


def test_cli_conflict_is_one_error_line_exit_2(data_dir, capsys):
    rc = main(["replay", str(data_dir / "replay_mixed.blf"), "--bus", "virtual:x", "-i", "socketcan"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2
    assert err == ["error: --bus virtual:x and -i socketcan name different buses: give one of them"]


def test_bus_kwargs_survive_the_node_process_json():
    """bench run hands node processes their bus as JSON: --bus-kwargs must come back as given."""
    from bench.orchestrate.node import decode, encode
    from bench.recording.recorder import RecordJob

    bus = BusSettings("pcan:PCAN_USBBUS1", bitrate=500000, kwargs=(("app_name", "A"), ("serial", 1234), ("x", True)))
    kind, back, _ = decode(encode("record", RecordJob(out="out.blf", bus=bus)))
    assert back.bus == bus and back.bus.kwargs == (("app_name", "A"), ("serial", 1234), ("x", True))


def test_bench_run_takes_the_python_can_flags(monkeypatch, root):
    """``bench run -i/-c/--bus-kwargs`` reach its RunConfig (the bus its node processes open)."""
    import bench.orchestrate.run as orchestrate

    seen = []

    class Stop(Exception):
        pass

    def fake_run(cfg, out=None):
        seen.append(cfg)
        raise Stop

    monkeypatch.setattr(orchestrate, "Run", fake_run)
    argv = ["run", "--vehicle", str(root / "dbc/c30_electric.yaml"), "--plant", "c30_electric", "--listen-only"]
    with pytest.raises(Stop):
        main([*argv, "-i", "virtual", "-c", "live", "-b", "500000", "--bus-kwargs", "serial=1234"])
    (cfg,) = seen
    assert (cfg.bus, cfg.bitrate, cfg.bus_kwargs) == ("virtual:live", 500000, (("serial", 1234),))
