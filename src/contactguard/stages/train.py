"""``contactguard stage train --library LIB``: fit the tuned configuration on all
offline data and write ``models/<library>/`` (:func:`contactguard.training.train`)."""

from __future__ import annotations

from contactguard import paths
from contactguard.config import load_params
from contactguard.training import check_library, train
from contactguard.tuning.data import load_offline


def main(library: str) -> None:
    params = load_params()
    check_library(params, library)
    data = load_offline(paths.OFFLINE, paths.DATASET_JSON)
    meta = train(params, library, data)
    th = meta["thresholds"]
    print(
        f"train {library}: {meta['n_train']} rows in {meta['fit_time_s']:.2f} s | thresholds on {th['on']} off {th['off']} | "
        f"ONNX max |diff| {meta['onnx_max_abs_diff']:.2e} | {paths.model_dir(library)}"
    )
