"""Scripted teacher: human-like grasp demonstrations, verified by execution.

A demonstration runs from the fixed :data:`~alpromp.sim.world.START_POSE` up to a high
hover point, down to a pre-grasp pose and along a straight approach into the grasp pose
(the grasp happens at the end, see ``docs/architecture.md``). The path is a superposition of
minimum-jerk sub-movements (a standard model of human reaching); the first two overlap, so
the motion blends smoothly through the hover point, while the final approach is straight.
Via points, the grasp point and the timing vary randomly from demo to demo. Which grasps it
tries, and in what order, is the task's (:mod:`alpromp.sim.tasks`).

Asked for a context, the teacher's object lies at that context plus a pose error (the person
placing it aligns it by eye to the displayed pose, as in the paper): the teacher sees the object
and demonstrates on its true pose, but the demonstration records the asked context, which is
all the learner knows.
"""

from __future__ import annotations

import numpy as np

from alpromp._validation import check_context
from alpromp.context import PlanarContextMap
from alpromp.demonstration import Demonstration
from alpromp.poses import slerp
from alpromp.sim._rot import mat_to_quat
from alpromp.sim.control import min_jerk
from alpromp.sim.executor import POSE_ERROR, execute
from alpromp.sim.grasp import GraspCandidate
from alpromp.sim.tasks import Task, get_task
from alpromp.sim.world import START_POSE, pose_error_offset

__all__ = ["InfeasibleContextError", "Teacher"]


class InfeasibleContextError(RuntimeError):
    """The teacher cannot demonstrate a successful grasp for this context.

    Attributes
    ----------
    context : ndarray, shape (3,) or (4,)
    reason : str
    """

    def __init__(self, context: np.ndarray, reason: str) -> None:
        self.context = np.asarray(context, dtype=float)
        self.reason = reason
        ctx = ", ".join(f"{v:.3f}" for v in self.context)
        super().__init__(f"context ({ctx}) is infeasible: {reason}")


class Teacher:
    """Scripted, seeded demonstrator.

    Parameters
    ----------
    seed : int
        Seed of the teacher's generator (trajectory variability, verification seeds).
    task : str or Task
        The task (:mod:`alpromp.sim.tasks`): its object, scene and grasps.
    obstacle : bool
        Shorthand for ``task="drill-obstacle"``: a box in the centre of the task region; a
        context whose object would overlap it is infeasible.
    max_tries : int
        Demonstration attempts per context before declaring it infeasible.
    rate : float
        Sampling rate of the demonstrations (Hz).
    variability : float
        Scale of the random via-point, grasp-point and timing variations (0 = none).
    pose_error : (float, float)
        Standard deviations of the placed object's error from the asked context: planar
        position (m, per axis) and yaw (rad); default
        :data:`~alpromp.sim.executor.POSE_ERROR`.
    """

    def __init__(
        self,
        seed: int = 0,
        *,
        task: str | Task = "drill",
        obstacle: bool = False,
        max_tries: int = 4,
        rate: float = 100.0,
        variability: float = 1.0,
        pose_error: tuple[float, float] = POSE_ERROR,
    ) -> None:
        self.task = get_task("drill-obstacle" if obstacle else task)
        self.rng = np.random.default_rng(seed)
        self.world = self.task.world(seed)
        self.obstacle = self.task.obstacle
        self.max_tries = int(max_tries)
        self.rate = float(rate)
        self.variability = float(variability)
        self.pose_error = (float(pose_error[0]), float(pose_error[1]))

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
        g += grasp.slack * v * rng.uniform(-1, 1)  # along the graspable part
        pre = g - a * u(0.08, 0.12)
        hover = pre + np.array([0.0, 0.0, u(0.06, 0.10) if grasp.from_above else u(0.10, 0.16)])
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

    def demonstrate(self, context: np.ndarray) -> Demonstration:
        """Produce a verified demonstration for ``context``.

        The object lies at ``context`` plus a pose error drawn from the teacher's generator; the
        grasps are the true pose's, verified by executing them with the object exactly there.

        Returns
        -------
        Demonstration
            With the asked ``context`` (yaw wrapped), ``times``, ``poses``,
            ``joint_positions``, ``grasp_family`` and the verifying ``outcome`` (whose
            ``placed_context`` is the true pose); no ``metadata``.

        Raises
        ------
        InfeasibleContextError
            If the object would overlap the obstacle, or no attempt succeeds.
        ValueError
            If ``context`` is not a finite vector of the task's context type (3 numbers
            ``(x, y, yaw)``, 4 ``(x, y, z, yaw)`` for ``planar-height``).
        """
        kind = self.task.kind
        ctx = check_context(context) if kind.dim == 3 else kind.check(context, "context")[0].copy()
        ctx[kind.heading] = PlanarContextMap.wrap_yaw(ctx[kind.heading])
        reason = self.task.infeasible_reason(ctx)
        if reason is not None:
            raise InfeasibleContextError(ctx, reason)
        true = ctx + pose_error_offset(self.rng, self.pose_error, kind.dim)
        reasons = []
        for k, grasp in enumerate(self.task.attempts(true)[: self.max_tries]):
            times, poses = self.trajectory(grasp, self.rng, slowdown=1.0 + 0.25 * k)
            out = execute(times, poses, true, world=self.world, pose_error=(0.0, 0.0))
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
