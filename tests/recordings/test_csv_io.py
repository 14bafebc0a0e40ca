"""CSV session folders: round trip, and every kind of bad cell or column either
repaired and counted or refused naming the file, the line and the column."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from contactguard.errors import RecordingError
from contactguard.recordings import csv_io
from contactguard.recordings.reading import ReadOptions
from contactguard.recordings.session import Session


@pytest.fixture()
def folder(session: Session, tmp_path: Path) -> Path:
    path = tmp_path / "s0"
    csv_io.write_session(session, path)
    return path


def repairs(issues: list) -> dict[str, int]:  # type: ignore[type-arg]
    """Repaired rows/cells/frames per kind, as reports/ingest.json counts them."""
    totals: dict[str, int] = {}
    for i in issues:
        if i.action == "repaired":
            totals[i.kind] = totals.get(i.kind, 0) + i.count
    return totals


def edit_fbg(folder: Path, edit) -> None:  # type: ignore[no-untyped-def]
    lines = (folder / "fbg.csv").read_text().splitlines()
    (folder / "fbg.csv").write_text("\n".join(edit(lines)) + "\n")


def test_a_written_folder_reads_back_equal(session: Session, folder: Path) -> None:
    got, issues = csv_io.read_session(folder)
    assert got.meta == session.meta
    for name in ("fbg", "frames", "motors", "ground_truth"):
        pd.testing.assert_frame_equal(getattr(got, name), getattr(session, name))
    assert repairs(issues) == {}
    assert sorted(p.name for p in folder.iterdir()) == ["camera", "fbg.csv", "ground_truth.csv", "meta.json", "motors.csv"]


def test_missing_channel_column_is_refused_naming_file_and_column(folder: Path) -> None:
    df = pd.read_csv(folder / "fbg.csv").drop(columns=["f1_n2"])
    df.to_csv(folder / "fbg.csv", index=False)
    with pytest.raises(RecordingError) as err:
        csv_io.read_session(folder)
    msg = str(err.value)
    assert msg.startswith(f"{folder}: fbg.csv: missing column(s) f1_n2")
    assert "meta.json" in msg and "\n" not in msg


def test_extra_column_is_dropped_and_counted(session: Session, folder: Path) -> None:
    df = pd.read_csv(folder / "fbg.csv")
    df["temperature_c"] = 21.5
    df.to_csv(folder / "fbg.csv", index=False)
    got, issues = csv_io.read_session(folder)
    assert list(got.fbg.columns) == ["t_ns", *session.meta.channel_names]
    assert repairs(issues) == {"extra_columns": 1}
    assert "temperature_c" in next(i.detail for i in issues if i.kind == "extra_columns")


def test_non_numeric_cells_become_lost_peaks_and_name_the_line(folder: Path) -> None:
    # given "ERR" in f0_n1 on data row 5 (file line 6) and "--" in f2_n0 on row 9
    def edit(lines: list[str]) -> list[str]:
        for row, col, text in ((5, 2, "ERR"), (9, 7, "--")):
            cells = lines[row].split(",")
            cells[col] = text
            lines[row] = ",".join(cells)
        return lines

    edit_fbg(folder, edit)
    got, issues = csv_io.read_session(folder, options=ReadOptions(fill_nan_max_samples=0))
    assert np.isnan(got.fbg["f0_n1"].iloc[4]) and np.isnan(got.fbg["f2_n0"].iloc[8])
    assert repairs(issues) == {"non_numeric": 2}
    bad = [i for i in issues if i.kind == "non_numeric"]
    assert {i.record for i in bad} == {"fbg.csv line 6, column f0_n1", "fbg.csv line 10, column f2_n0"}
    assert "'ERR'" in bad[0].detail


def test_bad_time_rows_are_dropped_with_the_first_line_named(session: Session, folder: Path) -> None:
    def edit(lines: list[str]) -> list[str]:
        lines[3] = "," + lines[3].split(",", 1)[1]  # empty t_ns
        lines[7] = "12.5e3," + lines[7].split(",", 1)[1]  # not an integer
        return lines

    edit_fbg(folder, edit)
    got, issues = csv_io.read_session(folder)
    assert len(got.fbg) == len(session.fbg) - 2
    bad = next(i for i in issues if i.kind == "bad_time")
    assert bad.count == 2 and bad.record == "fbg.csv line 4"


def test_out_of_order_and_repeated_times_are_sorted_and_deduplicated(session: Session, folder: Path) -> None:
    def edit(lines: list[str]) -> list[str]:
        lines[10], lines[11] = lines[11], lines[10]  # swapped
        lines.insert(20, lines[20])  # repeated
        return lines

    edit_fbg(folder, edit)
    got, issues = csv_io.read_session(folder)
    pd.testing.assert_frame_equal(got.fbg, session.fbg)
    assert repairs(issues) == {"reordered": 1, "duplicate_time": 1}


def test_short_nan_runs_are_held_and_long_ones_left(session: Session, folder: Path) -> None:
    df = pd.read_csv(folder / "fbg.csv")
    df = df.astype({c: "float64" for c in df.columns if c != "t_ns"})
    df.loc[50:52, "f0_n0"] = np.nan  # 3 lost peaks: held
    df.loc[100:139, "f2_n2"] = np.nan  # 40 lost peaks: a real gap, left
    df.to_csv(folder / "fbg.csv", index=False, na_rep="")
    got, issues = csv_io.read_session(folder, options=ReadOptions(fill_nan_max_samples=5))
    assert (got.fbg.loc[50:52, "f0_n0"] == session.fbg["f0_n0"].iloc[49]).all()
    assert got.fbg.loc[100:139, "f2_n2"].isna().all()
    assert repairs(issues) == {"nan_filled": 3}
    remaining = next(i for i in issues if i.kind == "nan_remaining")
    assert remaining.count == 40 and "f2_n2" in remaining.detail


def test_missing_and_corrupt_images_drop_their_frames(session: Session, folder: Path) -> None:
    (folder / "camera" / "000003.png").unlink()
    (folder / "camera" / "000004.png").write_bytes(b"\x89PNG\r\n\x1a\n not really")
    got, issues = csv_io.read_session(folder)
    assert len(got.frames) == len(session.frames) - 2
    assert {3, 4}.isdisjoint(set(got.frames["frame_index"]))
    assert repairs(issues) == {"unreadable_image": 2}
    details = " ".join(i.detail for i in issues if i.kind == "unreadable_image")
    assert "000003.png" in details and "frame_index 4" in details


def test_a_session_without_camera_reads_with_no_frames(folder: Path) -> None:
    shutil.rmtree(folder / "camera")
    got, issues = csv_io.read_session(folder)
    assert got.frames.empty
    assert "no_camera" in {i.kind for i in issues}


def test_a_foreign_folder_needs_its_role_from_the_manifest(folder: Path) -> None:
    # given a lab's folder: no meta.json, only fbg.csv
    (folder / "meta.json").unlink()
    with pytest.raises(RecordingError) as err:
        csv_io.read_session(folder)
    assert "no role, material, placement_id" in str(err.value) and "manifest.csv" in str(err.value)
    # when the manifest row supplies them, the channels come from the header and the rate from the times
    got, _ = csv_io.read_session(folder, options=ReadOptions(overrides={"role": "offline", "material": "abs", "placement_id": "p3"}))
    assert got.meta.session_id == "s0" and got.meta.placement_id == "p3"
    assert got.meta.channel_names[0] == "f0_n0" and got.meta.fbg_rate_hz == pytest.approx(100.0)
    assert got.meta.motor_names == ["left", "right"]


def test_strict_refuses_what_it_would_repair(folder: Path) -> None:
    edit_fbg(folder, lambda lines: [*lines, lines[-1]])  # a repeated last row
    with pytest.raises(RecordingError) as err:
        csv_io.read_session(folder, strict=True)
    assert str(err.value).startswith(f"{folder}: fbg.csv: ") and "source.strict=true" in str(err.value)


def test_bad_meta_json_is_refused(folder: Path) -> None:
    (folder / "meta.json").write_text(json.dumps({"session_id": "s0"})[:-1])
    with pytest.raises(RecordingError, match=r"s0: meta\.json: not valid JSON"):
        csv_io.read_session(folder)


def test_verify_images_catches_a_png_that_is_intact_but_does_not_decode(folder: Path) -> None:
    import struct
    import zlib

    # given frame 2's PNG with its compressed pixels scrambled and its chunk CRC recomputed
    path = folder / "camera" / "000002.png"
    data = bytearray(path.read_bytes())
    pos = data.index(b"IDAT") - 4
    (length,) = struct.unpack_from(">I", data, pos)
    body = slice(pos + 8, pos + 8 + length)
    data[body] = bytes(b ^ 0x5A for b in data[body])
    struct.pack_into(">I", data, pos + 8 + length, zlib.crc32(bytes(data[pos + 4 : pos + 8 + length])))
    path.write_bytes(bytes(data))
    # when read with the structural check only, it passes; with verify_images it is dropped
    got, _ = csv_io.read_session(folder)
    assert 2 in set(got.frames["frame_index"])
    got, issues = csv_io.read_session(folder, options=ReadOptions(verify_images=True))
    assert 2 not in set(got.frames["frame_index"])
    assert repairs(issues) == {"unreadable_image": 1}


def test_strict_still_fills_short_runs_of_lost_peaks(session: Session, folder: Path) -> None:
    # lost peaks are ordinary data: strict refuses faults, not the configured fill
    df = pd.read_csv(folder / "fbg.csv").astype({c: "float64" for c in session.meta.channel_names})
    df.loc[30:31, "f0_n2"] = np.nan
    df.to_csv(folder / "fbg.csv", index=False, na_rep="")
    got, issues = csv_io.read_session(folder, strict=True)
    assert repairs(issues) == {"nan_filled": 2} and not got.fbg["f0_n2"].isna().any()
