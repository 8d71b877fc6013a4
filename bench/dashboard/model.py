"""The dashboard's state: fed with received frames, read as immutable snapshots.

:class:`DashboardModel` is pure state, no I/O: the live loop (or a test) drains the
receive queue and calls :meth:`DashboardModel.feed` for every frame, then asks for a
:meth:`DashboardModel.snapshot` at its own rate and hands it to the renderer. Time is the
frames' own timestamps (and the ``now`` a caller passes), so a model fed the same frames
gives the same snapshot.

What ``feed`` does per frame is small (the bus may carry thousands of frames a second):
bus-load and rate accounting, keeping the newest frame of each id, and for bench frames
(``dbc/bench.dbc``) the checksum and alive-counter check of :mod:`bench.codec.protected`. A bench
frame with a bad checksum or length is counted and its content discarded. Signals of the
vehicle's and any extra DBC are decoded lazily: only the newest frame of an id, only when a
snapshot or a history sample needs it. The logged battery energy (∫ V·I dt) is the one
quantity integrated per frame.
"""

from __future__ import annotations

import collections
import dataclasses
import math
from collections.abc import Iterable, Mapping
from typing import Any

import can

from bench.bus.load import BusLoadMeter, Stuffing
from bench.core.errors import DatabaseError, DecodeError

#: What FaultFlags bits mean in every BENCH_STATUS_* frame (dbc/bench.dbc).
FAULT_BITS = {0: "input timeout", 1: "counter", 2: "checksum", 3: "range", 4: "ECU watchdog", 5: "overrun"}
#: StaleMask bits of BENCH_FEXT: which estimator input is stale.
STALE_BITS = {0: "speed", 1: "brake", 2: "torque", 3: "clutch"}
#: Status frames of the bench's nodes: message name → node label.
STATUS_MESSAGES = {
    "BENCH_STATUS_REPLAY": "replay",
    "BENCH_STATUS_EST": "estimator",
    "BENCH_STATUS_PLANT": "plant",
    "BENCH_STATUS_SESSION": "session",
}
HEALTH_MESSAGES = {"BENCH_HEALTH_PLANT": "plant", "BENCH_HEALTH_EST": "estimator"}
#: A node whose status frame is older than this many cycle times is shown as silent
#: (opendbc's CANParser times a message out at 10× its period).
SILENT_CYCLES = 10

# Quantity → candidate sources in priority order: ("bench", MESSAGE, SIGNAL) or
# ("role", PROFILE_ROLE). Units are the displayed ones; converters below.
QUANTITIES: dict[str, tuple[str, tuple[tuple[str, ...], ...]]] = {
    "speed_logged_kmh": (
        "km/h",
        (("role", "speed"), ("bench", "BENCH_FEXT", "VehSpdRef"), ("bench", "BENCH_DRIVER", "VehSpdRef")),
    ),
    "speed_sim_kmh": ("km/h", (("bench", "BENCH_DRIVER", "VehSpdSim"),)),
    "f_ext_n": ("N", (("bench", "BENCH_FEXT", "FExt"),)),
    "t_ext_nm": ("Nm", (("bench", "BENCH_FEXT", "TExt"),)),
    "f_ext_valid": ("", (("bench", "BENCH_FEXT", "FExtValid"),)),
    "stale_mask": ("", (("bench", "BENCH_FEXT", "StaleMask"),)),
    "distance_km": ("km", (("bench", "BENCH_SOC", "Distance"),)),
    "mass_est_kg": ("kg", (("bench", "BENCH_ROADLOAD_MG", "MassEst"),)),
    "mass_valid": ("", (("bench", "BENCH_ROADLOAD_MG", "MassValid"),)),
    "grade_est_pct": ("%", (("bench", "BENCH_ROADLOAD_MG", "GradeEst"),)),
    "grade_valid": ("", (("bench", "BENCH_ROADLOAD_MG", "GradeValid"),)),
    "motor_trq_nm": ("Nm", (("bench", "BENCH_MOTOR", "MotorTrq"),)),
    "motor_trq_req_nm": ("Nm", (("bench", "BENCH_MOTOR", "MotorTrqReq"),)),
    "motor_spd_rpm": ("rpm", (("bench", "BENCH_MOTOR", "MotorSpd"),)),
    "motor_trq_logged_nm": ("Nm", (("role", "motor_torque"), ("role", "prop_torque"))),
    "throttle_pct": ("%", (("bench", "BENCH_DRIVER", "ThrottlePos"),)),
    "brake_pct": ("%", (("bench", "BENCH_DRIVER", "BrakePos"),)),
    "brake_pressure_bar": ("bar", (("role", "brake_pressure"),)),
    "soc_sim_pct": ("%", (("bench", "BENCH_SOC", "SocSim"),)),
    "soc_logged_pct": ("%", (("bench", "BENCH_AUX", "SocLogged"), ("role", "soc"), ("role", "dod"))),
    "batt_current_a": ("A", (("bench", "BENCH_BATT", "BattCurrent"),)),
    "batt_voltage_v": ("V", (("bench", "BENCH_BATT", "BattVoltage"),)),
    "batt_power_kw": ("kW", (("bench", "BENCH_BATT", "BattPower"),)),
    "batt_current_logged_a": ("A", (("bench", "BENCH_AUX", "BattCurrLogged"), ("role", "batt_current"))),
    "batt_voltage_logged_v": ("V", (("bench", "BENCH_AUX", "BattVoltLogged"), ("role", "batt_voltage"))),
    "energy_used_kwh": ("kWh", (("bench", "BENCH_SOC", "EnergyUsed"),)),
    # an external BMS in the loop (names of the shipped dbc/ecu_bms.dbc; --bms-soc for others)
    "soc_bms_pct": ("%", (("dbc", "BMS_Status", "SOC"),)),
    "bms_max_dis_kw": ("kW", (("dbc", "BMS_Limits", "MaxDischargePower"),)),
    "bms_max_chg_kw": ("kW", (("dbc", "BMS_Limits", "MaxChargePower"),)),
}
#: Quantities kept as a history for sparklines.
HISTORY_KEYS = (
    "speed_logged_kmh",
    "speed_sim_kmh",
    "f_ext_n",
    "motor_trq_nm",
    "soc_sim_pct",
    "soc_logged_pct",
    "batt_power_kw",
)

_PCT_OF_UNIT = {"throttle_pct": 100.0, "brake_pct": 100.0}


def _speed_to_kmh(unit: str) -> float:
    u = (unit or "").strip().lower().replace(" ", "")
    return {"m/s": 3.6, "mps": 3.6, "mph": 1.609344, "mi/h": 1.609344}.get(u, 1.0)


@dataclasses.dataclass(frozen=True)
class Reading:
    """One displayed value: ``value`` in ``unit``; ``stale`` when its frame is older than
    ``stale_after_s``; ``source`` names the message and signal it came from."""

    value: float
    unit: str
    age_s: float
    stale: bool
    source: str


@dataclasses.dataclass(frozen=True)
class IdRow:
    """One arbitration id on the bus."""

    frame_id: int
    is_extended: bool
    name: str | None
    fps: float
    count: int
    dlc: int
    data_hex: str
    signals: str
    age_s: float
    bad: int = 0

    @property
    def id_text(self) -> str:
        return f"{self.frame_id:08X}" if self.is_extended else f"{self.frame_id:03X}"


@dataclasses.dataclass(frozen=True)
class BusSnapshot:
    total_fps: float
    load_pct: float
    bitrate: float
    data_bitrate: float
    stuffing: str
    frames_total: int
    error_frames: int
    unknown_ids: tuple[str, ...]
    unknown_frames: int
    rows: tuple[IdRow, ...]


@dataclasses.dataclass(frozen=True)
class NodeHealth:
    """A bench node as its status (and health) frames describe it."""

    node: str
    state: str
    faults: tuple[str, ...]
    lateness_us: float | None
    misses: int | None
    watchdog: str
    age_s: float
    silent: bool
    counter_errors: int
    checksum_errors: int
    step_p99_us: float | None = None
    late_steps: int | None = None

    @property
    def bad(self) -> bool:
        """True when the node needs the operator's attention (highlighted)."""
        return (
            bool(self.faults) or self.silent or self.state in ("SAFE", "FAULT") or self.watchdog in ("WARN", "EXPIRED")
        )


@dataclasses.dataclass(frozen=True)
class OperatorState:
    """What the operator did from this dashboard (set by the live loop)."""

    listen_only: bool = False
    paused: bool = False
    last_command: str = ""
    last_command_at: float | None = None
    note: str = ""


@dataclasses.dataclass(frozen=True)
class Snapshot:
    """Everything the renderer draws, at time ``now`` [s, frame timeline]."""

    now: float
    elapsed_s: float
    values: Mapping[str, Reading]
    history: Mapping[str, tuple[float, ...]]
    history_s: float
    kwh_per_100km: float | None
    energy_logged_kwh: float | None
    bus: BusSnapshot
    nodes: tuple[NodeHealth, ...]
    est_valid: bool | None
    stale_inputs: tuple[str, ...]
    bench_frames: int
    bench_bad_frames: int
    bench_counter_errors: int
    operator: OperatorState
    title: str = "xev-bench"

    @property
    def has_bench(self) -> bool:
        """True once any bench frame or a vehicle signal was seen (else a plain bus monitor)."""
        return self.bench_frames > 0 or any(r.source.startswith("role:") for r in self.values.values())

    def get(self, key: str) -> Reading | None:
        return self.values.get(key)


class _IdState:
    __slots__ = (
        "frame_id",
        "is_extended",
        "name",
        "message",
        "count",
        "times",
        "last",
        "bad",
        "decoded_for",
        "decoded",
    )

    def __init__(self, frame_id: int, is_extended: bool, name: str | None, message: Any) -> None:
        self.frame_id = frame_id
        self.is_extended = is_extended
        self.name = name
        self.message = message
        self.count = 0
        self.times: collections.deque[float] = collections.deque()
        self.last: can.Message | None = None
        self.bad = 0
        self.decoded_for: bytes | None = None
        self.decoded: dict[str, float] = {}


class DashboardModel:
    """State of the dashboard, fed frame by frame (see module docstring).

    :param dbs: cantools databases to decode with (an extra ``--dbc``, an ECU's DBC).
    :param profile: a logged-vehicle profile (``.db``, ``.signals[role]`` with ``.message``,
        ``.signal``) whose roles (speed, soc, batt_current …) feed the "logged" readings.
    :param bench_codec: :class:`bench.codec.frames.BenchCodec` for the bench's own frames
        (default: one on ``dbc/bench.dbc``); ``False`` to treat the bus as foreign only.
    :param bitrate: nominal bitrate for bus load [bit/s]; ``data_bitrate`` for CAN FD BRS.
    :param stuffing: stuff-bit rule for bus load (default worst case).
    :param window_s: rate and bus-load window [s].
    :param history_s: sparkline span [s]; ``sample_s`` its sample period [s].
    :param stale_after_s: a reading older than this is shown as stale [s].
    :param bms_soc: ``MESSAGE.SIGNAL`` of an external BMS's SOC [%] in one of ``dbs``
        (default: ``BMS_Status.SOC`` of ``dbc/ecu_bms.dbc`` when loaded).
    :raises DatabaseError: ``bms_soc`` names a message or signal no database has.
    """

    def __init__(
        self,
        *,
        dbs: Iterable[Any] = (),
        profile: Any = None,
        bench_codec: Any = None,
        bitrate: float = 500_000,
        data_bitrate: float | None = None,
        stuffing: Stuffing | str = Stuffing.WORST,
        window_s: float = 1.0,
        history_s: float = 60.0,
        sample_s: float = 0.5,
        stale_after_s: float = 2.0,
        title: str = "xev-bench",
        bms_soc: str | None = None,
    ) -> None:
        from bench.codec.frames import BenchCodec
        from bench.codec.protected import CounterChecker

        if bench_codec is None:
            bench_codec = BenchCodec()
        self.codec = bench_codec or None
        self.counters = CounterChecker()
        self.meter = BusLoadMeter(bitrate, data_bitrate, window_s, stuffing)
        self.window_s = float(window_s)
        self.history_s = float(history_s)
        self.sample_s = float(sample_s)
        self.stale_after_s = float(stale_after_s)
        self.title = title
        self.profile = profile
        self.operator = OperatorState()
        # (frame_id, extended) → (database name, cantools message); bench first, then the
        # vehicle's, then extras: the first database to define an id decodes it.
        self._messages: dict[tuple[int, bool], tuple[str, Any]] = {}
        dbs = list(dbs)
        if self.codec is not None:
            self._add_db("bench", self.codec.db)
        if profile is not None:
            self._add_db("vehicle", profile.db)
        for i, db in enumerate(dbs):
            self._add_db(f"dbc{i + 1}", db)
        self._by_name: dict[str, tuple[int, bool]] = {}
        for key, (_, m) in self._messages.items():
            self._by_name.setdefault(m.name, key)
        self.quantities = dict(QUANTITIES)
        if bms_soc is not None:
            self.quantities["soc_bms_pct"] = ("%", (("dbc", *self._checked_signal(bms_soc, "--bms-soc")),))
        self._roles: dict[str, tuple[tuple[int, bool], str, float, float]] = {}
        if profile is not None:
            for role, ref in profile.signals.items():
                msg = profile.db.get_message_by_name(ref.message)
                sig = msg.get_signal_by_name(ref.signal)
                self._roles[role] = (
                    (int(msg.frame_id), bool(msg.is_extended_frame)),
                    sig.name,
                    *self._role_scale(role, sig),
                )
        self._ids: dict[tuple[int, bool], _IdState] = {}
        self.bench_frames = 0
        self.bench_bad: collections.Counter[str] = collections.Counter()
        self.bench_values: dict[str, tuple[float, dict[str, float]]] = {}
        self.unknown_frames = 0
        self.t_first: float | None = None
        self._history: dict[str, collections.deque[float]] = {
            k: collections.deque(maxlen=max(2, int(round(history_s / sample_s)))) for k in HISTORY_KEYS
        }
        self._next_sample: float | None = None
        # logged battery energy ∫ V·I dt [J] from the logged current and voltage
        self._e_logged_j: float | None = None
        self._p_logged_prev: tuple[float, float] | None = None
        self._energy_ids = self._logged_power_ids()
        self._distance_base_km = 0.0
        self._energy_base_kwh = 0.0

    # ------------------------------------------------------------------ set-up

    def _add_db(self, label: str, db: Any) -> None:
        for m in db.messages:
            key = (int(m.frame_id), bool(m.is_extended_frame))
            self._messages.setdefault(key, (label, m))

    def _checked_signal(self, ref: str, what: str) -> tuple[str, str]:
        msg_name, _, sig_name = ref.partition(".")
        key = self._by_name.get(msg_name)
        if key is None or not sig_name:
            raise DatabaseError(
                f"{what} {ref!r}: expected MESSAGE.SIGNAL of a loaded DBC; messages: "
                f"{', '.join(sorted(self._by_name)) or 'none'}"
            )
        message = self._messages[key][1]
        if sig_name not in {sg.name for sg in message.signals}:
            raise DatabaseError(
                f"{what} {ref!r}: {msg_name} has no signal {sig_name!r}; it has: "
                f"{', '.join(sg.name for sg in message.signals)}"
            )
        return msg_name, sig_name

    @staticmethod
    def _role_scale(role: str, sig: Any) -> tuple[float, float]:
        """(factor, offset) turning a profile signal into the dashboard's unit."""
        if role == "speed":
            return _speed_to_kmh(sig.unit), 0.0
        if role in ("soc", "dod"):
            frac = sig.maximum is not None and float(sig.maximum) <= 1.0 and (sig.unit or "") != "%"
            f = 100.0 if frac else 1.0
            return (-f, 100.0) if role == "dod" else (f, 0.0)
        return 1.0, 0.0

    def _logged_power_ids(self) -> frozenset[tuple[int, bool]]:
        ids = set()
        for key in ("batt_current_logged_a", "batt_voltage_logged_v"):
            for src in self.quantities[key][1]:
                fid = self._source_id(src)
                if fid is not None:
                    ids.add(fid)
        return frozenset(ids)

    def _source_id(self, src: tuple[str, ...]) -> tuple[int, bool] | None:
        if src[0] == "role":
            r = self._roles.get(src[1])
            return r[0] if r else None
        if self.codec is None:
            return None
        try:
            return (self.codec.frame_id(src[1]), False)
        except DecodeError:
            return None

    # ------------------------------------------------------------------ feeding

    def feed(self, msg: can.Message) -> None:
        """Account for one received frame (called from the loop that drains the queue)."""
        ts = float(msg.timestamp)
        if self.t_first is None:
            self.t_first = ts
            self._next_sample = ts
        self.meter.add(msg)
        if msg.is_error_frame:
            return
        key = (int(msg.arbitration_id), bool(msg.is_extended_id))
        st = self._ids.get(key)
        if st is None:
            label_msg = self._messages.get(key)
            st = _IdState(key[0], key[1], label_msg[1].name if label_msg else None, label_msg[1] if label_msg else None)
            self._ids[key] = st
        st.count += 1
        times = st.times
        times.append(ts)
        while times[0] <= ts - self.window_s:  # bounded even when no snapshot is taken
            times.popleft()
        st.last = msg
        if st.message is None:
            self.unknown_frames += 1
        elif self.codec is not None and not key[1] and self.codec.knows(key[0]):
            self._feed_bench(st, msg, ts)
        if key in self._energy_ids:
            self._integrate_logged_power(ts)
        if self._next_sample is not None and ts >= self._next_sample:
            self._sample(ts)
            self._next_sample = (math.floor(ts / self.sample_s) + 1) * self.sample_s

    def feed_all(self, msgs: Iterable[can.Message]) -> int:
        """Feed every frame of ``msgs``; returns how many."""
        n = 0
        for m in msgs:
            self.feed(m)
            n += 1
        return n

    def _feed_bench(self, st: _IdState, msg: can.Message, ts: float) -> None:
        self.bench_frames += 1
        assert self.codec is not None  # feed() sends only the codec's own ids here
        try:
            name, values = self.codec.decode(msg)
        except DecodeError as exc:
            st.bad += 1
            self.bench_bad["checksum" if "checksum" in str(exc) else "length"] += 1
            self.bench_bad[f"{st.name}:bad"] += 1
            return
        counter = values.get("AliveCounter")
        if counter is not None:
            self.counters.check(name, int(counter))
        if name == "BENCH_SOC":
            self._check_counter_restart(values)
        self.bench_values[name] = (ts, values)
        st.decoded_for = bytes(msg.data)
        st.decoded = values

    def _check_counter_restart(self, values: Mapping[str, float]) -> None:
        # after ResetEnergy the plant restarts EnergyUsed (and maybe Distance) from zero;
        # seeing that, the dashboard's own baselines go back to zero as well
        d, e = values.get("Distance"), values.get("EnergyUsed")
        if d is not None and d < self._distance_base_km - 0.005:
            self._distance_base_km = 0.0
        if e is not None and e < self._energy_base_kwh - 0.01 and abs(e) < 0.05:
            self._energy_base_kwh = 0.0

    def _decoded(self, st: _IdState) -> dict[str, float]:
        """Signals of the newest good frame of ``st`` (decoded at most once per payload)."""
        if st.last is None or st.message is None:
            return {}
        if self.codec is not None and not st.is_extended and self.codec.knows(st.frame_id):
            return st.decoded  # verified in feed; a bad frame keeps the previous good values
        data = bytes(st.last.data)
        if st.decoded_for != data:
            try:
                st.decoded = st.message.decode(data, decode_choices=False, allow_truncated=False)
            except Exception:  # wrong length or a value cantools rejects: count, keep the last good
                st.bad += 1
                st.decoded_for = data
                return st.decoded
            st.decoded_for = data
        return st.decoded

    def _read_source(self, src: tuple[str, ...]) -> tuple[float, float, str] | None:
        """(value in the dashboard's unit, timestamp, source text) or None."""
        if src[0] == "role":
            r = self._roles.get(src[1])
            if r is None:
                return None
            key, sig, factor, offset = r
            st = self._ids.get(key)
            if st is None or st.last is None:
                return None
            v = self._decoded(st).get(sig)
            if v is None:
                return None
            return float(v) * factor + offset, float(st.last.timestamp), f"role:{src[1]} {st.name}.{sig}"
        if src[0] == "dbc":
            dbc_key = self._by_name.get(src[1])
            st = self._ids.get(dbc_key) if dbc_key is not None else None
            if st is None or st.last is None:
                return None
            v = self._decoded(st).get(src[2])
            if v is None:
                return None
            return float(v), float(st.last.timestamp), f"{src[1]}.{src[2]}"
        got = self.bench_values.get(src[1])
        if got is None or src[2] not in got[1]:
            return None
        return float(got[1][src[2]]), got[0], f"{src[1]}.{src[2]}"

    def _value(self, key: str) -> tuple[float, float, str] | None:
        for src in self.quantities[key][1]:
            got = self._read_source(src)
            if got is not None and not (isinstance(got[0], float) and math.isnan(got[0])):
                v, ts, text = got
                return v * _PCT_OF_UNIT.get(key, 1.0), ts, text
        return None

    def _integrate_logged_power(self, ts: float) -> None:
        i = self._value("batt_current_logged_a")
        u = self._value("batt_voltage_logged_v")
        if i is None or u is None:
            return
        p_w = i[0] * u[0]
        if self._p_logged_prev is not None:
            t0, p0 = self._p_logged_prev
            dt = ts - t0
            if 0 < dt < 5.0:  # a longer gap is a pause in the log, not energy
                self._e_logged_j = (self._e_logged_j or 0.0) + 0.5 * (p0 + p_w) * dt
        elif self._e_logged_j is None:
            self._e_logged_j = 0.0
        self._p_logged_prev = (ts, p_w)

    def _sample(self, ts: float) -> None:
        for k, hist in self._history.items():
            got = self._value(k)
            hist.append(got[0] if got is not None and ts - got[1] <= self.stale_after_s else math.nan)

    # ------------------------------------------------------------------ operator

    def reset_energy(self) -> None:
        """Start the kWh/100 km and logged-energy counters again (after a ResetEnergy command)."""
        d = self._value("distance_km")
        e = self._value("energy_used_kwh")
        self._distance_base_km = d[0] if d else 0.0
        self._energy_base_kwh = e[0] if e else 0.0
        self._e_logged_j = 0.0 if self._e_logged_j is not None else None

    def set_operator(self, **changes: Any) -> None:
        """Update what the operator state shows (``paused``, ``last_command`` …)."""
        self.operator = dataclasses.replace(self.operator, **changes)

    # ------------------------------------------------------------------ snapshot

    def snapshot(self, now: float | None = None) -> Snapshot:
        """An immutable picture of the state at ``now`` [s] (default: the newest frame's time)."""
        if now is None:
            now = self.meter.last_ts if self.meter.last_ts is not None else 0.0
        values: dict[str, Reading] = {}
        for key, (unit, _) in self.quantities.items():
            got = self._value(key)
            if got is not None:
                v, ts, src = got
                age = max(0.0, now - ts)
                values[key] = Reading(v, unit, age, age > self.stale_after_s, src)
        kwh100 = self._kwh_per_100km(values)
        nodes = self._nodes(now)
        valid = values.get("f_ext_valid")
        stale = values.get("stale_mask")
        stale_inputs = tuple(name for bit, name in STALE_BITS.items() if stale and int(stale.value) >> bit & 1)
        e_logged = None if self._e_logged_j is None else self._e_logged_j / 3.6e6
        return Snapshot(
            now=now,
            elapsed_s=0.0 if self.t_first is None else max(0.0, now - self.t_first),
            values=values,
            history={k: tuple(v) for k, v in self._history.items()},
            history_s=self.history_s,
            kwh_per_100km=kwh100,
            energy_logged_kwh=e_logged,
            bus=self._bus(now),
            nodes=nodes,
            est_valid=None if valid is None else bool(valid.value) and not valid.stale,
            stale_inputs=stale_inputs,
            bench_frames=self.bench_frames,
            bench_bad_frames=sum(v for k, v in self.bench_bad.items() if ":" not in k),
            bench_counter_errors=sum(self.counters.stuck.values()) + sum(self.counters.skipped.values()),
            operator=self.operator,
            title=self.title,
        )

    def _kwh_per_100km(self, values: Mapping[str, Reading]) -> float | None:
        d, e = values.get("distance_km"), values.get("energy_used_kwh")
        if d is None or e is None:
            return None
        dist = d.value - self._distance_base_km
        if dist < 0.1:  # below 100 m the ratio is noise
            return None
        return 100.0 * (e.value - self._energy_base_kwh) / dist

    def _bus(self, now: float) -> BusSnapshot:
        start = now - self.window_s
        rows = []
        unknown = []
        for key in sorted(self._ids, key=lambda k: (k[1], k[0])):
            st = self._ids[key]
            times = st.times
            while times and times[0] <= start:
                times.popleft()
            last = st.last
            if st.message is None:
                unknown.append(f"{key[0]:08X}" if key[1] else f"{key[0]:03X}")
            sigs = ""
            if st.message is not None:
                dec = self._decoded(st)
                parts = []
                for s in st.message.signals:
                    if s.name in ("AliveCounter", "Checksum") or s.name not in dec:
                        continue
                    v = dec[s.name]
                    choice = s.choices.get(int(v)) if s.choices and float(v).is_integer() else None
                    text = str(choice) if choice is not None else _fmt_num(v)
                    parts.append(f"{s.name}={text}{(' ' + s.unit) if s.unit and choice is None else ''}")
                sigs = ", ".join(parts)
            rows.append(
                IdRow(
                    key[0],
                    key[1],
                    st.name,
                    len(times) / self.window_s,
                    st.count,
                    len(last.data) if last is not None else 0,
                    bytes(last.data).hex(" ").upper() if last is not None else "",
                    sigs,
                    max(0.0, now - float(last.timestamp)) if last is not None else math.inf,
                    st.bad,
                )
            )
        return BusSnapshot(
            total_fps=self.meter.frames_per_s(now),
            load_pct=self.meter.load_pct(now),
            bitrate=self.meter.bitrate,
            data_bitrate=self.meter.data_bitrate,
            stuffing=self.meter.stuffing.value,
            frames_total=self.meter.frames_total,
            error_frames=self.meter.error_frames,
            unknown_ids=tuple(unknown),
            unknown_frames=self.unknown_frames,
            rows=tuple(rows),
        )

    def _nodes(self, now: float) -> tuple[NodeHealth, ...]:
        if self.codec is None:
            return ()
        out = []
        health_by_node = {node: self.bench_values.get(name) for name, node in HEALTH_MESSAGES.items()}
        for name, node in STATUS_MESSAGES.items():
            got = self.bench_values.get(name)
            if got is None:
                continue
            ts, v = got
            msg = self.codec.db.get_message_by_name(name)
            cycle_s = (msg.cycle_time or 100) / 1000.0
            age = max(0.0, now - ts)
            state = _choice(msg, "NodeState", v.get("NodeState"))
            wd = _choice(msg, "WatchdogState", v.get("WatchdogState"))
            flags = int(v.get("FaultFlags", 0))
            faults = tuple(FAULT_BITS.get(b, f"bit {b}") for b in range(8) if flags >> b & 1)
            cerr = self.counters.stuck.get(name, 0) + self.counters.skipped.get(name, 0)
            h = health_by_node.get(node)
            out.append(
                NodeHealth(
                    node=node,
                    state=state,
                    faults=faults,
                    lateness_us=v.get("StepLateness"),
                    misses=None if v.get("DeadlineMisses") is None else int(v["DeadlineMisses"]),
                    watchdog=wd,
                    age_s=age,
                    silent=age > SILENT_CYCLES * cycle_s,
                    counter_errors=cerr,
                    checksum_errors=self.bench_bad.get(f"{name}:bad", 0),
                    step_p99_us=h[1].get("StepTimeP99") if h else None,
                    late_steps=int(h[1]["LateSteps"]) if h and "LateSteps" in h[1] else None,
                )
            )
        return tuple(out)


def _choice(msg: Any, signal: str, value: float | None) -> str:
    if value is None:
        return "?"
    try:
        choices = msg.get_signal_by_name(signal).choices or {}
    except KeyError:
        choices = {}
    c = choices.get(int(value))
    return str(c) if c is not None else str(int(value))


def _fmt_num(v: Any) -> str:
    if isinstance(v, float):
        if v.is_integer() and abs(v) < 1e9:
            return str(int(v))
        return f"{v:.4g}" if abs(v) < 1e5 else f"{v:.0f}"
    return str(v)
