"""The runner's OSC output: every message in one table, and the sender built from it.

Plain messages (no bundles), one argument each, under ``runner.osc.prefix``.
A new output message is one :data:`MESSAGES` entry, the call that sends it
(``OscOut.sender(name)``), its receiver in the Pd patch, and docs/online.md.
"""

from __future__ import annotations

import ipaddress
import socket
import struct
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

from contactguard.errors import ConfigError


def _unit_interval(p: float) -> float:
    """[0, 1], and never NaN: a receiver must not read garbage as a probability."""
    if not p >= 0.0:  # negative or NaN
        return 0.0
    return 1.0 if p > 1.0 else p


def _finite(v: float) -> float:
    """Never NaN or infinite on the wire (0.0 instead)."""
    return v if v == v and abs(v) != float("inf") else 0.0


def _int31(n: int) -> int:
    """A counter wraps within a positive int32."""
    return n & 0x7FFFFFFF


@dataclass(frozen=True)
class OscMessage:
    name: str  # address below the prefix
    tag: Literal["f", "i"]  # OSC type tag of the one argument
    when: str  # when the runner sends it
    coerce: Callable[[float], float] | Callable[[int], int] | None = None


MESSAGES: tuple[OscMessage, ...] = (
    OscMessage("probability", "f", "every sample, in [0, 1], never NaN", _unit_interval),
    OscMessage("state", "i", "1 collision / 0 none: on every change and every status_repeat_s"),
    OscMessage(
        "sensor", "i",
        "1 ok / 0 lost (no valid sample for sensor_timeout_s, or the runner stops) / 2 fault "
        "(fault_after_samples implausible samples in a row; once at a device clock jump): "
        "on change and every status_repeat_s",
    ),
    OscMessage("heartbeat", "i", "a counter, heartbeat_hz times a second", _int31),
    OscMessage(
        "location", "f",
        "while the state is collision, every sample: the contact's arc length from the CM's base, mm "
        "(a model with a location regressor)",
        _finite,
    ),
    OscMessage("force", "f", "while the state is collision, every sample: the contact force, N (a model with a force regressor)", _finite),
)
BY_NAME = {m.name: m for m in MESSAGES}


class OscOut:
    """Plain OSC messages over UDP. Each message of :data:`MESSAGES` is built
    once with python-osc; a send patches its 4 argument bytes and sends (no
    allocation)."""

    def __init__(self, host: str, port: int, prefix: str = "/contactguard") -> None:
        from pythonosc.osc_message_builder import OscMessageBuilder

        try:
            family = socket.AF_INET6 if ipaddress.ip_address(host).version == 6 else socket.AF_INET
        except ValueError:
            raise ConfigError(f"runner.osc.host: {host!r} is not an IP address; use one, e.g. 127.0.0.1") from None
        self.sock = socket.socket(family, socket.SOCK_DGRAM)
        self.destination = (host, port)
        self.prefix = prefix
        self.send_errors = 0
        self.sent = 0
        self._senders: dict[str, Callable[[float], None]] = {}
        for m in MESSAGES:
            b = OscMessageBuilder(f"{prefix}/{m.name}")
            b.add_arg(0.0 if m.tag == "f" else 0, m.tag)
            self._senders[m.name] = self._make_sender(bytearray(b.build().dgram), m)

    def _make_sender(self, msg: bytearray, m: OscMessage) -> Callable[[float], None]:
        pack = struct.Struct(">f" if m.tag == "f" else ">i").pack_into
        at = len(msg) - 4
        coerce = m.coerce
        sock, dest = self.sock, self.destination

        def send(value: float) -> None:
            pack(msg, at, coerce(value) if coerce is not None else value)  # type: ignore[arg-type]
            try:
                sock.sendto(msg, dest)
                self.sent += 1
            except OSError:  # nobody listening yet, buffer full: the next message tries again
                self.send_errors += 1

        return send

    def sender(self, name: str) -> Callable[[float], None]:
        """The send function of message ``name`` (bind it once, call it per sample)."""
        try:
            return self._senders[name]
        except KeyError:
            raise ConfigError(f"OSC message {name!r} is not declared in contactguard.online.osc.MESSAGES ({', '.join(BY_NAME)})") from None

    def send(self, name: str, value: float) -> None:
        self.sender(name)(value)

    def close(self) -> None:
        self.sock.close()
