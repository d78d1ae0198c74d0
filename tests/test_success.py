"""The chance of success (alpromp.success): closed forms, calibration on a problem whose success
probability is known, and the learner's use of it (practice outcomes, plans, status, stop)."""

from __future__ import annotations

import numpy as np
import pytest

from alpromp.success import SuccessModel, beta_quantiles, calibration_error, reliability, success_interval

EMPTY = np.zeros((0, 3))


def fitted(model=None, feasible=(EMPTY, []), checks=(EMPTY, []), outcomes=(EMPTY, [])):
    return (model or SuccessModel()).fit(feasible, checks, outcomes)


def test_without_evidence_the_priors_multiply():
    m = fitted(SuccessModel(feasible_prior=0.7, check_prior=0.8, physical_prior=0.9))
    c = np.array([[0.5, 0.0, 0.3], [0.1, -0.2, -3.0]])
    assert np.allclose(m.predict(c), 0.7 * 0.72)
    assert np.allclose(m.predict(c, passed=[True, False]), [0.9, 0.0])
    assert np.allclose(m.teachable_failure(c), 0.7 * (1 - 0.8))


def test_an_infeasible_label_lowers_the_success_and_the_teachable_failure_there():
    here = np.array([[0.5, 0.1, 0.0]])
    m = fitted(feasible=(here, [0]))
    s, prior = m.prior_strength, m.feasible_prior
    assert m.feasible(here)[0] == pytest.approx(s * prior / (s + 1))
    far = fitted()
    assert m.predict(here)[0] < far.predict(here)[0]
    assert m.teachable_failure(here)[0] < far.teachable_failure(here)[0]


def test_one_outcome_moves_the_beta_posterior_by_its_kernel_weight():
    s, prior = 2.0, 0.9
    here = np.array([[0.5, 0.1, np.pi - 0.01]])
    m = fitted(SuccessModel(physical_prior=prior, prior_strength=s), outcomes=(here, [0]))
    # the prior mean is the robot's overall rate: one failure shrinks the stated 0.9 to
    m_q = s * prior / (s + 1)
    # at the outcome's own context the weight is 1: Beta(s m_q, s (1 - m_q) + 1)
    assert m.physical(here)[0] == pytest.approx(s * m_q / (s + 1))
    # across the yaw wrap (-pi + 0.01 is 0.02 rad away) the kernel is exp(-0.5 (0.02 / l)^2)
    there = np.array([[0.5, 0.1, -np.pi + 0.01]])
    k = np.exp(-0.5 * (0.02 / m.length_yaw) ** 2)
    assert m.physical(there)[0] == pytest.approx(s * m_q / (s + k))
    assert m.physical(np.array([[5.0, 5.0, 0.0]]))[0] == pytest.approx(m_q)


def test_practice_anywhere_corrects_a_wrong_physical_prior_everywhere():
    rng = np.random.default_rng(1)
    contexts = np.column_stack([rng.uniform(0.3, 0.7, 40), rng.uniform(-0.2, 0.2, 40), np.zeros(40)])
    outcomes = (np.arange(40) % 5 != 0).astype(float)  # the robot succeeds 80% of the time
    m = fitted(SuccessModel(physical_prior=0.99), outcomes=(contexts, outcomes))
    elsewhere = np.array([[0.5, 0.0, np.pi]])  # no outcome within a kernel length in yaw
    assert m.physical(elsewhere)[0] == pytest.approx((2 * 0.99 + 32) / 42, abs=1e-3)


def test_calibrated_on_a_problem_with_known_success_probability():
    """Outcomes drawn with a known chance that varies over the region: the predictions on held-out
    contexts are within a few points of it and calibrated (ECE <= 0.05), the region interval
    covers the true mean."""
    rng = np.random.default_rng(0)

    def truth(c):
        return 0.35 + 0.6 * np.clip((c[:, 0] - 0.3) / 0.4, 0, 1) * (0.5 + 0.5 * np.cos(c[:, 2]))

    def draw(n):
        c = np.column_stack(
            [rng.uniform(0.3, 0.7, n), rng.uniform(-0.2, 0.2, n), rng.uniform(-np.pi, np.pi, n)]
        )
        return c, (rng.random(n) < truth(c)).astype(float)

    train, labels = draw(3000)
    m = fitted(outcomes=(train, labels))
    test, outcome = draw(4000)
    p = m.predict(test, passed=np.ones(len(test), bool))
    assert np.mean(np.abs(p - truth(test))) < 0.05
    assert calibration_error(p, outcome) <= 0.05
    region = m.region_estimate(test, passed=np.ones(len(test), bool))
    assert region.low <= np.mean(truth(test)) <= region.high
    assert region.high - region.low < 0.05  # 3000 outcomes stand behind the physical rate


def test_the_region_interval_is_wide_without_practice_and_narrows_with_it():
    grid = np.column_stack([np.linspace(0.3, 0.7, 9), np.zeros(9), np.zeros(9)])
    before = fitted().region_estimate(grid, passed=np.ones(9, bool))
    after = fitted(outcomes=(np.repeat(grid, 5, axis=0), np.ones(45))).region_estimate(
        grid, passed=np.ones(9, bool)
    )
    assert before.high - before.low > 0.25
    assert after.high - after.low < before.high - before.low
    assert after.estimate > before.estimate


def test_the_region_interval_covers_the_physical_rate_as_often_as_its_confidence_says():
    # outcomes far from the region (the kernel adds nothing there): the region's success is the
    # checked share times the robot's rate; Monte-Carlo over practice sessions of a known rate
    rng = np.random.default_rng(0)
    far = np.tile([[5.0, 5.0, 0.0]], (40, 1))
    contexts = np.column_stack([np.linspace(0.3, 0.7, 10), np.zeros(10), np.zeros(10)])
    passed = np.arange(10) < 8
    for rate in (0.8, 0.95):
        below = []
        for _ in range(400):
            m = fitted(outcomes=(far, (rng.random(40) < rate).astype(float)))
            region = m.region_estimate(contexts, passed=passed)
            assert region.evidence == 40 and region.share == pytest.approx(0.8)
            below.append(region.lower_bound(0.8) <= 0.8 * rate)
        assert 0.7 <= np.mean(below) <= 0.92  # a one-sided bound of confidence 0.8


@pytest.mark.parametrize("a", [0.5, 0.7, 1.0, 4.5, 37.5, 600.5, 20000.5])
@pytest.mark.parametrize("b", [0.5, 0.9, 2.5, 80.5, 20000.5])
def test_beta_quantiles_agree_with_scipys(a, b):
    from scipy.stats import beta

    p = np.array([0.0, 0.001, 0.05, 0.2, 0.5, 0.8, 0.95, 0.999, 1.0])
    assert np.allclose(beta_quantiles(a, b, p), beta.ppf(p, a, b), atol=1e-5, rtol=0)
    with pytest.raises(ValueError, match="need finite a, b >= 1/2"):
        beta_quantiles(0.4, b, p)
    with pytest.raises(ValueError, match="probabilities must lie in"):
        beta_quantiles(a, b, np.array([1.5]))


def test_the_interval_is_jeffreys_at_the_estimate():
    from scipy.stats import beta

    low, high = success_interval(0.8 * 0.9, 0.8, 30.0, 0.9)
    assert low == pytest.approx(0.8 * beta.ppf(0.05, 27.5, 3.5))
    assert high == pytest.approx(0.8 * beta.ppf(0.95, 27.5, 3.5))
    # without practice the checked region's bound is that of no evidence at all
    unpractised = fitted().region_estimate(np.zeros((3, 3)), passed=np.ones(3, bool))
    assert unpractised.evidence == 0 and unpractised.lower_bound(0.8) == pytest.approx(
        beta.ppf(0.2, 0.5, 0.5)
    )


def test_the_success_interval_refuses_what_is_not_a_share_and_is_zero_where_nothing_passed():
    assert success_interval(0.0, 0.0, 5.0, 0.9) == (0.0, 0.0)
    for bad in ((0.9, 0.5, 5.0, 0.9), (0.5, 1.0, -1.0, 0.9), (0.5, 1.0, 5.0, 1.0)):
        with pytest.raises(ValueError):
            success_interval(*bad)
    with pytest.raises(ValueError, match="confidence must lie in"):
        fitted().region_estimate(np.zeros((1, 3))).lower_bound(0.3)


def test_reliability_and_calibration_error_by_hand():
    p = np.array([0.05, 0.15, 0.15, 0.95, 1.0])
    y = np.array([0, 1, 0, 1, 1])
    r = reliability(p, y, n_bins=10)
    assert r["count"].tolist() == [1, 2, 0, 0, 0, 0, 0, 0, 0, 2]
    assert r["mean_prediction"][9] == pytest.approx(0.975) and r["success_rate"][1] == 0.5
    # (1/5)|0 - 0.05| + (2/5)|0.5 - 0.15| + (2/5)|1 - 0.975|
    assert calibration_error(p, y, 10) == pytest.approx(0.01 + 0.14 + 0.01)


def test_bad_input_is_a_clear_error():
    with pytest.raises(ValueError, match="physical_prior must lie strictly between 0 and 1"):
        SuccessModel(physical_prior=1.0).fit((EMPTY, []), (EMPTY, []), (EMPTY, []))
    with pytest.raises(ValueError, match="2 contexts but 1 labels"):
        SuccessModel().fit((EMPTY, []), (np.zeros((2, 3)), [1]), (EMPTY, []))
    with pytest.raises(ValueError, match="labels must be 0 or 1"):
        SuccessModel().fit((np.zeros((1, 3)), [0.5]), (EMPTY, []), (EMPTY, []))
    with pytest.raises(ValueError, match="not fitted"):
        SuccessModel().predict(np.zeros((1, 3)))
    with pytest.raises(ValueError, match="predictions must lie in"):
        calibration_error([1.2], [1])


# ---------------------------------------------------------------------- the learner's use of it
def _learner(**kw):
    from tests.test_learner import REGION, teach

    from alpromp.learner import ActiveLearner

    return teach(ActiveLearner(REGION, seed=0, **kw), 3)


def test_practice_outcomes_change_the_success_map_and_survive_serialisation():
    from alpromp.learner import ActiveLearner

    learner = _learner()
    ctx = learner.contexts_[0]
    plan = learner.plan(ctx)
    before = learner.success_probability(ctx[None])[0]
    assert plan.p_success == pytest.approx(before)
    for _ in range(4):
        learner.add_outcome(ctx, plan, False)
    after = learner.success_probability(ctx[None])[0]
    assert after < before - 0.2
    again = ActiveLearner.from_dict(learner.to_dict())
    assert again.success_probability(ctx[None])[0] == after
    assert len(learner.library_.assignments_) == 3  # an outcome is not a demonstration


def test_a_refused_plan_has_no_chance_and_a_checked_one_the_physical_prior():
    learner = _learner(success_params={"physical_prior": 0.93})
    ctx = learner.contexts_[1]
    assert learner.plan(ctx, check=lambda t, p, c: "unreachable").p_success == 0.0
    assert learner.plan(ctx, check=lambda t, p, c: None).p_success == pytest.approx(0.93)
    with pytest.raises(ValueError, match="cannot have succeeded"):
        learner.add_outcome(ctx, learner.plan(ctx, check=lambda t, p, c: "no"), True)
    with pytest.raises(ValueError, match="success must be True or False"):
        learner.add_outcome(ctx, learner.plan(ctx), 1)


def test_status_reports_the_region_success_and_the_stop_rule_fires_on_it():
    low = _learner(stop_success=0.99)
    status = low.status()
    assert 0 < status["success"]["low"] <= status["success"]["estimate"] <= status["success"]["high"] <= 1
    assert status["stop"] is False
    high = _learner(stop_success=0.5)
    assert high.status()["stop"] is True
    with pytest.raises(ValueError, match="stop_success must be a number strictly between 0 and 1"):
        _learner(stop_success=1.5)


def test_a_confident_stop_needs_practice_outcomes_behind_it():
    from tests.test_learner import REGION

    from alpromp.learner import ActiveLearner

    mean_rule = _learner(stop_success=0.9, success_params={"physical_prior": 0.95})
    assert mean_rule.status()["stop"] is False  # the unchecked grid's f r q stays below 0.9
    confident = _learner(stop_success=0.5, stop_confidence=0.9)
    status = confident.status()
    assert (
        status["success"]["bound"] == pytest.approx(confident.region_success().lower_bound(0.9))
        and status["success"]["confidence"] == 0.9
    )
    assert status["success"]["bound"] < status["success"]["estimate"]
    # without practice the bound is the priors' alone: the mean reaches 0.5, the bound does not
    assert status["success"]["estimate"] >= 0.5 and status["stop"] is False
    ctx = confident.contexts_[0]
    plan = confident.plan(ctx, check=lambda t, p, c: None)
    for _ in range(60):  # the robot practises and always succeeds
        confident.add_outcome(ctx, plan, True)
    assert confident.status()["success"]["bound"] > status["success"]["bound"]
    for bad in (0.3, 1.0, True, "0.9"):
        with pytest.raises(ValueError, match="stop_confidence must be a number in"):
            ActiveLearner(REGION, stop_success=0.9, stop_confidence=bad).status()
    with pytest.raises(ValueError, match="stop_confidence needs stop_success"):
        ActiveLearner(REGION, stop_confidence=0.9).status()


def test_the_session_config_stop_key():
    from alpromp.config import learner_kwargs_from_config
    from alpromp.errors import SessionError

    kwargs, _ = learner_kwargs_from_config({"region": {"x": [0, 1], "y": [0, 1]}, "stop": {"success": 0.95}})
    assert kwargs["stop_success"] == 0.95 and "stop" not in kwargs
    with pytest.raises(SessionError, match="did you mean 'success'"):
        learner_kwargs_from_config({"region": {"x": [0, 1], "y": [0, 1]}, "stop": {"sucess": 0.95}})
    region = {"x": [0, 1], "y": [0, 1]}
    kwargs, _ = learner_kwargs_from_config({"region": region, "stop": {"success": 0.95, "confidence": 0.8}})
    assert kwargs["stop_success"] == 0.95 and kwargs["stop_confidence"] == 0.8
    with pytest.raises(SessionError, match="stop.confidence must lie in"):
        learner_kwargs_from_config({"region": region, "stop": {"success": 0.95, "confidence": 1.2}})
    with pytest.raises(SessionError, match="stop.confidence needs stop.success"):
        learner_kwargs_from_config({"region": region, "stop": {"confidence": 0.8}})
