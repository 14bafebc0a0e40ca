"""A model with temporal features, live: a recording streamed through the
runner gives align's batch features (max |delta| <= 1e-9) and batch
prediction's probabilities, at the stream's start, across lost peaks (NaN,
held as ingest holds them) and dropped samples, and after a gap long enough
to restart the window."""

from __future__ import annotations

import socket
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from contactguard.dataset.features import compute_stream, feature_names, sample_feature_names
from contactguard.online.config import RunnerConfig
from contactguard.artifact import load as load_model
from contactguard.online.osc import OscOut
from contactguard.online.runner import Runner, build_detector, replay_trace
from contactguard.online.sources import ReplaySource
from online.conftest import export_onnx, session, write_model_folder
from online.test_runner import ingest_filled

# the default lags (conf/align): the window spans 250 ms, and restarts after a gap of 500
SPEC = {"raw": False, "shape": True, "temporal": {"lags_ms": [20, 50, 100, 250]}}
MS = 1_000_000


@pytest.fixture(scope="module")
def temporal_model(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Any, list[str]]:
    from sklearn.ensemble import GradientBoostingClassifier

    sessions = [session(seed=k, duration_s=10.0) for k in range(3)]
    channels = sessions[0].meta.channel_names
    x = np.concatenate([compute_stream(s.fbg["t_ns"].to_numpy(), s.fbg[channels].to_numpy(), SPEC, channels) for s in sessions])
    y = np.concatenate([s.ground_truth["contact"].to_numpy() for s in sessions])
    clf = GradientBoostingClassifier(n_estimators=40, max_depth=3, learning_rate=0.3, random_state=0).fit(x, y)
    folder = write_model_folder(tmp_path_factory.mktemp("models") / "sklearn_gbm", clf, export_onnx(clf, x.shape[1]), channels, SPEC)
    return folder, clf, channels


def _recording_with_losses() -> Any:
    s = session(seed=21, duration_s=10.0, nan_rows=(5, 6, 300))
    fbg = s.fbg
    # dropped: 4 samples (40 ms, the window keeps its segment), then 50 samples
    # (a 510 ms gap, more than twice the largest lag: the window restarts)
    fbg = fbg.drop(index=[*range(150, 154), *range(600, 650)]).reset_index(drop=True)
    s.fbg = fbg
    return s


def test_streamed_features_and_probabilities_equal_the_batch(temporal_model: tuple[Path, Any, list[str]]) -> None:
    folder, clf, channels = temporal_model
    s = _recording_with_losses()
    model = load_model(str(folder))
    cfg = RunnerConfig(model_uri="unused")
    detector, _ = build_detector(model, cfg)
    assert model.feature_columns == feature_names(SPEC, channels)
    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind(("127.0.0.1", 0))
    rows: list[np.ndarray] = []

    def keep(p: float, state: bool, ok: bool) -> None:
        if ok:
            rows.append(detector.features.copy())

    runner = Runner(detector, ReplaySource(s, speed=0), OscOut("127.0.0.1", sink.getsockname()[1]), cfg, trace=True, on_update=keep)
    stats = runner.run(duration_s=30)
    runner.out.close()
    sink.close()
    assert stats.ended == "end of stream" and stats.dropped == {} and stats.lost_peaks_dropped == 0
    t, p, _ = runner.trace_arrays()
    streamed = np.asarray(rows)

    # the batch features, as align computes them from ingest's table (short runs
    # of lost peaks held at the last value), on the samples the stream saw
    w = ingest_filled(s.fbg, channels)
    np.testing.assert_array_equal(t, s.fbg["t_ns"].to_numpy())
    batch = compute_stream(t, w, SPEC, channels)
    assert np.abs(streamed - batch).max() <= 1e-9

    n_sample = len(sample_feature_names(SPEC, channels))
    temporal = streamed[:, n_sample:]
    restart = np.flatnonzero(np.diff(t) > 200 * MS) + 1
    assert restart.size == 1
    # at the stream's start and after the restart the reference is the segment's first sample
    assert np.all(temporal[0] == 0.0) and np.all(temporal[restart[0]] == 0.0)
    assert np.abs(temporal[restart[0] + 15 :]).max() > 0  # and it moves once the window fills
    # the probabilities of batch prediction on the batch features
    assert np.abs(p - clf.predict_proba(batch)[:, 1]).max() <= 1e-6
    # replay (sonify, demo) is the same path
    np.testing.assert_array_equal(replay_trace(detector, s).p, p)
    assert np.abs(detector.features - batch[-1]).max() <= 1e-9
    with pytest.raises(ValueError):
        detector.features[0] = 1.0  # read-only: the detector owns its row
