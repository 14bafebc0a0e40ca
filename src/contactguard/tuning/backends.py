"""Where the fits of a search run: here, or on a Dask cluster.

The Dask executor scatters the feature matrix, the labels and the fold
indices once and submits one task per fit; results come back in task order,
and every fit has the seed it would have here, so the scores are the same as
the local backend's.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator, Sequence
from typing import Any

import numpy as np

from contactguard.errors import ConfigError
from contactguard.tuning.config import TuneConfig
from contactguard.tuning.cv import Folds
from contactguard.tuning.search import Executor, FitTask, FoldScore, LocalExecutor, fit_and_score


def _fit_task(task: FitTask, X: np.ndarray, y: np.ndarray, split: tuple[np.ndarray, np.ndarray]) -> FoldScore:
    tr, te = split
    return fit_and_score(task.library, task.knobs, task.seed, task.n_threads, X, y, tr, te)


class DaskExecutor:
    def __init__(self, client: Any, X: np.ndarray, y: np.ndarray, folds: dict[str, Folds]) -> None:
        self.client = client
        self._X = client.scatter(X, broadcast=True)
        self._y = client.scatter(y, broadcast=True)
        self._splits = {
            kind: [client.scatter(split, broadcast=True) for split in f.splits] for kind, f in folds.items()
        }

    def run(self, tasks: Sequence[FitTask]) -> list[FoldScore]:
        futures = [
            self.client.submit(_fit_task, t, self._X, self._y, self._splits[t.kind][t.fold], pure=False)
            for t in tasks
        ]
        return list(self.client.gather(futures))


def _distributed() -> tuple[Any, Any]:
    """``distributed.Client`` and ``LocalCluster``; the ``dask`` extra is optional."""
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise ConfigError(
            "tune.backend=dask needs Dask's distributed scheduler, which is not installed; "
            "pip install 'contactguard[dask]' (or -e '.[dask]' in a clone), or set tune.backend=local"
        ) from None
    return Client, LocalCluster


@contextlib.contextmanager
def dask_client(cfg: TuneConfig) -> Iterator[Any]:
    """A client of ``cfg.dask_address``, or of a LocalCluster started for the block."""
    Client, LocalCluster = _distributed()

    if cfg.dask_address:
        try:
            client = Client(cfg.dask_address, timeout=30)
        except OSError as err:
            raise ConfigError(f"tune.dask_address: cannot reach a Dask scheduler at {cfg.dask_address!r} ({err})") from None
        with client:
            yield client
        return
    # threads, not processes: the boosting libraries release the GIL, and a
    # thread worker shares the data instead of copying it
    with (
        LocalCluster(
            n_workers=cfg.dask_workers,
            threads_per_worker=1,
            processes=False,
            dashboard_address=None,
        ) as cluster,
        Client(cluster) as client,
    ):
        yield client


@contextlib.contextmanager
def executor(cfg: TuneConfig, X: np.ndarray, y: np.ndarray, folds: dict[str, Folds]) -> Iterator[Executor]:
    if cfg.backend == "local":
        yield LocalExecutor(X, y, folds, cfg.local_workers)
    else:
        with dask_client(cfg) as client:
            yield DaskExecutor(client, X, y, folds)
