"""The shipped Pure Data patch, run in a real (headless) Pd: it loads without
errors, and it plays the runner's OSC messages as documented (silence below
0.3, the tone's pitch and pulse rate, the siren, the sensor-lost buzz, the
heartbeat watchdog). Skipped where no ``pd`` is on PATH (Debian/Ubuntu:
``apt-get install puredata-core``).

The patch is used as an abstraction, ``[contactguard PORT]``, in a harness
patch written to a temporary folder: its left outlet (what it plays, as
``tone FREQ RATE`` / ``alarm 0|1`` / ``lost 0|1``) goes to ``[print cg]`` on
Pd's stderr, its right outlet (the signal) to ``[writesf~]``, started and
stopped over a second UDP port (FUDI), so the WAV files are checked too."""

from __future__ import annotations

import queue
import re
import shutil
import socket
import subprocess
import threading
import time
import wave
from collections.abc import Callable, Iterator
from importlib import resources
from pathlib import Path

import numpy as np
import pytest
from pythonosc.udp_client import SimpleUDPClient

from online.conftest import free_udp_port

PD = shutil.which("pd")
pytestmark = pytest.mark.skipif(PD is None, reason="Pure Data (pd) is not installed (apt-get install puredata-core)")

PATCH = Path(str(resources.files("contactguard") / "online" / "assets" / "contactguard.pd"))
PREFIX = "/contactguard"
ERRORS = re.compile(r"error|couldn't create|bad arguments|no method|verbose\([01]\)|already in use", re.IGNORECASE)


def _pd_command(*args: str) -> list[str]:
    assert PD is not None
    return [PD, "-nogui", "-nosound", "-nomidi", "-nrt", "-stderr", *args]


class PdProcess:
    """pd with its stderr read in a thread: (arrival time, line)."""

    def __init__(self, cmd: list[str], cwd: Path) -> None:
        self.proc = subprocess.Popen(cmd, cwd=cwd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        self.lines: list[tuple[float, str]] = []
        self._queue: queue.Queue[tuple[float, str] | None] = queue.Queue()
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()

    def _read(self) -> None:
        assert self.proc.stderr is not None
        for line in self.proc.stderr:
            self._queue.put((time.monotonic(), line.rstrip("\n")))
        self._queue.put(None)

    def wait_for(self, pattern: str, timeout: float = 3.0) -> tuple[float, re.Match[str]]:
        """The next line matching ``pattern`` (lines before it are kept in ``lines``)."""
        deadline = time.monotonic() + timeout
        rx = re.compile(pattern)
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                raise AssertionError(f"pd printed no line matching {pattern!r} within {timeout} s; it printed: {self.text()!r}")
            try:
                item = self._queue.get(timeout=left)
            except queue.Empty:
                continue
            if item is None:
                self._queue.put(None)
                raise AssertionError(f"pd exited (rc {self.proc.poll()}) before printing {pattern!r}; it printed: {self.text()!r}")
            self.lines.append(item)
            m = rx.search(item[1])
            if m:
                return item[0], m

    def drain(self) -> list[str]:
        """Lines printed so far and not yet consumed by wait_for."""
        out = []
        while True:
            try:
                item = self._queue.get_nowait()
            except queue.Empty:
                return out
            if item is None:
                self._queue.put(None)
                return out
            self.lines.append(item)
            out.append(item[1])

    def text(self) -> str:
        self.drain()
        return "\n".join(line for _, line in self.lines)

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait(timeout=5)
        self._thread.join(timeout=5)
        assert self.proc.stderr is not None
        self.proc.stderr.close()


HARNESS = """#N canvas 0 0 600 300 12;
#X obj 20 20 contactguard {osc_port};
#X obj 20 60 print cg;
#X obj 200 100 writesf~ 1;
#X obj 300 20 netreceive -u {ctrl_port};
#X obj 300 45 route rec stop quit;
#X msg 300 70 open rec\\$1.wav \\, start;
#X msg 380 70 stop;
#X msg 430 70 \\; pd quit;
#X obj 20 100 loadbang;
#X msg 20 125 ready;
#X connect 0 0 1 0;
#X connect 0 1 2 0;
#X connect 3 0 4 0;
#X connect 4 0 5 0;
#X connect 4 1 6 0;
#X connect 4 2 7 0;
#X connect 5 0 2 0;
#X connect 6 0 2 0;
#X connect 8 0 9 0;
#X connect 9 0 1 0;
"""


def test_patch_loads_without_errors(tmp_path: Path) -> None:
    """Opened on its own, as a user would (it listens on the runner's port 9001)."""
    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        probe.bind(("0.0.0.0", 9001))
    except OSError:
        pytest.skip("UDP port 9001 is in use on this machine")
    finally:
        probe.close()
    r = subprocess.run(_pd_command("-verbose", "-open", str(PATCH), "-send", "pd quit"), cwd=tmp_path,
                       stdin=subprocess.DEVNULL, capture_output=True, text=True, timeout=15)
    log = "\n".join(line for line in r.stderr.splitlines() if not line.startswith("tried "))
    assert r.returncode == 0, log
    assert f"{PATCH} and succeeded" in log, log
    assert "listening on 127.0.0.1 9001" in log, log  # loopback only, by default
    assert not [line for line in log.splitlines() if ERRORS.search(line)], log


def _other_address() -> str:
    """An address of this machine that is not 127.0.0.1: the one its default
    route leaves from, else 127.0.0.2 (Linux answers all of 127/8 on lo)."""
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        s.connect(("192.0.2.1", 9))  # no packet is sent: this only picks the source address
        addr = s.getsockname()[0]
    except OSError:
        addr = "127.0.0.1"
    finally:
        s.close()
    return addr if addr != "127.0.0.1" else "127.0.0.2"


def _bound(port: int) -> list[str]:
    """Local addresses with a UDP socket on ``port`` (``ss -uln``)."""
    out = subprocess.run(["ss", "-Hnlu", f"sport = :{port}"], capture_output=True, text=True, timeout=5).stdout
    return [line.split()[3].rsplit(":", 1)[0] for line in out.splitlines() if line.strip()]


@pytest.mark.parametrize(
    ("args", "bound", "hears_other"),
    [("", "127.0.0.1", False), ("0.0.0.0", "0.0.0.0", True)],
    ids=["default-loopback-only", "every-interface-when-asked"],
)
def test_patch_listens_only_where_it_is_told(tmp_path: Path, args: str, bound: str, hears_other: bool) -> None:
    """Given [contactguard PORT] (or [contactguard PORT 0.0.0.0]), when /sensor 1
    is sent to another address of this machine and then to 127.0.0.1, then the
    default patch hears only the loopback one: nobody on the network can
    silence or trigger the operator's sound."""
    other = _other_address()
    osc_port = free_udp_port()
    harness = tmp_path / "listen.pd"
    harness.write_text(
        "#N canvas 0 0 600 300 12;\n"
        f"#X obj 20 20 contactguard {osc_port} {args};\n"
        "#X obj 20 60 print cg;\n"
        "#X obj 20 100 loadbang;\n#X msg 20 125 ready;\n"
        "#X connect 0 0 1 0;\n#X connect 2 0 3 0;\n#X connect 3 0 1 0;\n"
    )
    pd = PdProcess(_pd_command("-verbose", "-path", str(PATCH.parent), "-open", str(harness)), cwd=tmp_path)
    try:
        pd.wait_for(r"^cg: ready$", timeout=8)
        assert f"listening on {bound} {osc_port}" in pd.text()
        if shutil.which("ss"):
            assert _bound(osc_port) == [bound]
        with SimpleUDPClient(other, osc_port) as remote:
            remote.send_message(f"{PREFIX}/sensor", 1)
        if hears_other:
            pd.wait_for(r"^cg: lost 0$", timeout=2)
        else:
            time.sleep(0.5)
            assert "cg: lost 0" not in pd.text(), f"a packet sent to {other} reached the patch"
            with SimpleUDPClient("127.0.0.1", osc_port) as local:
                local.send_message(f"{PREFIX}/sensor", 1)
            pd.wait_for(r"^cg: lost 0$", timeout=2)  # the same packet from loopback is heard
        assert not [line for line in pd.text().splitlines() if ERRORS.search(line)], pd.text()
    finally:
        pd.close()


class Heartbeat:
    """/contactguard/heartbeat ten times a second, as the runner sends it."""

    def __init__(self, client: SimpleUDPClient) -> None:
        self.client = client
        self.last = 0.0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        n = 0
        while not self._stop.is_set():
            self.client.send_message(f"{PREFIX}/heartbeat", n)
            self.last = time.monotonic()
            n += 1
            self._stop.wait(0.1)

    def stop(self) -> float:
        self._stop.set()
        self._thread.join(timeout=2)
        return self.last


@pytest.fixture
def pd_harness(tmp_path: Path) -> Iterator[tuple[PdProcess, Callable[[str], None], SimpleUDPClient, Path]]:
    osc_port, ctrl_port = free_udp_port(), free_udp_port()
    harness = tmp_path / "harness.pd"
    harness.write_text(HARNESS.format(osc_port=osc_port, ctrl_port=ctrl_port))
    pd = PdProcess(_pd_command("-path", str(PATCH.parent), "-open", str(harness), "-send", "pd dsp 1"), cwd=tmp_path)
    ctrl = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)

    def control(msg: str) -> None:  # FUDI: "rec 1;" starts rec1.wav, "stop;", "quit;"
        ctrl.sendto(f"{msg};\n".encode(), ("127.0.0.1", ctrl_port))

    osc = SimpleUDPClient("127.0.0.1", osc_port)
    try:
        yield pd, control, osc, tmp_path
    finally:
        osc.close()
        ctrl.close()
        pd.close()


def _wav(path: Path) -> tuple[np.ndarray, int]:
    with wave.open(str(path)) as w:
        assert w.getnchannels() == 1 and w.getsampwidth() == 2
        x = np.frombuffer(w.readframes(w.getnframes()), dtype="<i2").astype(np.float64) / 32768.0
        return x, w.getframerate()


def _spectrum(x: np.ndarray, sr: int) -> tuple[np.ndarray, np.ndarray]:
    mag = np.abs(np.fft.rfft(x * np.hanning(len(x))))
    return np.fft.rfftfreq(len(x), 1.0 / sr), mag


def _peak_hz(x: np.ndarray, sr: int) -> float:
    f, mag = _spectrum(x, sr)
    return float(f[np.argmax(mag)])


def _level_at(x: np.ndarray, sr: int, hz: float, width: float = 4.0) -> float:
    f, mag = _spectrum(x, sr)
    return float(mag[(f > hz - width) & (f < hz + width)].max() / mag.max())


def _on(x: np.ndarray, sr: int, threshold: float = 0.02) -> np.ndarray:
    """Where the signal is sounding: the peak of |x| over 3 ms windows, per sample."""
    win = int(0.003 * sr)
    padded = np.pad(np.abs(x), (win, win))
    env = np.lib.stride_tricks.sliding_window_view(padded, 2 * win + 1).max(axis=1)
    return env > threshold


def test_patch_plays_the_runner_messages(pd_harness: tuple[PdProcess, Callable[[str], None], SimpleUDPClient, Path]) -> None:
    pd, control, osc, folder = pd_harness
    pd.wait_for(r"^cg: ready$", timeout=8)
    before = pd.text()
    assert "cg: lost 1" in before, before  # lost from the start: silence never means safe
    assert not [line for line in before.splitlines() if ERRORS.search(line)], before

    beat = Heartbeat(osc)
    try:
        osc.send_message(f"{PREFIX}/sensor", 1)
        pd.wait_for(r"^cg: lost 0$")
        osc.send_message(f"{PREFIX}/probability", 0.0)
        pd.wait_for(r"^cg: tone 0 0$")
        osc.send_message(f"{PREFIX}/probability", 0.2)
        pd.wait_for(r"^cg: tone 0 0$")
        osc.send_message(f"{PREFIX}/probability", 0.5)
        _, m = pd.wait_for(r"^cg: tone (\S+) (\S+)$")
        freq, rate = float(m[1]), float(m[2])
        assert 440 < freq < 880 and freq == pytest.approx(440 + 440 * 0.2 / 0.7, abs=0.01)
        assert 2 < rate < 10 and rate == pytest.approx(2 + 8 * 0.2 / 0.7, abs=0.001)
        osc.send_message(f"{PREFIX}/probability", 1.5)  # clamped, as the runner's values are
        pd.wait_for(r"^cg: tone 880 10$")

        time.sleep(0.05)
        control("rec 1")  # the 880 Hz tone, 10 pulses/s
        time.sleep(0.8)
        control("stop")

        osc.send_message(f"{PREFIX}/state", 1)
        pd.wait_for(r"^cg: alarm 1$")
        time.sleep(0.05)
        control("rec 2")  # the siren instead of the tone
        time.sleep(0.8)
        control("stop")
        osc.send_message(f"{PREFIX}/state", 0)
        pd.wait_for(r"^cg: alarm 0$")

        osc.send_message(f"{PREFIX}/sensor", 0)
        pd.wait_for(r"^cg: lost 1$")
        time.sleep(0.05)
        control("rec 3")  # the lost buzz instead of everything (the tone is still on)
        time.sleep(1.0)
        control("stop")
        osc.send_message(f"{PREFIX}/sensor", 1)
        pd.wait_for(r"^cg: lost 0$")
        osc.send_message(f"{PREFIX}/sensor", 2)  # a faulty sensor sounds as a lost one
        pd.wait_for(r"^cg: lost 1$")
        time.sleep(0.05)
        control("rec 5")
        time.sleep(1.0)
        control("stop")
        osc.send_message(f"{PREFIX}/sensor", 1)
        pd.wait_for(r"^cg: lost 0$")

        osc.send_message(f"{PREFIX}/probability", 0.0)
        pd.wait_for(r"^cg: tone 0 0$")
        time.sleep(0.05)
        control("rec 4")  # silence
        time.sleep(0.4)
        control("stop")
        time.sleep(0.2)
        assert "cg: lost 1" not in pd.drain(), "the watchdog fired while the heartbeat was on"
    finally:
        last_beat = beat.stop()

    # no heartbeat: lost after 300 ms
    t_lost, _ = pd.wait_for(r"^cg: lost 1$", timeout=3)
    assert 0.2 < t_lost - last_beat < 1.0, t_lost - last_beat

    control("quit")
    pd.proc.wait(timeout=5)
    log = pd.text()
    assert not [line for line in log.splitlines() if ERRORS.search(line)], log

    tone, sr = _wav(folder / "rec1.wav")
    assert len(tone) > 0.5 * sr
    assert _peak_hz(tone, sr) == pytest.approx(880, abs=3)
    assert 0.2 < np.abs(tone).max() <= 0.31  # gain 0.3
    rises = np.flatnonzero(np.diff(_on(tone, sr).astype(int)) == 1)
    assert len(rises) >= 5, rises
    assert (rises[-1] - rises[0]) / (len(rises) - 1) / sr == pytest.approx(0.1, rel=0.05)  # 10 pulses/s

    siren, sr = _wav(folder / "rec2.wav")
    assert _peak_hz(siren, sr) == pytest.approx(1175, abs=3) or _peak_hz(siren, sr) == pytest.approx(1568, abs=3)
    assert _level_at(siren, sr, 1175) > 0.5 and _level_at(siren, sr, 1568) > 0.5
    assert _level_at(siren, sr, 3 * 1175) > 0.15  # odd harmonics
    assert _level_at(siren, sr, 880) < 0.02  # instead of the tone

    lost, sr = _wav(folder / "rec3.wav")
    assert _peak_hz(lost, sr) == pytest.approx(196, abs=3)
    assert _level_at(lost, sr, 880) < 0.05  # instead of the tone
    assert 0.15 < _on(lost, sr).mean() < 0.35  # two 120 ms bursts a second
    assert 0.15 < np.abs(lost).max() <= 0.19  # square of 0.6, gain 0.3

    fault, sr = _wav(folder / "rec5.wav")
    assert _peak_hz(fault, sr) == pytest.approx(196, abs=3) and _level_at(fault, sr, 880) < 0.05
    assert 0.15 < _on(fault, sr).mean() < 0.35

    silence, _ = _wav(folder / "rec4.wav")
    assert len(silence) > 0 and np.abs(silence).max() < 1e-4
