"""The demonstration pool: one verified teacher demonstration per grid context (Sec. IV).

As in the paper, the task region is discretised (x and y every ``grid_step``, ``n_yaw`` yaws)
and the teacher demonstrates every grid context once, so that every selection strategy sees the
*same* demonstrations. The pool is recorded once and cached on disk as HDF5, keyed by
everything that determines it (region, grid, teacher seed, and a hash of the simulator's source
and model files and of this module, see :mod:`alpromp.experiments.cache`).
"""

from __future__ import annotations

import hashlib
import json
import warnings
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from alpromp.context import PlanarContextMap, TaskRegion
from alpromp.experiments.cache import source_digest
from alpromp.experiments.parallel import parallel_map

POOL_FORMAT = 1


@dataclass
class DemoPool:
    """Demonstrations for a grid of contexts.

    Attributes
    ----------
    contexts : ndarray (N, 3)
    feasible : ndarray (N,) of bool
        Whether the teacher managed a verified demonstration.
    times, poses : list of ndarray
        Per context (empty arrays where infeasible).
    families : list of str
        Grasp family per context (``""`` where infeasible).
    reasons : list of str
        Why a context is infeasible (``""`` where feasible).
    """

    contexts: np.ndarray
    feasible: np.ndarray
    times: list[np.ndarray]
    poses: list[np.ndarray]
    families: list[str]
    reasons: list[str]

    def index_of(self, context: np.ndarray) -> int:
        """Index of the pool context equal to ``context`` (yaw modulo 2 pi)."""
        diff = self.contexts - np.asarray(context, dtype=float)
        diff[:, 2] = PlanarContextMap.wrap_yaw(diff[:, 2])
        i = int(np.argmin(np.abs(diff).sum(axis=1)))
        if np.abs(diff[i]).max() > 1e-6:
            raise KeyError(f"context {np.round(context, 4).tolist()} is not in the pool")
        return i

    def save(self, path: str | Path, meta: dict) -> None:
        """Write the pool to HDF5 (one group per demonstration, as in robot-learning datasets)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp")
        with h5py.File(tmp, "w") as f:
            f.attrs["format"] = POOL_FORMAT
            f.attrs["meta"] = json.dumps(meta)
            f.attrs["quat_order"] = "wxyz"
            f["contexts"] = self.contexts
            f["feasible"] = self.feasible
            for i in range(len(self.contexts)):
                g = f.create_group(f"demo_{i:04d}")
                g["time"] = self.times[i]
                g["poses"] = self.poses[i]
                g.attrs["context"] = self.contexts[i]
                g.attrs["grasp_family"] = self.families[i]
                g.attrs["reason"] = self.reasons[i]
        tmp.replace(path)  # atomic: a crash never leaves a half-written cache

    @classmethod
    def load(cls, path: str | Path) -> DemoPool:
        """Read a pool written by :meth:`save`."""
        with h5py.File(path, "r") as f:
            if int(f.attrs.get("format", -1)) != POOL_FORMAT:
                raise ValueError(f"{path}: not a demonstration pool of format {POOL_FORMAT}")
            contexts = f["contexts"][()]
            groups = [f[f"demo_{i:04d}"] for i in range(len(contexts))]
            return cls(
                contexts=contexts,
                feasible=f["feasible"][()].astype(bool),
                times=[g["time"][()] for g in groups],
                poses=[g["poses"][()] for g in groups],
                families=[str(g.attrs["grasp_family"]) for g in groups],
                reasons=[str(g.attrs["reason"]) for g in groups],
            )


def pool_key(region: TaskRegion, grid_step: float, n_yaw: int, seed: int) -> tuple[str, dict]:
    """Cache key and metadata of a pool."""
    meta = {
        "region": region.to_dict(),
        "grid_step": grid_step,
        "n_yaw": n_yaw,
        "teacher_seed": seed,
        "code": source_digest("sim", "experiments/pool.py", "poses.py", "context.py"),
        "format": POOL_FORMAT,
    }
    key = hashlib.sha256(json.dumps(meta, sort_keys=True).encode()).hexdigest()[:16]
    return key, meta


def _demonstrate(args: tuple[int, np.ndarray, int]) -> tuple:
    from alpromp.sim import InfeasibleContextError, Teacher

    index, context, seed = args
    teacher = Teacher(seed=int(np.random.SeedSequence([seed, index]).generate_state(1)[0]))
    try:
        demo = teacher.demonstrate(context)
    except InfeasibleContextError as exc:
        return False, np.zeros(0), np.zeros((0, 7)), "", exc.reason
    return True, demo.times, demo.poses, demo.grasp_family, ""


def build_pool(
    region: TaskRegion,
    grid_step: float = 0.05,
    n_yaw: int = 8,
    seed: int = 0,
    cache_dir: str | Path | None = None,
    n_jobs: int = -1,
    scheduler: str | None = None,
    progress: bool = True,
) -> DemoPool:
    """Record (or load from the cache) one teacher demonstration per grid context."""
    key, meta = pool_key(region, grid_step, n_yaw, seed)
    path = None if cache_dir is None else Path(cache_dir) / f"pool-{key}.h5"
    if path is not None and path.exists():
        try:
            return DemoPool.load(path)
        except (OSError, KeyError, ValueError) as exc:  # a damaged cache: record the pool again
            warnings.warn(f"{path}: unreadable pool cache ({exc}); recording the pool again", stacklevel=2)
    contexts = region.grid(grid_step, n_yaw)
    jobs = [(i, c, seed) for i, c in enumerate(contexts)]
    results = parallel_map(
        _demonstrate,
        jobs,
        n_jobs=n_jobs,
        scheduler=scheduler,
        desc="recording demonstration pool",
        progress=progress,
    )
    feasible, times, poses, families, reasons = (list(x) for x in zip(*results, strict=True))
    pool = DemoPool(contexts, np.array(feasible, dtype=bool), times, poses, families, reasons)
    if path is not None:
        pool.save(path, meta)
    return pool
