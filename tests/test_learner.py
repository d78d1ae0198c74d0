"""ActiveLearner with a fake, analytic teacher (no physics)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from alpromp.context import PlanarContextMap
from alpromp.learner import ActiveLearner, TaskRegion

REGION = TaskRegion(x=(0.35, 0.80), y=(-0.25, 0.25))
G = PlanarContextMap()  # the map g of the learners here (object_height 0)
START = np.array([0.45, 0.0, 0.45, 0.0, 1.0, 0.0, 0.0])
TOP_GRASP = np.array([0.0, 0.0, 0.10, 0.0, 1.0, 0.0, 0.0])  # object frame: 10 cm above, pointing down


def fake_demo(context, n=120, duration=2.0):
    """Minimum-jerk path from START to the top grasp of ``context`` (linear in the quaternion)."""
    t = np.linspace(0.0, duration, n)
    s = t / duration
    s = (10 * s**3 - 15 * s**4 + 6 * s**5)[:, None]
    goal = G.to_base_frame(TOP_GRASP, np.asarray(context)[None])[0]
    if goal[3:] @ START[3:] < 0:
        goal[3:] *= -1
    poses = (1 - s) * START + s * goal
    poses[:, 3:] /= np.linalg.norm(poses[:, 3:], axis=1, keepdims=True)
    return t, poses


def teach(learner, n):
    for _ in range(n):
        ctx = learner.propose()[0]
        t, p = fake_demo(ctx)
        learner.add_demonstration(t, p, ctx)
    return learner


def test_first_proposals_are_seeded_random_and_reproducible():
    a = teach(ActiveLearner(REGION, seed=3), 3)
    b = teach(ActiveLearner(REGION, seed=3), 3)
    c = teach(ActiveLearner(REGION, seed=4), 3)
    assert np.allclose(np.array(a.contexts_), np.array(b.contexts_))
    assert not np.allclose(np.array(a.contexts_), np.array(c.contexts_))


def test_proposing_twice_without_new_data_gives_the_same_context():
    learner = teach(ActiveLearner(REGION, seed=0), 4)
    assert np.array_equal(learner.propose(), learner.propose())


def _pose_in_frame(frame_pose, pose):
    """A pose given in the frame ``frame_pose`` (position, scalar-first quaternion), seen from the
    parent frame: p = R_f p + p_f, q = q_f q."""
    rot_f = Rotation.from_quat(np.r_[frame_pose[4:], frame_pose[3]])
    rot = rot_f * Rotation.from_quat(np.r_[pose[4:], pose[3]])
    q = rot.as_quat()
    return np.r_[rot_f.apply(pose[:3]) + frame_pose[:3], q[3], q[:3]]


def _object_pose(context, height=0.0):
    q = Rotation.from_euler("z", context[2]).as_quat()
    return np.r_[context[0], context[1], height, q[3], q[:3]]


def brute_force_greatest_mahalanobis(learner, contexts, frame):
    """Eq. greatest_mahalanobis from its definition: min over ProMPs j and via-point components r
    of sqrt(delta^T C_j^{-1} delta), delta = y_r(eta) - m_j, where (m_j, C_j) is ProMP j's marginal
    (observation noise included) at the via-point's phase and y_r(eta) the via-point's mean for
    context eta, its quaternion put into the hemisphere of m_j. Base frame (the paper): the grasp
    GMM's means moved with the object, at the grasp phase. Object frame: the (fixed) start pose
    START seen from the object, at phase 0. Frame maps via scipy, not alpromp.context."""
    if frame == "base":
        phase, local = learner.grasp_phase, learner.grasp_model_.means_
    else:
        phase, local = 0.0, None
    marginals = [p.marginal_at(phase) for p in learner.library_.promps_]
    out = []
    for ctx in np.atleast_2d(contexts):
        obj = _object_pose(ctx, learner.object_height)
        if frame == "base":
            vias = [_pose_in_frame(obj, g) for g in local]
        else:  # START in the object frame: inverse(obj) composed with START
            rot = Rotation.from_quat(np.r_[obj[4:], obj[3]]).inv()
            rel = rot * Rotation.from_quat(np.r_[START[4:], START[3]])
            q = rel.as_quat()
            vias = [np.r_[rot.apply(START[:3] - obj[:3]), q[3], q[:3]]]
        dists = []
        for mean, cov in marginals:
            for y in vias:
                y = y.copy()
                if y[3:] @ mean[3:] < 0:
                    y[3:] *= -1
                delta = y - mean
                dists.append(np.sqrt(delta @ np.linalg.solve(cov, delta)))
        out.append(min(dists))
    return np.array(out)


PAPER_FRAME = {
    "frame": "base",
    "plan_selection": "mahalanobis",
    "library_params": {"prior_update": "previous"},
}


def _start_seen_from(contexts):
    return G.to_object_frame(np.tile(START, (len(contexts), 1)), contexts)


@pytest.mark.parametrize("frame", ["base", "object"])
def test_greatest_mahalanobis_proposes_far_from_the_data(frame):
    """The proposal is farther from the data than most of the grid: in context space for the
    paper's base-frame ProMPs (via-point: the grasp), in the space of the start pose seen from the
    object for object-frame ProMPs (their via-point)."""
    params = PAPER_FRAME if frame == "base" else {}
    learner = teach(ActiveLearner(REGION, seed=0, n_initial=3, **params), 6)
    proposal = learner.propose()[0]
    demos = np.array(learner.contexts_)

    def nearest(c):
        if frame == "base":
            dpos = np.linalg.norm(demos[:, :2] - c[:2], axis=1)
            dyaw = np.abs((demos[:, 2] - c[2] + np.pi) % (2 * np.pi) - np.pi)
        else:
            seen, mine = _start_seen_from(demos), _start_seen_from(c[None])[0]
            dpos = np.linalg.norm(seen[:, :3] - mine[:3], axis=1)
            dyaw = 2 * np.arccos(np.clip(np.abs(seen[:, 3:] @ mine[3:]), 0, 1))
        return np.min(dpos / 0.1 + dyaw / (np.pi / 4))

    pool = learner.grid_[learner.available_]
    grid_far = np.array([nearest(c) for c in pool])
    assert nearest(proposal) >= np.percentile(grid_far, 75)
    # ... and it maximises Eq. greatest_mahalanobis over the remaining candidates, computed here
    # from its definition (own frame maps, no acquisition code)
    gmd = brute_force_greatest_mahalanobis(learner, pool, frame)
    assert np.any(np.all(np.isclose(pool, proposal), axis=1))
    assert brute_force_greatest_mahalanobis(learner, proposal[None], frame)[0] >= gmd.max() * (1 - 1e-9)
    assert np.sum(gmd >= gmd.max() * (1 - 1e-9)) < len(pool) / 10  # a real maximum, not a plateau
    # the utility the learner ranks by is that distance at every candidate, not just the maximiser
    np.testing.assert_allclose(learner.utilities(pool), gmd, rtol=1e-9)


def test_chosen_candidates_are_removed_and_never_proposed_again():
    learner = teach(ActiveLearner(REGION, seed=1), 8)
    n_grid = len(learner.grid_)
    assert learner.available_.sum() == n_grid - 8
    chosen = np.array(learner.contexts_)
    assert len(np.unique(np.round(chosen, 6), axis=0)) == 8
    nxt = learner.propose(batch_size=5)
    for c in nxt:
        assert not np.any(np.all(np.isclose(chosen, c), axis=1))


def test_ties_are_broken_at_random_not_by_grid_order():
    # with a single ProMP every posterior-based utility is constant over the candidates
    picks = set()
    for seed in range(4):
        learner = teach(ActiveLearner(REGION, strategy="least_confident", seed=seed, n_initial=1), 1)
        assert learner.library_.n_promps == 1
        picks.add(tuple(np.round(learner.propose()[0], 6)))
    assert len(picks) > 1


def test_a_context_typed_back_from_a_printout_removes_its_candidate():
    learner = teach(ActiveLearner(REGION, seed=0), 3)
    proposal = learner.propose()[0]
    typed = np.array([float(f"{v:.6g}") for v in proposal])
    t, p = fake_demo(typed)
    before = learner.available_.sum()
    learner.add_demonstration(t, p, typed)
    assert learner.available_.sum() == before - 1
    assert not np.any(np.all(np.isclose(learner.grid_[learner.available_], proposal), axis=1))


def test_stopping_criterion():
    learner = teach(ActiveLearner(REGION, seed=0, stop_threshold=1e9), 3)
    assert learner.status()["stop"] is True
    strict = teach(ActiveLearner(REGION, seed=0, stop_threshold=1e-9), 3)
    assert strict.status()["stop"] is False
    status = learner.status()
    assert status["n_demos"] == 3 and status["max_greatest_mahalanobis"] > 0
    assert 0.0 <= status["coverage"] <= 1.0


def test_max_greatest_mahalanobis_drops_as_demonstrations_arrive():
    learner = ActiveLearner(REGION, seed=0)
    values = []
    for _ in range(3):
        teach(learner, 4)
        values.append(learner.max_greatest_mahalanobis())
    assert values[-1] < values[0]


def test_yaw_wraps_around():
    region = TaskRegion(x=(0.4, 0.6), y=(-0.1, 0.1))
    projected = region.project([[0.5, 0.0, np.pi + 0.1], [0.5, 0.0, -np.pi - 0.1]])
    assert np.allclose(projected[:, 2], [-np.pi + 0.1, np.pi - 0.1])
    assert region.contains([[0.5, 0.0, 7.0]])[0]
    # a demonstration at yaw ~ +pi removes the grid candidate at yaw -pi (the same orientation)
    learner = ActiveLearner(region, seed=0, n_yaw=8)
    t, p = fake_demo([0.4, -0.1, np.pi])
    learner.add_demonstration(t, p, [0.4, -0.1, np.pi])
    assert learner.available_.sum() == len(learner.grid_) - 1
    # a context at yaw pi - eps and one at -pi + eps are close for the acquisition
    u = learner.utilities([[0.4, -0.1, np.pi - 1e-3], [0.4, -0.1, -np.pi + 1e-3]], "greatest_mahalanobis")
    assert np.isclose(u[0], u[1], rtol=1e-2, atol=1e-2)


@pytest.mark.parametrize("yaw", [(-1.0, 1.0), (-np.pi, np.pi)])
def test_continuous_proposals_stay_in_the_region_and_refine(yaw):
    """The refined proposal beats an independent uniform sample of the region 30 times the size
    of the learner's own dense sample. Were the proposal merely the best of its ``n_dense`` uniform
    candidates, it would do so with probability 1 / 31 only (the maximum of 31 n_dense i.i.d.
    draws falls in any of the 31 blocks alike); the local search must climb above them."""
    region = TaskRegion(x=(0.4, 0.7), y=(-0.2, 0.2), yaw=yaw)
    n_dense = 300
    learner = teach(ActiveLearner(region, seed=2, candidates="continuous", n_dense=n_dense), 4)
    proposals = learner.propose(batch_size=3)
    assert proposals.shape == (3, 3) and region.contains(proposals).all()
    assert np.all((proposals[:, 2] >= yaw[0]) & (proposals[:, 2] < yaw[1] + 1e-12))  # wrapped or clipped
    u = learner.utilities(proposals)
    assert np.all(np.diff(u) <= 0)  # best first
    reference = region.sample(30 * n_dense, np.random.default_rng(2024))
    assert u[0] >= learner.utilities(reference).max()


def test_infeasible_labels_move_the_negative_class():
    learner = teach(ActiveLearner(REGION, seed=0, strategy="feasibility"), 4)
    probe = np.array([[0.575, 0.0, 0.0], [0.36, 0.24, 0.0]])
    before = learner.feasible_probability(probe)
    for c in ([0.56, 0.0, 0.0], [0.59, 0.02, 1.0], [0.575, -0.02, 2.0]):
        learner.add_infeasible(c)
    after = learner.feasible_probability(probe)
    assert after[0] < before[0]  # next to the infeasible labels: less feasible
    assert np.allclose(learner.negative_model_.means_.mean(axis=0), [0.575, 0.0], atol=0.03)
    assert np.all(np.isfinite(learner.utilities(learner.grid_)))


def test_plan_ends_at_the_transformed_grasp_pose():
    learner = teach(ActiveLearner(REGION, seed=0), 6)
    ctx = np.array(learner.contexts_[2])
    plan = learner.plan(ctx)
    goal = G.to_base_frame(TOP_GRASP, ctx[None])[0]
    assert np.linalg.norm(plan.poses[-1, :3] - goal[:3]) < 0.01
    assert np.allclose(np.linalg.norm(plan.poses[:, 3:], axis=1), 1.0)
    assert abs(abs(plan.poses[-1, 3:] @ goal[3:]) - 1.0) < 1e-3
    assert 0.0 <= plan.confidence <= 1.0 and plan.times[-1] == pytest.approx(2.0, abs=0.02)


def test_serialisation_round_trip_is_exact():
    learner = teach(ActiveLearner(REGION, seed=5), 5)
    learner.add_infeasible([0.5, 0.1, 0.3])
    clone = ActiveLearner.from_dict(json.loads(json.dumps(learner.to_dict())))
    assert np.array_equal(clone.propose(batch_size=3), learner.propose(batch_size=3))
    assert clone.status() == learner.status()
    assert np.array_equal(clone.utilities(clone.grid_), learner.utilities(learner.grid_))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"strategy": "nope"}, "unknown strategy"),
        ({"candidates": "sphere"}, "candidates"),
        ({"n_initial": 0}, "n_initial"),
        ({"grid_step": 0}, "grid_step"),
        ({"n_yaw": 0}, "n_yaw"),
        ({"grasp_phase": 3}, "grasp_phase"),
        ({"library_params": {"beta": "x"}}, "beta"),
        ({"library_params": {"bogus": 1}}, "bad library"),
        ({"grasp_params": {"max_components": 0}}, "max_components"),
        ({"frame": "world"}, "frame"),
        ({"plan_selection": "vote"}, "plan_selection"),
        ({"likelihood": "posterior"}, "likelihood"),
        ({"grasp_source": "elsewhere"}, "grasp_source"),
        ({"batch_selection": "greedy"}, "batch_selection must be one of"),
        ({"seed": -1}, "seed"),
        ({"seed": "abc"}, "seed"),
        ({"object_height": float("nan")}, "object_height"),
        ({"grid_step": "1e-2"}, "write 1.0e-2"),
        ({"library_params": {"prior_update": "sometimes"}}, "prior_update"),
        ({"library_params": {"quaternion_anchor": "middle"}}, "quaternion_anchor"),
    ],
)
def test_bad_parameters(kwargs, match):
    with pytest.raises(ValueError, match=match):
        ActiveLearner(REGION, **kwargs).propose()


def test_bad_inputs():
    with pytest.raises(ValueError, match="low < high"):
        TaskRegion(x=(1.0, 0.0), y=(0.0, 1.0))
    with pytest.raises(ValueError, match="two numbers"):
        TaskRegion(x=("a", 1.0), y=(0.0, 1.0))
    with pytest.raises(ValueError, match="not a serialised ActiveLearner"):
        ActiveLearner.from_dict({})
    learner = ActiveLearner(REGION)
    with pytest.raises(ValueError, match="no demonstrations"):
        learner.plan([0.5, 0.0, 0.0])
    with pytest.raises(ValueError, match="needs at least one demonstration"):
        learner.utilities([[0.5, 0.0, 0.0]], "max_entropy")
    t, p = fake_demo([0.5, 0.0, 0.0])
    with pytest.raises(ValueError, match="NaN"):
        learner.add_demonstration(t, p, [0.5, np.nan, 0.0])
    bad = p.copy()
    bad[3, 3:] = 0.0
    with pytest.raises(ValueError, match="zero quaternion"):
        learner.add_demonstration(t, bad, [0.5, 0.0, 0.0])
    assert learner.n_demos == 0


def object_frame_demo(context, n=150, duration=3.0):
    """A demonstration that is the same approach in every object frame: from the fixed base-frame
    START (seen from the object) down to a pre-grasp 10 cm above the top grasp, then straight
    down into it; returns base-frame ``(times, poses)``."""
    t = np.linspace(0.0, duration, n)
    s = t / duration
    start = G.to_object_frame(START, np.asarray(context)[None])[0]
    pre = TOP_GRASP + np.array([0.0, 0.0, 0.10, 0, 0, 0, 0])
    if start[3:] @ TOP_GRASP[3:] < 0:
        start[3:] *= -1
    a = np.clip(s / 0.7, 0, 1)[:, None]
    a = a**3 * (10 - 15 * a + 6 * a**2)
    b = np.clip((s - 0.7) / 0.3, 0, 1)[:, None]
    b = b**3 * (10 - 15 * b + 6 * b**2)
    obj = (1 - a) * start + a * pre + b * (TOP_GRASP - pre)
    obj[:, 3:] /= np.linalg.norm(obj[:, 3:], axis=1, keepdims=True)
    return t, G.to_base_frame(obj, np.asarray(context)[None])


def test_object_frame_library_learns_one_promp_and_generalises_the_approach():
    """Demonstrations of one approach, fixed in the object frame: the object-frame learner keeps them
    in one ProMP and its plan for a new pose follows the true approach; the paper's base-frame
    learner, conditioned on the grasp alone, does not."""
    rng = np.random.default_rng(3)
    region = TaskRegion(x=(0.45, 0.75), y=(-0.2, 0.2), yaw=(-0.8, 0.8))
    train = region.sample(15, rng)
    learners = {
        "object": ActiveLearner(region, seed=0),
        "base": ActiveLearner(
            region,
            seed=0,
            frame="base",
            plan_selection="mahalanobis",
            library_params={"prior_update": "previous"},
        ),
    }
    for learner in learners.values():
        for ctx in train:
            learner.add_demonstration(*object_frame_demo(ctx), ctx)
    assert learners["object"].library_.n_promps == 1
    errors = {}
    for name, learner in learners.items():
        err = []
        for ctx in region.sample(10, np.random.default_rng(4)):
            true = object_frame_demo(ctx)[1]
            plan = learner.plan(ctx, rate_hz=(len(true) - 1) / 3.0)  # sampled like the truth
            assert len(plan.poses) == len(true)
            err.append(np.linalg.norm(plan.poses[:, :3] - true[:, :3], axis=1))
        errors[name] = np.array(err)
    approach = slice(int(0.6 * errors["object"].shape[1]), None)  # pre-grasp, approach, grasp
    assert errors["object"][:, approach].max() < 0.01
    assert errors["base"][:, approach].max() > 0.03
    # the start is conditioned on exactly; the learned correlation with the early path is partial
    # (the prior gamma I is as large as the members' spread), so the early path is off by cm
    assert errors["object"][:, 0].max() < 1e-3 and errors["object"].max() < 0.15


def test_parameters_from_before_the_frame_option_replay_as_the_first_version():
    params = ActiveLearner(REGION).get_params()
    assert params["frame"] == "object" and params["plan_selection"] == "weighted_mahalanobis"
    for key in ("frame", "plan_selection", "likelihood", "grasp_source"):
        del params[key]
    old = ActiveLearner.from_params(params)
    assert old.frame == "base" and old.plan_selection == "mahalanobis" and old.likelihood == "conditioned"
    assert old.grasp_source == "gmm"
    assert old.library_params["prior_update"] == "previous"


def test_object_frame_serialisation_round_trip_is_exact():
    learner = ActiveLearner(REGION, seed=2)
    for ctx in REGION.sample(4, np.random.default_rng(0)):
        learner.add_demonstration(*object_frame_demo(ctx), ctx)
    clone = ActiveLearner.from_dict(json.loads(json.dumps(learner.to_dict())))
    ctx = np.array([0.6, 0.05, 0.4])
    assert np.array_equal(clone.plan(ctx).poses, learner.plan(ctx).poses)
    assert np.array_equal(clone.utilities(clone.grid_), learner.utilities(learner.grid_))


def test_grasp_source_promp_keeps_the_promps_grasp_gmm_conditions_on_a_component():
    rng = np.random.default_rng(8)
    learners = {g: ActiveLearner(REGION, seed=0, grasp_source=g) for g in ("promp", "gmm")}
    for ctx in REGION.sample(6, rng):
        t, p = object_frame_demo(ctx)
        p = p.copy()
        p[-30:, 2] += rng.normal(0, 0.01)  # grasp heights differ a little from demo to demo
        for learner in learners.values():
            learner.add_demonstration(t, p, ctx)
    ctx = np.array([0.6, 0.05, 0.3])
    own = learners["promp"]
    plan = own.plan(ctx)
    j = plan.promp_index
    start = G.to_object_frame(START, ctx[None])[0]
    promp = own.library_.promps_[j]
    if start[3:] @ promp.marginal_at(0.0)[0][3:] < 0:
        start[3:] *= -1
    expected = promp.condition(0.0, start, own.start_model_.covariance_).marginal_at(1.0)[0]
    got = G.to_object_frame(plan.poses[-1], ctx[None])[0]
    np.testing.assert_allclose(got[:3], expected[:3], atol=1e-6)
    gmm_plan = learners["gmm"].plan(ctx)
    gmm = learners["gmm"].grasp_model_
    end = G.to_object_frame(gmm_plan.poses[-1], ctx[None])[0]
    nearest = np.min(np.linalg.norm(gmm.means_[:, :3] - end[:3], axis=1))
    assert nearest < np.linalg.norm(gmm.means_[:, :3] - got[:3], axis=1).min() + 1e-9


def test_a_plan_check_falls_back_to_the_next_ranked_pair():
    """``check`` refuses plans by the ProMP they come from: the plan returned is the best-ranked
    one that passes, and its refusals are those of the pairs ranked above it."""
    rng = np.random.default_rng(5)
    learner = ActiveLearner(REGION, seed=0, library_params={"threshold": 1e-6})
    for ctx in REGION.sample(4, rng):
        learner.add_demonstration(*object_frame_demo(ctx), ctx)
    assert learner.library_.n_promps >= 3
    ctx = np.array([0.6, 0.05, 0.3])
    unchecked = learner.plan(ctx)
    assert unchecked.rank == 0 and unchecked.passed and unchecked.refusals == ()
    seen = []

    def refuse_first_two(times, poses, context):
        np.testing.assert_array_equal(context, ctx)
        seen.append(poses[-1].copy())
        return f"refused {len(seen)}" if len(seen) <= 2 else None

    plan = learner.plan(ctx, check=refuse_first_two)
    assert plan.rank == 2 and plan.passed and plan.refusals == ("refused 1", "refused 2")
    np.testing.assert_array_equal(seen[0], unchecked.poses[-1])
    assert plan.promp_index != unchecked.promp_index
    np.testing.assert_array_equal(plan.poses[-1], seen[2])
    refused = learner.plan(ctx, check=lambda *a: "no", max_tries=2)
    assert not refused.passed and refused.rank == 0 and refused.refusals == ("no", "no")
    np.testing.assert_array_equal(refused.poses, unchecked.poses)
    with pytest.raises(ValueError, match="max_tries"):
        learner.plan(ctx, check=lambda *a: None, max_tries=0)


def test_coverage_radius_is_the_95_percent_chi_square_radius():
    from scipy import stats

    from alpromp.learner import COVERAGE_RADIUS

    assert float(np.sqrt(stats.chi2.ppf(0.95, df=7))) == COVERAGE_RADIUS


def test_the_grasp_and_negative_models_are_fitted_when_first_needed_and_equal_an_eager_fit():
    """An object-frame learner with its own grasps does not refit the grasp GMM on every
    demonstration (nor the negative GMM on every infeasible label); fitted on demand they are
    the models a fit after every label gives."""
    from alpromp.via_points import GraspPoseGMM, fit_gmm

    learner = ActiveLearner(REGION, seed=4)
    contexts = REGION.sample(5, np.random.default_rng(2))
    for ctx in contexts:
        learner.add_demonstration(*object_frame_demo(ctx), ctx)
    learner.add_infeasible([0.7, 0.2, 0.0])
    learner.add_infeasible([0.75, -0.2, 1.0])
    assert learner._grasp_fit is None and learner._negative_fit is None
    eager = GraspPoseGMM(seed=4).fit(np.array(learner.grasp_poses_), contexts)
    np.testing.assert_array_equal(learner.grasp_model_.means_, eager.means_)
    np.testing.assert_array_equal(learner.grasp_model_.covariances_, eager.covariances_)
    negative = fit_gmm(np.array(learner.infeasible_)[:, :2], 4, 1e-3, 4)
    np.testing.assert_array_equal(learner.negative_model_.means_, negative.means_)
    # the paper's base-frame learner conditions on the grasp GMM: refitted with every demonstration
    base = ActiveLearner(REGION, seed=4, frame="base")
    base.add_demonstration(*object_frame_demo(contexts[0]), contexts[0])
    assert base._grasp_fit is not None


def test_a_learner_restored_from_its_binary_state_is_the_same_learner():
    from alpromp._state import pack, resolve, to_npy

    learner = ActiveLearner(REGION, seed=2, strategy="feasibility")
    for ctx in REGION.sample(6, np.random.default_rng(3)):
        learner.add_demonstration(*object_frame_demo(ctx), ctx)
    learner.add_infeasible([0.7, 0.2, 0.0])
    skeleton, arrays = pack(learner.to_state())
    clone = ActiveLearner.from_dict(resolve(json.loads(skeleton), {d: to_npy(a) for d, a in arrays.items()}))
    assert json.dumps(clone.to_dict()) == json.dumps(learner.to_dict())
    np.testing.assert_array_equal(clone.utilities(clone.grid_), learner.utilities(learner.grid_))
    np.testing.assert_array_equal(clone.propose(2), learner.propose(2))


def test_add_demonstration_validates_like_every_other_entry_point():
    """The learner checked less than ``Session.add``: complex poses lost their imaginary part with
    a warning, 0 samples raised IndexError, a context 60 m away and positions in millimetres were
    learned. Each is a clear ValueError now, and nothing is learned."""
    learner = ActiveLearner(REGION, seed=0)
    t, p = fake_demo([0.5, 0.0, 0.0])
    mm = p.copy()
    mm[:, :3] *= 1000.0
    cases = [
        ((t, p + 1e-3j, [0.5, 0.0, 0.0]), "complex numbers"),
        ((np.zeros(0), np.zeros((0, 7)), [0.5, 0.0, 0.0]), "too few samples: 0"),
        ((None, np.zeros((0, 7)), [0.5, 0.0, 0.0]), "too few samples: 0"),
        ((t, p, [60.0, 10.0, 0.3]), "outside the task region"),
        ((t, mm, [0.5, 0.0, 0.0]), "more than 100 m from the robot base"),
        ((t * 1000.0, p, [0.5, 0.0, 0.0]), "times must be in seconds"),
        # the order of earlier versions, (context, poses, times), named as such
        (([0.5, 0.0, 0.0], p, t), r"takes \(times, poses, context\).*earlier versions"),
    ]
    for args, problem in cases:
        with pytest.raises(ValueError, match=problem):
            learner.add_demonstration(*args)
    with pytest.raises(ValueError, match="outside the task region"):
        learner.add_infeasible([60.0, 10.0, 0.3])
    assert learner.n_demos == 0 and not learner.infeasible_
    # outside the region when meant, as Session.add(allow_outside=True)
    far = [REGION.x[1] + 0.1, 0.0, 0.0]
    learner.add_demonstration(*fake_demo(far), far, allow_outside=True)
    learner.add_infeasible([REGION.x[1] + 0.1, 0.1, 0.0], allow_outside=True)
    assert learner.n_demos == 1 and len(learner.infeasible_) == 1


def test_a_context_yaw_in_degrees_is_refused_by_the_learner():
    learner = ActiveLearner(REGION, seed=0)
    t, p = fake_demo([0.5, 0.0, 0.3])
    with pytest.raises(ValueError, match="beyond 2 pi.*degrees"):
        learner.add_demonstration(t, p, [0.5, 0.0, 17.2])
    with pytest.raises(ValueError, match="beyond 2 pi.*degrees"):
        learner.add_infeasible([0.5, 0.0, 90.0], allow_outside=True)
    assert learner.n_demos == 0 and not learner.infeasible_


def test_a_grasp_far_from_the_object_of_its_context_is_refused():
    """A grasp 50 cm from the object (a context typed x/y swapped, say) is refused;
    the drill teacher's grasps, a few cm from it, pass the default."""
    from alpromp.formats import DEFAULT_GRASP_DISTANCE, GraspDistanceError, check_grasp
    from alpromp.sim import Teacher

    learner = ActiveLearner(REGION, seed=0)
    ctx = np.array([0.5, -0.2, 0.2])
    t, far = fake_demo([0.5, 0.3, 0.2])
    with pytest.raises(
        GraspDistanceError, match=r"0\.500 m from the object.*0\.250 m allowed.*x and y swapped"
    ):
        learner.add_demonstration(t, far, ctx)
    assert learner.contexts_ == []  # nothing changed
    with pytest.raises(GraspDistanceError, match="0.400 m allowed"):
        learner.add_demonstration(t, far, ctx, grasp_distance=0.4)
    learner.add_demonstration(t, far, ctx, grasp_distance=0.6)
    t, near = fake_demo(ctx)
    learner.add_demonstration(t, near, ctx)
    assert len(learner.contexts_) == 2
    with pytest.raises(ValueError, match="grasp_distance must be"):
        learner.add_demonstration(t, near, ctx, grasp_distance=float("nan"))
    teacher = Teacher(seed=0)
    for context in ([0.5, 0.1, 0.3], [0.65, -0.2, -2.5]):
        demo = teacher.demonstrate(np.array(context))
        assert check_grasp(demo.poses[-1], context, DEFAULT_GRASP_DISTANCE, override="") < 0.1


def _min_scaled_distance(contexts, region):
    from alpromp.acquisition import context_length_scales, scaled_sq_distances

    d2 = scaled_sq_distances(contexts, contexts, context_length_scales(region))
    return float(np.sqrt(d2[~np.eye(len(contexts), dtype=bool)].min()))


@pytest.mark.parametrize("candidates", ["grid", "continuous"])
def test_a_batch_spreads_out_and_a_single_proposal_is_the_papers(candidates):
    kwargs = {"seed": 0, "candidates": candidates, "n_dense": 300}
    spread = teach(ActiveLearner(REGION, **kwargs), 4)
    top_k = teach(ActiveLearner(REGION, batch_selection="top_k", **kwargs), 4)
    np.testing.assert_array_equal(np.array(spread.contexts_), np.array(top_k.contexts_))
    np.testing.assert_array_equal(spread.propose(), top_k.propose())
    a, b = spread.propose(batch_size=5), top_k.propose(batch_size=5)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a, spread.propose(batch_size=5))  # deterministic
    assert _min_scaled_distance(a, REGION) > _min_scaled_distance(b, REGION)
    assert REGION.contains(a).all()


def test_a_spread_batch_keeps_away_from_infeasible_labels():
    from alpromp.acquisition import context_length_scales, scaled_sq_distances

    learner = teach(ActiveLearner(REGION, seed=0), 4)
    # infeasible labels where the paper's batch would go after the best candidate
    paper = teach(ActiveLearner(REGION, seed=0, batch_selection="top_k"), 4)
    for context in paper.propose(batch_size=4)[1:]:
        learner.add_infeasible(context)
    batch = learner.propose(batch_size=5)
    d2 = scaled_sq_distances(batch[1:], np.array(learner.infeasible_), context_length_scales(REGION))
    assert d2.min() >= 1.0
    assert learner.get_params()["batch_selection"] == "spread"
    params = learner.get_params()
    del params["batch_selection"]  # a session from before the option opens with the default
    assert ActiveLearner.from_params(params).batch_selection == "spread"
