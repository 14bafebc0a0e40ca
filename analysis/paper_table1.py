"""The paper's Table 1 grid for one library on an existing pipeline's data,
with the tune stage's own functions, without re-running the pipeline.

The paper's protocol (conf/experiment/paper.yaml): its 9 raw wavelengths (from
data/interim/fbg.parquet at the labelled samples' times), the five oval
placements (the stylus sessions, placement_id probe*, left out), every row,
k-fold k=4 choosing, stage 1 n_estimators {100,250,500} x max_depth {3,5,7}
at lr 0.1, stage 2 the paper's learning rate x max features x sub-sample.
The learning curves are skipped (they are not in Table 1). Writes
OUT_DIR/<library>.json (the tune report) and OUT_DIR/<library>.md (its tables,
with Table 1 beside the paper's, ``tuning.paper_table1``) and prints the comparison.

Usage (after ``dvc repro``; sklearn's GBM takes tens of minutes, LightGBM minutes):
    python analysis/paper_table1.py [DATA_DIR] [--library lightgbm] [--out-dir reports/analysis/paper_table1]
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
from pathlib import Path

import pandas as pd

from contactguard.config import compose, params_from_dict
from contactguard.io import write_json_atomically, write_text_atomically
from contactguard.tuning import paper_table1
from contactguard.tuning.report import library_markdown
from contactguard.tuning.data import from_frame


def paper_frame(data_dir: Path) -> tuple[pd.DataFrame, dict]:
    """The offline samples of the five placements with the raw wavelengths as features."""
    offline = pd.read_parquet(data_dir / "processed" / "offline.parquet")
    meta = json.loads((data_dir / "processed" / "dataset.json").read_text())
    channels = list(meta["channel_names"])
    fbg = pd.read_parquet(data_dir / "interim" / "fbg.parquet", columns=["session_id", "t_ns", *channels])
    keep = ["session_id", "placement_id", "material", "role", "t_ns", "label", "gt_contact"]
    table = offline[keep].merge(fbg, on=["session_id", "t_ns"], how="left", validate="one_to_one")
    table = table[~table["placement_id"].str.startswith("probe")].reset_index(drop=True)
    return table, {**meta, "feature_columns": channels}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("data_dir", nargs="?", type=Path, default=Path("data"))
    ap.add_argument("--library", default="lightgbm")
    ap.add_argument("--out-dir", type=Path, default=Path("reports/analysis/paper_table1"))
    args = ap.parse_args(argv)
    data_dir = args.data_dir.resolve()
    params = params_from_dict(compose(["experiment=paper"]), "experiment=paper")
    params = params.model_copy(update={"tune": params.tune.model_copy(update={"curves": params.tune.curves.model_copy(update={"enabled": False})})})
    table, spec = paper_frame(data_dir)
    data = from_frame(table, spec, str(data_dir / "processed" / "offline.parquet"))

    from contactguard.stages import tune

    out_dir = args.out_dir.resolve()
    here = Path.cwd()
    with tempfile.TemporaryDirectory(prefix="paper-table1-") as tmp:
        os.chdir(tmp)  # the stage writes its reports/tune/ under the current directory; only ours are kept
        try:
            out = tune.run(params, args.library, data, log_mlflow=False)
        finally:
            os.chdir(here)
    write_json_atomically(out, out_dir / f"{args.library}.json")
    write_text_atomically(library_markdown(out) + "\n", out_dir / f"{args.library}.md")
    comparison = paper_table1.compare(out)
    if comparison is None:
        raise SystemExit("the tuned grid lacks the paper's Table 1 cells; check conf/experiment/paper.yaml")
    print(f"{args.library}: {len(table)} rows, placements {sorted(table['placement_id'].unique())}, chosen {out['chosen']['params']}")
    print(paper_table1.comparison_markdown(comparison))
    print(f"wrote {out_dir / args.library}.json and .md")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
