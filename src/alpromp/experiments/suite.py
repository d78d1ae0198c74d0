"""``alpromp experiment suite``: can asking beat random placement with few demonstrations?

The low-data protocol over the benchmark's tasks (:mod:`alpromp.sim.tasks`). Per task:

1. the teacher demonstrates every context of a grid over the task region once (the pool,
   :mod:`.pool`), so every strategy is answered with the same demonstrations;
2. test poses are drawn at random from the continuous region; the teacher demonstrates each, and
   its demonstration is replayed with a new pose error: the poses it managed are the test set, the
   share of replays that succeed the task's *ceiling*;
3. for every configuration (``default`` and the paper's, :mod:`alpromp.configurations`), strategy
   and trial, a fresh learner asks for demonstrations one at a time (only the first
   ``n_initial`` at random, the same ones for every strategy of a trial: the learner's seed is the
   trial's), answered from the pool; at each size of :attr:`SuitePreset.sizes` the library plans
   for every test pose, and the plan is executed in the simulator with the test pose's own pose
   error (the same for every strategy and size: paired comparisons).

Every pose error (the teacher's placements, the replays, the test episodes and the practice
trials) has the standard deviations :attr:`SuitePreset.pose_error`, by default the simulator's
(:data:`~alpromp.sim.executor.POSE_ERROR`).

The statistics (learning curves, demonstrations to 0.9 and 0.95, areas under the curves, paired
differences with bootstrap intervals, the plan check's AUC, the share of physical failures) are
those of :mod:`.suite_statistics`; the report is :mod:`.suite_report`'s. Finished trials are kept
as JSON records under the cache folder, so an interrupted run resumes.
"""

from __future__ import annotations

import functools
import hashlib
import json
import shutil
import time
from collections import Counter
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import mujoco
import numpy as np

from alpromp import __version__
from alpromp.configurations import get_configuration
from alpromp.experiments.cache import cached_record, library_versions, source_digest
from alpromp.experiments.parallel import parallel_map
from alpromp.experiments.pool import build_pool, pool_key, pose_error_settings
from alpromp.experiments.reproduce import reason_category
from alpromp.experiments.suite_report import write_suite_report
from alpromp.experiments.suite_statistics import (
    PRACTICE_SUFFIX,
    episodes_from_records,
    summarise_suite,
    summary_line,
)
from alpromp.experiments.suite_success import STOP_CONFIDENCE, calibration_by_size, stop_rule_errors
from alpromp.experiments.trials import (
    TrialConfig,
    label_from_pool,
    plan_check,
    plan_key,
    resolve_pool,
    run_episode,
)
from alpromp.strategies import get_strategy

__all__ = [
    "PRESETS",
    "SIZES",
    "SuitePreset",
    "SuiteTrial",
    "pose_error_from_text",
    "run_suite",
    "run_suite_trial",
    "run_trial_group",
    "teacher_test_poses",
]

#: Numbers of demonstrations at which every learner is evaluated.
SIZES = (1, 2, 3, 4, 6, 8, 10, 12, 16, 20)
#: The configuration the paper's method runs as (:mod:`alpromp.configurations`).
PAPER_CONFIGURATION = "paper"
#: The learners' :class:`~alpromp.success.SuccessModel` parameters in the suite: the simulated
#: robot's share of checked plans that succeed physically, as its user would state it, measured
#: on the tuning seed 1 (``alpromp experiment suite --seed 1 --trials 2 --test-poses 60``: 0.975
#: pooled over tasks and sizes); nothing was chosen on the seeds reported.
SUCCESS_PARAMS = {"physical_prior": 0.975}


@dataclass(frozen=True)
class SuitePreset:
    """Size of a suite run.

    Attributes
    ----------
    tasks : tuple of str
        Registered tasks (:func:`alpromp.sim.tasks.get_task`).
    strategies : tuple of str
        Strategies run in the ``default`` configuration.
    paper_strategies : tuple of str
        Strategies also run in the paper's configuration, reported beside.
    sizes : tuple of int
        Numbers of demonstrations at which the learners are evaluated.
    n_trials : int
        Trials per strategy and configuration.
    n_test : int
        Test poses per task (those the teacher managed, see the module docstring).
    n_initial : int
        Demonstrations chosen at random before a strategy chooses.
    grid_step, n_yaw : float, int
        The grid of the pool and of the learners' candidates.
    practice_strategies : tuple of str
        Strategies also run (``default`` configuration) with practice trials, reported as
        ``NAME+practice``: before each evaluation the robot practises
        ``practice_per_size`` times (:func:`practice`).
    practice_per_size : int
    pose_error : (float, float) or None
        Standard deviations of the error between the perceived and the true object pose,
        planar position (m, per axis) and yaw (rad), of the teacher's placements and of every
        executed episode; ``None``: the simulator's default,
        :data:`~alpromp.sim.executor.POSE_ERROR` (a depth-based tracker's, as in the paper).
    """

    tasks: tuple[str, ...] = ("drill", "drill-obstacle", "mug")
    strategies: tuple[str, ...] = ("random", "greatest_mahalanobis")
    paper_strategies: tuple[str, ...] = ("greatest_mahalanobis",)
    sizes: tuple[int, ...] = SIZES
    n_trials: int = 10
    n_test: int = 100
    n_initial: int = 1
    grid_step: float = 0.075
    n_yaw: int = 8
    practice_strategies: tuple[str, ...] = ("greatest_mahalanobis",)
    practice_per_size: int = 5
    pose_error: tuple[float, float] | None = None


PRESETS = {
    "quick": SuitePreset(),
    "full": SuitePreset(
        strategies=(
            "random",
            "least_confident",
            "min_margin",
            "max_entropy",
            "greatest_mahalanobis",
            "coverage_mahalanobis",
            "expected_failure",
        ),
        paper_strategies=("random", "greatest_mahalanobis"),
        practice_strategies=("greatest_mahalanobis", "coverage_mahalanobis", "expected_failure"),
        n_trials=30,
        n_test=200,
        grid_step=0.05,
    ),
}


@dataclass
class SuiteTrial:
    """One learner's trial for :func:`run_suite_trial` (picklable: the pool travels as its path).

    Attributes
    ----------
    task, configuration, strategy : str
    trial : int
        Index of the trial; trials of the same index share the learner's seed ``seed``.
    seed : int
    pool : str
        Path of the task's demonstration pool.
    config : TrialConfig
    sizes : tuple of int
    tests : ndarray, shape (n, D)
        The task's test poses (as the robot perceives them; ``D = 3`` for planar contexts).
    exec_seed : int
        Seed of the test episodes' pose errors.
    practice : int
        Practice trials before each evaluation (0: none).
    pose_error : (float, float) or None
        The episodes' pose error (:attr:`SuitePreset.pose_error`).
    record : str or None
        JSON file that caches the trial's record.
    """

    task: str
    configuration: str
    strategy: str
    trial: int
    seed: int
    pool: str
    config: TrialConfig
    sizes: tuple[int, ...]
    tests: np.ndarray
    exec_seed: int
    practice: int = 0
    pose_error: tuple[float, float] | None = None
    record: str | None = field(default=None, repr=False)

    @property
    def label(self) -> str:
        """The strategy's name in the records: ``NAME+practice`` with practice trials."""
        return self.strategy + (PRACTICE_SUFFIX if self.practice else "")


def _plan(learner, ctx: np.ndarray, check, plans: dict):
    """``learner.plan(ctx, check=check)``, remembered in ``plans`` by the demonstrations the
    library was fitted on.

    The trials of a group share their seed and configuration, so the same demonstrations in the
    same order give the same library, and the same plan: a practising learner whose strategy
    ignores practice outcomes plans what its plain twin did. Only ``p_success``, which weighs
    the practice outcomes too, is not the twin's (see :meth:`~alpromp.learner.ActiveLearner.plan_success`).
    """
    key = (np.asarray(learner.contexts_, dtype=float).tobytes(), np.asarray(ctx, dtype=float).tobytes())
    if key not in plans:
        plans[key] = learner.plan(ctx, check=check)
    return plans[key]


def _evaluate(learner, job: SuiteTrial, world, executor: dict, check, shared: dict) -> dict:
    """Plan and execute every test pose. ``shared["seen"]`` maps a plan at a test pose to an
    earlier outcome of the same plan there (an unchanged ProMP plans the same trajectory again),
    ``shared["plans"]`` the library's demonstrations to its plans (:func:`_plan`)."""
    status, reason, passed, confidence = [], [], [], []
    seen = shared["seen"]
    for i, ctx in enumerate(job.tests):
        plan = _plan(learner, ctx, check, shared["plans"])
        key = plan_key(plan.times, plan.poses, ctx)
        if key not in seen:
            out = run_episode(plan.times, plan.poses, ctx, job.exec_seed, i, world, executor)
            # a refusal's category, or the failure mode ("" for a success)
            why = reason_category(out.reason) if out.status == "infeasible" else out.failure_mode
            seen[key] = (out.status, why)
        s, r = seen[key]
        status.append(s)
        reason.append(r)
        passed.append(bool(plan.passed) if check is not None else None)
        confidence.append(float(plan.confidence))
    verdicts = None if check is None else np.asarray(passed, dtype=bool)
    p_success = learner.plan_success(job.tests, verdicts)
    region = learner.success_model_.region_estimate(learner.canonical(job.tests), verdicts)
    return {
        "status": status,
        "reason": reason,
        "check_passed": passed,
        "confidence": confidence,
        "p_success": [float(p) for p in p_success],
        "evidence": region.evidence,
    }


def run_suite_trial(job: SuiteTrial, shared: dict | None = None) -> dict:
    """Run one trial: demonstrations chosen one at a time, the library evaluated at every size.

    ``shared`` (from :func:`run_trial_group`) carries the world, the memoised plan check and the
    outcomes seen, for trials of one task, configuration and index: their plans meet the same
    test poses and pose errors, so a plan one strategy's library made is not executed again.

    Returns
    -------
    dict
        JSON-safe: ``task``, ``configuration``, ``strategy``, ``trial``, ``selected`` (every
        proposal: ``context``, ``demonstrated``), and ``sizes``: per size reached, ``n_demos``,
        ``n_promps`` and the test episodes' ``status``, ``reason`` (category), ``check_passed``
        (None without a plan check), ``confidence`` and ``p_success`` (the plan's predicted chance
        of success, :attr:`~alpromp.learner.Plan.p_success`), in test-pose order, and
        ``evidence``, the effective observations behind the success over the test poses
        (:meth:`~alpromp.success.SuccessModel.region_estimate`).
    """
    pool = resolve_pool(job.pool)
    learner = job.config.learner(job.strategy, job.seed)
    shared = shared or _shared(job)
    world, check = shared["world"], shared["check"]
    executor = {**job.config.executor, **pose_error_settings(job.pose_error)}
    sizes = sorted(set(job.sizes))
    selected, results, practised = [], [], []
    max_labels = len(pool.contexts)  # every grid context once at most: a region mostly infeasible ends
    while learner.n_demos < sizes[-1] and len(selected) < max_labels:
        ctx = learner.propose()[0]
        demonstrated = label_from_pool(learner, pool, ctx)
        selected.append({"context": [float(v) for v in ctx], "demonstrated": demonstrated})
        if demonstrated and learner.n_demos in sizes:
            practised += practice(learner, job, world, executor, check, shared["plans"])
            episodes = _evaluate(learner, job, world, executor, check, shared)
            results.append(
                {
                    "n_demos": learner.n_demos,
                    "n_promps": learner.library_.n_promps,
                    "n_practice": len(practised),
                    **episodes,
                }
            )
    return {
        "task": job.task,
        "configuration": job.configuration,
        "strategy": job.label,
        "practice": practised,
        "trial": job.trial,
        "seed": job.seed,
        "selected": selected,
        "sizes": results,
    }


def practice(learner, job: SuiteTrial, world, executor: dict, check, plans: dict) -> list[dict]:
    """``job.practice`` practice trials: the robot tries its own plan at uniformly random
    contexts of the region and records the outcome
    (:meth:`~alpromp.learner.ActiveLearner.add_outcome`).

    Uniform, so that the outcomes are an unbiased sample of the region's success, which is what
    the stop rule estimates (contexts chosen where the predicted success is most uncertain, the
    first design, were mostly where the check refuses, and taught the check factor instead of the
    physical one). The contexts are seeded by the trial and the size; a plan the check refuses is
    a failure without moving. The pose errors are their own (seeded apart from the test poses').
    """
    if not job.practice:
        return []
    rng = np.random.default_rng([job.seed, 13, learner.n_demos])
    done = []
    for j, ctx in enumerate(learner.task_region.sample(job.practice, rng)):
        plan = _plan(learner, ctx, check, plans)
        success = False
        if plan.passed:
            index = 1_000_000 + 1000 * learner.n_demos + j  # apart from the test poses' indices
            out = run_episode(plan.times, plan.poses, ctx, job.exec_seed, index, world, executor)
            success = out.success
        learner.add_outcome(ctx, plan, bool(success))
        done.append(
            {
                "n_demos": learner.n_demos,
                "context": [float(v) for v in ctx],
                "passed": bool(plan.passed),  # the check's verdict: executed or refused
                "success": bool(success),
            }
        )
    return done


def _teacher_at(args: tuple[str, np.ndarray, int, int, tuple[float, float] | None]) -> tuple[bool, bool]:
    """(the teacher demonstrated the pose, its demonstration replayed with a new pose error
    succeeded) for test pose ``index``."""
    from alpromp.sim import InfeasibleContextError, Teacher

    task, context, seed, index, pose_error = args
    placement = pose_error_settings(pose_error)
    teacher_seed = int(np.random.SeedSequence([seed, 11, index]).generate_state(1)[0])
    teacher = Teacher(seed=teacher_seed, task=task, **placement)
    try:
        demo = teacher.demonstrate(context)
    except InfeasibleContextError:
        return False, False
    out = run_episode(demo.times, demo.poses, context, seed, index, teacher.world, placement)
    return True, out.success


def teacher_test_poses(
    task: str,
    n: int,
    seed: int,
    n_jobs: int = -1,
    scheduler: str | None = None,
    progress: bool = True,
    pose_error: tuple[float, float] | None = None,
) -> dict:
    """Test poses of ``task``: random continuous poses the teacher can demonstrate, and its ceiling.

    Poses are drawn from the task region (seeded by ``seed`` and the task) in the order drawn;
    the first ``n`` the teacher demonstrates are kept. The ceiling is the share of them at which
    the teacher's demonstration, replayed with the test episode's pose error, succeeds.
    ``pose_error``: of the teacher's placement and of the replay (``None``: the default).

    Returns
    -------
    dict
        ``contexts`` (n, D) as lists, ``drawn`` (poses tried), ``feasible_share`` and ``ceiling``.
    """
    from alpromp.sim.tasks import get_task

    region = get_task(task).task_region()
    rng = np.random.default_rng([seed, 7, int.from_bytes(task.encode()[:8], "little")])
    candidates, results = np.zeros((0, region.dim)), []
    while sum(ok for ok, _ in results) < n:  # draw in rounds until n feasible poses (or give up)
        if len(candidates) >= 20 * n:
            raise ValueError(
                f"task {task}: the teacher managed only {sum(ok for ok, _ in results)} of {len(candidates)} "
                "random test poses"
            )
        batch = region.sample(max(n, 20), rng)
        jobs = [(task, c, seed, len(candidates) + i, pose_error) for i, c in enumerate(batch)]
        results += parallel_map(_teacher_at, jobs, n_jobs, scheduler, f"test poses of {task}", progress)
        candidates = np.vstack([candidates, batch])
    feasible = [i for i, (ok, _) in enumerate(results) if ok][:n]
    drawn = feasible[-1] + 1
    return {
        "contexts": candidates[feasible].tolist(),
        "drawn": drawn,
        "feasible_share": len(feasible) / drawn,
        "ceiling": float(np.mean([results[i][1] for i in feasible])),
    }


def pose_error_from_text(text: str) -> tuple[float, float]:
    """``"MM,DEG"`` (``--pose-error``: millimetres per axis, degrees of yaw) as the standard
    deviations ``(m, rad)`` of :attr:`SuitePreset.pose_error`.

    Raises
    ------
    ValueError
        Unless two finite numbers, each at least 0.
    """
    try:
        mm, deg = (float(v) for v in text.split(","))
    except ValueError:
        raise ValueError(f"give two numbers, millimetres and degrees, e.g. 4,3; got {text!r}") from None
    return _checked_pose_error((mm / 1000.0, float(np.deg2rad(deg))))


def _checked_pose_error(pose_error: object) -> tuple[float, float]:
    """``pose_error`` as two floats, each finite and at least 0 (a ``ValueError`` otherwise)."""
    error = np.asarray(pose_error, dtype=float)
    if error.shape != (2,) or not np.all(np.isfinite(error)) or np.any(error < 0):
        raise ValueError(
            "pose_error is two standard deviations, position (m) and yaw (rad), each finite and "
            f"at least 0; got {pose_error!r}"
        )
    return float(error[0]), float(error[1])


def _checked_preset(preset: str | SuitePreset, overrides: dict) -> SuitePreset:
    from alpromp.sim.tasks import get_task

    if isinstance(preset, str) and preset not in PRESETS:
        raise ValueError(f"unknown preset {preset!r}; choose one of {', '.join(PRESETS)}")
    p = replace(PRESETS[preset] if isinstance(preset, str) else preset, **overrides)
    for name in p.tasks:
        get_task(name)  # a clear error for an unknown name
    for name in (*p.strategies, *p.paper_strategies, *p.practice_strategies):
        get_strategy(name)
    if not p.tasks or not p.strategies:
        raise ValueError("give at least one task and one strategy")
    if min(p.n_trials, p.n_test, p.n_initial, p.practice_per_size, *p.sizes) < 1:
        raise ValueError("n_trials, n_test, n_initial, practice_per_size and every size must be at least 1")
    if len(set(p.sizes)) < 2:  # said before the trials run, not after
        raise ValueError(f"a learning curve needs at least two sizes, got {list(p.sizes)}")
    if p.pose_error is not None:
        p = replace(p, pose_error=_checked_pose_error(p.pose_error))
    return p


def _record_path(records: Path, job: SuiteTrial, pool_id: str) -> str:
    spec = {
        "job": [job.task, job.configuration, job.label, job.trial, job.seed, job.exec_seed],
        "practice": job.practice,  # --practice-per-size: another count is another trial
        "sizes": list(job.sizes),
        "config": job.config.to_dict(),
        "pool": pool_id,
        "tests": np.round(job.tests, 12).tolist(),
        "version": __version__,
        "code": source_digest(),
    }
    return str(
        records / f"trial-{hashlib.sha256(json.dumps(spec, sort_keys=True).encode()).hexdigest()[:16]}.json"
    )


def _jobs(p: SuitePreset, seed: int, pools: dict, tests: dict, records: Path) -> list[SuiteTrial]:
    """Every (task, configuration, strategy, trial), the trials of one index sharing their seed."""
    from alpromp.sim.tasks import get_task

    jobs = []
    for t, name in enumerate(p.tasks):
        task = get_task(name)
        base = TrialConfig(
            region=task.task_region().to_dict(),
            grid_step=p.grid_step,
            n_yaw=p.n_yaw,
            n_demos=max(p.sizes),
            n_initial=p.n_initial,
            object_height=task.object_height,
            checkpoints=tuple(p.sizes),
            heatmap_at=(),
            success_params=dict(SUCCESS_PARAMS),
        )
        arms = [("default", s, 0) for s in p.strategies]
        arms += [(PAPER_CONFIGURATION, s, 0) for s in p.paper_strategies]
        arms += [("default", s, p.practice_per_size) for s in p.practice_strategies]
        for configuration, strategy, n_practice in arms:
            config = replace(base, configuration=configuration)
            for k in range(p.n_trials):
                job = SuiteTrial(
                    name, configuration, strategy, k, seed * 1000 + 100 * t + k, pools[name][0], config,
                    tuple(p.sizes), np.asarray(tests[name]["contexts"]), seed, n_practice, p.pose_error,
                )  # fmt: skip
                job.record = _record_path(records, job, pools[name][1])
                jobs.append(job)
    return jobs


def episode_rows(records: list[dict]) -> list[dict]:
    """One row per test episode of the trial records (the input of :mod:`.suite_statistics`)."""
    rows = []
    for r in records:
        head = {k: r[k] for k in ("task", "configuration", "strategy", "trial")}
        for size in r["sizes"]:
            for i, (s, passed) in enumerate(zip(size["status"], size["check_passed"], strict=True)):
                rows.append(
                    {
                        **head,
                        "n_demos": size["n_demos"],
                        "test_index": i,
                        "status": s,
                        "check_passed": passed,
                        "n_practice": size.get("n_practice", 0),
                    }
                )
    return rows


def run_suite(
    out_dir: str | Path,
    preset: str | SuitePreset = "quick",
    seed: int = 0,
    n_jobs: int = -1,
    scheduler: str | None = None,
    cache_dir: str | Path | None = None,
    progress: bool = True,
    fresh: bool = False,
    **overrides,
) -> dict:
    """Run the suite and write ``summary.json``, ``suite.md``, figures and ``episodes.json`` to
    ``out_dir``; returns the summary (whose ``line`` is the machine-readable last line).

    ``overrides`` replace fields of the preset (``tasks=("drill",), n_trials=2`` for a small run).
    """
    from alpromp.sim.tasks import get_task

    start = time.perf_counter()
    p = _checked_preset(preset, overrides)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    cache = Path(cache_dir) if cache_dir is not None else out / "cache"
    records = cache / "suite-trials"
    if fresh and records.exists():
        shutil.rmtree(records)
    records.mkdir(parents=True, exist_ok=True)
    pools, tests, pool_info = {}, {}, {}
    for name in p.tasks:
        region = get_task(name).task_region()
        pool = build_pool(
            region, p.grid_step, p.n_yaw, seed, cache, n_jobs, scheduler, progress, name, p.pose_error
        )
        key, _ = pool_key(region, p.grid_step, p.n_yaw, seed, name, p.pose_error)
        pools[name] = (str(cache / f"pool-{key}.h5"), key)
        pool_info[name] = {"contexts": len(pool.contexts), "feasible": int(pool.feasible.sum())}
        test_key = hashlib.sha256(
            json.dumps([name, key, p.n_test, seed, source_digest()]).encode()
        ).hexdigest()
        tests[name] = cached_record(
            cache / f"tests-{test_key[:16]}.json",
            functools.partial(
                teacher_test_poses, name, p.n_test, seed, n_jobs, scheduler, progress, p.pose_error
            ),
        )
    jobs = _jobs(p, seed, pools, tests, records)
    groups = parallel_map(run_trial_group, trial_groups(jobs), n_jobs, scheduler, "suite trials", progress)
    trial_records = [record for group in groups for record in group]
    with open(out / "episodes.json", "w") as f:
        json.dump({"trials": trial_records, "tests": tests}, f)
    calibration = calibration_by_size(trial_records)
    stop = stop_rule_errors(trial_records)
    practising = {
        "calibration": calibration_by_size(trial_records, practice=True),
        "stop": stop_rule_errors(trial_records, practice=True),
        "stop_confident": stop_rule_errors(trial_records, practice=True, confidence=STOP_CONFIDENCE),
    }
    summary = summarise_suite(
        episodes_from_records(episode_rows(trial_records)),
        p.sizes,
        seed=seed,
        ece=calibration["ece"],
        stop_error=stop["median_error"],
        wall_s=time.perf_counter() - start,
    )
    summary.update(
        {
            "preset": preset if isinstance(preset, str) else "custom",
            "settings": asdict(p),
            "source_digest": source_digest(),
            "mujoco_version": mujoco.__version__,
            "versions": library_versions(),
            "task_info": {
                name: {
                    "description": get_task(name).description,
                    "pool": pool_info[name],
                    **{k: v for k, v in tests[name].items() if k != "contexts"},
                }
                for name in p.tasks
            },
            "failure_reasons": failure_reasons(trial_records),
            "success_model": {
                "calibration": calibration,
                "stop": stop,
                "stop_confident": stop_rule_errors(trial_records, confidence=STOP_CONFIDENCE),
            },
            "success_model_practice": practising,
            "configuration_details": {
                c: get_configuration(c).to_dict() for c in ("default", PAPER_CONFIGURATION)
            },
        }
    )
    summary["line"] = summary_line(summary)
    with open(out / "summary.json", "w") as f:
        json.dump(summary, f, indent=2)
    write_suite_report(out, summary)
    return summary


def failure_reasons(records: list[dict]) -> dict[str, dict[str, int]]:
    """Counts of the reasons (categories) of failed and refused episodes, per configuration."""
    counts: dict[str, Counter] = {}
    for r in records:
        c = counts.setdefault(r["configuration"], Counter())
        for size in r["sizes"]:
            c.update(
                f"{s}: {reason}" for s, reason in zip(size["status"], size["reason"], strict=True) if reason
            )
    return {k: dict(v.most_common()) for k, v in counts.items()}


def run_trial_group(jobs: list[SuiteTrial]) -> list[dict]:
    """:func:`run_suite_trial` of trials of one task, configuration and index (the strategies),
    sharing their world, plan check and outcomes; each record is kept in its ``job.record``."""
    shared = _shared(jobs[0])
    return [cached_record(job.record, functools.partial(run_suite_trial, job, shared)) for job in jobs]


def _shared(job: SuiteTrial) -> dict:
    """What trials of ``job``'s task, configuration and index share: the world, the memoised plan
    check, the outcomes seen and the plans made (:func:`_plan`)."""
    from alpromp.sim.tasks import get_task

    world = get_task(job.task).world(job.exec_seed)
    return {"world": world, "check": plan_check(job.config.configuration, world), "seen": {}, "plans": {}}


def trial_groups(jobs: list[SuiteTrial]) -> list[list[SuiteTrial]]:
    """``jobs`` grouped by (task, configuration, trial index), in their order."""
    groups: dict[tuple, list[SuiteTrial]] = {}
    for job in jobs:
        groups.setdefault((job.task, job.configuration, job.trial), []).append(job)
    return list(groups.values())
