"""``contactguard run``, ``sonify`` and ``demo`` as an operator uses them."""

from __future__ import annotations

import json
import subprocess
import sys
import wave
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from contactguard.cli import app
from contactguard.recordings import csv_io
from online.conftest import TinyModel, free_udp_port, session, write_model_folder


@pytest.fixture()
def csv_session(tmp_path: Path) -> Path:
    folder = tmp_path / "rec" / "u0"
    csv_io.write_session(session(seed=9, session_id="u0", nan_rows=(10, 11, 12)), folder)
    return folder


def test_sonify_writes_a_wav_of_the_session(tiny_model: TinyModel, csv_session: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "u0.wav"
    res = CliRunner().invoke(app, ["sonify", str(csv_session), "-o", str(out), "--model", str(tiny_model.folder)])
    assert res.exit_code == 0, res.output
    with wave.open(str(out)) as w:
        assert abs(w.getnframes() / w.getframerate() - 6.0) < 0.05
        pcm = np.frombuffer(w.readframes(w.getnframes()), dtype="<i2")
    assert np.abs(pcm).max() > 1000 and "samples in collision" in res.output


def test_run_replays_a_session_and_reports_its_counts(tiny_model: TinyModel, csv_session: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    res = CliRunner().invoke(
        app, ["run", "--replay", str(csv_session), "--speed", "0", "--model", str(tiny_model.folder), "--osc-port", str(free_udp_port())]
    )
    assert res.exit_code == 0, res.output
    stats = json.loads(res.stdout.strip().splitlines()[-1])
    # the 3 lost peaks are held, as ingest holds them
    assert stats["received"] == 600 and stats["dropped"] == {} and stats["lost_peaks_dropped"] == 0 and stats["ended"] == "end of stream"


def test_run_refuses_a_model_of_another_layout_in_one_line(tiny_model: TinyModel, csv_session: Path, tmp_path: Path) -> None:
    meta = json.loads((tiny_model.folder / "metadata.json").read_text())
    channels = list(reversed(meta["channel_names"]))
    other = write_model_folder(tmp_path / "other", tiny_model.clf, tiny_model.onnx_bytes, channels, tiny_model.spec)
    out = subprocess.run(
        [sys.executable, "-c", "from contactguard.cli import main; main()", "run", "--replay", str(csv_session), "--model", str(other), "--speed", "0"],
        capture_output=True, text=True, cwd=tmp_path, timeout=120,
    )
    assert out.returncode == 2
    err = out.stderr.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and "another order" in err[0] and "Traceback" not in out.stderr
    # it names the recording and the model, and a fix that applies to a replay
    assert f"recording {csv_session}" in err[0] and f"model {other}" in err[0]
    assert "runner.stream.channel_names" not in err[0] and "model trained on its layout" in err[0]


def test_demo_writes_sound_and_plot_of_an_unseen_session(tiny_model: TinyModel, csv_session: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    Path("data/interim").mkdir(parents=True)
    Path("data/processed").mkdir(parents=True)
    pd.DataFrame(
        {"session_id": ["o0", "u0"], "role": ["offline", "unseen"], "material": ["abs", "gelatin"], "source_format": ["csv", "csv"], "source_path": ["nowhere", str(csv_session)]}
    ).to_parquet("data/interim/sessions.parquet")
    s = session(seed=9, session_id="u0")
    pd.DataFrame({"session_id": "u0", "t_ns": s.fbg["t_ns"], "label": s.ground_truth["contact"].astype("int8")}).to_parquet("data/processed/unseen.parquet")
    res = CliRunner().invoke(app, ["demo", "--model", str(tiny_model.folder)])
    assert res.exit_code == 0, res.output
    assert Path("reports/demo/u0.wav").stat().st_size > 100_000
    png = Path("reports/demo/u0.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    # the agreement printed is that of batch prediction through the same hysteresis
    from contactguard.decision import Thresholds, apply_hysteresis
    from online.conftest import THRESHOLDS

    raw = s.fbg[tiny_model.channel_names].to_numpy()
    state = apply_hysteresis(tiny_model.batch_probabilities(raw), s.fbg["t_ns"].to_numpy(), Thresholds.from_dict(THRESHOLDS))
    expected = 100 * (state == s.ground_truth["contact"].to_numpy()).mean()
    agree = float(res.output.split("agrees with the vision labels on ")[1].split("%")[0])
    assert abs(agree - expected) <= 1.0


def test_demo_without_a_pipeline_run_says_what_to_do(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from contactguard.errors import DatasetError

    monkeypatch.chdir(tmp_path)
    res = CliRunner().invoke(app, ["demo"])
    assert isinstance(res.exception, DatasetError) and "dvc repro" in str(res.exception)


def test_run_refuses_a_model_that_needs_actuation_inputs_on_a_stream_without_them_in_one_line(tiny_model: TinyModel, csv_session: Path, tmp_path: Path) -> None:
    # given a model trained with the motor state as inputs; an LSL stream carries FBG only
    spec = {**tiny_model.spec, "actuation": True, "actuation_signals": ["bend", "tension_balance"]}
    other = write_model_folder(tmp_path / "actuated", tiny_model.clf, tiny_model.onnx_bytes, tiny_model.channel_names, spec)
    out = subprocess.run(
        [sys.executable, "-c", "from contactguard.cli import main; main()", "run", "--source", "lsl", "--model", str(other)],
        capture_output=True, text=True, cwd=tmp_path, timeout=120,
    )
    assert out.returncode == 2
    err = out.stderr.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and "Traceback" not in out.stderr
    assert str(other) in err[0] and "actuation inputs (bend, tension_balance)" in err[0] and "runner.stream.kind=lsl" in err[0]
    assert "udp or osc or replay" in err[0] and "align.features.actuation=false" in err[0]
def _cli(args: list[str], cwd: Path, env: dict[str, str] | None = None, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    import os

    return subprocess.run(
        [sys.executable, "-c", "from contactguard.cli import main; main()", *args],
        capture_output=True, text=True, cwd=cwd, timeout=timeout, env={**os.environ, **(env or {})},
    )


def _one_error_line(out: subprocess.CompletedProcess[str]) -> str:
    assert out.returncode != 0, out.stdout
    assert "Traceback" not in out.stderr, out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), out.stderr
    return lines[0]


def test_run_listens_on_a_host_name(tiny_model: TinyModel, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    res = CliRunner().invoke(
        app, ["run", "--host", "localhost", "--port", "0", "--duration", "0.2", "--model", str(tiny_model.folder),
              "--osc-host", "localhost", "--osc-port", str(free_udp_port())],
    )
    assert res.exit_code == 0, res.output
    assert "udp on 127.0.0.1:" in res.output and "OSC to 127.0.0.1:" in res.output


def test_an_unknown_host_is_refused_before_the_model_is_loaded(tmp_path: Path) -> None:
    """Given a host that does not resolve and a model that does not exist,
    the host is what is reported: it was checked first, in one line."""
    out = _cli(["run", "--host", "no-such-host.invalid", "--model", str(tmp_path / "no-model")], tmp_path)
    line = _one_error_line(out)
    assert "runner.stream.host" in line and "no-such-host.invalid" in line and "no-model" not in line


def test_allow_from_on_the_command_line_drops_other_senders(tiny_model: TinyModel, tmp_path: Path) -> None:
    import socket
    import time

    from contactguard.online import packet

    port = free_udp_port()
    proc = subprocess.Popen(
        [sys.executable, "-c", "from contactguard.cli import main; main()", "run", "--port", str(port), "--duration", "4",
         "--allow-from", "127.0.0.2", "--allow-from", "127.0.0.3", "--model", str(tiny_model.folder), "--osc-port", str(free_udp_port())],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path,
    )
    try:
        # wait until it listens (the model loads first), then send from an address not allowed and from one allowed
        assert proc.stderr is not None
        while "listening:" not in (line := proc.stderr.readline()):
            assert line, "the runner exited before listening"
        values = np.full(9, 1550.0)
        for k, host in enumerate(["127.0.0.1"] * 5 + ["127.0.0.3"] * 3):
            tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            tx.bind((host, 0))
            tx.sendto(packet.encode(k, time.monotonic_ns(), values), ("127.0.0.1", port))
            tx.close()
        stdout, _ = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    stats = json.loads(stdout.strip().splitlines()[-1])
    assert stats["dropped"].get("not_allowed") == 5 and stats["received"] == 3


def test_a_negative_busy_poll_is_refused_in_one_line(tmp_path: Path) -> None:
    line = _one_error_line(_cli(["run", "--busy-poll", "-0.001", "--model", str(tmp_path / "no-model")], tmp_path))
    assert "busy_poll_s" in line and "no-model" not in line


def test_an_allow_from_that_is_not_an_address_is_refused_in_one_line(tmp_path: Path) -> None:
    line = _one_error_line(_cli(["run", "--allow-from", "rig-pc", "--model", str(tmp_path / "no-model")], tmp_path))
    assert "allow_from" in line and "'rig-pc' is not an IP address" in line


def test_a_model_whose_reference_wavelengths_do_not_fit_its_channels_is_refused(tiny_model: TinyModel, csv_session: Path, tmp_path: Path) -> None:
    """Given an 8-channel model whose metadata carries 9 reference wavelengths,
    loading it names the model and what to do, not a training key."""
    channels = tiny_model.channel_names[:8]
    spec = {**tiny_model.spec, "reference_wavelength_nm": [1550.0] * 9}
    from contactguard.dataset.features import feature_names

    # the ONNX input still fits the metadata's feature list: only the spec is wrong
    bad = write_model_folder(
        tmp_path / "eight", tiny_model.clf, tiny_model.onnx_bytes, channels, spec,
        feature_columns=feature_names(tiny_model.spec, tiny_model.channel_names),
    )
    line = _one_error_line(_cli(["sonify", str(csv_session), "-o", str(tmp_path / "x.wav"), "--model", str(bad)], tmp_path))
    assert f"model {bad}" in line and "9 reference wavelengths for its 8 channels" in line and "re-train it" in line
    assert "align.features" not in line
    assert not (tmp_path / "x.wav").exists()


def test_no_champion_says_to_promote_a_version(registry: str, tmp_path: Path) -> None:
    from mlflow.tracking import MlflowClient

    client = MlflowClient(registry, registry)
    client.delete_registered_model_alias("cg-test", "champion")
    try:
        out = _cli(["run", "--model", "models:/cg-test@champion", "--duration", "0.1"], tmp_path, env={"MLFLOW_TRACKING_URI": registry})
    finally:
        client.set_registered_model_alias("cg-test", "champion", "1")
    line = _one_error_line(out)
    assert "models:/cg-test@champion" in line and "contactguard promote VERSION" in line and "evaluate stage" not in line


@pytest.mark.parametrize(("signum", "exit_code", "ended"), [(2, 0, "interrupted"), (15, 143, "terminated")], ids=["SIGINT", "SIGTERM"])
def test_a_stopped_runner_reports_the_sensor_lost_and_prints_its_counts(
    tiny_model: TinyModel, tmp_path: Path, signum: int, exit_code: int, ended: str
) -> None:
    """Given a runner receiving a stream, when it gets Ctrl-C (SIGINT) or
    SIGTERM, then its last /sensor is 0, it prints the full JSON line of its
    counts and exits 0 or 143."""
    import socket
    import threading
    import time

    from contactguard.online import packet
    from online.test_runner import Receiver

    receiver = Receiver()
    port = free_udp_port()
    proc = subprocess.Popen(
        [sys.executable, "-c", "from contactguard.cli import main; main()", "run", "--port", str(port),
         "--model", str(tiny_model.folder), "--osc-port", str(receiver.port)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path,
    )
    sent = [0]
    sending = threading.Event()
    sending.set()

    def send() -> None:  # 1 kHz until the runner has gone: it is stopped mid-stream
        tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        values = np.full(9, 1550.0)
        while sending.is_set():
            tx.sendto(packet.encode(sent[0], time.monotonic_ns(), values), ("127.0.0.1", port))
            sent[0] += 1
            time.sleep(0.001)
        tx.close()

    sender = threading.Thread(target=send, daemon=True)
    try:
        assert proc.stderr is not None
        while "listening:" not in (line := proc.stderr.readline()):
            assert line, "the runner exited before listening"
        sender.start()
        from online.test_runner import _wait_for

        assert _wait_for(lambda: len(receiver.values("probability")) >= 200, 10.0)
        assert receiver.values("sensor")[-1] == 1
        proc.send_signal(signum)
        stdout, stderr = proc.communicate(timeout=30)
    finally:
        sending.clear()
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
        sender.join(2)
    assert proc.returncode == exit_code, stderr
    assert "Traceback" not in stderr
    stats = json.loads(stdout.strip().splitlines()[-1])
    assert stats["ended"] == ended
    assert 200 <= stats["received"] <= sent[0] and stats["osc_sent"] > stats["received"]
    for key in ("dropped", "seq_missing", "duplicates_dropped", "reordered_dropped", "lost_peaks_dropped", "implausible_dropped", "clock_jumps", "sensor_lost_events", "duration_s"):
        assert key in stats, key
    assert _wait_for(lambda: receiver.values("sensor")[-1:] == [0], 2.0)
    receiver.close()
