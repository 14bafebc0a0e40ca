"""Ingest: a source folder of MCAP files and CSV folders becomes one set of
Parquet tables with one schema; refusals name the file and leave the previous
tables untouched."""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest
import yaml

from contactguard.errors import RecordingError
from contactguard.recordings import csv_io, mcap_io
from contactguard.recordings.config import SourceConfig
from contactguard.recordings.ingest import ingest
from support.recordings import synthetic_session

TABLES = ("sessions", "fbg", "frames", "motors", "ground_truth")


def folder_source(path: Path, **kw: object) -> SourceConfig:
    return SourceConfig(kind="folder", path=str(path), **kw)  # type: ignore[arg-type]


def read_tables(out: Path) -> dict[str, pd.DataFrame]:
    return {name: pd.read_parquet(out / f"{name}.parquet") for name in TABLES}


@pytest.fixture(scope="module")
def two_sessions() -> list:  # type: ignore[type-arg]
    return [
        synthetic_session("abs-p0", placement_id="p0", seed=1),
        synthetic_session("foam-u0", role="unseen", material="foam", placement_id="u0", seed=2, ground_truth=False),
    ]


def test_mcap_and_csv_recordings_of_the_same_sessions_give_the_same_tables(two_sessions: list, tmp_path: Path) -> None:  # type: ignore[type-arg]
    # given the same two sessions recorded once as MCAP files and once as CSV folders
    for s in two_sessions:
        mcap_io.write_session(s, tmp_path / "as_mcap" / f"{s.meta.session_id}.mcap")
        csv_io.write_session(s, tmp_path / "as_csv" / s.meta.session_id)
    # when each folder is ingested
    ingest(folder_source(tmp_path / "as_mcap"), tmp_path / "out_mcap", progress=False)
    ingest(folder_source(tmp_path / "as_csv"), tmp_path / "out_csv", progress=False)
    a, b = read_tables(tmp_path / "out_mcap"), read_tables(tmp_path / "out_csv")
    # then every table is equal but for where it came from
    for name in TABLES:
        drop = ["source_format", "source_path"] if name == "sessions" else []
        pd.testing.assert_frame_equal(a[name].drop(columns=drop), b[name].drop(columns=drop), obj=name)
    # and the schema is the contract's: session_id first, exact dtypes, images as bytes
    fbg, frames, sessions = a["fbg"], a["frames"], a["sessions"]
    assert list(fbg.columns[:2]) == ["session_id", "t_ns"] and fbg["t_ns"].dtype == "int64"
    assert isinstance(fbg["session_id"].dtype, pd.StringDtype)
    assert (fbg.dtypes.iloc[2:] == "float64").all() and len(fbg) == 400
    assert list(frames.columns) == ["session_id", "t_ns", "frame_index", "encoding", "data"]
    assert frames["data"].iloc[0] == two_sessions[0].frames["data"].iloc[0]
    assert sessions.set_index("session_id")["role"].to_dict() == {"abs-p0": "offline", "foam-u0": "unseen"}
    assert json.loads(sessions["channel_names"].iloc[0]) == two_sessions[0].meta.channel_names
    assert set(a["ground_truth"]["session_id"]) == {"abs-p0"}  # only the session that recorded it
    assert sessions["source_format"].tolist() == ["mcap", "mcap"] and b["sessions"]["source_format"].tolist() == ["csv", "csv"]


def test_a_lab_folder_with_a_manifest_ingests_foreign_recordings(two_sessions: list, tmp_path: Path) -> None:  # type: ignore[type-arg]
    # given a lab folder: one of our MCAP files, a foreign CSV folder without meta.json
    # in a subfolder, a README, and a manifest that places the foreign one and
    # moves our file to another placement
    lab = tmp_path / "lab"
    mcap_io.write_session(two_sessions[0], lab / "day1" / "run01.mcap")
    csv_io.write_session(two_sessions[1], lab / "day2" / "hand_a")
    (lab / "day2" / "hand_a" / "meta.json").unlink()
    (lab / "README.txt").write_text("rig notes\n")
    (lab / "manifest.csv").write_text(
        "recording,session_id,role,material,placement_id\n"
        "day1/run01.mcap,,,,p9\n"
        "day2/hand_a,hand-a,unseen,hand,hand\n"
    )
    # when ingested
    report = ingest(folder_source(lab), tmp_path / "out", progress=False)
    sessions = pd.read_parquet(tmp_path / "out" / "sessions.parquet").set_index("session_id")
    # then both are sessions with the manifest's values, and the README is listed as ignored
    assert sessions.loc["abs-p0", "placement_id"] == "p9" and sessions.loc["abs-p0", "role"] == "offline"
    assert tuple(sessions.loc["hand-a", ["role", "material", "placement_id"]]) == ("unseen", "hand", "hand")
    assert report["n_sessions"] == 2 and report["n_mcap"] == 1 and report["n_csv"] == 1
    assert report["ignored_files"] == ["README.txt"]
    assert {n["kind"] for n in report["notes"]} >= {"meta_from_manifest", "meta_inferred"}
    assert report["repair_counts"] == {} and report["n_repairs"] == 0


def test_repairs_are_counted_in_the_report(two_sessions: list, tmp_path: Path) -> None:  # type: ignore[type-arg]
    # given a CSV session with a repeated row and a non-numeric cell
    lab = tmp_path / "lab"
    csv_io.write_session(two_sessions[0], lab / "s")
    lines = (lab / "s" / "fbg.csv").read_text().splitlines()
    lines.insert(5, lines[5])
    lines[9] = lines[9].replace(lines[9].split(",")[3], "x", 1)
    (lab / "s" / "fbg.csv").write_text("\n".join(lines) + "\n")
    report = ingest(folder_source(lab), tmp_path / "out", progress=False)
    assert report["repair_counts"] == {"duplicate_time": 1, "non_numeric": 1, "nan_filled": 1}
    assert all(r["file"] == str(lab / "s") for r in report["repairs"])


def test_sessions_with_different_channel_layouts_are_refused_naming_the_session(tmp_path: Path) -> None:
    lab = tmp_path / "lab"
    mcap_io.write_session(synthetic_session("nine"), lab / "a.mcap")
    mcap_io.write_session(synthetic_session("twelve", fibres=4), lab / "b.mcap")
    with pytest.raises(RecordingError) as err:
        ingest(folder_source(lab), tmp_path / "out", progress=False)
    msg = str(err.value)
    assert msg.startswith(f"{lab / 'b.mcap'}: session 'twelve' has FBG channels")
    assert "'nine'" in msg and "one channel layout" in msg and "\n" not in msg


def test_two_recordings_of_one_session_id_are_refused(tmp_path: Path) -> None:
    lab = tmp_path / "lab"
    s = synthetic_session("same")
    mcap_io.write_session(s, lab / "a.mcap")
    csv_io.write_session(s, lab / "b")
    with pytest.raises(RecordingError, match=r"b: session_id 'same' is also that of .*a\.mcap"):
        ingest(folder_source(lab), tmp_path / "out", progress=False)


@pytest.mark.parametrize(
    ("manifest", "expected"),
    [
        ("recording,role\nnope.mcap,offline\n", r"manifest\.csv: line 2: recording 'nope\.mcap' is not"),
        ("recording,rolle\na.mcap,offline\n", r"manifest\.csv: header: unknown column\(s\) rolle"),
        ("recording,role\na.mcap,training\n", r"manifest\.csv: line 2: role 'training' is not one of"),
    ],
    ids=["unknown-recording", "misspelt-column", "bad-role"],
)
def test_manifest_mistakes_are_refused_naming_the_line(tmp_path: Path, manifest: str, expected: str) -> None:
    lab = tmp_path / "lab"
    mcap_io.write_session(synthetic_session("a"), lab / "a.mcap")
    (lab / "manifest.csv").write_text(manifest)
    with pytest.raises(RecordingError, match=expected):
        ingest(folder_source(lab), tmp_path / "out", progress=False)


def test_an_empty_or_missing_source_folder_is_refused(tmp_path: Path) -> None:
    with pytest.raises(RecordingError, match="source folder not found"):
        ingest(folder_source(tmp_path / "nowhere"), tmp_path / "out", progress=False)
    (tmp_path / "empty").mkdir()
    with pytest.raises(RecordingError, match="no MCAP files"):
        ingest(folder_source(tmp_path / "empty"), tmp_path / "out", progress=False)


def _digest(folder: Path) -> dict[str, str]:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.iterdir())}


def test_stage_writes_tables_and_report_and_a_failing_run_leaves_them_intact(in_tmp_project: Path) -> None:
    from contactguard.stages import ingest as stage

    # given a project whose source is a lab folder with two good recordings
    lab = in_tmp_project / "lab"
    mcap_io.write_session(synthetic_session("a"), lab / "a.mcap")
    csv_io.write_session(synthetic_session("b", placement_id="p1"), lab / "b")
    params = yaml.safe_load((in_tmp_project / "params.yaml").read_text())
    params["source"] |= {"kind": "folder", "path": "lab"}
    (in_tmp_project / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    # when the stage runs
    stage.main()
    # then data/interim holds the five tables and the report counts them
    interim = in_tmp_project / "data" / "interim"
    assert sorted(p.name for p in interim.iterdir()) == sorted(f"{t}.parquet" for t in TABLES)
    report_path = in_tmp_project / "reports" / "ingest.json"
    report = json.loads(report_path.read_text())
    assert report["n_sessions"] == 2 and report["n_fbg"] == 400 and report["n_frames"] == 120
    before, report_before = _digest(interim), report_path.read_text()
    # the run's timings are beside it (gitignored), not in it
    timings = json.loads((in_tmp_project / "reports" / "timings" / "ingest.json").read_text())
    assert timings["elapsed_s"] >= 0 and "elapsed_s" not in report and "mb_per_s" not in report

    # when it runs again on the same recordings: the same tables and the same report, byte for byte
    stage.main()
    assert _digest(interim) == before and report_path.read_text() == report_before

    # given a third recording that is not MCAP at all
    (lab / "c.mcap").write_bytes(b"PK\x03\x04 a zip file")
    # when the stage runs again from the command line
    out = subprocess.run(
        [sys.executable, "-c", "from contactguard.cli import main; main()", "stage", "ingest"],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=in_tmp_project,
    )
    # then it exits 2 with one line naming the file, and the earlier outputs are untouched
    assert out.returncode == 2, out.stderr
    assert out.stderr.strip().count("\n") == 0 and "Traceback" not in out.stderr
    assert "lab/c.mcap: file header: not an MCAP file" in out.stderr
    assert _digest(interim) == before and report_path.read_text() == report_before
    assert not [p for p in (in_tmp_project / "data").iterdir() if p.name != "interim"]  # no staged leftovers


def test_lost_peaks_of_many_sessions_are_one_summary_line_not_a_warning_each(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    # given three sessions, each with a short run of lost peaks (a simulator's ordinary dropouts),
    # and one with a repeated row (a real fault)
    import numpy as np

    from contactguard.recordings.ingest import repair_summary

    lab = tmp_path / "lab"
    for i in range(3):
        s = synthetic_session(f"s{i}", placement_id=f"p{i}", seed=i)
        s.fbg.iloc[10 + i : 12 + i, 2] = np.nan  # two lost peaks in one channel
        csv_io.write_session(s, lab / f"s{i}")
    lines = (lab / "s0" / "fbg.csv").read_text().splitlines()
    lines.insert(40, lines[40])
    (lab / "s0" / "fbg.csv").write_text("\n".join(lines) + "\n")
    # when they are ingested
    with caplog.at_level("WARNING", logger="contactguard.recordings"):
        report = ingest(folder_source(lab), tmp_path / "out", progress=False)
    # then only the real fault is a warning, naming its file
    warned = [r.getMessage() for r in caplog.records if r.levelname == "WARNING"]
    assert len(warned) == 1 and "repeat an earlier t_ns" in warned[0] and str(lab / "s0") in warned[0]
    # and the lost peaks are one line for all sessions, while the report keeps each session's count
    summary = repair_summary(report)
    assert len(summary) == 1
    assert summary[0].startswith("held 6 lost FBG peak(s) at the last valid value in 3 of 3 session(s)")
    assert sorted(r["count"] for r in report["repairs"] if r["kind"] == "nan_filled") == [2, 2, 2]
