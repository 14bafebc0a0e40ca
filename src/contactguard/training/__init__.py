"""Tuning and training a library on the offline data (the tune and train
stages' bodies): the paper's two-stage search with its reports, the out-of-fold
thresholds, the final fit with its ONNX export and parity check, and the model
folder written through :mod:`contactguard.artifact`."""

from contactguard.training.fit import fit_model, load_native, out_of_fold_proba, train
from contactguard.training.params import StageParams, check_library
from contactguard.training.search import read_tune_report, tune

__all__ = [
    "StageParams",
    "check_library",
    "fit_model",
    "load_native",
    "out_of_fold_proba",
    "read_tune_report",
    "train",
    "tune",
]
