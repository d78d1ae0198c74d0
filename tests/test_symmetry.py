"""Object symmetry: contexts whose yaws differ by 2 pi / n are one task instance."""

from __future__ import annotations

import math

import numpy as np
import pytest

from alpromp.context import PlanarContextMap, TaskRegion, check_symmetry, yaw_period
from alpromp.learner import ActiveLearner
from alpromp.poses import quat_multiply, rotation_angle, yaw_quaternion
from alpromp.store import Session
from test_cli_session import alpromp
from test_learner import REGION, START, TOP_GRASP
from test_store import synthetic_demo

G = PlanarContextMap()


def grasp_demo(context, offset=0.0, n=80, duration=2.0):
    """Minimum-jerk path from START to the top grasp of ``context`` turned by ``offset`` about the
    object's z axis (the same object frame as ``test_learner.fake_demo`` for ``offset`` 0)."""
    t = np.linspace(0.0, duration, n)
    s = t / duration
    s = (10 * s**3 - 15 * s**4 + 6 * s**5)[:, None]
    grasp = np.r_[TOP_GRASP[:3], quat_multiply(yaw_quaternion(np.array(offset)), TOP_GRASP[3:])]
    goal = G.to_base_frame(grasp, np.asarray(context, dtype=float)[None])[0]
    if goal[3:] @ START[3:] < 0:
        goal[3:] *= -1
    poses = (1 - s) * START + s * goal
    poses[:, 3:] /= np.linalg.norm(poses[:, 3:], axis=1, keepdims=True)
    return t, poses, grasp


def teach(learner, n, offset=0.0):
    for _ in range(n):
        ctx = learner.propose()[0]
        t, p, _ = grasp_demo(ctx, offset)
        learner.add_demonstration(t, p, ctx)
    return learner


def assert_same_state(a, b):
    """Two states (nested dicts / lists / arrays) equal up to rounding."""
    if isinstance(a, dict):
        assert a.keys() == b.keys()
        for key in a:
            assert_same_state(a[key], b[key])
    elif isinstance(a, np.ndarray) or (isinstance(a, list) and a and not isinstance(a[0], (dict, str))):
        np.testing.assert_allclose(np.asarray(a, dtype=float), np.asarray(b, dtype=float), atol=1e-9)
    elif isinstance(a, list):
        assert len(a) == len(b)
        for x, y in zip(a, b, strict=True):
            assert_same_state(x, y)
    else:
        assert a == b


# ----------------------------------------------------------------------------- parameters


@pytest.mark.parametrize("bad", [0, -2, 1.5, True, "2", None])
def test_bad_symmetry_is_a_clear_error(bad):
    with pytest.raises(ValueError, match=r"symmetry must be an integer >= 1 .*2 pi / symmetry"):
        ActiveLearner(REGION, symmetry=bad).propose()
    with pytest.raises(ValueError, match="symmetry must be an integer >= 1"):
        check_symmetry(bad)


def test_symmetry_is_a_parameter_and_old_params_open_without_it():
    learner = ActiveLearner(REGION, symmetry=2)
    assert learner.get_params()["symmetry"] == 2
    assert ActiveLearner.from_params(learner.get_params()).symmetry == 2
    old = ActiveLearner(REGION).get_params()
    del old["symmetry"]
    assert ActiveLearner.from_params(old).symmetry == 1


def test_symmetry_one_changes_nothing():
    """The default region's grid and a context's yaw are exactly those without symmetry."""
    assert np.array_equal(REGION.grid(0.05, 8, 1), REGION.grid(0.05, 8))
    assert REGION.canonical_yaw_range(1) == REGION.yaw
    ctx = np.array([[0.5, 0.0, 3.0], [0.5, 0.0, -6.0]])
    assert np.array_equal(REGION.canonical(ctx, 1), ctx)
    narrow = TaskRegion((0.4, 0.6), (-0.1, 0.1), (0.2, 1.0))
    assert np.array_equal(narrow.grid(0.1, 5, 1), narrow.grid(0.1, 5))


# ----------------------------------------------------------------------------- canonical yaw


@pytest.mark.parametrize("n", [2, 3, 4])
def test_canonical_yaw_of_all_orientations_is_minus_to_plus_pi_over_n(n):
    period = yaw_period(n)
    assert REGION.canonical_yaw_range(n) == pytest.approx((-math.pi / n, math.pi / n))
    yaws = np.linspace(-2 * math.pi, 2 * math.pi, 101)
    ctx = np.column_stack([np.full(101, 0.5), np.zeros(101), yaws])
    canon = REGION.canonical(ctx, n)[:, 2]
    assert np.all((canon >= -math.pi / n) & (canon < math.pi / n))
    k = (yaws - canon) / period  # the same instance: a whole number of periods away
    np.testing.assert_allclose(k, np.round(k), atol=1e-9)


def test_canonical_yaw_of_a_restricted_region():
    """Wider than a period: the period centred on the range; narrower: the range itself."""
    wide = TaskRegion((0.4, 0.6), (-0.1, 0.1), (0.0, 1.5 * math.pi))
    assert wide.canonical_yaw_range(2) == pytest.approx((0.25 * math.pi, 1.25 * math.pi))
    assert wide.canonical([0.5, 0.0, 0.0], 2)[0, 2] == pytest.approx(math.pi)
    grid_yaw = np.unique(np.round(wide.grid(0.1, 4, 2)[:, 2], 9))
    assert len(grid_yaw) == 4 and wide.contains(wide.grid(0.1, 4, 2)).all()
    narrow = TaskRegion((0.4, 0.6), (-0.1, 0.1), (-math.pi / 4, math.pi / 4))
    assert narrow.canonical_yaw_range(2) == narrow.yaw
    assert narrow.canonical([0.5, 0.0, math.pi - 0.1], 2)[0, 2] == pytest.approx(-0.1)
    np.testing.assert_array_equal(narrow.grid(0.1, 5, 2), narrow.grid(0.1, 5))
    # a context of the narrow region turned by pi is in it
    learner = ActiveLearner(narrow, symmetry=2)
    learner.add_infeasible([0.5, 0.0, math.pi - 0.1])
    assert learner.infeasible_[0][2] == pytest.approx(-0.1)


@pytest.mark.parametrize("n", [2, 4])
def test_grid_and_proposals_lie_in_the_canonical_range(n):
    learner = teach(ActiveLearner(REGION, seed=1, symmetry=n, n_yaw=6), 5)
    low, high = REGION.canonical_yaw_range(n)
    yaws = learner.grid_[:, 2]
    assert np.all((yaws >= low - 1e-12) & (yaws < high))
    assert len(np.unique(np.round(yaws, 9))) == 6  # one period in six, the ends not both
    assert len(learner.grid_) == len(REGION.grid(0.05, 6))
    batch = learner.propose(5)
    assert np.all((batch[:, 2] >= low - 1e-12) & (batch[:, 2] < high))
    continuous = teach(ActiveLearner(REGION, seed=1, symmetry=n, candidates="continuous", n_dense=200), 5)
    for proposal in (np.array(continuous.contexts_), continuous.propose(3)):
        assert np.all((proposal[:, 2] >= low - 1e-12) & (proposal[:, 2] <= high + 1e-12))


def test_a_label_at_the_turned_yaw_removes_the_canonical_candidate():
    learner = ActiveLearner(REGION, symmetry=2)
    learner.propose()
    cell = learner.grid_[17]
    learner.add_infeasible(cell + [0.0, 0.0, math.pi - 0.01])  # within a quarter yaw cell, turned
    assert not learner.available_[17] and learner.available_.sum() == len(learner.grid_) - 1
    np.testing.assert_allclose(learner.infeasible_[0], cell + [0.0, 0.0, -0.01], atol=1e-12)


# ----------------------------------------------------------------------------- demonstrations


def test_demonstrations_at_turned_yaws_give_the_same_learner():
    """A demonstration of a box at yaw psi is one at psi + pi (the same physical scene): taught
    with the contexts turned by +-pi, the learner is the one taught with the canonical ones."""
    canonical = teach(ActiveLearner(REGION, seed=2, symmetry=2), 6)
    turned = ActiveLearner(REGION, seed=2, symmetry=2)
    for i, ctx in enumerate(canonical.contexts_):
        t, p, _ = grasp_demo(ctx)
        shifted = ctx + [0.0, 0.0, math.pi if i % 2 else -math.pi]
        turned.add_demonstration(t, p, PlanarContextMap.wrap_yaw(shifted) if i % 3 else shifted)
    assert_same_state(canonical.to_dict(), turned.to_dict())


def test_the_canonical_object_frame_sees_the_demonstration_from_the_turned_frame():
    """What add_demonstration stores for a demonstration at psi + pi: the trajectory in the object
    frame at psi, which is its trajectory in the frame at psi + pi turned by pi about the object's
    z axis (x, y -> -x, -y; q -> q_pi q): for a box the same object frame."""
    ctx = np.array([0.55, 0.05, 0.4])
    t, p, _ = grasp_demo(ctx + [0.0, 0.0, math.pi])
    learner = ActiveLearner(REGION, symmetry=2)
    learner.add_demonstration(t, p, ctx + [0.0, 0.0, math.pi])
    np.testing.assert_allclose(learner.contexts_[0], ctx, atol=1e-12)
    in_turned = G.to_object_frame(p, (ctx + [0.0, 0.0, math.pi])[None])
    seen = np.column_stack(
        [
            -in_turned[:, 0],
            -in_turned[:, 1],
            in_turned[:, 2],
            quat_multiply(yaw_quaternion(math.pi), in_turned[:, 3:]),
        ]
    )
    stored = G.to_object_frame(p, ctx[None])
    np.testing.assert_allclose(seen[:, :3], stored[:, :3], atol=1e-12)
    np.testing.assert_allclose(rotation_angle(seen[:, 3:], stored[:, 3:]), 0.0, atol=1e-6)


# ----------------------------------------------------------------------------- plans


@pytest.mark.parametrize("frame", ["object", "base"])
def test_a_plan_at_a_turned_yaw_is_the_plan_and_turns_the_wrist_the_shorter_way(frame):
    """Taught grasps a quarter turn from the box's axis: at yaw 1.0 the canonical frame's grasp
    would turn the wrist by 1 + pi/2 = 2.57 rad, the box turned by pi by 0.57 rad; at yaw -1.0 the
    canonical frame's is the shorter. Equivalent yaws give the same plan, from the start."""
    offset = math.pi / 2
    learner = teach(ActiveLearner(REGION, seed=0, symmetry=2, frame=frame), 8, offset)
    for psi, k_short in ((1.0, 1), (-1.0, 0)):
        ctx = np.array([0.55, 0.0, psi])
        plans = [learner.plan(ctx + [0.0, 0.0, d]) for d in (0.0, math.pi, -math.pi, 2 * math.pi)]
        for other in plans[1:]:
            np.testing.assert_allclose(other.poses, plans[0].poses, atol=1e-9)
        poses = plans[0].poses
        _, _, grasp = grasp_demo(ctx, offset)
        short = G.to_base_frame(grasp, (ctx + [0.0, 0.0, k_short * math.pi])[None])[0]
        long = G.to_base_frame(grasp, (ctx + [0.0, 0.0, (1 - k_short) * math.pi])[None])[0]
        np.testing.assert_allclose(poses[-1, :3], short[:3], atol=0.01)
        assert rotation_angle(poses[-1, 3:], short[3:]) < 0.05
        turn = rotation_angle(poses[0, 3:], poses[-1, 3:])
        assert turn == pytest.approx(
            abs(PlanarContextMap.wrap_yaw(psi + offset + k_short * math.pi)), abs=0.05
        )
        assert turn < rotation_angle(START[3:], long[3:])
        np.testing.assert_allclose(poses[0, :3], START[:3], atol=0.01)


def test_plans_without_symmetry_are_unchanged_by_the_new_code_path():
    """symmetry 1: one object frame, the plan of the context as given."""
    learner = teach(ActiveLearner(REGION, seed=0), 5, math.pi / 2)
    ctx = np.array([0.55, 0.0, 1.0])
    plan = learner.plan(ctx)
    _, _, grasp = grasp_demo(ctx, math.pi / 2)
    goal = G.to_base_frame(grasp, ctx[None])[0]
    assert rotation_angle(plan.poses[-1, 3:], goal[3:]) < 0.05


# ----------------------------------------------------------------------------- session


def _session(tmp_path, **config):
    cfg = {
        "name": "box",
        "region": {"x": [0.35, 0.8], "y": [-0.25, 0.25], "yaw": ["-pi", "pi"]},
        "hyper": {"grid_step": 0.1, "n_yaw": 4},
        "symmetry": 2,
        **config,
    }
    return Session.create(tmp_path / "box", cfg)


def test_a_session_with_symmetry_proposes_in_the_canonical_range_and_answers_turned_poses(tmp_path):
    from alpromp.picture import session_panel

    with _session(tmp_path) as s:
        assert s.config["learner_params"]["symmetry"] == 2 and s.symmetry == 2
        assert s.canonical_yaw_range == pytest.approx((-math.pi / 2, math.pi / 2))
        batch = s.next(3)
        assert np.all(np.abs(batch[:, 2]) <= math.pi / 2)
        # the teacher puts the box down turned by pi, 1 cm and 0.02 rad off: that answers it
        measured = batch[0] + [0.01, 0.0, math.pi + 0.02]
        measured[2] = PlanarContextMap.wrap_yaw(measured[2])
        t, p = synthetic_demo(measured)
        s.add(times=t, poses=p, context=measured)
        s.infeasible(batch[1] - [0.0, 0.0, math.pi])
        np.testing.assert_allclose(s.pending(), batch[2:])
        panel, warning = session_panel(s, s.pending(), grid=6, n_yaw=4)
        assert warning is None
        assert np.all((panel["contexts"][:, 2] >= -math.pi / 2) & (panel["contexts"][:, 2] < math.pi / 2))
        # equivalent plans
        a, b = s.plan(batch[0]), s.plan(batch[0] + [0.0, 0.0, math.pi])
        np.testing.assert_allclose(a.poses, b.poses, atol=1e-9)


def test_session_new_accepts_the_symmetry_key_and_refuses_a_bad_one(tmp_path):
    cfg = tmp_path / "box.yaml"
    cfg.write_text("name: box\nregion: {x: [0.35, 0.8], y: [-0.25, 0.25]}\nsymmetry: 2\n")
    assert "created session" in alpromp("session", "new", tmp_path / "s", "--config", cfg).stdout
    with Session.open(tmp_path / "s") as s:
        assert s.symmetry == 2
    assert "symmetry: 2" in alpromp("session", "config", tmp_path / "s").stdout
    cfg.write_text("name: box\nregion: {x: [0.35, 0.8], y: [-0.25, 0.25]}\nsymmetry: 0\n")
    proc = alpromp("session", "new", tmp_path / "t", "--config", cfg, check=False)
    assert proc.returncode != 0 and "symmetry must be an integer >= 1" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_the_success_model_measures_yaw_modulo_the_period():
    """A practice failure just inside one end of the canonical yaw range is evidence just inside
    the other end: the two are 0.1 rad apart modulo pi for a box."""
    learner = teach(ActiveLearner(REGION, seed=0, n_initial=1, symmetry=2), 2)
    near_end = np.array([0.55, 0.0, np.pi / 2 - 0.05])
    other_end = np.array([0.55, 0.0, -np.pi / 2 + 0.05])
    before = learner.success_probability(other_end[None])[0]
    for _ in range(3):
        learner.add_outcome(near_end, learner.plan(near_end), False)
    assert learner.success_probability(other_end[None])[0] < before - 0.1
