"""Your robot's kinematic check of a plan: IK, joint limits, retiming, collisions.

A plan of the library is an end-effector trajectory ``(times (T,), poses (T, 7))`` in the robot's
base frame (:mod:`alpromp.poses`). Before a robot moves it, its own planning stack asks: can
every waypoint be reached within the joint limits, how fast must the joints move, and does the
arm hit the table or the object on the way? This module answers those questions for any arm
given as a MuJoCo MJCF or a URDF file, without code:

:class:`RobotModel`
    The arm's kinematics read from the file: the joints on the chain from ``base`` to the
    ``end_effector`` (a site, or a body / URDF link), their position limits, velocity limits
    (from the configuration: :data:`DEFAULT_MAX_JOINT_VELOCITY` unless given), a home
    configuration, an optional tool offset; forward kinematics (:meth:`RobotModel.forward`) and
    damped-least-squares inverse kinematics of a whole trajectory (:meth:`RobotModel.inverse`).
:class:`RobotCheck`
    A :data:`alpromp.planning.PlanCheck`: ``check(times, poses, context)`` returns None for a
    plan the robot can run, else the reason in words. It runs IK on every waypoint, retimes the
    plan uniformly to the joint velocity limits (up to ``max_slowdown``) and checks the arm's
    collision geometry against the table (a plane at ``table_height``) and the object (a box at
    the object's pose, from the learner's ``context_map``). :meth:`RobotCheck.joint_trajectory`
    gives the retimed joint-space plan (:class:`JointTrajectory`); :func:`write_joint_csv` writes
    it as CSV, :func:`alpromp.rosbag.write_joint_rosbag` as a ROS 2 bag of
    ``trajectory_msgs/msg/JointTrajectory``.

The grasp itself touches the object: object contacts are not counted in the last
``grasp_segment`` of the plan's duration (default :data:`GRASP_SEGMENT`, the final approach and
the grasp), where the hand closes around the object; table contacts always count.

MuJoCo (``mujoco``) is imported only when a model is loaded. Every problem with the file, the
names or the inputs is a ``ValueError`` that says what is wrong.
"""

from __future__ import annotations

import csv
import math
import os
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from alpromp._validation import as_finite_array, check_times
from alpromp.poses import check_poses, compose, invert, quat_conjugate, quat_multiply

__all__ = [
    "DEFAULT_MAX_JOINT_VELOCITY",
    "DEFAULT_MAX_SLOWDOWN",
    "GRASP_SEGMENT",
    "IKResult",
    "JointTrajectory",
    "PlanReport",
    "RobotCheck",
    "RobotModel",
    "write_joint_csv",
]

#: Joint speed limit (rad/s for hinges, m/s for slides) of every joint when the configuration
#: gives none: 1 rad/s, below the slowest joint of common arms (KUKA LBR iiwa 14: 75 deg/s = 1.31
#: rad/s for A4; Franka Panda: 2.175 rad/s; UR5e: 3.14 rad/s). Give your arm's datasheet values
#: with ``max_joint_velocity``.
DEFAULT_MAX_JOINT_VELOCITY = 1.0
#: Largest uniform slow-down of a plan that is too fast for the joints, as the simulated
#: executor (:data:`alpromp.sim.executor.MAX_SLOWDOWN`); a plan needing more is refused.
DEFAULT_MAX_SLOWDOWN = 3.0
#: Share of the plan's duration, at its end, in which contacts with the object are allowed (the
#: final approach and the grasp).
GRASP_SEGMENT = 0.2
#: IK tolerances: position (m) and orientation (rad) error allowed at every waypoint.
POSITION_TOLERANCE = 0.005
ORIENTATION_TOLERANCE = math.radians(3.0)
#: Contacts deeper than this (m) count; shallower ones are numerical touching.
CONTACT_DEPTH = 1e-4

_JOINT_TYPES = {2: "slide", 3: "hinge"}  # mjtJoint values the chain may hold (free 0, ball 1: no)


def _rotation_vectors(q: np.ndarray) -> np.ndarray:
    """Rotation vectors ``(..., 3)`` (axis times angle in ``[0, pi]``) of unit quaternions.

    :math:`\\theta \\hat{u} = 2 \\operatorname{atan2}(\\lVert v \\rVert, |w|)\\,
    \\operatorname{sign}(w)\\, v / \\lVert v \\rVert` for :math:`q = (w, v)`: the logarithm of the
    rotation, taken the short way (either sign of ``q``).
    """
    w, v = q[..., :1], q[..., 1:]
    sign = np.where(w < 0, -1.0, 1.0)
    norm = np.linalg.norm(v, axis=-1, keepdims=True)
    angle = 2.0 * np.arctan2(norm, np.abs(w))
    scale = np.where(norm > 1e-12, angle / np.maximum(norm, 1e-300), 2.0)
    return sign * scale * v


@dataclass(frozen=True)
class IKResult:
    """Joint positions of a trajectory's waypoints.

    Attributes
    ----------
    q : ndarray, shape (T, n_joints)
        The solution at each waypoint (the best found where it failed).
    position_error, orientation_error : ndarray, shape (T,)
        Remaining errors (m, rad) at each waypoint.
    failed_at : int or None
        The first waypoint outside the tolerances, None if every one is reached.
    """

    q: np.ndarray
    position_error: np.ndarray
    orientation_error: np.ndarray
    failed_at: int | None


@dataclass(frozen=True)
class JointTrajectory:
    """A joint-space plan: ``times`` ``(T,)`` (retimed), ``positions`` ``(T, n)``, their
    ``velocities`` ``(T, n)`` (finite differences, see :meth:`RobotCheck.evaluate`),
    ``joint_names`` (the model's) and the ``slowdown`` applied (1: none)."""

    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    joint_names: tuple[str, ...]
    slowdown: float


@dataclass(frozen=True)
class PlanReport:
    """What :meth:`RobotCheck.evaluate` found for one plan.

    Attributes
    ----------
    refusal : str or None
        Why the robot refuses the plan; None when it passes.
    ik : IKResult
    slowdown : float
        The uniform slow-down the joint velocity limits need (1: none), before ``max_slowdown``.
    trajectory : JointTrajectory or None
        The retimed joint trajectory, None where IK failed or the slow-down is beyond the limit.
    """

    refusal: str | None
    ik: IKResult
    slowdown: float
    trajectory: JointTrajectory | None


def _load_spec(path: Path) -> Any:
    """The MjSpec of an MJCF or URDF file (static URDF links kept as bodies, not fused)."""
    import mujoco

    if not path.is_file():
        raise ValueError(f"robot model {path}: no such file")
    if path.suffix.lower() not in (".xml", ".mjcf", ".urdf"):
        raise ValueError(f"robot model {path}: expected an MJCF (.xml) or URDF (.urdf) file")
    try:
        if path.suffix.lower() == ".urdf":
            text = _resolve_packages(path.read_text(encoding="utf-8"), path)
            spec = mujoco.MjSpec.from_string(text)
            spec.modelfiledir = str(path.parent)  # relative mesh files: next to the URDF
        else:
            spec = mujoco.MjSpec.from_file(str(path))
        spec.compiler.fusestatic = False  # a URDF's tool link (fixed joint) stays a body
        spec.compile()
    except Exception as exc:  # mujoco raises ValueError with its parser's message
        hint = (
            "; a package:// mesh was not found next to the URDF, in its parent folders or on "
            "ROS_PACKAGE_PATH: give its path relative to the URDF, or set ROS_PACKAGE_PATH"
            if "package:" in str(exc)
            else ""
        )
        raise ValueError(f"robot model {path}: MuJoCo cannot load it: {exc}{hint}") from None
    return spec


def _urdf_velocities(path: Path) -> dict[str, float]:
    """``{joint: velocity}`` of a URDF's joints with a positive ``<limit velocity=...>``."""
    import xml.etree.ElementTree as ET

    try:
        root = ET.fromstring(path.read_text(encoding="utf-8"))
    except (OSError, ET.ParseError):
        return {}  # MuJoCo read it; an unreadable limit is simply not there
    out = {}
    for joint in root.iter("joint"):
        limit = joint.find("limit")
        try:
            velocity = float(limit.get("velocity")) if limit is not None else math.nan
        except (TypeError, ValueError):
            continue
        if joint.get("name") and math.isfinite(velocity) and velocity > 0:
            out[joint.get("name")] = velocity
    return out


_PACKAGE = re.compile(r"package://([^/\s\"']+)/([^\s\"']+)")


def _resolve_packages(text: str, path: Path) -> str:
    """A URDF's ``package://PKG/REST`` file names made absolute where the file is found: ``REST``
    or ``PKG/REST`` under the URDF's folder, its two parent folders or a ``ROS_PACKAGE_PATH``
    entry (a ROS workspace's layout, without ROS). One not found is left as it is (MuJoCo's error
    then names it)."""
    roots = [path.parent, path.parent.parent, path.parent.parent.parent]
    roots += [Path(p) for p in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep) if p]

    def found(match: re.Match) -> str:
        package, rest = match.group(1), match.group(2)
        for root in roots:
            for candidate in (root / rest, root / package / rest):
                if candidate.is_file():
                    return str(candidate.resolve())
        return match.group(0)

    return _PACKAGE.sub(found, text)


class RobotModel:
    """An arm's kinematics, read from an MJCF or URDF file.

    The arm's joints are the hinge and slide joints on the chain from ``base`` (exclusive) to
    the end-effector's body (inclusive), in the model's order; every other joint (fingers, ...)
    stays at its home value. Poses are in the ``base`` frame, as plans are (the world frame when
    ``base`` is None). The end-effector frame :math:`{}^{b}T_{e}(q)` is the site's or body's frame
    composed with ``tool_offset``.

    Parameters
    ----------
    path : str or Path
        MJCF (``.xml``) or URDF (``.urdf``) file, loaded by MuJoCo (a URDF's fixed links are
        kept, so a tool link can be named).
    end_effector : str
        A site or a body (URDF link) of the model; a site is looked up first.
    base : str, optional
        The body whose frame plans are given in (an ancestor of the end effector); default the
        world frame.
    max_joint_velocity : float or sequence of float, optional
        Speed limit of every arm joint, or one per joint (rad/s or m/s); default a URDF's own
        ``<limit velocity=...>`` of each joint (read here: MuJoCo's import keeps none), else
        :data:`DEFAULT_MAX_JOINT_VELOCITY` (an MJCF has no velocity limits).
    tool_offset : array_like, shape (7,), optional
        Pose of the tool frame in the end-effector frame (default the identity).
    home : sequence of float, optional
        Joint positions IK starts the first waypoint from; default the model's first keyframe,
        else the middle of each joint's range (0 for an unlimited joint).

    Attributes
    ----------
    joint_names : tuple of str
    lower, upper : ndarray, shape (n_joints,)
        Position limits (``-inf``/``inf`` for an unlimited joint).
    velocity_limits : ndarray, shape (n_joints,)
    home : ndarray, shape (n_joints,)
    """

    def __init__(
        self,
        path: str | Path,
        end_effector: str,
        *,
        base: str | None = None,
        max_joint_velocity: float | Sequence[float] | None = None,
        tool_offset: Sequence[float] | None = None,
        home: Sequence[float] | None = None,
    ) -> None:
        import mujoco

        self.path = Path(path)
        self.spec = _load_spec(self.path)
        self.model = self.spec.compile()
        self.data = mujoco.MjData(self.model)
        m = self.model
        if not isinstance(end_effector, str) or not end_effector:
            raise ValueError(f"end_effector must be the name of a site or body, got {end_effector!r}")
        self.end_effector = end_effector
        site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, end_effector)
        body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, end_effector)
        if site >= 0:
            self.ee_body = int(m.site_bodyid[site])
            local = np.concatenate([m.site_pos[site], m.site_quat[site]])
        elif body > 0:
            self.ee_body = body
            local = np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
        else:
            sites = [m.site(i).name for i in range(m.nsite) if m.site(i).name]
            bodies = [m.body(i).name for i in range(1, m.nbody)]
            raise ValueError(
                f"robot model {self.path}: no site or body named {end_effector!r}; "
                f"sites: {', '.join(sites) or '(none)'}; bodies: {', '.join(bodies) or '(none)'}"
            )
        offset = np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]) if tool_offset is None else tool_offset
        self.tool_offset = check_poses(np.asarray(offset, dtype=float).reshape(-1), "tool_offset")
        if self.tool_offset.shape != (7,):
            raise ValueError(
                f"tool_offset must be one pose (x, y, z, qw, qx, qy, qz), got {np.shape(offset)}"
            )
        #: the tool frame in the end-effector body's frame
        self.local = compose(local, self.tool_offset)
        chain = self._chain(self.ee_body)
        if base is None:
            self.base_body = 0
        else:
            self.base_body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, str(base))
            if self.base_body < 0:
                raise ValueError(
                    f"robot model {self.path}: no body named {base!r} for the base; bodies: "
                    + ", ".join(m.body(i).name for i in range(1, m.nbody))
                )
            if self.base_body not in chain and self.base_body != 0:
                raise ValueError(
                    f"robot model {self.path}: the base {base!r} is not an ancestor of {end_effector!r}"
                )
        self.base = base
        below = chain[: chain.index(self.base_body)]
        joints = [
            j for b in reversed(below) for j in range(m.body_jntadr[b], m.body_jntadr[b] + m.body_jntnum[b])
        ]
        bad = [m.joint(j).name for j in joints if int(m.jnt_type[j]) not in _JOINT_TYPES]
        if bad:
            raise ValueError(
                f"robot model {self.path}: joint(s) {bad} between the base and {end_effector!r} are "
                "free or ball joints; only hinge and slide joints are supported"
            )
        above = [
            m.joint(j).name
            for b in chain
            if b not in below
            for j in range(m.body_jntadr[b], m.body_jntadr[b] + m.body_jntnum[b])
        ]
        if above:
            raise ValueError(
                f"robot model {self.path}: joint(s) {above} move the base {base!r}; name a base below them"
            )
        if not joints:
            raise ValueError(f"robot model {self.path}: no joint moves {end_effector!r} relative to the base")
        self.joints = np.array(joints, dtype=int)
        self.joint_names = tuple(m.joint(j).name or f"joint{j}" for j in joints)
        self.qadr = m.jnt_qposadr[self.joints].astype(int)
        self.joint_types = tuple(_JOINT_TYPES[int(m.jnt_type[j])] for j in joints)
        limited = m.jnt_limited[self.joints].astype(bool)
        rng = m.jnt_range[self.joints]
        self.lower = np.where(limited, rng[:, 0], -np.inf)
        self.upper = np.where(limited, rng[:, 1], np.inf)
        self.velocity_limits = self._velocity_limits(max_joint_velocity)
        self.qpos0 = m.key_qpos[0].copy() if m.nkey else m.qpos0.copy()
        if home is None:
            if m.nkey:
                home_q = m.key_qpos[0][self.qadr]
            else:
                home_q = np.where(limited, 0.5 * (rng[:, 0] + rng[:, 1]), 0.0)
        else:
            home_q = as_finite_array(home, "home", ndim=1)
            if home_q.shape != (self.n_joints,):
                raise ValueError(
                    f"home must give {self.n_joints} joint positions ({', '.join(self.joint_names)}), "
                    f"got {home_q.shape[0]}"
                )
        self.home = np.clip(np.asarray(home_q, dtype=float), self.lower, self.upper)
        self.data.qpos[:] = self.qpos0
        mujoco.mj_kinematics(m, self.data)
        #: the base's pose in the world frame (fixed: no arm joint moves it)
        self.base_pose = np.concatenate([self.data.xpos[self.base_body], self.data.xquat[self.base_body]])

    def _chain(self, body: int) -> list[int]:
        """The bodies from ``body`` up to the world (0), ``body`` first."""
        out = [body]
        while out[-1] != 0:
            out.append(int(self.model.body_parentid[out[-1]]))
        return out

    def _velocity_limits(self, value: float | Sequence[float] | None) -> np.ndarray:
        n = self.n_joints
        if value is None:  # a URDF's own <limit velocity=...>, else the default
            own = _urdf_velocities(self.path) if self.path.suffix.lower() == ".urdf" else {}
            return np.array([own.get(name, DEFAULT_MAX_JOINT_VELOCITY) for name in self.joint_names])
        v = np.asarray(as_finite_array(value, "max_joint_velocity"), dtype=float)
        if v.ndim == 0:
            v = np.full(n, float(v))
        if v.shape != (n,):
            raise ValueError(
                f"max_joint_velocity must be one number or {n} (one per joint: "
                f"{', '.join(self.joint_names)}), got {v.size}"
            )
        if np.any(v <= 0):
            raise ValueError(f"max_joint_velocity must be > 0, got {v.tolist()}")
        return v

    @property
    def n_joints(self) -> int:
        return len(self.joints)

    def __repr__(self) -> str:
        joints = list(self.joint_names)
        return f"RobotModel({str(self.path)!r}, end_effector={self.end_effector!r}, joints={joints})"

    # ---------------------------------------------------------------- kinematics

    def _set(self, q: np.ndarray) -> None:
        import mujoco

        self.data.qpos[self.qadr] = q
        mujoco.mj_kinematics(self.model, self.data)

    def _tool_world(self) -> tuple[np.ndarray, np.ndarray]:
        """The tool frame's world position (3,) and quaternion (4,) at the current state."""
        d, b = self.data, self.ee_body
        pose = compose(np.concatenate([d.xpos[b], d.xquat[b]]), self.local)
        return pose[:3], pose[3:]

    def _jacobian(self, point: np.ndarray) -> np.ndarray:
        """The geometric Jacobian ``(6, n)`` of the tool point, world frame.

        For a hinge of world axis :math:`a_i` through :math:`o_i`: :math:`J_i = (a_i \\times (p -
        o_i),\\ a_i)`; for a slide along :math:`a_i`: :math:`J_i = (a_i, 0)`.
        """
        d = self.data
        axis = d.xaxis[self.joints]
        jac = np.zeros((6, self.n_joints))
        hinge = np.array([t == "hinge" for t in self.joint_types])
        jac[:3, hinge] = np.cross(axis[hinge], point - d.xanchor[self.joints][hinge]).T
        jac[3:, hinge] = axis[hinge].T
        jac[:3, ~hinge] = axis[~hinge].T
        return jac

    def forward(self, q: object) -> np.ndarray:
        """Tool poses ``(..., 7)`` in the base frame for joint positions ``(..., n_joints)``:
        :math:`{}^{b}T_{e}(q) = ({}^{w}T_{b})^{-1}\\, {}^{w}T_{body}(q)\\, {}^{body}T_{e}`."""
        q = as_finite_array(q, "q")
        if q.shape[-1:] != (self.n_joints,):
            raise ValueError(f"q must have shape (..., {self.n_joints}), got {q.shape}")
        flat = q.reshape(-1, self.n_joints)
        out = np.empty((len(flat), 7))
        self.data.qpos[:] = self.qpos0
        for k, qk in enumerate(flat):
            self._set(qk)
            p, quat = self._tool_world()
            out[k] = np.concatenate([p, quat])
        out = compose(invert(self.base_pose), out)
        out[:, 3:] *= np.where(out[:, 3:4] < 0, -1.0, 1.0)
        return out.reshape(*q.shape[:-1], 7)

    def inverse(
        self,
        poses: object,
        q0: object | None = None,
        *,
        position_tolerance: float = POSITION_TOLERANCE,
        orientation_tolerance: float = ORIENTATION_TOLERANCE,
        damping: float = 0.05,
        max_iterations: int = 60,
        first_iterations: int = 200,
        restarts: int = 20,
        stop_at_failure: bool = True,
    ) -> IKResult:
        """Damped-least-squares IK of a trajectory's waypoints, each warm-started from the last.

        At each waypoint, with the pose error
        :math:`e = (p^* - p(q),\\ \\log(R^* R(q)^\\top))` (position and rotation vector, world
        frame) and the Jacobian :math:`J(q)` (:math:`6 \\times n`), the step is

        .. math:: \\Delta q = J^\\top (J J^\\top + \\lambda^2 I)^{-1} e,

        the least-squares step damped by :math:`\\lambda` (``damping``) near singularities,
        scaled so that no joint moves more than 0.2 rad (m) at once, then clipped to the joint
        limits. Iterations go on until both errors are within a twentieth of their tolerances
        (or ``max_iterations``, ``first_iterations`` for the first waypoint); a waypoint fails
        when :math:`\\lVert e_p \\rVert >` ``position_tolerance`` or
        :math:`\\lVert e_r \\rVert >` ``orientation_tolerance``.

        Parameters
        ----------
        poses : array_like, shape (T, 7)
            Tool poses in the base frame.
        q0 : array_like, shape (n_joints,), optional
            Where the first waypoint starts (default :attr:`home`). If the first waypoint is not
            reached from there, up to ``restarts`` seeded random configurations inside the joint
            limits are tried (the same ones every call).
        stop_at_failure : bool
            Stop at the first waypoint outside the tolerances (the rest stay at its solution).

        Returns
        -------
        IKResult
        """
        poses = check_poses(poses, "poses")
        if poses.ndim != 2 or poses.shape[1] != 7:
            raise ValueError(f"poses must have shape (T, 7), got {poses.shape}")
        q = self.home.copy() if q0 is None else as_finite_array(q0, "q0", ndim=1).copy()
        if q.shape != (self.n_joints,):
            raise ValueError(f"q0 must have shape ({self.n_joints},), got {q.shape}")
        targets = compose(self.base_pose, poses)
        n_t = len(targets)
        qs = np.empty((n_t, self.n_joints))
        pos_err = np.full(n_t, np.inf)
        rot_err = np.full(n_t, np.inf)
        failed_at = None
        self.data.qpos[:] = self.qpos0
        eye = (damping**2) * np.eye(6)
        tolerances = (position_tolerance, orientation_tolerance)
        for k in range(n_t):
            if k == 0:  # from home, then from seeded random starts inside the limits
                q, ep, er = self._solve(targets[0], q, tolerances, eye, first_iterations)
                rng = np.random.default_rng(0)
                lo, hi = np.maximum(self.lower, -np.pi), np.minimum(self.upper, np.pi)
                for _ in range(restarts):
                    if ep <= position_tolerance and er <= orientation_tolerance:
                        break
                    best = (q, ep, er)
                    q, ep, er = self._solve(
                        targets[0], rng.uniform(lo, hi), tolerances, eye, first_iterations
                    )
                    if ep + 0.1 * er > best[1] + 0.1 * best[2]:
                        q, ep, er = best
            else:
                q, ep, er = self._solve(targets[k], q, tolerances, eye, max_iterations)
            qs[k], pos_err[k], rot_err[k] = q, ep, er
            if failed_at is None and (ep > position_tolerance or er > orientation_tolerance):
                failed_at = k
                if stop_at_failure:
                    qs[k:] = q
                    break
        return IKResult(qs, pos_err, rot_err, failed_at)

    def _solve(
        self,
        target: np.ndarray,
        q: np.ndarray,
        tolerances: tuple[float, float],
        eye: np.ndarray,
        iterations: int,
    ) -> tuple[np.ndarray, float, float]:
        """DLS iterations towards one world-frame ``target`` pose from ``q``: the joints and the
        remaining position and orientation errors."""
        target_p, target_q = target[:3], target[3:]
        q = np.clip(np.asarray(q, dtype=float), self.lower, self.upper)
        for it in range(iterations + 1):
            self._set(q)
            p, quat = self._tool_world()
            e = np.concatenate(
                [target_p - p, _rotation_vectors(quat_multiply(target_q, quat_conjugate(quat)))]
            )
            ep, er = float(np.linalg.norm(e[:3])), float(np.linalg.norm(e[3:]))
            if (ep <= 0.05 * tolerances[0] and er <= 0.05 * tolerances[1]) or it == iterations:
                break
            jac = self._jacobian(p)
            dq = jac.T @ np.linalg.solve(jac @ jac.T + eye, e)
            step = float(np.max(np.abs(dq)))
            if step > 0.2:
                dq *= 0.2 / step
            q = np.clip(q + dq, self.lower, self.upper)
        return q, ep, er


# -------------------------------------------------------------------------------- the check


def _validated_plan(times: object, poses: object) -> tuple[np.ndarray, np.ndarray]:
    poses = check_poses(poses, "poses")
    if poses.ndim != 2 or poses.shape[1] != 7:
        raise ValueError(f"poses must have shape (T, 7), got {poses.shape}")
    times = check_times(times, len(poses), "times")
    if len(times) < 2:
        raise ValueError("a plan needs at least 2 samples")
    return times, poses


def slowdown_factor(times: np.ndarray, q: np.ndarray, limits: np.ndarray) -> tuple[float, int]:
    """The uniform slow-down the joint velocity limits need, and the joint that needs it.

    With the velocities of consecutive waypoints
    :math:`\\dot q_{kj} = (q_{k+1,j} - q_{kj}) / (t_{k+1} - t_k)`, stretching time by
    :math:`s` (:math:`t' = t_0 + s (t - t_0)`) divides every velocity by :math:`s`, so the
    smallest factor that brings each joint within its limit :math:`\\bar v_j` is

    .. math:: s = \\max\\big(1, \\max_{k, j} |\\dot q_{kj}| / \\bar v_j\\big).

    Returns
    -------
    factor : float
        :math:`s` (1 when the plan is slow enough).
    joint : int
        The joint with the largest ratio.
    """
    ratio = np.abs(np.diff(q, axis=0)) / np.diff(times)[:, None] / limits
    per_joint = ratio.max(axis=0)
    j = int(np.argmax(per_joint))
    return max(1.0, float(per_joint[j])), j


def _box_size(value: object | None) -> np.ndarray | None:
    if value is None:
        return None
    size = as_finite_array(value, "object size", ndim=1)
    if size.shape != (3,) or np.any(size <= 0):
        raise ValueError(
            f"the object's box must be [size_x, size_y, size_z] in metres, all > 0; got {value!r}"
        )
    return size


class RobotCheck:
    """The robot's check of a plan, a :data:`alpromp.planning.PlanCheck`.

    ``check(times, poses, context)`` returns None when the robot can run the plan, else why
    not, in words; it checks, in this order:

    1. IK at every waypoint (:meth:`RobotModel.inverse`, within the position and orientation
       tolerances, inside the joint position limits): ``"IK failed at waypoint 37 of 120
       (position error 0.12 m, orientation error 4.0 deg)"``;
    2. the joint velocity limits: a plan that is too fast is slowed down uniformly by the
       smallest factor that brings every joint within its limit (:func:`slowdown_factor`), as a
       real controller would, up to ``max_slowdown``: ``"joint j4 velocity needs a 4.2x
       slow-down (limit 3x)"``;
    3. collisions of the arm's geoms (those of the bodies the arm's joints move) with the table,
       a plane at ``table_height`` (base frame z), and with the object, a box of ``object_size``
       centred at ``object_center`` in the object's frame, its pose
       ``context_map.object_poses(context)``: ``"link5 hits the table at t=1.20 s"``. Contacts
       with the object are allowed in the last ``grasp_segment`` of the plan's duration (the
       grasp touches the object). The model file's own world geoms (a table or floor of its
       own) are ignored: the scene is the table and object given here.

    Parameters
    ----------
    robot : RobotModel
    context_map : object, optional
        Anything with ``object_poses(contexts) -> (C, 7)`` (e.g.
        :class:`alpromp.context.PlanarContextMap`, a learner's ``context_map``); needed with an
        object.
    table_height : float, optional
        z of the table top in the base frame (m); None: no table.
    object_size : array_like, shape (3,), optional
        Full extents of the object's box (m); None: no object.
    object_center : array_like, shape (3,), optional
        The box's centre in the object frame (default its origin).
    max_slowdown : float
        Largest slow-down accepted (>= 1; 1: none).
    grasp_segment : float
        Share of the duration, at the end, in which object contacts are allowed (in ``[0, 1]``).
    position_tolerance, orientation_tolerance : float
        IK tolerances (m, rad).
    """

    def __init__(
        self,
        robot: RobotModel,
        *,
        context_map: Any = None,
        table_height: float | None = None,
        object_size: object | None = None,
        object_center: object | None = None,
        max_slowdown: float = DEFAULT_MAX_SLOWDOWN,
        grasp_segment: float = GRASP_SEGMENT,
        position_tolerance: float = POSITION_TOLERANCE,
        orientation_tolerance: float = ORIENTATION_TOLERANCE,
    ) -> None:
        if not isinstance(robot, RobotModel):
            raise ValueError(f"robot must be a RobotModel, got {type(robot).__name__}")
        self.robot = robot
        self.context_map = context_map
        self.object_size = _box_size(object_size)
        center = (
            np.zeros(3) if object_center is None else as_finite_array(object_center, "object_center", ndim=1)
        )
        if center.shape != (3,):
            raise ValueError(f"object_center must be [x, y, z] in the object frame, got {object_center!r}")
        self.object_center = center
        if self.object_size is not None and not callable(getattr(context_map, "object_poses", None)):
            raise ValueError("an object in the robot's scene needs a context_map with object_poses(contexts)")
        self.table_height = (
            None if table_height is None else float(as_finite_array(table_height, "table_height", 0))
        )
        for name, value, lo, hi in (
            ("max_slowdown", max_slowdown, 1.0, math.inf),
            ("grasp_segment", grasp_segment, 0.0, 1.0),
            ("position_tolerance", position_tolerance, 0.0, math.inf),
            ("orientation_tolerance", orientation_tolerance, 0.0, math.pi),
        ):
            ok = isinstance(value, int | float) and not isinstance(value, bool) and lo <= value <= hi
            if not ok or (name.endswith("tolerance") and value == 0):
                raise ValueError(f"{name} must be a number in [{lo}, {hi}] (tolerances > 0), got {value!r}")
        self.max_slowdown = float(max_slowdown)
        self.grasp_segment = float(grasp_segment)
        self.position_tolerance = float(position_tolerance)
        self.orientation_tolerance = float(orientation_tolerance)
        self._scene = self._build_scene()
        self._last: tuple[bytes, PlanReport] | None = None

    @classmethod
    def from_config(
        cls, section: Mapping[str, Any], context_map: Any = None, base_dir: str | Path | None = None
    ) -> RobotCheck:
        """The check a session configuration's ``robot:`` section describes
        (:func:`alpromp.config.robot_options` checks it): ``model``, ``end_effector``, ``base``,
        ``tool_offset``, ``home``, ``max_joint_velocity``, ``max_slowdown``, ``table_height``,
        ``object: {size, center}``, ``grasp_segment``, ``position_tolerance``,
        ``orientation_tolerance``. A relative ``model`` is taken relative to ``base_dir``."""
        model = Path(section["model"])
        if base_dir is not None and not model.is_absolute():
            model = Path(base_dir) / model
        robot = RobotModel(
            model,
            section.get("end_effector") or "",
            base=section.get("base"),
            max_joint_velocity=section.get("max_joint_velocity"),
            tool_offset=section.get("tool_offset"),
            home=section.get("home"),
        )
        obj = section.get("object") or {}
        extra = {
            k: section[k]
            for k in ("max_slowdown", "grasp_segment", "position_tolerance", "orientation_tolerance")
            if section.get(k) is not None
        }
        return cls(
            robot,
            context_map=context_map,
            table_height=section.get("table_height"),
            object_size=obj.get("size"),
            object_center=obj.get("center"),
            **extra,
        )

    # ------------------------------------------------------------------ the scene

    def _build_scene(self) -> Any:
        """The model with the table (a plane) and the object (a mocap box) added; only the
        arm's geoms (contype 1) and these two (conaffinity 1) collide."""
        import mujoco

        spec = self.robot.spec.copy()
        world = spec.worldbody
        base = self.robot.base_pose
        if self.table_height is not None:
            where = compose(base, np.array([0.0, 0.0, self.table_height, 1.0, 0.0, 0.0, 0.0]))
            world.add_geom(
                name="alpromp_table",
                type=mujoco.mjtGeom.mjGEOM_PLANE,
                size=[0, 0, 1],
                pos=where[:3],
                quat=where[3:],
            )
        if self.object_size is not None:
            body = world.add_body(name="alpromp_object", mocap=True)
            body.add_geom(
                name="alpromp_object",
                type=mujoco.mjtGeom.mjGEOM_BOX,
                size=self.object_size / 2,
                pos=self.object_center,
            )
        m = spec.compile()
        moving = self._moving_bodies(m)
        m.geom_contype[:] = 0
        m.geom_conaffinity[:] = 0
        for g in range(m.ngeom):
            if int(m.geom_bodyid[g]) in moving:
                m.geom_contype[g] = 1
        self.table_geom = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "alpromp_table")
        self.object_geom = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "alpromp_object")
        body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "alpromp_object")
        self._mocap = int(m.body_mocapid[body]) if body >= 0 else -1
        for g in (self.table_geom, self.object_geom):
            if g >= 0:
                m.geom_conaffinity[g] = 1
        self._scene_data = mujoco.MjData(m)
        return m

    def _moving_bodies(self, m: Any) -> set[int]:
        """The bodies the arm's joints move: the subtrees of the joints' bodies."""
        roots = {int(m.jnt_bodyid[j]) for j in self.robot.joints}
        moving = set()
        for b in range(m.nbody):
            a = b
            while a != 0 and a not in roots:
                a = int(m.body_parentid[a])
            if a != 0:
                moving.add(b)
        return moving

    def _collision(self, times: np.ndarray, q: np.ndarray, context: object) -> str | None:
        """The first contact of the arm with the table or the object along ``q`` (T, n)."""
        import mujoco

        if self.table_geom < 0 and self.object_geom < 0:
            return None
        m, d = self._scene, self._scene_data
        d.qpos[:] = self.robot.qpos0
        if self.object_geom >= 0:
            ctx = np.asarray(context, dtype=float)
            obj = np.asarray(self.context_map.object_poses(ctx[None]), dtype=float).reshape(-1, 7)[0]
            obj = compose(self.robot.base_pose, obj)
            d.mocap_pos[self._mocap], d.mocap_quat[self._mocap] = obj[:3], obj[3:]
        t0, duration = times[0], times[-1] - times[0]
        grasp_from = t0 + (1.0 - self.grasp_segment) * duration
        for k in range(len(times)):
            d.qpos[self.robot.qadr] = q[k]
            mujoco.mj_kinematics(m, d)
            mujoco.mj_collision(m, d)
            for c in d.contact[: d.ncon]:
                if c.dist > -CONTACT_DEPTH:
                    continue
                other = c.geom2 if c.geom1 in (self.table_geom, self.object_geom) else c.geom1
                env = c.geom1 if other == c.geom2 else c.geom2
                if env == self.object_geom and times[k] >= grasp_from:
                    continue
                body = m.body(int(m.geom_bodyid[other])).name
                geom = m.geom(int(other)).name
                part = f"{body} ({geom})" if geom else body
                what = "the table" if env == self.table_geom else "the object"
                return f"{part} hits {what} at t={times[k] - t0:.2f} s (waypoint {k + 1} of {len(times)})"
        return None

    # ------------------------------------------------------------------ the check

    def evaluate(self, times: object, poses: object, context: object) -> PlanReport:
        """Run every check on a plan and keep what was found (see the class docstring).

        The joint velocities of the retimed trajectory are the finite differences of
        consecutive waypoints (the last waypoint repeats the last difference).
        """
        times, poses = _validated_plan(times, poses)
        key = times.tobytes() + poses.tobytes() + np.asarray(context, dtype=float).tobytes()
        if self._last is not None and self._last[0] == key:
            return self._last[1]
        report = self._evaluate(times, poses, context)
        self._last = (key, report)
        return report

    def _evaluate(self, times: np.ndarray, poses: np.ndarray, context: object) -> PlanReport:
        robot = self.robot
        ik = robot.inverse(
            poses,
            position_tolerance=self.position_tolerance,
            orientation_tolerance=self.orientation_tolerance,
        )
        n = len(times)
        if ik.failed_at is not None:
            k = ik.failed_at
            at_limit = [
                name
                for name, qk, lo, hi in zip(robot.joint_names, ik.q[k], robot.lower, robot.upper, strict=True)
                if min(qk - lo, hi - qk) < 1e-6
            ]
            limit = f"; {', '.join(at_limit)} at the joint limit" if at_limit else ""
            reason = (
                f"IK failed at waypoint {k + 1} of {n} (position error {ik.position_error[k]:.3g} m, "
                f"orientation error {math.degrees(ik.orientation_error[k]):.3g} deg{limit})"
            )
            return PlanReport(reason, ik, math.nan, None)
        factor, j = slowdown_factor(times, ik.q, robot.velocity_limits)
        if factor > self.max_slowdown:
            reason = (
                f"joint {robot.joint_names[j]} velocity needs a {factor:.3g}x slow-down "
                f"(limit {self.max_slowdown:g}x)"
            )
            return PlanReport(reason, ik, factor, None)
        retimed = times[0] + factor * (times - times[0])
        velocities = np.diff(ik.q, axis=0) / np.diff(retimed)[:, None]
        velocities = np.vstack([velocities, velocities[-1:]])
        trajectory = JointTrajectory(retimed, ik.q, velocities, robot.joint_names, factor)
        return PlanReport(self._collision(retimed, ik.q, context), ik, factor, trajectory)

    def __call__(self, times: object, poses: object, context: object) -> str | None:
        """None when the robot can run the plan, else the reason it refuses it."""
        return self.evaluate(times, poses, context).refusal

    def joint_trajectory(self, times: object, poses: object, context: object) -> JointTrajectory:
        """The retimed joint trajectory of a plan the check passes.

        Raises
        ------
        ValueError
            If the check refuses the plan (the message is the reason).
        """
        report = self.evaluate(times, poses, context)
        if report.refusal is not None or report.trajectory is None:
            raise ValueError(f"the robot refuses the plan: {report.refusal}")
        return report.trajectory


def write_joint_csv(path: str | Path, trajectory: JointTrajectory) -> Path:
    """Write a joint trajectory as CSV: a header ``t,<joint names>`` then one row per sample
    (seconds, radians or metres). Returns ``path``."""
    path = Path(path)
    with path.open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(["t", *trajectory.joint_names])
        for t, q in zip(trajectory.times, trajectory.positions, strict=True):
            w.writerow([repr(float(t)), *(repr(float(v)) for v in q)])
    return path
