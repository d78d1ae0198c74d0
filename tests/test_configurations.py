"""Named configurations: the default is what the classes default to; the ablation is one step at a time."""

from __future__ import annotations

import inspect

import pytest

from alpromp.configurations import ABLATION, CONFIGURATIONS, get_configuration
from alpromp.learner import ActiveLearner, TaskRegion
from alpromp.library import ProMPLibrary
from alpromp.sim import execute


def _defaults(fn) -> dict:
    return {k: p.default for k, p in inspect.signature(fn).parameters.items() if p.default is not p.empty}


def _flat(name: str) -> dict:
    c = get_configuration(name)
    executor = {f"executor.{k}": v for k, v in c.executor.items()}
    return {**c.learner_params, **c.library_params, **executor, "plan_check": c.checks_plans}


def test_default_configuration_is_what_the_classes_default_to():
    conf = get_configuration("default")
    learner = ActiveLearner(TaskRegion(x=(0.4, 0.8), y=(-0.2, 0.2)))
    for key, value in conf.learner_params.items():
        assert getattr(learner, key) == value, key
    library = _defaults(ProMPLibrary.__init__)
    for key, value in conf.library_params.items():
        assert library[key] == value, key
    executor = _defaults(execute)
    assert conf.executor == {} and executor["ik_check"] == "grasp" and executor["over_speed"] == "slow_down"
    # the experiments' robot checks its plans; the check is an argument of plan, not a parameter
    assert conf.checks_plans and not get_configuration("support-weighted").checks_plans
    assert _defaults(ActiveLearner.plan)["check"] is None


def test_paper_configuration_is_the_paper():
    conf = get_configuration("paper")
    assert conf.learner_params == {
        "frame": "base",
        "plan_selection": "mahalanobis",
        "likelihood": "conditioned",
        "grasp_source": "gmm",
        "batch_selection": "top_k",
    }
    # gamma I, sigma I and MAD thresholds are library defaults; lambda 0.5 was the first version's
    assert conf.library_params == {"prior_update": "previous", "map_weight": 0.5}
    library = _defaults(ProMPLibrary.__init__)
    assert library["prior_length_scale"] is None and library["threshold"] is None


def test_ablation_changes_one_option_group_at_a_time():
    assert ABLATION[0] == "paper-first-executor" and ABLATION[1] == "paper" and ABLATION[-1] == "default"
    keys = set().union(*(_flat(n) for n in ABLATION))
    for before, after in zip(ABLATION, ABLATION[1:], strict=False):
        a, b = _flat(before), _flat(after)
        changed = {k for k in keys if a.get(k) != b.get(k)}
        # two-knob steps: the executor's two options; the prior update and its weight; the frame
        # and the density of LC/MM/ME (the paper's conditioned one degenerates in the object frame),
        # with it batches that spread (the experiments' single proposals are the same either way)
        pairs = (
            {"executor.ik_check", "executor.over_speed"},
            {"prior_update", "map_weight"},
            {"frame", "likelihood", "batch_selection"},
        )
        assert len(changed) == 1 or changed in pairs, (before, after, changed)


def test_unknown_configuration():
    with pytest.raises(ValueError, match="unknown configuration"):
        get_configuration("best")
    assert set(CONFIGURATIONS) == set(ABLATION)
