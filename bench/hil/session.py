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

Paths are relative to the session file. :func:`bench.hil.session_file.load_session` checks
everything once: unknown keys, types, buses, DBC files and the messages and signals the ECUs
exchange, plant files, and the transmit allow-lists (no id may be assigned to two transmitters
on one bus; the ids an external ECU sends belong to it). Errors name the file, the line and the
key. This module holds what it builds: :class:`Session` and its typed parts.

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
from collections.abc import Iterable
from typing import TYPE_CHECKING

from bench.bus.spec import BusSpec
from bench.bus.txsafety import TxSafety
from bench.codec.protected import ProtectedDatabase
from bench.core.errors import SessionError
from bench.core.resources import data_dir
from bench.ecu.faults import FaultSpec
from bench.hil.supervise import MonitorConfig

if TYPE_CHECKING:
    from bench.bus.txsafety import TxGuard
    from bench.ecu.bms import BmsEmulator
    from bench.ecu.inverter import InverterEmulator
    from bench.hil.adapters import ExternalBms, ExternalInverter, HilNode
    from bench.hil.supervise import EventLog

FORMAT = "xev-bench-session/1"
_DBC_DIR = data_dir("dbc")
DEFAULT_DBC = {
    "bms": _DBC_DIR / "ecu_bms.dbc",
    "inverter": _DBC_DIR / "ecu_inverter.dbc",
    "bench": _DBC_DIR / "bench.dbc",
}
NODE_KINDS = ("replay", "estimator", "plant", "recorder", "dashboard", "ecu")
ECU_KINDS = ("bms", "inverter")
COMPONENTS = {"battery": "bms", "motor": "inverter"}  # plant component -> ECU kind that can replace it
#: ECU kind -> its node name in its DBC (the emulator sends what that node sends)
ECU_NODE = {"bms": "BMS", "inverter": "INV"}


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
    """A node the session runs: its kind, its bus and the options of its kind (the options of
    other kinds keep their defaults). Paths are resolved against the session file."""

    name: str
    kind: str
    bus: str
    #: replay: the recording (``recording``)
    recording_path: pathlib.Path | None = None
    #: replay: time scale (``speed``; ``inf``: as fast as the bus accepts), as ``bench replay --speed``
    speed: float = 1.0
    #: replay: passes over the recording (``loop``; 0 = forever), as ``bench replay --loop``
    loop: int = 1
    #: estimator: the vehicle profile (``profile``)
    profile_path: pathlib.Path | None = None
    #: plant: the plant file (``plant``; None: the command line's)
    plant_path: pathlib.Path | None = None
    #: recorder: the output file (``output``)
    output_path: pathlib.Path | None = None
    #: dashboard: may send ``BENCH_CMD`` (``commands``)
    commands: bool = False
    #: ecu (an emulator): the ``ecus`` entry it emulates (``ecu``; None: ``emulate`` alone)
    ecu: str | None = None
    #: ecu: the ECU kind it emulates, ``bms`` or ``inverter`` (``emulate``, else the entry's kind)
    emulate: str | None = None
    #: ecu: its DBC (the ``ecus`` entry's, else ``dbc``, else the shipped one)
    db: ProtectedDatabase | None = None
    #: ecu: the faults it injects (``faults``)
    faults: tuple[FaultSpec, ...] = ()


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
        return TxSafety(
            listen_only=self.listen_only or cli.listen_only,
            allow_tx=self.allow_tx or cli.allow_tx,
            listen_before_tx_s=self.listen_before_tx_s if s is None else s,
        )


@dataclasses.dataclass
class Session:
    """A loaded, validated session (see module docstring). Build with
    :func:`bench.hil.session_file.load_session`."""

    path: pathlib.Path
    name: str
    step_s: float
    event_log: pathlib.Path | None
    buses: dict[str, BusConfig]
    nodes: dict[str, NodeConfig]
    ecus: dict[str, EcuConfig]
    #: plant component -> the ECU that replaces it, or None (simulated)
    plant_sources: dict[str, str | None]
    bench_db: ProtectedDatabase

    # -- what runs where ----------------------------------------------------------------------
    def external_ecus(self) -> list[EcuConfig]:
        """ECUs that replace a plant component, in component order (battery, motor)."""
        return [self.ecus[n] for n in self.plant_sources.values() if n is not None]

    def make_adapters(self) -> list[ExternalBms | ExternalInverter]:
        """The plant node's :class:`~bench.hil.adapters.ExternalBms` / :class:`~bench.hil.adapters.ExternalInverter` adapters."""
        from bench.hil.adapters import ExternalBms, ExternalInverter

        out: list[ExternalBms | ExternalInverter] = []
        for e in self.external_ecus():
            cls = ExternalBms if e.kind == "bms" else ExternalInverter
            out.append(cls(e.db, ecu=e.name, signals=e.signals, receive=e.receive, cfg=e.monitors))
        return out

    def make_hil_node(self, tx: TxGuard | None, *, log: EventLog | None = None) -> HilNode | None:
        """The plant node's :class:`~bench.hil.adapters.HilNode` for this session (None: no external ECU).

        :param tx: the plant node's transmit guard (allow-list :meth:`allow_list` ``("plant")``).
        :param log: event log (default :meth:`open_event_log`).
        """
        from bench.hil.adapters import HilNode

        adapters = self.make_adapters()
        if not adapters:
            return None
        return HilNode(
            adapters,
            self.bench_db,
            tx,
            recover_s=self.recover_s(),
            log=log if log is not None else self.open_event_log(),
            step_s=self.step_s,
        )

    def recover_s(self) -> float:
        """Healthy time before leaving the safe state: the longest any external ECU asks for [s]."""
        return max((e.recover_s for e in self.external_ecus()), default=1.0)

    def open_event_log(self) -> EventLog:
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

    def pick_node(self, kind: str, name: str | None, what: str) -> NodeConfig:
        """The node ``name`` of ``kind`` (``"plant"``, ``"ecu"`` ...), or the only one of that kind
        when ``name`` is None; ``what`` names the kind in messages ("plant", "emulator").

        :raises SessionError: no such node, or several without ``name`` (naming those there are).
        """
        of_kind = [n for n in self.nodes.values() if n.kind == kind]
        names = ", ".join(n.name for n in of_kind) or "none"
        if name is None:
            if len(of_kind) != 1:
                raise SessionError(f"{self.path}: name the {what} node with --node ({what} nodes: {names})")
            return of_kind[0]
        found = self.nodes.get(name)
        if found is None or found.kind != kind:
            raise SessionError(f"{self.path}: no {what} node {name!r} ({what} nodes: {names})")
        return found

    def emulator_faults(self, node: str) -> list[FaultSpec]:
        """The faults emulator node ``node`` injects."""
        return list(self.nodes[node].faults)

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
            return frozenset([bench["BENCH_CMD"].frame_id]) if node.commands else frozenset()
        if k == "ecu" and node.db is not None and node.emulate is not None:
            return frozenset(pm.frame_id for pm in node.db.sent_by(ECU_NODE[node.emulate]))
        return frozenset()  # recorder; replay is special

    def external_ids(self, bus: str) -> frozenset[int]:
        """Ids the real (not emulated) external ECUs send on ``bus``: no bench node may send them."""
        ids: set[int] = set()
        for e in self.ecus.values():
            if e.bus == bus and e.emulated_by is None:
                ids.update(pm.frame_id for pm in e.db.sent_by(ECU_NODE[e.kind]))
        return frozenset(ids)

    def owned_ids(self, bus: str) -> frozenset[int]:
        """Ids someone other than a replay owns on ``bus``: the real external ECUs' and every
        node's allow-list but a replay's (a replay must drop them from its recording)."""
        ids = set(self.external_ids(bus))
        for n in self.nodes.values():
            if n.bus == bus and n.kind != "replay":
                ids.update(self._own_ids(n))
        return frozenset(ids)

    def replay_excluded_ids(self, node: str) -> frozenset[int]:
        """Ids a replay node must drop from its recording: everything others own on its bus."""
        return self.owned_ids(self.nodes[node].bus)

    def allow_list(self, node: str, recording_ids: Iterable[int] | None = None) -> frozenset[int]:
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

    def tx_policy(self, node: str, recording_ids: Iterable[int] | None = None) -> TxPolicy:
        """:meth:`allow_list` with the safety flags of the node's bus."""
        n = self.nodes[node]
        b = self.buses[n.bus]
        return TxPolicy(self.allow_list(node, recording_ids), b.listen_only, b.allow_tx, b.listen_before_tx_s)

    def first_conflict(self) -> tuple[str, int, str] | None:
        """The first id two transmitters on one bus would send: ``(node, id, who sends it already)``, or None."""
        for bname in self.buses:
            owners: dict[int, str] = {i: f"external ECU on bus {bname}" for i in self.external_ids(bname)}
            for n in self.nodes.values():
                if n.bus != bname or n.kind == "replay":
                    continue
                for i in sorted(self._own_ids(n)):
                    if i in owners:
                        return n.name, i, owners[i]
                    owners[i] = f"node {n.name}"
        return None


def emulator_class(kind: str) -> type[BmsEmulator] | type[InverterEmulator]:
    """The emulator class for an ECU kind (``bms`` or ``inverter``)."""
    if kind == "bms":
        from bench.ecu.bms import BmsEmulator

        return BmsEmulator
    from bench.ecu.inverter import InverterEmulator

    return InverterEmulator
