"""Does a learned library generalise? Success at new object poses against demonstrations.

``alpromp experiment generalisation`` and ``benchmarks/generalisation.py`` run this study on one
demonstration pool (the teacher's demonstrations on a grid, as in :mod:`.pool`) and one set of
random continuous test poses, all executed in the simulator:

* **learning curves**: demonstrations added in random order (``n_orders`` orders), success on
  every test pose after 5, 10, 25, 50, 100 and all demonstrations, for the default and the
  paper's configuration (:mod:`alpromp.configurations`);
* **ablation**: every configuration from the paper's method to the default, one change at a
  time, at 25 and at all demonstrations, with the number of ProMPs and their purity;
* **baselines** on the same demonstrations: the nearest demonstration moved with the object
  (also with the default's plan check, falling back to the next-nearest demonstration), and
  ``movement_primitives``' contextual ProMP (:mod:`.baselines`);
* **active learning**: 25 demonstrations chosen by Greatest Mahalanobis (``n_orders`` trials);
* **ceiling**: the teacher's own success on the test poses.

Library structure: a demonstration's *grasp mode* is its grasp family with the orientation of
its grasp in the object frame, rounded to a cluster (orientations within 50 degrees of a mode's
first member). A ProMP's purity is the share of its members in its most common mode (and
family); the library's is the mean over demonstrations.
"""

from __future__ import annotations

import functools
import json
import time
from collections import Counter
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from alpromp.configurations import ABLATION, get_configuration
from alpromp.context import PlanarContextMap
from alpromp.experiments.cache import source_digest
from alpromp.experiments.parallel import parallel_map
from alpromp.experiments.pool import DemoPool, build_pool, pool_key
from alpromp.experiments.report import markdown_table
from alpromp.experiments.trials import TrialConfig, label_from_pool, plan_check, resolve_pool, run_episodes
from alpromp.learner import ActiveLearner
from alpromp.planning import PlanCheck


@dataclass(frozen=True)
class Baseline:
    """A baseline of the study (:mod:`.baselines`): its ``planner`` (``"nearest-demonstration"``
    or ``"contextual-promp"``), whether the robot checks its plans (``checks_plans``: the
    nearest demonstration's ``check``, falling back to the next-nearest) and a ``description``
    for tables."""

    planner: str
    description: str
    checks_plans: bool = False


#: The baselines by the name the study's records give them.
BASELINES = {
    "nearest-demonstration": Baseline(
        "nearest-demonstration", "the nearest demonstration moved with the object (no learning)"
    ),
    "nearest-demonstration-checked": Baseline(
        "nearest-demonstration",
        "the same, each plan checked like the default's, else the next-nearest",
        checks_plans=True,
    ),
    "contextual-promp": Baseline(
        "contextual-promp", "movement_primitives' contextual ProMP (GMM over context and weights, gmr)"
    ),
}
CURVE_CONFIGURATIONS = ("default", "paper")
#: Cosine of half the angle (50 degrees) that separates grasp modes.
_MODE_DOT = float(np.cos(np.deg2rad(25.0)))


@dataclass(frozen=True)
class Settings:
    """Size and seeds of a generalisation study (``0`` in ``curve`` / ``ablation_at`` = all)."""

    pool_seed: int = 1
    test_seed: int = 2
    grid_step: float = 0.075
    n_yaw: int = 4
    n_test: int = 100
    n_orders: int = 3
    curve: tuple[int, ...] = (5, 10, 25, 50, 100, 0)
    ablation_at: tuple[int, ...] = (25, 0)
    gmd_demos: int = 25


def grasp_modes(pool: DemoPool, object_height: float) -> list[str]:
    """Mode label per pool context (``""`` where infeasible), see the module docstring."""
    labels, reps = [], []
    context_map = PlanarContextMap(object_height)
    for context, demo, family in zip(pool.contexts, pool.demos, pool.families, strict=True):
        if demo is None:
            labels.append("")
            continue
        q = context_map.to_object_frame(demo.poses[-1], context)[0, 3:]
        for k, (fam, r) in enumerate(reps):
            if fam == family and abs(q @ r) >= _MODE_DOT:
                labels.append(f"{family}-{k}")
                break
        else:
            reps.append((family, q))
            labels.append(f"{family}-{len(reps) - 1}")
    return labels


def purity(assignments: list[int], labels: list[str]) -> float:
    """Share of demonstrations in their ProMP's most common label."""
    members: dict[int, Counter] = {}
    for a, lab in zip(assignments, labels, strict=True):
        members.setdefault(a, Counter())[lab] += 1
    return sum(c.most_common(1)[0][1] for c in members.values()) / max(len(assignments), 1)


def _learner(name: str, job: dict, seed: int) -> ActiveLearner:
    """A Greatest-Mahalanobis learner of configuration ``name`` on the study's grid."""
    settings: Settings = job["settings"]
    config = TrialConfig(
        region=job["region"],
        grid_step=settings.grid_step,
        n_yaw=settings.n_yaw,
        object_height=job["object_height"],
        configuration=name,
    )
    return config.learner("greatest_mahalanobis", seed)


def plan_check_of(name: str, world) -> PlanCheck | None:
    """The simulated robot's plan check for configuration or baseline ``name``, or None."""
    if name in BASELINES:
        from alpromp.sim import check_plan

        return functools.partial(check_plan, world=world) if BASELINES[name].checks_plans else None
    return plan_check(name, world)


def _baseline(name: str, object_height: float, check: PlanCheck | None):
    from alpromp.experiments.baselines import ContextualProMP, NearestDemonstration

    if BASELINES[name].planner == "nearest-demonstration":
        nearest = NearestDemonstration(object_height=object_height)
        return nearest, functools.partial(nearest.plan, check=check)
    contextual = ContextualProMP(object_height=object_height)
    return contextual, contextual.plan


def _execute_all(plan, tests: np.ndarray, seed: int, world, executor: dict) -> dict:
    """Success counts and failure reasons of ``plan`` (``context -> plan``) on the test poses."""
    from alpromp.experiments.reproduce import reason_category

    counts, reasons = Counter(), Counter()
    for _, _, out in run_episodes(plan, tests, seed, world, executor):
        counts[out.status] += 1
        if not out.success:
            reasons[reason_category(out.reason)] += 1
    return {
        "success": counts["success"],
        "failure": counts["failure"],
        "infeasible": counts["infeasible"],
        "success_rate": counts["success"] / len(tests),
        "reasons": dict(reasons.most_common()),
    }


def run_curve(job: dict) -> list[dict]:
    """Add the pool's feasible demonstrations in the order ``job["order"]``; evaluate at checkpoints."""
    from alpromp.sim import World

    pool = resolve_pool(job["pool"])
    settings: Settings = job["settings"]
    tests = np.asarray(job["tests"])
    name, order = job["name"], list(job["order"])
    checkpoints = sorted({len(order) if n == 0 else min(n, len(order)) for n in job["checkpoints"]})
    world = World(settings.test_seed)
    out = []
    check = plan_check_of(name, world)
    if name in BASELINES:
        for n in checkpoints:
            idx = order[:n]
            planner, plan = _baseline(name, job["object_height"], check)
            demos = [pool.demos[i] for i in idx]
            planner.fit([d.times for d in demos], [d.poses for d in demos], pool.contexts[idx])
            result = _execute_all(plan, tests, settings.test_seed, world, {})
            out.append({"name": name, "n_demos": n, **result})
        return out
    learner = _learner(name, job, 0)
    executor = dict(get_configuration(name).executor)
    families = pool.families
    t0 = time.perf_counter()
    for k, i in enumerate(order, start=1):
        learner.add_demonstration(pool.demos[i].times, pool.demos[i].poses, pool.contexts[i])
        if k not in checkpoints:
            continue
        learn_s = time.perf_counter() - t0
        plan = functools.partial(learner.plan, check=check)
        result = _execute_all(plan, tests, settings.test_seed, world, executor)
        assignments = list(learner.library_.assignments_)
        out.append(
            {
                "name": name,
                "n_demos": k,
                "n_promps": learner.library_.n_promps,
                "mode_purity": purity(assignments, [job["modes"][i] for i in order[:k]]),
                "family_purity": purity(assignments, [families[i] for i in order[:k]]),
                "learn_s": learn_s,
                **result,
            }
        )
    return out


def run_active(job: dict) -> dict:
    """One Greatest-Mahalanobis trial of ``job["n_demos"]`` demonstrations, then the test poses."""
    from alpromp.sim import World

    pool = resolve_pool(job["pool"])
    settings: Settings = job["settings"]
    learner = _learner(job["name"], job, job["seed"])
    while learner.n_demos < job["n_demos"]:
        label_from_pool(learner, pool, learner.propose()[0])
    world = World(settings.test_seed)
    executor = dict(get_configuration(job["name"]).executor)
    plan = functools.partial(learner.plan, check=plan_check_of(job["name"], world))
    result = _execute_all(plan, np.asarray(job["tests"]), settings.test_seed, world, executor)
    return {"name": job["name"], "seed": job["seed"], "n_promps": learner.library_.n_promps, **result}


def run_teacher(job: dict) -> dict:
    """The teacher's own success on the test poses (the ceiling)."""
    from alpromp.sim import InfeasibleContextError, Teacher

    teacher = Teacher(seed=job["seed"])
    success = 0
    for ctx in np.asarray(job["tests"]):
        try:
            teacher.demonstrate(ctx)
            success += 1
        except InfeasibleContextError:
            pass
    return {"success": success, "success_rate": success / len(job["tests"])}


def _median_range(values: list[float]) -> dict:
    v = np.asarray(values, dtype=float)
    return {"median": float(np.median(v)), "min": float(v.min()), "max": float(v.max()), "values": v.tolist()}


def run_generalisation(
    out_dir: str | Path,
    settings: Settings | None = None,
    n_jobs: int = -1,
    progress: bool = True,
    cache_dir: str | Path | None = None,
) -> dict:
    """Run the study; writes ``generalisation.json``, ``generalisation.md`` and a figure to ``out_dir``."""
    from alpromp.experiments.reproduce import sim_region
    from alpromp.sim.world import OBJECT_HEIGHT

    s = settings or Settings()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    cache = Path(cache_dir) if cache_dir is not None else out / "cache"
    region = sim_region()
    t0 = time.perf_counter()
    pool = build_pool(region, s.grid_step, s.n_yaw, s.pool_seed, cache, n_jobs, progress=progress)
    pool_path = str(cache / f"pool-{pool_key(region, s.grid_step, s.n_yaw, s.pool_seed)[0]}.h5")
    modes = grasp_modes(pool, OBJECT_HEIGHT)
    tests = region.sample(s.n_test, np.random.default_rng([s.test_seed, 777]))
    common = {
        "pool": pool_path,
        "settings": s,
        "tests": tests,
        "region": region.to_dict(),
        "object_height": OBJECT_HEIGHT,
        "modes": modes,
    }
    jobs = _study_jobs(s, np.flatnonzero(pool.feasible), common)
    results = parallel_map(_run_job, jobs, n_jobs, desc="generalisation", progress=progress)
    rows = [r for (kind, _), res in zip(jobs, results, strict=True) if kind == "curve" for r in res]
    active = [res for (kind, _), res in zip(jobs, results, strict=True) if kind == "active"]
    summary = _study_summary(s, pool, modes, rows, active, results[-1], time.perf_counter() - t0)
    summary["source_digest"] = source_digest()
    _curves_figure(out / "generalisation_curves.png", summary, s)
    with open(out / "generalisation.json", "w") as f:
        json.dump(summary, f, indent=2)
    (out / "generalisation.md").write_text(markdown_report(summary))
    return summary


def _study_jobs(s: Settings, feasible: np.ndarray, common: dict) -> list[tuple[str, dict]]:
    """The study's jobs: every configuration and baseline on ``s.n_orders`` random orders of the
    pool's ``feasible`` demonstrations ("curve"), Greatest-Mahalanobis trials ("active") and,
    last, the teacher's own demonstrations of the test poses ("teacher")."""
    orders = [
        np.random.default_rng([s.test_seed, k]).permutation(feasible).tolist() for k in range(s.n_orders)
    ]
    curve_jobs = []
    for name in (*ABLATION, *BASELINES):
        checkpoints = s.curve if name in CURVE_CONFIGURATIONS else s.ablation_at
        for k, order in enumerate(orders):
            curve_jobs.append(
                {**common, "name": name, "order": order, "order_index": k, "checkpoints": checkpoints}
            )
    active_jobs = [
        {**common, "name": name, "seed": k, "n_demos": s.gmd_demos}
        for name in CURVE_CONFIGURATIONS
        for k in range(s.n_orders)
    ]
    jobs = [("curve", j) for j in curve_jobs] + [("active", j) for j in active_jobs]
    jobs.append(("teacher", {"tests": common["tests"], "seed": s.test_seed + 1000}))
    return jobs


def _sizes(spec: tuple[int, ...], n_all: int) -> list[int]:
    """Numbers of demonstrations of a checkpoint list (0 = all ``n_all``), capped and sorted."""
    return sorted({n_all if n == 0 else min(n, n_all) for n in spec})


def _study_summary(
    s: Settings, pool, modes: list, rows: list[dict], active: list[dict], teacher: dict, wall_s: float
) -> dict:
    """Median and range over orders per configuration and size, and the headline numbers
    (``wall_s``: the study's run time)."""
    n_all = int(pool.feasible.sum())

    def summary_of(name: str, n: int) -> dict:
        mine = [r for r in rows if r["name"] == name and r["n_demos"] == n]
        out_ = {"success_rate": _median_range([r["success_rate"] for r in mine])}
        if mine and "n_promps" in mine[0]:
            out_["n_promps"] = _median_range([r["n_promps"] for r in mine])
            out_["mode_purity"] = _median_range([r["mode_purity"] for r in mine])
            out_["family_purity"] = _median_range([r["family_purity"] for r in mine])
        out_["reasons"] = dict(sum((Counter(r["reasons"]) for r in mine), Counter()).most_common(4))
        return out_

    curve_ns, ablation_ns = _sizes(s.curve, n_all), _sizes(s.ablation_at, n_all)
    summary = {
        "settings": asdict(s),
        "pool": {
            "feasible": n_all,
            "contexts": int(len(pool.contexts)),
            "families": dict(Counter(f for f in pool.families if f)),
            "grasp_modes": len({m for m in modes if m}),
        },
        "teacher": teacher,
        "curves": {name: {str(n): summary_of(name, n) for n in curve_ns} for name in CURVE_CONFIGURATIONS},
        "ablation": {name: {str(n): summary_of(name, n) for n in ablation_ns} for name in ABLATION},
        "baselines": {name: {str(n): summary_of(name, n) for n in ablation_ns} for name in BASELINES},
        "active": {
            name: _median_range([a["success_rate"] for a in active if a["name"] == name])
            | {"mean": float(np.mean([a["success_rate"] for a in active if a["name"] == name]))}
            for name in CURVE_CONFIGURATIONS
        },
        "rows": rows,
        "active_trials": active,
        "wall_s": wall_s,
    }
    summary["headline"] = {
        "all_demos_success": float(
            np.mean([r["success_rate"] for r in rows if r["name"] == "default" and r["n_demos"] == n_all])
        ),
        "gmd25_success": summary["active"]["default"]["mean"],
        "paper_all_demos_success": float(
            np.mean([r["success_rate"] for r in rows if r["name"] == "paper" and r["n_demos"] == n_all])
        ),
        "n_promps_all": int(summary["ablation"]["default"][str(n_all)]["n_promps"]["median"]),
    }
    return summary


def _curves_figure(path: Path, summary: dict, s: Settings) -> None:
    """The learning curves of the configurations: median and range over orders."""
    from alpromp import plotting

    sizes = _sizes(s.curve, summary["pool"]["feasible"])
    curves = {
        name: {
            "x": sizes,
            "median": [summary["curves"][name][str(n)]["success_rate"]["median"] for n in sizes],
            "low": [summary["curves"][name][str(n)]["success_rate"]["min"] for n in sizes],
            "high": [summary["curves"][name][str(n)]["success_rate"]["max"] for n in sizes],
        }
        for name in CURVE_CONFIGURATIONS
    }
    plotting.learning_curves(
        path,
        curves,
        "success rate on new object poses",
        f"random demonstrations (median and range over {s.n_orders} orders)",
    )


def _run_job(job: tuple[str, dict]):
    kind, spec = job
    return {"curve": run_curve, "active": run_active, "teacher": run_teacher}[kind](spec)


def _cell(entry: dict, key: str, fmt: str = "{:.2f}") -> str:
    if key not in entry:
        return ""
    v = entry[key]
    if v["min"] == v["max"]:
        return fmt.format(v["median"])
    return f"{fmt.format(v['median'])} ({fmt.format(v['min'])}-{fmt.format(v['max'])})"


def markdown_report(summary: dict) -> str:
    """The study's tables as Markdown (median and range over demonstration orders)."""
    s = summary["settings"]
    lines = [
        "# Generalisation to new object poses",
        "",
        study_description(summary),
        "",
        "## Ablation: from the paper's method to the default, one change at a time",
        "",
        *ablation_table(summary),
        "",
        "## Learning curves (random demonstrations)",
        "",
        *curve_table(summary),
        "",
        "![learning curves](generalisation_curves.png)",
        "",
        f"## {s['gmd_demos']} demonstrations chosen by Greatest Mahalanobis",
        "",
        *active_table(summary),
        "",
    ]
    return "\n".join(lines)


def study_description(summary: dict) -> str:
    """One paragraph on the study's pool, test poses and ceiling (Markdown)."""
    s = summary["settings"]
    return (
        f"Pool seed {s['pool_seed']}: {summary['pool']['feasible']} demonstrations on a {s['grid_step']} m x "
        f"{s['n_yaw']}-yaw grid (families {summary['pool']['families']}, {summary['pool']['grasp_modes']} "
        f"grasp modes). {s['n_test']} random continuous test poses (test seed {s['test_seed']}), executed "
        f"in the simulator. Cells: median (range) over {s['n_orders']} random demonstration orders. The "
        f"teacher's own success on the test poses (the ceiling): {summary['teacher']['success_rate']:.2f}."
    )


def ablation_table(summary: dict) -> list[str]:
    """The ablation's and the baselines' success, ProMP count and mode purity (Markdown lines)."""
    s = summary["settings"]
    n_all = summary["pool"]["feasible"]
    at = [str(n_all if n == 0 else min(n, n_all)) for n in s["ablation_at"]]
    heads = [f"{'all' if n == str(n_all) else n} demos" for n in at]
    header = [
        "configuration",
        *(f"success, {h}" for h in heads),
        *(f"ProMPs, {h}" for h in heads),
        f"mode purity, {heads[-1]}",
    ]
    rows = []
    for name, per_n in {**summary["ablation"], **summary["baselines"]}.items():
        label = (
            get_configuration(name).description
            if name in ABLATION
            else f"baseline: {BASELINES[name].description}"
        )
        cells = [_cell(per_n.get(n, {}), "success_rate") for n in at]
        cells += [_cell(per_n.get(n, {}), "n_promps", "{:.0f}") for n in at]
        cells.append(_cell(per_n.get(at[-1], {}), "mode_purity"))
        rows.append([f"`{name}`: {label}", *cells])
    return markdown_table(header, rows)


def curve_table(summary: dict) -> list[str]:
    """Success against the number of random demonstrations, per configuration (Markdown lines)."""
    first = next(iter(summary["curves"].values()))
    rows = [[n, *(_cell(c[n], "success_rate") for c in summary["curves"].values())] for n in first]
    return markdown_table(["demonstrations", *(f"`{n}`" for n in summary["curves"])], rows)


def active_table(summary: dict) -> list[str]:
    """Success of the libraries of demonstrations chosen by Greatest Mahalanobis (Markdown lines)."""
    rows = [
        [f"`{name}`", f"{v['mean']:.2f}", ", ".join(f"{x:.2f}" for x in v["values"])]
        for name, v in summary["active"].items()
    ]
    return markdown_table(["configuration", "mean success", "per trial"], rows)
