"""MCAP sessions: what is written is read back exactly, Foxglove finds what it
expects, and foreign encodings (ROS 2 CDR, protobuf images) read into the
same tables."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from contactguard.errors import RecordingError
from contactguard.recordings import mcap_io
from contactguard.recordings.config import TopicsConfig
from contactguard.recordings.reading import ReadOptions
from contactguard.recordings.session import Session
from support.recordings import FLOAT64_MULTIARRAY, synthetic_session

T0 = 1_700_000_000_000_000_000


def assert_same_session(got: Session, want: Session) -> None:
    assert got.meta == want.meta
    pd.testing.assert_frame_equal(got.fbg, want.fbg)
    pd.testing.assert_frame_equal(got.frames, want.frames)
    pd.testing.assert_frame_equal(got.motors, want.motors)
    assert want.ground_truth is not None and got.ground_truth is not None
    pd.testing.assert_frame_equal(got.ground_truth, want.ground_truth)


def test_a_written_session_reads_back_equal_with_exact_dtypes(session: Session, tmp_path: Path) -> None:
    # given a session written as MCAP
    path = tmp_path / "s0.mcap"
    mcap_io.write_session(session, path)
    # when it is read back
    got, issues = mcap_io.read_session(path, TopicsConfig(), False)
    # then every table, dtype and the metadata are as written, and nothing was repaired
    assert_same_session(got, session)
    assert got.fbg["t_ns"].dtype == np.int64
    assert all(got.fbg[c].dtype == np.float64 for c in session.meta.channel_names)
    assert [i for i in issues if i.action == "repaired"] == []


def test_lost_peaks_survive_as_nan(session: Session, tmp_path: Path) -> None:
    # given a session whose channel f1_n1 lost its peak for 3 samples (JSON null in the file)
    fbg = session.fbg.copy()
    fbg.loc[10:12, "f1_n1"] = np.nan
    lossy = Session(session.meta, fbg, session.frames, session.motors, session.ground_truth)
    path = tmp_path / "lossy.mcap"
    mcap_io.write_session(lossy, path)
    # when read without filling
    got, _ = mcap_io.read_session(path, options=ReadOptions(fill_nan_max_samples=0))
    # then the same samples are NaN
    assert got.fbg["f1_n1"].isna().sum() == 3
    assert got.fbg.loc[10:12, "f1_n1"].isna().all()


def test_file_is_what_foxglove_expects(session: Session, tmp_path: Path) -> None:
    from mcap.reader import make_reader

    # given a written session
    path = tmp_path / "s0.mcap"
    mcap_io.write_session(session, path)
    # when its summary and metadata are read with mcap's own seeking reader
    with path.open("rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
    # then chunks are zstd, the camera is foxglove.CompressedImage in JSON, and the
    # session metadata record holds SessionMeta's fields as strings
    assert summary is not None
    assert {c.compression for c in summary.chunk_indexes} == {"zstd"}
    by_topic = {c.topic: c for c in summary.channels.values()}
    camera = by_topic["/camera/overhead/image/compressed"]
    assert camera.message_encoding == "json"
    assert summary.schemas[camera.schema_id].name == "foxglove.CompressedImage"
    assert summary.schemas[camera.schema_id].encoding == "jsonschema"
    assert summary.statistics is not None and summary.statistics.message_count == 200 + 60 + 200 + 200
    record = metadata["contactguard.session"]
    assert record["session_id"] == "s0" and record["role"] == "offline"
    assert json.loads(record["channel_names"]) == session.meta.channel_names
    # and a camera message's payload decodes to the PNG bytes it came from
    with path.open("rb") as f:
        _, _, message = next(make_reader(f).iter_messages(topics=["/camera/overhead/image/compressed"]))
    payload = json.loads(message.data)
    assert payload["format"] == "png"
    import base64

    assert base64.b64decode(payload["data"]) == session.frames["data"].iloc[0]
    assert payload["timestamp"]["sec"] * 10**9 + payload["timestamp"]["nsec"] == message.publish_time


def test_ros2_float64_multiarray_fbg_reads_with_configured_topic_and_channels(tmp_path: Path) -> None:
    from mcap_ros2.writer import Writer as Ros2Writer

    # given an interrogator node's recording: Float64MultiArray on its own topic,
    # device time in publish_time, host time in log_time, no contactguard metadata
    path = tmp_path / "ros2_run.mcap"
    with path.open("wb") as f:
        writer = Ros2Writer(f)
        schema = writer.register_msgdef("std_msgs/msg/Float64MultiArray", FLOAT64_MULTIARRAY)
        for i in range(50):
            values = [1550.0 + k + i * 1e-4 for k in range(4)]
            device = T0 + i * 10_000_000
            writer.write_message(
                "/interrogator/peaks",
                schema,
                {"layout": {"dim": [], "data_offset": 0}, "data": values},
                log_time=device + 2_000_000,
                publish_time=device,
            )
        writer.finish()
    topics = TopicsConfig(fbg="/interrogator/peaks")
    options = ReadOptions(
        channel_names=("a0", "a1", "a2", "a3"),
        overrides={"role": "unseen", "material": "gelatin", "placement_id": "g1"},
    )
    # when it is read with that topic, a 4-channel layout and a manifest row
    got, issues = mcap_io.read_session(path, topics, False, options=options)
    # then the values, device times and metadata are there, and the missing camera is noted
    assert list(got.fbg.columns) == ["t_ns", "a0", "a1", "a2", "a3"]
    assert got.fbg["t_ns"].iloc[1] - got.fbg["t_ns"].iloc[0] == 10_000_000
    assert got.fbg["t_ns"].iloc[0] == T0
    assert got.fbg["a3"].iloc[49] == pytest.approx(1553.0049)
    assert (got.meta.session_id, got.meta.role, got.meta.material) == ("ros2_run", "unseen", "gelatin")
    assert got.meta.fbg_rate_hz == pytest.approx(100.0)
    assert got.frames.empty
    assert "no_camera" in {i.kind for i in issues}


def test_ros2_recording_with_the_wrong_channel_count_is_refused(tmp_path: Path) -> None:
    from mcap_ros2.writer import Writer as Ros2Writer

    path = tmp_path / "eight.mcap"
    with path.open("wb") as f:
        writer = Ros2Writer(f)
        schema = writer.register_msgdef("std_msgs/msg/Float64MultiArray", FLOAT64_MULTIARRAY)
        for i in range(5):
            writer.write_message("/cm/fbg/wavelengths", schema, {"layout": {"dim": [], "data_offset": 0}, "data": [1.0] * 8}, log_time=T0 + i, publish_time=T0 + i)
        writer.finish()
    # when read with the default 9-channel layout
    with pytest.raises(RecordingError) as err:
        mcap_io.read_session(path, options=ReadOptions(overrides={"role": "offline", "material": "abs", "placement_id": "p"}))
    # then the one-line message names the file, the topic and the fix
    msg = str(err.value)
    assert "eight.mcap" in msg and "/cm/fbg/wavelengths" in msg and "source.channel_names" in msg
    assert "\n" not in msg


def test_protobuf_compressed_image_reads_like_json(session: Session, tmp_path: Path) -> None:
    from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
    from mcap.writer import Writer
    from mcap_protobuf.schema import register_schema

    # given a camera logged as protobuf foxglove.CompressedImage beside JSON FBG messages
    path = tmp_path / "proto.mcap"
    with path.open("wb") as f:
        writer = Writer(f)
        writer.start()
        writer.add_metadata("contactguard.session", mcap_io.meta_to_strings(session.meta))
        fbg_schema = writer.register_schema(mcap_io.FBG_SCHEMA_NAME, "jsonschema", json.dumps(mcap_io.FBG_SCHEMA).encode())
        fbg_ch = writer.register_channel("/cm/fbg/wavelengths", "json", fbg_schema)
        cam_ch = writer.register_channel("/camera/overhead/image/compressed", "protobuf", register_schema(writer, CompressedImage))
        values = session.fbg[session.meta.channel_names].to_numpy().tolist()
        for t, row in zip(session.fbg["t_ns"].tolist(), values, strict=True):
            payload = {"t_ns": t, "wavelength_nm": row}
            writer.add_message(fbg_ch, log_time=t, data=json.dumps(payload).encode(), publish_time=t)
        for t, idx, data in zip(session.frames["t_ns"], session.frames["frame_index"], session.frames["data"], strict=True):
            msg = CompressedImage(frame_id="cam", format="png", data=data)
            msg.timestamp.FromNanoseconds(int(t))
            writer.add_message(cam_ch, log_time=int(t) + 5, data=msg.SerializeToString(), publish_time=int(t), sequence=int(idx))
        writer.finish()
    # when read
    got, _ = mcap_io.read_session(path)
    # then the frames are those of the session, byte for byte, at the image timestamps
    pd.testing.assert_frame_equal(got.frames, session.frames)
    pd.testing.assert_frame_equal(got.fbg, session.fbg)


def test_a_written_session_without_camera_or_ground_truth_reads_back(tmp_path: Path) -> None:
    # given a lab-like session: no camera, no ground truth
    bare = synthetic_session("bare", camera_rate_hz=None, ground_truth=False)
    path = tmp_path / "bare.mcap"
    mcap_io.write_session(bare, path)
    # when read
    got, issues = mcap_io.read_session(path)
    # then it has no frames (noted) and no ground truth
    assert got.frames.empty and list(got.frames.columns) == ["t_ns", "frame_index", "encoding", "data"]
    assert got.ground_truth is None
    assert [i.kind for i in issues if i.action == "noted"] == ["no_camera"]


def test_writer_leaves_no_partial_file_on_failure(session: Session, tmp_path: Path) -> None:
    # given an existing good file and a session that cannot be written (a channel is missing)
    path = tmp_path / "s0.mcap"
    mcap_io.write_session(session, path)
    before = path.read_bytes()
    broken = Session(session.meta, session.fbg.drop(columns=["f2_n2"]), session.frames, session.motors)
    # when writing it over the good file fails
    with pytest.raises(KeyError):
        mcap_io.write_session(broken, path)
    # then the good file is intact and no temporary is left beside it
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["s0.mcap"]


COMPRESSED_IMAGE = """std_msgs/Header header
string format
uint8[] data
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
"""


def test_ros2_bag_with_sensor_msgs_compressed_image_reads_frames(session: Session, tmp_path: Path) -> None:
    from mcap_ros2.writer import Writer as Ros2Writer

    # given a ROS 2 recording: Float64MultiArray FBG and sensor_msgs CompressedImage frames
    path = tmp_path / "bag.mcap"
    channels = session.meta.channel_names
    with path.open("wb") as f:
        writer = Ros2Writer(f)
        fbg = writer.register_msgdef("std_msgs/msg/Float64MultiArray", FLOAT64_MULTIARRAY)
        img = writer.register_msgdef("sensor_msgs/msg/CompressedImage", COMPRESSED_IMAGE)
        for t, row in zip(session.fbg["t_ns"].tolist(), session.fbg[channels].to_numpy().tolist(), strict=True):
            writer.write_message("/cm/fbg/wavelengths", fbg, {"layout": {"dim": [], "data_offset": 0}, "data": row}, log_time=t, publish_time=t)
        for t, data in zip(session.frames["t_ns"].tolist(), session.frames["data"], strict=True):
            stamp = {"sec": t // 10**9, "nanosec": t % 10**9}
            msg = {"header": {"stamp": stamp, "frame_id": "cam"}, "format": "png", "data": data}
            writer.write_message("/camera/overhead/image/compressed", img, msg, log_time=t + 3, publish_time=t + 3)
        writer.finish()
    # when read with a manifest row
    got, issues = mcap_io.read_session(path, options=ReadOptions(overrides={"role": "offline", "material": "abs", "placement_id": "p0"}))
    # then FBG and frames are those recorded, frames numbered in time order
    pd.testing.assert_frame_equal(got.fbg, session.fbg)
    pd.testing.assert_frame_equal(got.frames, session.frames)
    assert "frame_index_from_order" in {i.kind for i in issues}
