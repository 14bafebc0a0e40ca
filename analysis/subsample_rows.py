"""Sub-sampling's collapse in our Table 1 (not in the paper's) against the rows
the search is tuned on.

The default tune searches on a seeded subset of ``tune.max_rows`` (4000)
offline rows, so ``subsample`` 0.2 fits each tree on about 600 of a fold's
3000 training rows; the paper tuned on all of its 57,000. This scores the
stage-2 cells that collapse in ``reports/tune/sklearn_gbm.md`` (sub-sample
0.2 at learning rates 0.6 and 1) and one that does not (sub-sample 1 at
learning rate 1), at the chosen ``n_estimators``, ``max_depth`` and
``max_features`` of ``reports/tune/<library>.json``, with the tune stage's
shuffled k-fold and seed, on 4000 rows (the tune's own subset, so the first
row repeats the report's cell) and on more, with each fold's accuracy (a
collapse is one fold or two, not all). Offline sessions only.

Usage (after ``dvc repro``; about a minute for sklearn's GBM):
    python analysis/subsample_rows.py [--library sklearn_gbm] [--rows 4000 16000 64000] [--out reports/analysis/subsample_rows.json]
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

from contactguard import paths
from contactguard.config import load_params
from contactguard.io import read_json, write_json_atomically
from contactguard.learners import build
from contactguard.learners.base import Knobs
from contactguard.tuning.cv import kfold
from contactguard.tuning.data import load_offline, sample_rows

CELLS = ((1.0, 0.2), (0.6, 0.2), (1.0, 1.0))  # (learning rate, sub-sample)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--library", default="sklearn_gbm")
    ap.add_argument("--rows", type=int, nargs="+", default=[4000, 16000, 64000])
    ap.add_argument("--out", type=Path, default=paths.REPORTS / "analysis" / "subsample_rows.json")
    args = ap.parse_args(argv)
    params = load_params()
    chosen = read_json(paths.TUNE_REPORTS / f"{args.library}.json")["chosen"]["params"]
    data = load_offline(paths.OFFLINE)
    results: list[dict[str, Any]] = []
    for lr, ss in CELLS:
        knobs = Knobs(chosen["n_estimators"], chosen["max_depth"], lr, chosen["max_features"], ss)
        for n in args.rows:
            rows = sample_rows(len(data.y), n, params.seed)
            X, y = data.X[rows], data.y[rows]
            accs = []
            for tr, te in kfold(len(y), params.cv, params.seed).splits:
                model = build(args.library, knobs, seed=params.seed, n_threads=1).fit(X[tr], y[tr])
                accs.append(float(np.mean((model.predict_proba(X[te]) >= 0.5) == y[te])))
            row = {
                "learning_rate": lr, "subsample": ss, "rows": len(y), "kfold_mean": float(np.mean(accs)),
                "kfold_std": float(np.std(accs)), "kfold_folds": accs,
            }
            results.append(row)
            print(
                f"lr {lr:g}, sub-sample {ss:g}, {len(y)} rows: k-fold {100 * row['kfold_mean']:.1f} % ± {100 * row['kfold_std']:.2f}"
                f" (folds {', '.join(f'{100 * a:.1f}' for a in accs)})",
                flush=True,
            )
    write_json_atomically({"library": args.library, "params": chosen, "k": params.cv.k, "cells": results}, args.out)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
