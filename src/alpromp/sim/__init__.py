"""Simulated KUKA iiwa14 grasping world (MuJoCo): IK, PD control, scripted teacher, executor.

Public API::

    from alpromp.sim import World, Teacher, execute, Outcome, InfeasibleContextError
    from alpromp.sim import OBJECT_HEIGHT, TASK_REGION, START_POSE, CONTEXT_MAP, get_task

    demo = Teacher(seed=0).demonstrate(context)        # a Demonstration, or InfeasibleContextError
    outcome = execute(demo.times, demo.poses, context)  # Outcome(status, reason, failure_mode, ...)

``context`` is always the perceived object pose; the object truly lies at it plus a seeded pose
error (``execute(..., pose_error=POSE_ERROR)``), and an executed grasp fails by physics, in one of
``FAILURE_MODES``.

A demonstration is :class:`alpromp.demonstration.Demonstration`, the package's one demonstration
record, with the simulator's ``joint_positions``, ``grasp_family`` and verifying ``outcome`` filled in.

Poses are ``(x, y, z, qw, qx, qy, qz)`` in the robot base frame (see docs/architecture.md).
The world frame of the MuJoCo model is the robot base frame; the table top is at
``TABLE_HEIGHT = -0.20`` (the robot stands on a 20 cm pedestal), the object frame origin (the
centre of the drill's handle) at ``OBJECT_HEIGHT = -0.10``; ``CONTEXT_MAP`` is the context map
:class:`~alpromp.context.PlanarContextMap` at that height. These are the paper's drill task's;
the benchmark's tasks (:mod:`alpromp.sim.tasks`, ``get_task(name)``) each bring their own object,
region and grasps, and ``Teacher(task=...)`` demonstrates any of them.
"""

from __future__ import annotations

import os
import sys

if "mujoco" not in sys.modules:  # headless rendering needs a backend chosen before import
    os.environ.setdefault("MUJOCO_GL", "egl")

from alpromp.sim.executor import (  # noqa: E402
    FAILURE_MODES,
    POSE_ERROR,
    STATUSES,
    Outcome,
    check_plan,
    execute,
    validate_plan,
)
from alpromp.sim.grasp import GraspCandidate  # noqa: E402
from alpromp.sim.ik import IKResult, forward_kinematics, solve_ik  # noqa: E402
from alpromp.sim.render import render_context, render_outcome, render_world  # noqa: E402
from alpromp.sim.tasks import Task, get_task, task_names  # noqa: E402
from alpromp.sim.tasks.drill import grasp_candidates  # noqa: E402
from alpromp.sim.teacher import InfeasibleContextError, Teacher  # noqa: E402
from alpromp.sim.world import (  # noqa: E402
    CONTEXT_MAP,
    GRIPPER_OPEN,
    HOME_Q,
    OBJECT_HEIGHT,
    OBSTACLE_CENTER,
    OBSTACLE_HALF_SIZE,
    START_POSE,
    TABLE_HEIGHT,
    TASK_REGION,
    World,
    object_pose_from_context,
)

__all__ = [
    "CONTEXT_MAP",
    "FAILURE_MODES",
    "GRIPPER_OPEN",
    "HOME_Q",
    "OBJECT_HEIGHT",
    "OBSTACLE_CENTER",
    "OBSTACLE_HALF_SIZE",
    "POSE_ERROR",
    "STATUSES",
    "START_POSE",
    "TABLE_HEIGHT",
    "TASK_REGION",
    "GraspCandidate",
    "IKResult",
    "InfeasibleContextError",
    "Outcome",
    "Task",
    "Teacher",
    "World",
    "check_plan",
    "execute",
    "forward_kinematics",
    "get_task",
    "grasp_candidates",
    "object_pose_from_context",
    "render_context",
    "render_outcome",
    "render_world",
    "solve_ik",
    "task_names",
    "validate_plan",
]
