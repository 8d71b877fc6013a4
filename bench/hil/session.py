"""Bench session files (YAML): buses, nodes, simulated or external plant components.

One file describes a session (``format: xev-bench-session/1``)::

    format: xev-bench-session/1
    name: BMS in the loop
    step_ms: 10                        # plant / HIL step (default 10)
    event_log: ../out/events.log       # optional; default: stderr
    buses:
      bench:
        spec: virtual:hil              # vcan0, virtual:NAME, INTERFACE:CHANNEL (see bench.bus.spec)
        bitrate: 500000                # optional
        listen_only: false             # optional: no node sends anything on this bus
        allow_tx: false                # optional: a real interface needs it to transmit (or --allow-tx)
        listen_before_tx_s: 1.0        # optional: listen before transmitting (buses that are not virtual)
    nodes:                             # name: {kind (default: the name), bus, options of that kind}
      replay:    {bus: bench, recording: ../recordings/N1.blf}
      estimator: {bus: bench, profile: ../dbc/c30_electric.yaml}
      plant:     {bus: bench, plant: ../plants/c30_electric.yaml}
      recorder:  {bus: bench, output: ../out/session.blf}
      dashboard: {bus: bench, commands: true}           # commands: may send BENCH_CMD (ClearFault ...)
      bms_emulator: {kind: ecu, bus: bench, ecu: bms, faults: [{kind: silence, at_s: 30, for_s: 2}]}
    plant:                             # per component: simulated (default) or an external ECU
      battery: {source: external, ecu: bms}
      motor: simulated
    ecus:
      bms:
        kind: bms                      # bms | inverter
        dbc: ../dbc/ecu_bms.dbc
        bus: bench
        signals: {soc_pct: BMS_Status.SOC}   # optional: role -> Message.Signal (defaults: the shipped DBC)
        receive: []                    # optional: more messages to supervise
        supervision:
          recover_s: 1.0               # healthy time before leaving the safe state
          messages:                    # optional, per message
            BMS_Status: {timeout_ms: 60, alive_counter: true, checksum: true, range: true, babble_factor: 2}

Paths are relative to the session file. Everything is checked here, once: unknown keys,
types, buses, DBC files and the messages and signals the ECUs exchange, plant files,
and the transmit allow-lists (no id may be assigned to two transmitters on one bus; the
ids an external ECU sends belong to it). Errors name the file, the line and the key.

Transmit allow-lists (:meth:`Session.allow_list`): ``estimator`` — the bench.dbc frames sent
by ``BENCH_EST``; ``plant`` — those of ``BENCH_PLANT`` and, when a plant component is an
external ECU, ``BENCH_STATUS_SESSION`` and the frames the bench sends to the ECUs;
``dashboard`` — ``BENCH_CMD`` with ``commands: true``; ``recorder`` — nothing; ``ecu`` (an
emulator) — its ECU's frames; ``replay`` — the recording's ids minus every id another node
or an external ECU owns on that bus. On a ``listen_only`` bus every allow-list is empty.
"""

from __future__ import annotations

import dataclasses
import pathlib
from typing import Any

import yaml

from bench.bus.spec import BusSpec, parse_bus_spec
from bench.bus.txsafety import TxSafety
from bench.codec.protected import ProtectedDatabase
from bench.ecu.faults import KINDS as FAULT_KINDS
from bench.ecu.faults import FaultSpec
from bench.core.errors import BenchError, SessionError
from bench.core.resources import data_dir
from bench.hil.supervise import MonitorConfig

FORMAT = "xev-bench-session/1"
_DBC_DIR = data_dir("dbc")
DEFAULT_DBC = {"bms": _DBC_DIR / "ecu_bms.dbc", "inverter": _DBC_DIR / "ecu_inverter.dbc", "bench": _DBC_DIR / "bench.dbc"}
NODE_KINDS = ("replay", "estimator", "plant", "recorder", "dashboard", "ecu")
ECU_KINDS = ("bms", "inverter")
COMPONENTS = {"battery": "bms", "motor": "inverter"}  # plant component -> ECU kind that can replace it
#: ECU kind -> its node name in its DBC (the emulator sends what that node sends)
ECU_NODE = {"bms": "BMS", "inverter": "INV"}

_NODE_KEYS = {
    "replay": {"recording", "speed", "loop"},
    "estimator": {"profile"},
    "plant": {"plant"},
    "recorder": {"output"},
    "dashboard": {"commands"},
    "ecu": {"ecu", "emulate", "faults", "dbc"},
}
_FILE_KEYS = {"recording", "profile", "plant", "dbc"}


class _Doc:
    """A YAML document with the line of every key path, for error messages."""

    def __init__(self, path: pathlib.Path) -> None:
        self.path = path
        try:
            text = path.read_text()
        except FileNotFoundError:
            raise SessionError(f"{path}: session file not found") from None
        except OSError as e:
            raise SessionError(f"{path}: cannot read session file ({e.strerror})") from None
        try:
            node = yaml.compose(text, Loader=yaml.SafeLoader)
        except yaml.YAMLError as e:
            mark = getattr(e, "problem_mark", None)
            at = f":{mark.line + 1}" if mark is not None else ""
            raise SessionError(f"{path}{at}: invalid YAML ({getattr(e, 'problem', e)})") from None
        self.lines: dict[tuple, int] = {}
        if node is None:
            raise SessionError(f"{path}: empty session file")
        self._walk(node, ())
        self.data = yaml.safe_load(text)

    def _walk(self, node, key: tuple) -> None:
        self.lines.setdefault(key, node.start_mark.line + 1)
        if isinstance(node, yaml.MappingNode):
            seen: dict[Any, int] = {}
            for k, v in node.value:
                kv = k.value
                if kv in seen:
                    raise SessionError(f"{self.path}:{k.start_mark.line + 1}: key {_dotted(key + (kv,))!r} given twice (first at line {seen[kv]})")
                seen[kv] = k.start_mark.line + 1
                self.lines[key + (kv,)] = k.start_mark.line + 1
                self._walk(v, key + (kv,))
        elif isinstance(node, yaml.SequenceNode):
            for i, v in enumerate(node.value):
                self._walk(v, key + (i,))

    def where(self, key: tuple) -> str:
        k = key
        while k and k not in self.lines:
            k = k[:-1]
        line = self.lines.get(k)
        at = f":{line}" if line else ""
        return f"{self.path}{at}: key {_dotted(key)}" if key else f"{self.path}{at}"

    def error(self, key: tuple, text: str) -> SessionError:
        return SessionError(f"{self.where(key)}: {text}")


def _dotted(key: tuple) -> str:
    out = ""
    for k in key:
        out += f"[{k}]" if isinstance(k, int) else (("." if out else "") + str(k))
    return out


@dataclasses.dataclass(frozen=True)
class BusConfig:
    """A session bus."""

    name: str
    spec: BusSpec
    bitrate: int | None = None
    listen_only: bool = False
    allow_tx: bool = False
    listen_before_tx_s: float = 1.0


@dataclasses.dataclass(frozen=True)
class NodeConfig:
    """A node the session runs: its kind, bus and kind-specific options (paths resolved)."""

    name: str
    kind: str
    bus: str
    options: dict


@dataclasses.dataclass
class EcuConfig:
    """An ECU in the loop (real, or emulated by a node of kind ``ecu``)."""

    name: str
    kind: str
    dbc_path: pathlib.Path
    db: ProtectedDatabase
    bus: str
    signals: dict[str, str]
    receive: list[str]
    recover_s: float
    monitors: dict[str, MonitorConfig]
    emulated_by: str | None = None


@dataclasses.dataclass(frozen=True)
class TxPolicy:
    """What a node may send on its bus, and the safety flags for :func:`bench.bus.txsafety.make_tx_guard`."""

    allowed_ids: frozenset[int]
    listen_only: bool
    allow_tx: bool
    listen_before_tx_s: float

    def safety(self, cli: TxSafety | None = None) -> TxSafety:
        """Settings for :func:`~bench.bus.txsafety.make_tx_guard`: the session's, tightened or
        allowed further by the command line (``--listen-only`` always wins; ``--allow-tx`` adds)."""
        cli = cli or TxSafety()
        s = cli.listen_before_tx_s
        return TxSafety(listen_only=self.listen_only or cli.listen_only, allow_tx=self.allow_tx or cli.allow_tx,
                        listen_before_tx_s=self.listen_before_tx_s if s is None else s)


class Session:
    """A loaded, validated session (see module docstring). Build with :func:`load_session`."""

    def __init__(self, path: pathlib.Path, name: str, step_s: float, event_log: pathlib.Path | None,
                 buses: dict[str, BusConfig], nodes: dict[str, NodeConfig], ecus: dict[str, EcuConfig],
                 plant_sources: dict[str, str | None], bench_db: ProtectedDatabase) -> None:
        self.path = path
        self.name = name
        self.step_s = step_s
        self.event_log = event_log
        self.buses = buses
        self.nodes = nodes
        self.ecus = ecus
        self.plant_sources = plant_sources  # component -> ECU name, or None (simulated)
        self.bench_db = bench_db

    # -- what runs where ----------------------------------------------------------------------
    def external_ecus(self) -> list[EcuConfig]:
        """ECUs that replace a plant component, in component order (battery, motor)."""
        return [self.ecus[n] for n in self.plant_sources.values() if n is not None]

    def make_adapters(self) -> list:
        """The plant node's :class:`~bench.hil.adapters.ExternalBms` / :class:`~bench.hil.adapters.ExternalInverter` adapters."""
        from bench.hil.adapters import ExternalBms, ExternalInverter

        out = []
        for e in self.external_ecus():
            cls = ExternalBms if e.kind == "bms" else ExternalInverter
            out.append(cls(e.db, ecu=e.name, signals=e.signals, receive=e.receive, cfg=e.monitors))
        return out

    def make_hil_node(self, tx, *, log=None):
        """The plant node's :class:`~bench.hil.adapters.HilNode` for this session (None: no external ECU).

        :param tx: the plant node's transmit guard (allow-list :meth:`allow_list` ``("plant")``).
        :param log: event log (default :meth:`open_event_log`).
        """
        from bench.hil.adapters import HilNode

        adapters = self.make_adapters()
        if not adapters:
            return None
        return HilNode(adapters, self.bench_db, tx, recover_s=self.recover_s(),
                       log=log if log is not None else self.open_event_log(), step_s=self.step_s)

    def recover_s(self) -> float:
        """Healthy time before leaving the safe state: the longest any external ECU asks for [s]."""
        return max((e.recover_s for e in self.external_ecus()), default=1.0)

    def open_event_log(self):
        """The session's :class:`~bench.hil.supervise.EventLog`: appending to ``event_log`` (its folder
        made), or to stderr. :raises SessionError: the file cannot be opened."""
        import sys

        from bench.hil.supervise import EventLog

        if self.event_log is None:
            return EventLog(sys.stderr)
        try:
            self.event_log.parent.mkdir(parents=True, exist_ok=True)
            return EventLog(open(self.event_log, "a", encoding="utf-8"))  # noqa: SIM115 - lives with the session
        except OSError as e:
            raise SessionError(f"{self.path}: key event_log: cannot open {self.event_log} ({e.strerror})") from None

    def emulator_faults(self, node: str) -> list[FaultSpec]:
        return list(self.nodes[node].options.get("faults", []))

    # -- transmit allow-lists ----------------------------------------------------------------
    def _own_ids(self, node: NodeConfig) -> frozenset[int]:
        k = node.kind
        bench = self.bench_db
        if k == "estimator":
            return frozenset(pm.frame_id for pm in bench.sent_by("BENCH_EST"))
        if k == "plant":
            ids = {pm.frame_id for pm in bench.sent_by("BENCH_PLANT")}
            adapters = self.make_adapters()
            if adapters:
                ids.add(bench["BENCH_STATUS_SESSION"].frame_id)
                for a in adapters:
                    ids.update(pm.frame_id for pm in a.tx_messages)
            return frozenset(ids)
        if k == "dashboard":
            return frozenset([bench["BENCH_CMD"].frame_id]) if node.options.get("commands") else frozenset()
        if k == "ecu":
            e = self.ecus.get(node.options.get("ecu", ""))
            db = e.db if e is not None else node.options["_db"]
            return frozenset(pm.frame_id for pm in db.sent_by(ECU_NODE[node.options["emulate"]]))
        return frozenset()  # recorder; replay is special

    def external_ids(self, bus: str) -> frozenset[int]:
        """Ids the real (not emulated) external ECUs send on ``bus``: no bench node may send them."""
        ids: set[int] = set()
        for e in self.ecus.values():
            if e.bus == bus and e.emulated_by is None:
                ids.update(pm.frame_id for pm in e.db.sent_by(ECU_NODE[e.kind]))
        return frozenset(ids)

    def replay_excluded_ids(self, node: str) -> frozenset[int]:
        """Ids a replay node must drop from its recording: everything others own on its bus."""
        me = self.nodes[node]
        ids = set(self.external_ids(me.bus))
        for n in self.nodes.values():
            if n.name != node and n.bus == me.bus and n.kind != "replay":
                ids.update(self._own_ids(n))
        return frozenset(ids)

    def allow_list(self, node: str, recording_ids=None) -> frozenset[int]:
        """The ids ``node`` may send (empty on a listen-only bus).

        :param recording_ids: for a replay node, the ids in its recording.
        :raises SessionError: a replay node without ``recording_ids``; unknown node.
        """
        if node not in self.nodes:
            raise SessionError(f"{self.path}: no node {node!r} (nodes: {', '.join(self.nodes)})")
        n = self.nodes[node]
        if self.buses[n.bus].listen_only:
            return frozenset()
        if n.kind == "replay":
            if recording_ids is None:
                raise SessionError(f"{self.path}: node {node}: the replay allow-list needs the recording's ids")
            return frozenset(int(i) for i in recording_ids) - self.replay_excluded_ids(node)
        return self._own_ids(n)

    def tx_policy(self, node: str, recording_ids=None) -> TxPolicy:
        n = self.nodes[node]
        b = self.buses[n.bus]
        return TxPolicy(self.allow_list(node, recording_ids), b.listen_only, b.allow_tx, b.listen_before_tx_s)

    def _check_conflicts(self, doc: _Doc) -> None:
        for bname in self.buses:
            owners: dict[int, str] = {i: f"external ECU on bus {bname}" for i in self.external_ids(bname)}
            for n in self.nodes.values():
                if n.bus != bname or n.kind == "replay":
                    continue
                for i in sorted(self._own_ids(n)):
                    if i in owners:
                        raise doc.error(("nodes", n.name), f"would send 0x{i:X}, which {owners[i]} already sends")
                    owners[i] = f"node {n.name}"


# -- loading --------------------------------------------------------------------------------
def _expect(doc: _Doc, key: tuple, value, types, what: str):
    if not isinstance(value, types):
        raise doc.error(key, f"expected {what}, got {value!r}")
    return value


def _keys(doc: _Doc, key: tuple, d: dict, allowed: set[str], required: set[str] = frozenset()) -> None:
    for k in d:
        if k not in allowed:
            raise doc.error(key + (k,), f"unknown key (allowed here: {', '.join(sorted(allowed))})")
    for k in sorted(required):
        if k not in d:
            raise doc.error(key, f"missing key {k!r}")


def _number(doc: _Doc, key: tuple, v, lo: float, hi: float) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or v != v:
        raise doc.error(key, f"expected a number, got {v!r}")
    if not lo <= v <= hi:
        raise doc.error(key, f"{v} is outside {lo}..{hi}")
    return float(v)


def _file(doc: _Doc, key: tuple, v) -> pathlib.Path:
    _expect(doc, key, v, str, "a path")
    p = pathlib.Path(v)
    if not p.is_absolute():
        p = doc.path.parent / p
    if not p.exists():
        raise doc.error(key, f"file {v!r} not found (paths are relative to the session file)")
    return p


def _db(doc: _Doc, key: tuple, path: pathlib.Path) -> ProtectedDatabase:
    try:
        return ProtectedDatabase(path)
    except BenchError as e:
        raise doc.error(key, str(e)) from None


def load_session(path: str | pathlib.Path) -> Session:
    """Load and validate a session file.

    :raises SessionError: naming the file, line and key of the first problem.
    """
    doc = _Doc(pathlib.Path(path))
    d = doc.data
    if not isinstance(d, dict):
        raise doc.error((), "a session file is a mapping (format, buses, nodes, plant, ecus)")
    _keys(doc, (), d, {"format", "name", "step_ms", "event_log", "bench_dbc", "buses", "nodes", "plant", "ecus"}, {"format", "buses"})
    if d["format"] != FORMAT:
        raise doc.error(("format",), f"expected {FORMAT!r}, got {d['format']!r}")
    name = str(d.get("name", doc.path.stem))
    step_s = _number(doc, ("step_ms",), d.get("step_ms", 10), 0.1, 1000) / 1000.0
    event_log = None
    if d.get("event_log") is not None:
        _expect(doc, ("event_log",), d["event_log"], str, "a path")
        event_log = pathlib.Path(d["event_log"])
        if not event_log.is_absolute():
            event_log = doc.path.parent / event_log
    bench_db = _db(doc, ("bench_dbc",), _file(doc, ("bench_dbc",), d["bench_dbc"]) if "bench_dbc" in d else DEFAULT_DBC["bench"])
    for need in ("BENCH_STATUS_SESSION", "BENCH_CMD"):
        if need not in bench_db.by_name:
            raise doc.error(("bench_dbc",), f"{bench_db.path} has no message {need}")

    # buses
    raw_buses = _expect(doc, ("buses",), d["buses"], dict, "a mapping of bus names")
    if not raw_buses:
        raise doc.error(("buses",), "at least one bus is needed")
    buses: dict[str, BusConfig] = {}
    for bn, b in raw_buses.items():
        k = ("buses", bn)
        if isinstance(b, str):
            b = {"spec": b}
        _expect(doc, k, b, dict, "a mapping with spec (or a spec string)")
        _keys(doc, k, b, {"spec", "bitrate", "listen_only", "allow_tx", "listen_before_tx_s"}, {"spec"})
        try:
            spec = parse_bus_spec(str(b["spec"]))
        except BenchError as e:
            raise doc.error(k + ("spec",), str(e)) from None
        for flag in ("listen_only", "allow_tx"):
            if flag in b:
                _expect(doc, k + (flag,), b[flag], bool, "true or false")
        if b.get("listen_only") and b.get("allow_tx"):
            raise doc.error(k, "listen_only and allow_tx exclude each other")
        buses[str(bn)] = BusConfig(
            str(bn), spec,
            int(_number(doc, k + ("bitrate",), b["bitrate"], 1000, 16_000_000)) if "bitrate" in b else None,
            bool(b.get("listen_only", False)), bool(b.get("allow_tx", False)),
            _number(doc, k + ("listen_before_tx_s",), b.get("listen_before_tx_s", 1.0), 0, 60),
        )

    def bus_of(key: tuple, v) -> str:
        if v not in buses:
            raise doc.error(key, f"unknown bus {v!r} (buses: {', '.join(buses)})")
        return str(v)

    # ECUs
    ecus: dict[str, EcuConfig] = {}
    for en, e in (_expect(doc, ("ecus",), d.get("ecus") or {}, dict, "a mapping of ECU names")).items():
        k = ("ecus", en)
        _expect(doc, k, e, dict, "a mapping (kind, dbc, bus, ...)")
        _keys(doc, k, e, {"kind", "dbc", "bus", "signals", "receive", "supervision"}, {"kind", "bus"})
        if e["kind"] not in ECU_KINDS:
            raise doc.error(k + ("kind",), f"unknown ECU kind {e['kind']!r} (known: {', '.join(ECU_KINDS)})")
        dbc_path = _file(doc, k + ("dbc",), e["dbc"]) if "dbc" in e else DEFAULT_DBC[e["kind"]]
        db = _db(doc, k + ("dbc",), dbc_path)
        signals = _expect(doc, k + ("signals",), e.get("signals") or {}, dict, "a mapping role: Message.Signal")
        receive = _expect(doc, k + ("receive",), e.get("receive") or [], list, "a list of message names")
        for i, m in enumerate(receive):
            if m not in db.by_name:
                raise doc.error(k + ("receive", i), f"{dbc_path} has no message {m!r} (known: {', '.join(sorted(db.by_name))})")
        sup = _expect(doc, k + ("supervision",), e.get("supervision") or {}, dict, "a mapping")
        _keys(doc, k + ("supervision",), sup, {"recover_s", "messages"})
        recover_s = _number(doc, k + ("supervision", "recover_s"), sup.get("recover_s", 1.0), 0, 3600)
        monitors: dict[str, MonitorConfig] = {}
        for mn, mc in (_expect(doc, k + ("supervision", "messages"), sup.get("messages") or {}, dict, "a mapping")).items():
            mk = k + ("supervision", "messages", mn)
            if mn not in db.by_name:
                raise doc.error(mk, f"{dbc_path} has no message {mn!r} (known: {', '.join(sorted(db.by_name))})")
            _expect(doc, mk, mc, dict, "a mapping")
            _keys(doc, mk, mc, {"timeout_ms", "alive_counter", "checksum", "range", "babble_factor"})
            for flag in ("alive_counter", "checksum", "range"):
                if flag in mc:
                    _expect(doc, mk + (flag,), mc[flag], bool, "true or false")
            monitors[mn] = MonitorConfig(
                timeout_s=_number(doc, mk + ("timeout_ms",), mc["timeout_ms"], 1, 600_000) / 1000.0 if "timeout_ms" in mc else None,
                check_counter=mc.get("alive_counter", True), check_checksum=mc.get("checksum", True),
                check_range=mc.get("range", True),
                babble_factor=_number(doc, mk + ("babble_factor",), mc.get("babble_factor", 2.0), 1.1, 1000),
            )
        ecus[str(en)] = EcuConfig(str(en), e["kind"], dbc_path, db, bus_of(k + ("bus",), e["bus"]), dict(signals),
                                  list(receive), recover_s, monitors)

    # plant components
    plant_sources: dict[str, str | None] = {c: None for c in COMPONENTS}
    raw_plant = _expect(doc, ("plant",), d.get("plant") or {}, dict, "a mapping component: simulated | {source: external, ecu: NAME}")
    for comp, v in raw_plant.items():
        k = ("plant", comp)
        if comp not in COMPONENTS:
            raise doc.error(k, f"unknown plant component (those an ECU can replace: {', '.join(COMPONENTS)})")
        if v == "simulated" or (isinstance(v, dict) and v.get("source") == "simulated" and len(v) == 1):
            continue
        _expect(doc, k, v, dict, "'simulated' or {source: external, ecu: NAME}")
        _keys(doc, k, v, {"source", "ecu"}, {"source"})
        if v["source"] != "external":
            raise doc.error(k + ("source",), f"expected simulated or external, got {v['source']!r}")
        if "ecu" not in v:
            raise doc.error(k, "an external component names its ECU (ecu: NAME)")
        en = v["ecu"]
        if en not in ecus:
            raise doc.error(k + ("ecu",), f"unknown ECU {en!r} (ecus: {', '.join(ecus) or 'none'})")
        if ecus[en].kind != COMPONENTS[comp]:
            raise doc.error(k + ("ecu",), f"ECU {en} is of kind {ecus[en].kind}; the {comp} needs an ECU of kind {COMPONENTS[comp]}")
        plant_sources[comp] = en

    # nodes
    raw_nodes = _expect(doc, ("nodes",), d.get("nodes") or {}, dict, "a mapping of node names")
    nodes: dict[str, NodeConfig] = {}
    for nn, n in raw_nodes.items():
        k = ("nodes", nn)
        n = {} if n is None else n
        _expect(doc, k, n, dict, "a mapping (kind, bus, ...)")
        kind = n.get("kind", nn)
        if kind not in NODE_KINDS:
            raise doc.error(k + ("kind",) if "kind" in n else k, f"unknown node kind {kind!r} (known: {', '.join(NODE_KINDS)})")
        _keys(doc, k, n, {"kind", "bus"} | _NODE_KEYS[kind], {"bus"})
        opts: dict[str, Any] = {}
        for ok, ov in n.items():
            if ok in ("kind", "bus"):
                continue
            opts[ok] = _file(doc, k + (ok,), ov) if ok in _FILE_KEYS else ov
        if kind == "dashboard" and "commands" in opts:
            _expect(doc, k + ("commands",), opts["commands"], bool, "true or false")
        if kind == "plant" and "plant" in opts:
            from bench.plant.params import load_plant

            try:
                load_plant(opts["plant"])
            except BenchError as e:
                raise doc.error(k + ("plant",), str(e)) from None
        if kind == "ecu":
            _ecu_node(doc, k, n, opts, ecus, nn)
        nodes[str(nn)] = NodeConfig(str(nn), kind, bus_of(k + ("bus",), n["bus"]), opts)
        if kind == "ecu" and opts.get("ecu") in ecus:
            e = ecus[opts["ecu"]]
            if e.bus != n["bus"]:
                raise doc.error(k + ("bus",), f"ECU {e.name} is on bus {e.bus}, its emulator on {n['bus']}")
            if e.emulated_by is not None:
                raise doc.error(k + ("ecu",), f"ECU {e.name} is already emulated by node {e.emulated_by}")
            e.emulated_by = str(nn)

    s = Session(doc.path, name, step_s, event_log, buses, nodes, ecus, plant_sources, bench_db)
    # adapters validate the signal maps (roles, units) of the external ECUs
    from bench.hil.adapters import SignalMapError

    for comp, en in plant_sources.items():
        if en is None:
            continue
        e = ecus[en]
        try:
            s.make_adapters()
        except SignalMapError as exc:
            raise doc.error(("ecus", en, "signals", exc.role), str(exc)) from None
        except ValueError as exc:  # a supervised message without cycle time or timeout
            raise doc.error(("ecus", en, "supervision", "messages"), str(exc)) from None
        if buses[e.bus].listen_only:
            raise doc.error(("ecus", en, "bus"), f"bus {e.bus} is listen_only, but the bench must send to {en}")
        plant_nodes = [x for x in nodes.values() if x.kind == "plant"]
        if plant_nodes and all(x.bus != e.bus for x in plant_nodes):
            raise doc.error(("ecus", en, "bus"), f"ECU {en} is on bus {e.bus} but no plant node is")
    for n in nodes.values():
        if n.kind == "ecu" and buses[n.bus].listen_only:
            raise doc.error(("nodes", n.name, "bus"), f"an ECU emulator must transmit, but bus {n.bus} is listen_only")
    s._check_conflicts(doc)
    return s


def _ecu_node(doc: _Doc, k: tuple, n: dict, opts: dict, ecus: dict[str, EcuConfig], nn: str) -> None:
    """Validate an emulator node (``kind: ecu``): which ECU, its DBC, its faults."""
    if "ecu" in n:
        if n["ecu"] not in ecus:
            raise doc.error(k + ("ecu",), f"unknown ECU {n['ecu']!r} (ecus: {', '.join(ecus) or 'none'})")
        kind = ecus[n["ecu"]].kind
        if "emulate" in n and n["emulate"] != kind:
            raise doc.error(k + ("emulate",), f"ECU {n['ecu']} is a {kind}, not a {n['emulate']}")
        if "dbc" in n:
            raise doc.error(k + ("dbc",), "the DBC comes from the ECU entry (ecus.NAME.dbc)")
    else:
        kind = n.get("emulate")
        if kind not in ECU_KINDS:
            raise doc.error(k + ("emulate",) if "emulate" in n else k, f"an emulator needs ecu: NAME or emulate: {' | '.join(ECU_KINDS)}")
        opts["_db"] = _db(doc, k + ("dbc",), opts.get("dbc", DEFAULT_DBC[kind]))
    opts["emulate"] = kind
    faults = []
    for i, f in enumerate(_expect(doc, k + ("faults",), n.get("faults") or [], list, "a list of faults")):
        fk = k + ("faults", i)
        _expect(doc, fk, f, dict, "a mapping (kind, at_s, for_s, message, signal, delay_s, babble_hz)")
        _keys(doc, fk, f, {"kind", "at_s", "for_s", "message", "signal", "delay_s", "babble_hz"}, {"kind"})
        if f["kind"] not in FAULT_KINDS:
            raise doc.error(fk + ("kind",), f"unknown fault {f['kind']!r} (known: {', '.join(FAULT_KINDS)})")
        try:
            faults.append(FaultSpec(
                f["kind"],
                at_s=_number(doc, fk + ("at_s",), f.get("at_s", 0.0), 0, 1e7),
                for_s=_number(doc, fk + ("for_s",), f["for_s"], 1e-6, 1e7) if f.get("for_s") is not None else None,
                message=f.get("message"), signal=f.get("signal"),
                delay_s=_number(doc, fk + ("delay_s",), f["delay_s"], 0, 1e4) if "delay_s" in f else None,
                babble_hz=_number(doc, fk + ("babble_hz",), f.get("babble_hz", 2000.0), 1e-3, 1e6),
            ))
        except BenchError as e:
            raise doc.error(fk, str(e)) from None
    db = ecus[n["ecu"]].db if "ecu" in n else opts["_db"]
    try:
        emulator_class(kind)(db, None, faults=faults)  # checks the faults' messages and signals
    except BenchError as e:
        raise doc.error(k + ("faults",), str(e)) from None
    opts["faults"] = faults


def emulator_class(kind: str):
    """The emulator class for an ECU kind (``bms`` or ``inverter``)."""
    if kind == "bms":
        from bench.ecu.bms import BmsEmulator

        return BmsEmulator
    from bench.ecu.inverter import InverterEmulator

    return InverterEmulator
