"""Parallel trials: joblib processes locally, or a Dask cluster for large sweeps.

The same code runs either way: with ``scheduler=None`` the work goes to joblib's process pool
(``n_jobs`` workers, ``-1`` = all cores); with ``scheduler="tcp://host:8786"`` (a running
``distributed`` scheduler) joblib's Dask backend sends every task to that cluster. A progress
bar (tqdm) counts finished tasks.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator, Sequence
from typing import Any

from joblib import Parallel, delayed, parallel_config
from tqdm.auto import tqdm

#: Seconds to wait for a Dask scheduler to answer before giving up.
SCHEDULER_TIMEOUT = 10


@contextlib.contextmanager
def _backend(scheduler: str | None) -> Iterator[None]:
    if scheduler is None:
        yield
        return
    try:
        from distributed import Client
    except ImportError as exc:  # pragma: no cover - depends on the installation
        raise ValueError("--scheduler needs Dask: pip install 'alpromp[dask]'") from exc
    try:
        client = Client(scheduler, timeout=SCHEDULER_TIMEOUT)
    except (OSError, TimeoutError, ValueError, TypeError) as exc:
        raise ValueError(
            f"cannot reach the Dask scheduler at {scheduler!r} within {SCHEDULER_TIMEOUT} s ({exc}); "
            "give the address a running scheduler prints, e.g. tcp://host:8786"
        ) from None
    with client, parallel_config(backend="dask", wait_for_workers_timeout=60):
        yield


def parallel_map(
    fn: Callable[[Any], Any],
    items: Sequence[Any],
    n_jobs: int = -1,
    scheduler: str | None = None,
    desc: str = "",
    progress: bool = True,
) -> list[Any]:
    """``[fn(x) for x in items]`` in parallel, in order, with a progress bar."""
    items = list(items)
    if not items:
        return []
    with _backend(scheduler):
        if scheduler is None and n_jobs == 1:
            results = (fn(x) for x in items)
        else:
            results = Parallel(n_jobs=n_jobs, return_as="generator")(delayed(fn)(x) for x in items)
        return list(
            tqdm(results, total=len(items), desc=desc, disable=not progress, leave=False, mininterval=1.0)
        )
