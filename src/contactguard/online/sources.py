"""Where FBG samples come from: UDP packets, OSC messages, a replayed recording,
or a Lab Streaming Layer inlet.

Every source has one method, ``receive(timeout_s)``: 1 when a sample is ready
(``values``, shape (C,), ``t_ns`` and ``seq`` hold it until the next call), 0
when nothing valid came in time, -1 when the stream has ended. A source made
for a model with actuation inputs (``motor_values`` > 0 values per state) also
returns 2 when a motor state is ready (``motor_values`` and ``motor_t_ns``,
:func:`~contactguard.dataset.actuation.state_columns` order); made without,
it drops motor messages as ``motor_unused``. A bad packet is
never an exception: it is dropped, counted by reason in ``drops``, and
``receive`` returns 0. The values are passed on as they came, NaN (a lost
peak) and implausible ones included: the detector checks them
(:mod:`contactguard.online.guard`), so that every source treats them alike.
"""

from __future__ import annotations

import importlib
import socket
import time
from collections import Counter
from pathlib import Path
from typing import Protocol

import numpy as np

from contactguard.errors import ConfigError, ContactguardError, RecordingError
from contactguard.online import packet
from contactguard.recordings.config import SourceConfig
from contactguard.recordings.session import Session


class Source(Protocol):
    values: np.ndarray
    t_ns: int
    seq: int
    received: int
    drops: Counter[str]
    # the layout the stream itself declares (replay, LSL), or None (udp, osc: from config)
    channel_names: list[str] | None

    def receive(self, timeout_s: float) -> int: ...

    def close(self) -> None: ...


def resolve_address(host: str, port: int, key: str) -> tuple[socket.AddressFamily, tuple]:  # type: ignore[type-arg]
    """``(family, sockaddr)`` for ``host`` (an IP address, or a name such as
    ``localhost`` this machine resolves) and ``port``; ``key`` names the
    setting in the message. IPv4 is preferred where a name has both (Linux
    resolves ``localhost`` to ::1 first; senders mostly write 127.0.0.1)."""
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_DGRAM)
    except (socket.gaierror, UnicodeError) as err:
        why = getattr(err, "strerror", None) or str(err)
        raise ConfigError(f"{key}: {host!r} does not resolve ({why}); give an IP address such as 127.0.0.1, or a name this machine resolves") from None
    family, _, _, _, sockaddr = min(infos, key=lambda info: info[0] != socket.AF_INET)
    return family, sockaddr


def _bind(host: str, port: int, what: str) -> socket.socket:
    family, sockaddr = resolve_address(host, port, "runner.stream.host")
    sock = socket.socket(family, socket.SOCK_DGRAM)
    # A deep receive buffer rides out a scheduling hiccup of the runner without loss.
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
    try:
        sock.bind(sockaddr)
    except OSError as err:
        sock.close()
        raise ContactguardError(f"{what}: cannot listen on {host}:{port} ({err.strerror}); choose another runner.stream.port") from None
    return sock


# this many packets in a row behind the last accepted sequence number: the
# sender restarted its numbering (one stray old packet is only dropped)
SEQ_RESTART_AFTER = 3


class UdpSource:
    """The binary packet of :mod:`contactguard.online.packet` on ``host:port``.

    A packet whose sequence number equals the last accepted one is dropped
    (``duplicates_dropped``), one behind it (modulo 2^32) too
    (``reordered_dropped``); :data:`SEQ_RESTART_AFTER` behind in a row are
    taken as a sender that restarted its numbering (``seq_restarts``): the
    last of them is accepted and the numbering followed from there. Gaps
    count as ``seq_missing``.
    """

    channel_names = None
    live = True

    def __init__(self, host: str, port: int, n_channels: int, allow_from: list[str] | tuple[str, ...] = (), motor_values: int = 0) -> None:
        self.sock = _bind(host, port, "udp source")
        self.address: tuple[str, int] = self.sock.getsockname()[:2]
        # one receive buffer for both packet kinds: the longer's float64 size, and a byte more
        buffer = bytearray(packet.HEADER_BYTES + 8 * max(n_channels, motor_values) + 1)
        self._decoder = packet.PacketDecoder(n_channels, buffer=buffer)
        self._motor = packet.PacketDecoder(motor_values, packet.MOTOR_MAGIC, buffer) if motor_values else None
        self._motor_counts: Counter[str] = Counter()
        # copied out of the shared buffer, which the next packet overwrites
        self.motor_values = np.zeros(motor_values, dtype=np.float64)
        self.motor_t_ns = 0
        self._allow = frozenset(allow_from)
        self._counts = [0] * len(packet.REASONS)
        self.not_allowed = 0
        self.values = self._decoder.values
        self.t_ns = 0
        self.seq = 0
        self.received = 0
        self.seq_missing = 0  # packets never seen, from gaps in the sequence numbers
        self.duplicates_dropped = 0
        self.reordered_dropped = 0
        self.seq_restarts = 0
        self._behind = 0
        self._last_seq: int | None = None

    @property
    def drops(self) -> Counter[str]:
        c = Counter({r: n for r, n in zip(packet.REASONS[1:], self._counts[1:], strict=True) if n})
        if self.not_allowed:
            c["not_allowed"] = self.not_allowed
        return c + self._motor_counts

    def receive(self, timeout_s: float) -> int:
        sock = self.sock
        sock.settimeout(timeout_s if timeout_s > 0 else 0.0)
        try:
            n, addr = sock.recvfrom_into(self._decoder.buffer)
        except (TimeoutError, BlockingIOError, InterruptedError):
            return 0
        if self._allow and addr[0] not in self._allow:
            self.not_allowed += 1
            return 0
        dec = self._decoder
        code = dec.decode(n)
        if code:
            if code == packet.GARBAGE and dec.buffer[:4] == packet.MOTOR_MAGIC:
                return self._motor_state(n)
            self._counts[code] += 1
            return 0
        seq = dec.seq
        last = self._last_seq
        if last is not None:
            gap = (seq - last - 1) & 0xFFFFFFFF
            if gap == 0xFFFFFFFF:  # seq == last
                self.duplicates_dropped += 1
                return 0
            if gap >= 0x80000000:
                self._behind += 1
                if self._behind < SEQ_RESTART_AFTER:
                    self.reordered_dropped += 1
                    return 0
                self.seq_restarts += 1  # the ones before it stay counted as reordered
            else:
                self.seq_missing += gap
        self._behind = 0
        self._last_seq = seq
        self.values = dec.values
        self.t_ns = dec.t_ns
        self.seq = seq
        self.received += 1
        return 1

    def _motor_state(self, n: int) -> int:
        m = self._motor
        if m is None:
            self._motor_counts["motor_unused"] += 1
            return 0
        code = m.decode(n)
        if code:
            self._motor_counts[f"motor_{packet.REASONS[code]}"] += 1
            return 0
        self.motor_values[:] = m.values
        self.motor_t_ns = m.t_ns
        return 2

    def close(self) -> None:
        self.sock.close()


class OscSource:
    """OSC messages ``address ,f...f`` (one float per channel) on ``host:port``,
    and, for a model with actuation inputs, ``motor_address ,f...f`` (one motor
    state, ``motor_values`` floats).

    OSC carries no device time: ``t_ns`` (and ``motor_t_ns``) is the host's
    monotonic receive time.
    """

    channel_names = None
    live = True

    def __init__(
        self,
        host: str,
        port: int,
        n_channels: int,
        address: str = "/contactguard/fbg",
        allow_from: list[str] | tuple[str, ...] = (),
        motor_address: str = "/contactguard/motors",
        motor_values: int = 0,
    ) -> None:
        from pythonosc.osc_message import OscMessage

        self._parse = OscMessage
        self.sock = _bind(host, port, "osc source")
        self.address: tuple[str, int] = self.sock.getsockname()[:2]
        self.osc_address = address
        self.n_channels = n_channels
        self._allow = frozenset(allow_from)
        self.values = np.zeros(n_channels, dtype=np.float64)
        self.t_ns = 0
        self.seq = 0
        self.received = 0
        self.drops: Counter[str] = Counter()
        self.motor_address = motor_address
        self.n_motor = motor_values
        self.motor_values = np.zeros(motor_values, dtype=np.float64)
        self.motor_t_ns = 0

    def receive(self, timeout_s: float) -> int:
        self.sock.settimeout(timeout_s if timeout_s > 0 else 0.0)
        try:
            data, addr = self.sock.recvfrom(65536)
        except (TimeoutError, BlockingIOError, InterruptedError):
            return 0
        if self._allow and addr[0] not in self._allow:
            self.drops["not_allowed"] += 1
            return 0
        try:
            msg = self._parse(data)
            params = msg.params
        except Exception:  # python-osc raises several types (ParseError, IndexError, ...) on garbage
            self.drops["garbage"] += 1
            return 0
        if msg.address != self.osc_address:
            if msg.address == self.motor_address:
                return self._motor_state(params)
            self.drops["wrong_address"] += 1
            return 0
        if len(params) != self.n_channels:
            self.drops["wrong_channels"] += 1
            return 0
        if not _floats_into(self.values, params):
            self.drops["bad_type"] += 1
            return 0
        self.t_ns = time.monotonic_ns()
        self.seq += 1
        self.received += 1
        return 1

    def _motor_state(self, params: list) -> int:  # type: ignore[type-arg]
        if not self.n_motor:
            self.drops["motor_unused"] += 1
            return 0
        if len(params) != self.n_motor:
            self.drops["motor_wrong_channels"] += 1
            return 0
        if not _floats_into(self.motor_values, params):
            self.drops["motor_bad_type"] += 1
            return 0
        self.motor_t_ns = time.monotonic_ns()
        return 2

    def close(self) -> None:
        self.sock.close()


def _floats_into(out: np.ndarray, params: list) -> bool:  # type: ignore[type-arg]
    """An OSC message's numbers into ``out``; False, ``out`` untouched, when one is not a number."""
    for x in params:
        if type(x) is not float and type(x) is not int:
            return False
    out[:] = params
    return True


def read_recording(path: str | Path, source: SourceConfig | None = None) -> Session:
    """A recorded session (MCAP file or CSV session folder), read by ingest's
    reader with ``source``, the pipeline's ``source`` section: its topics, CSV
    layout, strictness, the channel names of recordings that do not name them,
    and the recording's row of the manifest (:func:`manifest_row`), so a
    recording the pipeline ingests replays with the same configuration.

    One difference, on purpose: lost peaks stay NaN (no fill of short runs),
    so the runner meets them as it would live. ``source`` None (outside a
    project): the defaults, the manifest searched beside the recording.
    """
    from contactguard.recordings import csv_io
    from contactguard.recordings.ingest import Recording
    from contactguard.recordings.ingest import read_recording as read_for_ingest

    p = Path(path)
    if p.is_dir() and csv_io.is_session_folder(p):
        fmt = "csv"
    elif p.is_file() and p.suffix.lower() == ".mcap":
        fmt = "mcap"
    else:
        raise RecordingError(f"{p}: neither an MCAP file nor a CSV session folder (holding fbg.csv); give a recorded session")
    if source is None:
        source = SourceConfig(kind="folder", path=str(p.parent))
    key, row = manifest_row(p, source)
    session, _ = read_for_ingest(Recording(p, fmt, key), source.model_copy(update={"fill_nan_max_samples": 0}), row)
    return session


def manifest_row(path: Path, source: SourceConfig) -> tuple[str, dict[str, str]]:
    """The recording's key and its manifest row (empty when it has none).

    The manifest is ``source.manifest`` at the root of the source folder when
    the recording lies under it, as ingest reads it; else the nearest folder
    above the recording that holds a file of that name (a recording copied out
    with its manifest); else there is none.
    """
    from contactguard.recordings.ingest import discover, source_root
    from contactguard.recordings.manifest import read_manifest

    here = path.resolve()
    root = source_root(source).resolve()
    if not here.is_relative_to(root) or here == root:
        root = next((d for d in here.parents if (d / source.manifest).is_file()), here.parent)
    key = here.relative_to(root).as_posix()
    if not (root / source.manifest).is_file():
        return key, {}
    recordings, _ = discover(root, source.manifest)
    return key, read_manifest(root / source.manifest, {r.key for r in recordings}).get(key, {})


class ReplaySource:
    """A recorded session's FBG samples, at ``speed`` times real speed (0: as
    fast as possible), lost peaks (NaN) included, as live. Not live: the
    recording's own time is the runner's clock.

    ``motors``: also its motor topic, each state (``receive`` returns 2)
    before the samples at or after its time, as align's backward merge
    pairs them (a model with actuation inputs; ``online.motors``)."""

    live = False

    def __init__(self, session: Session, speed: float = 1.0, motors: bool = False) -> None:
        self.channel_names = list(session.meta.channel_names)
        fbg = session.fbg
        self.session_id = session.meta.session_id
        self._t = fbg["t_ns"].to_numpy(dtype=np.int64)
        self._v = np.ascontiguousarray(fbg[self.channel_names].to_numpy(dtype=np.float64))
        self.speed = float(speed)
        self._i = 0
        self._start_ns: int | None = None
        self.values = self._v[0] if len(self._v) else np.zeros(len(self.channel_names))
        self.t_ns = 0
        self.seq = 0
        self.received = 0
        self.drops: Counter[str] = Counter()
        if motors:
            from contactguard.online.motors import recorded_states

            self._mt, self._mv = recorded_states(session, f"the recording of session {self.session_id}")
        else:
            self._mt, self._mv = np.zeros(0, np.int64), np.zeros((0, 0))
        self._m = 0
        self.motor_values = self._mv[0] if len(self._mv) else np.zeros(0)
        self.motor_t_ns = 0

    def __len__(self) -> int:
        return len(self._t)

    def receive(self, timeout_s: float) -> int:
        i, m = self._i, self._m
        if i >= len(self._t):
            return -1
        motor = m < len(self._mt) and self._mt[m] <= self._t[i]
        if self.speed > 0:
            now = time.monotonic_ns()
            if self._start_ns is None:
                self._start_ns = now
            due = self._start_ns + int(((self._mt[m] if motor else self._t[i]) - self._t[0]) / self.speed)
            wait_s = (due - now) / 1e9
            if wait_s > timeout_s:
                time.sleep(max(timeout_s, 0.0))
                return 0
            if wait_s > 0:
                time.sleep(wait_s)
        if motor:
            self._m = m + 1
            self.motor_values = self._mv[m]
            self.motor_t_ns = int(self._mt[m])
            return 2
        self._i = i + 1
        self.values = self._v[i]
        self.t_ns = int(self._t[i])
        self.seq = i
        self.received += 1
        return 1

    def close(self) -> None:
        pass


class LslSource:
    """A Lab Streaming Layer inlet (optional extra ``lsl``), resolved by stream name.

    The stream's own metadata is checked once, here: it must be numeric (not
    strings); its channel labels (``desc/channels/channel/label``, one per
    channel or none) are its layout, ``channel_names``; a stream without labels
    must carry ``n_channels`` channels (``runner.stream.channel_names``).
    ``t_ns`` is the sample's LSL timestamp (the sender's clock) in ns. NaN and
    inf are passed on to the detector's checks; LSL itself refuses a sample
    of the wrong length at the sender. A sender lost for good
    (one LSL cannot recover) ends the stream: ``receive`` returns -1.
    """

    live = True

    def __init__(self, name: str, n_channels: int, resolve_timeout_s: float = 5.0) -> None:
        try:
            import pylsl
        except ImportError:
            raise ContactguardError(
                "runner.stream.kind=lsl needs pylsl, which is not installed; pip install 'contactguard[lsl]' or use udp/osc"
            ) from None
        except RuntimeError:  # pylsl without liblsl: its pure-Python wheel (Linux with glibc < 2.35)
            raise ContactguardError(
                "runner.stream.kind=lsl: pylsl is installed but cannot load liblsl; "
                "conda install -c conda-forge liblsl, or set PYLSL_LIB to a liblsl from github.com/sccn/liblsl/releases"
            ) from None
        # pylsl 1.16 exports LostError; from 1.17 it lives in pylsl.util only
        self._lost: type[Exception] = getattr(pylsl, "LostError", None) or importlib.import_module("pylsl.util").LostError
        streams = pylsl.resolve_byprop("name", name, timeout=resolve_timeout_s)
        if not streams:
            raise ContactguardError(f"no LSL stream named {name!r} found in {resolve_timeout_s:g} s; start the sender or fix runner.stream.lsl_name")
        inlet = pylsl.StreamInlet(streams[0], max_buflen=1)
        try:
            # resolving gives the header only; the full info (labels) comes from the sender
            info = inlet.info(timeout=resolve_timeout_s)
        except RuntimeError:  # pylsl's TimeoutError, LostError
            raise ContactguardError(
                f"LSL stream {name!r} was found but sent no description in {resolve_timeout_s:g} s; check that its sender is still running"
            ) from None
        if info.channel_format() == pylsl.cf_string:
            raise ContactguardError(f"LSL stream {name!r} sends strings; send the wavelengths as float32 or double64 channels")
        count = info.channel_count()
        labels: list[str] = []
        ch = info.desc().child("channels").child("channel")
        while not ch.empty():
            labels.append(ch.child_value("label"))
            ch = ch.next_sibling()
        if labels and (len(labels) != count or not all(labels) or len(set(labels)) != len(labels)):
            raise ContactguardError(
                f"LSL stream {name!r} labels its {count} channels {','.join(labels)}; "
                "give each channel one unique label in desc/channels, or none and set runner.stream.channel_names"
            )
        if not labels and count != n_channels:
            raise ContactguardError(
                f"LSL stream {name!r} has {count} channels but runner.stream.channel_names lists {n_channels}; "
                "fix runner.stream.channel_names or label the stream's channels"
            )
        try:
            # subscribe now: samples sent from here on are queued, none lost to a lazy first pull
            inlet.open_stream(timeout=resolve_timeout_s)
        except RuntimeError:
            raise ContactguardError(
                f"LSL stream {name!r} was found but did not open in {resolve_timeout_s:g} s; check that its sender is still running"
            ) from None
        self.inlet = inlet
        self._pull = inlet.pull_sample
        self.channel_names = labels or None
        self.n_channels = count
        self.values = np.zeros(count, dtype=np.float64)
        self.t_ns = 0
        self.seq = 0
        self.received = 0
        self.drops: Counter[str] = Counter()
        self.ended = False

    def receive(self, timeout_s: float) -> int:
        if self.ended:
            return -1
        try:
            sample, ts = self._pull(timeout=timeout_s if timeout_s > 0 else 0.0)
        except self._lost:
            self.ended = True
            return -1
        if sample is None:
            return 0
        self.values[:] = sample  # into the buffer made at connect: no allocation per sample
        self.t_ns = round(ts * 1e9)
        self.seq += 1
        self.received += 1
        return 1

    def close(self) -> None:
        self.inlet.close_stream()
