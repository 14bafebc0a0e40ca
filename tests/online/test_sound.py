"""The built-in sound: silent when safe, a pulsed tone that rises with the
probability, a distinct alarm and a distinct sensor-lost cue; WAV files that
play."""

from __future__ import annotations

import wave
from pathlib import Path

import numpy as np
import pytest

from contactguard.online.config import SoundConfig
from contactguard.online.sound import Synth, Trace, audio_timeline, render_trace, write_wav

CFG = SoundConfig()
SR = CFG.sample_rate_hz


def _render(p: float, state: bool = False, ok: bool | int = True, seconds: float = 2.0) -> np.ndarray:
    n = int(seconds * SR)
    return Synth(CFG).render(np.full(n, p), np.full(n, state), np.full(n, ok))


def _peak_hz(x: np.ndarray) -> float:
    spec = np.abs(np.fft.rfft(x * np.hanning(len(x))))
    return float(np.fft.rfftfreq(len(x), 1 / SR)[np.argmax(spec)])


def _pulses_per_s(x: np.ndarray) -> float:
    on = (np.abs(x) > 1e-3).astype(int)
    # a pulse starts where the tone has been off for more than a carrier period
    sounding = (np.convolve(on, np.ones(SR // 200), "same") > 0).astype(int)
    starts = np.flatnonzero(np.diff(sounding) == 1)
    return len(starts) / (len(x) / SR)


def test_silent_below_the_threshold() -> None:
    assert np.abs(_render(0.29)).max() == 0.0
    assert np.abs(_render(0.31)).max() > 0.1


def test_pitch_and_pulse_rate_rise_with_probability() -> None:
    low, high = _render(0.3001), _render(1.0)
    assert abs(_peak_hz(low) - 440) < 15 and abs(_peak_hz(high) - 880) < 15
    assert abs(_pulses_per_s(low) - 2) <= 0.6 and abs(_pulses_per_s(high) - 10) <= 1.0


def test_alarm_and_sensor_lost_sound_unlike_the_tone() -> None:
    tone = _render(0.7)
    alarm = _render(0.7, state=True)
    lost = _render(0.7, ok=False)
    assert _peak_hz(alarm) in (1175.0, 1568.0) or min(abs(_peak_hz(alarm) - f) for f in (1175, 1568)) < 10
    assert abs(_peak_hz(lost) - 196) < 10
    # the alarm never pauses as the pulsed tone does; the lost cue is bursts
    assert (np.abs(alarm) > 1e-3).mean() > 0.9 > (np.abs(tone) > 1e-3).mean()
    assert 0.1 < (np.abs(lost) > 1e-3).mean() < 0.4


@pytest.mark.parametrize("state", [False, True])
def test_a_faulty_sensor_sounds_as_lost_never_as_silence_or_all_clear(state: bool) -> None:
    """/sensor 2 (fault) plays the lost buzz, over the tone and over the alarm."""
    lost = _render(0.7, state=state, ok=0)
    np.testing.assert_array_equal(_render(0.7, state=state, ok=2), lost)
    np.testing.assert_array_equal(_render(0.1, state=state, ok=2), lost)  # not the silence of a low probability


def test_timeline_reports_loss_after_the_timeout() -> None:
    t = np.array([0, 10, 20, 500, 510], dtype=np.int64) * 1_000_000  # a 480 ms gap
    tr = Trace(t, np.array([0.1, 0.2, 0.9, 0.9, 0.1]), np.array([0, 0, 1, 1, 0], dtype=np.int8), 0, int(t[-1]))
    p, state, ok = audio_timeline(tr, 1000, sensor_timeout_s=0.05)
    assert ok[:71].all() and not ok[71:500].any() and ok[500:].all()
    assert state[30] == 1 and p[15] == 0.2


def test_wav_is_mono_16_bit_of_the_session_length(tmp_path: Path) -> None:
    t = np.arange(0, 2_000_000_000, 10_000_000, dtype=np.int64)
    tr = Trace(t, np.linspace(0, 1, len(t)), (np.arange(len(t)) > 150).astype(np.int8), 0, int(t[-1]))
    path = write_wav(render_trace(tr, CFG, 0.05), SR, tmp_path / "out.wav")
    with wave.open(str(path)) as w:
        assert (w.getnchannels(), w.getsampwidth(), w.getframerate()) == (1, 2, SR)
        assert abs(w.getnframes() / SR - 1.99) < 0.01
        pcm = np.frombuffer(w.readframes(w.getnframes()), dtype="<i2")
    assert pcm[: int(0.5 * SR)].max() == 0  # p < 0.3 for the first 0.6 s
    assert np.abs(pcm).max() > 5000


def test_location_moves_the_alarm_from_left_at_the_base_to_right_at_the_tip(tmp_path) -> None:  # type: ignore[no-untyped-def]
    import wave as _wave

    from contactguard.online.config import SoundConfig
    from contactguard.online.sound import Trace, render_trace, write_wav

    n = 400  # 4 s at 100 Hz, in collision throughout: at the base for 2 s, then at the tip
    t = np.arange(n, dtype=np.int64) * 10_000_000
    loc = np.where(np.arange(n) < n // 2, 0.0, 35.0)
    trace = Trace(t, np.full(n, 0.95), np.ones(n, np.int8), int(t[0]), int(t[-1]), loc)
    cfg = SoundConfig()
    audio = render_trace(trace, cfg, sensor_timeout_s=0.05)
    assert audio.ndim == 2 and audio.shape[1] == 2
    half = len(audio) // 2
    first, second = audio[: half - 100], audio[half + 100 :]
    assert np.abs(first[:, 0]).mean() > 20 * np.abs(first[:, 1]).mean()  # the base: left
    assert np.abs(second[:, 1]).mean() > 20 * np.abs(second[:, 0]).mean()  # the tip: right
    # no location (state off): the centre, the same on both sides
    off = Trace(t, np.full(n, 0.5), np.zeros(n, np.int8), int(t[0]), int(t[-1]), np.full(n, np.nan))
    centre = render_trace(off, cfg, sensor_timeout_s=0.05)
    np.testing.assert_allclose(centre[:, 0], centre[:, 1])
    path = write_wav(audio, cfg.sample_rate_hz, tmp_path / "stereo.wav")
    with _wave.open(str(path)) as w:
        assert w.getnchannels() == 2 and w.getnframes() == len(audio)
