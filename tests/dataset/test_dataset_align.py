"""Alignment: the camera's offset is found to within a frame, every sample
gets the label valid at its time, samples without one are dropped and counted."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from contactguard.config import load_params
from contactguard.dataset.align import build_dataset
from contactguard.dataset.config import AlignConfig
from contactguard.dataset.features import feature_names
from contactguard.errors import DatasetError
from support import vision as sy
from contactguard.vision.labels import label_frames

ROOT = Path(__file__).resolve().parents[2]
SCENE = sy.Scene(obstacles=(sy.Oval(228, 128, 22, 15, 30), sy.Oval(95, 120, 24, 18, 0)))
FRAME_NS = 1e9 / 30


@pytest.fixture(scope="module")
def params():  # type: ignore[no-untyped-def]
    return load_params(ROOT / "params.yaml")


@pytest.fixture(scope="module")
def data(params):  # type: ignore[no-untyped-def]
    parts = [
        sy.make_session("off0", SCENE, duration_s=16.0, offset_ns=52_000_000, drift_ppm=55.0, seed=1),
        sy.make_session("uns0", SCENE, role="unseen", material="gelatin", duration_s=16.0, offset_ns=-20_000_000, drift_ppm=-30.0, seed=2, encoding="jpeg"),
    ]
    s = sy.concat(parts)
    labels = label_frames(s.frames, params.vision, progress=False)
    return s, labels


def test_offset_estimate_lands_within_a_frame_of_the_truth(data, params) -> None:  # type: ignore[no-untyped-def]
    s, labels = data
    _, _, _, report = build_dataset(s.sessions, s.fbg, labels, s.ground_truth, params.align, progress=False)
    for sid, true_ns in (("off0", 52_000_000), ("uns0", -20_000_000)):
        r = report["per_session"][sid]
        assert r["offset_method"] == "xcorr+drift"
        assert abs(r["offset_estimate_ns"] - true_ns) < FRAME_NS, sid
        assert abs(r["offset_error_ns"]) < 5e6  # in practice a few ms
    assert report["offset_abs_error_ns"]["sessions"] == 2


def test_samples_get_labels_on_the_fbg_clock(data, params) -> None:  # type: ignore[no-untyped-def]
    s, labels = data
    offline, unseen, meta, report = build_dataset(s.sessions, s.fbg, labels, s.ground_truth, params.align, progress=False)
    assert list(offline.columns) == [
        "session_id", "placement_id", "material", "role", "t_ns", *meta["feature_columns"], "label", "gt_contact",
        "label_s_mm", "gt_s_mm", "gt_force_n",
    ]
    # the vision location rides with the collision label only
    assert offline.loc[offline["label"] == 0, "label_s_mm"].isna().all()

    assert set(offline["session_id"]) == {"off0"} and set(unseen["session_id"]) == {"uns0"}
    assert offline["label"].dtype == np.int8 and offline["gt_contact"].dtype == np.int8
    channels = [f"f{f}_n{n}" for f in range(3) for n in range(3)]
    # the configured spec, with the reference wavelength align fitted when it needs one; the
    # regressors' cable residuals not used (these recordings have no motor state: no cable map)
    used = params.align.features.model_copy(update={"actuation": False})
    fitted = {**used.dump(), "reference_wavelength_nm": meta["features"]["reference_wavelength_nm"]}
    assert meta == {
        "feature_columns": feature_names(params.align.features, channels),
        "channel_names": channels,
        "features": fitted,
        "label": "label",
        "group": "placement_id",
        "location_label": "label_s_mm",
        "force_label": "gt_force_n",  # the synthetic ground truth records the force
        "wavelength_range_nm": meta["wavelength_range_nm"],
    }
    # the raw wavelengths the offline session held, per channel: what the runner's plausibility check widens
    off_fbg = s.fbg[s.fbg["session_id"] == "off0"][channels]
    assert meta["wavelength_range_nm"] == {"min": off_fbg.min().tolist(), "max": off_fbg.max().tolist()}
    assert all(1500 < lo < hi < 1600 for lo, hi in zip(*meta["wavelength_range_nm"].values(), strict=True))
    if params.align.features.uses_log and params.align.features.reference_wavelength_nm is None:
        assert report["reference_wavelength"]["source"] == "fitted" and len(fitted["reference_wavelength_nm"]) == 9
    both = pd.concat([offline, unseen])
    assert np.mean(both["label"] == both["gt_contact"]) >= 0.95
    assert report["labelled_fraction"] > 0.99


def test_uncorrected_offset_costs_agreement(data, params) -> None:  # type: ignore[no-untyped-def]
    # the correction matters: assuming a 150 ms error moves every transition
    s, labels = data
    wrong = params.align.model_copy(update={"offset": params.align.offset.model_copy(update={"estimate": False, "fixed_offset_s": -0.15})})
    good, *_ = build_dataset(s.sessions, s.fbg, labels, s.ground_truth, params.align, progress=False)
    bad, *_ = build_dataset(s.sessions, s.fbg, labels, s.ground_truth, wrong, progress=False)
    assert np.mean(bad["label"] == bad["gt_contact"]) < np.mean(good["label"] == good["gt_contact"]) - 0.02


def test_samples_without_a_label_in_tolerance_are_dropped_and_counted(data, params) -> None:  # type: ignore[no-untyped-def]
    s, labels = data
    t0 = labels["t_ns"].min()
    gap = (labels["t_ns"] > t0 + 4e9) & (labels["t_ns"] < t0 + 5e9)  # one second without frames
    cfg = AlignConfig.model_validate({**params.align.model_dump(), "tolerance_s": 0.05})
    offline, _, _, report = build_dataset(s.sessions, s.fbg, labels[~gap], s.ground_truth, cfg, progress=False)
    r = report["per_session"]["off0"]
    # ~1 s less the tolerance on either side, at 100 Hz
    assert 80 <= r["dropped_samples"] <= 100
    assert r["labelled_samples"] == len(offline) == r["fbg_samples"] - r["dropped_samples"]


def test_a_still_cm_falls_back_to_the_configured_offset(params) -> None:  # type: ignore[no-untyped-def]
    s = sy.make_session("still", sy.Scene(), duration_s=4.0, offset_ns=40_000_000, seed=4)
    still_frames = s.frames.assign(data=[sy.encode(sy.draw(sy.Scene(), 0.2))] * len(s.frames))
    fbg = s.fbg.copy()
    for c in fbg.columns[2:]:
        fbg[c] = fbg[c].iloc[0]
    labels = label_frames(still_frames, params.vision, progress=False)
    _, _, _, report = build_dataset(s.sessions, fbg, labels, None, params.align, progress=False)
    r = report["per_session"]["still"]
    assert r["offset_method"] == "fallback" and r["offset_estimate_ns"] == 0


def test_mixed_channel_layouts_are_refused_naming_the_session(data, params) -> None:  # type: ignore[no-untyped-def]
    s, labels = data
    sessions = s.sessions.copy()
    sessions.loc[1, "channel_names"] = json.dumps(["a", "b"])
    with pytest.raises(DatasetError, match="session uns0"):
        build_dataset(sessions, s.fbg, labels, s.ground_truth, params.align, progress=False)


def test_missing_label_column_is_named(data, params) -> None:  # type: ignore[no-untyped-def]
    s, labels = data
    with pytest.raises(DatasetError, match="labels.parquet: lacks column.*cm_cx_px"):
        build_dataset(s.sessions, s.fbg, labels.drop(columns=["cm_cx_px"]), s.ground_truth, params.align, progress=False)


@pytest.mark.slow
def test_align_stage_writes_the_dataset_and_report(in_tmp_project: Path, data) -> None:  # type: ignore[no-untyped-def]
    from contactguard.stages import align

    s, labels = data
    interim = in_tmp_project / "data/interim"
    interim.mkdir(parents=True)
    for name in ("sessions", "fbg", "ground_truth"):
        getattr(s, name).to_parquet(interim / f"{name}.parquet")
    (in_tmp_project / "data/labels").mkdir(parents=True)
    labels.to_parquet(in_tmp_project / "data/labels/labels.parquet")
    # motor state at every sample: the CM held straight by equal strokes
    motors = s.fbg[["session_id", "t_ns"]].assign(position_left_m=2.5e-4, position_right_m=2.5e-4)
    motors.to_parquet(interim / "motors.parquet")
    align.main()
    processed = in_tmp_project / "data/processed"
    meta = json.loads((processed / "dataset.json").read_text())
    offline = pd.read_parquet(processed / "offline.parquet")
    unseen = pd.read_parquet(processed / "unseen.parquet")
    report = json.loads((in_tmp_project / "reports/align.json").read_text())
    assert len(offline) == report["offline_samples"] and len(unseen) == report["unseen_samples"]
    assert meta["feature_columns"] == report["feature_columns"]
    assert report["offset_abs_error_ns"]["max"] < FRAME_NS
    # and the coverage of bend: every labelled sample's period in the 0 to 5 degree bin
    coverage = json.loads((in_tmp_project / "reports/coverage.json").read_text())
    assert {r["bin_lo_deg"] for r in coverage["rows"]} == {0.0}
    seconds = sum(r["free_s"] + r["contact_s"] for r in coverage["rows"])
    assert seconds == pytest.approx((len(offline) + len(unseen)) * 0.01, rel=1e-3)
    assert "| 0 to 5 |" in (in_tmp_project / "reports/coverage.md").read_text()


def test_temporal_features_of_align_equal_a_sample_by_sample_stream(data, params) -> None:  # type: ignore[no-untyped-def]
    # given the default features plus the temporal ones, and a lost peak
    from contactguard.dataset.config import TemporalSpec
    from contactguard.dataset.features import make_transform, sample_feature_names, temporal_base
    from contactguard.dataset.temporal import TemporalWindow

    s, labels = data
    fbg = s.fbg.copy()
    channels = [f"f{f}_n{n}" for f in range(3) for n in range(3)]
    lost = fbg.index[fbg["session_id"] == "off0"][[40, 41, 500]]
    fbg.loc[lost, channels[4]] = np.nan
    spec = params.align.features.model_copy(update={"temporal": TemporalSpec(lags_ms=(20, 50, 100))})
    cfg = params.align.model_copy(update={"features": spec})
    offline, _, meta, _ = build_dataset(s.sessions, fbg, labels, s.ground_truth, cfg, progress=False)
    names = meta["feature_columns"]
    assert meta["features"]["temporal"]["lags_ms"] == [20.0, 50.0, 100.0]
    # when every sample of the session is streamed one at a time, as the runner does
    fitted = spec.model_copy(update={"reference_wavelength_nm": tuple(meta["features"]["reference_wavelength_nm"])})
    n_sample = len(sample_feature_names(fitted, channels))
    transform, base = make_transform(fitted, channels), temporal_base(fitted, channels)
    session = fbg[fbg["session_id"] == "off0"].sort_values("t_ns")
    row = np.zeros(len(names))
    window = TemporalWindow(base.stop - base.start, fitted.temporal.lags_ns, fitted.temporal.max_gap_ns, row[n_sample:])
    streamed = []
    for t, w in zip(session["t_ns"].tolist(), session[channels].to_numpy(), strict=True):
        row[:n_sample] = transform(w)[0]
        window.update(t, row[base])
        streamed.append(row.copy())
    online = pd.DataFrame(streamed, columns=names).assign(t_ns=session["t_ns"].to_numpy())
    # then align's rows (labelled samples only; their references may be unlabelled) hold the same numbers
    batch = offline[offline["session_id"] == "off0"]
    at = online.set_index("t_ns").loc[batch["t_ns"], names].to_numpy()
    got = batch[names].to_numpy()
    assert np.array_equal(np.isnan(at), np.isnan(got)) and np.isnan(got).any()
    assert np.nanmax(np.abs(at - got)) <= 1e-9


def test_without_a_force_topic_there_is_no_force_label_and_nothing_fails(data, params) -> None:  # type: ignore[no-untyped-def]
    s, labels = data
    offline, unseen, meta, _ = build_dataset(s.sessions, s.fbg, labels, s.ground_truth, params.align, progress=False, with_force=False)
    assert meta["force_label"] is None
    assert offline["gt_force_n"].isna().all() and unseen["gt_force_n"].isna().all()
    # the location label is there all the same: what a lab's camera gives
    assert offline.loc[offline["label"] == 1, "label_s_mm"].notna().mean() > 0.9
