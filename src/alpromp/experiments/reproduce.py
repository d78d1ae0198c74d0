"""Reproduce the paper's experiments in simulation: ``alpromp experiment reproduce``.

Stages (each seeded, each written to the output folder):

1. the demonstration pool (:mod:`alpromp.experiments.pool`), cached on disk;
2. trials: ``n_trials`` per strategy, each learning from ``n_demos`` demonstrations chosen by
   the strategy, evaluated in the simulator at checkpoints (learning curves) and, at
   ``n_demos``, on the test contexts (random, continuous: not grid points);
3. the paper's comparison: per strategy the *median* library by the validation metric (max
   Greatest Mahalanobis Distance over the grid) tested on the first 10 test contexts, and, beyond
   the paper, all libraries on all test contexts with a Wilson 95% interval;
4. the feasible/infeasible scenario with an obstacle in the centre of the table;
5. figures, ``summary.json``, CSV tables and ``report.md``.
"""

from __future__ import annotations

import csv
import hashlib
import json
import re
import shutil
import time
from collections import Counter
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import mujoco
import numpy as np
from scipy import stats

from alpromp import __version__, plotting
from alpromp.configurations import get_configuration
from alpromp.context import TaskRegion
from alpromp.experiments.cache import library_versions, source_digest
from alpromp.experiments.parallel import parallel_map
from alpromp.experiments.pool import build_pool, pool_key
from alpromp.experiments.report import PAPER_TEST_POSES, write_report
from alpromp.experiments.trials import (
    FeasibilityJob,
    TrialConfig,
    TrialJob,
    run_feasibility,
    run_trial_cached,
)
from alpromp.strategies import get_strategy

#: The selection strategies the paper compares (Sec. V-B), names of :mod:`alpromp.strategies`;
#: the feasible/infeasible entropy has a scenario of its own (Sec. V-C).
COMPARED_STRATEGIES = ("random", "least_confident", "min_margin", "max_entropy", "greatest_mahalanobis")


@dataclass(frozen=True)
class Preset:
    """Size of a reproduction run."""

    grid_step: float
    n_yaw: int
    n_trials: int
    n_demos: int
    checkpoints: tuple[int, ...]
    heatmap_at: tuple[int, ...]
    n_test: int
    n_curve: int
    feasibility_labels: int
    strategies: tuple[str, ...] = COMPARED_STRATEGIES
    #: Named configuration of :mod:`alpromp.configurations` for every strategy.
    configuration: str = "default"
    #: Strategies also run with the paper's configuration, reported beside (the paper's comparison).
    paper_strategies: tuple[str, ...] = ("random", "greatest_mahalanobis")


PRESETS = {
    "quick": Preset(
        grid_step=0.075,
        n_yaw=4,
        n_trials=3,
        n_demos=25,
        checkpoints=(5, 10, 15, 25),
        heatmap_at=(3, 6, 10, 15, 25),
        n_test=20,
        n_curve=10,
        feasibility_labels=25,
    ),
    "full": Preset(
        grid_step=0.05,
        n_yaw=8,
        n_trials=10,
        n_demos=25,
        checkpoints=(5, 10, 15, 20, 25, 30, 35, 40),
        heatmap_at=(3, 6, 10, 15, 25),
        n_test=100,
        n_curve=30,
        feasibility_labels=40,
    ),
}
PAPER_CONFIGURATION = "paper"


def sim_region() -> TaskRegion:
    """The simulator's documented task region."""
    from alpromp.sim.world import TASK_REGION

    return TaskRegion(**TASK_REGION)


def wilson_interval(successes: int, n: int) -> tuple[float, float]:
    """Wilson score 95% interval of a success rate."""
    if n == 0:
        return (0.0, 1.0)
    ci = stats.binomtest(int(successes), int(n)).proportion_ci(confidence_level=0.95, method="wilson")
    return (float(ci.low), float(ci.high))


def reason_category(reason: str) -> str:
    """A failure reason without its numbers, e.g. ``"preview: finger_l hits the object"``."""
    text = re.sub(r"\(.*", "", reason)
    text = re.sub(r"\bat t=.*", "", text)
    return re.sub(r"[-+]?\d[\d.]*x?", "N", text).strip(" ,;")


def _median_trial(trials: list[dict]) -> dict:
    values = np.array([t["final"]["validation_max_gm"] for t in trials])
    return trials[int(np.argsort(values, kind="stable")[(len(values) - 1) // 2])]


def bootstrap_mean_ci(values: np.ndarray, n_boot: int = 4000, seed: int = 0) -> tuple[float, float]:
    """95% percentile-bootstrap interval of the mean of ``values`` (resampling trials)."""
    values = np.asarray(values, dtype=float)
    rng = np.random.default_rng(seed)
    means = values[rng.integers(0, len(values), (n_boot, len(values)))].mean(axis=1)
    return float(np.percentile(means, 2.5)), float(np.percentile(means, 97.5))


def boundary_share(contexts: np.ndarray, grid: np.ndarray) -> float:
    """Share of ``contexts`` on the outer ring of the x-y grid (within a millimetre)."""
    c = np.asarray(contexts, dtype=float).reshape(-1, 3)
    lo, hi = grid[:, :2].min(axis=0), grid[:, :2].max(axis=0)
    return float(np.mean(np.any((np.abs(c[:, :2] - lo) < 1e-3) | (np.abs(c[:, :2] - hi) < 1e-3), axis=1)))


def summarise(trials: list[dict], strategies: tuple[str, ...], n_demos: int, grid: np.ndarray) -> dict:
    """Per-strategy numbers of ``summary.json``.

    Episodes of one library are correlated (and all trials share the test poses), so beside the
    Wilson interval over pooled episodes the summary gives a bootstrap interval over trials and,
    against random selection, the paired per-trial difference (trial ``k`` of every strategy
    shares its seed: the same random first contexts, test poses and execution noise).
    """
    from alpromp.experiments.trials import count_outcomes

    out = {}
    for s in strategies:
        mine = [t for t in trials if t["strategy"] == s and t["final"] is not None]
        if not mine:
            continue
        episodes = [o for t in mine for o in t["final"]["outcomes"]]
        counts = count_outcomes(episodes)
        median = _median_trial(mine)
        per_trial = [
            count_outcomes(t["final"]["outcomes"])["success"] / len(t["final"]["outcomes"]) for t in mine
        ]
        seeds = [t["seed"] for t in mine]
        out[s] = {
            "success_rate": counts["success"] / len(episodes),
            "success_rate_trials_ci95": bootstrap_mean_ci(per_trial),
            "seeds": seeds,
            "demo_boundary_share": boundary_share(
                np.array([c for t in mine for c in t["demo_contexts"]]), grid
            ),
            **counts,
            "n_demos": n_demos,
            "n_trials": len(mine),
            "n_episodes": len(episodes),
            "success_rate_ci95": wilson_interval(counts["success"], len(episodes)),
            "per_trial_success_rate": per_trial,
            "validation_max_gm": [t["final"]["validation_max_gm"] for t in mine],
            "n_promps": [t["final"]["n_promps"] for t in mine],
            "reasons": dict(
                Counter(
                    reason_category(o["reason"]) for o in episodes if o["status"] != "success"
                ).most_common()
            ),
            "median_library": {
                "seed": median["seed"],
                "validation_max_gm": median["final"]["validation_max_gm"],
                f"test{PAPER_TEST_POSES}": count_outcomes(median["final"]["outcomes"][:PAPER_TEST_POSES]),
                "test_all": count_outcomes(median["final"]["outcomes"]),
            },
        }
    return out


_CHECKPOINT_COLUMNS = (
    "n_demos",
    "n_promps",
    "max_greatest_mahalanobis",
    "coverage",
    "success",
    "failure",
    "infeasible",
)


def _write_csv(path: Path, header: list[str], rows) -> None:
    with open(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(header)
        writer.writerows(rows)


def _write_tables(out: Path, trials: list[dict]) -> None:
    _write_csv(
        out / "checkpoints.csv",
        ["strategy", "seed", *_CHECKPOINT_COLUMNS],
        (
            [t["strategy"], t["seed"], *(c[k] for k in _CHECKPOINT_COLUMNS)]
            for t in trials
            for c in t["checkpoints"]
        ),
    )
    _write_csv(
        out / "test_episodes.csv",
        ["strategy", "seed", "x", "y", "yaw", "status", "reason", "promp", "confidence"],
        (
            [t["strategy"], t["seed"], *o["context"], o["status"], o["reason"], o["promp"], o["confidence"]]
            for t in trials
            for o in (t["final"] or {}).get("outcomes", [])
        ),
    )


def _curves(trials: list[dict], strategies: tuple[str, ...], key: str) -> dict:
    curves = {}
    for s in strategies:
        mine = [t for t in trials if t["strategy"] == s]
        xs = sorted({c["n_demos"] for t in mine for c in t["checkpoints"]})
        vals = []
        for x in xs:
            v = []
            for t in mine:
                for c in t["checkpoints"]:
                    if c["n_demos"] == x:
                        n = c["success"] + c["failure"] + c["infeasible"]
                        v.append(c["success"] / n if key == "success_rate" else c[key])
            vals.append(v)
        if xs:
            curves[s] = {
                "x": xs,
                "median": [float(np.median(v)) for v in vals],
                "low": [float(np.percentile(v, 25)) for v in vals],
                "high": [float(np.percentile(v, 75)) for v in vals],
            }
    return curves


def _figures(
    out: Path, trials: list[dict], feas: dict, grid: np.ndarray, preset: Preset, summary: dict
) -> dict:
    """Every figure of the report, written to ``out``; their file names by figure."""
    return {
        **_heatmap_figures(out, trials, grid, preset),
        **_outcome_figures(out, trials, preset, summary),
        "feasibility": _feasibility_figure(out, feas),
    }


def _heatmap_figures(out: Path, trials: list[dict], grid: np.ndarray, preset: Preset) -> dict:
    """The paper's qualitative figures: each strategy's utilities, and the Greatest Mahalanobis
    heatmaps of random and active selection as demonstrations accumulate."""
    figs = {}
    first = {t["strategy"]: t for t in trials if t["seed"] == min(tt["seed"] for tt in trials)}
    k = preset.heatmap_at[len(preset.heatmap_at) // 2]
    panels = []
    for s in preset.strategies:  # those with a model record their own utilities (run_trial)
        t = first.get(s)
        if t is None or str(k) not in t["heatmaps"] or s not in t["heatmaps"][str(k)]:
            continue
        panels.append(
            {
                "contexts": grid,
                "values": np.array(t["heatmaps"][str(k)][s]),
                "demos": np.array(t["demo_contexts"][:k]),
                "title": f"{get_strategy(s).label} after {k} demos",
            }
        )
    if panels:
        figs["qualitative"] = plotting.heatmap_figure(out / "qualitative.png", panels, ncols=len(panels)).name
    rows = []
    for s in ("random", "greatest_mahalanobis"):
        t = first.get(s)
        if t is None:
            continue
        for n in preset.heatmap_at:
            if str(n) in t["heatmaps"]:
                rows.append(
                    {
                        "contexts": grid,
                        "values": np.array(t["heatmaps"][str(n)]["greatest_mahalanobis"]),
                        "demos": np.array(t["demo_contexts"][:n]),
                        "title": f"{get_strategy(s).label}: GM after {n}",
                    }
                )
    if rows:
        figs["mahal_sequence"] = plotting.heatmap_figure(
            out / "mahal_sequence.png",
            rows,
            ncols=len(preset.heatmap_at),
            shared_scale=True,
            suptitle="Greatest Mahalanobis Distance: random selection (top) vs active selection (bottom)",
        ).name
    return figs


def _outcome_figures(out: Path, trials: list[dict], preset: Preset, summary: dict) -> dict:
    """Episode pictures, outcome counts, the trial-to-trial spread and the learning curves."""
    figs = {}
    episodes = {s: f"episode-{s}.png" for s in preset.strategies if (out / f"episode-{s}.png").exists()}
    if episodes:
        figs["episodes"] = episodes
    figs["outcomes_median"] = plotting.outcome_bars(
        out / "outcomes_median.png",
        {s: v["median_library"][f"test{PAPER_TEST_POSES}"] for s, v in summary.items()},
        f"median library, {PAPER_TEST_POSES} test poses (as in the paper)",
    ).name
    figs["outcomes_all"] = plotting.outcome_bars(
        out / "outcomes_all.png",
        {s: {k2: v[k2] for k2 in ("success", "failure", "infeasible")} for s, v in summary.items()},
        "all libraries, all test poses",
    ).name
    figs["spread"] = plotting.spread_plot(
        out / "spread.png",
        {s: v["per_trial_success_rate"] for s, v in summary.items()},
        "success rate per library",
        f"trial-to-trial spread at {preset.n_demos} demos",
    ).name
    figs["learning_curves"] = plotting.learning_curves(
        out / "learning_curves.png",
        _curves(trials, preset.strategies, "success_rate"),
        "success rate (median, IQR over trials)",
        "simulated task success vs demonstrations",
    ).name
    figs["validation_curves"] = plotting.learning_curves(
        out / "validation_curves.png",
        _curves(trials, preset.strategies, "max_greatest_mahalanobis"),
        "max Greatest Mahalanobis Distance",
        "validation metric vs demonstrations",
    ).name
    return figs


def _feasibility_figure(out: Path, feas: dict) -> str:
    """The feasible / infeasible scenario: two-class entropy, p(feasible) and the truth."""
    fgrid = np.array(feas["grid"])
    return plotting.heatmap_figure(
        out / "feasibility.png",
        [
            {
                "contexts": fgrid,
                "values": np.array(feas["entropy"]),
                "demos": np.array(feas["demo_contexts"]),
                "infeasible": np.array(feas["infeasible_contexts"]),
                "title": "two-class entropy (max over yaw)",
            },
            {
                "contexts": fgrid,
                "values": np.array(feas["p_feasible"]),
                "demos": np.array(feas["demo_contexts"]),
                "infeasible": np.array(feas["infeasible_contexts"]),
                "title": "p(feasible) (mean over yaw)",
                "how": "mean",
            },
            {
                "contexts": fgrid,
                "values": np.array(feas["truth_infeasible"], dtype=float),
                "title": "truth: share of yaws hitting obstacle",
                "how": "mean",
            },
        ],
        ncols=3,
    ).name


def _trial_key(job: TrialJob, pool_key: str) -> str:
    """Everything that determines a trial's record, hashed, the package's source code included."""
    spec = {
        "strategy": job.strategy,
        "seed": job.seed,
        "pool": pool_key,
        "config": job.config.to_dict(),
        "test": np.round(job.test_contexts, 12).tolist(),
        "curve": np.round(job.curve_contexts, 12).tolist(),
        "exec_seed": job.exec_seed,
        "version": __version__,
        "code": source_digest(),
    }
    return hashlib.sha256(json.dumps(spec, sort_keys=True).encode()).hexdigest()[:16]


def _paired_differences(strategies: dict) -> None:
    """Add each strategy's paired per-trial difference to random selection (same seeds)."""
    if "random" not in strategies:
        return
    base = dict(
        zip(strategies["random"]["seeds"], strategies["random"]["per_trial_success_rate"], strict=True)
    )
    for v in strategies.values():
        diffs = [
            r - base[k] for k, r in zip(v["seeds"], v["per_trial_success_rate"], strict=True) if k in base
        ]
        v["paired_difference_vs_random"] = {"mean": float(np.mean(diffs)), "ci95": bootstrap_mean_ci(diffs)}


def reproduce(
    out_dir: str | Path,
    preset: str | Preset = "quick",
    seed: int = 0,
    n_jobs: int = -1,
    scheduler: str | None = None,
    cache_dir: str | Path | None = None,
    progress: bool = True,
    fresh: bool = False,
    **overrides,
) -> dict:
    """Run the whole reproduction and write every artefact to ``out_dir``; returns the summary.

    ``overrides`` replace fields of the preset (e.g. ``n_trials=2, n_test=4`` for a tiny run).
    Finished trials are recorded under ``cache_dir/trials`` and reused by a rerun with the same
    settings (an interrupted run resumes); ``fresh=True`` discards those records first.
    """
    p = _checked_preset(preset, overrides)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    cache = Path(cache_dir) if cache_dir is not None else out / "cache"
    region = sim_region()
    from alpromp.sim.world import OBJECT_HEIGHT

    timing = {}
    t0 = time.perf_counter()
    pool = build_pool(region, p.grid_step, p.n_yaw, seed, cache, n_jobs, scheduler, progress)
    key, _ = pool_key(region, p.grid_step, p.n_yaw, seed)
    pool_path = str(cache / f"pool-{key}.h5")
    timing["pool_s"] = time.perf_counter() - t0

    config = TrialConfig(
        region=region.to_dict(),
        grid_step=p.grid_step,
        n_yaw=p.n_yaw,
        n_demos=p.n_demos,
        object_height=OBJECT_HEIGHT,
        checkpoints=p.checkpoints,
        heatmap_at=p.heatmap_at,
        configuration=p.configuration,
    )
    paper_strategies = () if p.configuration == PAPER_CONFIGURATION else p.paper_strategies
    test_contexts = region.sample(p.n_test, np.random.default_rng([seed, 7]))
    jobs = _trial_jobs(p, seed, config, paper_strategies, test_contexts, pool_path)
    _assign_records(jobs, key, cache / "trials", fresh, out, seed, config)
    t0 = time.perf_counter()
    records = parallel_map(run_trial_cached, jobs, n_jobs, scheduler, "active-learning trials", progress)
    trials = [r for r, job in zip(records, jobs, strict=True) if job.config is config]
    paper_trials = [r for r, job in zip(records, jobs, strict=True) if job.config is not config]
    timing["trials_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    feas = run_feasibility(FeasibilityJob(seed, pool_path, config, p.feasibility_labels))
    timing["feasibility_s"] = time.perf_counter() - t0

    grid = region.grid(p.grid_step, p.n_yaw)
    strategies = summarise(trials, p.strategies, p.n_demos, grid)
    paper = summarise(paper_trials, paper_strategies, p.n_demos, grid)
    for summary_ in (strategies, paper):
        _paired_differences(summary_)
    summary = {
        "preset": preset if isinstance(preset, str) else "custom",
        "settings": asdict(p),
        "seed": seed,
        "source_digest": source_digest(),
        "mujoco_version": mujoco.__version__,
        "versions": library_versions(),
        "task_region": region.to_dict(),
        "grid_boundary_share": boundary_share(grid, grid),
        "pool": {
            "contexts": int(len(pool.contexts)),
            "feasible": int(pool.feasible.sum()),
            "families": {f: pool.families.count(f) for f in sorted(set(pool.families)) if f},
        },
        "n_test_poses": int(p.n_test),
        "configuration": get_configuration(p.configuration).to_dict(),
        "strategies": strategies,
        "paper_configuration": paper,
        "timing_s": timing,
        "figures": _figures(out, trials, feas, grid, p, strategies),
    }
    if "random" in strategies and "greatest_mahalanobis" in strategies:
        summary["greatest_mahalanobis_beats_random"] = bool(
            strategies["greatest_mahalanobis"]["success_rate"] > strategies["random"]["success_rate"]
        )
    with open(out / "summary.json", "w") as f:
        json.dump(summary, f, indent=2)
    with open(out / "trials.json", "w") as f:
        json.dump(
            {
                "trials": trials,
                "paper_configuration_trials": paper_trials,
                "feasibility": feas,
                "config": config.to_dict(),
                "test_contexts": test_contexts.tolist(),
            },
            f,
        )
    _write_tables(out, trials)
    write_report(out, summary)
    return summary


def _checked_preset(preset: str | Preset, overrides: dict) -> Preset:
    """The preset (by name or as given) with ``overrides``; clear errors for unknown names."""
    if isinstance(preset, str) and preset not in PRESETS:
        raise ValueError(f"unknown preset {preset!r}; choose one of {', '.join(PRESETS)}")
    p = replace(PRESETS[preset] if isinstance(preset, str) else preset, **overrides)
    for s in (*p.strategies, *p.paper_strategies):
        get_strategy(s)  # a clear error for an unknown name
    get_configuration(p.configuration)  # a clear error for an unknown name
    if min(p.n_trials, p.n_demos, p.n_test) < 1:
        raise ValueError("n_trials, n_demos and n_test must be at least 1")
    return p


def _trial_jobs(
    p: Preset,
    seed: int,
    config: TrialConfig,
    paper_strategies: tuple[str, ...],
    test_contexts: np.ndarray,
    pool_path: str,
) -> list[TrialJob]:
    """``p.n_trials`` trials of every strategy, in ``config`` and in the paper's configuration
    (``paper_strategies``), all tested on the same contexts with the same placement noise."""
    paper_config = replace(config, configuration=PAPER_CONFIGURATION)
    curve_contexts = test_contexts[: p.n_curve]
    return [
        TrialJob(s, seed * 1000 + k, pool_path, conf, test_contexts, curve_contexts, exec_seed=seed)
        for conf, names in ((config, p.strategies), (paper_config, paper_strategies))
        for s in names
        for k in range(p.n_trials)
    ]


def _assign_records(
    jobs: list[TrialJob],
    pool_key_: str,
    records: Path,
    fresh: bool,
    out: Path,
    seed: int,
    config: TrialConfig,
) -> None:
    """Give each job its cached record under ``records`` (discarded first with ``fresh``; the key
    includes the pool's, ``pool_key_``), and the first trial of each strategy in ``config`` the
    picture of its first test episode."""
    if fresh and records.exists():
        shutil.rmtree(records)
    records.mkdir(parents=True, exist_ok=True)
    for job in jobs:
        job.record = str(records / f"trial-{_trial_key(job, pool_key_)}.json")
        if job.seed == seed * 1000 and job.config is config:  # first trial: its first test episode
            job.render_first = str(out / f"episode-{job.strategy}.png")
