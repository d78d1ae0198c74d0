"""``suite.md``: learning curves and tables of the benchmark suite, from its summary.

The summary is the dict of :func:`alpromp.experiments.suite_statistics.summarise_suite` (the
runner's ``summary.json``); this module only formats it: one section pooled over tasks and one
per task, each with a figure of the learning curves and two tables.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from alpromp.experiments.report import markdown_table
from alpromp.experiments.suite_statistics import STATUSES, format_n_demos, summary_line
from alpromp.experiments.suite_success import SHORT_TEST_LEVEL, SHORT_TOLERANCE
from alpromp.plotting import new_figure, save_figure, series_label

#: Line styles of the configurations in the order of the summary's list, the headline one first.
_LINESTYLES = ("-", "--", ":", "-.")


def _configurations(summary: Mapping) -> list[str]:
    """The summary's configurations, its headline configuration first."""
    headline = summary["configuration"]
    return sorted(summary["configurations"], key=lambda c: c != headline)


def _series(summary: Mapping, curves: Mapping) -> list[tuple[str, str, dict]]:
    """``(configuration, strategy, curve)`` of a section, in the order of the report."""
    return [
        (c, s, curves[c][s])
        for c in _configurations(summary)
        for s in summary["strategies"]
        if s in curves.get(c, {})
    ]


def learning_curve_figure(path: str | Path, summary: Mapping, curves: Mapping, title: str = "") -> Path:
    """Success rate against demonstrations: the mean over trials with its bootstrap 95% band.

    One colour per strategy, one line style per configuration (the summary's headline
    configuration solid, the next, e.g. ``paper``, dashed).

    Parameters
    ----------
    path : str or Path
        PNG file to write.
    summary : mapping
        Summary of :func:`~alpromp.experiments.suite_statistics.summarise_suite`.
    curves : mapping
        ``summary["pooled"]`` or ``summary["per_task"][task]``.
    """
    sizes = summary["sizes"]
    colours = {s: f"C{i % 10}" for i, s in enumerate(summary["strategies"])}
    styles = dict(zip(_configurations(summary), _LINESTYLES * len(summary["configurations"]), strict=False))
    fig, ax = new_figure(figsize=(6.5, 4.2))
    for configuration, strategy, curve in _series(summary, curves):
        low, high = np.array(curve["ci95"], dtype=float).T
        colour = colours[strategy]
        ax.plot(
            sizes,
            curve["mean"],
            color=colour,
            linestyle=styles[configuration],
            marker="o",
            markersize=3,
            label=f"{series_label(strategy)} ({configuration})",
        )
        ax.fill_between(sizes, low, high, color=colour, alpha=0.12, linewidth=0)
    ax.set_xticks(sizes)
    ax.set_xlabel("number of demonstrations")
    ax.set_ylabel("success rate (mean over trials)")
    ax.set_ylim(-0.02, 1.02)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    return save_figure(fig, path)


def _interval(entry: Mapping, signed: bool = False) -> str:
    """``mean [low, high]`` of an entry with ``mean`` and ``ci95``."""
    f = "{:+.2f}" if signed else "{:.2f}"
    low, high = entry["ci95"]
    return f"{f.format(entry['mean'])} [{f.format(low)}, {f.format(high)}]"


def _reach(entry: Mapping, never: str) -> str:
    """``median [min, max]`` of demonstrations to reach a success rate."""
    median, low, high = (format_n_demos(entry[k], never) for k in ("median", "min", "max"))
    return f"{median} [{low}, {high}]"


def _shares(outcomes: Mapping) -> str:
    """Shares of the episodes that succeeded / failed physically / were refused."""
    total = sum(outcomes[s] for s in STATUSES)
    return " / ".join(f"{outcomes[s] / total:.2f}" for s in STATUSES)


def success_table(summary: Mapping, curves: Mapping) -> list[str]:
    return markdown_table(
        ["strategy", "configuration", *map(str, summary["sizes"])],
        [
            [series_label(s), c, *(f"{m:.2f}" for m in curve["mean"])]
            for c, s, curve in _series(summary, curves)
        ],
    )


def numbers_table(summary: Mapping, curves: Mapping, difference_sizes: Sequence[int]) -> list[str]:
    sizes, baseline = summary["sizes"], series_label(summary["baseline"])
    at = [(n, sizes.index(n)) for n in difference_sizes if n in sizes]
    never = f">{sizes[-1]}"
    rows = []
    for c, s, curve in _series(summary, curves):
        diff = curve.get("vs_baseline")
        if diff is None:
            paired = [""] * (len(at) + 1)
        else:
            paired = [
                _interval({"mean": diff["mean"][i], "ci95": diff["ci95"][i]}, signed=True) for _, i in at
            ]
            paired.append(_interval(diff["aulc"], signed=True))
        rows.append(
            [
                series_label(s),
                c,
                _interval(curve["aulc"]),
                *(_reach(curve["reach"][k], never) for k in summary["thresholds"]),
                *paired,
                _shares(curve["outcomes"]),
            ]
        )
    return markdown_table(
        [
            "strategy",
            "configuration",
            "AULC [95% CI]",
            *(f"{k} median [min, max]" for k in summary["thresholds"]),
            *(f"minus {baseline} at {n} [95% CI]" for n, _ in at),
            f"AULC minus {baseline} [95% CI]",
            "success / physical failure / refused",
        ],
        rows,
    )


def _section(
    title: str, figure: str, summary: Mapping, curves: Mapping, difference_sizes: Sequence[int]
) -> list:
    return [
        f"## {title}",
        "",
        f"![learning curves, {title}]({figure})",
        "",
        "Success rate (mean over trials) by number of demonstrations:",
        "",
        *success_table(summary, curves),
        "",
        *numbers_table(summary, curves, difference_sizes),
        "",
    ]


def perception_text(summary: Mapping) -> str:
    """The run's pose error in words (a summary without settings: the default)."""
    from alpromp.sim.executor import POSE_ERROR

    error = summary.get("settings", {}).get("pose_error")
    if error is None:
        return "Pose error: the simulator's default (`alpromp.sim.executor.POSE_ERROR`)."
    default = np.allclose(error, POSE_ERROR, rtol=0.0, atol=1e-9)
    return (
        f"Pose error (`--pose-error`): {1000 * error[0]:g} mm per axis, "
        f"{math.degrees(error[1]):g} deg of yaw (standard deviations), "
        f"{'the simulator' if default else 'not the simulator'}'s default."
    )


def _introduction(summary: Mapping) -> list[str]:
    run, best = summary["run"], summary["best"]
    thresholds = ", ".join(f"{k}: first size with success >= {t}" for k, t in summary["thresholds"].items())
    auc, share = summary["check_auc"], summary["physical_failures"]["share"]
    never = f">{summary['sizes'][-1]}"
    lines = [
        "# Benchmark suite: teaching strategies over tasks",
        "",
        f"Seed {run['seed']}. Tasks: {', '.join(f'`{t}`' for t in summary['tasks'])}. "
        f"Configurations: {', '.join(f'`{c}`' for c in summary['configurations'])}. "
        f"{summary['n_trials']} trials; learning curves at {', '.join(map(str, summary['sizes']))} "
        f"demonstrations. {perception_text(summary)}{_simulator_text(summary)}",
        "",
        "```",
        summary_line(summary),
        "```",
        "",
    ]
    if best["strategy"] is not None:
        lines.append(
            f"Best strategy (configuration `{summary['configuration']}`, pooled over tasks): "
            f"**{series_label(best['strategy'])}**, median n90 {format_n_demos(best['n90'], never)}, "
            f"AULC {best['aulc']:.3f}."
        )
    return [
        *lines,
        "",
        "Plan check as a predictor of success: ROC AUC "
        f"{'undefined (one class)' if auc is None else f'{auc:.3f}'}. Executed episodes at up to "
        f"{summary['physical_failures']['max_demos']} demonstrations that failed physically: "
        f"{'none executed' if share is None else f'{share:.1%}'}.",
        "",
        f"Reading the tables: {thresholds}, per trial (it may fall below later); median [min, max] "
        f"over trials, `{never}` when not reached within the sizes. AULC: area under "
        "the curve over the size range (1 = always successful). Differences are paired by trial "
        "(trial k of every strategy shares its first random demonstration and its test poses), their "
        f"intervals percentile-bootstrap intervals over trials ({summary['bootstrap']['n_boot']} "
        "resamples). Pooled over tasks: per trial the mean over tasks.",
        "",
    ]


def _tasks(summary: Mapping) -> list[str]:
    """The tasks' table (the runner's ``task_info``: pool, test poses, the teacher's ceiling)."""
    info = summary.get("task_info")
    if not info:
        return []
    rows = [
        [
            f"`{name}`",
            v["description"],
            f"{v['pool']['feasible']} / {v['pool']['contexts']}",
            f"{v['feasible_share']:.2f}",
            f"{v['ceiling']:.2f}",
        ]
        for name, v in info.items()
    ]
    header = ["task", "what", "pool: demonstrated / grid", "test poses feasible", "teacher's ceiling"]
    return [
        "## Tasks",
        "",
        *markdown_table(header, rows),
        "",
        "Test poses feasible: share of the random poses drawn that the teacher could demonstrate (only "
        "those are test poses). Ceiling: share of test poses at which the teacher's own demonstration, "
        "replayed with the test episode's pose error, succeeds.",
        "",
    ]


def _reasons(summary: Mapping) -> list[str]:
    """Why episodes failed or were refused (the runner's ``failure_reasons``), per configuration."""
    reasons = summary.get("failure_reasons")
    if not reasons:
        return []
    rows = [[f"`{conf}`", reason, n] for conf, counts in reasons.items() for reason, n in counts.items()]
    return [
        "## Why episodes failed",
        "",
        *markdown_table(["configuration", "outcome: reason", "episodes"], rows),
        "",
    ]


def reliability_figure(path: str | Path, calibration: Mapping) -> Path:
    """Reliability diagrams of the predicted chance of success: per size (one panel each), the
    observed success rate of each bin against its mean prediction, the diagonal for reference, and
    the bins' episode counts as the markers' labels."""
    per_size = {int(n): v for n, v in calibration["per_size"].items()}
    fig, axes = new_figure(1, len(per_size), figsize=(2.6 * len(per_size), 2.9), squeeze=False)
    for ax, (n, entry) in zip(axes[0], sorted(per_size.items()), strict=True):
        r = entry["reliability"]
        full = [i for i, c in enumerate(r["count"]) if c]
        x = [r["mean_prediction"][i] for i in full]
        y = [r["success_rate"][i] for i in full]
        ax.plot([0, 1], [0, 1], color="0.6", linewidth=0.8)
        ax.plot(x, y, marker="o", markersize=3, color="C0")
        for i, xi, yi in zip(full, x, y, strict=True):
            ax.annotate(
                f"{int(r['count'][i])}", (xi, yi), fontsize=5, xytext=(2, -6), textcoords="offset points"
            )
        ece = "nan" if entry["ece"] is None else f"{entry['ece']:.3f}"
        ax.set_title(f"{n} demos, ECE {ece}", fontsize=8)
        ax.set_xlim(-0.02, 1.02)
        ax.set_ylim(-0.02, 1.02)
        ax.set_xlabel("predicted", fontsize=7)
    axes[0][0].set_ylabel("observed success", fontsize=7)
    return save_figure(fig, path)


def _success_model(summary: Mapping, figure: str) -> list[str]:
    """The predicted chance of success: calibration per size and the stop rule."""
    model = summary.get("success_model")
    if not model:
        return []
    cal, stop = model["calibration"], model["stop"]
    rows = [
        [n, entry["n_episodes"], format_number(entry["ece"]), format_number(entry["auc"])]
        for n, entry in sorted(cal["per_size"].items(), key=lambda kv: int(kv[0]))
    ]
    by_task: dict[str, list] = {}
    for t in stop["trials"]:
        by_task.setdefault(t["task"], []).append(t)
    stop_rows = [
        [
            f"`{task}`",
            len(ts),
            format_n_demos(median_size([t["stop"] for t in ts]), "never"),
            format_n_demos(median_size([t["crossing"] for t in ts]), "never"),
            format_number(float(np.median([t["error"] for t in ts]))),
            format_number(max(t["shortfall"] for t in ts)),
        ]
        for task, ts in by_task.items()
    ]
    return [
        "## The predicted chance of success",
        "",
        f"Calibration of every test plan's `p_success` (`{summary['configuration']}`, pooled over tasks, "
        f"strategies and trials; {cal['n_bins']} bins). Headline: the worst ECE "
        f"({format_number(cal['ece'])}) and AUC ({format_number(cal['auc'])}) from {cal['min_demos']} "
        "demonstrations on.",
        "",
        *markdown_table(["demos", "episodes", "ECE", "AUC"], rows),
        "",
        f"![reliability]({figure})",
        "",
        f"Stop rule (target {stop['target']}): the first size at which the mean predicted chance over the "
        "test poses reaches the target, against the first at which the measured success does "
        f"(median over trials). Median error {format_number(stop['median_error'])} demonstrations; "
        f"{format_number(stop['share_short'])} of the trials stopped more than {SHORT_TOLERANCE:g} "
        f"below the target.{_noise_floor_text(stop)}{_confident_text(model)}",
        "",
        *markdown_table(["task", "trials", "stop", "crossing", "median error", "worst shortfall"], stop_rows),
        "",
    ]


def _simulator_text(summary: Mapping) -> str:
    """The MuJoCo version that simulated the run and the numerical libraries' (summaries from
    before they were recorded: less, or nothing)."""
    version = summary.get("mujoco_version")
    if not version:
        return ""
    others = {k: v for k, v in summary.get("versions", {}).items() if k != "mujoco"}
    libraries = f" ({', '.join(f'{k} {v}' for k, v in others.items())})" if others else ""
    return f" Simulated with MuJoCo {version}{libraries}."


def _confident_text(model: Mapping) -> str:
    """The confident stop rule's figures (summaries from before it was computed: nothing)."""
    confident = model.get("stop_confident")
    if not confident:
        return ""
    return (
        f" The confident rule (stop once the one-sided {confident['confidence']:g} lower bound of the "
        f"estimate reaches {confident['target'] - SHORT_TOLERANCE:.2f}) stopped in "
        f"{format_number(confident['share_stopped'])} of the trials, median error "
        f"{format_number(confident['median_error'])} demonstrations, "
        f"{format_number(confident['share_short'])} stopped more than {SHORT_TOLERANCE:g} below the target."
    )


def _noise_floor_text(stop: Mapping) -> str:
    """What the test poses' noise alone explains of the short stops (summaries from before it
    was computed: nothing)."""
    if stop.get("noise_floor") is None:
        return ""
    return (
        f" A rule that stopped exactly where the true success reaches the target would read short in "
        f"{format_number(stop['noise_floor'])} of the trials from the test poses' noise alone (binomial); "
        f"{format_number(stop['share_short_beyond_noise'])} of the trials are short beyond that noise "
        f"(a one-sided binomial test at {SHORT_TEST_LEVEL:g} rejects a true success of "
        f"{stop['target'] - SHORT_TOLERANCE:.2f} or more at the stop)."
    )


def format_number(value: float | None) -> str:
    return "nan" if value is None or not np.isfinite(value) else f"{value:.3f}"


def median_size(values: Sequence[int | None]) -> float:
    """Median of sizes, a None (never within the sizes) counting as infinitely late."""
    return float(np.median([math.inf if v is None else v for v in values]))


def _file_name(task: str, index: int) -> str:
    return f"learning_curves_{index}_{re.sub(r'[^A-Za-z0-9_.-]+', '_', task)}.png"


def write_suite_report(
    out_dir: str | Path, summary: Mapping, difference_sizes: Sequence[int] = (4, 8)
) -> Path:
    """Write ``suite.md`` and its PNG figures into ``out_dir``.

    Parameters
    ----------
    out_dir : str or Path
        Folder of the report (created).
    summary : mapping
        Summary of :func:`~alpromp.experiments.suite_statistics.summarise_suite` (or read back
        from its ``summary.json``).
    difference_sizes : sequence of int
        Sizes at which the tables give the paired difference to the baseline; those not among the
        summary's sizes are left out.

    Returns
    -------
    Path
        The written ``suite.md``.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    sections = [("Pooled over tasks", "learning_curves_pooled.png", summary["pooled"])]
    sections += [
        (f"Task `{task}`", _file_name(task, i), summary["per_task"][task])
        for i, task in enumerate(summary["tasks"])
    ]
    lines = _introduction(summary) + _tasks(summary) + _reasons(summary)
    if summary.get("success_model"):
        reliability_figure(out / "reliability.png", summary["success_model"]["calibration"])
        lines += _success_model(summary, "reliability.png")
    for title, figure, curves in sections:
        learning_curve_figure(out / figure, summary, curves, title.replace("`", ""))
        lines += _section(title, figure, summary, curves, difference_sizes)
    path = out / "suite.md"
    path.write_text("\n".join(lines))
    return path
