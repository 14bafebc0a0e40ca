"""The paper's search: its choice rule, its two stages, and the Dask backend
giving the local backend's scores."""

from __future__ import annotations

import numpy as np
import pytest

from contactguard.learners.base import Knobs
from contactguard.tuning.backends import executor
from contactguard.tuning.cv import make_folds
from contactguard.tuning.search import ConfigResult, CvScores, LocalExecutor, choose, two_stage_search

from support.params import stage_params


def _result(mean: float, std: float, fit: float = 1.0, lr: float = 0.1) -> ConfigResult:
    folds = [mean - std, mean + std]
    scores = {kind: CvScores(folds, [0.1, 0.1], ["a", "b"]) for kind in ("kfold", "grouped")}
    return ConfigResult(2, Knobs(learning_rate=lr), scores, [fit, fit])


def test_choice_is_highest_mean_then_lowest_std() -> None:
    a, b, c = _result(0.97, 0.01, lr=0.2), _result(0.98, 0.05, lr=0.6), _result(0.98, 0.001, lr=1.0)
    assert choose([a, b, c], "grouped") is c
    assert choose([a, b], "kfold") is b
    # equal scores: the first in the grid, whatever the fit times (a rerun chooses the same)
    d, e = _result(0.98, 0.001, fit=9.0, lr=0.3), _result(0.98, 0.001, fit=0.5, lr=0.4)
    assert choose([d, e], "grouped") is d


def test_choice_follows_select_by() -> None:
    a, b = _result(0.9, 0.0, lr=0.2), _result(0.8, 0.0, lr=0.6)
    a.scores["kfold"] = CvScores([0.99, 0.99], [0.1, 0.1], ["x", "y"])
    b.scores["kfold"] = CvScores([0.999, 0.999], [0.1, 0.1], ["x", "y"])
    assert choose([a, b], "grouped") is a
    assert choose([a, b], "kfold") is b


def test_two_stages_score_every_configuration_with_both_cvs(offline) -> None:
    p = stage_params()
    folds = make_folds(offline.groups, p.cv, p.seed)
    r = two_stage_search("lightgbm", folds, LocalExecutor(offline.X, offline.y, folds), p.tune.stage1, p.tune.stage2, "grouped", p.seed, 1)
    assert len(r.stage1) == 2 and len(r.stage2) == 4
    best1 = choose(r.stage1, "grouped")
    assert {(c.knobs.n_estimators, c.knobs.max_depth) for c in r.stage2} == {(best1.knobs.n_estimators, best1.knobs.max_depth)}
    assert r.chosen in r.stage2
    for c in r.stage1 + r.stage2:
        assert len(c.scores["kfold"].folds) == 4 and len(c.scores["grouped"].folds) == 4
        assert len(c.fit_times_s) == 8 and c.fit_time_s > 0
    assert r.chosen.scores["grouped"].mean == max(c.scores["grouped"].mean for c in r.stage2)


def test_dask_backend_gives_the_local_scores(offline) -> None:
    pytest.importorskip("distributed")
    p = stage_params(backend="dask", dask_workers=2)
    folds = make_folds(offline.groups, p.cv, p.seed)
    args = (p.tune.stage1, p.tune.stage2, "grouped", p.seed, 1)
    local = two_stage_search("xgboost", folds, LocalExecutor(offline.X, offline.y, folds), *args)
    with executor(p.tune, offline.X, offline.y, folds) as ex:
        assert type(ex).__name__ == "DaskExecutor"
        remote = two_stage_search("xgboost", folds, ex, *args)
    assert remote.chosen.knobs == local.chosen.knobs
    for a, b in zip(local.stage1 + local.stage2, remote.stage1 + remote.stage2, strict=True):
        assert a.knobs == b.knobs
        for kind in ("kfold", "grouped"):
            np.testing.assert_array_equal(a.scores[kind].folds, b.scores[kind].folds)
            np.testing.assert_array_equal(a.scores[kind].log_loss, b.scores[kind].log_loss)


def test_a_search_says_how_it_is_getting_on(offline, caplog: pytest.LogCaptureFixture) -> None:
    # given the test grid, when one library is searched
    p = stage_params()
    folds = make_folds(offline.groups, p.cv, p.seed)
    with caplog.at_level("INFO", logger="contactguard.tuning"):
        r = two_stage_search("xgboost", folds, LocalExecutor(offline.X, offline.y, folds), p.tune.stage1, p.tune.stage2, "grouped", p.seed, 1)
    # then each stage announces its fits and reports its best
    lines = [rec.getMessage() for rec in caplog.records if rec.name == "contactguard.tuning"]
    assert len(lines) == 4 and all(line.startswith("tune xgboost: stage ") for line in lines)
    assert f"{len(r.stage1)} configuration(s) x 8 folds = {8 * len(r.stage1)} fits" in lines[0]
    assert f"best {r.chosen.knobs.label()}, grouped" in lines[3]


def test_the_dask_backend_without_dask_installed_is_one_line_naming_the_extra(offline, monkeypatch: pytest.MonkeyPatch) -> None:
    import sys

    from contactguard.errors import ConfigError

    # given no distributed package (the optional 'dask' extra)
    monkeypatch.setitem(sys.modules, "distributed", None)
    p = stage_params(backend="dask", dask_workers=2)
    folds = make_folds(offline.groups, p.cv, p.seed)
    # when the dask backend is asked for, then the error names the extra and the alternative
    with pytest.raises(ConfigError, match=r"pip install 'contactguard\[dask\]'.*tune.backend=local"):
        with executor(p.tune, offline.X, offline.y, folds):
            pass
