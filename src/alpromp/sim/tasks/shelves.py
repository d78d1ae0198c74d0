"""A task of another context type: pick up the mug from shelves of different heights.

The contexts are ``planar-height`` (:mod:`alpromp.context_types`): ``(x, y, z, yaw)``, the mug
standing upright at ``(x, y)`` turned by ``yaw`` on a shelf whose top lies ``z`` above the table
(a 20 x 20 cm box under the mug, :data:`~alpromp.sim.world.SHELF_HALF_SIZE`, moved with it; the
collision preview and the physics see it like the table). The teacher grasps as in the ``mug``
task (:func:`~alpromp.sim.tasks.mug.mug_attempts`: by the handle when it faces the robot, by the
rim otherwise), each grasp raised with the mug by ``z``. The region spans the arm's reach in x
and 0 to 30 cm of shelf height: a higher shelf brings the mug nearer the shoulder (0.36 m above
the base), so how far out a grasp reaches changes with the height as well as with the yaw, and
the boundary between feasible and infeasible contexts lies inside the region.

The robot knows the shelf's height: the pose error of the perceived pose is the planar tasks'
(x, y and yaw, :data:`~alpromp.sim.executor.POSE_ERROR`), none in z
(:func:`~alpromp.sim.world.pose_error_offset`).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from alpromp.sim.grasp import GraspCandidate
from alpromp.sim.tasks.base import Task, register_task
from alpromp.sim.tasks.mug import MUG_FOOTPRINT, MUG_HEIGHT, mug_attempts

__all__ = ["SHELVES", "SHELVES_REGION", "shelves_attempts"]

#: The task region: x out to the arm's reach, shelf heights 0 to 0.30 m above the table, all yaws.
SHELVES_REGION: dict[str, tuple[float, float]] = {
    "x": (0.55, 0.95),
    "y": (-0.15, 0.15),
    "z": (0.0, 0.30),
    "yaw": (-float(np.pi), float(np.pi)),
}


def shelves_attempts(context: np.ndarray) -> list[GraspCandidate]:
    """The teacher's grasps for ``(x, y, z, yaw)``, in order: the mug's at ``(x, y, yaw)``
    (:func:`~alpromp.sim.tasks.mug.mug_attempts`), raised by ``z``."""
    x, y, z, yaw = (float(v) for v in context)
    raised = np.array([0.0, 0.0, z])
    return [replace(g, position=g.position + raised) for g in mug_attempts(np.array([x, y, yaw]))]


SHELVES = register_task(
    Task(
        "shelves",
        "the mug on shelves 0-30 cm high (planar-height contexts): by the handle or the rim, to full reach",
        object_asset="mug",
        object_height=MUG_HEIGHT,
        region=SHELVES_REGION,
        footprint=MUG_FOOTPRINT,
        attempts=shelves_attempts,
        context_type="planar-height",
        shelf=True,
    )
)
