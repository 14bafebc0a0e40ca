"""LslSource against a real pylsl outlet on this machine: samples arrive in
order with their timestamps, NaN samples are dropped and counted, the labels
the stream declares are its layout, a stream that does not fit is refused
with what to do, timeouts are kept, and the runner turns an LSL stream into
OSC. Skipped where pylsl (or its liblsl) is missing, except the messages
that say how to install it."""

from __future__ import annotations

import sys
import threading
import time
import uuid
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np
import pytest

from contactguard.errors import ContactguardError
from contactguard.artifact import load as load_model
from contactguard.online.model import check_layout
from contactguard.online.osc import OscOut
from contactguard.online.runner import Runner, build_detector
from contactguard.online.sources import LslSource
from online.conftest import TinyModel, session
from online.test_runner import PREFIX, Receiver, _cfg, _start, _wait_for

LABELS = [f"f{f}_n{n}" for f in range(3) for n in range(3)]
RESOLVE_S = 5.0  # a resolve on loopback takes ~0.3 s; this bounds a slow machine


@pytest.fixture()
def pylsl() -> Any:
    try:
        return pytest.importorskip("pylsl", reason="pylsl is not installed (pip install 'contactguard[lsl]')")
    except RuntimeError as err:  # the pure-Python pylsl wheel without liblsl
        pytest.skip(f"pylsl cannot load liblsl here: {str(err).splitlines()[0]}")


Outlet = Callable[..., tuple[str, Any]]


@pytest.fixture()
def outlet(pylsl: Any) -> Iterator[Outlet]:
    """make(n, labels, fmt, srate) -> (unique stream name, a live StreamOutlet)."""
    made: list[Any] = []

    def make(n: int = 9, labels: list[str | None] | None = None, fmt: str = "float32", srate: float = 100.0) -> tuple[str, Any]:
        name = f"cg-test-{uuid.uuid4().hex}"
        info = pylsl.StreamInfo(name, "FBG", n, srate, getattr(pylsl, f"cf_{fmt}"), f"src-{name}")
        if labels is not None:
            chs = info.desc().append_child("channels")
            for label in labels:
                ch = chs.append_child("channel")
                if label is not None:
                    ch.append_child_value("label", label)
        out = pylsl.StreamOutlet(info)
        made.append(out)
        return name, out

    yield make
    made.clear()  # an outlet goes away with its last reference


@pytest.fixture()
def sources() -> Iterator[list[LslSource]]:
    opened: list[LslSource] = []
    yield opened
    for s in opened:
        s.close()


def _open(sources: list[LslSource], name: str, n: int = 9) -> LslSource:
    src = LslSource(name, n, resolve_timeout_s=RESOLVE_S)
    sources.append(src)
    return src


def test_samples_arrive_in_order_with_their_timestamps(outlet: Outlet, sources: list[LslSource]) -> None:
    name, out = outlet(labels=LABELS)
    src = _open(sources, name)
    assert src.n_channels == 9 and src.values.shape == (9,)
    # float32 channels: values exactly representable in float32
    pushed = [1550.0 + k + 0.25 * np.arange(9) for k in range(50)]
    stamps = [1000.0 + 0.01 * k for k in range(50)]
    for v, ts in zip(pushed, stamps, strict=True):
        out.push_sample(v.tolist(), ts)
    got, t_ns, seq = [], [], []
    for _ in pushed:
        assert src.receive(2.0) == 1
        got.append(src.values.copy())
        t_ns.append(src.t_ns)
        seq.append(src.seq)
    np.testing.assert_array_equal(np.asarray(got), np.asarray(pushed))
    assert t_ns == [round(ts * 1e9) for ts in stamps]
    assert seq == list(range(1, 51))
    assert src.received == 50 and src.drops == {}
    assert src.receive(0.0) == 0  # nothing left


def test_lost_and_infinite_values_are_passed_on_to_the_detector(outlet: Outlet, sources: list[LslSource]) -> None:
    """A lost peak (NaN) is the detector's to hold as ingest does, an infinite
    value its to refuse as implausible: the source passes both on as sent."""
    name, out = outlet(labels=LABELS)
    src = _open(sources, name)
    good = np.full(9, 1550.0)
    one_nan = good.copy()
    one_nan[4] = np.nan
    one_inf = good.copy()
    one_inf[0] = np.inf
    for k, v in enumerate([good, one_nan, good + 1, one_inf, good + 2]):
        out.push_sample(v.tolist(), 1000.0 + k)
    results, values = [], []
    for _ in range(5):
        results.append(src.receive(2.0))
        values.append(src.values.copy())
    assert results == [1, 1, 1, 1, 1] and src.drops == {} and src.received == 5
    assert np.isnan(values[1][4]) and np.isinf(values[3][0]) and values[4][0] == 1552.0
    # LSL refuses a sample of the wrong length at the sender: nothing reaches the inlet
    with pytest.raises(ValueError):
        out.push_sample([1550.0] * 5)
    assert src.receive(0.2) == 0


def test_the_labels_a_stream_declares_are_its_layout(outlet: Outlet, sources: list[LslSource], tiny_model: TinyModel) -> None:
    shuffled = LABELS[3:] + LABELS[:3]
    name, _ = outlet(labels=shuffled)
    src = _open(sources, name)
    assert src.channel_names == shuffled
    model = load_model(str(tiny_model.folder))
    with pytest.raises(ContactguardError, match="another order"):
        check_layout(model, src.channel_names, "LSL stream")
    # labelled: the stream's channel count, whatever runner.stream.channel_names holds
    name, out = outlet(n=4, labels=["a", "b", "c", "d"])
    src = _open(sources, name, n=9)
    assert src.channel_names == ["a", "b", "c", "d"] and src.n_channels == 4
    out.push_sample([1.0, 2.0, 3.0, 4.0])
    assert src.receive(2.0) == 1 and src.values.tolist() == [1.0, 2.0, 3.0, 4.0]
    # unlabelled: the config's layout (commands.run falls back to runner.stream.channel_names)
    name, _ = outlet(labels=None)
    assert _open(sources, name).channel_names is None


@pytest.mark.parametrize(
    ("kw", "n", "match"),
    [
        ({"n": 5}, 9, r"has 5 channels but runner\.stream\.channel_names lists 9"),
        ({"labels": [*LABELS[:8], None]}, 9, "give each channel one unique label"),
        ({"labels": LABELS[:8]}, 9, "give each channel one unique label"),
        ({"labels": [*LABELS[:8], LABELS[0]]}, 9, "give each channel one unique label"),
        ({"n": 9, "fmt": "string"}, 9, "sends strings"),
    ],
    ids=["count", "unlabelled-channel", "too-few-labels", "duplicate-label", "strings"],
)
def test_a_stream_that_does_not_fit_is_refused_with_what_to_do(outlet: Outlet, kw: dict[str, Any], n: int, match: str) -> None:
    name, _ = outlet(**kw)
    with pytest.raises(ContactguardError, match=match) as err:
        LslSource(name, n, resolve_timeout_s=RESOLVE_S)
    assert "\n" not in str(err.value) and "; " in str(err.value)


def test_no_such_stream_is_refused_within_the_resolve_timeout(pylsl: Any) -> None:
    t0 = time.monotonic()
    with pytest.raises(ContactguardError, match=r"no LSL stream named .* found in 0\.3 s; start the sender"):
        LslSource(f"cg-test-absent-{uuid.uuid4().hex}", 9, resolve_timeout_s=0.3)
    assert time.monotonic() - t0 < 2.0


def test_receive_waits_no_longer_than_asked(outlet: Outlet, sources: list[LslSource]) -> None:
    name, out = outlet()
    src = _open(sources, name)
    for timeout_s, at_most in ((0.0, 0.05), (-1.0, 0.05), (0.1, 0.6)):
        t0 = time.monotonic()
        assert src.receive(timeout_s) == 0
        took = time.monotonic() - t0
        assert took <= at_most, (timeout_s, took)
        if timeout_s > 0:
            assert took >= 0.09, took
    # a sample that comes while receive waits is returned at once, not at the timeout
    sender = threading.Timer(0.2, lambda: out.push_sample([1550.0] * 9))
    sender.start()
    t0 = time.monotonic()
    r = src.receive(5.0)
    took = time.monotonic() - t0
    sender.join()
    assert r == 1 and 0.15 <= took < 2.0, took


def test_a_sender_lost_for_good_ends_the_stream(outlet: Outlet, sources: list[LslSource], pylsl: Any) -> None:
    name, _ = outlet()
    src = _open(sources, name)
    lost = getattr(pylsl, "LostError", None) or sys.modules["pylsl.util"].LostError

    def pull(timeout: float) -> Any:
        raise lost("the stream has been lost.")

    src._pull = pull  # what liblsl does for a sender without a source_id once it is gone
    assert [src.receive(0.1), src.receive(0.1)] == [-1, -1]


def test_without_pylsl_says_how_to_install_it(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "pylsl", None)  # import pylsl -> ImportError
    with pytest.raises(ContactguardError, match=r"pip install 'contactguard\[lsl\]'"):
        LslSource("contactguard-fbg", 9)


def test_pylsl_without_liblsl_says_what_to_do(monkeypatch: pytest.MonkeyPatch) -> None:
    class NoLiblsl:  # what the pure-Python pylsl wheel does on import where it finds no liblsl
        @staticmethod
        def find_spec(name: str, *args: Any) -> None:
            if name == "pylsl":
                raise RuntimeError("LSL binary library file was not found.")

    monkeypatch.delitem(sys.modules, "pylsl", raising=False)
    monkeypatch.setattr(sys, "meta_path", [NoLiblsl(), *sys.meta_path])
    with pytest.raises(ContactguardError, match="cannot load liblsl; conda install -c conda-forge liblsl, or set PYLSL_LIB") as err:
        LslSource("contactguard-fbg", 9)
    assert "\n" not in str(err.value)


@pytest.fixture()
def receiver() -> Iterator[Receiver]:
    r = Receiver()
    yield r
    r.close()


def test_lsl_round_trip_through_the_runner(outlet: Outlet, sources: list[LslSource], tiny_model: TinyModel, receiver: Receiver) -> None:
    model = load_model(str(tiny_model.folder))
    # 1000 Hz declared: the inlet buffers 1 s of it, more than is sent, so none is lost to a slow runner
    name, out = outlet(labels=tiny_model.channel_names, srate=1000.0)
    src = _open(sources, name)
    check_layout(model, src.channel_names, "LSL stream")  # as `contactguard run` does
    cfg = _cfg(sensor_timeout_s=0.5)
    detector, _ = build_detector(model, cfg)
    runner = Runner(detector, src, OscOut("127.0.0.1", receiver.port, PREFIX), cfg)
    th = _start(runner)
    s = session(seed=5, duration_s=2.0)
    raw = s.fbg[tiny_model.channel_names].to_numpy().astype(np.float32)
    t = s.fbg["t_ns"].to_numpy()
    implausible = np.r_[raw[0][:8], np.inf].astype(np.float32)
    t0 = time.monotonic_ns()
    for i in range(len(raw)):
        out.push_sample(raw[i].tolist(), t[i] / 1e9)
        if i % 40 == 0:
            out.push_sample(implausible.tolist(), t[i] / 1e9)
        if i % 20 == 0:
            # at the recording's pace: the hold times run on the runner's clock
            time.sleep(max(0.0, (t[i] - t[0] - (time.monotonic_ns() - t0)) / 1e9))
    assert _wait_for(lambda: len(receiver.values("probability")) >= len(raw), 5.0)
    runner.stop()
    th.join(3)
    runner.out.close()
    n_bad = len(range(0, len(raw), 40))
    assert runner.stats.received == len(raw) + n_bad and runner.stats.dropped == {}
    assert runner.stats.implausible_dropped == n_bad and runner.stats.clock_jumps == 0
    got = np.asarray(receiver.values("probability"))
    np.testing.assert_allclose(got, tiny_model.batch_probabilities(raw.astype(np.float64)), atol=1e-6)
    names = [(a.rsplit("/", 1)[1], v) for _, a, v in receiver.messages if not a.endswith("heartbeat")]
    assert names[0] == ("sensor", 0)
    assert names.index(("sensor", 1)) < [n for n, _ in names].index("probability")
    assert 1 in receiver.values("state")
