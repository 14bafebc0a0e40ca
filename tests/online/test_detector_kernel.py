"""The detector's compiled feature path: it is the default, compiled at load
(the first sample costs no compile), writes nothing into the model folder,
and gives the numpy path's features and probabilities on a recording with
lost samples and a restart."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from contactguard.artifact import load as load_model
from contactguard.dataset import kernel as feature_kernel
from contactguard.dataset.features import compute_stream
from contactguard.online.config import RunnerConfig
from contactguard.online.runner import Detector, build_detector, replay_trace
from online.conftest import export_onnx, session, write_model_folder

pytestmark = pytest.mark.skipif(not feature_kernel.AVAILABLE, reason="numba not importable: the detector uses the numpy path")

SPEC = {"raw": False, "shape": True, "temporal": {"lags_ms": [100, 250]}}


@pytest.fixture(scope="module")
def model_folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from sklearn.ensemble import GradientBoostingClassifier

    sessions = [session(seed=k, duration_s=8.0) for k in range(2)]
    channels = sessions[0].meta.channel_names
    x = np.concatenate([compute_stream(s.fbg["t_ns"].to_numpy(), s.fbg[channels].to_numpy(), SPEC, channels) for s in sessions])
    y = np.concatenate([s.ground_truth["contact"].to_numpy() for s in sessions])
    clf = GradientBoostingClassifier(n_estimators=30, max_depth=3, learning_rate=0.3, random_state=0).fit(x, y)
    return write_model_folder(tmp_path_factory.mktemp("models") / "sklearn_gbm", clf, export_onnx(clf, x.shape[1]), channels, SPEC)


def _recording() -> Any:
    s = session(seed=31, duration_s=6.0, nan_rows=(7, 200))
    # a 600 ms hole: longer than twice the largest lag, the window restarts
    s.fbg = s.fbg.drop(index=range(300, 360)).reset_index(drop=True)
    return s


def test_the_kernel_detector_equals_the_numpy_detector(model_folder: Path) -> None:
    # given the model folder as written, and a detector built the runner's way
    before = sorted((p.name, p.stat().st_mtime_ns) for p in model_folder.rglob("*"))
    model = load_model(str(model_folder))
    fast, _ = build_detector(model, RunnerConfig(model_uri="unused"))
    s = _recording()
    channels = model.channel_names
    # when its first sample comes, the compile was already paid at load
    t0 = time.perf_counter()
    fast.step(s.fbg[channels].to_numpy()[0], int(s.fbg["t_ns"].iloc[0]))
    assert time.perf_counter() - t0 < 0.1  # numba's compile or cache read takes 0.5 s or more
    # and a replay through it and through the numpy path give the same numbers
    reference, _ = build_detector(model, RunnerConfig(model_uri="unused"))
    slow = Detector(model, reference.predictor, reference.thresholds, kernel=False)
    fast.reset()
    t_ns = s.fbg["t_ns"].to_numpy()
    w = s.fbg[channels].to_numpy()
    seen = np.flatnonzero(np.isfinite(w).all(axis=1))  # what the sources pass on
    p = np.empty((seen.size, 2))
    for k, i in enumerate(seen):
        p[k] = fast.step(w[i], int(t_ns[i])), slow.step(w[i], int(t_ns[i]))
        assert fast.state == slow.state
        # NaN where the other path has NaN, else within 1e-9 (a NaN must not hide in a max)
        np.testing.assert_allclose(fast.features, slow.features, rtol=0, atol=1e-9, equal_nan=True)
    assert np.abs(p[:, 0] - p[:, 1]).max() <= 1e-6
    # replay (sonify, demo) goes through the same kernel: with the lost peaks
    # held as ingest holds them, it gives the numpy detector's replay
    slow_replay = Detector(model, reference.predictor, reference.thresholds, reference.guard, kernel=False)
    a, b = replay_trace(fast, s).p, replay_trace(slow_replay, s).p
    assert a.shape == b.shape and a.size >= seen.size
    assert np.abs(a - b).max() <= 1e-6
    assert p[:, 0].std() > 0.05  # the recording has contact: the comparison covers both states
    assert sorted((p.name, p.stat().st_mtime_ns) for p in model_folder.rglob("*")) == before
