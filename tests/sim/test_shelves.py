"""Tests of the shelves task: planar-height contexts, the shelf under the mug, the teacher and the
executor at shelf heights, and that the planar tasks keep their planar types."""

from __future__ import annotations

import numpy as np
import pytest

from alpromp.context import PlanarContextMap, TaskRegion
from alpromp.context_types import BoxRegion, FrameMap, get_context_type
from alpromp.sim import InfeasibleContextError, Teacher, check_plan, execute
from alpromp.sim.executor import validate_plan
from alpromp.sim.grasp import jaw_options
from alpromp.sim.tasks import get_task
from alpromp.sim.tasks.mug import MUG_HEIGHT, mug_attempts
from alpromp.sim.tasks.shelves import SHELVES_REGION, shelves_attempts
from alpromp.sim.world import SHELF_HALF_SIZE, TABLE_HEIGHT, pose_error_offset


@pytest.fixture(scope="module")
def teacher() -> Teacher:
    return Teacher(seed=0, task="shelves")


def test_the_task_has_the_planar_height_type_and_the_others_stay_planar() -> None:
    task = get_task("shelves")
    kind = get_context_type("planar-height")
    assert task.context_type == "planar-height" and task.kind is kind
    region = task.task_region()
    assert isinstance(region, BoxRegion) and region == kind.region(SHELVES_REGION)
    assert region.context_type == "planar-height" and region.dim == 4
    cmap = task.context_map
    assert isinstance(cmap, FrameMap) and cmap.context_type is kind and cmap.object_height == MUG_HEIGHT
    pose = cmap.object_poses(np.array([0.7, 0.1, 0.2, np.pi / 2]))[0]
    assert np.allclose(pose[:3], [0.7, 0.1, 0.2 + MUG_HEIGHT])
    for name in ("drill", "drill-obstacle", "mug"):
        planar = get_task(name)
        assert planar.context_type == "planar" and not planar.shelf
        assert type(planar.task_region()) is TaskRegion
        assert type(planar.context_map) is PlanarContextMap


@pytest.mark.parametrize("z", [0.0, 0.12, 0.30])
def test_the_shelf_holds_the_mug_at_the_context_height(z: float) -> None:
    world = get_task("shelves").world(0)
    m = world.model
    assert np.allclose(m.geom_size[world.shelf_geom], SHELF_HALF_SIZE)
    world.reset(np.array([0.7, -0.05, z, 1.0]))
    shelf_top = world.data.geom_xpos[world.shelf_geom, 2] + SHELF_HALF_SIZE[2]
    assert shelf_top == pytest.approx(TABLE_HEIGHT + z)
    world.step(int(1.0 / world.dt))  # one second of physics
    pose = world.object_pose()
    assert pose[2] == pytest.approx(MUG_HEIGHT + z, abs=1e-3)
    assert np.allclose(pose[:2], [0.7, -0.05], atol=1e-3) and world.object_tilt() < 0.01
    assert world.contact_summary()["object_table"]  # it rests on the shelf


def test_the_pose_error_is_the_planar_draw_with_none_in_z() -> None:
    planar = pose_error_offset(np.random.default_rng(4), (0.004, 0.05))
    height = pose_error_offset(np.random.default_rng(4), (0.004, 0.05), dim=4)
    assert height[2] == 0.0 and np.array_equal(height[[0, 1, 3]], planar)
    assert np.array_equal(pose_error_offset(np.random.default_rng(4), (0.0, 0.0), dim=4), np.zeros(4))


def test_the_teacher_grasps_the_mug_raised_with_its_shelf(teacher: Teacher) -> None:
    ctx = np.array([0.65, 0.05, 0.2, 0.3])
    planar = mug_attempts(ctx[[0, 1, 3]])
    raised = shelves_attempts(ctx)
    assert [g.family for g in raised] == [g.family for g in planar]
    assert np.allclose([g.position - p.position for g, p in zip(raised, planar, strict=True)], [0, 0, 0.2])
    demo = teacher.demonstrate(ctx)
    assert demo.context.shape == (4,) and demo.outcome.success
    assert demo.poses[-1, 2] > TABLE_HEIGHT + 0.2  # grasped above the shelf's top


def test_the_far_low_corner_is_out_of_reach_and_the_executor_refuses_it(teacher: Teacher) -> None:
    far = np.array([SHELVES_REGION["x"][1], 0.15, 0.0, 0.0])  # rim grasps only, beyond reach
    with pytest.raises(InfeasibleContextError, match="no successful demonstration"):
        teacher.demonstrate(far)
    demo = teacher.demonstrate(np.array([0.65, 0.0, 0.3, 0.0]))
    poses = demo.poses.copy()
    poses[:, 0] += 0.35  # the same grasp 35 cm farther out, on the highest shelf
    out = execute(demo.times, poses, np.array([1.0, 0.0, 0.3, 0.0]), world=teacher.world)
    assert out.status == "infeasible" and out.reason.startswith("ik:")
    with pytest.raises(ValueError, match=r"shape \(4,\)"):
        validate_plan(demo.times, demo.poses, np.zeros(3), dim=4)


def test_the_collision_preview_sees_the_shelf() -> None:
    teacher = Teacher(seed=0, task="shelves", variability=0.0)
    # straight down onto the shelf top beside the mug, the fingers reaching below it
    point = np.array([0.65, 0.08, TABLE_HEIGHT + 0.15 + 0.01])
    grasp = jaw_options("test", point, np.array([0.0, 0.0, -1.0]), np.array([1.0, 0.0, 0.0]), np.zeros(3))[0]
    times, poses = teacher.trajectory(grasp, np.random.default_rng(0))
    reason = check_plan(times, poses, np.array([0.65, 0.0, 0.15, 0.0]), world=teacher.world)
    assert reason is not None and "hits the shelf" in reason
    assert check_plan(times, poses, np.array([0.65, 0.0, 0.0, 0.0]), world=teacher.world) is None
