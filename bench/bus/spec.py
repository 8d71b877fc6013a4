"""Opening buses from one spec, the same for every command.

A bus spec is one of:

* ``vcan0``, ``can0``, ``slcan0`` … — a SocketCAN network interface (no colon);
* ``virtual:NAME`` — python-can's in-process virtual bus ``NAME``;
* ``socketcand:HOST:PORT[:CHANNEL]`` — a socketcand server (``bench hub``, ``bench run
  --serve``, linux-can's socketcand): python-can's ``socketcand`` interface with ``host`` and
  ``port``; the channel defaults to ``can0`` (``[::1]:29536`` for an IPv6 host);
* ``INTERFACE:CHANNEL`` — any other python-can interface (``pcan:PCAN_USBBUS1``,
  ``kvaser:0``, ``vector:0``, ``slcan:/dev/ttyACM0``, ``gs_usb:0`` …); the channel is
  everything after the first colon.

With no spec at all, python-can's own configuration decides (the ``can.rc`` dict,
``~/.canrc``, ``CAN_INTERFACE``/``CAN_CHANNEL``/``CAN_BITRATE``), so users keep
the set-up they already have. python-can's own spellings ``-i/--interface`` and
``-c/--channel`` name the same bus (``-i socketcan -c vcan0`` is ``--bus vcan0``, see
:func:`spec_from_flags`), and ``--bus-kwargs key=value ...`` passes extra keyword
arguments to ``can.Bus`` (:func:`parse_bus_kwargs`). An unknown interface or a device that cannot be
opened raises :class:`~bench.core.errors.BusError` (one line, exit 2).
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Sequence
from typing import Any

import can

from bench.core.errors import BusError

#: Interfaces that never reach a wire: safe to transmit on without --allow-tx.
SIMULATED_INTERFACES = frozenset({"virtual"})


@dataclasses.dataclass(frozen=True)
class BusSpec:
    """A parsed bus spec: python-can interface name, channel and extra kwargs."""

    interface: str
    channel: str
    kwargs: tuple[tuple[str, Any], ...] = ()

    @property
    def is_virtual(self) -> bool:
        """True for python-can's in-process virtual bus."""
        return self.interface in SIMULATED_INTERFACES

    @property
    def is_vcan(self) -> bool:
        """True for a SocketCAN virtual device (``vcan*``): a kernel bus with no wire."""
        return self.interface == "socketcan" and self.channel.startswith("vcan")

    @property
    def is_real(self) -> bool:
        """True when frames sent here may reach physical ECUs."""
        return not (self.is_virtual or self.is_vcan)

    def __str__(self) -> str:
        if self.interface == "socketcan":
            return self.channel
        kw = dict(self.kwargs)
        if self.interface == "socketcand" and "host" in kw:
            host = f"[{kw['host']}]" if ":" in str(kw["host"]) else kw["host"]
            return f"socketcand:{host}:{kw.get('port')}:{self.channel}"
        return f"{self.interface}:{self.channel}"


def parse_bus_spec(spec: str | None) -> BusSpec:
    """Parse ``spec`` into a :class:`BusSpec`; ``None`` reads python-can's configuration.

    :raises BusError: the interface is unknown or no bus is configured.
    """
    if spec is None or spec == "":
        try:
            cfg = dict(can.util.load_config())
        except (can.CanInterfaceNotImplementedError, ValueError) as exc:
            raise BusError(
                f"no usable bus in python-can's configuration (can.rc, CAN_INTERFACE, ~/.canrc): {exc}"
            ) from None
        interface = cfg.pop("interface", None)
        channel = cfg.pop("channel", None)
        if not interface or channel is None:
            raise BusError(
                "no bus given: pass --bus SPEC (e.g. vcan0, virtual:demo, pcan:PCAN_USBBUS1) "
                "or configure python-can (can.rc, CAN_INTERFACE and CAN_CHANNEL, ~/.canrc)"
            )
        keep = ("bitrate", "fd", "data_bitrate") + (("host", "port") if interface == "socketcand" else ())
        extra = tuple(sorted((k, v) for k, v in cfg.items() if k in keep))
        return _checked(BusSpec(str(interface), str(channel), extra))
    spec = spec.strip()
    if ":" not in spec:
        return BusSpec("socketcan", spec)
    interface, channel = spec.split(":", 1)
    interface = interface.strip().lower()
    if not channel:
        raise BusError(f"bus spec {spec!r}: no channel after '{interface}:'")
    if interface == "socketcand":
        return _socketcand(spec, channel)
    return _checked(BusSpec(interface, channel))


#: The channel a ``socketcand:HOST:PORT`` spec opens (``bench hub``'s default channel).
SOCKETCAND_CHANNEL = "can0"


def _socketcand(spec: str, rest: str) -> BusSpec:
    """``HOST:PORT[:CHANNEL]`` (``[v6]:PORT[:CHANNEL]``) of a socketcand spec."""
    if rest.startswith("["):
        host, sep, tail = rest[1:].partition("]")
        parts = tail[1:].split(":") if sep and tail.startswith(":") else []
        if not sep or not parts:
            raise BusError(f"bus spec {spec!r}: expected socketcand:[IPV6]:PORT[:CHANNEL]")
    else:
        host, *parts = rest.split(":")
    if not host or not parts or len(parts) > 2 or not parts[0].isdigit() or not 0 < int(parts[0]) < 65536:
        raise BusError(
            f"bus spec {spec!r}: expected socketcand:HOST:PORT[:CHANNEL], e.g. socketcand:127.0.0.1:29536 "
            f"(channel {SOCKETCAND_CHANNEL} when left out)"
        )
    channel = parts[1] if len(parts) == 2 and parts[1] else SOCKETCAND_CHANNEL
    return BusSpec("socketcand", channel, (("host", host), ("port", int(parts[0]))))


def spec_from_flags(spec: str | None, interface: str | None = None, channel: str | None = None) -> str | None:
    """The bus spec ``--bus SPEC`` or python-can's ``-i INTERFACE -c CHANNEL`` give.

    With only one of ``-i``/``-c`` the other comes from python-can's configuration
    (can.rc, ``CAN_INTERFACE``/``CAN_CHANNEL``, ~/.canrc), as in ``can.logger``.
    Neither: ``spec`` (None reads python-can's configuration when the bus opens).

    :raises BusError: ``--bus`` and ``-i``/``-c`` name different buses, or the half
        that ``-i``/``-c`` leaves out is not configured.
    """
    if interface is None and channel is None:
        return spec
    given_flags = [f"-i {interface}" if interface is not None else "", f"-c {channel}" if channel is not None else ""]
    flags = " ".join(f for f in given_flags if f)
    if spec is not None:
        bs = parse_bus_spec(spec)
        if (interface is not None and interface.strip().lower() != bs.interface) or (
            channel is not None and channel.strip() != bs.channel
        ):
            raise BusError(f"--bus {spec} and {flags} name different buses: give one of them")
        return spec
    if interface is None or channel is None:
        given = {"interface": interface} if interface is not None else {"channel": channel}
        try:
            cfg = dict(can.util.load_config(config=given))
        except (can.CanInterfaceNotImplementedError, ValueError) as exc:
            if not (interface is None and '"None"' in str(exc)):  # not just "no interface configured"
                raise BusError(f"{flags}: python-can's configuration is not usable: {exc}") from None
            cfg = {}
        interface, channel = cfg.get("interface"), cfg.get("channel")
        if not interface or channel is None:
            missing = "-i INTERFACE" if not interface else "-c CHANNEL"
            raise BusError(
                f"{flags}: give {missing} too (or set it in python-can's configuration: can.rc, "
                "CAN_INTERFACE/CAN_CHANNEL, ~/.canrc)"
            )
    interface, channel = str(interface).strip().lower(), str(channel).strip()
    if not channel:
        raise BusError(f"{flags}: empty channel")
    return str(_checked(BusSpec(interface, channel)))


#: ``can.Bus`` arguments that have their own flag; ``--bus-kwargs`` refuses them.
_OWN_FLAG = {
    "interface": "-i/--interface",
    "bustype": "-i/--interface",
    "channel": "-c/--channel",
    "bitrate": "-b/--bitrate",
    "fd": "--fd",
    "data_bitrate": "--data-bitrate",
}
_KWARG = re.compile(r"^(?P<key>[_a-zA-Z][-_a-zA-Z0-9]*)=(?P<value>\S*)$")


def parse_bus_kwargs(items: Sequence[str] | None) -> tuple[tuple[str, Any], ...]:
    """Parse ``--bus-kwargs key=value ...`` as python-can's ``can.logger`` does: dashes in a key
    become underscores; values that look like ints, floats or ``true``/``false`` (any case)
    become those (:func:`can.util.cast_from_string`), anything else stays a string.

    :raises BusError: an item is not ``key=value``, repeats a key, or names an argument
        that has its own flag (``channel``, ``bitrate`` ...).
    """
    out: dict[str, Any] = {}
    for item in items or ():
        m = _KWARG.match(item)
        if m is None:
            raise BusError(
                f"--bus-kwargs {item!r}: expected KEY=VALUE, e.g. app_name=MyApp serial=1234 "
                "(put --bus-kwargs after the command's file arguments)"
            )
        key = m["key"].replace("-", "_")
        if key in _OWN_FLAG:
            raise BusError(f"--bus-kwargs {item!r}: use {_OWN_FLAG[key]} for {key}")
        if key in out:
            raise BusError(f"--bus-kwargs {item!r}: {key} given twice")
        out[key] = can.util.cast_from_string(m["value"])
    return tuple(out.items())


def _checked(bs: BusSpec) -> BusSpec:
    if bs.interface not in can.interfaces.VALID_INTERFACES:
        known = ", ".join(sorted(can.interfaces.VALID_INTERFACES))
        raise BusError(f"unknown CAN interface {bs.interface!r} (python-can knows: {known})")
    return bs


def open_bus(
    spec: str | BusSpec | None,
    *,
    bitrate: int | None = None,
    fd: bool = False,
    data_bitrate: int | None = None,
    receive_own_messages: bool = False,
    **kwargs: Any,
) -> can.BusABC:
    """Open the bus named by ``spec`` (see module docstring).

    :param bitrate: nominal bitrate [bit/s]; ignored by virtual and SocketCAN buses
        (a SocketCAN device's bitrate is set with ``ip link``).
    :param fd: open for CAN FD.
    :param data_bitrate: CAN FD data-phase bitrate [bit/s].
    :raises BusError: unknown interface, missing device, driver not installed.
    """
    bs = spec if isinstance(spec, BusSpec) else parse_bus_spec(spec)
    config: dict[str, Any] = dict(bs.kwargs)
    config.update(kwargs)
    if bitrate is not None and bs.interface not in ("virtual", "socketcan"):
        config["bitrate"] = bitrate
    if fd:
        config["fd"] = True
        if data_bitrate is not None and bs.interface not in ("virtual", "socketcan"):
            config["data_bitrate"] = data_bitrate
    if receive_own_messages:
        config["receive_own_messages"] = True
    if bs.interface == "socketcand" and "host" in config:
        _probe_socketcand(bs, config["host"], config.get("port"))
    try:
        return can.Bus(interface=bs.interface, channel=bs.channel, **config)
    except (can.CanError, OSError, ImportError, ValueError, TypeError) as exc:
        reason = str(exc).strip() or type(exc).__name__
        hint = ""
        if bs.interface == "socketcan":
            hint = f" (is the device up? e.g. 'sudo modprobe vcan && sudo ip link add {bs.channel} type vcan && sudo ip link set {bs.channel} up')"
        raise BusError(f"cannot open bus {bs}: {reason}{hint}") from None


def _probe_socketcand(bs: BusSpec, host: Any, port: Any) -> None:
    """Fail at once when nothing listens (python-can's client retries for 10 s, warning each time)."""
    import socket

    try:
        socket.create_connection((str(host), int(port)), timeout=2.0).close()
    except OSError as exc:
        raise BusError(
            f"cannot open bus {bs}: {exc.strerror or exc} (is 'bench hub' or 'bench run --serve' running there?)"
        ) from None


@dataclasses.dataclass(frozen=True)
class BusSettings:
    """A bus to open: its spec (None: python-can's configuration), bitrates [bit/s] and
    extra ``can.Bus`` keyword arguments (``--bus-kwargs``, see :func:`parse_bus_kwargs`)."""

    spec: str | None = None
    bitrate: int | None = None
    fd: bool = False
    data_bitrate: int | None = None
    kwargs: tuple[tuple[str, Any], ...] = ()

    def open(self, spec: str | None = None, **kwargs: Any) -> can.BusABC:
        """Open this bus, or bus ``spec`` with these bitrates and kwargs (see :func:`open_bus`);
        ``kwargs`` given here win over ``--bus-kwargs``."""
        return open_bus(
            spec if spec is not None else self.spec,
            bitrate=self.bitrate,
            fd=self.fd,
            data_bitrate=self.data_bitrate,
            **{**dict(self.kwargs), **kwargs},
        )
