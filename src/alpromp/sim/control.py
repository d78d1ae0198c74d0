"""Low-level control: joint trajectory sampling, PD tracking, grasp closing, lift profile."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.interpolate import CubicSpline

from alpromp.sim.world import World

__all__ = [
    "JointTrajectory",
    "close_gripper",
    "min_jerk",
    "track",
]

#: iiwa14 joint velocity limits (rad/s), from its data sheet / URDF.
VELOCITY_LIMITS = np.deg2rad([85.0, 85.0, 100.0, 75.0, 130.0, 135.0, 135.0])


def min_jerk(s: np.ndarray) -> np.ndarray:
    """Minimum-jerk profile ``10 s^3 - 15 s^4 + 6 s^5`` of ``s`` clipped to [0, 1]."""
    s = np.clip(s, 0.0, 1.0)
    return s**3 * (10.0 + s * (-15.0 + 6.0 * s))


@dataclass
class JointTrajectory:
    """A joint trajectory sampled on the physics grid.

    Attributes
    ----------
    q, qd : ndarray, shape (N, 7)
        Desired joint positions and velocities at each physics step.
    dt : float
        Physics time step.
    """

    q: np.ndarray
    qd: np.ndarray
    dt: float

    @classmethod
    def from_waypoints(cls, times: np.ndarray, q: np.ndarray, dt: float) -> JointTrajectory:
        """Cubic-spline (zero end velocity) resampling of joint waypoints at step ``dt``."""
        times = np.asarray(times, dtype=float)
        t_rel = times - times[0]
        n = max(int(np.ceil(t_rel[-1] / dt)), 1)
        grid = np.minimum(np.arange(n + 1) * dt, t_rel[-1])
        spline = CubicSpline(t_rel, q, axis=0, bc_type="clamped")
        return cls(q=spline(grid), qd=spline(grid, 1), dt=dt)

    @classmethod
    def transit(cls, q0: np.ndarray, q1: np.ndarray, dt: float, speed: float = 0.6) -> JointTrajectory:
        """Minimum-jerk joint-space move from ``q0`` to ``q1`` (peak speed about ``speed``)."""
        dist = float(np.max(np.abs(q1 - q0)))
        duration = max(0.3, 1.875 * dist / speed)
        n = int(np.ceil(duration / dt))
        s = np.arange(n + 1) / n
        ds = 30.0 * s**2 * (1 - s) ** 2 / duration
        return cls(q=q0 + min_jerk(s)[:, None] * (q1 - q0), qd=ds[:, None] * (q1 - q0), dt=dt)

    def __len__(self) -> int:
        return len(self.q)

    def concat(self, other: JointTrajectory) -> JointTrajectory:
        """This trajectory followed by ``other``."""
        return JointTrajectory(q=np.vstack([self.q, other.q]), qd=np.vstack([self.qd, other.qd]), dt=self.dt)


def track(world: World, traj: JointTrajectory, hold_steps: int = 0) -> None:
    """Track ``traj`` with the PD controller (gravity compensated), then hold the end point.

    The set-point of step ``k`` is applied for one physics step; the gripper command is
    left unchanged.
    """
    ff = world.kv / world.kp
    ctrl = traj.q + traj.qd * ff
    data = world.data
    step = world.step
    for row in ctrl:
        data.ctrl[:7] = row
        step()
    if hold_steps > 0:
        world.command_arm(traj.q[-1])
        world.step(hold_steps)


def close_gripper(
    world: World,
    speed: float = 0.12,
    squeeze: float = 0.03,
    timeout: float = 0.8,
    settle: float = 0.3,
) -> tuple[bool, float]:
    """Close the fingers until each touches the object, then squeeze (force limited).

    Each finger's target moves inwards at ``speed`` (m/s) until that finger touches the
    object; its target then stops there. Once both touch, both targets are driven
    ``squeeze`` metres further inside, so the actuators saturate at their force limit (25 N
    per finger), and the grasp settles for ``settle`` seconds.

    Returns
    -------
    (bool, float)
        Whether both fingers made contact, and the jaw gap (m) at the end.
    """
    dt = world.dt
    targets = world.finger_q()
    moving = np.array([True, True])
    n_max = int(timeout / dt)
    check_every = max(1, round(0.008 / dt))
    for k in range(n_max):
        targets[moving] -= speed * dt
        np.maximum(targets, -0.01, out=targets)
        world.command_gripper(targets)
        world.step()
        if k % check_every == 0:
            c = world.contact_summary()
            touch = np.array([c["left"], c["right"]])
            stop = moving & touch
            if np.any(stop):
                targets[stop] = world.finger_q()[stop]
                moving &= ~touch
            if not np.any(moving):
                break
    both = not np.any(moving)
    world.command_gripper(targets - squeeze)
    world.step(int(settle / dt))
    return both, float(np.sum(world.finger_q()))
