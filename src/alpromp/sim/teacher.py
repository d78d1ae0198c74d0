"""Scripted teacher: human-like grasp demonstrations, verified by execution.

A demonstration runs from the fixed :data:`~alpromp.sim.world.START_POSE` up to a high
hover point, down to a pre-grasp pose and along a straight approach into the grasp pose
(the grasp happens at the end, see ``docs/architecture.md``). The path is a superposition of
minimum-jerk sub-movements (a standard model of human reaching); the first two overlap, so
the motion blends smoothly through the hover point, while the final approach is straight.
Via points, the grasp point and the timing vary randomly from demo to demo.

Two grasp families, as observed in the paper: ``"top"`` grasps of the drill head from above
for objects near the robot base, and ``"side"`` grasps of the handle for objects farther
away, approached horizontally from the back or a side of the drill, whichever faces the
robot best for the object's yaw.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from alpromp.formats import Demonstration
from alpromp.poses import quat_to_matrix
from alpromp.sim._rot import angle_between, mat_to_quat, slerp
from alpromp.sim.control import min_jerk
from alpromp.sim.executor import execute
from alpromp.sim.world import (
    CONTEXT_MAP,
    OBSTACLE_CENTER,
    OBSTACLE_HALF_SIZE,
    START_POSE,
    World,
)

__all__ = [
    "DRILL_FOOTPRINT",
    "Demo",
    "GraspCandidate",
    "InfeasibleContextError",
    "Teacher",
    "grasp_candidates",
    "object_overlaps_obstacle",
]

#: (x_min, x_max, y_min, y_max) of the drill's footprint in its object frame (m).
DRILL_FOOTPRINT = (-0.05, 0.215, -0.04, 0.04)
#: Object-frame grasp points: centre of the head (top grasps) and of the handle (side).
_TOP_POINT = np.array([0.03, 0.0, 0.09])
_SIDE_POINT = np.array([0.0, 0.0, 0.0])


class InfeasibleContextError(RuntimeError):
    """The teacher cannot demonstrate a successful grasp for this context.

    Attributes
    ----------
    context : ndarray, shape (3,)
    reason : str
    """

    def __init__(self, context: np.ndarray, reason: str) -> None:
        self.context = np.asarray(context, dtype=float)
        self.reason = reason
        ctx = ", ".join(f"{v:.3f}" for v in self.context)
        super().__init__(f"context ({ctx}) is infeasible: {reason}")


#: A verified demonstration: the package's one demonstration record,
#: :class:`alpromp.formats.Demonstration`, as :meth:`Teacher.demonstrate` fills it (``context``,
#: ``times`` about 100 Hz from 0, ``poses``, ``joint_positions`` of the IK, ``grasp_family``
#: ``"top"`` or ``"side"``, the verifying ``outcome``). The name of the public ``alpromp.sim`` API.
Demo = Demonstration


@dataclass(frozen=True)
class GraspCandidate:
    """A grasp: family, tcp position (3,), tcp rotation (3, 3), approach direction (3,)."""

    family: str
    position: np.ndarray
    rotation: np.ndarray
    approach: np.ndarray


def object_overlaps_obstacle(context: np.ndarray, margin: float = 0.01) -> bool:
    """Whether the drill's footprint at ``context`` overlaps the obstacle (separating axes)."""
    x, y, yaw = (float(v) for v in context)
    x0, x1, y0, y1 = DRILL_FOOTPRINT
    r = CONTEXT_MAP.rotation(yaw)[:2, :2]
    corners = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]]) @ r.T + [x, y]
    c = np.asarray(OBSTACLE_CENTER[:2])
    h = np.asarray(OBSTACLE_HALF_SIZE[:2]) + margin
    box = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * h + c
    for axis in (np.array([1.0, 0.0]), np.array([0.0, 1.0]), r[:, 0], r[:, 1]):
        a, b = corners @ axis, box @ axis
        if a.max() < b.min() or b.max() < a.min():
            return False
    return True


def _frame(z_axis: np.ndarray, y_axis: np.ndarray) -> np.ndarray:
    """Rotation matrix with the given (orthonormal) y and z columns."""
    return np.column_stack([np.cross(y_axis, z_axis), y_axis, z_axis])


def _top_tilt(r: float) -> float:
    """Outward tilt (rad) of top grasps at base distance ``r``: keeps the wrist in reach."""
    return float(np.deg2rad(20.0) * np.clip((r - 0.60) / 0.15, -1.0, 1.0))


def _side_pitch(r: float) -> float:
    """Downward pitch (rad) of side approaches at base distance ``r``."""
    return float(np.deg2rad(15.0 + 10.0 * np.clip((r - 0.60) / 0.20, 0.0, 1.0)))


def grasp_candidates(context: np.ndarray, family: str) -> list[GraspCandidate]:
    """Grasp candidates of one family for ``context``, best first.

    Top grasps close the jaws across the drill head from above. Side grasps close them
    across the handle, approaching from the back (+x of the object frame) or from either
    side, pitched down by 15-25 degrees (more for far objects); they are ranked by how well
    the approach points away from the robot base. Top grasps are tilted about the jaw axis
    (up to 20 degrees, towards the base for near objects and away from it for far ones) so
    that the wrist stays within reach. Both jaw orientations of each grasp are listed (a
    parallel gripper is symmetric), the one closer to the start orientation first.
    """
    x, y, yaw = (float(v) for v in context)
    r_obj = CONTEXT_MAP.rotation(yaw)
    origin = CONTEXT_MAP.origins([x, y, yaw])[0]
    r_start = quat_to_matrix(START_POSE[3:])
    down = np.array([0.0, 0.0, -1.0])

    def jaws(fam: str, pos: np.ndarray, z_axis: np.ndarray, closing: np.ndarray) -> list:
        opts = [_frame(z_axis, closing), _frame(z_axis, -closing)]
        opts.sort(key=lambda rm: float(angle_between(rm, r_start)))
        return [GraspCandidate(fam, pos, rm, z_axis) for rm in opts]

    radial = np.array([x, y, 0.0]) / max(np.hypot(x, y), 1e-9)
    r = float(np.hypot(x, y))
    if family == "top":
        psi = _top_tilt(r) * float(r_obj[:, 0] @ radial)
        a = np.cos(psi) * down + np.sin(psi) * r_obj[:, 0]
        return jaws("top", origin + r_obj @ _TOP_POINT, a, r_obj[:, 1])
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
        scored.append((score, jaws("side", pos, a, closing)))
    scored.sort(key=lambda sc: -sc[0])
    return [c for _, pair in scored for c in pair]


class Teacher:
    """Scripted, seeded demonstrator.

    Parameters
    ----------
    seed : int
        Seed of the teacher's generator (trajectory variability, verification seeds).
    obstacle : bool
        Demonstrate in the obstacle scenario: a box in the centre of the task region; a
        context whose object would overlap it is infeasible.
    max_tries : int
        Demonstration attempts per context before declaring it infeasible.
    rate : float
        Sampling rate of the demonstrations (Hz).
    side_radius : float
        Objects farther than this from the base (m) get side grasps first, nearer ones top
        grasps first.
    variability : float
        Scale of the random via-point, grasp-point and timing variations (0 = none).
    """

    def __init__(
        self,
        seed: int = 0,
        *,
        obstacle: bool = False,
        max_tries: int = 4,
        rate: float = 100.0,
        side_radius: float = 0.62,
        variability: float = 1.0,
    ) -> None:
        self.rng = np.random.default_rng(seed)
        self.world = World(seed, obstacle=obstacle)
        self.obstacle = bool(obstacle)
        self.max_tries = int(max_tries)
        self.rate = float(rate)
        self.side_radius = float(side_radius)
        self.variability = float(variability)

    def trajectory(
        self, grasp: GraspCandidate, rng: np.random.Generator, slowdown: float = 1.0
    ) -> tuple[np.ndarray, np.ndarray]:
        """A human-like tcp trajectory from START_POSE to ``grasp``: ``(times, poses)``.

        ``slowdown`` scales all durations (a retrying teacher moves more carefully).
        """
        v = self.variability

        def u(lo: float, hi: float) -> float:
            """Uniform in [lo, hi] at full variability, shrunk towards the middle below."""
            return lo + (hi - lo) * (0.5 + v * (rng.random() - 0.5))

        a = grasp.approach
        g = grasp.position.copy()
        # vary the grasp point along the graspable part (head length / handle height)
        if grasp.family == "top":
            g += grasp.rotation[:, 0] * 0.01 * v * rng.uniform(-1, 1)
        else:
            g[2] += 0.005 * v * rng.uniform(-1, 1)
        pre = g - a * u(0.08, 0.12)
        hover = pre + np.array([0.0, 0.0, u(0.06, 0.10) if grasp.family == "top" else u(0.10, 0.16)])
        hover[:2] += 0.02 * v * rng.normal(size=2)
        p0 = START_POSE[:3]
        d1, d2, d3 = (slowdown * u(*b) for b in ((1.5, 1.9), (1.0, 1.3), (0.8, 1.1)))
        t2 = d1 * u(0.70, 0.85)
        t3 = t2 + d2
        t_end = t3 + d3
        n = int(np.floor(t_end * self.rate)) + 1
        times = np.arange(n) / self.rate
        if t_end - times[-1] > 0.2 / self.rate:
            times = np.append(times, t_end)
        else:
            times[-1] = t_end
        s1 = min_jerk(times / d1)[:, None]
        s2 = min_jerk((times - t2) / d2)[:, None]
        s3 = min_jerk((times - t3) / d3)[:, None]
        pos = p0 + s1 * (hover - p0) + s2 * (pre - hover) + s3 * (g - pre)
        q_goal = mat_to_quat(grasp.rotation)
        quats = slerp(START_POSE[3:], q_goal, min_jerk(times / t3))
        return times, np.hstack([pos, quats])

    def _attempts(self, context: np.ndarray) -> list[GraspCandidate]:
        """Grasps to try, in order: the preferred family's best ones, then the other's."""
        r = float(np.hypot(context[0], context[1]))
        first, second = ("side", "top") if r >= self.side_radius else ("top", "side")
        prim = grasp_candidates(context, first)
        sec = grasp_candidates(context, second)
        order = prim[:3] + sec[:1] + prim[3:] + sec[1:]
        return order[: self.max_tries]

    def demonstrate(self, context: np.ndarray) -> Demonstration:
        """Produce a verified demonstration for ``context``.

        Returns
        -------
        Demonstration
            With ``context`` (yaw wrapped), ``times``, ``poses``, ``joint_positions``,
            ``grasp_family`` and the verifying ``outcome``; no ``metadata``.

        Raises
        ------
        InfeasibleContextError
            If the object would overlap the obstacle, or no attempt succeeds.
        ValueError
            If ``context`` is not a finite 3-vector.
        """
        ctx = np.asarray(context, dtype=float)
        if ctx.shape != (3,) or not np.all(np.isfinite(ctx)):
            raise ValueError(f"context must be a finite (3,) array, got {context!r}")
        ctx = ctx.copy()
        ctx[2] = (ctx[2] + np.pi) % (2 * np.pi) - np.pi
        if self.obstacle and object_overlaps_obstacle(ctx):
            raise InfeasibleContextError(ctx, "the object would overlap the obstacle")
        reasons = []
        for k, grasp in enumerate(self._attempts(ctx)):
            times, poses = self.trajectory(grasp, self.rng, slowdown=1.0 + 0.25 * k)
            seed = int(self.rng.integers(2**31))
            out = execute(times, poses, ctx, seed=seed, world=self.world)
            if out.success:
                return Demonstration(
                    context=ctx,
                    times=times,
                    poses=poses,
                    joint_positions=out.joint_positions,
                    grasp_family=grasp.family,
                    outcome=out,
                )
            reasons.append(f"{grasp.family}: {out.status} ({out.reason})")
        raise InfeasibleContextError(
            ctx, f"no successful demonstration in {len(reasons)} tries: " + " | ".join(reasons)
        )
