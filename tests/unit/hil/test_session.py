"""Session files: the shipped examples load, allow-lists are derived as documented, and every
bad input is one error naming the file, the line and the key."""

import argparse
import pathlib
import textwrap

import pytest

from bench.bus.txsafety import TxSafety
from bench.core.errors import SessionError
from bench.hil.session_file import load_session

ROOT = pathlib.Path(__file__).resolve().parents[3]
SESSIONS = ROOT / "sessions"
BENCH_EST = {0x6A0, 0x6A5, 0x6A6, 0x6A7, 0x6B0, 0x6B9}
BENCH_PLANT = {0x6A1, 0x6A2, 0x6A3, 0x6A4, 0x6B1, 0x6B8}
STATUS_SESSION, CMD = 0x6B3, 0x6BF


def test_examples_load():
    names = sorted(p.name for p in SESSIONS.glob("*.yaml"))
    assert {"bench_bms_hil.yaml", "live_car_listen_only.yaml", "virtual_all_simulated.yaml"} <= set(names)
    for p in SESSIONS.glob("*.yaml"):
        load_session(p)


def test_bms_hil_allow_lists():
    s = load_session(SESSIONS / "bench_bms_hil.yaml")
    assert s.plant_sources == {"battery": "bms", "motor": None}
    assert s.allow_list("estimator") == BENCH_EST
    assert s.allow_list("plant") == BENCH_PLANT | {STATUS_SESSION, 0x518}  # + BMS_PackMeas
    assert s.allow_list("dashboard") == {CMD}
    assert s.allow_list("bms_emulator") == {0x510, 0x511}
    assert s.ecus["bms"].emulated_by == "bms_emulator"
    assert s.recover_s() == 2.0 and s.step_s == 0.01
    assert s.ecus["bms"].monitors["BMS_Limits"].timeout_s == 0.15
    f = s.emulator_faults("bms_emulator")
    assert [(x.kind, x.at_s, x.for_s) for x in f] == [("silence", 30.0, 2.0)]
    (bms,) = s.make_adapters()
    assert [m.name for m in bms.monitors] == ["BMS_Status", "BMS_Limits"]


def test_inverter_hil_allow_lists():
    s = load_session(SESSIONS / "bench_inverter_hil.yaml")
    assert s.allow_list("plant") == BENCH_PLANT | {STATUS_SESSION, 0x520, 0x521}
    assert s.allow_list("inverter_emulator") == {0x524} and s.allow_list("recorder") == frozenset()
    pol = s.tx_policy("plant")
    assert pol.listen_before_tx_s == 1.0 and not pol.listen_only and s.buses["rig"].spec.is_vcan


def test_listen_only_session_sends_nothing():
    s = load_session(SESSIONS / "live_car_listen_only.yaml")
    assert s.buses["car"].spec.is_real
    for n in s.nodes:
        assert s.allow_list(n) == frozenset()
        assert s.tx_policy(n).safety().listen_only


def test_all_simulated_has_no_supervision():
    s = load_session(SESSIONS / "virtual_all_simulated.yaml")
    assert s.external_ecus() == [] and s.allow_list("plant") == BENCH_PLANT


def test_policy_and_command_line():
    s = load_session(SESSIONS / "bench_bms_hil.yaml")
    pol = s.tx_policy("plant")
    a = pol.safety(TxSafety(listen_only=True, allow_tx=False, listen_before_tx_s=None))
    assert a.listen_only and a.listen_before_tx_s == 1.0
    assert pol.safety(TxSafety(allow_tx=True, listen_before_tx_s=0.2)).allow_tx


def test_session_listen_time_applies_unless_the_flag_is_given(tmp_path):
    from bench.cli.options import add_tx_safety_arguments, tx_safety

    s = load_session(
        _write(tmp_path, BASE.replace("  b: virtual:x", "  b: {spec: virtual:x, listen_before_tx_s: 0.3}"))
    )
    parser = argparse.ArgumentParser()
    add_tx_safety_arguments(parser)
    pol = s.tx_policy("plant")
    assert pol.listen_before_tx_s == 0.3
    assert pol.safety(tx_safety(parser.parse_args([]))).listen_before_tx_s == 0.3
    assert pol.safety(tx_safety(parser.parse_args(["--listen-before-tx", "0"]))).listen_before_tx_s == 0.0


def _write(tmp_path, text):
    p = tmp_path / "s.yaml"
    p.write_text(textwrap.dedent(text).replace("ROOT", str(ROOT)))
    return p


BASE = """\
format: xev-bench-session/1
buses:
  b: virtual:x
nodes:
  plant: {bus: b}
  replay: {bus: b}
plant:
  battery: {source: external, ecu: bms}
ecus:
  bms: {kind: bms, bus: b}
"""


def test_replay_drops_what_others_own(tmp_path):
    s = load_session(_write(tmp_path, BASE))
    rec_ids = {0x130, 0x2A0, 0x510, 0x511, 0x518, 0x6A1, 0x6B3}
    assert s.allow_list("replay", rec_ids) == {0x130, 0x2A0}  # the real BMS owns 0x510/0x511
    with pytest.raises(SessionError, match="needs the recording's ids"):
        s.allow_list("replay")


@pytest.mark.parametrize(
    "old, new, where, text",
    [
        ("format: xev-bench-session/1", "format: 2", "s.yaml:1: key format", "expected 'xev-bench-session/1'"),
        ("  b: virtual:x", "  b: {spec: virtual:x, speed: 1}", "s.yaml:3: key buses.b.speed", "unknown key"),
        ("  b: virtual:x", "  b: {spec: 'nope:1'}", "s.yaml:3: key buses.b.spec", "unknown CAN interface 'nope'"),
        ("replay: {bus: b}", "replay: {bus: c}", "s.yaml:6: key nodes.replay.bus", "unknown bus 'c' (buses: b)"),
        (
            "plant: {bus: b}",
            "plant: {bus: b, plant: ROOT/plants/c30_nope.yaml}",
            "s.yaml:5: key nodes.plant.plant",
            "not found",
        ),
        (
            "plant: {bus: b}",
            "plant: {bus: b, plant: ROOT/pyproject.toml}",
            "s.yaml:5: key nodes.plant.plant",
            "pyproject.toml",
        ),
        ("ecu: bms}", "ecu: bmz}", "s.yaml:8: key plant.battery.ecu", "unknown ECU 'bmz'"),
        ("battery:", "motor:", "s.yaml:8: key plant.motor.ecu", "needs an ECU of kind inverter"),
        (
            "kind: bms, bus: b}",
            "kind: bms, bus: b, dbc: nope.dbc}",
            "s.yaml:10: key ecus.bms.dbc",
            "file 'nope.dbc' not found",
        ),
        (
            "kind: bms, bus: b}",
            "kind: bms, bus: b, signals: {soc_pct: BMS_Status.Soc}}",
            "s.yaml:10: key ecus.bms.signals.soc_pct",
            "message BMS_Status has no signal 'Soc'",
        ),
        (
            "kind: bms, bus: b}",
            "kind: bms, bus: b, signals: {soc_pct: BMS_Status.PackVoltage}}",
            "key ecus.bms.signals.soc_pct",
            "is in 'V', expected %",
        ),
        (
            "kind: bms, bus: b}",
            "kind: bms, bus: b, signals: {colour: BMS_Status.SOC}}",
            "key ecus.bms.signals.colour",
            "unknown role",
        ),
        (
            "kind: bms, bus: b}",
            "kind: bms, bus: b, supervision: {messages: {BMS_Status: {timeout_ms: 0}}}}",
            "s.yaml:10: key ecus.bms.supervision.messages.BMS_Status.timeout_ms",
            "outside 1",
        ),
        (
            "kind: bms, bus: b}",
            "kind: bms, bus: b, receive: [BMS_Nope]}",
            "key ecus.bms.receive[0]",
            "no message 'BMS_Nope'",
        ),
        (
            "  replay: {bus: b}",
            "  dash: {kind: dashboard, bus: b, commands: 1}",
            "s.yaml:6: key nodes.dash.commands",
            "true or false",
        ),
        (
            "  replay: {bus: b}",
            "  plant2: {kind: plant, bus: b}",
            "s.yaml:6: key nodes.plant2",
            "would send 0x518, which node plant already sends",
        ),
        (
            "  replay: {bus: b}",
            "  emu: {kind: ecu, emulate: bms, bus: b}",
            "s.yaml:6: key nodes.emu",
            "would send 0x510, which external ECU on bus b already sends",
        ),
        (
            "  replay: {bus: b}",
            "  emu: {kind: ecu, ecu: bms, bus: b, faults: [{kind: silence, for_s: -1}]}",
            "key nodes.emu.faults[0].for_s",
            "outside",
        ),
        (
            "  replay: {bus: b}",
            "  emu: {kind: ecu, ecu: bms, bus: b, faults: [{kind: silence, message: INV_Status}]}",
            "key nodes.emu.faults",
            "BMS does not send 'INV_Status'",
        ),
        (
            "  b: virtual:x",
            "  b: {spec: virtual:x, listen_only: true}",
            "key ecus.bms.bus",
            "listen_only, but the bench must send",
        ),
        ("  replay: {bus: b}", "  replay: {bus: b}\n  replay: {bus: b}", "s.yaml:7", "given twice (first at line 6)"),
        (
            "replay: {bus: b}",
            "replay: {bus: b, speed: 0}",
            "s.yaml:6: key nodes.replay.speed",
            "positive number or 'max'",
        ),
        ("replay: {bus: b}", "replay: {bus: b, loop: true}", "s.yaml:6: key nodes.replay.loop", "passes >= 0"),
        (
            "  replay: {bus: b}",
            "  rec: {kind: recorder, bus: b, output: 3}",
            "s.yaml:6: key nodes.rec.output",
            "expected a path",
        ),
    ],
)
def test_errors_name_file_line_and_key(tmp_path, old, new, where, text):
    assert old in BASE
    p = _write(tmp_path, BASE.replace(old, new, 1))
    with pytest.raises(SessionError) as e:
        load_session(p)
    msg = str(e.value)
    assert where in msg and text in msg and "\n" not in msg


def test_missing_and_invalid_files(tmp_path):
    with pytest.raises(SessionError, match="session file not found"):
        load_session(tmp_path / "none.yaml")
    p = tmp_path / "bad.yaml"
    p.write_text("format: [\n")
    with pytest.raises(SessionError, match=r"bad.yaml:2: invalid YAML"):
        load_session(p)


def test_event_log_file(tmp_path):
    p = _write(tmp_path, BASE.replace("buses:", "event_log: out/events.log\nbuses:", 1))
    s = load_session(p)
    log = s.open_event_log()
    log.add(1.5, "FAULT", "bms/BMS_Status", "timeout")
    log.stream.close()
    assert (tmp_path / "out" / "events.log").read_text().split() == ["1.500", "FAULT", "bms/BMS_Status:", "timeout"]


def test_a_message_without_cycle_time_needs_a_timeout(tmp_path):
    dbc = (ROOT / "dbc" / "ecu_bms.dbc").read_text().replace('BA_ "GenMsgCycleTime" BO_ 1296 20;\n', "")
    (tmp_path / "bms.dbc").write_text(dbc)
    text = BASE.replace("ecus:\n  bms: {kind: bms, bus: b}", "ecus:\n  bms: {kind: bms, bus: b, dbc: bms.dbc}")
    with pytest.raises(
        SessionError, match=r"s.yaml:10: key ecus.bms.supervision.messages: message BMS_Status has no GenMsgCycleTime"
    ):
        load_session(_write(tmp_path, text))
    text = text.replace("dbc: bms.dbc}", "dbc: bms.dbc, supervision: {messages: {BMS_Status: {timeout_ms: 100}}}}")
    s = load_session(_write(tmp_path, text))
    node = s.make_hil_node(None)
    assert node.supervisor.monitors[0].timeout_s == 0.1 and node.step_s == 0.01


def test_make_hil_node_only_with_external_ecus():
    assert load_session(SESSIONS / "virtual_all_simulated.yaml").make_hil_node(None) is None


def test_node_options_are_typed(tmp_path):
    text = BASE.replace(
        "  replay: {bus: b}",
        "  replay: {bus: b, speed: max, loop: 0}\n"
        "  rec: {kind: recorder, bus: b, output: out/x.blf}\n"
        "  emu: {kind: ecu, emulate: inverter, bus: b, faults: [{kind: silence, at_s: 1}]}",
    )
    s = load_session(_write(tmp_path, text))
    rep, rec, emu = s.nodes["replay"], s.nodes["rec"], s.nodes["emu"]
    assert rep.speed == float("inf") and rep.loop == 0 and rep.recording_path is None
    assert rec.output_path == tmp_path / "out" / "x.blf"  # relative to the session file, need not exist
    assert emu.emulate == "inverter" and emu.ecu is None and emu.db is not None
    assert [f.kind for f in s.emulator_faults("emu")] == ["silence"]
    assert s.nodes["plant"].plant_path is None and not s.nodes["plant"].commands


def test_owned_ids_are_what_every_node_but_a_replay_and_every_real_ecu_sends(tmp_path):
    emulated = BASE.replace(
        "  replay: {bus: b}\n",
        "  replay: {bus: b}\n  bms_emulator: {kind: ecu, bus: b, ecu: bms}\n  estimator: {bus: b}\n",
    )
    s = load_session(_write(tmp_path, emulated))
    owned = s.owned_ids("b")
    assert owned == s.allow_list("plant") | s.allow_list("bms_emulator") | s.allow_list("estimator")
    assert {0x510, 0x511, 0x518, 0x6A0} <= owned  # the BMS's, the plant's frame to it, the estimator's
    assert s.replay_excluded_ids("replay") == owned
    # the same BMS real (not emulated): its ids are owned all the same
    assert load_session(_write(tmp_path, BASE)).owned_ids("b") >= {0x510, 0x511, 0x518}
