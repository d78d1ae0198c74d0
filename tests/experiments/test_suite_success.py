"""Calibration per size and the stop rule of the suite, on records computed by hand."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from click.testing import CliRunner

from alpromp.cli import main
from alpromp.experiments.suite_success import (
    SHORT_TOLERANCE,
    calibration_by_size,
    practice_against_tests,
    region_success,
    short_noise_floor,
    stop_rule_by_test_poses,
    stop_rule_errors,
)


def record(task, strategy, trial, sizes, configuration="default"):
    """``sizes``: {n_demos: (statuses, p_success)}."""
    return {
        "task": task,
        "configuration": configuration,
        "strategy": strategy,
        "trial": trial,
        "sizes": [{"n_demos": n, "status": s, "p_success": p} for n, (s, p) in sizes.items()],
    }


S, F, I = "success", "failure", "infeasible"


def test_calibration_pools_tasks_and_takes_the_worst_size_from_four_on():
    records = [
        record(
            "a", "random", 0, {2: ([S, F], [0.9, 0.9]), 4: ([S, S], [0.95, 0.95]), 6: ([S, I], [1.0, 0.0])}
        ),
        record(
            "b", "random", 0, {2: ([S, S], [0.9, 0.9]), 4: ([S, F], [0.95, 0.95]), 6: ([S, S], [1.0, 1.0])}
        ),
        record("a", "random", 0, {4: ([F, F], [0.0, 0.0])}, configuration="paper"),  # ignored
    ]
    cal = calibration_by_size(records)
    # size 4: four predictions 0.95 in one bin, observed 3/4: ECE |0.75 - 0.95| = 0.2
    assert cal["per_size"][4]["ece"] == pytest.approx(0.2) and cal["per_size"][4]["n_episodes"] == 4
    assert cal["per_size"][4]["auc"] == 0.5  # one predicted value for both outcomes
    # size 6: perfect predictions
    assert cal["per_size"][6]["ece"] == pytest.approx(0.0) and cal["per_size"][6]["auc"] == 1.0
    # size 2 (below min_demos) is reported, not in the headline: |0.75 - 0.9| = 0.15 < 0.2
    assert cal["per_size"][2]["ece"] == pytest.approx(0.15)
    assert cal["ece"] == pytest.approx(0.2) and cal["auc"] == 0.5  # the worst of sizes 4 and 6


def test_stop_rule_error_and_shortfall():
    records = [
        # estimate reaches 0.95 at 4, success at 6: error 2, shortfall 0.95 - 0.5
        record("a", "gmd", 0, {2: ([S, F], [0.5, 0.5]), 4: ([S, F], [0.95, 0.95]), 6: ([S, S], [1, 1])}),
        # both at 4: error 0
        record("a", "gmd", 1, {2: ([S, F], [0.5, 0.5]), 4: ([S, S], [0.97, 0.97]), 6: ([S, S], [1, 1])}),
        # never stops (beyond = 8), crosses at 2: error 6
        record("a", "gmd", 2, {2: ([S, S], [0.5, 0.5]), 4: ([S, S], [0.5, 0.5]), 6: ([S, S], [0.5, 0.5])}),
    ]
    stop = stop_rule_errors(records)
    assert [(t["stop"], t["crossing"], t["error"]) for t in stop["trials"]] == [
        (4, 6, 2),
        (4, 4, 0),
        (None, 2, 6),
    ]
    assert stop["median_error"] == 2.0
    assert stop["max_shortfall"] == pytest.approx(0.45) and stop["share_short"] == pytest.approx(1 / 3)


def binomial_cdf(k, n, p):
    """P(X <= k) for X ~ Bin(n, p), summed term by term (independent of scipy)."""
    return sum(math.comb(n, i) * p**i * (1 - p) ** (n - i) for i in range(k + 1))


def test_noise_floor_is_the_binomial_chance_of_reading_short_at_the_target():
    # 100 test poses: short means at most 91 successes (a share of 0.92 is not short)
    assert short_noise_floor(100) == pytest.approx(binomial_cdf(91, 100, 0.95))
    assert 0.06 < short_noise_floor(100) < 0.07
    # 150 poses: at most 137 (138 / 150 = 0.92 exactly is not short)
    assert short_noise_floor(150) == pytest.approx(binomial_cdf(137, 150, 0.95))
    # more test poses, less noise
    assert short_noise_floor(400) < short_noise_floor(100) / 5
    # a Monte-Carlo check of the definition
    rng = np.random.default_rng(0)
    reads = rng.binomial(100, 0.95, size=200_000) / 100
    assert np.mean(0.95 - reads > SHORT_TOLERANCE) == pytest.approx(short_noise_floor(100), abs=0.003)
    with pytest.raises(ValueError, match="n_test"):
        short_noise_floor(0)


def test_stop_rule_separates_short_stops_the_noise_explains_from_those_it_does_not():
    n = 100
    # stops at 4 with 90 of 100: short (0.05 below) but P(X <= 90 | 0.92) is about 0.3
    slightly = [S] * 90 + [F] * 10
    # stops at 4 with 80 of 100: P(X <= 80 | 0.92) is far below 0.05
    badly = [S] * 80 + [F] * 20
    high = [0.99] * n
    records = [
        record("a", "gmd", 0, {2: ([F] * n, [0.1] * n), 4: (slightly, high)}),
        record("a", "gmd", 1, {2: ([F] * n, [0.1] * n), 4: (badly, high)}),
        record("a", "gmd", 2, {2: ([F] * n, [0.1] * n), 4: ([F] * n, [0.1] * n)}),  # never stops
    ]
    stop = stop_rule_errors(records)
    first, second, third = stop["trials"]
    assert (first["successes"], first["n_test"]) == (90, 100)
    assert first["p_short"] == pytest.approx(binomial_cdf(90, 100, 0.92)) and first["p_short"] > 0.05
    assert second["p_short"] == pytest.approx(binomial_cdf(80, 100, 0.92)) and second["p_short"] < 0.05
    assert third["n_test"] is None and third["p_short"] is None
    assert stop["share_short"] == pytest.approx(2 / 3)
    assert stop["share_short_beyond_noise"] == pytest.approx(1 / 3)
    assert stop["noise_floor"] == pytest.approx(short_noise_floor(100))  # over the two that stopped


def test_the_stop_rule_on_the_first_test_poses_of_every_trial():
    # four test poses: the first two succeed at 4 demonstrations, the last two fail
    records = [
        record("a", "gmd", 0, {2: ([F, F, F, F], [0.5] * 4), 4: ([S, S, F, F], [0.97, 0.97, 0.97, 0.97])}),
    ]
    two, four = stop_rule_by_test_poses(records, [2, 4])
    # on the first two poses it stops and crosses at 4; on all four it stops at 4, never crosses
    assert (two["n_test"], two["median_error"], two["share_short"]) == (2, 0.0, 0.0)
    assert (four["median_error"], four["share_short"]) == (2.0, 1.0)  # beyond = 6
    assert four["max_shortfall"] == pytest.approx(0.45)
    assert four["noise_floor"] == pytest.approx(short_noise_floor(4))
    with pytest.raises(ValueError, match="5 test poses asked for, but the records hold 4"):
        stop_rule_by_test_poses(records, [5])


def test_the_stop_noise_command_prints_a_row_per_learner_and_number_of_test_poses(tmp_path):
    records = [
        record("a", "gmd", 0, {2: ([F, F, F, F], [0.5] * 4), 4: ([S, S, F, F], [0.97] * 4)}),
        record("a", "gmd+practice", 0, {2: ([F, F, F, F], [0.5] * 4), 4: ([S, S, F, F], [0.5] * 4)}),
    ]
    (tmp_path / "episodes.json").write_text(json.dumps({"trials": records, "tests": {}}))
    result = CliRunner().invoke(main, ["experiment", "stop-noise", str(tmp_path), "--test-poses", "2,4"])
    assert result.exit_code == 0, result.output
    lines = result.output.splitlines()
    assert "| no practice | mean | 2 | 1 | 0.000 | 1.000 | 0.000 |" in lines[2]
    assert "| no practice | mean | 4 | 1 | 2.000 | 1.000 | 1.000 |" in lines[3]
    # the practising learner never stops (counted at 6) and crosses at 4 on two poses: no noise floor
    assert lines[4] == "| practice | mean | 2 | 1 | 2.000 | 0.000 | 0.000 | nan | 0.000 |"
    bad = CliRunner().invoke(main, ["experiment", "stop-noise", str(tmp_path), "--test-poses", "9"])
    assert bad.exit_code != 0 and "9 test poses asked for" in bad.output
    bad = CliRunner().invoke(main, ["experiment", "stop-noise", str(tmp_path), "--test-poses", "a"])
    assert bad.exit_code != 0 and "whole numbers" in bad.output
    old = CliRunner().invoke(
        main, ["experiment", "stop-noise", str(tmp_path), "--test-poses", "4", "--confidence", "0.8"]
    )
    assert old.exit_code != 0 and "no success evidence" in old.output  # these records predate it
    bad = CliRunner().invoke(main, ["experiment", "stop-noise", str(tmp_path), "--confidence", "high"])
    assert bad.exit_code != 0 and "give `mean` or numbers" in bad.output


def test_a_confident_stop_rule_waits_for_the_evidence_behind_the_estimate():
    # both sizes predict 0.97 at each of four test poses whose plans all pass; the confident
    # rule needs the bound of Jeffreys' Beta(0.97 n + 1/2, 0.03 n + 1/2) to reach 0.95 - 0.03:
    # with n = 200 it does at confidence 0.9, with n = 4 it does not
    sizes = {2: ([S] * 4, [0.97] * 4), 4: ([S] * 4, [0.97] * 4)}
    r = record("a", "gmd", 0, sizes)
    for size, n in zip(r["sizes"], (4.0, 200.0), strict=True):
        size["check_passed"], size["evidence"] = [True] * 4, n
    mean = stop_rule_errors([r])["trials"][0]
    confident = stop_rule_errors([r], confidence=0.9)
    assert mean["stop"] == 2 and confident["trials"][0]["stop"] == 4
    assert confident["confidence"] == 0.9 and confident["share_stopped"] == 1.0
    from scipy.stats import beta

    assert region_success(r["sizes"][0], 0.9) == pytest.approx(beta.ppf(0.1, 0.97 * 4 + 0.5, 0.03 * 4 + 0.5))
    assert region_success(r["sizes"][0], 0.9) < 0.92 <= region_success(r["sizes"][1], 0.9)
    r["sizes"][1]["check_passed"] = [True, True, False, False]  # half the plans refused: p <= share
    r["sizes"][1]["p_success"] = [0.97, 0.97, 0.0, 0.0]
    assert region_success(r["sizes"][1], 0.9) == pytest.approx(
        0.5 * beta.ppf(0.1, 0.97 * 200 + 0.5, 0.03 * 200 + 0.5)
    )
    assert region_success(r["sizes"][1]) == pytest.approx(0.485)  # the mean rule's estimate
    with pytest.raises(ValueError, match="confidence must lie in"):
        region_success(r["sizes"][1], 0.2)


def test_practice_rates_pool_the_executed_practice_and_test_plans_per_size(tmp_path):
    r = record("a", "gmd+practice", 0, {2: ([S, F, S, I], [0.9] * 4), 4: ([S, S, S, F], [0.9] * 4)})
    r["sizes"][0]["check_passed"] = [True, True, True, False]  # the refused one is not executed
    r["sizes"][1]["check_passed"] = [True] * 4
    r["practice"] = [
        {"n_demos": 2, "passed": True, "success": True},
        {"n_demos": 2, "passed": False, "success": False},  # refused: not counted
        {"n_demos": 4, "passed": True, "success": False},
        {"n_demos": 4, "passed": True, "success": True},
    ]
    two, four = practice_against_tests([r, record("a", "gmd", 0, {2: ([S] * 4, [0.9] * 4)})])
    assert (two["practice_executed"], two["practice_rate"]) == (1, 1.0)
    assert (two["test_executed"], two["test_rate"]) == (3, pytest.approx(2 / 3))
    assert (four["practice_executed"], four["practice_rate"], four["test_rate"]) == (2, 0.5, 0.75)
    (tmp_path / "episodes.json").write_text(json.dumps({"trials": [r], "tests": {}}))
    result = CliRunner().invoke(main, ["experiment", "practice-rates", str(tmp_path)])
    assert result.exit_code == 0 and "| 4 | 2 | 0.500 | 4 | 0.750 |" in result.output, result.output
    del r["practice"][0]["passed"]  # records from before the verdict was kept
    (tmp_path / "episodes.json").write_text(json.dumps({"trials": [r], "tests": {}}))
    old = CliRunner().invoke(main, ["experiment", "practice-rates", str(tmp_path)])
    assert old.exit_code != 0 and "do not say which practice plans were executed" in old.output
