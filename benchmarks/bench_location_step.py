"""The runner's per-sample step with and without the location and force regressors.

One trained model folder (default models/lightgbm, as `dvc repro` leaves it)
is loaded twice: as it is (classifier, location and force in one model.onnx)
and with its regressors ignored (metadata ``targets`` emptied: the classifier
alone). An unseen session's raw wavelengths are streamed through
``Detector.admit`` + ``Detector.step`` back to back, every sample timed; a
second pass holds the state on (the regressors run only while it is), so
their full cost is measured. Prints and writes p50/p99 per variant to
reports/bench/location_step.json.

    nice -n 10 python benchmarks/bench_location_step.py [--model models/lightgbm] [--repeat 3]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import numpy as np
import pandas as pd

from contactguard import artifact, paths
from contactguard.io import write_json_atomically
from contactguard.online.config import RunnerConfig
from contactguard.online.runner import build_detector


class _AlwaysOn:
    """A hysteresis stand-in that holds the state on: the regressors run on every sample."""

    state = True

    def step(self, p: float, t_ns: int) -> bool:
        return True

    def reset(self) -> None:
        pass


def _times(detector, w: np.ndarray, t: np.ndarray, force_on: bool, repeat: int) -> np.ndarray:  # noqa: ANN001
    if force_on:
        detector._hyst = _AlwaysOn()  # noqa: SLF001
    out = []
    perf = time.perf_counter_ns
    for _ in range(repeat):
        detector.reset()
        for i in range(len(t)):
            t0 = perf()
            if detector.admit(w[i], int(t[i]), int(t[i])) <= 0:
                detector.step(detector.sample, int(t[i]))
            out.append(perf() - t0)
    return np.asarray(out[len(t):] if repeat > 1 else out)  # the first pass warms the caches


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--model", type=Path, default=paths.model_dir("lightgbm"))
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--out", type=Path, default=paths.BENCH / "location_step.json")
    args = ap.parse_args()
    model = artifact.load(args.model)
    fbg = pd.read_parquet(paths.FBG)
    sessions = pd.read_parquet(paths.SESSIONS)
    sid = sessions.loc[sessions["role"] == "unseen", "session_id"].iloc[0]
    rows = fbg[fbg["session_id"] == sid].sort_values("t_ns")
    w = rows[model.channel_names].to_numpy(np.float64)
    t = rows["t_ns"].to_numpy(np.int64)
    cfg = RunnerConfig(model_uri=str(args.model))
    bare = dataclasses.replace(model, meta=dataclasses.replace(model.meta, targets={}))
    result = {"model": str(args.model), "session": str(sid), "samples": int(len(t)), "targets": model.targets}
    for name, m, on in (("classifier", bare, False), ("classifier+regressors", model, False), ("classifier+regressors, state held on", model, True)):
        det, _ = build_detector(m, cfg)
        ns = _times(det, w, t, on, args.repeat)
        result[name] = {"p50_us": float(np.percentile(ns, 50) / 1e3), "p99_us": float(np.percentile(ns, 99) / 1e3)}
        print(f"{name:40s} p50 {result[name]['p50_us']:6.2f} us  p99 {result[name]['p99_us']:6.2f} us")
    write_json_atomically(result, args.out)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
