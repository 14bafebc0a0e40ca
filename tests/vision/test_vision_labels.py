"""Labelling a frames table, measuring it against ground truth, and the label stage."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from contactguard.config import load_params
from contactguard.errors import RecordingError
from support import vision as sy
from contactguard.vision.labels import LABEL_COLUMNS, label_frames
from contactguard.vision.quality import measure, scene_times_ns

ROOT = Path(__file__).resolve().parents[2]
SCENE = sy.Scene(obstacles=(sy.Oval(228, 128, 22, 15, 30), sy.Oval(95, 120, 24, 18, 0)))


@pytest.fixture(scope="module")
def session() -> sy.SyntheticSession:
    return sy.make_session("s0", SCENE, duration_s=8.0, offset_ns=45_000_000, drift_ppm=40.0, seed=3, encoding="jpeg")


@pytest.fixture(scope="module")
def cfg():  # type: ignore[no-untyped-def]
    return load_params(ROOT / "params.yaml").vision


def test_labels_table_has_the_contract_columns_and_matches_truth(session: sy.SyntheticSession, cfg) -> None:  # type: ignore[no-untyped-def]
    labels = label_frames(session.frames, cfg, progress=False)
    assert tuple(labels.columns) == LABEL_COLUMNS
    assert labels["collision"].dtype == np.int8 and labels["valid"].dtype == bool
    assert len(labels) == len(session.frames) and labels["valid"].all()
    truth = session.frame_contact
    assert 0.1 < truth.mean() < 0.9  # both classes present
    assert np.mean(labels["collision"].to_numpy() == truth) >= 0.95
    hit = labels[labels["collision"] == 1]
    assert hit["contact_x_px"].notna().all() and labels.loc[labels["collision"] == 0, "contact_x_px"].isna().all()


def test_undecodable_frame_names_session_and_frame(session: sy.SyntheticSession, cfg) -> None:  # type: ignore[no-untyped-def]
    frames = session.frames.head(5).copy()
    frames.at[2, "data"] = b"not an image"
    with pytest.raises(RecordingError) as err:
        label_frames(frames, cfg, progress=False, source="frames.parquet")
    msg = str(err.value)
    assert "frames.parquet" in msg and "session s0 frame 2" in msg and "\n" not in msg
    # when asked to, it is labelled invalid and the rest go on
    labels = label_frames(frames, cfg.model_copy(update={"skip_undecodable": True}), progress=False)
    assert labels["valid"].tolist() == [True, True, False, True, True]


def test_labels_in_two_worker_processes_equal_those_of_one(session: sy.SyntheticSession, cfg) -> None:  # type: ignore[no-untyped-def]
    batches = [session.frames.iloc[i : i + 40] for i in range(0, len(session.frames), 40)]
    one = label_frames(iter(batches), cfg, total=len(session.frames), progress=False, workers=1)
    two = label_frames(iter(batches), cfg, total=len(session.frames), progress=False, workers=2)
    assert len(batches) > 4 and len(two) == len(session.frames)
    pd.testing.assert_frame_equal(one, two)


def test_an_undecodable_frame_in_a_worker_process_names_session_and_frame(session: sy.SyntheticSession, cfg) -> None:  # type: ignore[no-untyped-def]
    frames = session.frames.head(30).copy()
    frames.at[17, "data"] = b"not an image"
    with pytest.raises(RecordingError) as err:
        label_frames(iter([frames.iloc[:10], frames.iloc[10:20], frames.iloc[20:]]), cfg, progress=False, source="frames.parquet", workers=2)
    msg = str(err.value)
    assert "frames.parquet" in msg and "session s0 frame 17" in msg and "\n" not in msg


def test_missing_column_is_named(cfg) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(RecordingError, match="frame_index"):
        label_frames(pd.DataFrame({"session_id": [], "t_ns": [], "data": []}), cfg, source="frames.parquet")


def test_scene_times_invert_the_simulators_clock() -> None:
    scene = 5_000_000_000 + np.arange(0, 100) * 33_333_333
    offset, drift = 45_000_000, 40.0
    stamp = scene + offset + np.round(drift * 1e-6 * (scene - scene[0])).astype(np.int64)
    assert np.abs(scene_times_ns(stamp, offset, drift) - scene).max() <= 1


def _truth_labels(s: sy.SyntheticSession, shift: int = 0) -> pd.DataFrame:
    """Labels equal to the drawn truth, optionally ``shift`` frames late."""
    truth = np.roll(s.frame_contact, shift)
    if shift:
        truth[:shift] = s.frame_contact[0]
    return pd.DataFrame(
        {"session_id": s.frames["session_id"], "frame_index": s.frames["frame_index"], "t_ns": s.frames["t_ns"],
         "collision": truth.astype(np.int8), "valid": True}
    )


def test_measure_reports_agreement_and_lag_in_frames(session: sy.SyntheticSession) -> None:
    exact = measure(_truth_labels(session), session.sessions, session.ground_truth)
    assert exact["agreement_with_ground_truth"] > 0.98  # 100 Hz truth vs 30 Hz frames: only sampling
    assert exact["lag_frames"]["all"]["max_abs_frames"] == 0
    assert exact["lag_frames"]["all"]["n"] >= 2
    late = measure(_truth_labels(session, shift=2), session.sessions, session.ground_truth)
    assert late["lag_frames"]["onset"]["median_frames"] == 2
    assert late["agreement_with_ground_truth"] < exact["agreement_with_ground_truth"]
    # without the camera clock there is nothing to measure against
    no_clock = session.sessions.assign(meta_json=json.dumps({"extra": {}}))
    assert measure(_truth_labels(session), no_clock, session.ground_truth)["not_measured"] == ["s0"]


def _write_ingest(root: Path, s: sy.SyntheticSession) -> None:
    interim = root / "data/interim"
    interim.mkdir(parents=True)
    s.sessions.to_parquet(interim / "sessions.parquet")
    s.frames.to_parquet(interim / "frames.parquet")
    s.fbg.to_parquet(interim / "fbg.parquet")
    s.ground_truth.to_parquet(interim / "ground_truth.parquet")


@pytest.mark.slow
def test_label_stage_writes_labels_report_figure_and_logs(in_tmp_project: Path, session: sy.SyntheticSession) -> None:
    import mlflow

    from contactguard.stages import label

    _write_ingest(in_tmp_project, session)
    label.main()
    labels = pd.read_parquet(in_tmp_project / "data/labels/labels.parquet")
    report = json.loads((in_tmp_project / "reports/label.json").read_text())
    assert len(labels) == report["frames"] == len(session.frames)
    assert report["agreement_with_ground_truth"] >= 0.95
    assert "frames_per_s" not in report and "lag_frames" in report  # the rate is a timing: beside it
    assert json.loads((in_tmp_project / "reports/timings/label.json").read_text())["frames_per_s"] > 0
    assert (in_tmp_project / "reports/figures/labels.png").stat().st_size > 10_000
    run = mlflow.search_runs(experiment_names=["contactguard"], output_format="list")[0]
    assert run.data.metrics["agreement_with_ground_truth"] == pytest.approx(report["agreement_with_ground_truth"])
    assert run.data.tags["dvc_stage"] == "label"
