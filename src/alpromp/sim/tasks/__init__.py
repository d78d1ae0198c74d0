"""The benchmark's tasks: each a named object, task region, teacher's grasps and scene.

A :class:`Task` is everything that makes one simulated grasping task: the object (an MJCF body in
``alpromp/sim/assets/objects``), where it rests (the context map g of its context type, Eq.
(15)), the task region the teacher is asked over, its footprint, whether the feasibility
scenario's obstacle stands on the table or a shelf under the object, and the teacher's grasps in
the order a person would try them. Tasks are registered by name, like the strategies::

    from alpromp.sim.tasks import get_task, task_names
    task = get_task("drill")
    teacher = Teacher(seed=0, task=task)       # demonstrates on task.world(...)

Registered here: ``drill`` (the paper's task, Sec. V-B), ``drill-obstacle`` (the paper's
feasible/infeasible scenario, Sec. V-C), ``mug`` (grasp modes that switch with the mug's yaw,
and a region out to the arm's reach) and ``shelves`` (the mug on shelves of different heights:
``planar-height`` contexts ``(x, y, z, yaw)``).
"""

from alpromp.sim.tasks import drill as _drill  # noqa: F401  (registers the drill tasks)
from alpromp.sim.tasks import mug as _mug  # noqa: F401  (registers the mug task)
from alpromp.sim.tasks import shelves as _shelves  # noqa: F401  (registers the shelves task)
from alpromp.sim.tasks.base import Task, get_task, object_overlaps_obstacle, register_task, task_names

__all__ = ["Task", "get_task", "object_overlaps_obstacle", "register_task", "task_names"]
