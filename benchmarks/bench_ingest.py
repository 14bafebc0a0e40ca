"""Ingest throughput: MCAP and CSV recordings of the same synthetic dataset.

Builds sessions of realistic shape (100 Hz FBG x 9 channels, 30 Hz 320x240
camera, 100 Hz motors and ground truth), writes them once as MCAP files and
once as CSV folders, ingests each folder into Parquet tables (as the ingest
stage does, without MLflow), and reports messages/s and MB/s for writing and
for ingesting. Writes reports/bench/ingest.json and prints it.

Usage: python benchmarks/bench_ingest.py [--sessions 3] [--duration-s 60] [--encoding png|jpeg]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import tempfile
import sys
import time
from pathlib import Path

from contactguard import paths
from contactguard.io import write_json_atomically
from contactguard.recordings import csv_io, mcap_io
from contactguard.recordings.config import SourceConfig
from contactguard.recordings.ingest import ingest

# the synthetic generators live with the tests (tests/support), not in the package
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from support.recordings import synthetic_session  # noqa: E402


def folder_bytes(folder: Path) -> int:
    return sum(p.stat().st_size for p in folder.rglob("*") if p.is_file())


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sessions", type=int, default=3)
    ap.add_argument("--duration-s", type=float, default=60.0)
    ap.add_argument("--encoding", choices=("png", "jpeg"), default="png")
    ap.add_argument("--verify-images", action="store_true", help="also decode every image at ingest")
    args = ap.parse_args()

    sessions = [
        synthetic_session(
            f"bench-{i}", duration_s=args.duration_s, image_size=(320, 240), encoding=args.encoding,
            noise=4, seed=i, placement_id=f"p{i}",
        )
        for i in range(args.sessions)
    ]
    messages = sum(
        len(s.fbg) + len(s.frames) + len(s.motors) + (0 if s.ground_truth is None else len(s.ground_truth))
        for s in sessions
    )
    work = Path(tempfile.mkdtemp(prefix="bench_ingest_"))
    results: dict[str, dict[str, float]] = {}
    try:
        for fmt, write in (("mcap", mcap_io.write_session), ("csv", csv_io.write_session)):
            src = work / fmt
            t0 = time.perf_counter()
            for s in sessions:
                write(s, src / (f"{s.meta.session_id}.mcap" if fmt == "mcap" else s.meta.session_id))
            write_s = time.perf_counter() - t0
            size = folder_bytes(src)
            source = SourceConfig(kind="folder", path=str(src), verify_images=args.verify_images)
            t0 = time.perf_counter()
            report = ingest(source, work / f"out_{fmt}", progress=False)
            ingest_s = time.perf_counter() - t0
            assert report["messages"] == messages, (report["messages"], messages)
            out_size = folder_bytes(work / f"out_{fmt}")
            results[fmt] = {
                "recording_mb": round(size / 1e6, 1),
                "write_s": round(write_s, 2),
                "write_messages_per_s": round(messages / write_s),
                "write_mb_per_s": round(size / 1e6 / write_s, 1),
                "ingest_s": round(ingest_s, 2),
                "ingest_messages_per_s": round(messages / ingest_s),
                "ingest_mb_per_s": round(size / 1e6 / ingest_s, 1),
                "parquet_mb": round(out_size / 1e6, 1),
                "repairs": report["n_repairs"],
            }
            shutil.rmtree(src)
    finally:
        shutil.rmtree(work, ignore_errors=True)

    out = {
        "benchmark": "ingest",
        "dataset": {
            "sessions": args.sessions,
            "duration_s": args.duration_s,
            "fbg": "100 Hz x 9 channels",
            "camera": f"30 Hz 320x240 {args.encoding}",
            "messages": messages,
            "verify_images": args.verify_images,
        },
        **results,
        "machine": {"python": platform.python_version(), "cpus": os.cpu_count(), "platform": platform.platform()},
    }
    write_json_atomically(out, paths.BENCH / "ingest.json")
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
