"""Tests of the simulated grasping world: teacher, executor, IK, preview, determinism."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from alpromp.demonstration import Demonstration
from alpromp.sim import (
    OBJECT_HEIGHT,
    START_POSE,
    TABLE_HEIGHT,
    TASK_REGION,
    InfeasibleContextError,
    Teacher,
    World,
    execute,
    forward_kinematics,
    solve_ik,
)
from alpromp.sim.control import min_jerk
from alpromp.sim.world import HOME_Q


def _grid() -> np.ndarray:
    """4 x 3 positions over the task region, two yaws each (24 contexts)."""
    xs = np.linspace(*TASK_REGION["x"], 4)
    ys = np.linspace(*TASK_REGION["y"], 3)
    out = []
    for i, x in enumerate(xs):
        for j, y in enumerate(ys):
            yaw0 = -np.pi + (i * 3 + j) * (2 * np.pi / 12) * 0.5
            out += [(x, y, yaw0), (x, y, yaw0 + np.pi * 0.75)]
    ctx = np.array(out)
    ctx[:, 2] = (ctx[:, 2] + np.pi) % (2 * np.pi) - np.pi
    return ctx


@pytest.fixture(scope="module")
def world() -> World:
    return World(0)


@pytest.fixture(scope="module")
def demos() -> list[Demonstration | None]:
    teacher = Teacher(seed=0)
    out: list[Demonstration | None] = []
    for ctx in _grid():
        try:
            out.append(teacher.demonstrate(ctx))
        except InfeasibleContextError:
            out.append(None)
    return out


def test_constants() -> None:
    assert pytest.approx(-0.10) == OBJECT_HEIGHT
    assert TABLE_HEIGHT < OBJECT_HEIGHT
    assert set(TASK_REGION) == {"x", "y", "yaw"}
    assert TASK_REGION["x"][1] - TASK_REGION["x"][0] >= 0.4
    assert TASK_REGION["y"][1] - TASK_REGION["y"][0] >= 0.4
    assert START_POSE.shape == (7,)
    assert np.linalg.norm(START_POSE[3:]) == pytest.approx(1.0)
    # HOME_Q really is the start pose
    fk = forward_kinematics(World(0).model, HOME_Q)[0]
    assert np.allclose(fk[:3], START_POSE[:3], atol=1e-4)
    assert abs(abs(fk[3:] @ START_POSE[3:]) - 1.0) < 1e-6


def test_demo_record(demos: list[Demonstration | None]) -> None:
    demo = next(d for d in demos if d is not None)
    n = len(demo.times)
    assert demo.poses.shape == (n, 7) and demo.joint_positions.shape == (n, 7)
    assert demo.context.shape == (3,)
    assert demo.grasp_family in ("top", "side")
    assert np.all(np.diff(demo.times) > 0)
    assert 80.0 < (n - 1) / (demo.times[-1] - demo.times[0]) < 120.0  # about 100 Hz
    assert 2.0 < demo.times[-1] < 8.0
    assert np.allclose(demo.poses[0], START_POSE, atol=1e-9)
    assert np.allclose(np.linalg.norm(demo.poses[:, 3:], axis=1), 1.0)


def test_teacher_demo_is_the_package_record(tmp_path, demos: list[Demonstration | None]) -> None:
    """A teacher's demonstration is the package's ``Demonstration`` (there is no ``sim.Demo``
    alias): it is written and read
    back as it is, joint positions and grasp family included (the outcome stays in memory)."""
    from alpromp import formats, sim

    demo = next(d for d in demos if d is not None)
    assert type(demo) is formats.Demonstration and not hasattr(sim, "Demo")
    assert demo.metadata == {} and demo.outcome.success
    np.testing.assert_array_equal(demo.joint_positions, demo.outcome.joint_positions)
    back = formats.read_demo(formats.write_demo(tmp_path / "demo.h5", demo))
    assert back.equals(demo) and back.grasp_family == demo.grasp_family and back.outcome is None


def test_teacher_replay_success_over_grid(demos: list[Demonstration | None], world: World) -> None:
    """The teacher's demonstrations, replayed at the contexts it was asked for with new pose errors
    (neither the teacher's nor the replay's object lies exactly there), mostly succeed: the
    ceiling of any learner. Failures are physical ones, with a mode."""
    grid = _grid()
    successes = 0
    families = set()
    for k, (ctx, demo) in enumerate(zip(grid, demos, strict=True)):
        if demo is None:
            continue
        out = execute(demo.times, demo.poses, ctx, seed=100 + k, world=world)
        successes += out.success
        families.add(demo.grasp_family)
        assert out.success or out.failure_mode or out.status == "infeasible", out.reason
    rate = successes / len(grid)
    print(f"teacher replay success over {len(grid)} grid contexts: {rate:.3f}")
    assert rate >= 0.9
    assert families == {"top", "side"}


def test_grasp_families_depend_on_distance(demos: list[Demonstration | None]) -> None:
    grid = _grid()
    near = [d.grasp_family for c, d in zip(grid, demos, strict=True) if d and c[0] < 0.45]
    far = [d.grasp_family for c, d in zip(grid, demos, strict=True) if d and c[0] > 0.75]
    assert near.count("top") > len(near) / 2
    assert far.count("side") > len(far) / 2


def test_perturbed_grasp_mostly_fails(demos: list[Demonstration | None], world: World) -> None:
    """Grasps moved by 5 cm are refused by the preview or fail physically, with a mode."""
    rng = np.random.default_rng(3)
    grid = _grid()
    outcomes = []
    for ctx, demo in list(zip(grid, demos, strict=True))[::2]:
        if demo is None:
            continue
        direction = rng.normal(size=3)
        direction[2] *= 0.3
        direction /= np.linalg.norm(direction)
        phase = (demo.times - demo.times[0]) / (demo.times[-1] - demo.times[0])
        poses = demo.poses.copy()
        poses[:, :3] += 0.05 * direction * min_jerk(phase)[:, None]
        out = execute(demo.times, poses, ctx, seed=1, world=world)
        outcomes.append(out.status)
        assert (out.status == "failure") == bool(out.failure_mode), out.reason
    share = 1.0 - outcomes.count("success") / len(outcomes)
    print(f"5 cm grasp perturbation: {share:.2f} of {len(outcomes)} attempts do not succeed")
    assert share >= 0.6


def test_drop_during_lift_is_failure(demos: list[Demonstration | None], world: World) -> None:
    demo = next(d for d in demos if d is not None)
    out = execute(demo.times, demo.poses, demo.context, seed=0, world=world, drop_at=0.5)
    assert out.status == "failure" and out.failure_mode == "slipped", out.reason
    assert out.lift_height < 0.15


def test_trajectory_into_table_is_infeasible(world: World) -> None:
    times = np.linspace(0.0, 2.0, 201)
    goal = np.array([0.55, 0.15, TABLE_HEIGHT - 0.03])
    s = min_jerk(times / times[-1])[:, None]
    poses = np.repeat(START_POSE[None], len(times), axis=0)
    poses[:, :3] = START_POSE[:3] + s * (goal - START_POSE[:3])
    out = execute(times, poses, np.array([0.7, -0.15, 0.0]), world=world)
    assert out.status == "infeasible"
    assert "preview" in out.reason and "table" in out.reason
    assert out.sim_time == 0.0  # not executed


def test_ik_reaches_reachable_poses(demos: list[Demonstration | None], world: World) -> None:
    demo = next(d for d in demos if d is not None)
    res = solve_ik(world.model, demo.poses, HOME_Q, times=demo.times)
    assert res.success
    assert res.pos_err.max() < 0.005 and np.rad2deg(res.rot_err.max()) < 3.0
    # random reachable poses: forward kinematics of configurations near the home posture
    rng = np.random.default_rng(0)
    lo, hi = world.q_lower + 0.05, world.q_upper - 0.05
    q = np.clip(HOME_Q + rng.uniform(-0.6, 0.6, size=(20, 7)), lo, hi)
    targets = forward_kinematics(world.model, q)
    for qi, target in zip(q, targets, strict=True):
        seed = np.clip(qi + rng.uniform(-0.15, 0.15, 7), lo, hi)
        r = solve_ik(world.model, target[None], seed)
        assert r.success, (r.pos_err, r.rot_err)
    # a smooth path through the workspace solved in one go (subsampled + interpolated)
    times = np.linspace(0, 3, 301)
    path = np.repeat(START_POSE[None], len(times), axis=0)
    path[:, 0] += 0.3 * np.sin(times)
    path[:, 1] += 0.2 * np.sin(2 * times)
    path[:, 2] -= 0.15 * times / 3
    r = solve_ik(world.model, path, HOME_Q, times=times)
    assert r.success and r.pos_err.max() < 0.005


def test_ik_reports_unreachable_poses(world: World) -> None:
    far = np.array([[1.6, 0.0, 0.2, 0.0, 0.0, 1.0, 0.0], [0.5, 0.0, 0.1, 0.0, 0.0, 1.0, 0.0]])
    res = solve_ik(world.model, far, HOME_Q)
    assert list(res.ok) == [False, True]
    assert res.n_bad == 1 and res.pos_err[0] > 0.3
    times = np.linspace(0.0, 3.0, 50)
    poses = np.repeat(START_POSE[None], 50, axis=0)
    poses[:, 0] += np.linspace(0.0, 1.2, 50)
    out = execute(times, poses, np.array([0.6, 0.0, 0.0]), world=world)
    assert out.status == "infeasible" and out.reason.startswith("ik:")
    assert out.ik_bad > 0


def test_same_seed_same_outcome(demos: list[Demonstration | None]) -> None:
    demo = next(d for d in demos if d is not None)
    a = execute(demo.times, demo.poses, demo.context, seed=7)
    b = execute(demo.times, demo.poses, demo.context, seed=7)
    assert a.status == b.status and a.reason == b.reason
    assert a.lift_height == b.lift_height
    assert np.array_equal(a.final_qpos, b.final_qpos)
    d1 = Teacher(seed=5).demonstrate(demo.context)
    d2 = Teacher(seed=5).demonstrate(demo.context)
    assert np.array_equal(d1.poses, d2.poses) and np.array_equal(d1.times, d2.times)
    d3 = Teacher(seed=6).demonstrate(demo.context)
    assert not np.array_equal(d1.poses[-1], d3.poses[-1]) or len(d1.times) != len(d3.times)


def test_plan_normalisation_and_validation(demos: list[Demonstration | None], world: World) -> None:
    demo = next(d for d in demos if d is not None)
    poses = demo.poses[::4].copy()
    poses[1::2, 3:] *= -1.02  # sign flips and slightly non-unit, as from a ProMP mean
    out = execute(demo.times[::4] + 3.0, poses, demo.context, world=world)
    assert out.status == "success", out.reason
    with pytest.raises(ValueError, match="shape"):
        execute(demo.times, demo.poses[:, :6], demo.context)
    with pytest.raises(ValueError, match="NaN"):
        bad = demo.poses.copy()
        bad[3, 0] = np.nan
        execute(demo.times, bad, demo.context)
    with pytest.raises(ValueError, match="increasing"):
        execute(demo.times[::-1], demo.poses, demo.context)
    with pytest.raises(ValueError, match="at least 2"):
        execute(demo.times[:1], demo.poses[:1], demo.context)
    with pytest.raises(ValueError, match="context"):
        execute(demo.times, demo.poses, np.zeros(2))


def test_obstacle_scenario() -> None:
    teacher = Teacher(seed=0, obstacle=True)
    centre = np.array([0.5 * sum(TASK_REGION["x"]), 0.5 * sum(TASK_REGION["y"]), 0.3])
    with pytest.raises(InfeasibleContextError, match="obstacle"):
        teacher.demonstrate(centre)
    demo = teacher.demonstrate(np.array([TASK_REGION["x"][0], TASK_REGION["y"][0], 0.5]))
    assert demo.outcome is not None and demo.outcome.success


def test_render_png(tmp_path, demos: list[Demonstration | None]) -> None:
    from alpromp.sim import render_context, render_outcome

    img = render_context(np.array([0.6, 0.0, 0.5]), tmp_path / "ctx.png", width=160, height=120)
    assert img.shape == (120, 160, 3) and img.std() > 5
    assert (tmp_path / "ctx.png").read_bytes()[:4] == b"\x89PNG"
    demo = next(d for d in demos if d is not None)
    render_outcome(demo.outcome, tmp_path / "out.png", width=160, height=120)
    assert (tmp_path / "out.png").stat().st_size > 1000


def test_grip_friction_margin_and_object_mass() -> None:
    """The YCB drill's mass (0.895 kg); one jaw actuator (70 N, the Franka Hand's continuous force)
    with coupled fingers; rubber pads whose friction, not the object's, acts on the grasp. The
    grip holds the drill's weight with a margin, not an absurd one (a far grasp's torque beats it)."""
    from alpromp.sim.world import GRIP_FORCE

    world = World(0)
    m = world.model
    mass = m.body_subtreemass[world.obj_body]
    assert 0.85 < mass < 0.95
    assert m.nu == 8 and m.actuator_forcerange[m.actuator("gripper").id, 1] == GRIP_FORCE == 70.0
    assert m.neq == 1 and m.eq_type[0] == mujoco.mjtEq.mjEQ_JOINT  # the fingers are coupled
    mu = m.geom_friction[world.pad_geoms[0], 0]
    assert all(m.geom_priority[g] > m.geom_priority[world.object_geoms[0]] for g in world.pad_geoms)
    weight = mass * abs(m.opt.gravity[2])
    assert 0.5 <= mu <= 0.8
    assert 3.0 * weight < 2.0 * GRIP_FORCE * mu < 20.0 * weight


def test_worlds_are_independent() -> None:
    a, b = World(0), World(1, obstacle=True)
    assert a.model.geom_contype[a.obstacle_geom] == 0
    assert b.model.geom_contype[b.obstacle_geom] == 1
    a.reset(np.array([0.5, 0.1, 0.2]))
    b.reset(np.array([0.7, -0.1, 1.0]))
    assert np.allclose(a.object_pose()[:2], [0.5, 0.1])
    assert np.allclose(b.object_pose()[:2], [0.7, -0.1])
    assert a.object_pose()[2] == pytest.approx(OBJECT_HEIGHT)
    assert np.allclose(a.tcp_pose()[:3], START_POSE[:3], atol=1e-4)


def test_executor_slows_a_fast_plan_down_or_refuses_it(
    demos: list[Demonstration | None], world: World
) -> None:
    """over_speed: a real controller slows a too-fast plan down (up to MAX_SLOWDOWN); the first
    version refused it. A plan needing more than MAX_SLOWDOWN is refused either way."""
    from alpromp.sim.control import VELOCITY_LIMITS
    from alpromp.sim.executor import MAX_SLOWDOWN

    demo = next(d for d in demos if d is not None)
    speed = np.abs(np.diff(demo.joint_positions, axis=0) / np.diff(demo.times)[:, None])
    fast = demo.times * float(np.max(speed / VELOCITY_LIMITS)) / 2.0  # twice the limit
    refused = execute(fast, demo.poses, demo.context, seed=1, world=world, over_speed="refuse")
    assert refused.status == "infeasible" and refused.reason.startswith("joint velocity")
    slowed = execute(fast, demo.poses, demo.context, seed=1, world=world)
    assert slowed.status == "success", slowed.reason
    too_fast = fast / MAX_SLOWDOWN
    out = execute(too_fast, demo.poses, demo.context, seed=1, world=world)
    assert out.status == "infeasible" and out.reason.startswith("joint velocity")
    with pytest.raises(ValueError, match="over_speed"):
        execute(demo.times, demo.poses, demo.context, over_speed="ignore")


def test_executor_checks_ik_tolerance_on_the_final_approach(
    demos: list[Demonstration | None], world: World
) -> None:
    """ik_check="grasp" (the paper's SQP: least squares, no hard tolerance per waypoint) accepts an
    unreachable waypoint early in the plan that "every_waypoint" refuses; the grasp itself must be
    reached under both."""
    demo = next(d for d in demos if d is not None)
    poses = demo.poses.copy()
    k = len(poses) // 3
    poses[k, 2] += 1.0  # one waypoint a metre above the reachable workspace
    strict = execute(demo.times, poses, demo.context, seed=1, world=world, ik_check="every_waypoint")
    assert strict.status == "infeasible" and strict.reason.startswith("ik:")
    relaxed = execute(demo.times, poses, demo.context, seed=1, world=world)
    assert not relaxed.reason.startswith("ik:"), relaxed.reason
    far = demo.poses.copy()
    far[-3:, 0] += 1.0  # the grasp out of reach
    for check in ("grasp", "every_waypoint"):
        out = execute(demo.times, far, demo.context, seed=1, world=world, ik_check=check)
        assert out.status == "infeasible" and out.reason.startswith("ik:"), check
    with pytest.raises(ValueError, match="ik_check"):
        execute(demo.times, demo.poses, demo.context, ik_check="none")


def test_check_plan_refuses_what_execute_refuses_before_moving(
    demos: list[Demonstration | None], world: World
) -> None:
    """check_plan is execute's kinematic half: the same verdict and reason as an execution with the
    object exactly in place, without running the physics."""
    from alpromp.sim import check_plan

    demo = next(d for d in demos if d is not None)
    far = demo.poses.copy()
    far[-3:, 0] += 1.0  # the grasp out of reach
    into_table = demo.poses.copy()
    into_table[len(into_table) // 2 :, 2] = TABLE_HEIGHT - 0.05
    plans = {"demo": demo.poses, "far": far, "into the table": into_table}
    for name, poses in plans.items():
        reason = check_plan(demo.times, poses, demo.context, world=world)
        out = execute(demo.times, poses, demo.context, seed=1, world=world, pose_error=(0.0, 0.0))
        if name == "demo":
            assert reason is None and out.status == "success", out.reason
        else:
            assert out.status == "infeasible" and out.sim_time == 0.0, (name, out.reason)
            assert reason == out.reason, name
    strict = check_plan(demo.times, far, demo.context, world=world, ik_check="every_waypoint")
    assert strict.startswith("ik:") and "of the final approach" not in strict
    with pytest.raises(ValueError, match="ik_check"):
        check_plan(demo.times, demo.poses, demo.context, ik_check="none")


def test_an_execution_after_its_check_equals_one_without(demos: list[Demonstration | None]) -> None:
    """The kinematic plan check_plan leaves on the world is what execute would compute."""
    from alpromp.sim import check_plan

    demo = next(d for d in demos if d is not None)
    checked = World(0)
    assert check_plan(demo.times, demo.poses, demo.context, world=checked) is None
    assert len(checked.ik_cache) == 1
    reused = execute(demo.times, demo.poses, demo.context, seed=3, world=checked)
    assert len(checked.ik_cache) == 1  # the check's entry served the execution
    fresh = execute(demo.times, demo.poses, demo.context, seed=3, world=World(0))
    for name in ("status", "reason", "failure_mode", "placed_context", "final_qpos", "joint_positions"):
        assert np.array_equal(getattr(reused, name), getattr(fresh, name)), name


def test_batched_chain_kinematics_equal_mujoco(world: World) -> None:
    """The numpy chain behind the batched IK refinement against MuJoCo's own kinematics."""
    from alpromp.sim.ik import _Chain, _Kin

    kin = _Kin(world.model)
    chain = _Chain(world.model, kin.jid)
    q = np.random.default_rng(3).uniform(kin.lo, kin.hi, (20, 7))
    pos, rot, axes, anchors = chain.forward(q)
    for i in range(len(q)):
        p, r = kin.fk(q[i])
        np.testing.assert_allclose(pos[i], p, atol=1e-12)
        np.testing.assert_allclose(rot[i], r, atol=1e-12)
        jac = np.concatenate([np.cross(axes[i], pos[i] - anchors[i]), axes[i]], axis=1).T
        np.testing.assert_allclose(jac, kin.jac(p), atol=1e-12)


def test_each_tasks_world_marks_its_own_region():
    """The region marker lies over the task's region: the scene's own for the drill, moved and
    resized for the mug (whose region reaches farther)."""
    from alpromp.sim.tasks import get_task
    from alpromp.sim.world import TASK_REGION, World, load_model

    scene = load_model()
    gid = scene.geom("region").id
    drill = get_task("drill").world(0)
    np.testing.assert_allclose(drill.model.geom_pos[gid], scene.geom_pos[gid], atol=1e-12)
    np.testing.assert_allclose(drill.model.geom_size[gid], scene.geom_size[gid], atol=1e-12)
    mug = get_task("mug")
    world = mug.world(0)
    (x0, x1), (y0, y1) = mug.region["x"], mug.region["y"]
    np.testing.assert_allclose(world.model.geom_pos[gid, :2], [(x0 + x1) / 2, (y0 + y1) / 2])
    np.testing.assert_allclose(world.model.geom_size[gid, :2], [(x1 - x0) / 2, (y1 - y0) / 2])
    assert tuple(mug.region["x"]) != tuple(TASK_REGION["x"])
    assert World(0).model.geom_pos[gid, 2] == scene.geom_pos[gid, 2]  # on the table, as drawn
