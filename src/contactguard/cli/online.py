"""``contactguard run``, ``contactguard sonify`` and ``contactguard demo``."""

from __future__ import annotations

import json
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated, Any

import typer

from contactguard.config import with_overrides
from contactguard.errors import ContactguardError


def _settings() -> tuple[Any, str | None]:
    """The runner section and the MLflow URI from params.yaml, or the defaults
    when run outside a project (MLFLOW_TRACKING_URI wins either way)."""
    import os

    from contactguard import paths
    from contactguard.config import load_params
    from contactguard.online.config import RunnerConfig

    if paths.PARAMS.exists():
        params = load_params()
        return params.runner, params.mlflow.resolved_tracking_uri()
    return RunnerConfig(model_uri="models:/contactguard-collision@champion"), os.environ.get("MLFLOW_TRACKING_URI") or "sqlite:///mlflow.db"


def _source() -> Any:
    """The ``source`` section ingest reads recordings with, or None outside a project."""
    from contactguard import paths
    from contactguard.config import load_params

    return load_params().source if paths.PARAMS.exists() else None


def _load(cfg: Any, tracking_uri: str | None, live: bool = True) -> tuple[Any, Any, list[str]]:
    """The model, its detector and the notes; ``live``: refuse a model whose
    inputs ``runner.stream.kind`` does not carry (a recording's replay has its motors)."""
    from contactguard import artifact
    from contactguard.online.inputs import require_stream_inputs
    from contactguard.online.runner import build_detector

    from contactguard.online.model import check_features

    model = check_features(artifact.load(cfg.model_uri, tracking_uri))
    stream_notes = require_stream_inputs(model, cfg.stream.kind) if live else []
    source = _source()
    # lost peaks are held online as ingest held them for training
    detector, notes = build_detector(model, cfg, *([source.fill_nan_max_samples] if source is not None else []))
    return model, detector, [*notes, *stream_notes]


# exit statuses of `contactguard run` stopped by a signal (docs/online.md)
EXIT_INTERRUPTED = 0  # Ctrl-C (SIGINT): the operator's way to stop it
EXIT_TERMINATED = 143  # SIGTERM: 128 + 15, as a shell reports a terminated process


@contextmanager
def _stop_on_signals(runner: Any) -> Iterator[dict[str, int]]:
    """While in the block, SIGINT and SIGTERM stop ``runner`` at its next tick
    (no KeyboardInterrupt in the middle of a send), so that it reports the
    sensor lost and its counts; the dict then names the signal that stopped
    it. The previous handlers are put back after."""
    import signal
    import threading

    got: dict[str, int] = {}

    def handler(signum: int, _frame: Any) -> None:
        got["signal"] = signum
        runner.stop()

    if threading.current_thread() is not threading.main_thread():  # only the main thread gets signals
        yield got
        return
    previous = {sig: signal.signal(sig, handler) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield got
    finally:
        for sig, h in previous.items():
            signal.signal(sig, h)


def register(app: typer.Typer) -> None:
    @app.command("run")
    def run(
        model: Annotated[str | None, typer.Option(help="models:/<name>@<alias>, models:/<name>/<version> or a models/<library> folder")] = None,
        source: Annotated[str | None, typer.Option(help="udp, osc, replay or lsl (runner.stream.kind)")] = None,
        host: Annotated[str | None, typer.Option(help="address or host name to listen on (udp, osc)")] = None,
        port: Annotated[int | None, typer.Option(help="port to listen on (udp, osc)")] = None,
        replay: Annotated[Path | None, typer.Option(help="replay this MCAP file or CSV session folder")] = None,
        speed: Annotated[float | None, typer.Option(help="replay speed, 1 = real time, 0 = as fast as possible")] = None,
        osc_host: Annotated[str | None, typer.Option(help="where OSC goes")] = None,
        osc_port: Annotated[int | None, typer.Option(help="where OSC goes")] = None,
        duration: Annotated[float | None, typer.Option(help="stop after this many seconds")] = None,
        predictor: Annotated[str | None, typer.Option(help="auto, numba, numpy or onnxruntime")] = None,
        allow_from: Annotated[list[str] | None, typer.Option("--allow-from", help="accept packets only from this sender IP address (repeat for more; udp, osc)")] = None,
        busy_poll: Annotated[
            float | None,
            typer.Option(help="poll the source without blocking for up to this many seconds between samples: warmer caches, one busy core (runner.stream.busy_poll_s; e.g. 0.002 at 1 kHz)"),
        ] = None,
        play: Annotated[bool, typer.Option(help="also play the built-in sound live (needs sounddevice)")] = False,
    ) -> None:
        """Stream FBG samples through the champion model and send OSC (Ctrl-C stops)."""
        import signal

        from rich.console import Console

        from contactguard.online.model import RECORDING_LAYOUT_FIX, check_layout
        from contactguard.online.osc import OscOut
        from contactguard.online.runner import Runner
        from contactguard.online.sound import LivePlayer
        from contactguard.online.sources import LslSource, OscSource, ReplaySource, UdpSource, read_recording, resolve_address

        console = Console(stderr=True, soft_wrap=True)
        cfg, tracking_uri = _settings()
        cfg = with_overrides(
            cfg,
            {
                "model_uri": model, "predictor": predictor,
                "stream.kind": "replay" if replay is not None and source is None else source,
                "stream.host": host, "stream.port": port,
                "stream.replay_path": str(replay) if replay is not None else None,
                "stream.replay_speed": speed, "osc.host": osc_host, "osc.port": osc_port,
                "stream.allow_from": allow_from or None,
                "stream.busy_poll_s": busy_poll,
            },
        )
        stream = cfg.stream
        # addresses are checked (names resolved) before the model's seconds of loading
        if stream.kind in ("udp", "osc"):
            resolve_address(stream.host, stream.port, "runner.stream.host")
        cfg = with_overrides(cfg, {"osc.host": resolve_address(cfg.osc.host, cfg.osc.port, "runner.osc.host")[1][0]})
        mdl, detector, notes = _load(cfg, tracking_uri)
        if stream.kind == "replay":
            if not stream.replay_path:
                raise ContactguardError("runner.stream.kind=replay needs a session: give --replay PATH")
            session = read_recording(stream.replay_path, _source())
            check_layout(mdl, session.meta.channel_names, f"recording {stream.replay_path}", RECORDING_LAYOUT_FIX)
            from contactguard.online.motors import replays_motors

            motors = replays_motors(detector.needs_motors, detector.takes_motors, session)
            if motors:
                detector.attach_motors(list(session.meta.motor_names), f"model {mdl.uri}, recording {stream.replay_path}")
            src: Any = ReplaySource(session, stream.replay_speed, motors=motors)
            where = f"session {stream.replay_path} at {stream.replay_speed:g}x"
        elif stream.kind == "lsl":
            src = LslSource(stream.lsl_name, len(stream.channel_names))
            check_layout(mdl, src.channel_names or stream.channel_names, f"LSL stream {stream.lsl_name!r}")
            where = f"LSL stream {stream.lsl_name!r}"
        else:
            check_layout(mdl, stream.channel_names, "runner.stream.channel_names")
            n_motor = 0
            if detector.takes_motors:
                n_motor = len(detector.attach_motors(stream.motor_names, f"model {mdl.uri}, runner.stream.motor_names").state_names)
            cls = UdpSource if stream.kind == "udp" else OscSource
            kwargs: dict[str, Any] = {"address": stream.osc_address, "motor_address": stream.osc_motor_address} if stream.kind == "osc" else {}
            src = cls(stream.host, stream.port, len(stream.channel_names), allow_from=stream.allow_from, motor_values=n_motor, **kwargs)
            where = f"{stream.kind} on {src.address[0]}:{src.address[1]}"
            if n_motor:
                carried = "CGMO packets" if stream.kind == "udp" else f"{stream.osc_motor_address} messages"
                where += f", motor states of {', '.join(stream.motor_names)} as {carried}"
        console.print(f"model {mdl.describe()}")
        for note in notes:
            console.print(f"  {note}")
        out = OscOut(cfg.osc.host, cfg.osc.port, cfg.osc.prefix)
        player = None
        if play:
            player = LivePlayer(cfg.sound)
            player.open()
        runner = Runner(detector, src, out, cfg, on_update=player.update if player else None)
        polling = f"; polling without blocking for up to {stream.busy_poll_s * 1e3:g} ms between samples" if stream.busy_poll_s and stream.kind != "replay" else ""
        console.print(f"listening: {where}; OSC to {cfg.osc.host}:{cfg.osc.port}{cfg.osc.prefix}/...{polling}")
        stopped_by: dict[str, int] = {}
        try:
            with _stop_on_signals(runner) as stopped_by:
                stats = runner.run(duration_s=duration)
        except KeyboardInterrupt:  # no handler (not the main thread); run() filled the counts
            stats = runner.stats
            stopped_by["signal"] = signal.SIGINT
        finally:
            src.close()
            out.close()
            if player:
                player.close()
        code = 0
        if stopped_by.get("signal") == signal.SIGTERM:
            stats.ended, code = "terminated", EXIT_TERMINATED
        elif "signal" in stopped_by:
            stats.ended, code = "interrupted", EXIT_INTERRUPTED
        typer.echo(json.dumps(stats.to_dict()))
        if code:
            raise typer.Exit(code)

    @app.command("sonify")
    def sonify(
        session: Annotated[Path, typer.Argument(help="an MCAP file or a CSV session folder")],
        out: Annotated[Path, typer.Option("-o", "--out", help="the WAV file to write")],
        model: Annotated[str | None, typer.Option(help="model URI or folder (default runner.model_uri)")] = None,
    ) -> None:
        """Render a recorded session as sound through the model (the runner's sound, offline)."""
        from contactguard.online.model import RECORDING_LAYOUT_FIX, check_layout
        from contactguard.online.runner import replay_trace
        from contactguard.online.sound import render_trace, write_wav
        from contactguard.online.sources import read_recording

        cfg, tracking_uri = _settings()
        cfg = with_overrides(cfg, {"model_uri": model})
        mdl, detector, _ = _load(cfg, tracking_uri, live=False)
        rec = read_recording(session, _source())
        check_layout(mdl, rec.meta.channel_names, f"recording {session}", RECORDING_LAYOUT_FIX)
        trace = replay_trace(detector, rec)
        audio = render_trace(trace, cfg.sound, cfg.sensor_timeout_s)
        write_wav(audio, cfg.sound.sample_rate_hz, out)
        where = ", stereo: the alarm's position is the contact's location" if audio.ndim == 2 else ""
        typer.echo(f"wrote {out} ({len(audio) / cfg.sound.sample_rate_hz:.1f} s, {int(trace.state.sum())} samples in collision{where})")

    @app.command("demo")
    def demo(
        session_id: Annotated[str | None, typer.Option("--session", help="an unseen session id (default: the first)")] = None,
        model: Annotated[str | None, typer.Option(help="model URI or folder (default runner.model_uri)")] = None,
        out_dir: Annotated[Path | None, typer.Option(help="default runner.demo_dir")] = None,
    ) -> None:
        """Replay an unseen session through the champion: a WAV and a plot of probability against the labels."""
        from contactguard.online.demo import run_demo

        cfg, tracking_uri = _settings()
        cfg = with_overrides(cfg, {"model_uri": model, "demo_dir": str(out_dir) if out_dir else None})
        wav, png, summary = run_demo(cfg, tracking_uri, session_id, _source())
        typer.echo(f"wrote {wav} and {png}: {summary}")
