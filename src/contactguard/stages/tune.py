"""``contactguard stage tune --library LIB``: the paper's search for one library
(:func:`contactguard.training.tune`).

Reads data/processed/offline.parquet and dataset.json; writes
reports/tune/<library>.{json,md} and reports/plots/tune/<library>_learning_curves.{csv,png}.
"""

from __future__ import annotations

from contactguard import paths
from contactguard.config import load_params
from contactguard.training import check_library, tune
from contactguard.tuning.data import load_offline


def main(library: str) -> None:
    params = load_params()
    check_library(params, library)
    data = load_offline(paths.OFFLINE, paths.DATASET_JSON)
    out = tune(params, library, data)
    c = out["chosen"]
    print(
        f"tune {library}: chosen {c['params']} | k-fold {100 * c['kfold']['mean']:.2f} ± {100 * c['kfold']['std']:.2f} % | "
        f"grouped {100 * c['grouped']['mean']:.2f} ± {100 * c['grouped']['std']:.2f} % | {out['wall_time_s']:.1f} s"
    )
