"""Vision labelling throughput on one core, decode included.

Frames: the ingest table data/interim/frames.parquet when it exists (the
first 3,000), otherwise 600 synthetic 320x240 frames drawn like the
simulator's (JPEG q85, with and without contact). Writes reports/bench/label.json.
Usage: python benchmarks/bench_label.py [--frames N] [--repeats R]
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

import cv2
import numpy as np

from contactguard import paths
from contactguard.config import load_params
from contactguard.io import write_json_atomically
from contactguard.vision.segment import Segmenter, decode_grey

# the synthetic generators live with the tests (tests/support), not in the package
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))


def _frames(n: int) -> tuple[list[bytes], str]:
    if paths.FRAMES.exists():
        import pyarrow.parquet as pq

        table = pq.ParquetFile(paths.FRAMES).iter_batches(batch_size=n, columns=["data"])
        data = next(table).column("data").to_pylist()
        return [bytes(d) for d in data], str(paths.FRAMES)
    from support import vision as sy

    scene = sy.Scene(obstacles=(sy.Oval(228, 128, 22, 15, 30), sy.Oval(95, 120, 24, 18, 0)))
    rng = np.random.default_rng(0)
    bends = np.linspace(-1.6, 1.6, min(n, 600))
    out = []
    for b in bends:
        ok, buf = cv2.imencode(".jpg", sy.draw(scene, b, rng), [cv2.IMWRITE_JPEG_QUALITY, 85])
        assert ok
        out.append(buf.tobytes())
    return out, "synthetic (vision.synthetic, JPEG q85)"


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=3000)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    cv2.setNumThreads(1)
    cfg = load_params().vision
    seg = Segmenter.from_config(cfg)
    data, source = _frames(args.frames)
    shape = decode_grey(data[0]).shape  # type: ignore[union-attr]

    def once() -> tuple[float, float]:
        t0 = time.perf_counter()
        greys = [decode_grey(d) for d in data]
        t1 = time.perf_counter()
        for g in greys:
            seg.label(g)  # type: ignore[arg-type]
        t2 = time.perf_counter()
        return t1 - t0, t2 - t1

    once()  # warm up
    runs = [once() for _ in range(args.repeats)]
    best_total = min(d + s for d, s in runs)
    median_total = float(np.median([d + s for d, s in runs]))
    best = min(runs, key=lambda r: r[0] + r[1])
    n = len(data)
    result = {
        "benchmark": "label",
        "source": source,
        "frames": n,
        "image_shape": list(shape),
        "threads": cv2.getNumThreads(),
        "repeats": args.repeats,
        "frames_per_s": n / best_total,
        "frames_per_s_median": n / median_total,
        "decode_us_per_frame": best[0] / n * 1e6,
        "segment_us_per_frame": best[1] / n * 1e6,
        "opencv": cv2.__version__,
        "machine": platform.machine(),
        "python": platform.python_version(),
    }
    write_json_atomically(result, paths.BENCH / "label.json")
    print(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
