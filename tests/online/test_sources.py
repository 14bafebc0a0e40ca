"""Replay reads a recording as ingest reads it: the same reader, the same
``source`` section (topics, channel names, manifest)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from contactguard.errors import RecordingError
from contactguard.online.sources import ReplaySource, read_recording
from contactguard.recordings.config import SourceConfig, TopicsConfig
from contactguard.recordings.ingest import ingest
from support.recordings import FLOAT64_MULTIARRAY

T0 = 1_700_000_000_000_000_000
CHANNELS = ["g0", "g1", "g2", "g3"]
def _lab_recording(path: Path) -> tuple[np.ndarray, np.ndarray, bytes]:
    """A lab's MCAP as its own tools write it: the interrogator's peaks as ROS 2
    CDR ``std_msgs/Float64MultiArray`` on ``/sensor/raw`` (mcap_ros2's writer),
    the camera as protobuf ``foxglove.CompressedImage`` (mcap_protobuf's
    schema), no contactguard metadata. Returns the FBG times, values and the image."""
    from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
    from mcap_protobuf.schema import register_schema
    from mcap_ros2.writer import Writer as Ros2Writer

    import cv2

    png = cv2.imencode(".png", np.full((24, 32, 3), 90, dtype=np.uint8))[1].tobytes()
    rng = np.random.default_rng(4)
    t_ns = T0 + np.arange(400, dtype=np.int64) * 1_000_000  # 1 kHz
    values = 1530.0 + 5.0 * np.arange(len(CHANNELS)) + rng.normal(0, 0.01, (len(t_ns), len(CHANNELS)))
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("wb") as f:
        writer = Ros2Writer(f)
        schema = writer.register_msgdef("std_msgs/msg/Float64MultiArray", FLOAT64_MULTIARRAY)
        # one file, two encodings: the protobuf channel goes on the same MCAP writer
        mcap = writer._writer  # noqa: SLF001 (mcap_ros2 exposes no other way to add a non-ROS channel)
        camera = mcap.register_channel("/camera/overhead/image/compressed", "protobuf", register_schema(mcap, CompressedImage))
        for k, (t, row) in enumerate(zip(t_ns.tolist(), values.tolist(), strict=True)):
            writer.write_message("/sensor/raw", schema, {"layout": {"dim": [], "data_offset": 0}, "data": row}, log_time=t + 300_000, publish_time=t)
            if k % 40 == 0:
                img = CompressedImage(frame_id="overhead", format="png", data=png)
                img.timestamp.FromNanoseconds(t)
                mcap.add_message(camera, log_time=t + 2_000_000, data=img.SerializeToString(), publish_time=t, sequence=k // 40)
        writer.finish()
    return t_ns, values, png


@pytest.fixture()
def lab(tmp_path: Path) -> tuple[Path, Path, SourceConfig, np.ndarray, np.ndarray, bytes]:
    root = tmp_path / "lab"
    rec = root / "2026-05-02" / "run07.mcap"
    t_ns, values, png = _lab_recording(rec)
    (root / "manifest.csv").write_text("recording,session_id,role,material,placement_id\n2026-05-02/run07.mcap,lab-07,unseen,gelatin,g2\n")
    source = SourceConfig(kind="folder", path=str(root), topics=TopicsConfig(fbg="/sensor/raw"), channel_names=CHANNELS)
    return root, rec, source, t_ns, values, png


def test_a_lab_recording_replays_with_the_source_settings_ingest_honours(lab, tmp_path: Path) -> None:  # noqa: ANN001
    root, rec, source, t_ns, values, png = lab
    # given the pipeline's ingest of the lab folder, with its FBG topic and manifest
    ingest(source, tmp_path / "ingested", progress=False)
    fbg = pd.read_parquet(tmp_path / "ingested" / "fbg.parquet")
    frames = pd.read_parquet(tmp_path / "ingested" / "frames.parquet")
    # when the same recording is read for replay with the same source section
    session = read_recording(rec, source)
    # then its samples are those ingest read (and those written), and the
    # manifest gave it its session id, role and material as it did for ingest
    assert session.meta.channel_names == CHANNELS
    np.testing.assert_array_equal(session.fbg["t_ns"].to_numpy(), fbg["t_ns"].to_numpy())
    np.testing.assert_array_equal(session.fbg[CHANNELS].to_numpy(), fbg[CHANNELS].to_numpy())
    np.testing.assert_array_equal(session.fbg["t_ns"].to_numpy(), t_ns)
    np.testing.assert_array_equal(session.fbg[CHANNELS].to_numpy(), values)
    assert (session.meta.session_id, session.meta.role, session.meta.material) == ("lab-07", "unseen", "gelatin")
    assert fbg["session_id"].unique().tolist() == ["lab-07"]
    assert len(session.frames) == len(frames) == 10
    assert session.frames["data"].iloc[0] == png
    # and the replay streams every sample of it
    src = ReplaySource(session, speed=0)
    got = []
    while (r := src.receive(0.0)) != -1:
        if r == 1:
            got.append(src.values.copy())
    np.testing.assert_array_equal(np.asarray(got), values)


def test_without_the_topic_setting_the_replay_is_refused_naming_it(lab) -> None:  # noqa: ANN001
    root, rec, source, _, _, _ = lab
    default_topics = source.model_copy(update={"topics": TopicsConfig()})
    with pytest.raises(RecordingError, match=r"set source.topics.fbg") as err:
        read_recording(rec, default_topics)
    assert "run07.mcap" in str(err.value) and "\n" not in str(err.value)


def test_a_recording_copied_out_with_its_manifest_replays_with_that_row(lab, tmp_path: Path) -> None:  # noqa: ANN001
    """Outside the source folder, the nearest manifest above the recording is
    used, so a copied lab folder still knows the session's role and material."""
    import shutil

    root, _, source, _, values, _ = lab
    copy = tmp_path / "copied"
    shutil.copytree(root, copy)
    session = read_recording(copy / "2026-05-02" / "run07.mcap", source)
    assert (session.meta.session_id, session.meta.role) == ("lab-07", "unseen")
    np.testing.assert_array_equal(session.fbg[CHANNELS].to_numpy(), values)
