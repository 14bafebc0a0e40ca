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
    assert stats["received"] == 600 - 3 and stats["dropped"] == {"non_finite": 3} and stats["ended"] == "end of stream"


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


def test_run_refuses_a_model_that_needs_actuation_inputs_in_one_line(tiny_model: TinyModel, csv_session: Path, tmp_path: Path) -> None:
    # given a model trained with the motor state as inputs; the stream carries FBG only
    spec = {**tiny_model.spec, "actuation": True, "actuation_signals": ["bend", "tension_balance"]}
    other = write_model_folder(tmp_path / "actuated", tiny_model.clf, tiny_model.onnx_bytes, tiny_model.channel_names, spec)
    out = subprocess.run(
        [sys.executable, "-c", "from contactguard.cli import main; main()", "run", "--replay", str(csv_session), "--model", str(other), "--speed", "0"],
        capture_output=True, text=True, cwd=tmp_path, timeout=120,
    )
    assert out.returncode == 2
    err = out.stderr.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and "Traceback" not in out.stderr
    assert str(other) in err[0] and "actuation inputs (bend, tension_balance)" in err[0] and "align.features.actuation=false" in err[0]
