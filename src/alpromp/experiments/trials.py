"""One active-learning trial over the demonstration pool, and its evaluation in simulation.

A trial (Sec. V-B) starts a fresh :class:`~alpromp.learner.ActiveLearner` with its own seed,
lets it choose grid contexts, answers each choice from the pool (a demonstration, or an
"infeasible" label where the teacher found no grasp), and records at checkpoints (numbers of
demonstrations): the validation metric (max Greatest Mahalanobis Distance over the grid), the
number of ProMPs, coverage, heatmaps of the utilities, and task success of the library's plans
on test contexts executed in the simulator.
"""

from __future__ import annotations

import functools
import hashlib
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, TypedDict

import numpy as np

from alpromp.configurations import get_configuration
from alpromp.context_types import region_from_dict
from alpromp.experiments.cache import cached_record
from alpromp.experiments.pool import DemoPool
from alpromp.learner import ActiveLearner
from alpromp.planning import PlanCheck
from alpromp.strategies import get_strategy


@dataclass
class TrialConfig:
    """Everything a trial needs besides the pool and the test contexts (JSON-safe via asdict)."""

    region: dict
    grid_step: float = 0.05
    n_yaw: int = 8
    n_demos: int = 25
    n_initial: int = 3
    object_height: float = 0.0
    checkpoints: tuple[int, ...] = (5, 10, 15, 20, 25)
    heatmap_at: tuple[int, ...] = (3, 5, 10, 15, 25)
    configuration: str = "default"
    grasp_params: dict = field(default_factory=dict)
    success_params: dict = field(default_factory=dict)

    @property
    def executor(self) -> dict:
        """Keyword arguments of :func:`alpromp.sim.execute` of the named configuration."""
        return dict(get_configuration(self.configuration).executor)

    def learner(self, strategy: str, seed: int) -> ActiveLearner:
        """A fresh learner of the named configuration (:mod:`alpromp.configurations`)."""
        conf = get_configuration(self.configuration)
        return ActiveLearner(
            region_from_dict(self.region),
            strategy=strategy,
            seed=seed,
            object_height=self.object_height,
            n_initial=self.n_initial,
            candidates="grid",
            grid_step=self.grid_step,
            n_yaw=self.n_yaw,
            library_params=dict(conf.library_params),
            grasp_params=self.grasp_params,
            success_params=self.success_params,
            **conf.learner_params,
        )

    def to_dict(self) -> dict:
        """JSON-safe dictionary."""
        return asdict(self)


@dataclass
class TrialJob:
    """One active-learning trial for :func:`run_trial` (picklable: the pool travels as its path).

    Attributes
    ----------
    strategy : str
        A registered strategy (:mod:`alpromp.strategies`).
    seed : int
        The learner's seed.
    pool : DemoPool or str
        The demonstration pool, or the path of its HDF5 file (read once per worker process).
    config : TrialConfig
    test_contexts : ndarray of shape (n, 3)
        Evaluated once the learner holds ``config.n_demos`` demonstrations.
    curve_contexts : ndarray of shape (m, 3)
        Evaluated at every checkpoint (the learning curves).
    exec_seed : int
        Seed of the test episodes' placement noise (:func:`run_episode`).
    render_first : str or None
        Where to write a PNG of the first test episode's end state.
    record : str or None
        The JSON file that caches the trial's record (:func:`run_trial_cached`).
    """

    strategy: str
    seed: int
    pool: DemoPool | str
    config: TrialConfig
    test_contexts: np.ndarray
    curve_contexts: np.ndarray
    exec_seed: int
    render_first: str | None = None
    record: str | None = None


@dataclass
class FeasibilityJob:
    """The feasible / infeasible scenario for :func:`run_feasibility`: ``n_labels`` proposals of a
    learner seeded ``seed``, answered from ``pool`` or labelled infeasible at the obstacle."""

    seed: int
    pool: DemoPool | str
    config: TrialConfig
    n_labels: int


class TrialRecord(TypedDict):
    """What :func:`run_trial` returns (JSON-safe: it is cached as a JSON file).

    ``selected`` lists every proposal (``context``, ``demonstrated``); ``checkpoints`` the
    learner's status and outcome counts at each checkpoint; ``heatmaps`` maps a number of
    demonstrations (as a string) to grid utilities by strategy name; ``final`` holds the
    validation metric, the number of ProMPs and the test episodes' ``outcomes`` (see
    :func:`evaluate`) at ``config.n_demos`` (None if never reached).
    """

    strategy: str
    seed: int
    selected: list[dict[str, Any]]
    checkpoints: list[dict[str, Any]]
    heatmaps: dict[str, dict[str, list[float]]]
    final: dict[str, Any] | None
    demo_contexts: list[list[float]]
    infeasible_contexts: list[list[float]]


@functools.lru_cache(maxsize=2)
def _load_pool(path: str) -> DemoPool:
    return DemoPool.load(path)


def resolve_pool(pool: DemoPool | str | Path) -> DemoPool:
    """A pool object, loading (once per process) from an HDF5 path if given one.

    Jobs carry the pool's path rather than the pool, so that parallel workers read it from disk
    instead of receiving megabytes of pickled arrays per task.
    """
    return pool if isinstance(pool, DemoPool) else _load_pool(str(pool))


def label_from_pool(learner: ActiveLearner, pool: DemoPool, context: np.ndarray) -> bool:
    """Answer a proposal from the pool; returns whether it was a demonstration."""
    i = pool.index_of(context)
    demo = pool.demos[i]
    if demo is not None:
        learner.add_demonstration(demo.times, demo.poses, pool.contexts[i])
        return True
    learner.add_infeasible(pool.contexts[i])
    return False


def plan_check(configuration: str, world) -> PlanCheck | None:
    """The simulated robot's check of a plan in the named configuration: :func:`alpromp.sim.check_plan`
    in ``world`` with the configuration's executor settings, for ``check`` of
    :meth:`~alpromp.learner.ActiveLearner.plan`; None if the configuration's robot does not
    check its plans (:attr:`~alpromp.configurations.Configuration.checks_plans`)."""
    conf = get_configuration(configuration)
    if not conf.checks_plans:
        return None
    from alpromp.sim import check_plan

    return MemoisedCheck(functools.partial(check_plan, world=world, **conf.executor))


class MemoisedCheck:
    """A plan check that remembers its verdicts: an unchanged ProMP plans the same trajectory at
    the same context again, and the (deterministic) kinematic check need not run twice.

    Parameters
    ----------
    check : callable
        ``check(times, poses, context) -> str | None``.
    """

    def __init__(self, check: PlanCheck) -> None:
        self.check = check
        self.verdicts: dict[str, str | None] = {}

    def __call__(self, times: np.ndarray, poses: np.ndarray, context: np.ndarray) -> str | None:
        key = plan_key(times, poses, context)
        if key not in self.verdicts:
            self.verdicts[key] = self.check(times, poses, context)
        return self.verdicts[key]


def plan_key(times: np.ndarray, poses: np.ndarray, context: np.ndarray) -> str:
    """Digest of a plan at a context (equal plans at equal contexts have equal keys)."""
    arrays = (np.asarray(a, dtype=float) for a in (times, poses, context))
    return hashlib.sha1(b"".join(np.ascontiguousarray(a).tobytes() for a in arrays)).hexdigest()


def run_episode(times, poses, context, seed: int, index: int, world, executor: dict | None = None):
    """Execute one plan in the simulator; episode ``index`` of a test set seeded by ``seed``.

    Every evaluation seeds its episodes this way, so that two methods tested on the same poses
    with the same seed meet the same placement noise (paired comparisons).
    """
    from alpromp.sim import execute

    return execute(times, poses, context, seed=seed * 100_003 + index, world=world, **(executor or {}))


def run_episodes(
    plan: Callable[[np.ndarray], Any], contexts: np.ndarray, seed: int, world, executor: dict | None = None
) -> Iterator[tuple[np.ndarray, Any, Any]]:
    """Plan for each context and execute the plan: the one evaluation loop of the experiments.

    ``plan(context)`` returns anything with ``times`` and ``poses`` (a learner's
    :class:`~alpromp.learner.Plan`, a baseline's :class:`~alpromp.planning.Trajectory`). Yields
    ``(context, plan, outcome)`` per context, the ``i``-th executed as episode ``i`` of the test
    set seeded ``seed`` (:func:`run_episode`).
    """
    for i, ctx in enumerate(np.atleast_2d(contexts)):
        planned = plan(ctx)
        yield ctx, planned, run_episode(planned.times, planned.poses, ctx, seed, i, world, executor)


def evaluate(
    learner: ActiveLearner,
    contexts: np.ndarray,
    seed: int,
    world=None,
    render_first: str | None = None,
    executor: dict | None = None,
    check: PlanCheck | None = None,
) -> list[dict]:
    """Plan with the library for each context, execute in the simulator, and report outcomes.

    With ``render_first``, a PNG of the first episode's end state is written to that path;
    ``executor`` holds keyword arguments of :func:`alpromp.sim.execute`, ``check`` the robot's
    check of a plan (``check`` of :meth:`~alpromp.learner.ActiveLearner.plan`).
    """
    from alpromp.sim import World, render_outcome

    world = world if world is not None else World(seed)
    out = []
    episodes = run_episodes(functools.partial(learner.plan, check=check), contexts, seed, world, executor)
    for i, (ctx, plan, outcome) in enumerate(episodes):
        if render_first and i == 0:
            render_outcome(outcome, render_first)
        out.append(
            {
                "context": [float(v) for v in ctx],
                "status": outcome.status,
                "reason": outcome.reason,
                "promp": plan.promp_index,
                "confidence": plan.confidence,
                "rank": plan.rank,
            }
        )
    return out


def count_outcomes(outcomes: list[dict]) -> dict[str, int]:
    """Counts of ``success``, ``failure`` and ``infeasible``."""
    statuses = [o["status"] for o in outcomes]
    return {s: statuses.count(s) for s in ("success", "failure", "infeasible")}


def run_trial(job: TrialJob) -> TrialRecord:
    """Run one trial (Sec. V-B) and return its record."""
    from alpromp.sim import World

    config = job.config
    pool = resolve_pool(job.pool)
    learner = config.learner(job.strategy, job.seed)
    world = World(job.exec_seed)
    grid = learner.task_region.grid(config.grid_step, config.n_yaw)
    n_max = max(max(config.checkpoints), config.n_demos)
    checkpoints, heatmaps, final = [], {}, None
    selected = []
    while learner.n_demos < n_max:
        ctx = learner.propose()[0]
        demonstrated = label_from_pool(learner, pool, ctx)
        selected.append({"context": [float(v) for v in ctx], "demonstrated": demonstrated})
        n = learner.n_demos
        if not demonstrated:
            continue
        if n in config.heatmap_at:  # the validation metric, and the strategy's own utilities if it has any
            maps = {"greatest_mahalanobis": learner.region_greatest_mahalanobis().tolist()}
            if get_strategy(job.strategy).needs_model and job.strategy not in maps:
                maps[job.strategy] = learner.utilities(grid).tolist()
            heatmaps[str(n)] = maps  # string keys: the record round-trips through JSON
        if n == config.n_demos:
            final = {
                "validation_max_gm": learner.max_greatest_mahalanobis(),
                "n_promps": learner.library_.n_promps,
                "outcomes": evaluate(
                    learner,
                    job.test_contexts,
                    job.exec_seed,
                    world,
                    job.render_first,
                    config.executor,
                    plan_check(config.configuration, world),
                ),
            }
        if n in config.checkpoints:
            curve = np.atleast_2d(job.curve_contexts)
            if (
                final is not None
                and n == config.n_demos
                and np.array_equal(curve, job.test_contexts[: len(curve)])
            ):
                outcomes = final["outcomes"][: len(curve)]  # the same episodes: same contexts, same seeds
            else:
                outcomes = evaluate(
                    learner,
                    curve,
                    job.exec_seed,
                    world,
                    executor=config.executor,
                    check=plan_check(config.configuration, world),
                )
            checkpoints.append({"n_demos": n, **learner.status(), **count_outcomes(outcomes)})
    return {
        "strategy": job.strategy,
        "seed": job.seed,
        "selected": selected,
        "checkpoints": checkpoints,
        "heatmaps": heatmaps,
        "final": final,
        "demo_contexts": [c.tolist() for c in learner.contexts_],
        "infeasible_contexts": [c.tolist() for c in learner.infeasible_],
    }


def run_trial_cached(job: TrialJob) -> TrialRecord:
    """:func:`run_trial`, with its record kept in ``job.record`` (a JSON path) when given
    (:func:`~alpromp.experiments.cache.cached_record`: an interrupted run resumes)."""
    return cached_record(job.record, functools.partial(run_trial, job))


def run_feasibility(job: FeasibilityJob) -> dict:
    """Feasible/infeasible scenario (Sec. V-C): an obstacle in the centre of the table.

    Proposals whose object would overlap the obstacle are labelled infeasible (the teacher's
    rule in :mod:`alpromp.sim.teacher`); the others are answered with the pool's demonstration.
    """
    from alpromp.sim.tasks import get_task

    task = get_task("drill-obstacle")
    pool = resolve_pool(job.pool)
    learner = job.config.learner("feasibility", job.seed)
    for _ in range(job.n_labels):
        ctx = learner.propose()[0]
        if task.infeasible_reason(ctx) is not None:
            learner.add_infeasible(ctx)
        else:
            label_from_pool(learner, pool, ctx)
    grid = learner.grid_
    return {
        "grid": grid.tolist(),
        "entropy": learner.utilities(grid).tolist(),
        "p_feasible": learner.feasible_probability(grid).tolist(),
        "truth_infeasible": [task.infeasible_reason(c) is not None for c in grid],
        "demo_contexts": [c.tolist() for c in learner.contexts_],
        "infeasible_contexts": [c.tolist() for c in learner.infeasible_],
    }
