"""Execute a planned tcp trajectory, grasp, lift and judge success (as in the paper, Sec. IV).

Pipeline of :func:`execute`:

1. validate and normalise the plan (unit, sign-continuous quaternions);
2. IK of the tcp waypoints into a joint trajectory (:func:`alpromp.sim.ik.solve_ik`), which
   minimises the pose error at every waypoint. With ``ik_check="grasp"`` (the default, like
   the paper's SQP, which minimised the error over the waypoints without a hard tolerance on
   each) only the final approach, the last :data:`GRASP_SEGMENT` of the plan's duration, must
   lie within 5 mm / 3 deg; elsewhere the arm follows the best joint solution and the safety
   preview judges the motion it actually makes. With ``ik_check="every_waypoint"`` (the first
   version) any waypoint over 5 mm / 3 deg makes the attempt ``infeasible`` (unreachable);
3. joint velocity limits of the resulting trajectory. With ``over_speed="slow_down"`` (the
   default, as a real controller would) a plan that is too fast is retimed uniformly by the
   factor needed, up to :data:`MAX_SLOWDOWN`; a plan needing more (an IK jump) is
   ``infeasible``. With ``over_speed="refuse"`` (the first version) any excess is;
4. safety preview: a kinematic pass over the trajectory (before the closing phase) that
   flags contact of the hand or arm with the table, the object or the obstacle at a
   non-trivial tcp speed, or deep penetration at any speed (``infeasible``, not executed);
5. physics, with the object at its true pose (the perceived ``context`` plus the seeded pose
   error, see :func:`execute`): the arm follows its plan kinematically (the stiff PD tracking of
   the iiwa is near exact) up to :data:`DYNAMIC_LEAD` seconds before the end of the plan or
   before the preview's first robot contact, whichever is earlier; from there PD tracking with
   gravity compensation, settle, close the coupled jaws (an off-centre object is pushed until
   the second finger touches it), squeeze with the grip force, lift 20 cm, hold :data:`HOLD` s;
6. success = the object is held at the lift height after the hold: it rose with the hand,
   touches both fingers and not the table, and turned by at most :data:`MAX_HAND_ROTATION` in the
   hand. A failure names its mode (:data:`FAILURE_MODES`): the jaws ``missed`` the object, it
   was ``pushed`` away or ``toppled`` as they closed, it ``slipped`` out of the hand on the lift,
   was ``dropped`` during the hold, or ``rotated`` in the hand.

Physical parameters (gripper, friction, mass: ``assets/iiwa14.xml``, ``assets/objects``) and the
default pose error were chosen on teacher and execution seeds 0-9 only; reported figures are on
seeds 100-109: the teacher's demonstrations replayed at the asked contexts with new pose errors
succeed on 267 of 270 (3 x 3 x 3 drill grid per seed; 2 turned 15 deg in the hand, 1 refused by
the preview); grasps perturbed by 5 cm are mostly refused (47 of 60), and 11 of the 13 executed
fail physically (missed, slipped, rotated, pushed, toppled).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import mujoco
import numpy as np

from alpromp.poses import make_continuous
from alpromp.sim._rot import angle_between
from alpromp.sim.control import VELOCITY_LIMITS, Closing, JointTrajectory, close_gripper, min_jerk, track
from alpromp.sim.ik import POS_TOL, ROT_TOL, IKResult, solve_ik
from alpromp.sim.world import GRIPPER_OPEN, HOME_Q, World

__all__ = [
    "FAILURE_MODES",
    "POSE_ERROR",
    "STATUSES",
    "Outcome",
    "check_plan",
    "execute",
    "preview_collisions",
    "validate_plan",
]

STATUSES = ("success", "failure", "infeasible")
#: How an executed grasp fails (``Outcome.failure_mode``; the first word of its reason).
FAILURE_MODES = ("missed", "pushed", "toppled", "slipped", "dropped", "rotated")
#: Default standard deviations of the error of the perceived object pose: 4 mm per planar axis
#: and 3 degrees of yaw. The paper's robot perceived the drill with the depth-based particle
#: filter of Wuthrich et al. (2013) and a person aligned the drill to the displayed instance pose
#: by eye; depth-based trackers of static objects (Wuthrich et al. 2013; Issac et al. 2016,
#: "Depth-based object tracking using a robust Gaussian filter"; Garon et al. 2018, "A framework
#: for evaluating 6-DOF object trackers") err by a few millimetres and a few degrees.
POSE_ERROR = (0.004, float(np.deg2rad(3.0)))
#: Physics starts this long (s) before the end of the plan or the first robot contact of the
#: preview, whichever is earlier (before it, the arm follows its plan kinematically).
DYNAMIC_LEAD = 1.0
#: Hold time (s) at the lift height before the grasp is judged.
HOLD = 1.0
#: Largest rotation (rad) of the object in the hand, from closing to the end, of a held grasp: a
#: firm grasp keeps the object's orientation; one that turned more leaves it hanging in the hand.
MAX_HAND_ROTATION = float(np.deg2rad(15.0))
#: Tilt (rad) from upright beyond which the object has toppled as the jaws closed.
TOPPLE_TILT = float(np.deg2rad(30.0))
#: Planar motion (m) of the object from the first finger's touch beyond which it was pushed.
PUSH_DISTANCE = 0.01

#: tcp speed (m/s) above which a contact in the preview counts as dangerous.
PREVIEW_SPEED = 0.05
#: penetration depth (m) flagged by the preview at any speed.
PREVIEW_DEPTH = 0.01
#: Share of the plan's duration, at its end, that IK must reach within tolerance
#: (``ik_check="grasp"``): the final approach and the grasp.
GRASP_SEGMENT = 0.1
#: Largest uniform slow-down of a plan that exceeds the joint velocity limits
#: (``over_speed="slow_down"``); a plan needing more has an IK jump and is refused.
MAX_SLOWDOWN = 3.0
IK_CHECKS = ("grasp", "every_waypoint")
OVER_SPEED = ("slow_down", "refuse")


@dataclass
class Outcome:
    """Result of one execution attempt.

    Attributes
    ----------
    status : str
        Exactly one of ``"success"``, ``"failure"``, ``"infeasible"``.
    reason : str
        Human-readable explanation.
    lift_height : float
        How far the object rose (m); 0 if not executed.
    ik_pos_err, ik_rot_err : float
        Largest IK residual over the plan's waypoints (m, rad); NaN if not computed.
    ik_bad : int
        Number of waypoints over 5 mm / 3 deg.
    grip_width : float
        Jaw gap after squeezing (m); NaN if not executed.
    failure_mode : str
        For a ``"failure"``, one of :data:`FAILURE_MODES`; else ``""``.
    push : float
        How far (m) the object moved in the plane as the jaws closed; NaN if not executed.
    hand_rotation : float
        How far (rad) the object turned in the hand from closing to the end; NaN if not lifted.
    context : ndarray, shape (3,)
        The perceived context (what the robot planned for); ``placed_context`` is the object's
        true one (perceived plus the pose error).
    sim_time : float
        Simulated seconds.
    wall_ik, wall_physics, wall_total : float
        Wall-clock seconds spent in IK, in physics stepping, and in total.
    joint_positions : ndarray, shape (T, 7) or None
        IK joint positions at the plan's waypoints.
    final_qpos : ndarray or None
        Full MuJoCo ``qpos`` at the end (for rendering).
    """

    status: str
    reason: str
    lift_height: float = 0.0
    ik_pos_err: float = float("nan")
    ik_rot_err: float = float("nan")
    ik_bad: int = 0
    grip_width: float = float("nan")
    failure_mode: str = ""
    push: float = float("nan")
    hand_rotation: float = float("nan")
    context: np.ndarray = field(default_factory=lambda: np.zeros(3), repr=False)
    placed_context: np.ndarray = field(default_factory=lambda: np.zeros(3), repr=False)
    obstacle: bool = False
    sim_time: float = 0.0
    wall_ik: float = 0.0
    wall_physics: float = 0.0
    wall_total: float = 0.0
    joint_positions: np.ndarray | None = field(default=None, repr=False)
    final_qpos: np.ndarray | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        if self.status not in STATUSES:
            raise ValueError(f"status must be one of {STATUSES}, got {self.status!r}")
        if (self.status == "failure") != (self.failure_mode in FAILURE_MODES):
            raise ValueError(f"failure_mode {self.failure_mode!r} does not fit status {self.status!r}")

    @property
    def success(self) -> bool:
        """True for a successful grasp."""
        return self.status == "success"


def validate_plan(
    times: np.ndarray, poses: np.ndarray, context: np.ndarray, dim: int = 3
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Check shapes and values of a plan; return float copies with normalised quaternions.

    ``dim``: the context's length (3 for ``(x, y, yaw)``, 4 for a world of ``planar-height``
    contexts, :attr:`World.context_type <alpromp.sim.world.World.context_type>`).

    Raises
    ------
    ValueError
        On wrong shapes, non-finite values, fewer than 2 samples or non-increasing times.
    """
    times = np.asarray(times, dtype=float)
    poses = np.asarray(poses, dtype=float)
    context = np.asarray(context, dtype=float)
    if times.ndim != 1:
        raise ValueError(f"times must have shape (T,), got {times.shape}")
    if poses.ndim != 2 or poses.shape[1] != 7:
        raise ValueError(f"poses must have shape (T, 7), got {poses.shape}")
    if len(times) != len(poses):
        raise ValueError(f"times ({len(times)}) and poses ({len(poses)}) differ in length")
    if len(times) < 2:
        raise ValueError("a plan needs at least 2 samples")
    if context.shape != (dim,):
        raise ValueError(f"context must have shape ({dim},), got {context.shape}")
    for name, arr in (("times", times), ("poses", poses), ("context", context)):
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{name} contains NaN or infinite values")
    if np.any(np.diff(times) <= 0.0):
        raise ValueError("times must be strictly increasing")
    norms = np.linalg.norm(poses[:, 3:], axis=1, keepdims=True)
    if np.any(norms < 1e-6):
        raise ValueError("poses contain a quaternion with (near) zero norm")
    poses = make_continuous(np.hstack([poses[:, :3], poses[:, 3:] / norms]))
    return times.copy(), poses, context.copy()


@dataclass
class _Contacts:
    """Robot contacts with table, object or obstacle along a trajectory (the preview's pass)."""

    idx: np.ndarray
    tcp: np.ndarray
    hits: dict[int, tuple[float, int, int]]
    dt: float

    def first(self, default: int) -> int:
        """Trajectory sample of the first contact, or ``default`` without any."""
        return int(self.idx[min(self.hits)]) if self.hits else default

    def danger(
        self, model: mujoco.MjModel, names: dict[int, str], speed_threshold: float, depth_threshold: float
    ) -> str | None:
        """The first dangerous contact's reason (fast, or deep at any speed), or None."""
        if not self.hits:
            return None
        t = self.idx * self.dt
        speed = np.linalg.norm(np.gradient(self.tcp, t, axis=0), axis=1) if len(t) > 1 else [0.0]
        for i, (depth, robot, other) in sorted(self.hits.items()):
            if (speed[i] > speed_threshold and depth > 1e-3) or depth > depth_threshold:
                what = names.get(other, "object")
                part = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, int(model.geom_bodyid[robot]))
                return (
                    f"preview: {part} hits the {what} at t={t[i]:.2f} s "
                    f"(tcp speed {speed[i]:.2f} m/s, depth {depth * 1000:.1f} mm)"
                )
        return None


def _robot_contacts(world: World, traj: JointTrajectory, object_qpos: np.ndarray, every: int) -> _Contacts:
    """Kinematic pass over ``traj`` (hand open, object at ``object_qpos``) on a private MjData."""
    m = world.model
    d = mujoco.MjData(m)
    d.qpos[world.finger_qadr] = GRIPPER_OPEN
    d.qpos[world.obj_qadr : world.obj_qadr + 7] = object_qpos
    idx = np.unique(np.append(np.arange(0, len(traj), every), len(traj) - 1))
    env = np.zeros(m.ngeom, dtype=bool)
    env[list(world.env_geoms)] = True
    env |= world.is_object_geom
    tcp = np.empty((len(idx), 3))
    hits: dict[int, tuple[float, int, int]] = {}
    for i, k in enumerate(idx):
        d.qpos[world.arm_qadr] = traj.q[k]
        mujoco.mj_kinematics(m, d)
        mujoco.mj_collision(m, d)
        tcp[i] = d.site_xpos[world.tcp_id]
        n = d.ncon
        if n == 0:
            continue
        g1 = d.contact.geom1[:n]
        g2 = d.contact.geom2[:n]
        hit = (world.is_robot_geom[g1] & env[g2]) | (world.is_robot_geom[g2] & env[g1])
        if np.any(hit):
            j = int(np.argmin(np.where(hit, d.contact.dist[:n], np.inf)))
            robot, other = (g1[j], g2[j]) if world.is_robot_geom[g1[j]] else (g2[j], g1[j])
            hits[i] = (float(-d.contact.dist[j]), int(robot), int(other))
    return _Contacts(idx, tcp, hits, traj.dt)


def preview_collisions(
    world: World,
    traj: JointTrajectory,
    object_qpos: np.ndarray,
    *,
    every: int = 5,
    speed_threshold: float = PREVIEW_SPEED,
    depth_threshold: float = PREVIEW_DEPTH,
) -> str | None:
    """Kinematic safety preview of a joint trajectory (hand open, object at rest).

    Parameters
    ----------
    world : World
        Provides the model; its own data is left untouched.
    traj : JointTrajectory
        The planned approach (before closing).
    object_qpos : ndarray, shape (7,)
        Object pose during the preview (the perceived one).
    every : int
        Check every ``every``-th physics sample (plus the last).
    speed_threshold, depth_threshold : float
        A robot contact with table/object/obstacle is dangerous if the tcp moves faster than
        ``speed_threshold`` (m/s) or the penetration exceeds ``depth_threshold`` (m).

    Returns
    -------
    str or None
        A reason if the trajectory is dangerous, else None.
    """
    contacts = _robot_contacts(world, traj, object_qpos, every)
    return contacts.danger(world.model, _env_names(world), speed_threshold, depth_threshold)


def _env_names(world: World) -> dict[int, str]:
    names = {world.table_geom: "table", world.obstacle_geom: "obstacle"}
    if world.shelf_geom is not None:
        names[world.shelf_geom] = "shelf"
    return names


@dataclass
class _Kinematics:
    """The kinematic half of an execution: IK, timing and the safety preview."""

    ik: IKResult
    plan: JointTrajectory | None
    refusal: str | None
    wall_ik: float
    first_contact: int = 0

    def ik_info(self) -> dict:
        return {
            "ik_pos_err": float(self.ik.pos_err.max()),
            "ik_rot_err": float(self.ik.rot_err.max()),
            "ik_bad": int(self.ik.n_bad),
            "joint_positions": self.ik.q,
        }


def _kinematic_plan(
    world: World,
    times: np.ndarray,
    poses: np.ndarray,
    ik_check: str,
    over_speed: str,
    ik_max_points: int,
) -> _Kinematics:
    """Steps 2 to 4 of :func:`execute` on a world already reset: IK, velocity, preview.

    The result is kept on ``world`` (:attr:`World.ik_cache`, the most recent
    :data:`_IK_CACHE_SIZE`): :func:`check_plan` then :func:`execute` of the same plan at the same
    perceived pose computes it once (the second reports no IK time)."""
    if ik_check not in IK_CHECKS:
        raise ValueError(f"ik_check must be one of {IK_CHECKS}, got {ik_check!r}")
    if over_speed not in OVER_SPEED:
        raise ValueError(f"over_speed must be one of {OVER_SPEED}, got {over_speed!r}")
    key = (
        times.tobytes(),
        poses.tobytes(),
        world.object_pose().tobytes(),
        ik_check,
        over_speed,
        ik_max_points,
    )
    kin = world.ik_cache.pop(key, None)
    kin = replace(kin, wall_ik=0.0) if kin is not None else _solve_kinematics(world, times, poses, *key[3:])
    world.ik_cache[key] = kin
    while len(world.ik_cache) > _IK_CACHE_SIZE:
        world.ik_cache.pop(next(iter(world.ik_cache)))
    return kin


def _solve_kinematics(
    world: World, times: np.ndarray, poses: np.ndarray, ik_check: str, over_speed: str, ik_max_points: int
) -> _Kinematics:
    """:func:`_kinematic_plan` computed."""
    t0 = time.perf_counter()
    ik = solve_ik(world.model, poses, HOME_Q, times=times, max_points=ik_max_points)
    wall_ik = time.perf_counter() - t0
    checked = np.ones(len(times), dtype=bool)
    if ik_check == "grasp":
        checked = times >= times[-1] - GRASP_SEGMENT * (times[-1] - times[0])
    n_bad = int(np.count_nonzero(checked & ~ik.ok))
    if n_bad:
        where = "waypoints" if ik_check == "every_waypoint" else "waypoints of the final approach"
        reason = (
            f"ik: {n_bad} of {int(checked.sum())} {where} unreachable within "
            f"{POS_TOL * 1000:.0f} mm / {np.rad2deg(ROT_TOL):.0f} deg (worst "
            f"{ik.pos_err.max() * 1000:.1f} mm, {np.rad2deg(ik.rot_err.max()):.1f} deg)"
        )
        return _Kinematics(ik, None, reason, wall_ik)
    dt = world.dt
    plan = JointTrajectory.from_waypoints(times, ik.q, dt)
    ratio = float(np.max(np.abs(plan.qd) / VELOCITY_LIMITS))
    if over_speed == "slow_down" and 1.0 < ratio <= MAX_SLOWDOWN:
        plan = JointTrajectory.from_waypoints(times[0] + (times - times[0]) * ratio, ik.q, dt)
        ratio = float(np.max(np.abs(plan.qd) / VELOCITY_LIMITS))
    if ratio > 1.05:
        reason = f"joint velocity {ratio:.1f}x over the iiwa limits (plan too fast or IK jump)"
        return _Kinematics(ik, None, reason, wall_ik)
    if np.max(np.abs(ik.q[0] - HOME_Q)) > 1e-3:
        plan = JointTrajectory.transit(HOME_Q, ik.q[0], dt).concat(plan)
    contacts = _robot_contacts(world, plan, world.object_pose(), 5)
    refusal = contacts.danger(world.model, _env_names(world), PREVIEW_SPEED, PREVIEW_DEPTH)
    return _Kinematics(ik, plan, refusal, wall_ik, contacts.first(len(plan)))


#: Kinematic plans a world keeps (:attr:`World.ik_cache`), the most recent ones.
_IK_CACHE_SIZE = 8


def check_plan(
    times: np.ndarray,
    poses: np.ndarray,
    context: np.ndarray,
    *,
    world: World | None = None,
    ik_check: str = "grasp",
    over_speed: str = "slow_down",
    ik_max_points: int = 80,
) -> str | None:
    """Would :func:`execute` refuse this plan? The checks a robot can make before moving.

    Runs the kinematic steps of :func:`execute` (IK, joint velocity limits, the collision
    preview) with the object at the perceived ``context`` and no physics: what a real planning
    stack (e.g. MoveIt with the object in its scene) checks before it executes. The result is kept
    on ``world`` (:attr:`World.ik_cache`), so that executing the same plan there next reuses it. Used by
    :meth:`alpromp.learner.ActiveLearner.plan` to fall back to the next-best ProMP.

    Returns
    -------
    str or None
        The reason :func:`execute` would give for refusing the plan, or None if it passes. The
        object's pose error in :func:`execute` can still make a plan that passes here fail there.
    """
    world = world if world is not None else World(0)
    times, poses, context = validate_plan(times, poses, context, world.context_type.dim)
    world.reset(context, HOME_Q, GRIPPER_OPEN, (0.0, 0.0))
    return _kinematic_plan(world, times, poses, ik_check, over_speed, ik_max_points).refusal


def execute(
    times: np.ndarray,
    poses: np.ndarray,
    context: np.ndarray,
    seed: int = 0,
    *,
    world: World | None = None,
    obstacle: bool = False,
    lift: float = 0.20,
    lift_duration: float = 1.0,
    pose_error: tuple[float, float] = POSE_ERROR,
    ik_max_points: int = 80,
    drop_at: float | None = None,
    ik_check: str = "grasp",
    over_speed: str = "slow_down",
) -> Outcome:
    """Run a planned tcp trajectory ending at a grasp pose, then close the hand and lift.

    The robot plans and checks with the object where it perceives it (``context``); the object
    truly lies at ``context`` plus an error drawn from ``seed`` (exactly there with
    ``pose_error=(0, 0)``: a person demonstrating on an object they see).

    Parameters
    ----------
    times : array_like, shape (T,)
        Strictly increasing sample times (s); any start and duration, ``T >= 2``.
    poses : array_like, shape (T, 7)
        Tcp poses in the base frame (scalar-first quaternions; they are normalised and made
        sign-continuous). The last pose is the grasp pose.
    context : array_like, shape (3,)
        The perceived object context ``(x, y, yaw)``: the IK is solved and the collision
        preview run against it (shape (4,), ``(x, y, z, yaw)``, in a world of ``planar-height``
        contexts).
    seed : int
        Seed of the object's pose error. Same seed, same outcome.
    world : World, optional
        A world to reuse (saves loading the model); a fresh one is made if omitted. Its
        generator is re-seeded with ``seed``.
    obstacle : bool
        Use the obstacle scenario (ignored when ``world`` is given).
    lift, lift_duration : float
        Lift height (m) and duration (s).
    pose_error : (float, float)
        Standard deviations of the error of the perceived pose: planar position (m, per axis)
        and yaw (rad); the default is :data:`POSE_ERROR`. ``(0, 0)``: the object lies exactly
        at ``context``.
    ik_max_points : int
        Waypoints solved directly by IK (the rest are interpolated).
    drop_at : float, optional
        Fault injection for tests: open the hand at this fraction of the lift.
    ik_check : {"grasp", "every_waypoint"}
        Which waypoints must be reached within 5 mm / 3 deg (see the module docstring).
    over_speed : {"slow_down", "refuse"}
        What a plan over the joint velocity limits gets (see the module docstring).

    Returns
    -------
    Outcome
        ``placed_context`` is the object's true context.

    Raises
    ------
    ValueError
        On malformed input (shapes, NaN, non-increasing times).
    """
    t_start = time.perf_counter()
    if world is None:
        world = World(seed, obstacle=obstacle)
    times, poses, context = validate_plan(times, poses, context, world.context_type.dim)
    world.rng = np.random.default_rng(seed)
    world.reset(context, HOME_Q, GRIPPER_OPEN, (0.0, 0.0))
    base = {"context": context, "obstacle": world.obstacle}

    def done(status: str, reason: str, mode: str = "", **kw: object) -> Outcome:
        kw.setdefault("wall_total", time.perf_counter() - t_start)
        return Outcome(status, reason, failure_mode=mode, **base, **kw)  # type: ignore[arg-type]

    kin = _kinematic_plan(world, times, poses, ik_check, over_speed, ik_max_points)
    ik_info = kin.ik_info()
    if kin.refusal is not None:
        return done("infeasible", kin.refusal, wall_ik=kin.wall_ik, placed_context=context, **ik_info)
    base["placed_context"] = world.reset(context, HOME_Q, GRIPPER_OPEN, pose_error)

    t0 = time.perf_counter()
    lift_traj = _lift_trajectory(world, poses[-1], kin.ik.q[-1], lift, lift_duration)
    wall_ik = kin.wall_ik + time.perf_counter() - t0

    t0 = time.perf_counter()
    start = max(0, min(len(kin.plan), kin.first_contact) - int(round(DYNAMIC_LEAD / world.dt)))
    status, reason, mode, physics = _grasp_and_lift(world, kin.plan, start, lift_traj, lift, drop_at)
    info = {
        **physics,
        "sim_time": float(world.data.time),
        "wall_ik": wall_ik,
        "wall_physics": time.perf_counter() - t0,
        "final_qpos": world.data.qpos.copy(),
        **ik_info,
    }
    return done(status, reason, mode, **info)


def _lift_trajectory(
    world: World, grasp_pose: np.ndarray, q_grasp: np.ndarray, lift: float, duration: float
) -> JointTrajectory:
    """The pre-defined lift after the grasp: the tcp straight up by ``lift`` (m), minimum jerk."""
    n_lift = 12
    s = min_jerk(np.linspace(0.0, 1.0, n_lift))
    lift_poses = np.repeat(grasp_pose[None], n_lift, axis=0)
    lift_poses[:, 2] += lift * s
    lift_times = np.linspace(0.0, duration, n_lift)
    lift_ik = solve_ik(world.model, lift_poses, q_grasp, times=lift_times)
    return JointTrajectory.from_waypoints(lift_times, lift_ik.q, world.dt)


def _start_at(world: World, plan: JointTrajectory, k: int) -> None:
    """Put the arm kinematically where ``plan`` is at sample ``k`` (its velocity included)."""
    d = world.data
    d.qpos[world.arm_qadr] = plan.q[k]
    d.qvel[world.arm_dadr] = plan.qd[k]
    world.command_arm(plan.q[k], plan.qd[k])
    mujoco.mj_forward(world.model, d)


def _grasp_and_lift(
    world: World,
    plan: JointTrajectory,
    start: int,
    lift_traj: JointTrajectory,
    lift: float,
    drop_at: float | None,
) -> tuple[str, str, str, dict]:
    """The physics from sample ``start`` of ``plan`` on (the arm set there kinematically): track,
    close the hand, lift (opening the hand at the ``drop_at`` fraction of the lift, for tests),
    hold. Returns status, reason, failure mode and the Outcome's physical fields."""
    dt = world.dt
    _start_at(world, plan, start)
    track(world, JointTrajectory(plan.q[start:], plan.qd[start:], dt), hold_steps=int(0.25 / dt))
    com0 = world.object_com()
    closing = close_gripper(world)
    info = {"grip_width": closing.width, "push": closing.push}
    verdict = _judge_closing(closing)
    if verdict is not None:
        return (*verdict, {**info, "lift_height": float(world.object_com()[2] - com0[2])})
    in_hand = world.object_in_hand()
    if drop_at is None:
        track(world, lift_traj)
    else:
        k = int(np.clip(drop_at, 0.0, 1.0) * len(lift_traj))
        track(world, JointTrajectory(lift_traj.q[:k], lift_traj.qd[:k], dt))
        world.command_gripper(GRIPPER_OPEN)
        track(world, JointTrajectory(lift_traj.q[k:], lift_traj.qd[k:], dt))
    lifted = _held(world, com0, lift)
    world.command_arm(lift_traj.q[-1])
    world.step(int(HOLD / dt))
    rotation = float(angle_between(world.object_in_hand(), in_hand))
    rise = float(world.object_com()[2] - com0[2])
    info.update(lift_height=rise, hand_rotation=rotation)
    return (*_judge_hold(lifted, _held(world, com0, lift), rise, rotation, lift), info)


def _held(world: World, com0: np.ndarray, lift: float) -> bool:
    """Whether the object is in the hand: touching both fingers and not the table, its centre of
    mass risen by half of ``lift`` at least."""
    c = world.contact_summary()
    return c["left"] and c["right"] and not c["object_table"] and world.object_com()[2] - com0[2] > 0.5 * lift


def _judge_closing(closing: Closing) -> tuple[str, str, str] | None:
    """The failure of a grasp whose closing went wrong (toppled, or the jaws did not get the
    object between them), or None."""
    if closing.tilt > TOPPLE_TILT:
        return (
            "failure",
            f"toppled: the object tipped over by {np.rad2deg(closing.tilt):.0f} deg as the jaws closed",
            "toppled",
        )
    if closing.both:
        return None
    if closing.push >= PUSH_DISTANCE:
        return (
            "failure",
            f"pushed: the first finger pushed the object {closing.push * 100:.1f} cm away",
            "pushed",
        )
    return "failure", "missed: the jaws closed without touching the object on both sides", "missed"


def _judge_hold(lifted: bool, held: bool, rise: float, rotation: float, lift: float) -> tuple[str, str, str]:
    """Status, reason and failure mode at the end: held at the lift height after the hold time,
    turned by at most MAX_HAND_ROTATION in the hand."""
    if not lifted:
        return (
            "failure",
            f"slipped: the object slipped out of the hand on the lift (rose {rise * 100:.1f} cm)",
            "slipped",
        )
    if not held:
        return "failure", f"dropped: the object fell out of the hand during the {HOLD:.0f} s hold", "dropped"
    if rotation > MAX_HAND_ROTATION:
        return "failure", f"rotated: the object turned {np.rad2deg(rotation):.0f} deg in the hand", "rotated"
    return "success", f"held: the object rose {rise * 100:.1f} cm with the hand (of {lift * 100:.0f} cm)", ""
