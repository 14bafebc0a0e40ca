"""The train stage: models/<library>/ as the contract lays it out, an ONNX
model that gives the native probabilities, thresholds from out-of-fold
probabilities, and a stage that fails (naming the library, leaving nothing
half-written) when the ONNX export is not faithful."""

from __future__ import annotations

import hashlib
import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from contactguard import paths, training
from contactguard.errors import ModelError
from contactguard.learners.onnx_export import onnx_proba

from support.params import stage_params

CONTRACT_KEYS = {
    "library", "feature_columns", "channel_names", "features", "params", "data_hash", "fit_time_s",
    "native_file", "onnx_file", "onnx_sha256", "thresholds", "cv",
}


def _tuned(library: str, offline) -> object:
    p = stage_params(curves={"enabled": False, "learning_rates": [1.0], "subsamples": [1.0]})
    training.tune(p, library, offline, log_mlflow=False)
    return p


def test_model_folder_follows_the_contract(project: Path, offline) -> None:
    import onnx

    p = _tuned("sklearn_hist", offline)
    meta = training.train(p, "sklearn_hist", offline, log_mlflow=False)
    d = paths.model_dir("sklearn_hist")
    on_disk = json.loads((d / "metadata.json").read_text())
    timings = meta.pop("target_times_s")
    assert CONTRACT_KEYS <= on_disk.keys() and on_disk == json.loads(json.dumps(meta)) | {"fit_time_s": None}
    # this run's timings are returned (and logged), not written into the folder
    assert meta["fit_time_s"] > 0 and timings["location"]["fit_time_s"] > 0 and "target_times_s" not in on_disk
    assert on_disk["feature_columns"] == offline.feature_columns
    assert on_disk["data_hash"] == "synthetic" and on_disk["native_file"] == "model.skops"
    assert hashlib.sha256((d / "model.onnx").read_bytes()).hexdigest() == on_disk["onnx_sha256"]
    th = on_disk["thresholds"]
    assert 0.05 <= th["off"] <= th["on"] <= 0.9 and th["min_hold_s"] >= 0
    # the runner's plausibility range travels from dataset.json into the model
    assert on_disk["wavelength_range_nm"] == offline.spec["wavelength_range_nm"] and len(on_disk["wavelength_range_nm"]["min"]) == 9
    report = json.loads(paths.tune_report("sklearn_hist").read_text())
    assert on_disk["params"] == report["chosen"]["params"]
    assert on_disk["cv"]["score"] == report["chosen"]["grouped"]["mean"]

    model = training.load_native(d)
    onx = onnx.load(str(d / "model.onnx"))
    np.testing.assert_allclose(onnx_proba(onx, offline.X), model.predict_proba(offline.X), atol=1e-5)


@pytest.mark.parametrize("library", ["sklearn_hist", "sklearn_gbm", "xgboost", "lightgbm"])
def test_retraining_the_same_data_writes_the_same_folder(project: Path, offline, library: str) -> None:
    """No timing, timestamp or object id in the model folder: a rerun of train leaves dvc.lock as it was."""
    p = _tuned(library, offline)
    d = paths.model_dir(library)
    training.train(p, library, offline, log_mlflow=False)
    first = {f.name: f.read_bytes() for f in sorted(d.iterdir())}
    training.train(p, library, offline, log_mlflow=False)
    assert {f.name: f.read_bytes() for f in sorted(d.iterdir())} == first


def test_train_measures_the_gates_figures_out_of_fold(project: Path, offline) -> None:
    """Every offline sample predicted by a model that did not see its
    placement, then the hysteresis and the event matching evaluate uses."""
    p = _tuned("lightgbm", offline)
    oof = training.train(p, "lightgbm", offline, log_mlflow=False)["cv"]["out_of_fold"]
    from contactguard.evaluation.metrics import contact_events

    assert oof["n_samples"] == len(offline.y)
    def contacts(reference: np.ndarray) -> int:
        return sum(
            len(contact_events(reference[offline.sessions == s], offline.t_ns[offline.sessions == s], p.evaluate.events))
            for s in set(offline.sessions)
        )

    # event figures against the offline ground truth, the vision labels' beside them
    assert offline.gt_contact is not None and oof["events_vs_ground_truth"] == 1
    assert contacts(offline.gt_contact) >= 1 and oof["n_events"] == contacts(offline.gt_contact)
    assert oof["n_events_vision"] == contacts(offline.y) and 0.0 <= oof["missed_share"] <= 1.0
    assert oof["false_alarms_per_min"] >= 0.0 and 0.0 <= oof["balanced_accuracy"] <= 1.0
    # each headline figure with its 95 % interval, and per kind of offline session (here: each placement)
    for key in ("missed_share", "false_alarms_per_min", "balanced_accuracy"):
        lo, hi = oof[f"{key}_ci95"]
        assert lo <= oof[key] <= hi, key
    assert set(oof["by_kind"]) == set(offline.groups)
    # subsampled rows hold no whole session: no event figures
    sub = replace(p, model=p.model.model_copy(update={"oof_max_rows": 500}))
    assert training.train(sub, "lightgbm", offline, log_mlflow=False)["cv"]["out_of_fold"] is None


def test_unfaithful_onnx_fails_the_stage_naming_the_library(project: Path, offline, monkeypatch: pytest.MonkeyPatch) -> None:
    p = _tuned("lightgbm", offline)

    def off_by_a_bit(model, X):
        return onnx_proba(model, X) + 1e-4

    monkeypatch.setattr(training.fit, "onnx_proba", off_by_a_bit)
    with pytest.raises(ModelError, match="lightgbm: ONNX probabilities differ"):
        training.train(p, "lightgbm", offline, log_mlflow=False)
    assert not paths.model_dir("lightgbm").exists()


def test_train_needs_its_tune_report(project: Path, offline) -> None:
    with pytest.raises(ModelError, match=r"reports/tune/xgboost.json: not found; run 'contactguard stage tune --library xgboost'"):
        training.train(stage_params(), "xgboost", offline, log_mlflow=False)


def test_train_logs_the_native_model_and_metadata_to_mlflow(project: Path, offline) -> None:
    import mlflow

    p = _tuned("xgboost", offline)
    meta = training.train(p, "xgboost", offline, log_mlflow=True)
    client = mlflow.tracking.MlflowClient()
    exp = mlflow.get_experiment_by_name(p.mlflow.experiment)
    (run,) = [r for r in client.search_runs([exp.experiment_id]) if r.info.run_name == "train-xgboost"]
    assert run.data.metrics["onnx_max_abs_diff"] <= 1e-5
    assert run.data.tags["onnx_sha256"] == meta["onnx_sha256"]
    # which configuration each regressor kept, comparable across runs in the MLflow UI
    assert meta["targets"] and all(run.data.tags[f"{n}.chosen"] == t["cv"]["chosen_label"] for n, t in meta["targets"].items())
    files = {a.path for a in client.list_artifacts(run.info.run_id, "model_dir")}
    assert files == {"model_dir/metadata.json", "model_dir/model.ubj", "model_dir/model.onnx"}
    logged_models = {m.name: m for m in mlflow.search_logged_models(experiment_ids=[exp.experiment_id], output_format="list")}
    assert set(logged_models) == {"model", "collision-xgboost"}  # native, and the ONNX one the registry takes
    logged = logged_models["model"]
    pyfunc = mlflow.pyfunc.load_model(f"models:/{logged.model_id}")
    assert pyfunc.metadata.signature is not None
    np.testing.assert_allclose(np.asarray(pyfunc.predict(offline.X[:20])).ravel(), training.load_native(paths.model_dir("xgboost")).predict_proba(offline.X[:20]), atol=1e-6)


def test_the_registered_version_links_to_the_training_run(project: Path, offline) -> None:
    """The evaluate stage registers the ONNX model the train run logged: the
    version's source run is the training run (the MLflow UI lists the version
    under that run's "Registered models"), not the evaluate run."""
    import mlflow

    from contactguard import artifact
    from contactguard.tracking import registry
    from contactguard.tracking.runs import stage_run

    p = _tuned("xgboost", offline)
    training.train(p, "xgboost", offline, log_mlflow=True)
    client = registry.connect(mlflow.get_tracking_uri())
    exp = mlflow.get_experiment_by_name(p.mlflow.experiment)
    (train_run,) = [r for r in client.search_runs([exp.experiment_id]) if r.info.run_name == "train-xgboost"]
    model = artifact.load(paths.model_dir("xgboost"))
    with stage_run(p.mlflow, "evaluate"):
        reg = registry.register_trained(client, "cg-test", model, offline.X[:5], {}, experiment_ids=[exp.experiment_id])
    mv = client.get_model_version("cg-test", reg.version)
    assert mv.run_id == reg.run_id == train_run.info.run_id
    assert f"registered from run {train_run.info.run_id} (its training run)" in mv.description
    assert [str(v.version) for v in client.search_model_versions(f"run_id = '{train_run.info.run_id}'")] == [reg.version]
    # and it loads as the runner loads it, sha256-checked
    assert artifact.load(f"models:/cg-test/{reg.version}").onnx_bytes == model.onnx_bytes


def test_location_and_force_regressors_travel_inside_the_classifiers_onnx(project: Path, offline) -> None:
    """One model.onnx (one sha256, one registered version) computes the collision
    probability, the contact location (mm) and the force (N); each regressor
    was chosen by grouped CV on contact samples and matches its native model."""
    from contactguard.artifact import load
    from contactguard.learners.regressor import onnx_values

    p = _tuned("lightgbm", offline)
    meta = training.train(p, "lightgbm", offline, log_mlflow=False)
    assert set(meta["targets"]) == {"location", "force"}
    loc = meta["targets"]["location"]
    assert loc["label"] == "label_s_mm" and loc["unit"] == "mm" and loc["onnx_max_abs_diff"] <= loc["onnx_parity_atol"]
    assert len(loc["cv"]["grid"]) == len(p.model.regression.n_estimators) * len(p.model.regression.max_depth) * len(p.model.regression.learning_rate)
    art = load(paths.model_dir("lightgbm"))
    contact = (offline.y == 1) & np.isfinite(offline.targets["label_s_mm"])
    s_mm = onnx_values(art.onnx_bytes, offline.X[contact], "location")
    # the synthetic contacts sit at 12 or 22 mm: the model tells them apart
    assert np.median(np.abs(s_mm - offline.targets["label_s_mm"][contact])) < 2.0
    # the force is fitted as its square root by default: never negative, and the
    # graph squares the trees' clipped sum as the native model does
    force = meta["targets"]["force"]
    assert (loc["transform"], force["transform"]) == ("none", "sqrt") and force["onnx_max_abs_diff"] <= force["onnx_parity_atol"]
    f_n = onnx_values(art.onnx_bytes, offline.X_targets, "force")
    assert (f_n >= 0).all()
    # and the classifier in the same graph is the one the metadata describes
    np.testing.assert_allclose(art.probabilities(pd.DataFrame(offline.X, columns=offline.feature_columns)),
                               training.load_native(paths.model_dir("lightgbm")).predict_proba(offline.X), atol=1e-5)


def test_without_a_force_label_no_force_model_and_nothing_fails(project: Path, offline) -> None:
    import onnx

    spec = {**offline.spec, "force_label": None}
    data = replace(offline, spec=spec)
    p = _tuned("sklearn_hist", data)
    meta = training.train(p, "sklearn_hist", data, log_mlflow=False)
    assert set(meta["targets"]) == {"location"}
    outputs = [o.name for o in onnx.load(str(paths.model_dir("sklearn_hist") / "model.onnx")).graph.output]
    assert outputs == ["label", "probabilities", "location"]


_EXPORT_SHA = """
import hashlib, numpy as np
from contactguard.learners import get_learner
from contactguard.learners.base import Knobs
from contactguard.learners.regressor import Regressor, merge_outputs
rng = np.random.default_rng(0)
X = rng.normal(size=(400, 5)); y = (X[:, 0] + 0.3 * X[:, 1] > 0).astype(int)
knobs = Knobs(n_estimators=10, max_depth=3, learning_rate=0.3)
clf = get_learner("{lib}")(knobs, seed=1).fit(X, y).to_onnx()
reg = Regressor("{lib}", knobs, seed=1).fit(X, X[:, 2]).to_onnx("location")
merged = merge_outputs(clf, {{"location": reg}})
# the opsets in one canonical order (converters list them in a set's order)
for m in (clf, merged):
    assert [o.domain for o in m.opset_import] == sorted(o.domain for o in m.opset_import), m.opset_import
print(hashlib.sha256(clf.SerializeToString()).hexdigest(), hashlib.sha256(merged.SerializeToString()).hexdigest())
"""


@pytest.mark.parametrize("library", ["lightgbm", "xgboost"])
def test_the_onnx_export_hashes_the_same_in_every_process(library: str) -> None:
    """A clone's rerun trains in a new process, whose string hash seed differs:
    the exported model (the classifier, and merged with a regressor) must be the
    same bytes, or dvc.lock and the registry see a new model each run."""
    import os
    import subprocess
    import sys

    shas = set()
    for seed in ("1", "2", "3"):
        env = {**os.environ, "PYTHONHASHSEED": seed}
        out = subprocess.run([sys.executable, "-c", _EXPORT_SHA.format(lib=library)], env=env, capture_output=True, text=True, check=True)
        shas.add(out.stdout.strip())
    assert len(shas) == 1, shas
