"""The built-in sonification: numpy synthesis, WAV files (stdlib ``wave``) and
live playback (``sounddevice`` where importable and a device exists).

What it sounds like (``runner.sound``):

- probability below ``silent_below`` (0.3): silence;
- above: a pulsed sine whose pitch rises from ``tone_low_hz`` to
  ``tone_high_hz`` (440 -> 880 Hz) and whose pulse rate rises from
  ``pulse_low_hz`` to ``pulse_high_hz`` (2 -> 10 /s) with the probability;
- collision state on: an alarm instead, a bright two-tone siren
  (1175/1568 Hz, odd harmonics, alternating 4 times a second);
- sensor lost (``/sensor 0``) or faulty (``/sensor 2``), anything but ok: a
  low buzz (196 Hz square) in two short bursts each second, in place of
  everything else, so a fault is never silence and never "all clear";
- where (a model with a location regressor): while the state is on, the
  alarm moves across the stereo field with the contact's arc length, at the
  left for the base and at the right for the tip (``pan_length_mm``), by an
  equal-power pan; everything else stays in the centre (:func:`stereo`).
"""

from __future__ import annotations

import wave
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from contactguard.io import atomic_path
from contactguard.online.config import SoundConfig

ALARM_HZ = (1175.0, 1568.0)
ALARM_SWITCH_HZ = 4.0
LOST_HZ = 196.0


class Synth:
    """Block synthesis with continuous phases (no clicks between blocks)."""

    def __init__(self, cfg: SoundConfig) -> None:
        self.cfg = cfg
        self.sr = cfg.sample_rate_hz
        self._tone = 0.0
        self._pulse = 0.0
        self._alarm = 0.0
        self._lost = 0.0
        self._t = 0.0  # seconds rendered so far

    def render(self, p: np.ndarray, state: np.ndarray, sensor: np.ndarray) -> np.ndarray:
        """``len(p)`` audio samples (float32 in [-1, 1]) for per-sample probability,
        collision state and sensor status (``/sensor``'s value, or a bool): only
        1 (True) is ok; 0 (lost), 2 (fault) and anything else play the buzz."""
        cfg, sr = self.cfg, self.sr
        n = len(p)
        if n == 0:
            return np.zeros(0, dtype=np.float32)
        p = np.nan_to_num(np.asarray(p, dtype=np.float64), nan=0.0)
        level = np.clip((p - cfg.silent_below) / (1.0 - cfg.silent_below), 0.0, 1.0)
        audible = p >= cfg.silent_below
        freq = cfg.tone_low_hz + (cfg.tone_high_hz - cfg.tone_low_hz) * level
        rate = cfg.pulse_low_hz + (cfg.pulse_high_hz - cfg.pulse_low_hz) * level
        tone_ph = self._tone + np.cumsum(freq) / sr
        pulse_ph = self._pulse + np.cumsum(rate) / sr
        frac = pulse_ph % 1.0
        # on for half of each pulse, with ramps of 5 % of its period
        env = np.where(frac < 0.5, np.clip(np.minimum(frac, 0.5 - frac) / 0.05, 0.0, 1.0), 0.0)
        tone = np.sin(2 * np.pi * tone_ph) * env * audible

        t = self._t + np.arange(1, n + 1) / sr
        alarm_f = np.where((t * ALARM_SWITCH_HZ) % 1.0 < 0.5, ALARM_HZ[0], ALARM_HZ[1])
        alarm_ph = self._alarm + np.cumsum(alarm_f) / sr
        a = 2 * np.pi * alarm_ph
        alarm = (np.sin(a) + np.sin(3 * a) / 3 + np.sin(5 * a) / 5) / 1.25

        lost_ph = self._lost + np.arange(1, n + 1) * LOST_HZ / sr
        sec = t % 1.0
        bursts = ((sec < 0.12) | ((sec >= 0.2) & (sec < 0.32))).astype(np.float64)
        lost = np.sign(np.sin(2 * np.pi * lost_ph)) * 0.6 * bursts

        out = np.where(np.asarray(state, dtype=bool), alarm, tone)
        out = np.where(np.asarray(sensor) == 1, out, lost)
        self._tone = float(tone_ph[-1] % 1.0)
        self._pulse = float(pulse_ph[-1] % 1.0)
        self._alarm = float(alarm_ph[-1] % 1.0)
        self._lost = float(lost_ph[-1] % 1.0)
        self._t = float(t[-1])
        return (out * cfg.gain).astype(np.float32)


@dataclass
class Trace:
    """A session as the runner saw it: the valid samples' device times,
    probabilities and states, from ``start_ns`` to ``end_ns``."""

    t_ns: np.ndarray  # int64 (n,)
    p: np.ndarray  # float64 (n,)
    state: np.ndarray  # int8 (n,)
    start_ns: int
    end_ns: int
    # mm from the base while the state is on, NaN otherwise (None: no location model)
    location: np.ndarray | None = None


def audio_timeline(trace: Trace, sr: int, sensor_timeout_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per audio sample: probability and state held from the latest valid sample,
    and the sensor status (lost when the latest valid sample is older than the timeout)."""
    n = int((trace.end_ns - trace.start_ns) * sr / 1e9) + 1
    ta = trace.start_ns + (np.arange(n) * (1e9 / sr)).astype(np.int64)
    idx = np.searchsorted(trace.t_ns, ta, side="right") - 1
    have = idx >= 0
    j = np.clip(idx, 0, None)
    if len(trace.t_ns) == 0:
        z = np.zeros(n)
        return z, z.astype(np.int8), np.zeros(n, dtype=bool)
    p = np.where(have, trace.p[j], 0.0)
    state = np.where(have, trace.state[j], 0)
    ok = have & ((ta - trace.t_ns[j]) <= int(sensor_timeout_s * 1e9))
    return p, state, ok


def render_trace(trace: Trace, cfg: SoundConfig, sensor_timeout_s: float) -> np.ndarray:
    """Mono (n,), or stereo (n, 2) when the trace carries a location."""
    p, state, ok = audio_timeline(trace, cfg.sample_rate_hz, sensor_timeout_s)
    mono = Synth(cfg).render(p, state, ok)
    if trace.location is None:
        return mono
    return stereo(mono, location_timeline(trace, cfg.sample_rate_hz, sensor_timeout_s), cfg.pan_length_mm)


def location_timeline(trace: Trace, sr: int, sensor_timeout_s: float) -> np.ndarray:
    """Per audio sample: the location (mm) held from the latest valid sample;
    NaN while the state is off, the sensor lost, or before the first sample."""
    n = int((trace.end_ns - trace.start_ns) * sr / 1e9) + 1
    if trace.location is None or len(trace.t_ns) == 0:
        return np.full(n, np.nan)
    ta = trace.start_ns + (np.arange(n) * (1e9 / sr)).astype(np.int64)
    idx = np.searchsorted(trace.t_ns, ta, side="right") - 1
    j = np.clip(idx, 0, None)
    ok = (idx >= 0) & ((ta - trace.t_ns[j]) <= int(sensor_timeout_s * 1e9))
    return np.where(ok, trace.location[j], np.nan)


def stereo(mono: np.ndarray, location_mm: np.ndarray, length_mm: float) -> np.ndarray:
    """(n, 2) float32: an equal-power pan from the left (the base, 0 mm) to the
    right (the tip, ``length_mm``); centre where the location is NaN."""
    pos = np.clip(np.nan_to_num(np.asarray(location_mm, np.float64) / length_mm, nan=0.5), 0.0, 1.0)
    theta = pos * (np.pi / 2)
    # centre gets cos(pi/4) on both sides: the same power as a mono signal
    left, right = np.cos(theta), np.sin(theta)
    return np.stack([mono * left, mono * right], axis=1).astype(np.float32)


def write_wav(samples: np.ndarray, sr: int, path: str | Path) -> Path:
    """16-bit PCM, mono for (n,) samples and stereo for (n, 2), written atomically."""
    pcm = (np.clip(samples, -1.0, 1.0) * 32767).astype("<i2")
    channels = 1 if pcm.ndim == 1 else pcm.shape[1]
    with atomic_path(path) as tmp:
        with wave.open(str(tmp), "wb") as w:
            w.setnchannels(channels)
            w.setsampwidth(2)
            w.setframerate(sr)
            w.writeframes(pcm.tobytes())
    return Path(path)


class LivePlayer:
    """Plays the runner's output live: ``update`` from the runner, audio from a
    sounddevice callback. :meth:`open` raises ContactguardError with the reason
    when there is no sounddevice or no output device."""

    def __init__(self, cfg: SoundConfig) -> None:
        self.cfg = cfg
        self.synth = Synth(cfg)
        self.p = 0.0
        self.state = False
        self.ok = False
        self._stream = None

    def update(self, p: float, state: bool, ok: bool) -> None:
        self.p, self.state, self.ok = p, state, ok

    def _callback(self, outdata, frames, _time, _status) -> None:  # noqa: ANN001 (sounddevice's signature)
        outdata[:, 0] = self.synth.render(np.full(frames, self.p), np.full(frames, self.state), np.full(frames, self.ok))

    def open(self) -> None:
        from contactguard.errors import ContactguardError

        try:
            import sounddevice as sd
        except (ImportError, OSError) as err:
            raise ContactguardError(
                f"live playback needs the sounddevice package and PortAudio ({err.__class__.__name__}); "
                "pip install sounddevice, or listen through OSC (Pure Data / Max) instead"
            ) from None
        try:
            self._stream = sd.OutputStream(samplerate=self.cfg.sample_rate_hz, channels=1, dtype="float32", callback=self._callback, blocksize=256)
            self._stream.start()
        except Exception as err:  # PortAudioError and friends: no device on this machine
            raise ContactguardError(
                f"no audio output device ({str(err).splitlines()[0][:120]}); run without --play and listen through OSC, or render a WAV with 'contactguard sonify'"
            ) from None

    def close(self) -> None:
        if self._stream is not None:
            self._stream.stop()
            self._stream.close()
