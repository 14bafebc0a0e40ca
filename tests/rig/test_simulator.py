"""Sessions and the dataset: determinism, metadata, scenarios, writers, the stage and the command."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml

from contactguard.config import compose, load_params, params_from_dict
from contactguard.rig.config import SimConfig
from contactguard.evaluation.config import EventsConfig
from contactguard.evaluation.metrics import contact_events
from contactguard.recordings.session import Session
from contactguard.rig.scenarios import (
    Rig,
    SessionPlan,
    _centre,
    build_rig,
    command_profile,
    plan_sessions,
    touch_side,
    touches_with_bends,
)
from contactguard.rig.simulator import generate, sample_times, simulate_session, solve_plan

from .conftest import tiny_config

ROOT = Path(__file__).resolve().parents[2]


def simulate_all(cfg: SimConfig) -> list[Session]:
    """Every session of ``cfg`` in memory, in one process."""
    rig = build_rig(cfg)
    return [simulate_session(p, cfg, rig, i)[0] for i, p in enumerate(plan_sessions(cfg, rig))]


def test_the_same_seed_gives_identical_tables(cfg: SimConfig) -> None:
    first = simulate_all(cfg)
    second = simulate_all(cfg)
    assert len(first) == len(second) == 2
    for a, b in zip(first, second, strict=True):
        assert a.meta.to_dict() == b.meta.to_dict()
        pd.testing.assert_frame_equal(a.fbg, b.fbg)
        pd.testing.assert_frame_equal(a.motors, b.motors)
        pd.testing.assert_frame_equal(a.ground_truth, b.ground_truth)
        pd.testing.assert_frame_equal(a.frames, b.frames)
    other = simulate_all(cfg.model_copy(update={"seed": 8}))
    assert not np.allclose(other[0].fbg["f0_n0"].to_numpy(), first[0].fbg["f0_n0"].to_numpy(), equal_nan=True)


def test_default_dataset_is_the_papers() -> None:
    cfg = load_params(ROOT / "params.yaml").sim
    rig = build_rig(cfg)
    plans = plan_sessions(cfg, rig)
    offline = [p for p in plans if p.role == "offline" and p.obstacle is not None]
    unseen = [p for p in plans if p.role == "unseen"]
    # five placements of one hard oval, ~57,000 FBG samples
    assert len(offline) == cfg.placements == 5
    assert {p.material for p in offline} == {"abs"}
    assert sum(round(p.duration_s * cfg.fbg.rate_hz) for p in offline) == 57_000
    assert len({p.placement_id for p in offline}) == 5
    # gelatin, foam, ABS at new places and a hand, several sessions each
    assert {p.material for p in unseen} == {"gelatin", "foam", "abs", "hand"}
    for material in ("gelatin", "foam", "abs", "hand"):
        assert sum(p.material == material for p in unseen) >= 5
    places = [_centre(p.obstacle) for p in offline]
    for p in unseen:
        if p.material == "abs":
            assert min(np.hypot(*(_centre(p.obstacle) - c)) for c in places) >= 6e-3
    # strokes hit, nearly miss and sweep the far side
    kinds = {s.kind for p in offline for s in p.strokes}
    assert {"hit", "near_miss", "far_side"} <= kinds
    assert all(p.touches for p in unseen if p.material == "hand")
    # more placements keep the first ones
    more = plan_sessions(cfg.model_copy(update={"placements": 8}), rig)
    assert [p.obstacle for p in more[:5]] == [p.obstacle for p in offline]
    assert sum(p.role == "offline" and p.obstacle is not None for p in more) == 8


def test_offline_probe_sessions_press_on_both_sides_and_change_nothing_else() -> None:
    """Every fixed obstacle meets the inner side of the CM's bend; the stylus
    sessions add contacts on the outer side, as their own placement group,
    without moving any other session (unseen ones included)."""
    cfg = load_params(ROOT / "params.yaml").sim
    rig = build_rig(cfg)
    plans = plan_sessions(cfg, rig)
    probes = [p for p in plans if p.role == "offline" and p.touches]
    # three, so that holding one out of grouped CV leaves outer-side contacts to learn from
    assert len(probes) == cfg.offline_probe_sessions == 3
    assert [p.placement_id for p in probes] == ["probe0", "probe1", "probe2"]
    for probe in probes:
        assert probe.material == cfg.offline_material
        assert round(probe.duration_s * cfg.fbg.rate_hz) == 11_400
        sides = [touch_side(rig, t, bend) for t, bend in touches_with_bends(probe)]
        assert len(sides) >= 10 and sides.count("outer") >= 3 and sides.count("inner") >= 3
    paper = plan_sessions(cfg.model_copy(update={"offline_probe_sessions": 0}), rig)
    assert paper == [p for p in plans if p not in probes]
    # the probes come after the placements and the unseen sets: only the free sweeps, after them, move on the device clock
    kept = len(paper) - cfg.offline_free_sessions
    assert plans[:kept] == paper[:kept]


def _truth_events(plan: SessionPlan, cfg: SimConfig, rig: Rig) -> tuple[int, float, float]:
    """Contact events, contact seconds and free seconds of ``plan`` by the
    simulator's ground truth at the FBG samples (no rendering), cut as evaluate cuts them."""
    t_s, _ = sample_times(plan, cfg, np.random.default_rng(0))
    contact = solve_plan(plan, cfg, rig, t_s).penetration_m > 0
    t_ns = np.round(t_s * 1e9).astype(np.int64)
    events = contact_events(contact.astype(np.int8), t_ns, EventsConfig())
    return len(events), contact.sum() / cfg.fbg.rate_hz, (~contact).sum() / cfg.fbg.rate_hz


def test_the_default_unseen_set_resolves_the_gates() -> None:
    """At least 30 contact events of every kind, 150 in all, and 20 minutes of
    free motion, at places away from the offline ones (issue 12)."""
    cfg = load_params(ROOT / "params.yaml").sim
    rig = build_rig(cfg)
    unseen = [p for p in plan_sessions(cfg, rig) if p.role == "unseen"]
    per_kind = pd.DataFrame(
        [(p.material, *_truth_events(p, cfg, rig)) for p in unseen], columns=["material", "events", "contact_s", "free_s"]
    ).groupby("material").sum()
    assert sorted(per_kind.index) == ["abs", "foam", "gelatin", "hand"]
    assert (per_kind["events"] >= 30).all(), per_kind
    assert per_kind["events"].sum() >= 150
    assert per_kind["free_s"].sum() >= 20 * 60
    assert len({p.seed for p in unseen}) == len(unseen) and len({p.placement_id for p in unseen}) == len(unseen)


def test_the_free_sweeps_cover_every_contact_bend_on_both_sides_and_move_nothing_else() -> None:
    """The free session (no obstacle, no touch) bends to within 5 degrees of every
    bend at which an offline or unseen contact is planned, on both sides; it comes
    last, so the paper's protocol (experiment=paper) keeps every other session."""
    cfg = load_params(ROOT / "params.yaml").sim
    rig = build_rig(cfg)
    plans = plan_sessions(cfg, rig)
    frees = [p for p in plans if p.placement_id.startswith("free")]
    # two, so that holding one out of grouped CV leaves free motion at every bend to learn from
    assert [p.placement_id for p in frees] == ["free0", "free1"] and len(frees) == cfg.offline_free_sessions
    for free in frees:
        assert (free.role, free.material, free.obstacle, free.touches) == ("offline", cfg.offline_material, None, ())
        assert free.duration_s == cfg.offline_free_duration_s
    swept = []
    for free in frees:
        t_s = np.arange(round(free.duration_s * cfg.fbg.rate_hz)) / cfg.fbg.rate_hz
        swept.append(np.rad2deg(command_profile(free.strokes, t_s)))
    # each session on its own reaches both extremes; together they fill every bin
    for one in swept:
        assert one.min() < -60 and one.max() > 60
    swept_deg = np.concatenate(swept)
    # the planned contact bends: every hit's target (past the bend of first contact) and every touched hold
    bends = np.rad2deg(np.concatenate([
        [s.target_rad for p in plans for s in p.strokes if s.kind == "hit"],
        [b for p in plans for _, b in touches_with_bends(p)],
    ]))
    assert bends.min() < -60 and bends.max() > 60  # contacts on both sides
    assert swept_deg.min() <= bends.min() + 5 and swept_deg.max() >= bends.max() - 5
    # every 5 degree bin between the extremes holds free motion
    counts, _ = np.histogram(swept_deg, bins=np.arange(5 * np.floor(bends.min() / 5), bends.max() + 5, 5.0))
    assert (counts > 0).all()
    paper = params_from_dict(compose(["experiment=paper"], ROOT / "conf")).sim
    assert paper.offline_free_sessions == 0 and paper.offline_probe_sessions == 0
    without = plan_sessions(cfg.model_copy(update={"offline_free_sessions": 0}), rig)
    assert plans[: len(without)] == without


def test_session_tables_and_metadata(cfg: SimConfig, rig: Rig) -> None:
    plan = plan_sessions(cfg, rig)[0]
    session, stats = simulate_session(plan, cfg, rig)
    meta = session.meta
    assert (meta.role, meta.material, meta.placement_id, meta.seed) == ("offline", "abs", "p0", plan.seed)
    assert meta.channel_names == [f"f{f}_n{n}" for f in range(3) for n in range(3)]
    assert list(session.fbg.columns) == ["t_ns", *meta.channel_names]
    assert len(session.fbg) == 300 and (np.diff(session.fbg.t_ns) == 10_000_000).all()
    assert session.fbg.t_ns.dtype == np.int64
    wl = session.fbg[meta.channel_names].to_numpy()
    assert np.nanmin(wl) > 1500 and np.nanmax(wl) < 1600
    assert list(session.motors.columns) == ["t_ns", "position_left_m", "position_right_m", "tension_left_n", "tension_right_n"]
    gt = session.ground_truth
    assert gt is not None and list(gt.columns) == ["t_ns", "contact", "contact_s_m", "force_n", "penetration_m"]
    assert (gt.t_ns.to_numpy() == session.fbg.t_ns.to_numpy()).all()
    assert gt.contact.dtype == np.int8
    assert gt.contact_s_m.isna().to_numpy().tolist() == (gt.contact == 0).to_list()
    assert abs(len(session.frames) - 90) <= 2
    assert stats.n_fbg == 300 and 300 + stats.n_frames <= stats.solves <= 300 + 90  # an FBG sample or a camera exposure each
    json.dumps(meta.to_dict())  # the metadata is JSON, as both writers need


def _tiny_params(tmp: Path) -> None:
    params = yaml.safe_load((ROOT / "params.yaml").read_text())
    params["sim"] |= {
        "placements": 1,
        "offline_duration_s": 2.0,
        "unseen": [{"material": "foam", "count": 1, "duration_s": 2.0}],
        "offline_free_duration_s": 2.0,
        "offline_probe_sessions": 1,
        "offline_free_sessions": 1,
        "workers": 1,
    }
    (tmp / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))


def test_generate_writes_mcap_sessions_that_read_back(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    from contactguard.recordings import mcap_io

    cfg = tiny_config(offline_duration_s=2.0, unseen=[])
    out = tmp_path / "sim"
    out.mkdir()
    with caplog.at_level("INFO", logger="contactguard.rig"):
        summary = generate(cfg, out, "mcap")
    assert summary["offline_samples"] == 200 and summary["unseen_samples"] == 0
    # the simulator says what it is doing: a line to start, then one per session written
    progress = [r.getMessage() for r in caplog.records if r.name == "contactguard.rig"]
    assert progress[0].startswith(f"simulate: {len(summary['sessions'])} sessions")
    assert progress[1:] == [line for line in progress[1:] if line.startswith("simulate: 1/1 sessions (")]
    assert len(progress) == 1 + len(summary["sessions"])
    assert summary["solves_per_s"] > 0 and summary["bytes"] > 0
    (path,) = sorted(out.glob("*.mcap"))
    session, _ = mcap_io.read_session(path)
    original, _ = simulate_session(plan_sessions(cfg, build_rig(cfg))[0], cfg, build_rig(cfg))
    assert session.meta.extra["camera_clock"] == original.meta.extra["camera_clock"]
    assert np.allclose(session.fbg[session.meta.channel_names].to_numpy(),
                       original.fbg[original.meta.channel_names].to_numpy(), equal_nan=True)
    assert len(session.frames) == len(original.frames)


@pytest.mark.slow
def test_simulate_stage_writes_data_report_and_mlflow_run(in_tmp_project: Path) -> None:
    from contactguard.stages import simulate

    _tiny_params(in_tmp_project)
    simulate.main()
    files = sorted(p.name for p in (in_tmp_project / "data/raw/sim").iterdir())
    assert files == ["sim-offline-abs-free0.mcap", "sim-offline-abs-p0.mcap", "sim-offline-abs-probe0.mcap", "sim-unseen-foam-0.mcap"]
    report = json.loads((in_tmp_project / "reports/simulate.json").read_text())
    assert report["offline_samples"] == 600 and report["unseen_samples"] == 200
    assert "foam" in report["unseen"] and "wall_s" not in report and "solve_s" not in report["sessions"][0]
    timings = json.loads((in_tmp_project / "reports/timings/simulate.json").read_text())
    assert timings["wall_s"] > 0 and timings["sessions"][0]["solve_s"] >= 0

    import mlflow

    runs = mlflow.search_runs(experiment_names=["contactguard"])
    assert len(runs) == 1 and runs["params.sim.placements"].iloc[0] == "1"
    assert runs["metrics.offline_samples"].iloc[0] == 600


def test_simulate_command_writes_csv_folders(tmp_path: Path) -> None:
    from typer.testing import CliRunner

    from contactguard.cli import app

    _tiny_params(tmp_path)
    out = tmp_path / "csv"
    result = CliRunner().invoke(
        app, ["simulate", "--format", "csv", "--out", str(out), "--params", str(tmp_path / "params.yaml")]
    )
    assert result.exit_code == 0, result.output
    assert sorted(p.name for p in out.iterdir()) == [
        "sim-offline-abs-free0", "sim-offline-abs-p0", "sim-offline-abs-probe0", "sim-unseen-foam-0"
    ]
    probe = json.loads((out / "sim-offline-abs-probe0" / "meta.json").read_text())
    assert (probe["role"], probe["material"], probe["placement_id"]) == ("offline", "abs", "probe0")
    free = json.loads((out / "sim-offline-abs-free0" / "meta.json").read_text())
    assert (free["role"], free["placement_id"], free["extra"]["obstacle"]) == ("offline", "free0", None)
    assert free["extra"]["cables"] == {"lever_arm_mm": 2.5}  # what turns its strokes into the bend (coverage)
    meta = json.loads((out / "sim-unseen-foam-0" / "meta.json").read_text())
    assert (meta["role"], meta["material"], meta["placement_id"]) == ("unseen", "foam", "u-foam-0")
    fbg = pd.read_csv(out / "sim-offline-abs-p0" / "fbg.csv")
    assert len(fbg) == 200 and (out / "sim-offline-abs-p0" / "camera" / "frames.csv").is_file()


def test_simulate_command_refuses_an_unknown_format(tmp_path: Path) -> None:
    from typer.testing import CliRunner

    from contactguard.cli import app

    result = CliRunner().invoke(app, ["simulate", "--format", "hdf5", "--out", str(tmp_path / "x")])
    assert result.exit_code != 0
    assert "--format 'hdf5'" in str(result.exception or result.output)
