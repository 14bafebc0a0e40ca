"""The online runner's speed: per-row model time of each predictor candidate,
and a loopback stream at 1 kHz from a sender process through the runner to an
OSC receiver process, with 1 % malformed packets mixed in.

Writes reports/bench/runner.json. Usage:
    python benchmarks/bench_runner.py [--duration 60] [--rate 1000] [--malformed 0.01] [--features raw|temporal] [--numpy-too]
        [--pipeline-model auto|none|MODEL_DIR] [--repeat 1]

The model is the paper's configuration (sklearn GradientBoostingClassifier,
500 trees, depth 3, learning rate 0.6, log2 features) trained on synthetic
9-channel sessions, so the figures do not depend on a pipeline run. Its
features: ``raw``, the paper's 9 wavelengths; ``temporal``, the default shape
profile plus its changes over 20/50/100/250 ms (``dataset.temporal``, 35
features). ``step_us`` is the time of ``Detector.admit`` and
``Detector.step`` per row inside the loop: the checks (plausibility, lost
peaks, device clock), features (the temporal window included), model and
hysteresis. 1 % of the datagrams are bad: malformed, implausible (all zero,
outside the model's wavelength range) or a duplicate of the last one.
``feature_paths_us`` times the per-sample features (and window) alone, the
numba kernel (``dataset.kernel``, what the detector uses) against the numpy
path it replaced, back to back and with a 0.9 ms sleep before each sample
as in the 1 kHz loop; ``--numpy-too`` also streams once through a detector
on the numpy path (``stream_numpy_path``), before the kernel's stream.
``stream_parts_timed`` streams once more with the features (and window) and
the model's tree walk each timed on its own inside the live loop, as the
runner calls them after its wait (``parts_us``; the goal of issues 12 and 14:
features + model p99 < 20 µs at 1 kHz).
``pipeline_model_stream`` (after ``dvc repro``; ``--pipeline-model``) streams
the same way through the model the pipeline chose (``models/<winner>``: its
features, its classifier and, while the state is collision, its location and
force regressors, ``features_plus_all_models``; the goal of issue 13: every
model together p99 < 20 µs at 1 kHz), fed the unseen sessions' recorded FBG
samples in order, sent at 1 kHz (ten times faster than they were recorded).
Both timed streams run twice, side by side: the runner blocking in the
source between samples (the default), then polling it without blocking
(``runner.stream.busy_poll_s`` = 0.002: ``*_busy_poll``), which keeps the
core and its caches warm at the cost of that core. Where there are two CPUs
or more, every stream pins the runner to a CPU of its own and the sender and
receiver processes to the others (``cpus``), as on a rig PC whose
interrogator and sound engine are other machines or cores.
Latency is from the sender's send (the packet's t_ns, CLOCK_MONOTONIC) to the
receiver's arrival of the matching /probability message (the same clock).
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import socket
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from contactguard import paths
from contactguard.io import write_json_atomically

# the synthetic generators live with the tests (tests/support), not in the package
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))


# runner.stream.busy_poll_s for the busy-poll streams: a little above the 1 ms period
BUSY_POLL_S = 0.002

FEATURES: dict[str, dict[str, Any]] = {
    "raw": {"raw": True},
    # the default features (conf/align): the shape profile and its changes over
    # 20/50/100/250 ms, chosen by out-of-fold latency (docs/labels.md)
    "temporal": {"raw": False, "shape": True, "temporal": {"lags_ms": [20, 50, 100, 250]}},
}


def _train(spec: dict[str, Any]) -> tuple[Any, bytes, np.ndarray, np.ndarray, list[str], np.ndarray]:
    """The model, its ONNX, its feature rows and labels, the channels, and the raw wavelengths to stream."""
    from skl2onnx import to_onnx
    from sklearn.ensemble import GradientBoostingClassifier

    from contactguard.dataset.features import compute_stream
    from support.recordings import synthetic_session

    sessions = [synthetic_session(f"b{k}", duration_s=20.0, camera_rate_hz=None, seed=k) for k in range(3)]
    channels = sessions[0].meta.channel_names
    w = np.concatenate([s.fbg[channels].to_numpy() for s in sessions])
    x = np.concatenate([compute_stream(s.fbg["t_ns"].to_numpy(), s.fbg[channels].to_numpy(), spec, channels) for s in sessions]).astype(np.float32)
    # the synthetic contact is nearly separable; noise in the labels makes the trees full-sized
    y = np.concatenate([s.ground_truth["contact"].to_numpy() for s in sessions])
    rng = np.random.default_rng(0)
    y = np.where(rng.random(len(y)) < 0.1, 1 - y, y)
    clf = GradientBoostingClassifier(n_estimators=500, max_depth=3, learning_rate=0.6, max_features="log2", random_state=0).fit(x, y)
    onx = to_onnx(clf, x[:1], options={id(clf): {"zipmap": False}}, target_opset={"": 17, "ai.onnx.ml": 3})
    return clf, onx.SerializeToString(), x, y, channels, w


def _per_row(fn: Any, rows: np.ndarray, setter: Any, n: int) -> dict[str, float]:
    ts = np.empty(n, dtype=np.int64)
    for k in range(n):
        setter(rows[k % len(rows)])
        t0 = time.perf_counter_ns()
        fn()
        ts[k] = time.perf_counter_ns() - t0
    return {"p50": round(float(np.percentile(ts, 50)) / 1e3, 2), "p99": round(float(np.percentile(ts, 99)) / 1e3, 2), "n": n}


def candidates(clf: Any, onnx_bytes: bytes, x: np.ndarray, y: np.ndarray, n: int = 20000) -> dict[str, Any]:
    from contactguard.online.predictor import (
        NumbaCompleteForestPredictor,
        NumbaNodeForestPredictor,
        NumpyForestPredictor,
        OrtPredictor,
        parse_forest,
    )

    rows = x[np.random.default_rng(1).permutation(len(x))[:4000]]
    ref = OrtPredictor(onnx_bytes, x.shape[1]).predict_batch(rows)
    out: dict[str, Any] = {}
    forest = parse_forest(onnx_bytes)
    preds = [OrtPredictor(onnx_bytes, x.shape[1], m) for m in ("run", "ortvalue", "iobinding")]
    preds += [NumpyForestPredictor(forest), NumbaNodeForestPredictor(forest), NumbaCompleteForestPredictor(forest)]
    for p in preds:
        got = []
        for r in rows[:1000]:
            p.x[:] = r
            got.append(p.predict())
        diff = float(np.abs(np.asarray(got) - ref[:1000]).max())

        def setter(r: np.ndarray, p: Any = p) -> None:
            p.x[:] = r

        out[p.name] = _per_row(p.predict, rows, setter, n) | {"max_abs_diff_vs_onnxruntime": diff}
    buf = np.zeros((1, x.shape[1]), dtype=np.float32)

    def sk() -> None:
        clf.predict_proba(buf)

    out["sklearn-predict_proba"] = _per_row(sk, rows, lambda r: buf.__setitem__(0, r), 2000) | {
        "max_abs_diff_vs_onnxruntime": float(np.abs(clf.predict_proba(rows[:1000])[:, 1] - ref[:1000]).max())
    }
    try:
        import lightgbm as lgb

        booster = lgb.train(
            {"objective": "binary", "num_leaves": 8, "max_depth": 3, "learning_rate": 0.6, "verbose": -1, "num_threads": 1},
            lgb.Dataset(x, y), num_boost_round=500,
        )
        b64 = np.zeros((1, x.shape[1]))
        out["lightgbm-native-predict (own 500-tree model)"] = _per_row(
            lambda: booster.predict(b64, num_threads=1), rows, lambda r: b64.__setitem__(0, r), 5000
        ) | {"max_abs_diff_vs_onnxruntime": None}
    except Exception as err:  # a benchmark reports what it could not measure
        out["lightgbm-native-predict"] = {"error": f"{err.__class__.__name__}: {err}"}
    try:
        import tl2cgen  # noqa: F401
        out["tl2cgen"] = {"note": "installed but not measured here"}
    except ImportError:
        out["tl2cgen"] = {"note": "not installed (not a dependency); see docs/online.md for a measurement"}
    return out


# ---------------------------------------------------------------- processes


def _pin(cpus: set[int] | None) -> None:
    if cpus and hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, cpus)


def _cpu_split() -> tuple[set[int] | None, set[int] | None]:
    """(the sender's and receiver's CPUs, the runner's) with the runner on a core
    of its own, as on a rig PC where the interrogator and the sound engine are
    elsewhere; (None, None) where there is one CPU or no affinity."""
    if not hasattr(os, "sched_getaffinity"):
        return None, None
    cpus = sorted(os.sched_getaffinity(0))
    if len(cpus) < 2:
        return None, None
    return set(cpus[:-1]), {cpus[-1]}


def _sender(
    port: int, rate_hz: float, duration_s: float, malformed: float, values: np.ndarray, ready: Any, result: Any, cpus: set[int] | None = None,
    motor_states: np.ndarray | None = None,
) -> None:
    from contactguard.online import packet

    _pin(cpus)

    rng = np.random.default_rng(2)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    dest = ("127.0.0.1", port)
    n = int(rate_hz * duration_s)
    period = int(1e9 / rate_hz)
    good = bad = implausible = duplicates = 0
    # malformed (short, garbage, wrong channel count), then an implausible
    # sample (all zero) and a duplicate of the last numbered packet
    kinds = [b"\x00" * 7, b"garbage!" * 8, b"CGFB\x01\x00\x05\x00" + b"\x00" * 32]
    last = b""
    ready.wait()
    start = time.monotonic_ns()
    for i in range(n):
        due = start + i * period
        now = time.monotonic_ns()
        if due > now:
            time.sleep((due - now) / 1e9)
        if rng.random() < malformed:
            k = int(rng.integers(0, 5))
            if k < 3:
                tx.sendto(kinds[k], dest)
                bad += 1
            elif k == 3:
                last = packet.encode(i, time.monotonic_ns(), np.zeros(9))
                tx.sendto(last, dest)
                implausible += 1
            elif last:
                tx.sendto(last, dest)
                duplicates += 1
            continue
        t_ns = time.monotonic_ns()
        if motor_states is not None:
            # the rig's motor state for this sample (as recorded beside it), just before it
            tx.sendto(packet.encode(i, t_ns, motor_states[i % len(motor_states)], float64=True, magic=packet.MOTOR_MAGIC), dest)
        last = packet.encode(i, t_ns, values[i % len(values)])
        tx.sendto(last, dest)
        good += 1
    tx.close()
    result.put({
        "sent": good, "malformed_sent": bad, "implausible_sent": implausible, "duplicates_sent": duplicates,
        "send_s": (time.monotonic_ns() - start) / 1e9,
    })


def _receiver(port_q: Any, capacity: int, prefix: str, done: Any, result: Any, cpus: set[int] | None = None) -> None:
    _pin(cpus)
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
    rx.bind(("127.0.0.1", 0))
    port_q.put(rx.getsockname()[1])
    rx.settimeout(0.2)
    arrivals = np.zeros(capacity, dtype=np.int64)
    address = f"{prefix}/probability".encode()
    k = other = 0
    while not done.is_set():
        try:
            data = rx.recv(256)
        except TimeoutError:
            continue
        t = time.monotonic_ns()
        if data.startswith(address) and k < capacity:
            arrivals[k] = t
            k += 1
        else:
            other += 1
    rx.close()
    path = Path(os.environ.get("TMPDIR", "/tmp")) / f"cg-bench-arrivals-{os.getpid()}.npy"
    np.save(path, arrivals[:k])
    result.put({"probabilities_received": k, "other_messages": other, "arrivals": str(path)})


def _model(onnx_bytes: bytes, channels: list[str], spec: dict[str, Any], seen: dict[str, list[float]] | None = None) -> Any:
    from contactguard.artifact import ModelArtifact, ModelMetadata
    from contactguard.dataset.features import feature_names

    meta = ModelMetadata(
        library="sklearn_gbm", feature_columns=feature_names(spec, channels), channel_names=channels, features=spec, wavelength_range_nm=seen
    )
    return ModelArtifact("bench", onnx_bytes, meta.to_dict(), meta)


def feature_paths(onnx_bytes: bytes, channels: list[str], spec: dict[str, Any], values: np.ndarray, n: int = 5000) -> dict[str, Any]:
    """Per-sample features (with the temporal window) of the numba kernel and
    of the numpy path, on the same stream at 1 kHz device time, interleaved
    in blocks so both see the same load: back to back, and with a 0.9 ms
    sleep before each sample (the loop's cold caches)."""
    from contactguard.dataset import kernel as feature_kernel
    from contactguard.dataset.features import as_spec, feature_names, make_row_transform, sample_feature_names, temporal_base
    from contactguard.dataset.temporal import TemporalWindow

    s = as_spec(spec)
    n_all, n_sample = len(feature_names(s, channels)), len(sample_feature_names(s, channels))
    row_k, x_k = np.zeros(n_all), np.zeros(n_all, dtype=np.float32)
    kern = feature_kernel.RowKernel(s, channels, row_k, x_k)
    row_n, x_n = np.zeros(n_all), np.zeros(n_all, dtype=np.float32)
    transform = make_row_transform(s, channels, row_n[:n_sample])
    base = row_n[temporal_base(s, channels)] if s.temporal.enabled else None
    window = TemporalWindow(base.size, s.temporal.lags_ns, s.temporal.max_gap_ns, row_n[n_sample:]) if base is not None else None

    def numpy_path(v: np.ndarray, t_ns: int) -> None:  # Detector.step's numpy path without the model
        transform(v)
        if window is not None:
            window.update(t_ns, base)
        x_n[:] = row_n

    values = np.ascontiguousarray(values)  # rows as the replay source hands them over
    perf = time.perf_counter_ns
    out: dict[str, Any] = {}
    for sleep_s in (0.0, 0.0009):
        ts = {"numpy": np.empty(n, dtype=np.int64), "kernel": np.empty(n, dtype=np.int64)}
        fns = {"numpy": numpy_path, "kernel": kern.update}
        block = 500
        for b0 in range(0, n, block):
            for name, fn in fns.items():
                for k in range(b0, min(b0 + block, n)):
                    v = values[k % len(values)]
                    if sleep_s:
                        time.sleep(sleep_s)
                    t0 = perf()
                    fn(v, k * 1_000_000)
                    ts[name][k] = perf() - t0
        key = "back_to_back" if not sleep_s else "sleep_0.9ms"
        out[key] = {
            name: {"p50": round(float(np.percentile(a, 50)) / 1e3, 2), "p99": round(float(np.percentile(a, 99)) / 1e3, 2), "n": n}
            for name, a in ts.items()
        }
    out["max_abs_diff_kernel_vs_numpy"] = float(np.abs(row_k - row_n).max())
    out["loadavg"] = os.getloadavg()
    return out


def _time_parts(detector: Any) -> dict[str, list[int]]:
    """Wrap the detector's per-sample calls (features with the temporal window
    into the predictor's input; the classifier's tree walk; with a location
    or force regressor, the regressors' walks, which run only while the
    state is collision) with timers, so that a stream measures each inside
    the live loop, after the loop's wait, as the runner calls them. The
    wrappers add a Python call each, so the stream's own step time is
    reported from an unwrapped run."""
    perf = time.perf_counter_ns
    out: dict[str, list[int]] = {"features": [], "model": []}
    update, predict = detector._update, detector._predict

    def timed_update(v: np.ndarray, t_ns: int, _f: Any = update, _a: Any = out["features"].append) -> None:
        t0 = perf()
        _f(v, t_ns)
        _a(perf() - t0)

    def timed_predict(_f: Any = predict, _a: Any = out["model"].append) -> float:
        t0 = perf()
        p = _f()
        _a(perf() - t0)
        return p

    detector._update, detector._predict = timed_update, timed_predict
    if detector.has_location:
        out["regressors"] = []
        where = detector._where

        # (with regressors that read the motor state, their own inputs are filled in here too)
        def timed_where(v: np.ndarray, t_ns: int, _f: Any = where, _a: Any = out["regressors"].append) -> None:
            t0 = perf()
            _f(v, t_ns)
            _a(perf() - t0)

        detector._where = timed_where
    return out


def _pcts(ns: Any) -> dict[str, float]:
    a = np.asarray(ns, dtype=np.float64) / 1e3
    return {"p50": round(float(np.percentile(a, 50)), 2), "p99": round(float(np.percentile(a, 99)), 2), "max": round(float(a.max()), 2), "n": int(a.size)}


def _parts(parts: dict[str, list[int]], states: np.ndarray | None = None) -> dict[str, Any]:
    out = {k: _pcts(v) for k, v in parts.items() if len(v)}
    n = min(len(parts["features"]), len(parts["model"]))  # one of each per scored sample
    both = np.asarray(parts["features"][:n]) + np.asarray(parts["model"][:n])
    out["features_plus_model"] = _pcts(both)
    if "regressors" in parts and len(parts["regressors"]) >= n:
        # every model together: the regressors run only while the state is collision
        every = both + np.asarray(parts["regressors"][:n])
        out["features_plus_all_models"] = _pcts(every)
        if states is not None and states[:n].any():
            out["features_plus_all_models_in_collision"] = _pcts(every[states[:n].astype(bool)])
            out["collision_share"] = round(float(states[:n].mean()), 3)
    return out


def stream(
    model: Any, values: np.ndarray, rate_hz: float, duration_s: float, malformed: float, kernel: bool | None = None, split: bool = False,
    busy_poll_s: float = 0.0, pin: bool = True, motor_states: np.ndarray | None = None, motor_poll_s: float | None = None,
) -> dict[str, Any]:
    """Stream ``values`` ((n, C) nm, cycled) at ``rate_hz`` from a sender
    process through a runner with ``model`` (a ModelArtifact) to a receiver
    process; ``motor_states`` (n, 2M), for a model that reads the motor state:
    one motor packet before each sample; ``motor_poll_s`` None: the runner's default."""
    from contactguard.online.config import RunnerConfig
    from contactguard.online.osc import OscOut
    from contactguard.online.runner import Detector, Runner, build_detector
    from contactguard.online.sources import UdpSource

    ctx = mp.get_context("spawn")
    poll = {"busy_poll_s": busy_poll_s} | ({} if motor_poll_s is None else {"motor_poll_s": motor_poll_s})
    cfg = RunnerConfig(model_uri="bench", stream=poll)
    channels = model.channel_names
    detector, notes = build_detector(model, cfg)
    if kernel is not None:
        detector = Detector(model, detector.predictor, detector.thresholds, detector.guard, detector.max_clock_jump_ns, kernel=kernel)
    parts = _time_parts(detector) if split else None
    port_q, results, done, ready = ctx.Queue(), ctx.Queue(), ctx.Event(), ctx.Event()
    n = int(rate_hz * duration_s)
    others, own = _cpu_split() if pin else (None, None)
    rec = ctx.Process(target=_receiver, args=(port_q, n + 10, cfg.osc.prefix, done, results, others))
    rec.start()
    osc_port = port_q.get(timeout=30)
    n_motor = 0
    if detector.takes_motors and motor_states is not None:
        n_motor = len(detector.attach_motors(cfg.stream.motor_names, "the benchmark's stream").state_names)
    src = UdpSource("127.0.0.1", 0, len(channels), motor_values=n_motor)
    snd = ctx.Process(target=_sender, args=(src.address[1], rate_hz, duration_s, malformed, values, ready, results, others, motor_states if n_motor else None))
    snd.start()
    before = os.sched_getaffinity(0) if own else None
    _pin(own)
    runner = Runner(detector, src, OscOut("127.0.0.1", osc_port, cfg.osc.prefix), cfg, trace=True, timing=True)
    load_before = os.getloadavg()
    import threading

    def stopper() -> None:
        snd.join(duration_s + 60)
        time.sleep(0.5)
        runner.stop()

    threading.Thread(target=stopper, daemon=True).start()
    ready.set()
    try:
        stats = runner.run(duration_s=duration_s + 90)
    finally:
        _pin(before)
    load_after = os.getloadavg()
    time.sleep(0.3)
    done.set()
    got = [results.get(timeout=30), results.get(timeout=30)]
    rec.join(10)
    snd_res = next(r for r in got if "sent" in r)
    rec_res = next(r for r in got if "arrivals" in r)
    arrivals = np.load(rec_res["arrivals"])
    os.unlink(rec_res["arrivals"])
    src.close()
    runner.out.close()
    t_sent, _, _ = runner.trace_arrays()
    m = min(len(arrivals), len(t_sent))
    lat_ms = (arrivals[:m] - t_sent[:m]) / 1e6
    step_us = np.asarray(runner.step_ns) / 1e3
    # received counts every decoded packet with a new sequence number; those scored are the good ones
    scored = stats.received - stats.implausible_dropped - stats.lost_peaks_dropped
    lost = snd_res["sent"] - scored
    return {
        "rate_hz": rate_hz,
        "duration_s": duration_s,
        "busy_poll_s": cfg.stream.busy_poll_s,
        "motor_poll_s": cfg.stream.motor_poll_s,
        "sent": snd_res["sent"],
        "malformed_sent": snd_res["malformed_sent"],
        "implausible_sent": snd_res["implausible_sent"],
        "duplicates_sent": snd_res["duplicates_sent"],
        "received": stats.received,
        "scored": scored,
        "lost": lost,
        "malformed_dropped": sum(stats.dropped.values()),
        "dropped_by_reason": stats.dropped,
        "implausible_dropped": stats.implausible_dropped,
        "duplicates_dropped": stats.duplicates_dropped,
        "reordered_dropped": stats.reordered_dropped,
        "clock_jumps": stats.clock_jumps,
        "seq_missing": stats.seq_missing,
        **({"motor_states": stats.motor_states, "motor_missing": stats.motor_missing} if n_motor else {}),
        "osc_probabilities_received": rec_res["probabilities_received"],
        "latency_ms": {
            "p50": round(float(np.percentile(lat_ms, 50)), 4),
            "p99": round(float(np.percentile(lat_ms, 99)), 4),
            "max": round(float(lat_ms.max()), 4),
            "n": int(m),
            # arrivals are matched to samples by order; exact only when nothing was lost
            "matched_by_order": lost == 0 and rec_res["probabilities_received"] == scored,
        },
        "step_us": {"p50": round(float(np.percentile(step_us, 50)), 2), "p99": round(float(np.percentile(step_us, 99)), 2), "max": round(float(step_us.max()), 2)},
        **({"parts_us": _parts(parts, np.asarray(runner.trace_state))} if parts is not None else {}),
        "cpus": {"runner": sorted(own), "sender_and_receiver": sorted(others)} if own else "not pinned",
        "predictor": detector.predictor.name,
        "features_path": "numpy" if detector._kernel is None else "numba kernel",
        "notes": notes,
        "sender_send_s": snd_res["send_s"],
        "loadavg_before": load_before,
        "loadavg_after": load_after,
    }


def pipeline_model(choice: str) -> tuple[Path, Any, np.ndarray, str, np.ndarray | None] | None:
    """The model folder ``choice`` (auto: the winner the pipeline chose, when it
    has run) and the unseen sessions' FBG samples (data/interim) to stream
    through it, with their motor states where the model reads them (else None)."""
    import pandas as pd

    from contactguard import artifact
    from contactguard.dataset.features import as_spec
    from contactguard.io import read_json

    if choice == "none":
        return None
    if choice == "auto":
        if not (paths.REPORTS / "metrics.json").exists() or not paths.FBG.exists():
            print("no pipeline run here (reports/metrics.json, data/interim/fbg.parquet): the pipeline's model is not streamed", flush=True)
            return None
        winner = next((k for k, v in read_json(paths.REPORTS / "metrics.json").items() if isinstance(v, dict) and v.get("winner")), None)
        if winner is None or not (paths.MODELS / winner).is_dir():
            print("the pipeline chose no winner (or its folder is missing): the pipeline's model is not streamed", flush=True)
            return None
        folder = paths.MODELS / winner
    else:
        folder = Path(choice)
    model = artifact.load(folder)
    sessions = pd.read_parquet(paths.SESSIONS)
    unseen = sessions.loc[sessions["role"] == "unseen", "session_id"].tolist()
    fbg = pd.read_parquet(paths.FBG, columns=["session_id", "t_ns", *model.channel_names])
    fbg = fbg[fbg["session_id"].isin(unseen)]
    values = np.ascontiguousarray(fbg[model.channel_names].to_numpy(np.float64))
    what = f"the unseen sessions' FBG samples ({len(unseen)} sessions, {len(values)} samples at 100 Hz, in order), sent at the stream's rate"
    states = None
    if as_spec(model.features).actuation:
        from contactguard.dataset.actuation import motor_names_of, state_columns

        motors = pd.read_parquet(paths.MOTORS)
        # each sample's latest motor state (the simulator records one per sample)
        merged = pd.merge_asof(
            fbg[["session_id", "t_ns"]].reset_index(drop=True).reset_index().sort_values("t_ns"),
            motors.sort_values("t_ns"), on="t_ns", by="session_id", direction="backward",
        ).sort_values("index")
        states = np.ascontiguousarray(merged[state_columns(motor_names_of(motors))].to_numpy(np.float64))
        what += ", each after its motor state"
    return folder, model, values, what, states


def _describe(model: Any) -> dict[str, Any]:
    from contactguard.online.predictor import parse_forest, parse_regressor

    forest = parse_forest(model.onnx_bytes)
    out: dict[str, Any] = {
        "library": model.meta.library, "features": len(model.feature_columns), "classifier_trees": len(forest.roots), "classifier_depth": forest.depth,
    }
    for name in model.targets:
        reg = parse_regressor(model.onnx_bytes, name)
        out[f"{name}_trees"], out[f"{name}_depth"] = len(reg.roots), reg.depth
    return out


def _p99s(timed: dict[str, Any]) -> dict[str, Any]:
    """One timed stream's p99s (µs; end to end in ms) and its lost count."""
    return {
        "lost": timed["lost"], "end_to_end_p99_ms": timed["latency_ms"]["p99"], "step_p99_us": timed["step_us"]["p99"],
        **{f"{part}_p99_us": v["p99"] for part, v in timed["parts_us"].items() if isinstance(v, dict)},
        "loadavg_before": timed["loadavg_before"][0],
    }


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--rate", type=float, default=1000.0)
    ap.add_argument("--malformed", type=float, default=0.01)
    ap.add_argument("--features", choices=sorted(FEATURES), default="temporal")
    ap.add_argument("--out", type=Path, default=paths.BENCH / "runner.json")
    ap.add_argument("--numpy-too", action="store_true", help="also stream through the numpy feature path, for comparison")
    ap.add_argument(
        "--pipeline-model", default="auto",
        help="also stream an unseen recording through this model folder (auto: models/<winner> of reports/metrics.json, when the pipeline has run; none: skip)",
    )
    ap.add_argument("--repeat", type=int, default=1, help="rounds of the timed streams (both ways, each model), interleaved; every round's p99s in timed_rounds")
    args = ap.parse_args(argv)
    if args.repeat < 1:
        ap.error("--repeat must be at least 1")
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        os.environ.setdefault("CONTACTGUARD_CACHE_DIR", str(Path(tmp) / "cache"))
        t0 = time.perf_counter()
        spec = FEATURES[args.features]
        clf, onnx_bytes, x, y, channels, w = _train(spec)
        train_s = time.perf_counter() - t0
        # the plausibility range, as train records it: the wavelengths the model was trained on
        model = _model(onnx_bytes, channels, spec, {"min": w.min(axis=0).tolist(), "max": w.max(axis=0).tolist()})
        cands = candidates(clf, onnx_bytes, x, y)
        for name, r in cands.items():
            print(f"{name:48s} {r}", flush=True)
        paths_us = feature_paths(onnx_bytes, channels, spec, w)
        print("feature paths", paths_us, flush=True)
        extra: dict[str, Any] = {"feature_paths_us": paths_us}
        if args.numpy_too:
            extra["stream_numpy_path"] = stream(model, w, args.rate, args.duration, args.malformed, kernel=False)
            print("numpy path", {k: extra["stream_numpy_path"][k] for k in ("lost", "latency_ms", "step_us", "loadavg_before", "loadavg_after")}, flush=True)
        result = stream(model, w, args.rate, args.duration, args.malformed)
        # the same stream again with the features and the model timed apart,
        # inside the live loop: blocking between samples (the default), then
        # polling without blocking (runner.stream.busy_poll_s), side by side
        # (--repeat: that many rounds, interleaved; the last round's full results
        # under these keys, every round's p99s in timed_rounds)
        keys = ("lost", "step_us", "parts_us", "latency_ms", "cpus", "loadavg_before", "loadavg_after")
        pipeline = pipeline_model(args.pipeline_model)
        rounds = []
        for _ in range(args.repeat):
            # the pipeline's model blocking also without the poll after each motor state
            # (runner.stream.motor_poll_s 0: "_no_motor_poll"), side by side with the default
            for busy, motor_poll, suffix in ((0.0, 0.0, "_no_motor_poll"), (0.0, None, ""), (BUSY_POLL_S, None, "_busy_poll")):
                if motor_poll is None:
                    split = stream(model, w, args.rate, args.duration, args.malformed, split=True, busy_poll_s=busy)
                    extra[f"stream_parts_timed{suffix}"] = {"busy_poll_s": busy, **{k: split[k] for k in keys}}
                    print(f"parts inside the loop{suffix}", extra[f"stream_parts_timed{suffix}"], flush=True)
                if pipeline is not None:
                    folder, model_p, values_p, what, states_p = pipeline
                    run = stream(
                        model_p, values_p, args.rate, args.duration, args.malformed, split=True, busy_poll_s=busy,
                        motor_states=states_p, motor_poll_s=motor_poll,
                    )
                    extra[f"pipeline_model_stream{suffix}"] = {
                        "model": str(folder), "recording": what, **_describe(model_p), "busy_poll_s": busy,
                        "motor_poll_s": run["motor_poll_s"], **{k: run[k] for k in (*keys, "predictor", "notes")},
                    }
                    print(f"the pipeline's model inside the loop{suffix}", extra[f"pipeline_model_stream{suffix}"], flush=True)
            rounds.append({k: _p99s(v) for k, v in extra.items() if k.startswith(("stream_parts_timed", "pipeline_model_stream"))})
        extra["timed_rounds"] = rounds
    report = {
        "machine": {"cpus": os.cpu_count(), "platform": sys.platform},
        "model": {"kind": "sklearn GradientBoostingClassifier", "n_estimators": 500, "max_depth": 3, "features": x.shape[1], "feature_spec": spec, "train_s": round(train_s, 2)},
        "model_candidates_us": cands,
        **extra,
        **result,
    }
    write_json_atomically(report, args.out)
    keys = (
        "sent", "received", "lost", "malformed_dropped", "implausible_dropped", "duplicates_dropped", "clock_jumps",
        "latency_ms", "step_us", "predictor", "features_path", "loadavg_before", "loadavg_after",
    )
    print({k: report[k] for k in keys})
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
