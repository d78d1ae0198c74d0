"""A third task: pick up a coffee mug, by its handle or by its rim, out to the arm's reach.

The mug (``assets/objects/mug.xml``, a YCB 025_mug of boxes: 0.118 kg, 80 mm across, 82 mm tall)
has its handle on the object frame's +x side. Two grasp families, switching with the mug's yaw:
``"handle"`` grasps when the handle faces the robot base (within :data:`HANDLE_FACING` of the
direction from the mug to the base), the jaws closing across the handle's grip bar, approached
from the base side and pitched down; ``"rim"`` grasps otherwise, from above, the jaws closing
across the wall at the rim with one finger inside the mug. The region reaches the arm's
workspace limits: a handle grasp, approached nearly horizontally, reaches farther (to about
0.95 m from the base) than a rim grasp from above (about 0.85 m), so the boundary between
feasible and infeasible contexts depends on the yaw and lies inside the region. On a 6 x 5 x 8
grid over the region a quarter of the contexts is infeasible for the teacher, all in the far
band: 0.85 m and more from the base unless the handle faces the robot, the far corners
otherwise.
"""

from __future__ import annotations

import numpy as np

from alpromp.context import PlanarContextMap
from alpromp.sim.grasp import GraspCandidate, jaw_options
from alpromp.sim.tasks.base import Task, register_task
from alpromp.sim.world import TABLE_HEIGHT

__all__ = [
    "HANDLE_FACING",
    "MUG",
    "MUG_FOOTPRINT",
    "MUG_HEIGHT",
    "MUG_REGION",
    "grasp_candidates",
    "handle_faces_robot",
    "mug_attempts",
]

#: z (base frame) of the mug's object frame (its axis at mid-height, 82 mm tall) when resting.
MUG_HEIGHT = TABLE_HEIGHT + 0.041
#: (x_min, x_max, y_min, y_max) of the mug's footprint in its object frame (m), handle included.
MUG_FOOTPRINT = (-0.04, 0.072, -0.04, 0.04)
#: The task region: out to the arm's reach along x, full yaw.
MUG_REGION: dict[str, tuple[float, float]] = {
    "x": (0.45, 0.95),
    "y": (-0.25, 0.25),
    "yaw": (-float(np.pi), float(np.pi)),
}
#: The handle faces the robot when it points within this angle (rad) of the base direction.
HANDLE_FACING = float(np.deg2rad(60.0))
#: Rim points closer than this angle (rad) to the handle are not grasped.
_HANDLE_CLEARANCE = float(np.deg2rad(45.0))
#: Object-frame centre of the handle's grip bar.
_GRIP_POINT = np.array([0.067, 0.0, 0.0])
#: Radius of the wall's mid-surface, and the tcp's depth below the rim (z = 0.041) in rim grasps.
_RIM_RADIUS = 0.0375
_RIM_Z = 0.041 - 0.012

_CONTEXT_MAP = PlanarContextMap(object_height=MUG_HEIGHT)


def _handle_pitch(r: float) -> float:
    """Downward pitch (rad) of handle approaches at base distance ``r``: 20 degrees near, up to 35
    far (keeps the wrist clear of the table and within reach)."""
    return float(np.deg2rad(20.0 + 15.0 * np.clip((r - 0.60) / 0.25, 0.0, 1.0)))


def _rim_tilt(r: float) -> float:
    """Outward tilt (rad) of rim approaches at base distance ``r``, about the jaws' closing axis:
    towards the base for near mugs, away from it for far ones (up to 20 degrees)."""
    return float(np.deg2rad(20.0) * np.clip((r - 0.65) / 0.15, -1.0, 1.0))


def grasp_candidates(context: np.ndarray, family: str) -> list[GraspCandidate]:
    """Mug grasp candidates of one family for ``context``, best first.

    ``"handle"``: the tcp at the centre of the grip bar, the jaws closing across it (object y),
    the approach along the handle towards the mug (object -x) pitched down by 20-35 degrees
    (more for far mugs); the grasp point may slide 6 mm along the bar.
    ``"rim"``: from above, the tcp 12 mm below the rim on the wall's mid-surface, the jaws closing
    radially across the wall. Rim points: the two at right angles to the base direction (the
    one farther from the handle first), then the one nearest the base; points within 45 degrees
    of the handle are left out. Approaches are tilted about the closing axis (up to 20 degrees)
    so that the wrist stays within reach; the grasp point may slide 5 mm along the rim. Each
    grasp's better jaw orientation (:func:`~alpromp.sim.grasp.jaw_options`) comes before the
    others' second ones.
    """
    x, y, yaw = (float(v) for v in context)
    r = float(np.hypot(x, y))
    r_obj = _CONTEXT_MAP.rotation(yaw)
    origin = _CONTEXT_MAP.origins([x, y, yaw])[0]
    down = np.array([0.0, 0.0, -1.0])
    radial = np.array([x, y, 0.0]) / max(r, 1e-9)
    handle = r_obj[:, 0]
    if family == "handle":
        p = _handle_pitch(r)
        a = np.cos(p) * -handle + np.sin(p) * down
        return jaw_options("handle", origin + r_obj @ _GRIP_POINT, a, r_obj[:, 1], 0.006 * r_obj[:, 2])
    if family != "rim":
        raise ValueError(f"unknown grasp family {family!r}")
    side = np.cross([0.0, 0.0, 1.0], radial)
    points = sorted((side, -side), key=lambda d: float(d @ handle))
    pairs = []
    for d in (*points, -radial):
        if float(d @ handle) > np.cos(_HANDLE_CLEARANCE):
            continue
        tangent = np.cross([0.0, 0.0, 1.0], d)
        psi = _rim_tilt(r) * float(tangent @ radial)
        a = np.cos(psi) * down + np.sin(psi) * tangent
        pos = origin + _RIM_RADIUS * d + np.array([0.0, 0.0, _RIM_Z])
        pairs.append(jaw_options("rim", pos, a, d, 0.005 * tangent))
    return [c for c, _ in pairs] + [c for _, c in pairs]


def handle_faces_robot(context: np.ndarray) -> bool:
    """Whether the mug's handle points within :data:`HANDLE_FACING` of the direction to the base."""
    x, y, yaw = (float(v) for v in context)
    return bool(-(np.cos(yaw) * x + np.sin(yaw) * y) >= np.cos(HANDLE_FACING) * np.hypot(x, y))


def mug_attempts(context: np.ndarray) -> list[GraspCandidate]:
    """The teacher's grasps to try, in order: the preferred family's first three (handle grasps when
    the handle faces the robot, rim grasps otherwise), the other's best, then the rest."""
    first, second = ("handle", "rim") if handle_faces_robot(context) else ("rim", "handle")
    prim = grasp_candidates(context, first)
    sec = grasp_candidates(context, second)
    return prim[:3] + sec[:1] + prim[3:] + sec[1:]


MUG = register_task(
    Task(
        "mug",
        "a coffee mug: by the handle when it faces the robot, by the rim otherwise; out to the arm's reach",
        object_asset="mug",
        object_height=MUG_HEIGHT,
        region=MUG_REGION,
        footprint=MUG_FOOTPRINT,
        attempts=mug_attempts,
    )
)
