"""Offscreen still images (PNG) of a context or of an outcome's final state.

MuJoCo picks its OpenGL backend from the ``MUJOCO_GL`` environment variable when ``mujoco``
is first imported; headless machines need ``MUJOCO_GL=egl`` (GPU or Mesa EGL) or
``MUJOCO_GL=osmesa`` (software). :mod:`alpromp.sim` sets ``MUJOCO_GL=egl`` if it is unset and
mujoco has not been imported yet.
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

from alpromp.sim.executor import Outcome
from alpromp.sim.tasks import get_task
from alpromp.sim.world import GRIPPER_OPEN, HOME_Q, World

__all__ = ["render_context", "render_outcome", "render_world"]


def render_world(
    world: World,
    path: str | Path | None = None,
    *,
    width: int = 640,
    height: int = 480,
    azimuth: float = 150.0,
    elevation: float = -20.0,
    distance: float = 2.3,
) -> np.ndarray:
    """Render the world's current state; optionally save it as PNG.

    Returns
    -------
    ndarray, shape (height, width, 3), uint8
    """
    mujoco.mj_forward(world.model, world.data)
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.lookat[:] = (0.4, 0.0, 0.15)
    cam.azimuth, cam.elevation, cam.distance = azimuth, elevation, distance
    option = mujoco.MjvOption()
    option.geomgroup[2] = 1  # task-region marker
    with mujoco.Renderer(world.model, height=height, width=width) as renderer:
        renderer.update_scene(world.data, camera=cam, scene_option=option)
        image = renderer.render().copy()
    if path is not None:
        import matplotlib.image

        Path(path).parent.mkdir(parents=True, exist_ok=True)
        matplotlib.image.imsave(str(path), image)
    return image


def render_context(
    context: np.ndarray, path: str | Path, *, obstacle: bool = False, task: str = "drill", **kwargs: float
) -> np.ndarray:
    """Render the object of ``task`` (:mod:`alpromp.sim.tasks`; ``obstacle`` adds the obstacle to
    the drill) at ``context`` with the robot at its start configuration."""
    world = get_task("drill-obstacle" if obstacle else task).world(0)
    world.reset(np.asarray(context, dtype=float), HOME_Q, GRIPPER_OPEN)
    return render_world(world, path, **kwargs)


def render_outcome(
    outcome: Outcome, path: str | Path, *, task: str | None = None, **kwargs: float
) -> np.ndarray:
    """Render the final state of an executed outcome (or its context if not executed), in the
    world of ``task`` (:mod:`alpromp.sim.tasks`: its object and region) or, for None, the drill's
    (with the obstacle if the outcome had it)."""
    world = get_task(task).world(0) if task is not None else World(0, obstacle=outcome.obstacle)
    world.reset(outcome.placed_context, HOME_Q, GRIPPER_OPEN)
    if outcome.final_qpos is not None:
        world.data.qpos[:] = outcome.final_qpos
    return render_world(world, path, **kwargs)
