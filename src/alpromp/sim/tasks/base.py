"""A simulated task (:class:`Task`) and the registry of tasks by name; the package
:mod:`alpromp.sim.tasks` registers the benchmark's tasks (its modules ``drill`` and ``mug``
build on this one) and exports all of it."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

from alpromp.context import PlanarContextMap, TaskRegion
from alpromp.context_types import BoxRegion, ContextType, FrameMap, get_context_type
from alpromp.sim.grasp import GraspCandidate
from alpromp.sim.world import OBSTACLE_CENTER, OBSTACLE_HALF_SIZE, World

__all__ = ["Task", "get_task", "object_overlaps_obstacle", "register_task", "task_names"]


def object_overlaps_obstacle(
    context: np.ndarray, footprint: tuple[float, float, float, float], margin: float = 0.01
) -> bool:
    """Whether an object's footprint ``(x_min, x_max, y_min, y_max)`` (its object frame) at
    ``context`` overlaps the obstacle grown by ``margin`` (m) (separating axes)."""
    x, y, yaw = (float(v) for v in context)
    x0, x1, y0, y1 = footprint
    r = PlanarContextMap.rotation(yaw)[:2, :2]
    corners = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]]) @ r.T + [x, y]
    c = np.asarray(OBSTACLE_CENTER[:2])
    h = np.asarray(OBSTACLE_HALF_SIZE[:2]) + margin
    box = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * h + c
    for axis in (np.array([1.0, 0.0]), np.array([0.0, 1.0]), r[:, 0], r[:, 1]):
        a, b = corners @ axis, box @ axis
        if a.max() < b.min() or b.max() < a.min():
            return False
    return True


@dataclass(frozen=True)
class Task:
    """One simulated grasping task.

    Attributes
    ----------
    name : str
        Registry name.
    description : str
        One line for reports.
    object_asset : str
        The object's MJCF body: ``alpromp/sim/assets/objects/<object_asset>.xml``.
    object_height : float
        z (base frame) of the object frame's origin when the object rests on the table.
    region : mapping of str to (float, float)
        The task region: ``(low, high)`` of each dimension of the context type (``x``, ``y``
        (m) and ``yaw`` (rad) for ``planar``; also ``z`` (m) for ``planar-height``).
    footprint : (float, float, float, float)
        ``(x_min, x_max, y_min, y_max)`` of the object in its own frame (m).
    attempts : callable
        ``attempts(context) -> list[GraspCandidate]``: the teacher's grasps for a context, in the
        order it tries them.
    obstacle : bool
        Whether the feasibility scenario's box obstacle stands in the region's centre.
    context_type : str
        The registered context type of the task's instances (:mod:`alpromp.context_types`):
        ``"planar"`` (default) or ``"planar-height"``.
    shelf : bool
        Whether the object stands on the shelf box, its top at the context's ``z`` above the
        table (:class:`~alpromp.sim.world.World`; ``planar-height`` only).
    """

    name: str
    description: str
    object_asset: str
    object_height: float
    region: Mapping[str, tuple[float, float]]
    footprint: tuple[float, float, float, float]
    attempts: Callable[[np.ndarray], list[GraspCandidate]]
    obstacle: bool = False
    context_type: str = "planar"
    shelf: bool = False

    @property
    def kind(self) -> ContextType:
        """The task's :class:`~alpromp.context_types.ContextType`."""
        return get_context_type(self.context_type)

    @property
    def context_map(self) -> PlanarContextMap | FrameMap:
        """The map g of the task's contexts (Eq. (15)): the context type's."""
        return self.kind.context_map(self.object_height)

    def task_region(self) -> TaskRegion | BoxRegion:
        """The task region as the learner takes it: the context type's region class."""
        return self.kind.region({k: tuple(v) for k, v in self.region.items()})

    def world(self, seed: int = 0) -> World:
        """A fresh simulation of this task (own model, data and generator), its region marked on
        the table (:meth:`World.show_region <alpromp.sim.world.World.show_region>`)."""
        world = World(
            seed,
            obstacle=self.obstacle,
            object_asset=self.object_asset,
            object_height=self.object_height,
            context_type=self.context_type,
            shelf=self.shelf,
        )
        world.show_region(self.region)
        return world

    def infeasible_reason(self, context: np.ndarray) -> str | None:
        """Why no grasp can exist at ``context`` before anyone tries (the object would stand in
        the obstacle), or None."""
        if self.obstacle and object_overlaps_obstacle(context, self.footprint):
            return "the object would overlap the obstacle"
        return None


_TASKS: dict[str, Task] = {}


def register_task(task: Task) -> Task:
    """Register ``task`` under ``task.name`` (a name taken raises ``ValueError``)."""
    if task.name in _TASKS:
        raise ValueError(f"a task named {task.name!r} is registered already")
    _TASKS[task.name] = task
    return task


def get_task(task: str | Task) -> Task:
    """The registered task of that name (a :class:`Task` is returned as it is)."""
    if isinstance(task, Task):
        return task
    try:
        return _TASKS[task]
    except KeyError:
        raise ValueError(f"unknown task {task!r}; registered: {', '.join(task_names())}") from None


def task_names() -> list[str]:
    """Names of the registered tasks, in registration order."""
    return list(_TASKS)
