"""The paper's task: pick up a drill anywhere on the table (Sec. V-B), and its obstacle variant.

Two grasp families, as observed in the paper: ``"top"`` grasps of the drill head from above for
objects near the robot base, and ``"side"`` grasps of the handle for objects farther away,
approached from the back or a side of the drill, whichever faces the robot best for the object's
yaw. ``drill-obstacle`` is the feasible/infeasible scenario (Sec. V-C): a box in the centre of the
region, and a context whose drill would overlap it is infeasible.
"""

from __future__ import annotations

import numpy as np

from alpromp.sim.grasp import GraspCandidate, jaw_options
from alpromp.sim.tasks.base import Task, register_task
from alpromp.sim.world import CONTEXT_MAP, OBJECT_HEIGHT, TASK_REGION

__all__ = ["DRILL", "DRILL_FOOTPRINT", "DRILL_OBSTACLE", "SIDE_RADIUS", "drill_attempts", "grasp_candidates"]

#: (x_min, x_max, y_min, y_max) of the drill's footprint in its object frame (m).
DRILL_FOOTPRINT = (-0.05, 0.215, -0.04, 0.04)
#: Objects farther than this from the base (m) get side grasps first, nearer ones top grasps.
SIDE_RADIUS = 0.62
#: Object-frame grasp points: centre of the head (top grasps) and of the handle (side).
_TOP_POINT = np.array([0.03, 0.0, 0.09])
_SIDE_POINT = np.array([0.0, 0.0, 0.0])


def _top_tilt(r: float) -> float:
    """Outward tilt (rad) of top grasps at base distance ``r``: keeps the wrist in reach."""
    return float(np.deg2rad(20.0) * np.clip((r - 0.60) / 0.15, -1.0, 1.0))


def _side_pitch(r: float) -> float:
    """Downward pitch (rad) of side approaches at base distance ``r``."""
    return float(np.deg2rad(15.0 + 10.0 * np.clip((r - 0.60) / 0.20, 0.0, 1.0)))


def grasp_candidates(context: np.ndarray, family: str) -> list[GraspCandidate]:
    """Drill grasp candidates of one family for ``context``, best first.

    Top grasps close the jaws across the drill head from above. Side grasps close them
    across the handle, approaching from the back (+x of the object frame) or from either
    side, pitched down by 15-25 degrees (more for far objects); they are ranked by how well
    the approach points away from the robot base. Top grasps are tilted about the jaw axis
    (up to 20 degrees, towards the base for near objects and away from it for far ones) so
    that the wrist stays within reach. Both jaw orientations of each grasp are listed
    (:func:`~alpromp.sim.grasp.jaw_options`).
    """
    x, y, yaw = (float(v) for v in context)
    r_obj = CONTEXT_MAP.rotation(yaw)
    origin = CONTEXT_MAP.origins([x, y, yaw])[0]
    down = np.array([0.0, 0.0, -1.0])
    radial = np.array([x, y, 0.0]) / max(np.hypot(x, y), 1e-9)
    r = float(np.hypot(x, y))
    if family == "top":
        psi = _top_tilt(r) * float(r_obj[:, 0] @ radial)
        a = np.cos(psi) * down + np.sin(psi) * r_obj[:, 0]
        return jaw_options("top", origin + r_obj @ _TOP_POINT, a, r_obj[:, 1], 0.01 * r_obj[:, 0])
    if family != "side":
        raise ValueError(f"unknown grasp family {family!r}")
    side_pitch = _side_pitch(r)
    pos = origin + r_obj @ _SIDE_POINT
    scored = []
    for a_obj, closing_obj in (((1, 0, 0), (0, 1, 0)), ((0, 1, 0), (1, 0, 0)), ((0, -1, 0), (1, 0, 0))):
        h = r_obj @ np.array(a_obj, dtype=float)
        score = float(h @ radial)
        if score < -0.3:
            continue
        a = np.cos(side_pitch) * h + np.sin(side_pitch) * down
        closing = r_obj @ np.array(closing_obj, dtype=float)
        scored.append((score, jaw_options("side", pos, a, closing, np.array([0.0, 0.0, 0.005]))))
    scored.sort(key=lambda sc: -sc[0])
    return [c for _, pair in scored for c in pair]


def drill_attempts(context: np.ndarray) -> list[GraspCandidate]:
    """The teacher's grasps to try, in order: the preferred family's best ones (side grasps beyond
    :data:`SIDE_RADIUS`, top grasps nearer), then the other's."""
    r = float(np.hypot(context[0], context[1]))
    first, second = ("side", "top") if r >= SIDE_RADIUS else ("top", "side")
    prim = grasp_candidates(context, first)
    sec = grasp_candidates(context, second)
    return prim[:3] + sec[:1] + prim[3:] + sec[1:]


_COMMON = {
    "object_asset": "drill",
    "object_height": OBJECT_HEIGHT,
    "region": TASK_REGION,
    "footprint": DRILL_FOOTPRINT,
    "attempts": drill_attempts,
}
DRILL = register_task(
    Task("drill", "the paper's drill: top grasps near the base, side grasps far away", **_COMMON)
)
DRILL_OBSTACLE = register_task(
    Task(
        "drill-obstacle",
        "the drill with a box obstacle in the region's centre (the paper's feasibility scenario)",
        obstacle=True,
        **_COMMON,
    )
)
