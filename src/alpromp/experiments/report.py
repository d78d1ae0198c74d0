"""``report.md``: the figures and tables of a reproduction run, in one readable page."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from alpromp.strategies import get_strategy

PAPER = {"random": (2, 3, 5), "greatest_mahalanobis": (6, 3, 1)}
#: Test poses of the paper's protocol (its median library on the real robot).
PAPER_TEST_POSES = 10


def markdown_row(cells: list) -> str:
    return "| " + " | ".join(str(c) for c in cells) + " |"


def markdown_table(header: Sequence[str], rows: Sequence[Sequence]) -> list[str]:
    """A Markdown table's lines: the header, its rule, one line per row."""
    return [markdown_row(header), markdown_row(["---"] * len(header)), *(markdown_row(r) for r in rows)]


def _success_table(s: dict) -> list[str]:
    lines = [
        markdown_row(
            [
                "strategy",
                "success rate",
                "95% CI episodes",
                "95% CI trials",
                "minus random (paired, 95% CI)",
                "success / failure / infeasible",
                "ProMPs (median)",
                "demos on region edge",
            ]
        ),
        markdown_row(["---"] * 8),
    ]
    for name, v in s.items():
        lo, hi = v["success_rate_ci95"]
        tlo, thi = v["success_rate_trials_ci95"]
        diff = v.get("paired_difference_vs_random")
        paired = (
            "" if diff is None else f"{diff['mean']:+.2f} [{diff['ci95'][0]:+.2f}, {diff['ci95'][1]:+.2f}]"
        )
        n_promps = sorted(v["n_promps"])[(len(v["n_promps"]) - 1) // 2]
        lines.append(
            markdown_row(
                [
                    get_strategy(name).label,
                    f"{v['success_rate']:.2f}",
                    f"[{lo:.2f}, {hi:.2f}]",
                    f"[{tlo:.2f}, {thi:.2f}]",
                    paired,
                    f"{v['success']} / {v['failure']} / {v['infeasible']}",
                    n_promps,
                    f"{v['demo_boundary_share']:.0%}",
                ]
            )
        )
    return lines


def write_report(out: str | Path, summary: dict) -> Path:
    """Write ``report.md`` into ``out`` from a summary produced by
    :func:`alpromp.experiments.reproduce.reproduce`."""
    lines = [
        *_introduction(summary),
        *_paper_budget_section(summary),
        *_all_libraries_section(summary),
        *_failure_section(summary),
        *_figure_sections(summary),
    ]
    path = Path(out) / "report.md"
    path.write_text("\n".join(lines))
    return path


def _introduction(summary: dict) -> list[str]:
    """Title, the run's settings and the configuration."""
    settings, pool, region = summary["settings"], summary["pool"], summary["task_region"]
    return [
        "# Active learning of ProMPs: simulated reproduction",
        "",
        f"Preset `{summary['preset']}`, seed {summary['seed']}. Task region (base frame): "
        f"x {region['x']}, y {region['y']} m, all yaws. "
        f"Grid: {settings['grid_step']} m steps, {settings['n_yaw']} yaws; demonstration pool: "
        f"{pool['feasible']} of {pool['contexts']} grid contexts demonstrated "
        f"(grasp families {pool['families']}). "
        f"{settings['n_trials']} trials per strategy, {settings['n_demos']} demonstrations each, "
        f"{summary['n_test_poses']} random continuous test poses.",
        "",
        f"Configuration `{summary['configuration']['name']}` for every strategy "
        "(see `alpromp.configurations` and the README's ablation); the paper's method, configuration "
        "`paper`, is reported beside it for the paper's comparison.",
        "",
    ]


def _paper_budget_section(summary: dict) -> list[str]:
    """The paper's protocol: the median library on :data:`PAPER_TEST_POSES` test poses."""
    lines = [
        "## Task success at the paper's budget",
        "",
        "The paper's protocol: the median library by the validation metric, on "
        f"{PAPER_TEST_POSES} test poses (real robot in the paper: random 2/3/5, "
        "Greatest Mahalanobis 6/3/1 success/failure/infeasible).",
        "",
        markdown_row(["strategy", "median library: success / failure / infeasible", "paper (real robot)"]),
        markdown_row(["---"] * 3),
    ]
    for name, v in summary["strategies"].items():
        m = v["median_library"][f"test{PAPER_TEST_POSES}"]
        paper = "/".join(map(str, PAPER[name])) if name in PAPER else ""
        lines.append(
            markdown_row(
                [get_strategy(name).label, f"{m['success']} / {m['failure']} / {m['infeasible']}", paper]
            )
        )
    return lines


def _all_libraries_section(summary: dict) -> list[str]:
    """Every library on every test pose, the paper's configuration beside it, and the verdict."""
    lines = [
        "",
        "Beyond the paper: every library of every trial on every test pose. Episodes of one library are "
        "correlated, so the Wilson interval over pooled episodes is optimistic; the bootstrap interval "
        "over trials and the paired per-trial difference to random selection (same seeds, same test "
        "poses) are the ones to judge by.",
        "",
        *_success_table(summary["strategies"]),
    ]
    if summary.get("paper_configuration"):
        lines += [
            "",
            "The paper's method (configuration `paper`), same pool, seeds and test poses:",
            "",
            *_success_table(summary["paper_configuration"]),
        ]
    lines += [
        "",
        f"(Of the grid itself, {summary['grid_boundary_share']:.0%} of the contexts lie on the edge.)",
    ]
    if "greatest_mahalanobis_beats_random" in summary:
        lines += ["", _verdict(summary)]
    return lines


def _verdict(summary: dict) -> str:
    """Whether Greatest Mahalanobis beats random selection, judged by the paired interval."""
    s, n_demos = summary["strategies"], summary["settings"]["n_demos"]
    gm, rnd = s["greatest_mahalanobis"], s["random"]
    diff = gm["paired_difference_vs_random"]
    if diff["ci95"][0] > 0:
        verdict = "beats random selection, beyond the trial-to-trial spread"
    elif summary["greatest_mahalanobis_beats_random"]:
        verdict = "beats random selection on average, but within the trial-to-trial spread"
    else:
        verdict = "does NOT beat random selection"
    return (
        f"**Greatest Mahalanobis {verdict}** at {n_demos} demonstrations: "
        f"{gm['success_rate']:.2f} vs {rnd['success_rate']:.2f} success rate over all test episodes, "
        f"paired difference {diff['mean']:+.2f} (CI [{diff['ci95'][0]:+.2f}, {diff['ci95'][1]:+.2f}]). "
        f"Greatest Mahalanobis put {gm['demo_boundary_share']:.0%} of its demonstrations on the region's "
        f"edge (random: {rnd['demo_boundary_share']:.0%}); the failure reasons below say how the "
        "remaining plans went wrong."
    )


def _failure_section(summary: dict) -> list[str]:
    """The four most frequent reasons per strategy, and the outcome figures."""
    figs = summary["figures"]
    lines = ["", "Why episodes did not succeed (all libraries, all test poses):", ""]
    lines += [markdown_row(["strategy", "reason", "episodes"]), markdown_row(["---"] * 3)]
    for name, v in summary["strategies"].items():
        for reason, n in list(v["reasons"].items())[:4]:
            lines.append(markdown_row([get_strategy(name).label, reason, n]))
    return [
        *lines,
        "",
        f"![outcomes of the median library]({figs['outcomes_median']})",
        f"![outcomes of all libraries]({figs['outcomes_all']})",
        f"![trial-to-trial spread]({figs['spread']})",
        "",
    ]


def _figure_sections(summary: dict) -> list[str]:
    """Episodes, learning curves, the paper's qualitative figures and the run time."""
    figs = summary["figures"]
    lines = [
        "## What an episode looks like",
        "",
        "End state of the first test pose, executed by the first trial's library of each strategy "
        "(status and reason in `test_episodes.csv`):",
        "",
        *(f"![{get_strategy(n).label}]({f})" for n, f in figs.get("episodes", {}).items()),
        "",
        "## Learning curves",
        "",
        f"![success vs demonstrations]({figs['learning_curves']})",
        f"![validation metric vs demonstrations]({figs['validation_curves']})",
        "",
        "## Qualitative comparison (Figs. sampling(a) and mahal_random)",
        "",
        "Heatmaps are top-down views of the table (x away from the robot, upwards), the maximum "
        "over yaw of each utility; circles are demonstrated contexts. Least Confident, Minimum "
        "Margin and Max Entropy should concentrate on boundaries between ProMPs; the Greatest "
        "Mahalanobis Distance should drop faster under active selection than under random selection.",
        "",
    ]
    if "qualitative" in figs:
        lines.append(f"![utilities of the four strategies]({figs['qualitative']})")
    if "mahal_sequence" in figs:
        lines.append(f"![Greatest Mahalanobis heatmaps, random vs active]({figs['mahal_sequence']})")
    return [
        *lines,
        "",
        "## Feasible and infeasible regions (the paper's Fig. 3(b))",
        "",
        "An obstacle stands in the centre of the table; proposals whose object would overlap it are "
        "labelled infeasible (red crosses). High two-class entropy should lie on the boundary between "
        "the infeasible centre and the demonstrated surroundings.",
        "",
        f"![feasibility]({figs['feasibility']})",
        "",
        "## Run time",
        "",
        ", ".join(f"{k}: {v:.1f}" for k, v in summary["timing_s"].items()),
        "",
        "All numbers are in `summary.json`, `checkpoints.csv`, `test_episodes.csv` and `trials.json`.",
        "",
    ]
