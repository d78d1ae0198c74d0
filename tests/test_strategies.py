"""The strategy registry: names, lookup, every built-in strategy, and a user's own strategy."""

from __future__ import annotations

import json

import numpy as np
import pytest

from alpromp import acquisition, strategies
from alpromp.learner import ActiveLearner
from alpromp.strategies import AcquisitionModel, Strategy, get_strategy, register_strategy, strategy_names
from conftest import build_gmm, build_library, random_contexts
from test_learner import REGION, fake_demo, teach

BUILT_IN = (
    "random",
    "least_confident",
    "min_margin",
    "max_entropy",
    "greatest_mahalanobis",
    "feasibility",
    "expected_failure",
    "coverage_mahalanobis",
)
WITH_A_LEARNER = BUILT_IN


class NearestX(Strategy):
    """Prefers contexts whose x is nearest ``target`` (needs the model only to count its ProMPs)."""

    label = "Nearest x"

    def __init__(self, name: str = "nearest_x", target: float = 0.6, needs_model: bool = True) -> None:
        self.name = name
        self.target = target
        self.needs_model = needs_model

    def utilities(self, model: AcquisitionModel, contexts: np.ndarray) -> np.ndarray:
        assert not self.needs_model or model.library.n_promps >= 1
        return -np.abs(contexts[:, 0] - self.target)


@pytest.fixture
def registry(monkeypatch):
    """A copy of the registry for the test to add to (the built-ins stay as they are)."""
    monkeypatch.setattr(strategies, "_REGISTRY", dict(strategies._REGISTRY))


@pytest.fixture(scope="module")
def learner():
    """A small fitted learner with demonstrations and infeasible labels."""
    out = teach(ActiveLearner(REGION, seed=1, grid_step=0.1, n_yaw=4), 5)
    out.add_infeasible([0.58, 0.0, 0.0])
    out.add_infeasible([0.6, 0.05, 1.0])
    return out


def test_the_built_in_strategies_are_registered_in_order():
    assert strategy_names() == BUILT_IN
    labels = [get_strategy(n).label for n in BUILT_IN]
    assert labels[1:4] == ["Least Confident", "Minimum Margin", "Max Entropy"]
    assert len(set(labels)) == len(labels) and all(labels)
    assert [get_strategy(n).needs_model for n in BUILT_IN] == [False] + [True] * (len(BUILT_IN) - 1)
    assert all(get_strategy(n).name == n for n in BUILT_IN)


@pytest.mark.parametrize("name", ["nope", "Random", "", None, 3])
def test_an_unknown_name_is_refused_with_every_name_listed(name):
    with pytest.raises(ValueError, match="unknown strategy") as info:
        get_strategy(name)
    assert all(n in str(info.value) for n in BUILT_IN)


@pytest.mark.parametrize("name", WITH_A_LEARNER)
def test_every_strategy_gives_finite_utilities_on_a_fitted_learner(learner, name):
    grid = learner.grid_
    u = learner.utilities(grid, name)
    assert u.shape == (len(grid),) and u.dtype == float
    assert np.all(np.isfinite(u))
    assert np.ptp(u) > 0  # informative: not one value everywhere


def test_the_feasibility_entropy_peaks_where_the_classes_are_even(learner):
    grid = learner.grid_
    p = learner.feasible_probability(grid)
    u = learner.utilities(grid, "feasibility")
    assert np.all((u >= 0.0) & (u <= np.log(2.0) + 1e-12))
    assert np.argmax(u) == np.argmin(np.abs(p - 0.5))
    # entropy falls as p moves away from 1/2, whichever the side
    order = np.argsort(np.abs(p - 0.5))
    assert np.all(np.diff(u[order]) <= 1e-12)


def test_the_function_level_api_runs_the_same_registered_objects():
    rng = np.random.default_rng(0)
    lib, gmm = build_library(rng, 3, per_cluster=2), build_gmm(rng, 2)
    ctx = random_contexts(rng, 20)
    post = acquisition.class_posteriors(acquisition.log_likelihoods(lib, gmm, ctx))
    u = strategies.utilities("min_margin", lib, gmm, ctx)
    np.testing.assert_array_equal(u, acquisition.min_margin(post))
    model = AcquisitionModel(lib, gmm, rng=5)
    np.testing.assert_array_equal(
        get_strategy("random").utilities(model, ctx), strategies.utilities("random", lib, gmm, ctx, rng=5)
    )
    with pytest.raises(ValueError, match="needs a learner's feasible probability"):
        strategies.utilities("feasibility", lib, gmm, ctx)


def test_registration_refuses_bad_strategies(registry):
    with pytest.raises(ValueError, match="Strategy instance"):
        register_strategy("least_confident")
    with pytest.raises(ValueError, match="already registered"):
        register_strategy(NearestX(name="random"))
    with pytest.raises(ValueError, match="non-empty str name"):
        register_strategy(NearestX(name=""))
    assert strategy_names() == BUILT_IN


def test_a_registered_strategy_of_ones_own_runs_through_the_learner(registry):
    mine = register_strategy(NearestX())
    assert get_strategy("nearest_x") is mine and strategy_names() == (*BUILT_IN, "nearest_x")
    learner = teach(ActiveLearner(REGION, strategy="nearest_x", seed=0, n_initial=2), 2)
    grid_x = np.unique(learner.grid_[:, 0])
    nearest = grid_x[np.argmin(np.abs(grid_x - 0.6))]
    proposals = learner.propose(batch_size=3)
    np.testing.assert_allclose(proposals[:, 0], nearest)
    clone = ActiveLearner.from_dict(json.loads(json.dumps(learner.to_dict())))
    assert clone.get_params()["strategy"] == "nearest_x"
    np.testing.assert_array_equal(clone.propose(batch_size=3), proposals)
    # and through the function-level API, without a learner
    ctx = np.array([[0.4, 0.0, 0.0], [0.59, 0.1, 1.0], [0.7, 0.0, 0.0]])
    idx = strategies.query(ctx, "nearest_x", learner.library_, learner.start_model_, via_point_phase=0.0)
    np.testing.assert_array_equal(idx, [1])


def test_a_strategy_without_a_model_proposes_like_random(registry):
    register_strategy(NearestX(name="model_free", needs_model=False))
    mine = teach(ActiveLearner(REGION, strategy="model_free", seed=3, n_initial=1), 3)
    rnd = teach(ActiveLearner(REGION, strategy="random", seed=3, n_initial=1), 3)
    np.testing.assert_array_equal(np.array(mine.contexts_), np.array(rnd.contexts_))
    np.testing.assert_array_equal(mine.propose(batch_size=4), rnd.propose(batch_size=4))


def test_a_model_based_strategy_needs_a_demonstration():
    learner = ActiveLearner(REGION, strategy="feasibility")
    with pytest.raises(ValueError, match="'feasibility' needs at least one demonstration"):
        learner.utilities([[0.5, 0.0, 0.0]])
    assert learner.utilities([[0.5, 0.0, 0.0]], "random").shape == (1,)
    t, p = fake_demo([0.5, 0.0, 0.0])
    learner.add_demonstration(t, p, [0.5, 0.0, 0.0])
    assert np.isfinite(learner.utilities([[0.5, 0.0, 0.0]])).all()


def _on_edge(contexts, region):
    return (
        np.isclose(contexts[:, 0], region.x[0])
        | np.isclose(contexts[:, 0], region.x[1])
        | np.isclose(contexts[:, 1], region.y[0])
        | np.isclose(contexts[:, 1], region.y[1])
    )


def test_expected_failure_asks_where_a_demonstration_can_fix_a_failure():
    def failure(contexts):  # a hand-made model: failures likely far from x = 0.5
        return 1.0 - np.exp(-(((contexts[:, 0] - 0.5) / 0.1) ** 2))

    rng = np.random.default_rng(0)
    lib, gmm = build_library(rng, 2, per_cluster=2), build_gmm(rng, 2)
    ctx = random_contexts(rng, 30)
    chosen = get_strategy("expected_failure")
    u = chosen.utilities(AcquisitionModel(lib, gmm, teachable_failure=failure), ctx)
    np.testing.assert_array_equal(u, failure(ctx))
    with pytest.raises(ValueError, match="'expected_failure' needs a learner's teachable failure"):
        strategies.utilities("expected_failure", lib, gmm, ctx)
    with pytest.raises(ValueError, match="shape"):
        chosen.utilities(AcquisitionModel(lib, gmm, teachable_failure=lambda c: np.ones(2)), ctx)
    # a learner scores with its own success model: after practice at a context where the robot's
    # check refused the plan, the strategy asks there (or next to it), and not at an infeasible label
    learner = teach(ActiveLearner(REGION, strategy="expected_failure", seed=0, n_initial=1), 2)
    pool = learner.grid_[learner.available_]
    np.testing.assert_array_equal(learner.utilities(pool), learner.teachable_failure(pool))
    target = pool[len(pool) // 2]
    for _ in range(3):
        learner.add_outcome(target, learner.plan(target, check=lambda t, p, c: "unreachable"), False)
    proposal = learner.propose()[0]
    assert np.linalg.norm(proposal[:2] - target[:2]) < 0.05
    learner.add_infeasible(proposal)
    assert np.linalg.norm(learner.propose()[0][:2] - proposal[:2]) > 0.01


def test_coverage_mahalanobis_is_the_uncovered_region_around_a_context(learner):
    grid = learner.grid_
    u = learner.utilities(grid, "coverage_mahalanobis")
    assert np.all(u >= 0.0)
    # a function of the context alone: the same whichever contexts are scored with it
    np.testing.assert_allclose(learner.utilities(grid[::7], "coverage_mahalanobis"), u[::7], rtol=1e-12)
    # yaw wraps around: pi - eps and -pi + eps are neighbours
    near = learner.utilities([[0.5, 0.0, np.pi - 1e-3], [0.5, 0.0, -np.pi + 1e-3]], "coverage_mahalanobis")
    assert np.isclose(near[0], near[1], rtol=1e-2)
    # the demonstrated contexts are the best covered, so worth less than the region's best
    assert learner.utilities(np.array(learner.contexts_), "coverage_mahalanobis").max() < u.max()
    lib, model = learner.library_, learner.start_model_
    with pytest.raises(ValueError, match="'coverage_mahalanobis' needs a learner's task region"):
        strategies.utilities("coverage_mahalanobis", lib, model, grid, via_point_phase=0.0)


@pytest.mark.parametrize("frame", ["object", "base"])
def test_coverage_mahalanobis_crowds_the_region_edge_less_than_greatest_mahalanobis(frame):
    on_edge = {}
    for name in ("greatest_mahalanobis", "coverage_mahalanobis"):
        picks = []
        for seed in (0, 1):
            learner = teach(ActiveLearner(REGION, strategy=name, seed=seed, n_initial=1, frame=frame), 10)
            picks.append(np.array(learner.contexts_)[1:])  # after the random first
        on_edge[name] = float(np.mean(_on_edge(np.concatenate(picks), REGION)))
    # the edge is 40 of the grid's 110 positions; GMD puts most of its picks there
    assert on_edge["greatest_mahalanobis"] > 0.7
    assert on_edge["coverage_mahalanobis"] < 0.5 * on_edge["greatest_mahalanobis"]


@pytest.mark.parametrize("likelihood", ["marginal", "conditioned"])
def test_the_function_api_gives_the_learners_utilities(likelihood):
    """``strategies.query`` / ``utilities`` given what a learner holds (its library, via-point
    model and phase, its ``likelihood``, its two-class model, failure chance and region) score
    as the learner does, for either likelihood (the function API's default is ``conditioned``,
    the learner's ``marginal``)."""
    learner = teach(ActiveLearner(REGION, seed=0, n_initial=2, likelihood=likelihood), 3)
    model, phase = learner._via_point_model()
    grid = learner.grid_
    extra = {
        "feasible_probability": learner.feasible_probability,
        "teachable_failure": learner.teachable_failure,
        "region": learner._candidate_region,
    }
    for name in BUILT_IN[1:]:  # all but random (the learner seeds it by its labels)
        idx, u = strategies.query(
            grid,
            name,
            learner.library_,
            model,
            batch_size=2,
            return_utilities=True,
            via_point_phase=phase,
            likelihood=likelihood,
            **extra,
        )
        np.testing.assert_array_equal(u, learner.utilities(grid, name))
        np.testing.assert_array_equal(idx, acquisition.select(u, 2))
    other = "conditioned" if likelihood == "marginal" else "marginal"
    u_other = strategies.utilities("max_entropy", learner.library_, model, grid, phase, likelihood=other)
    assert not np.array_equal(u_other, learner.utilities(grid, "max_entropy"))
