"""The simulated grasping world: KUKA iiwa14 + parallel-jaw gripper, table, and a task's object.

Frames follow ``docs/architecture.md``: the MuJoCo world frame *is* the robot base frame
``0`` (z up). The robot stands on a 0.20 m pedestal, so the table top lies at
``z = TABLE_HEIGHT = -0.20``. The drill's body frame has its origin at the centre of the
handle; resting upright on the table it sits at ``z = OBJECT_HEIGHT = -0.10`` and the context
``(x, y, yaw)`` places it at ``(x, y, OBJECT_HEIGHT)`` rotated by ``yaw`` about z: the context map
:data:`CONTEXT_MAP`. The drill's head (with the chuck) points along the object frame's +x axis.

A world of another context type (:mod:`alpromp.context_types`) maps its contexts with that type's
map g; a world with a shelf (the ``shelves`` task's ``planar-height`` contexts ``(x, y, z, yaw)``)
stands the object on a box whose top lies ``z`` above the table (:meth:`World.reset`).
"""

from __future__ import annotations

import functools
from collections.abc import Mapping
from importlib import resources

import mujoco
import numpy as np

from alpromp.context import PlanarContextMap
from alpromp.context_types import get_context_type

__all__ = [
    "ARM_JOINTS",
    "CONTEXT_MAP",
    "GRIPPER_OPEN",
    "GRIP_FORCE",
    "HOME_Q",
    "OBJECT_HEIGHT",
    "OBSTACLE_CENTER",
    "OBSTACLE_HALF_SIZE",
    "SHELF_HALF_SIZE",
    "START_POSE",
    "TABLE_HEIGHT",
    "TASK_REGION",
    "World",
    "load_model",
    "object_pose_from_context",
    "pose_error_offset",
]


def _frozen(a: list[float]) -> np.ndarray:
    arr = np.array(a, dtype=float)
    arr.flags.writeable = False
    return arr


#: z (base frame) of the table top.
TABLE_HEIGHT: float = -0.20
#: z (base frame) of the object-frame origin (centre of the drill's handle) when resting.
OBJECT_HEIGHT: float = -0.10
#: The map g of the simulator's object frames (Eq. (15)): origin at OBJECT_HEIGHT.
CONTEXT_MAP = PlanarContextMap(object_height=OBJECT_HEIGHT)
#: Task region of planar object contexts: (low, high) bounds for x, y (m) and yaw (rad).
TASK_REGION: dict[str, tuple[float, float]] = {
    "x": (0.40, 0.80),
    "y": (-0.225, 0.225),
    "yaw": (-float(np.pi), float(np.pi)),
}
#: Fixed start pose of the tool-centre point (x, y, z, qw, qx, qy, qz): 0.45 m above the table,
#: gripper pointing down, fingers closing along the base y axis.
START_POSE: np.ndarray = _frozen([0.45, 0.0, 0.25, 0.0, 0.0, 1.0, 0.0])
#: Arm configuration (rad) whose tcp pose is START_POSE (solved by IK, elbow up).
HOME_Q: np.ndarray = _frozen([0.0, 0.38528, 0.0, -1.93742, 0.0, 0.8189, 0.0])
#: Per-finger opening (m) of the canonical open preshape (jaw gap = 2 * GRIPPER_OPEN).
GRIPPER_OPEN: float = 0.045
#: Grip force (N) of the jaw: the force limit of its actuator (``iiwa14.xml``), with which each
#: jaw presses on a grasped object; 70 N, the Franka Hand's continuous grasping force.
GRIP_FORCE: float = 70.0
#: Box obstacle of the feasible/infeasible scenario: centre of the task region, on the table.
OBSTACLE_HALF_SIZE: np.ndarray = _frozen([0.06, 0.06, 0.10])
OBSTACLE_CENTER: np.ndarray = _frozen(
    [
        0.5 * sum(TASK_REGION["x"]),
        0.5 * sum(TASK_REGION["y"]),
        TABLE_HEIGHT + 0.10,
    ]
)

#: Half extents (m) of the shelf box (``assets/shelf.xml``): 20 x 20 cm, axis-aligned with the
#: base frame (its front faces the robot), deep enough to reach below the table top for a top up
#: to 0.30 m above it.
SHELF_HALF_SIZE: np.ndarray = _frozen([0.10, 0.10, 0.16])

ARM_JOINTS = ("j1", "j2", "j3", "j4", "j5", "j6", "j7")
_SCENE = "iiwa14.xml"
_OBJECT_MARKER = "<!--OBJECT-->"


@functools.lru_cache(maxsize=8)
def _scene_xml(object_asset: str, shelf: bool = False) -> str:
    assets = resources.files("alpromp.sim").joinpath("assets")
    scene = assets.joinpath(_SCENE).read_text()
    body = assets.joinpath("objects").joinpath(f"{object_asset}.xml").read_text()
    if shelf:
        body = assets.joinpath("shelf.xml").read_text() + body
    return scene.replace(_OBJECT_MARKER, body)


def load_model(object_asset: str = "drill", shelf: bool = False) -> mujoco.MjModel:
    """A fresh copy of the shipped MJCF scene (``alpromp/sim/assets/iiwa14.xml``) with the object
    ``assets/objects/<object_asset>.xml`` (one body named ``object`` with a free joint ``object``)
    and, with ``shelf``, the shelf box (``assets/shelf.xml``, a geom named ``shelf``)."""
    return mujoco.MjModel.from_xml_string(_scene_xml(object_asset, shelf))


def pose_error_offset(rng: np.random.Generator, pose_error: tuple[float, float], dim: int = 3) -> np.ndarray:
    """A draw ``(dx, dy, dyaw)`` of the error between a perceived and the true object pose: normal,
    standard deviations ``pose_error = (sd_xy, sd_yaw)`` (m per axis, rad); zeros, drawing nothing,
    when both are 0.

    ``dim=4``: the error ``(dx, dy, 0, dyaw)`` of a ``planar-height`` context ``(x, y, z, yaw)``,
    the same draw with no error in z: the object stands on a shelf whose height the robot knows.
    """
    sd_xy, sd_yaw = pose_error
    if dim not in (3, 4):
        raise ValueError(f"pose errors are drawn for contexts of 3 or 4 dimensions, not {dim}")
    if sd_xy > 0.0 or sd_yaw > 0.0:
        offset = rng.normal(0.0, 1.0, 3) * np.array([sd_xy, sd_xy, sd_yaw])
    else:
        offset = np.zeros(3)
    return offset if dim == 3 else np.insert(offset, 2, 0.0)


def object_pose_from_context(context: np.ndarray) -> np.ndarray:
    """Object-frame pose ``(7,)`` (scalar-first quaternion) of a context ``(x, y, yaw)``:
    :meth:`CONTEXT_MAP.object_poses <alpromp.context.PlanarContextMap.object_poses>`."""
    return CONTEXT_MAP.object_poses(np.asarray(context, dtype=float).reshape(1, 3))[0]


class World:
    """One independent simulation instance (own model, data and random generator).

    Parameters
    ----------
    seed : int
        Seed of the instance's generator (the object's pose error).
    obstacle : bool
        Put the box obstacle of the feasible/infeasible scenario in the task region centre.
    object_asset : str
        The object (``alpromp/sim/assets/objects/<object_asset>.xml``); a task's
        (:mod:`alpromp.sim.tasks`) ``Task.world`` passes its own.
    object_height : float
        z of the object frame's origin when the object rests on the table (the map g of its
        contexts, :attr:`context_map`).
    context_type : str
        The contexts' type (:mod:`alpromp.context_types`): ``"planar"`` ``(x, y, yaw)`` or
        ``"planar-height"`` ``(x, y, z, yaw)`` (the pose error of :func:`pose_error_offset`).
    shelf : bool
        Stand the object on the shelf box (:data:`SHELF_HALF_SIZE`), its top at the
        ``planar-height`` context's ``z`` above the table (:meth:`reset`): True exactly for
        ``planar-height`` contexts.

    Attributes
    ----------
    model, data : mujoco.MjModel, mujoco.MjData
        The physics model and state.
    rng : numpy.random.Generator
        Generator of the object's pose error (:meth:`reset`).
    ik_cache : dict
        The executor's kinematic plans (IK, timing, collision preview) of recent plans at the
        perceived object pose: :func:`alpromp.sim.executor.check_plan` and
        :func:`~alpromp.sim.executor.execute` of one plan compute them once.
    """

    def __init__(
        self,
        seed: int = 0,
        *,
        obstacle: bool = False,
        object_asset: str = "drill",
        object_height: float = OBJECT_HEIGHT,
        context_type: str = "planar",
        shelf: bool = False,
    ) -> None:
        self.context_type = get_context_type(context_type)
        if (self.context_type.name, bool(shelf)) not in (("planar", False), ("planar-height", True)):
            raise ValueError(
                f"a world takes planar contexts on the table or planar-height contexts on the shelf, "
                f"not {context_type!r} with shelf={shelf!r}"
            )
        self.model = load_model(object_asset, shelf)
        self.object_asset = object_asset
        self.context_map = self.context_type.context_map(object_height)
        self.data = mujoco.MjData(self.model)
        self.rng = np.random.default_rng(seed)
        self.obstacle = bool(obstacle)
        m = self.model
        self.tcp_id = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "tcp")
        self.arm_qadr = np.array([m.jnt_qposadr[m.joint(j).id] for j in ARM_JOINTS])
        self.arm_dadr = np.array([m.jnt_dofadr[m.joint(j).id] for j in ARM_JOINTS])
        self.finger_qadr = np.array([m.jnt_qposadr[m.joint(j).id] for j in ("finger_l", "finger_r")])
        self.obj_qadr = int(m.jnt_qposadr[m.joint("object").id])
        self.obj_dadr = int(m.jnt_dofadr[m.joint("object").id])
        self.obj_body = m.body("object").id
        self.kp = m.actuator_gainprm[:7, 0].copy()
        self.kv = -m.actuator_biasprm[:7, 2].copy()
        self.q_lower = m.jnt_range[[m.joint(j).id for j in ARM_JOINTS], 0].copy()
        self.q_upper = m.jnt_range[[m.joint(j).id for j in ARM_JOINTS], 1].copy()
        gid = {name: m.geom(name).id for name in ("table", "obstacle", "pad_l", "pad_r")}
        self.table_geom = gid["table"]
        self.obstacle_geom = gid["obstacle"]
        self.pad_geoms = (gid["pad_l"], gid["pad_r"])
        self.shelf_geom = m.geom("shelf").id if shelf else None
        #: The geoms the object rests on (the table, and the shelf), and the scene's geoms that the
        #: robot must not hit (those and the obstacle).
        self.support_geoms = tuple(g for g in (self.table_geom, self.shelf_geom) if g is not None)
        self.env_geoms = (*self.support_geoms, self.obstacle_geom)
        self.is_support_geom = np.isin(np.arange(m.ngeom), self.support_geoms)
        self.finger_geoms = tuple(m.geom_bodyid == m.body(f).id for f in ("finger_l", "finger_r"))
        self.ik_cache: dict[tuple, object] = {}
        self.object_geoms = np.flatnonzero(m.geom_bodyid == self.obj_body)
        robot_bodies = {m.body(b).id for b in ("link0", "link1", "link2", "link3", "link4")}
        robot_bodies |= {m.body(b).id for b in ("link5", "link6", "link7", "gripper")}
        robot_bodies |= {m.body(b).id for b in ("finger_l", "finger_r")}
        self.is_robot_geom = np.isin(m.geom_bodyid, sorted(robot_bodies))
        self.is_object_geom = np.zeros(m.ngeom, dtype=bool)
        self.is_object_geom[self.object_geoms] = True
        if self.obstacle:
            m.geom_pos[self.obstacle_geom] = OBSTACLE_CENTER
            m.geom_size[self.obstacle_geom] = OBSTACLE_HALF_SIZE
        else:
            m.geom_contype[self.obstacle_geom] = 0
            m.geom_conaffinity[self.obstacle_geom] = 0
            m.geom_rgba[self.obstacle_geom, 3] = 0.0

    def show_region(self, region: Mapping[str, tuple[float, float]]) -> None:
        """Draw the task-region marker (a visual-only box on the table, geom group 2) over
        ``region``'s ``x`` and ``y`` bounds (m); the scene's own marker is the drill's region."""
        gid = self.model.geom("region").id
        (x0, x1), (y0, y1) = region["x"], region["y"]
        self.model.geom_pos[gid, :2] = ((x0 + x1) / 2.0, (y0 + y1) / 2.0)
        self.model.geom_size[gid, :2] = ((x1 - x0) / 2.0, (y1 - y0) / 2.0)

    # ------------------------------------------------------------------ state
    def reset(
        self,
        context: np.ndarray,
        q_arm: np.ndarray | None = None,
        opening: float = GRIPPER_OPEN,
        pose_error: tuple[float, float] = (0.0, 0.0),
    ) -> np.ndarray:
        """Place the object near ``context`` and the arm at ``q_arm`` (default HOME_Q), at rest.

        Parameters
        ----------
        context : array_like, shape (3,) or (4,)
            ``(x, y, yaw)`` of the object frame as perceived (``(x, y, z, yaw)`` for
            ``planar-height`` contexts; a shelf, if any, is placed under the true object).
        q_arm : array_like, shape (7,), optional
            Arm joint positions.
        opening : float
            Per-finger opening (m).
        pose_error : (float, float)
            Standard deviations of the error of the perceived pose: planar offset (m, per
            axis) and yaw (rad), drawn from the world's generator. The object truly lies at
            ``context`` plus the error (none in z, :func:`pose_error_offset`).

        Returns
        -------
        ndarray, shape (3,) or (4,)
            The object's true context.
        """
        offset = pose_error_offset(self.rng, pose_error, self.context_type.dim)
        ctx = np.asarray(context, dtype=float) + offset
        mujoco.mj_resetData(self.model, self.data)
        d = self.data
        d.qpos[self.arm_qadr] = HOME_Q if q_arm is None else q_arm
        d.qpos[self.finger_qadr] = opening
        d.qpos[self.obj_qadr : self.obj_qadr + 7] = self.context_map.object_poses(ctx.reshape(1, -1))[0]
        if self.shelf_geom is not None:
            self.place_shelf(ctx)
        self.command_arm(d.qpos[self.arm_qadr])
        self.command_gripper(opening)
        mujoco.mj_forward(self.model, d)
        return ctx

    def place_shelf(self, context: np.ndarray) -> None:
        """Move the shelf under the object of the ``planar-height`` context ``(x, y, z, yaw)``: its
        top ``z`` above the table, centred on ``(x, y)``. Set in the model too, so that a fresh
        ``MjData`` (the executor's collision preview) has it there."""
        x, y, z = (float(v) for v in context[:3])
        body = self.model.geom_bodyid[self.shelf_geom]
        self.model.body_pos[body] = (x, y, TABLE_HEIGHT + z - SHELF_HALF_SIZE[2])
        self.data.mocap_pos[self.model.body_mocapid[body]] = self.model.body_pos[body]

    def command_arm(self, q_des: np.ndarray, qd_des: np.ndarray | None = None) -> None:
        """Set the PD set-point (desired joint positions and optional velocities)."""
        if qd_des is None:
            self.data.ctrl[:7] = q_des
        else:
            self.data.ctrl[:7] = q_des + (self.kv / self.kp) * qd_des

    def command_gripper(self, opening: float) -> None:
        """Set the jaw's position target: the per-finger opening (m). The jaws close
        symmetrically, with at most :data:`GRIP_FORCE` on the object."""
        self.data.ctrl[7] = 2.0 * opening

    def step(self, n: int = 1) -> None:
        """Advance the physics by ``n`` time steps."""
        mujoco.mj_step(self.model, self.data, nstep=int(n))

    # ---------------------------------------------------------------- readout
    @property
    def dt(self) -> float:
        """Physics time step (s)."""
        return float(self.model.opt.timestep)

    def arm_q(self) -> np.ndarray:
        """Arm joint positions (7,)."""
        return self.data.qpos[self.arm_qadr].copy()

    def finger_q(self) -> np.ndarray:
        """Finger openings (2,)."""
        return self.data.qpos[self.finger_qadr].copy()

    def tcp_pose(self) -> np.ndarray:
        """Tool-centre-point pose ``(7,)`` in the base frame (scalar-first quaternion)."""
        quat = np.empty(4)
        mujoco.mju_mat2Quat(quat, self.data.site_xmat[self.tcp_id])
        return np.concatenate([self.data.site_xpos[self.tcp_id], quat])

    def object_com(self) -> np.ndarray:
        """The object's centre of mass (3,) in the base frame."""
        return self.data.subtree_com[self.obj_body].copy()

    def object_tilt(self) -> float:
        """Angle (rad) between the object's z axis and the vertical."""
        return float(np.arccos(np.clip(self.data.xmat[self.obj_body][8], -1.0, 1.0)))

    def object_in_hand(self) -> np.ndarray:
        """The object's rotation (3, 3) in the tcp frame."""
        return self.data.site_xmat[self.tcp_id].reshape(3, 3).T @ self.data.xmat[self.obj_body].reshape(3, 3)

    def object_pose(self) -> np.ndarray:
        """Object-frame pose ``(7,)`` in the base frame."""
        return self.data.qpos[self.obj_qadr : self.obj_qadr + 7].copy()

    def contact_summary(self) -> dict[str, bool]:
        """Which contacts are active: each finger (pad or link) with the object, the object with
        what it rests on (``object_table``: the table, or the shelf)."""
        d = self.data
        n = d.ncon
        g1 = d.contact.geom1[:n]
        g2 = d.contact.geom2[:n]
        fl, fr = self.finger_geoms
        dr1 = self.is_object_geom[g1]
        dr2 = self.is_object_geom[g2]
        left = np.any((fl[g1] & dr2) | (fl[g2] & dr1))
        right = np.any((fr[g1] & dr2) | (fr[g2] & dr1))
        support = self.is_support_geom
        table = np.any((support[g1] & dr2) | (support[g2] & dr1))
        return {"left": bool(left), "right": bool(right), "object_table": bool(table)}
