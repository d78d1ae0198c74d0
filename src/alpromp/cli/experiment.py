"""``alpromp experiment ...``: the paper's experiments in simulation."""

from __future__ import annotations

import json
import os
import time

import click


def _out_option(default: str):
    return click.option(
        "--out",
        "out_dir",
        default=default,
        show_default=True,
        type=click.Path(file_okay=False),
        help="Output folder.",
    )


@click.group(name="experiment")
def group() -> None:
    """Reproduce the paper's experiments in the simulated KUKA grasping world."""


@group.command()
@click.option("--quick", is_flag=True, help="Small run, minutes on 2 cores (default).")
@click.option("--full", is_flag=True, help="Paper-scale run: ~700-context pool, 10 trials per strategy.")
@click.option("--seed", default=0, show_default=True, help="Seed of everything (pool, trials, test poses).")
@_out_option("results/reproduce")
@click.option("--jobs", "n_jobs", default=-1, show_default=True, help="Parallel processes (-1 = all cores).")
@click.option(
    "--scheduler", default=None, help="Address of a Dask scheduler (tcp://host:port) to run trials on."
)
@click.option(
    "--cache",
    "cache_dir",
    default=None,
    type=click.Path(file_okay=False),
    help="Where the demonstration pool is cached (default: OUT/cache).",
)
@click.option(
    "--trials", "n_trials", type=click.IntRange(min=1), default=None, help="Override: trials per strategy."
)
@click.option(
    "--test-poses", "n_test", type=click.IntRange(min=1), default=None, help="Override: number of test poses."
)
@click.option(
    "--strategies", default=None, help="Override: comma-separated strategy names (of alpromp.strategies)."
)
@click.option(
    "--configuration",
    default=None,
    help="Named configuration of every strategy (default: 'default'; 'paper' is the paper's method; "
    "see alpromp.configurations). The paper's configuration also runs random and Greatest Mahalanobis.",
)
@click.option(
    "--fresh", is_flag=True, help="Rerun every trial instead of reusing finished ones from the cache."
)
@click.option("--quiet", is_flag=True, help="No progress bars.")
def reproduce(
    quick,
    full,
    seed,
    out_dir,
    n_jobs,
    scheduler,
    cache_dir,
    n_trials,
    n_test,
    strategies,
    configuration,
    fresh,
    quiet,
):
    """Run the reproduction and write summary.json, report.md, CSVs and figures to OUT."""
    if quick and full:
        raise click.UsageError("--quick and --full exclude each other: choose one")
    preset = "full" if full else "quick"
    os.environ.setdefault("MUJOCO_GL", "egl")
    from alpromp.experiments.reproduce import reproduce as run

    overrides = {}
    if n_trials is not None:
        overrides["n_trials"] = n_trials
    if n_test is not None:
        overrides["n_test"] = n_test
        overrides["n_curve"] = min(n_test, 10 if preset == "quick" else 30)
    if configuration is not None:
        overrides["configuration"] = configuration
    if strategies is not None:
        overrides["strategies"] = _names(strategies, "strategies", False, noun="strategy")
    start = time.perf_counter()
    try:
        summary = run(
            out_dir, preset, seed, n_jobs, scheduler, cache_dir, progress=not quiet, fresh=fresh, **overrides
        )
    except ValueError as exc:
        raise click.ClickException(str(exc)) from None
    except OSError as exc:
        raise click.ClickException(f"cannot write the results: {exc}") from None
    click.echo(f"wrote {out_dir}/report.md and summary.json in {time.perf_counter() - start:.0f} s")
    from alpromp.experiments.results_doc import success_lines

    for line in success_lines(summary):
        click.echo(line)
    if "greatest_mahalanobis_beats_random" in summary:
        click.echo(
            json.dumps({"greatest_mahalanobis_beats_random": summary["greatest_mahalanobis_beats_random"]})
        )


@group.command()
@click.option("--pool-seed", default=1, show_default=True, help="Seed of the teacher's demonstration pool.")
@click.option("--test-seed", default=2, show_default=True, help="Seed of the test poses and demo orders.")
@click.option("--test-poses", "n_test", type=click.IntRange(min=1), default=100, show_default=True)
@click.option(
    "--orders",
    "n_orders",
    type=click.IntRange(min=1),
    default=3,
    show_default=True,
    help="Demonstration orders.",
)
@_out_option("results/generalisation")
@click.option("--jobs", "n_jobs", default=-1, show_default=True, help="Parallel processes (-1 = all cores).")
@click.option("--quiet", is_flag=True, help="No progress bars.")
def generalisation(pool_seed, test_seed, n_test, n_orders, out_dir, n_jobs, quiet):
    """Success at new object poses against demonstrations: curves, ablation, baselines."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    from alpromp.experiments.generalisation import Settings, run_generalisation

    settings = Settings(pool_seed=pool_seed, test_seed=test_seed, n_test=n_test, n_orders=n_orders)
    start = time.perf_counter()
    summary = run_generalisation(out_dir, settings, n_jobs=n_jobs, progress=not quiet)
    click.echo(f"wrote {out_dir}/generalisation.md in {time.perf_counter() - start:.0f} s")
    click.echo(json.dumps(summary["headline"]))


@group.command()
@click.option("--quick", is_flag=True, help="The quick preset (default): 10 trials, 100 test poses per task.")
@click.option(
    "--full", is_flag=True, help="Every strategy, 30 trials, 200 test poses, a finer grid (use Dask)."
)
@click.option("--seed", default=0, show_default=True, help="Seed of everything (pools, test poses, trials).")
@click.option("--tasks", default=None, help="Comma-separated tasks (default: every task of the preset).")
@click.option("--strategies", default=None, help="Comma-separated strategies of the default configuration.")
@click.option(
    "--paper-strategies",
    default=None,
    help="Comma-separated strategies also run in the paper's configuration ('' for none).",
)
@click.option(
    "--practice-strategies",
    default=None,
    help="Comma-separated strategies also run with practice trials, as NAME+practice ('' for none).",
)
@click.option(
    "--practice-per-size",
    type=click.IntRange(min=1),
    default=None,
    help="Practice trials before each evaluation of a NAME+practice learner (default 5).",
)
@click.option("--trials", "n_trials", type=click.IntRange(min=1), default=None, help="Trials per strategy.")
@click.option("--test-poses", "n_test", type=click.IntRange(min=1), default=None, help="Test poses per task.")
@click.option(
    "--n-initial",
    type=click.IntRange(min=1),
    default=None,
    help="Demonstrations chosen at random before a strategy chooses (default 1).",
)
@click.option("--sizes", default=None, help="Comma-separated numbers of demonstrations to evaluate at.")
@click.option(
    "--grid-step",
    type=click.FloatRange(min=0.01),
    default=None,
    help="Grid step (m) of the pool and candidates.",
)
@click.option("--yaws", "n_yaw", type=click.IntRange(min=1), default=None, help="Yaws per grid position.")
@click.option(
    "--pose-error",
    default=None,
    metavar="MM,DEG",
    help="Standard deviations of the perceived pose's error, millimetres per axis and degrees of yaw, "
    "for the teacher's placements and every episode (default: the simulator's, 4,3).",
)
@_out_option("results/suite")
@click.option("--jobs", "n_jobs", default=-1, show_default=True, help="Parallel processes (-1 = all cores).")
@click.option("--scheduler", default=None, help="Address of a Dask scheduler (tcp://host:port).")
@click.option(
    "--cache", "cache_dir", default=None, type=click.Path(file_okay=False), help="Default: OUT/cache."
)
@click.option("--fresh", is_flag=True, help="Rerun every trial instead of reusing finished ones.")
@click.option("--quiet", is_flag=True, help="No progress bars.")
def suite(
    quick,
    full,
    seed,
    tasks,
    strategies,
    paper_strategies,
    practice_strategies,
    practice_per_size,
    n_trials,
    n_test,
    n_initial,
    sizes,
    grid_step,
    n_yaw,
    pose_error,
    out_dir,
    n_jobs,
    scheduler,
    cache_dir,
    fresh,
    quiet,
):
    """The low-data benchmark over the task suite; the last line printed is machine-readable."""
    if quick and full:
        raise click.UsageError("--quick and --full exclude each other: choose one")
    os.environ.setdefault("MUJOCO_GL", "egl")
    from alpromp.experiments.suite import pose_error_from_text, run_suite

    overrides = {
        "n_trials": n_trials,
        "n_test": n_test,
        "n_initial": n_initial,
        "grid_step": grid_step,
        "n_yaw": n_yaw,
        "practice_per_size": practice_per_size,
    }
    overrides = {k: v for k, v in overrides.items() if v is not None}
    for key, value, allow_empty in (
        ("tasks", tasks, False),
        ("strategies", strategies, False),
        ("paper_strategies", paper_strategies, True),
        ("practice_strategies", practice_strategies, True),
    ):
        if value is not None:
            overrides[key] = _names(value, key, allow_empty)
    if sizes is not None:
        try:
            overrides["sizes"] = tuple(int(v) for v in _names(sizes, "sizes", False))
        except ValueError:
            raise click.BadParameter("give whole numbers, e.g. 1,2,4,8", param_hint="--sizes") from None
    if pose_error is not None:
        try:
            overrides["pose_error"] = pose_error_from_text(pose_error)
        except ValueError as exc:
            raise click.BadParameter(str(exc), param_hint="--pose-error") from None
    try:
        summary = run_suite(
            out_dir,
            "full" if full else "quick",
            seed,
            n_jobs,
            scheduler,
            cache_dir,
            not quiet,
            fresh,
            **overrides,
        )
    except ValueError as exc:
        raise click.ClickException(str(exc)) from None
    except OSError as exc:
        raise click.ClickException(f"cannot write the results: {exc}") from None
    click.echo(f"wrote {out_dir}/suite.md and summary.json")
    click.echo(summary["line"])


def _suite_records(out: str) -> dict:
    """A finished suite's ``episodes.json`` (``trials`` and ``tests``), or a clear error."""
    from pathlib import Path

    path = Path(out) / "episodes.json"
    if not path.is_file():
        raise click.ClickException(f"{out}: no episodes.json (the records of `alpromp experiment suite`)")
    return json.loads(path.read_text(encoding="utf-8"))


@group.command()
@click.argument("out", type=click.Path(exists=True, file_okay=False))
@click.option("--configuration", default="default", show_default=True, help="Whose learners to analyse.")
@click.option("--json", "as_json", is_flag=True, help="Print the rows as JSON.")
def failures(out: str, configuration: str, as_json: bool) -> None:
    """What could predict the physical failures of a suite's executed plans (OUT: a suite's
    output folder, with its episodes.json): per task and band of demonstrations, the failure
    share, the AUC of the plan's confidence, of the distance to the nearest demonstration and of
    the predicted chance of success, and how much the failures concentrate on test poses."""
    from alpromp.experiments.suite_failures import failure_predictability, failure_table

    rows = failure_predictability(_suite_records(out), configuration)
    if not rows:
        raise click.ClickException(f"{out}: no executed plans of configuration {configuration!r}")
    click.echo(json.dumps(rows) if as_json else "\n".join(failure_table(rows)))


@group.command("practice-rates")
@click.argument("out", type=click.Path(exists=True, file_okay=False))
@click.option("--configuration", default="default", show_default=True, help="Whose learners to analyse.")
@click.option("--json", "as_json", is_flag=True, help="Print the rows as JSON.")
def practice_rates(out: str, configuration: str, as_json: bool) -> None:
    """Per size, how often a suite's executed practice plans succeeded beside its checked test
    plans (OUT: the suite's output folder, with its episodes.json), pooled over the practising
    trials."""
    from alpromp.experiments.report import markdown_table
    from alpromp.experiments.suite_report import format_number
    from alpromp.experiments.suite_success import practice_against_tests

    try:
        rows = practice_against_tests(_suite_records(out)["trials"], configuration)
    except ValueError as exc:
        raise click.ClickException(f"{out}: {exc}") from None
    if not rows:
        raise click.ClickException(f"{out}: no practising trials of configuration {configuration!r}")
    if as_json:
        click.echo(json.dumps(rows))
        return
    header = ["demos", "practice plans executed", "their success", "test plans executed", "their success"]
    table = [
        [
            r["n_demos"],
            r["practice_executed"],
            format_number(r["practice_rate"]),
            r["test_executed"],
            format_number(r["test_rate"]),
        ]
        for r in rows
    ]
    click.echo("\n".join(markdown_table(header, table)))


@group.command("stop-noise")
@click.argument("out", type=click.Path(exists=True, file_okay=False))
@click.option(
    "--test-poses",
    "n_tests",
    default="50,100",
    show_default=True,
    metavar="N,N,...",
    help="Comma-separated numbers of test poses: the first N of every trial's.",
)
@click.option(
    "--confidence",
    "confidences",
    default="mean",
    show_default=True,
    metavar="C,C,...",
    help="Comma-separated stop rules: `mean` (the estimate reaches the target) or a confidence in "
    "[0.5, 1) (its lower bound does; the learner's stop_confidence).",
)
@click.option("--configuration", default="default", show_default=True, help="Whose learners to analyse.")
@click.option("--json", "as_json", is_flag=True, help="Print the rows as JSON.")
def stop_noise(out: str, n_tests: str, confidences: str, configuration: str, as_json: bool) -> None:
    """The stop rule of a suite (OUT: its output folder, with its episodes.json) on the first N
    test poses of every trial, without and with practice trials, for each rule: its median error,
    the share of trials stopped, the share stopped short, the share the test poses' noise alone
    would give, and the share short beyond that noise."""
    from alpromp.experiments.report import markdown_table
    from alpromp.experiments.suite_report import format_number
    from alpromp.experiments.suite_success import stop_rule_by_test_poses

    try:
        ns = [int(v) for v in n_tests.split(",")]
    except ValueError:
        raise click.BadParameter(f"give whole numbers such as 50,100, not {n_tests!r}") from None
    try:
        rules = [None if v.strip() == "mean" else float(v) for v in confidences.split(",")]
    except ValueError:
        raise click.BadParameter(f"give `mean` or numbers such as 0.8,0.9, not {confidences!r}") from None
    records = _suite_records(out)["trials"]
    rows = []
    for practice in (False, True):
        for confidence in rules:
            try:
                for row in stop_rule_by_test_poses(records, ns, configuration, practice, confidence):
                    if row["trials"]:
                        rows.append({"practice": practice, "confidence": confidence, **row})
            except ValueError as exc:
                raise click.ClickException(f"{out}: {exc}") from None
    if not rows:
        raise click.ClickException(f"{out}: no trials of configuration {configuration!r}")
    if as_json:
        click.echo(json.dumps(rows))
        return
    header = [
        "learners",
        "rule",
        "test poses",
        "trials",
        "median error",
        "stopped",
        "short",
        "short from noise alone",
        "short beyond noise",
    ]
    table = [
        [
            "practice" if r["practice"] else "no practice",
            "mean" if r["confidence"] is None else f"lower bound {r['confidence']:g}",
            r["n_test"],
            r["trials"],
            format_number(r["median_error"]),
            format_number(r["share_stopped"]),
            format_number(r["share_short"]),
            format_number(r["noise_floor"]),
            format_number(r["share_short_beyond_noise"]),
        ]
        for r in rows
    ]
    click.echo("\n".join(markdown_table(header, table)))


@group.command()
@click.argument("pages", nargs=-1, required=True, type=click.Path(dir_okay=False, exists=True))
@click.option(
    "--from",
    "sources",
    multiple=True,
    metavar="OUT=DIR",
    help="Read the summary of the commands with --out OUT from DIR instead (repeatable).",
)
@click.option("--check", is_flag=True, help="Write nothing; fail if a page's blocks are not up to date.")
@click.option(
    "--keep-missing",
    is_flag=True,
    help="Leave the blocks whose summary is not here as they are (render a new run's blocks only).",
)
def docs(pages, sources, check, keep_missing):
    """Render the generated blocks of PAGES (docs/results.md) from the experiments' summary.json.

    A block lies between `<!-- generated by: COMMAND | block: NAME -->` and
    `<!-- end generated -->`; it is rendered from the summary.json in COMMAND's --out folder
    (alpromp.experiments.results_doc). The prose around the blocks is left as it is.
    """
    from pathlib import Path

    from alpromp.experiments.results_doc import update_page

    folders = {}
    for item in sources:
        out, sep, folder = item.partition("=")
        if not sep or not out or not folder:
            raise click.BadParameter(f"give OUT=DIR, not {item!r}", param_hint="--from")
        folders[os.path.normpath(out)] = folder
    stale = []
    for page in map(Path, pages):
        text = page.read_text()
        try:
            kept: list[str] = []
            new = update_page(text, lambda command: _load_summary(command, folders), keep_missing, kept)
        except ValueError as exc:
            raise click.ClickException(f"{page}: {exc}") from None
        if kept:
            runs = sorted(set(kept))
            click.echo(f"{page}: {len(kept)} blocks of {len(runs)} runs not here left as they are:")
            click.echo("\n".join(f"  {command}" for command in runs))
        if new == text:
            click.echo(f"{page}: up to date")
        elif check:
            stale.append(str(page))
        else:
            page.write_text(new)
            click.echo(f"{page}: blocks rendered")
    if stale:
        raise click.ClickException(
            f"not up to date: {', '.join(stale)} (run `alpromp experiment docs` on them)"
        )


def _load_summary(command: str, folders: dict) -> tuple[dict, str]:
    """The summary.json written by ``command`` (an ``alpromp experiment`` line of a page), checked
    against the command's preset, seed and settings, and its path as the page names it."""
    import shlex
    from pathlib import Path

    from alpromp.experiments.results_doc import (
        MissingSummaryError,
        check_summary,
        experiment_name,
        summary_file,
    )

    experiment = experiment_name(command)
    try:
        ctx = group.commands[experiment].make_context(experiment, shlex.split(command)[3:])
    except (click.ClickException, ValueError) as exc:
        message = exc.format_message() if isinstance(exc, click.ClickException) else str(exc)
        raise ValueError(f"`{command}`: {message}") from None
    out = os.path.normpath(ctx.params["out_dir"])
    name = summary_file(experiment)
    path = Path(folders.get(out, out)) / name
    if not path.is_file():
        raise MissingSummaryError(f"no summary {path}: run `{command}` first (or pass --from {out}=DIR)")
    try:
        summary = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path}: unreadable summary ({exc})") from None
    try:
        check_summary(experiment, ctx.params, summary)
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}; `{command}`") from None
    return summary, f"{Path(out).as_posix()}/{name}"


def _names(value: str, option: str, allow_empty: bool, noun: str = "name") -> tuple[str, ...]:
    """The comma-separated names of ``--option`` (none only if ``allow_empty``)."""
    names = tuple(v.strip() for v in value.split(",") if v.strip())
    if not names and not allow_empty:
        raise click.BadParameter(f"give at least one {noun}", param_hint=f"--{option.replace('_', '-')}")
    return names
