"""The documentation's generated result blocks: rendered from small synthetic summaries, the
markers of the pages, and ``alpromp experiment docs`` (no experiment is run)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from click.testing import CliRunner
from small_suite import SPEC, records_of

from alpromp.cli import main
from alpromp.experiments.results_doc import (
    BLOCKS,
    END,
    MissingSummaryError,
    check_summary,
    experiment_name,
    find_blocks,
    render_block,
    success_lines,
    update_page,
)
from alpromp.experiments.suite_statistics import episodes_from_records, summarise_suite, summary_line
from alpromp.experiments.suite_success import short_noise_floor

DOCS = Path(__file__).resolve().parents[2] / "docs"
DEMO = "alpromp experiment reproduce --quick --seed 0 --out results/demo"
SUITE = "alpromp experiment suite --quick --seed 7 --out results/small"


def _strategy(success: int, failure: int, infeasible: int, ci: tuple[float, float]) -> dict:
    n = success + failure + infeasible
    return {
        "success_rate": success / n,
        "success_rate_ci95": list(ci),
        "success": success,
        "failure": failure,
        "infeasible": infeasible,
    }


@pytest.fixture
def demo_summary() -> dict:
    """The parts of a reproduction's summary.json that its block shows."""
    return {
        "preset": "quick",
        "seed": 0,
        "source_digest": "0123456789ab",
        "settings": {"grid_step": 0.075, "n_yaw": 4, "n_trials": 3, "n_demos": 25},
        "pool": {"contexts": 168, "feasible": 160},
        "n_test_poses": 20,
        "configuration": {"name": "default"},
        "strategies": {
            "random": _strategy(58, 0, 2, (0.89, 0.99)),
            "greatest_mahalanobis": _strategy(59, 1, 0, (0.91, 1.0)),
        },
        "paper_configuration": {"random": _strategy(2, 3, 55, (0.01, 0.11))},
    }


@pytest.fixture(scope="module")
def suite_summary() -> dict:
    """The small suite of ``small_suite.py``, with the runner's task and success-model parts."""
    summary = summarise_suite(episodes_from_records(records_of(SPEC)), seed=7, n_boot=200)
    summary["line"] = summary_line(summary)
    summary["preset"] = "quick"
    summary["task_info"] = {
        t: {"pool": {"contexts": 10, "feasible": 8}, "feasible_share": 0.8, "ceiling": 0.97}
        for t in ("t1", "t2")
    }
    per_size = {
        "1": {"ece": 0.01, "auc": 0.9, "n_episodes": 16},
        "2": {"ece": None, "auc": 0.75, "n_episodes": 16},
    }
    trials = [
        {"task": "t1", "stop": 2, "crossing": 2, "error": 0, "shortfall": 0.0},
        {"task": "t1", "stop": None, "crossing": 4, "error": 4, "shortfall": 0.0},
        {"task": "t2", "stop": 1, "crossing": None, "error": 7, "shortfall": 0.2},
    ]
    summary["success_model"] = {
        "calibration": {"per_size": per_size},
        "stop": {"trials": trials, "target": 0.95},
    }
    return json.loads(json.dumps(summary))


def test_the_demo_block_shows_the_printed_lines_and_the_counts(demo_summary):
    text = render_block(DEMO, "success", demo_summary, "results/demo/summary.json")
    lines = text.splitlines()
    assert lines[0] == (
        f"*Generated from `results/demo/summary.json`, written by `{DEMO}` (source digest `0123456789ab`).*"
    )
    assert "  random                 success 0.97 [0.89, 0.99]  (58/0/2 success/failure/infeasible)" in lines
    assert "  paper: random          success 0.03 [0.01, 0.11]  (2/3/55 success/failure/infeasible)" in lines
    assert success_lines(demo_summary) == [line for line in lines if " success 0." in line]
    assert "Pool: 160 of 168 grid contexts demonstrated (7.5 cm steps, 4 yaws)" in text
    assert "| Greatest Mahalanobis | `default` | 60 | 59 | 1 | 0 | 0.98 |" in lines
    assert "| Random | `paper` | 60 | 2 | 3 | 55 | 0.03 |" in lines
    assert lines[-1] == "| all |  | 180 | 119 | 4 | 57 | 0.66 |"


def test_the_suite_blocks_hold_the_hand_computed_numbers(suite_summary):
    def block(name: str) -> str:
        return render_block(SUITE, name, suite_summary, "results/small/summary.json")

    assert "the summary records no source digest" in block("line").splitlines()[0]
    assert suite_summary["line"] in block("line")
    pooled = block("pooled")
    assert "| Greatest Mahalanobis | default | 0.81 | 1.00 | 1.00 |" in pooled  # as in suite.md
    assert "| Random | paper | 0.00 | 0.00 | 0.00 |" in pooled
    assert "| `t1` | 8 / 10 | 80% | 0.97 |" in block("tasks")
    assert "| ECE, no practice | 0.010 | nan |" in block("calibration")
    assert "| AUC, no practice | 0.900 | 0.750 |" in block("calibration")
    stop = block("stop")
    assert "| `t1` | no practice | never | 3 | 2 | 0 of 2 | 0.00 |" in stop
    assert "| `t2` | no practice | 1 | never | 7 | 1 of 1 | 0.20 |" in stop
    ceilings = block("ceilings").splitlines()
    assert ceilings[2] == "Pose error: the simulator's default (`alpromp.sim.executor.POSE_ERROR`)."
    assert "| `t2` | 8 / 10 | 80% | 0.97 |" in ceilings
    auc, physical = suite_summary["check_auc"], suite_summary["physical_failures"]
    assert ceilings[-1] == (
        f"Plan check as a predictor of success: ROC AUC {auc:.3f}; executed plans at up to "
        f"{physical['max_demos']} demonstrations that failed physically: {physical['share']:.1%}."
    )
    # a summary with the test poses' noise: two more columns
    noisy_trials = [
        {**trials, "n_test": n, "successes": k, "p_short": p}
        for trials, (n, k, p) in zip(
            suite_summary["success_model"]["stop"]["trials"],
            [(100, 99, 0.99), (None, None, None), (100, 75, 0.001)],
            strict=True,
        )
    ]
    noisy = {
        **suite_summary,
        "success_model": {
            **suite_summary["success_model"],
            "stop": {"trials": noisy_trials, "target": 0.95, "noise_floor": 0.063},
        },
    }
    noisy_stop = render_block(SUITE, "stop", noisy, "results/small/summary.json")
    floor = short_noise_floor(100)
    assert f"| `t1` | no practice | never | 3 | 2 | 0 of 2 | 0.00 | {floor:.1f} of 1 | 0 of 2 |" in noisy_stop
    assert f"| `t2` | no practice | 1 | never | 7 | 1 of 1 | 0.20 | {floor:.1f} of 1 | 1 of 1 |" in noisy_stop
    # a summary with the confident rule: a row per rule, with how many trials stopped
    confident = {
        **noisy,
        "success_model": {
            **noisy["success_model"],
            "stop_confident": {"trials": noisy_trials[:1], "target": 0.95, "confidence": 0.8},
        },
    }
    rules = render_block(SUITE, "stop", confident, "results/small/summary.json")
    assert "| task | learners | rule | stopped | stop (median) |" in rules
    assert (
        f"| `t1` | no practice | mean | 1 of 2 | never | 3 | 2 | 0 of 2 | 0.00 | {floor:.1f} of 1 |" in rules
    )
    assert (
        f"| `t1` | no practice | bound 0.8 | 1 of 1 | 2 | 2 | 0 | 0 of 1 | 0.00 | {floor:.1f} of 1 |" in rules
    )
    other = {**suite_summary, "settings": {"pose_error": [0.008, 0.05235987755982988]}}
    assert "Pose error (`--pose-error`): 8 mm per axis, 3 deg of yaw" in render_block(
        SUITE, "ceilings", other, "results/small/summary.json"
    )


def _loader(summaries: dict):
    return lambda command: (summaries[experiment_name(command)], f"{command.split()[-1]}/summary.json")


def test_rendering_a_page_twice_gives_the_same_text(demo_summary, suite_summary):
    page = "\n".join(
        [
            "# Results",
            "",
            "Prose, kept.",
            f"<!-- generated by: {DEMO} | block: success -->",
            "stale numbers 0.12",
            END,
            "",
            f"<!-- generated by: {SUITE} | block: pooled -->",
            END,
            "More prose.",
            "",
        ]
    )
    load = _loader({"reproduce": demo_summary, "suite": suite_summary})
    once = update_page(page, load)
    assert update_page(once, load) == once
    assert "stale numbers" not in once
    assert once.startswith("# Results\n\nProse, kept.\n") and once.endswith(f"{END}\nMore prose.\n")
    assert [(b.command, b.name) for b in find_blocks(once)] == [(DEMO, "success"), (SUITE, "pooled")]


def test_a_block_whose_summary_is_missing_is_kept_only_when_asked(suite_summary):
    page = "\n".join(
        [
            f"<!-- generated by: {DEMO} | block: success -->",
            "old demo numbers, kept",
            END,
            f"<!-- generated by: {SUITE} | block: line -->",
            "stale",
            END,
            "",
        ]
    )

    def load(command):
        if command == DEMO:
            raise MissingSummaryError("no summary results/demo/summary.json")
        return suite_summary, "results/small/summary.json"

    with pytest.raises(MissingSummaryError, match="no summary"):
        update_page(page, load)
    commands: list[str] = []
    kept = update_page(page, load, keep_missing=True, kept=commands)
    assert commands == [DEMO]
    assert "old demo numbers, kept" in kept and "stale" not in kept
    assert suite_summary["line"] in kept
    assert update_page(kept, load, keep_missing=True) == kept


@pytest.mark.parametrize(
    "page, message",
    [
        (f"<!-- generated by: {DEMO} | block: success -->\ntext\n", "without its end marker"),
        (
            f"<!-- generated by: {DEMO} | block: success -->\n" * 2,
            "end",
        ),
        (f"text\n{END}\n", "without a `<!-- generated by"),
        (f"<!-- generated by: {DEMO} -->\n{END}\n", "malformed marker"),
    ],
)
def test_bad_markers_are_refused(page, message):
    with pytest.raises(ValueError, match=message):
        find_blocks(page)


def test_unknown_commands_and_blocks_are_refused(demo_summary):
    with pytest.raises(ValueError, match="not a command with blocks"):
        render_block("python run.py", "success", demo_summary, "x")
    with pytest.raises(ValueError, match="no block 'pooled'.*success"):
        render_block(DEMO, "pooled", demo_summary, "x")
    with pytest.raises(ValueError, match="not a summary of"):
        render_block(DEMO, "success", {"preset": "quick"}, "x")


def test_a_summary_of_another_command_is_refused(demo_summary, suite_summary):
    check_summary("reproduce", {"quick": True, "seed": 0}, demo_summary)
    with pytest.raises(ValueError, match="seed: command 1, summary 0"):
        check_summary("reproduce", {"seed": 1}, demo_summary)
    with pytest.raises(ValueError, match="preset"):
        check_summary("reproduce", {"full": True, "seed": 0}, demo_summary)
    suite_summary = {**suite_summary, "settings": {"tasks": ["t1", "t2"], "n_trials": 2}}
    check_summary("suite", {"seed": 7, "tasks": "t1,t2", "n_trials": 2}, suite_summary)
    with pytest.raises(ValueError, match="tasks"):
        check_summary("suite", {"seed": 7, "tasks": "t1"}, suite_summary)
    suite_summary["settings"]["pose_error"] = [0.008, 0.05235987755982988]
    check_summary("suite", {"seed": 7, "pose_error": "8,3"}, suite_summary)
    with pytest.raises(ValueError, match="pose_error"):
        check_summary("suite", {"seed": 7, "pose_error": "4,3"}, suite_summary)


@pytest.mark.parametrize("name", ["results.md", "benchmark.md", "perception.md"])
def test_the_pages_blocks_are_well_formed_and_name_their_command(name):
    text = (DOCS / name).read_text()
    blocks = find_blocks(text)
    assert blocks or name != "results.md"
    lines = text.splitlines()
    for block in blocks:
        assert (experiment_name(block.command), block.name) in BLOCKS
        assert lines[block.begin + 1].startswith("*Generated from `")
        assert f"written by `{block.command}` (" in lines[block.begin + 1]


def test_the_command_renders_a_page_from_an_output_folder(tmp_path, demo_summary):
    folder = tmp_path / "demo-run"
    folder.mkdir()
    (folder / "summary.json").write_text(json.dumps(demo_summary))
    page = tmp_path / "page.md"
    page.write_text(f"Prose.\n<!-- generated by: {DEMO} | block: success -->\n{END}\n")
    runner = CliRunner()
    args = ["experiment", "docs", str(page), "--from", f"results/demo={folder}"]
    assert runner.invoke(main, [*args, "--check"]).exit_code == 1  # stale, nothing written
    assert "Pool: " not in page.read_text()
    result = runner.invoke(main, args)
    assert result.exit_code == 0, result.output
    assert "  random                 success 0.97" in page.read_text()
    result = runner.invoke(main, [*args, "--check"])
    assert result.exit_code == 0 and "up to date" in result.output
    missing = runner.invoke(
        main, ["experiment", "docs", str(page), "--from", f"results/demo={tmp_path}/none"]
    )
    assert missing.exit_code == 1
    assert "no summary" in missing.output and f"run `{DEMO}` first" in missing.output
    other_seed = page.read_text().replace("--seed 0", "--seed 3")
    page.write_text(other_seed)
    result = runner.invoke(main, args)
    assert result.exit_code == 1 and "seed: command 3, summary 0" in result.output


GENERALISATION = "alpromp experiment generalisation --pool-seed 1 --test-seed 2 --out results/generalisation"


@pytest.fixture
def generalisation_summary() -> dict:
    """The parts of a generalisation study's generalisation.json that its blocks show."""

    def rate(median, lo, hi):
        return {"success_rate": {"median": median, "min": lo, "max": hi}}

    return {
        "source_digest": "fedcba987654",
        "settings": {
            "pool_seed": 1, "test_seed": 2, "n_test": 100, "n_orders": 3,
            "ablation_at": [25, 0], "gmd_demos": 25, "grid_step": 0.075, "n_yaw": 4,
        },
        "pool": {"feasible": 160, "families": {"top": 80, "side": 80}, "grasp_modes": 7},
        "teacher": {"success_rate": 1.0},
        "ablation": {"paper": {"25": rate(0.05, 0.02, 0.14), "160": rate(0.05, 0.05, 0.05)}},
        "baselines": {},
        "curves": {"default": {"5": rate(0.9, 0.8, 0.95), "25": rate(0.99, 0.99, 0.99)}},
        "active": {"default": {"mean": 0.97, "values": [0.96, 0.97, 0.98]}},
    }  # fmt: skip


def test_generalisation_blocks_show_the_studys_cells(generalisation_summary):
    source = "results/generalisation/generalisation.json"
    ablation = render_block(GENERALISATION, "ablation", generalisation_summary, source)
    assert "160 demonstrations on a 0.075 m x 4-yaw grid" in ablation and "7 grasp modes" in ablation
    assert "| `paper`: " in ablation and "0.05 (0.02-0.14)" in ablation and "success, all demos" in ablation
    assert "fedcba987654" in ablation.splitlines()[0] and GENERALISATION in ablation.splitlines()[0]
    curves = render_block(GENERALISATION, "curves", generalisation_summary, source)
    assert "| 5 | 0.90 (0.80-0.95) |" in curves and "| 25 | 0.99 |" in curves
    active = render_block(GENERALISATION, "active", generalisation_summary, source)
    assert "| `default` | 0.97 | 0.96, 0.97, 0.98 |" in active


def test_a_generalisation_summary_of_other_seeds_is_refused(generalisation_summary):
    check_summary("generalisation", {"pool_seed": 1, "test_seed": 2}, generalisation_summary)
    with pytest.raises(ValueError, match="pool_seed: command 0, summary 1"):
        check_summary("generalisation", {"pool_seed": 0, "test_seed": 2}, generalisation_summary)


def test_the_docs_command_keeps_blocks_of_runs_not_here_when_asked(tmp_path):
    command = f"alpromp experiment reproduce --quick --seed 0 --out {tmp_path / 'absent'}"
    page = tmp_path / "page.md"
    page.write_text(f"<!-- generated by: {command} | block: success -->\nold\n{END}\n")
    refused = CliRunner().invoke(main, ["experiment", "docs", str(page)])
    assert refused.exit_code != 0 and "no summary" in refused.output
    kept = CliRunner().invoke(main, ["experiment", "docs", str(page), "--keep-missing", "--check"])
    assert kept.exit_code == 0, kept.output
    assert "up to date" in kept.output and "old" in page.read_text()
    assert f"1 blocks of 1 runs not here left as they are:\n  {command}" in kept.output
