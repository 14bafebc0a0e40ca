"""Damaged MCAP files: a truncated file keeps its complete chunks (or is refused
when strict); a file that is not MCAP, or is corrupt before any message, is
refused in one line naming the file."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from contactguard.errors import RecordingError
from contactguard.recordings import mcap_io
from contactguard.recordings.session import Session


def test_truncated_file_keeps_its_complete_chunks_and_says_how_many(big_frames_mcap: Path, tmp_path: Path) -> None:
    # given a multi-chunk recording cut off at 60 % (the recorder was killed)
    data = big_frames_mcap.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * 0.6)])
    # when read
    got, issues = mcap_io.read_session(cut)
    # then the samples of the complete chunks are kept, in order, and one repair says so
    truncated = [i for i in issues if i.kind == "truncated"]
    assert len(truncated) == 1
    kept = truncated[0].count
    assert 0 < kept < mcap_io.message_counts(big_frames_mcap).total()
    assert "cut.mcap" in truncated[0].line() and f"kept the {kept} message(s)" in truncated[0].line()
    assert 0 < len(got.fbg) < 100 and got.fbg["t_ns"].is_monotonic_increasing
    assert got.meta.session_id == "big"  # the metadata record comes first, so it survives


def test_truncated_file_is_refused_when_strict(big_frames_mcap: Path, tmp_path: Path) -> None:
    data = big_frames_mcap.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * 0.6)])
    # when read with source.strict=true
    with pytest.raises(RecordingError) as err:
        mcap_io.read_session(cut, strict=True)
    # then one line names the file, where it broke, and the switch
    msg = str(err.value)
    assert msg.startswith(f"{cut}: after byte ")
    assert "truncated" in msg and "source.strict" in msg and "\n" not in msg


def test_file_cut_inside_its_first_chunk_is_refused(big_frames_mcap: Path, tmp_path: Path) -> None:
    cut = tmp_path / "stub.mcap"
    cut.write_bytes(big_frames_mcap.read_bytes()[:5000])
    with pytest.raises(RecordingError, match=r"stub\.mcap: after byte \d+ of 5000: .*nothing to recover"):
        mcap_io.read_session(cut)


@pytest.mark.parametrize(
    ("content", "expected"),
    [
        (b"t_ns,f0_n0\n1,2\n", "not an MCAP file"),
        (b"", "not an MCAP file"),
        (b"\x89MCAP0\r\n" + b"\xff" * 64, "corrupt MCAP"),
    ],
    ids=["csv-named-mcap", "empty", "garbage-after-magic"],
)
def test_not_mcap_or_corrupt_header_is_refused_naming_the_file(tmp_path: Path, content: bytes, expected: str) -> None:
    path = tmp_path / "run7.mcap"
    path.write_bytes(content)
    with pytest.raises(RecordingError) as err:
        mcap_io.read_session(path)
    assert str(err.value).startswith(f"{path}: ")
    assert expected in str(err.value) and "\n" not in str(err.value)


def test_flipped_byte_inside_a_chunk_is_caught_by_its_crc(big_frames_mcap: Path, tmp_path: Path) -> None:
    # given a bit flip in the last third of the file (inside a compressed chunk)
    data = bytearray(big_frames_mcap.read_bytes())
    data[int(len(data) * 0.7)] ^= 0xFF
    bad = tmp_path / "flip.mcap"
    bad.write_bytes(bytes(data))
    # when read: the chunks before the damage are kept and the damage is reported
    got, issues = mcap_io.read_session(bad)
    assert [i.kind for i in issues if i.action == "repaired"] == ["truncated"]
    assert len(got.fbg) > 0


def _rewrite_with(session: Session, path: Path, mutate) -> None:  # type: ignore[no-untyped-def]
    """Write ``session`` through a Writer whose add_message is passed through ``mutate``."""
    from mcap import writer as mcap_writer

    original = mcap_writer.Writer.add_message

    def add_message(self, channel_id, log_time, data, publish_time, sequence=0):  # type: ignore[no-untyped-def]
        data = mutate(channel_id, data)
        if data is not None:
            original(self, channel_id, log_time, data, publish_time, sequence)

    mcap_writer.Writer.add_message = add_message  # type: ignore[method-assign]
    try:
        mcap_io.write_session(session, path)
    finally:
        mcap_writer.Writer.add_message = original  # type: ignore[method-assign]


def test_undecodable_and_wrong_length_messages_are_dropped_and_counted(session: Session, tmp_path: Path) -> None:
    # given an FBG topic where message 3 is not JSON and message 5 holds 8 values
    seen = {"n": 0}

    def mutate(channel_id: int, data: bytes) -> bytes:
        if channel_id != 1:
            return data
        seen["n"] += 1
        if seen["n"] == 3:
            return b"{not json"
        if seen["n"] == 5:
            payload = json.loads(data)
            payload["wavelength_nm"] = payload["wavelength_nm"][:8]
            return json.dumps(payload).encode()
        return data

    path = tmp_path / "bad_messages.mcap"
    _rewrite_with(session, path, mutate)
    # when read
    got, issues = mcap_io.read_session(path)
    # then both are dropped and counted in one repair on the FBG topic
    assert len(got.fbg) == len(session.fbg) - 2
    bad = [i for i in issues if i.kind == "bad_message"]
    assert len(bad) == 1 and bad[0].count == 2 and bad[0].record == "topic /cm/fbg/wavelengths"


def test_unreadable_image_is_dropped_and_named_by_frame_index(session: Session, tmp_path: Path) -> None:
    # given a camera message whose image is cut in half (frame 7)
    import base64

    seen = {"n": 0}

    def mutate(channel_id: int, data: bytes) -> bytes:
        if channel_id != 2:
            return data
        seen["n"] += 1
        if seen["n"] == 8:
            payload = json.loads(data)
            raw = base64.b64decode(payload["data"])
            payload["data"] = base64.b64encode(raw[: len(raw) // 2]).decode()
            return json.dumps(payload).encode()
        return data

    path = tmp_path / "bad_image.mcap"
    _rewrite_with(session, path, mutate)
    got, issues = mcap_io.read_session(path)
    assert len(got.frames) == len(session.frames) - 1
    assert 7 not in set(got.frames["frame_index"])
    bad = [i for i in issues if i.kind == "unreadable_image"]
    assert len(bad) == 1 and "frame_index 7" in bad[0].detail


def test_missing_fbg_topic_is_refused_listing_the_topics_present(session: Session, tmp_path: Path) -> None:
    from contactguard.recordings.config import TopicsConfig

    path = tmp_path / "s0.mcap"
    mcap_io.write_session(session, path)
    with pytest.raises(RecordingError) as err:
        mcap_io.read_session(path, TopicsConfig(fbg="/fbg/peaks"), False)
    msg = str(err.value)
    assert "topic /fbg/peaks" in msg and "/cm/fbg/wavelengths" in msg and "source.topics.fbg" in msg
