"""Your robot's own plan check (:mod:`alpromp.robot`): the bundled iiwa, a second arm written
here as URDF, the retiming, the CLI's joint-space plans and the learner's fallback."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

import alpromp.sim
from alpromp.cli.session import group
from alpromp.context import PlanarContextMap
from alpromp.learner import ActiveLearner, TaskRegion
from alpromp.poses import quat_multiply, rotation_angle, yaw_quaternion
from alpromp.robot import RobotCheck, RobotModel, slowdown_factor, write_joint_csv
from alpromp.store import Session, SessionError

IIWA = Path(alpromp.sim.__file__).parent / "assets" / "iiwa14.xml"
#: the simulated iiwa's home (its tcp at (0.45, 0, 0.25), pointing down)
HOME = [0.0, 0.385, 0.0, -1.937, 0.0, 0.819, 0.0]
DOWN = np.array([0.0, 0.0, 1.0, 0.0])  # the iiwa's tcp at HOME: pi about y
G = PlanarContextMap(object_height=-0.10)


def reach(goal, duration: float = 2.0, n: int = 30, yaw: float = 0.0, start=(0.45, 0.0, 0.25)):
    """A min-jerk reach from ``start`` to ``goal``, the tool pointing down and turning by ``yaw``."""
    t = np.linspace(0.0, duration, n)
    s = t / duration
    s = (10 * s**3 - 15 * s**4 + 6 * s**5)[:, None]
    a = np.asarray(start, dtype=float)
    pos = a + s * (np.asarray(goal, dtype=float) - a)
    quat = quat_multiply(yaw_quaternion(s[:, 0] * yaw), DOWN)
    return t, np.hstack([pos, quat])


@pytest.fixture(scope="module")
def iiwa() -> RobotModel:
    return RobotModel(IIWA, "tcp", home=HOME)


# --------------------------------------------------------------------------------------------
# (a) the bundled iiwa
# --------------------------------------------------------------------------------------------


def test_the_iiwa_passes_a_reachable_plan_and_its_joints_reproduce_it(iiwa):
    check = RobotCheck(iiwa, context_map=G, table_height=-0.20, object_size=[0.1, 0.1, 0.2])
    ctx = np.array([0.6, -0.2, 0.0])  # the object off the path
    times, poses = reach([0.6, 0.1, 0.0], yaw=0.6)
    assert check(times, poses, ctx) is None
    joints = check.joint_trajectory(times, poses, ctx)
    assert joints.joint_names == ("j1", "j2", "j3", "j4", "j5", "j6", "j7")
    assert joints.positions.shape == (len(times), 7) and joints.slowdown == 1.0
    np.testing.assert_array_equal(joints.times, times)
    back = iiwa.forward(joints.positions)
    assert np.max(np.linalg.norm(back[:, :3] - poses[:, :3], axis=1)) < 0.005
    assert np.max(rotation_angle(back[:, 3:], poses[:, 3:])) < math.radians(3)
    assert np.all(joints.positions >= iiwa.lower) and np.all(joints.positions <= iiwa.upper)


def test_the_iiwa_refuses_an_unreachable_a_too_fast_and_a_table_plan(iiwa):
    check = RobotCheck(iiwa, table_height=-0.20)
    ctx = np.zeros(3)
    far = check(*reach([1.6, 0.0, 0.2]), ctx)
    assert far is not None and far.startswith("IK failed at waypoint ") and " of 30 (position error" in far
    fast = check(*reach([0.6, 0.1, 0.0], duration=0.1), ctx)
    assert fast is not None and fast.startswith("joint j") and "slow-down (limit 3x)" in fast
    factor = float(fast.split("needs a ")[1].split("x")[0])
    assert factor > 3
    low = check(*reach([0.6, 0.1, -0.28]), ctx)  # the tool 8 cm into the table
    assert low is not None and "hits the table at t=" in low, low
    # the same plan over a table 20 cm lower passes: it was the table
    assert RobotCheck(iiwa, table_height=-0.40)(*reach([0.6, 0.1, -0.28]), ctx) is None


def test_the_object_is_hit_on_the_way_but_the_grasp_may_touch_it(iiwa):
    ctx = np.array([0.6, 0.1, 0.0])  # box 20 cm tall from the table: top at z = 0
    times, poses = reach([0.6, 0.1, 0.0])  # the fingers go into the top of the box
    strict = RobotCheck(
        iiwa, context_map=G, table_height=-0.2, object_size=[0.1, 0.1, 0.2], grasp_segment=0.0
    )
    reason = strict(times, poses, ctx)
    assert reason is not None and "hits the object at t=" in reason
    lenient = RobotCheck(
        iiwa, context_map=G, table_height=-0.2, object_size=[0.1, 0.1, 0.2], grasp_segment=0.5
    )
    assert lenient(times, poses, ctx) is None
    # the box moves with the context: elsewhere nothing is hit
    assert strict(times, poses, np.array([0.6, -0.2, 0.0])) is None


def test_bad_input_is_a_clear_value_error(tmp_path, iiwa):
    with pytest.raises(ValueError, match="no such file"):
        RobotModel(tmp_path / "nothing.urdf", "tool0")
    with pytest.raises(ValueError, match=r"no site or body named 'hand'.*sites: tcp.*bodies: .*link7"):
        RobotModel(IIWA, "hand")
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot name='x'><link name='a'>")
    with pytest.raises(ValueError, match="MuJoCo cannot load it"):
        RobotModel(bad, "a")
    with pytest.raises(ValueError, match="max_joint_velocity must be one number or 7"):
        RobotModel(IIWA, "tcp", max_joint_velocity=[1.0, 2.0])
    check = RobotCheck(iiwa)
    times, poses = reach([0.6, 0.1, 0.0], n=5)
    with pytest.raises(ValueError, match=r"poses must have a last dimension of 7"):
        check(times, poses[:, :6], np.zeros(3))
    with pytest.raises(ValueError, match="strictly increasing"):
        check(times[::-1], poses, np.zeros(3))
    with pytest.raises(ValueError, match="context_map with object_poses"):
        RobotCheck(iiwa, object_size=[0.1, 0.1, 0.1])


# --------------------------------------------------------------------------------------------
# (b) a second, differently built arm: a 6-joint URDF with its tool as a link
# --------------------------------------------------------------------------------------------

#: joint name, axis, origin (xyz) in the parent link, limits (None: continuous)
SIX = [
    ("shoulder_pan", "0 0 1", "0 0 0.12", (-2.8, 2.8)),
    ("shoulder_lift", "0 1 0", "0 0.05 0.08", (-1.9, 1.7)),
    ("elbow", "0 1 0", "0.32 0 0", (-2.5, 2.5)),
    ("wrist_roll", "1 0 0", "0.28 0 0", None),
    ("wrist_pitch", "0 1 0", "0.06 0 0", (-2.0, 2.0)),
    ("wrist_yaw", "0 0 1", "0 0 -0.05", (-3.0, 3.0)),
]


def six_joint_urdf(path: Path) -> Path:
    links = ["base_link", "upper", "lower", "fore", "wrist1", "wrist2", "flange"]
    inertial = (
        '<inertial><mass value="0.5"/><inertia ixx="1e-3" iyy="1e-3" izz="1e-3" ixy="0" ixz="0" iyz="0"/>'
        "</inertial>"
    )
    box = '<collision><geometry><box size="0.1 0.1 0.1"/></geometry></collision>'
    ball = '<collision><geometry><sphere radius="0.03"/></geometry></collision>'
    body = [f'<link name="{links[0]}">{box}</link>']
    for name in links[1:]:
        body.append(f'<link name="{name}">{inertial}{ball}</link>')
    body.append('<link name="tool0"/>')
    for (name, axis, xyz, lim), parent, child in zip(SIX, links[:-1], links[1:], strict=True):
        kind = "continuous" if lim is None else "revolute"
        limit = "" if lim is None else f'<limit lower="{lim[0]}" upper="{lim[1]}" effort="10" velocity="2"/>'
        body.append(
            f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
            f'<origin xyz="{xyz}"/><axis xyz="{axis}"/>{limit}</joint>'
        )
    body.append(
        '<joint name="tool_mount" type="fixed"><parent link="flange"/><child link="tool0"/>'
        '<origin xyz="0.02 0 -0.09" rpy="0 0.3 0"/></joint>'
    )
    path.write_text('<?xml version="1.0"?>\n<robot name="six">' + "".join(body) + "</robot>\n")
    return path


def test_a_urdf_arm_reads_its_joints_and_limits(tmp_path):
    arm = RobotModel(six_joint_urdf(tmp_path / "six.urdf"), "tool0", max_joint_velocity=[1, 1, 2, 3, 3, 3])
    assert arm.joint_names == tuple(name for name, *_ in SIX)
    lower = [-math.inf if lim is None else lim[0] for *_, lim in SIX]
    upper = [math.inf if lim is None else lim[1] for *_, lim in SIX]
    np.testing.assert_allclose(arm.lower, lower)
    np.testing.assert_allclose(arm.upper, upper)
    np.testing.assert_allclose(arm.velocity_limits, [1, 1, 2, 3, 3, 3])
    # no keyframe: home is the middle of each range (0 for the continuous joint)
    np.testing.assert_allclose(arm.home, [0.0, -0.1, 0.0, 0.0, 0.0, 0.0])
    # without max_joint_velocity: the URDF's own <limit velocity="2">, the default 1 rad/s for the
    # continuous joint, which has no <limit>
    expected = [1.0 if lim is None else 2.0 for _, _, _, lim in SIX]
    np.testing.assert_allclose(RobotModel(tmp_path / "six.urdf", "tool0").velocity_limits, expected)
    with pytest.raises(ValueError, match="bodies: .*tool0"):
        RobotModel(tmp_path / "six.urdf", "tool")


def test_urdf_arm_ik_reproduces_forward_kinematics(tmp_path):
    """FK of random joint paths -> IK of the poses -> the same poses, and at the tool link."""
    arm = RobotModel(six_joint_urdf(tmp_path / "six.urdf"), "tool0")
    rng = np.random.default_rng(3)
    lo = np.maximum(arm.lower, -np.pi) * 0.8
    hi = np.minimum(arm.upper, np.pi) * 0.8
    for _ in range(4):
        goal = rng.uniform(lo, hi)
        s = np.linspace(0.0, 1.0, 25)[:, None]
        path = arm.home + s * (goal - arm.home)
        poses = arm.forward(path)
        ik = arm.inverse(poses)
        assert ik.failed_at is None
        back = arm.forward(ik.q)
        assert np.max(np.linalg.norm(back[:, :3] - poses[:, :3], axis=1)) < 0.005
        assert np.max(rotation_angle(back[:, 3:], poses[:, 3:])) < math.radians(3)
    # a random configuration reached from home (restarts where needed): same pose
    q = rng.uniform(lo, hi)
    pose = arm.forward(q)
    ik = arm.inverse(pose[None])
    assert ik.failed_at is None
    assert np.linalg.norm(arm.forward(ik.q[0])[:3] - pose[:3]) < 0.005
    # the tool link is 9 cm below the flange: a different point than the flange's
    flange = RobotModel(tmp_path / "six.urdf", "flange").forward(q)
    assert np.linalg.norm(flange[:3] - pose[:3]) == pytest.approx(math.hypot(0.02, 0.09), abs=1e-9)


# --------------------------------------------------------------------------------------------
# (c) the retiming
# --------------------------------------------------------------------------------------------


def test_the_slowdown_is_the_brute_force_max_velocity_ratio(iiwa):
    rng = np.random.default_rng(0)
    times = np.cumsum(rng.uniform(0.01, 0.1, 20))
    q = np.cumsum(rng.normal(0, 0.05, (20, 7)), axis=0)
    limits = rng.uniform(0.3, 2.0, 7)
    brute = max(
        abs(q[k + 1, j] - q[k, j]) / (times[k + 1] - times[k]) / limits[j]
        for k in range(19)
        for j in range(7)
    )
    factor, joint = slowdown_factor(times, q, limits)
    assert factor == pytest.approx(max(1.0, brute), rel=1e-12)
    assert joint == int(
        np.argmax(np.max(np.abs(np.diff(q, axis=0)) / np.diff(times)[:, None], axis=0) / limits)
    )
    assert slowdown_factor(times, q, limits * brute * 2)[0] == 1.0  # slow enough: unchanged
    # the check: a plan a bit too fast is stretched by exactly that factor, and then it fits
    check = RobotCheck(iiwa, max_slowdown=3.0)
    times, poses = reach([0.6, 0.1, 0.0], duration=0.9)
    report = check.evaluate(times, poses, np.zeros(3))
    assert report.refusal is None and 1.0 < report.slowdown <= 3.0
    assert report.slowdown == pytest.approx(slowdown_factor(times, report.ik.q, iiwa.velocity_limits)[0])
    traj = report.trajectory
    np.testing.assert_allclose(traj.times, report.slowdown * times)
    ratio = np.abs(np.diff(traj.positions, axis=0)) / np.diff(traj.times)[:, None] / iiwa.velocity_limits
    assert ratio.max() == pytest.approx(1.0, rel=1e-9)
    # the same plan with a 1.2x limit on the slow-down is refused, naming the factor
    reason = RobotCheck(iiwa, max_slowdown=1.0 + (report.slowdown - 1) / 2)(times, poses, np.zeros(3))
    assert reason is not None and f"needs a {report.slowdown:.3g}x slow-down" in reason


# --------------------------------------------------------------------------------------------
# (d) the CLI: session plan --robot, in joint space
# --------------------------------------------------------------------------------------------


def demo_for(ctx, duration: float = 2.0, n: int = 25, start=(0.45, 0.0, 0.25)):
    """A top-down reach to 12 cm above the object of ``ctx`` (object_height -0.10), wrist
    turned to its yaw."""
    x, y, yaw = ctx
    return reach([x, y, 0.02], duration=duration, n=n, yaw=yaw, start=start)


CONFIG = {
    "region": {"x": [0.45, 0.7], "y": [-0.2, 0.2], "yaw": [-1.0, 1.0]},
    "object_height": -0.10,
    "seed": 0,
    "hyper": {"grid_step": 0.1, "n_yaw": 4, "grasp_params": {"max_components": 2}},
}
CONTEXTS = [np.array([0.5, -0.1, -0.3]), np.array([0.65, 0.1, 0.4]), np.array([0.55, 0.15, 0.1])]


def small_session(path: Path, **config) -> Path:
    with Session.create(path, {**CONFIG, **config}) as s:
        for c in CONTEXTS:
            times, poses = demo_for(c)
            s.add(times=times, poses=poses, context=c)
    return path


def test_session_plan_with_the_robot_writes_joint_csv_and_bag(tmp_path):
    sess = small_session(tmp_path / "sess")
    runner = CliRunner()
    base = ["plan", str(sess), "--context", "0.6,0.0,0.2", "--robot", str(IIWA), "--end-effector", "tcp"]
    res = runner.invoke(group, [*base, "--space", "joint", "--out", str(tmp_path / "q.csv")])
    assert res.exit_code == 0, res.output
    assert "the robot's check passed" in res.output and "joint trajectory: 7 joints" in res.output
    with (tmp_path / "q.csv").open() as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == ["t", "j1", "j2", "j3", "j4", "j5", "j6", "j7"]
    table = np.array(rows[1:], dtype=float)
    assert len(table) > 10 and np.all(np.diff(table[:, 0]) > 0)
    pytest.importorskip("rosbags")
    res = runner.invoke(group, [*base, "--space", "joint", "--out", str(tmp_path / "q.bag"), "--json"])
    assert res.exit_code == 0, res.output
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    with Reader(tmp_path / "q.bag") as reader:
        (conn,) = reader.connections
        assert conn.msgtype == "trajectory_msgs/msg/JointTrajectory" and conn.topic == "/alpromp/joint_plan"
        (msg,) = [store.deserialize_cdr(raw, conn.msgtype) for _, _, raw in reader.messages()]
    assert list(msg.joint_names) == rows[0][1:]
    points = np.array([p.positions for p in msg.points])
    stamps = np.array([p.time_from_start.sec + 1e-9 * p.time_from_start.nanosec for p in msg.points])
    np.testing.assert_allclose(points, table[:, 1:], atol=1e-12)
    np.testing.assert_allclose(stamps, table[:, 0] - table[0, 0], atol=1e-9)
    assert len(msg.points[0].velocities) == 7
    # the pose output stays as it was, and --space joint without a robot is a usage error
    res = runner.invoke(group, ["plan", str(sess), "--context", "0.6,0.0,0.2", "--space", "joint"])
    assert res.exit_code == 2 and "--space joint needs a robot" in res.output
    res = runner.invoke(group, ["plan", str(sess), "--context", "0.6,0.0,0.2", "--robot", str(IIWA)])
    assert res.exit_code == 2 and "--end-effector" in res.output


def test_a_session_configured_with_a_robot_checks_its_plans(tmp_path):
    """The robot: section (model relative to the configuration file's folder) checks every
    plan; one it refuses writes nothing and names the reason."""
    import yaml

    from alpromp.store import load_config

    (tmp_path / "cfg").mkdir()
    (tmp_path / "cfg" / "arm.xml").write_bytes(IIWA.read_bytes())
    robot = {"model": "arm.xml", "end_effector": "tcp", "home": HOME, "table_height": -0.2}
    (tmp_path / "cfg" / "task.yaml").write_text(yaml.safe_dump({**CONFIG, "robot": robot}))
    cfg = load_config(tmp_path / "cfg" / "task.yaml")
    assert cfg["robot"]["model"] == str((tmp_path / "cfg" / "arm.xml").resolve())
    sess = small_session(tmp_path / "sess", robot=cfg["robot"])
    res = CliRunner().invoke(group, ["plan", str(sess), "--context", "0.6,0.0,0.2"])
    assert res.exit_code == 0 and "the robot's check passed the plan" in res.output, res.output
    # a table above the whole motion: every plan refused, no file
    high = small_session(tmp_path / "high", robot={**cfg["robot"], "table_height": 0.6})
    out = tmp_path / "p.csv"
    res = CliRunner().invoke(group, ["plan", str(high), "--context", "0.6,0.0,0.2", "--out", str(out)])
    assert (
        res.exit_code == 1
        and "refused every plan tried: 1. " in res.output
        and "hits the table" in res.output
    )
    assert not out.exists()
    with Session.open(sess, read_only=True) as s:
        p = s.plan([0.6, 0.0, 0.2], check=lambda t, q, c: "no")
    assert p.passed is False and len(p.refusals) >= 1 and set(p.refusals) == {"no"}


@pytest.mark.parametrize(
    ("robot", "message"),
    [
        ({"end_effector": "tcp"}, "robot.model is required"),
        ({"model": "nowhere.xml", "end_effector": "tcp"}, "no such file"),
        ({"model": str(IIWA), "end_effector": "tcp", "max_slowdon": 2}, "did you mean 'max_slowdown'"),
        (
            {"model": str(IIWA), "end_effector": "tcp", "max_slowdown": 0.5},
            "max_slowdown must be a number >= 1",
        ),
        ({"model": str(IIWA), "end_effector": "tcp", "object": {"size": [0.1, 0.1]}}, "robot.object must be"),
        ({"model": str(IIWA), "end_effector": "tcp", "max_joint_velocity": [1, -1]}, "must be a number > 0"),
    ],
)
def test_a_bad_robot_section_is_a_config_error(tmp_path, robot, message):
    with pytest.raises(SessionError, match=message):
        Session.create(tmp_path / "s", {**CONFIG, "robot": robot})


# --------------------------------------------------------------------------------------------
# (e) the learner falls back to the next ProMP when the robot refuses the first
# --------------------------------------------------------------------------------------------


def test_the_learner_falls_back_when_the_robot_refuses_the_best_plan(iiwa):
    al = ActiveLearner(
        TaskRegion(x=(0.45, 0.7), y=(-0.2, 0.2), yaw=(-1.0, 1.0)),
        seed=0,
        object_height=-0.10,
        grid_step=0.1,
        n_yaw=4,
        grasp_params={"max_components": 2},
    )
    # ProMP 0 from two demonstrations; ProMP 1 from one of CONTEXTS[0], from elsewhere and 8x as fast
    start = (0.55, 0.0, 0.4)
    assert [al.add_demonstration(*demo_for(c, start=start), c).is_new for c in CONTEXTS[1:]] == [True, False]
    fast = demo_for(CONTEXTS[0], duration=0.25, start=(0.55, 0.3, 0.4))
    assert al.add_demonstration(*fast, CONTEXTS[0]).is_new
    check = RobotCheck(iiwa, context_map=al.context_map, table_height=-0.2)
    ctx = CONTEXTS[0]
    best = al.plan(ctx, rate_hz=20)
    assert best.promp_index == 1 and "slow-down (limit 3x)" in check(best.times, best.poses, ctx)
    chosen = al.plan(ctx, rate_hz=20, check=check)
    assert chosen.passed and chosen.promp_index == 0
    assert len(chosen.refusals) >= 1 and "slow-down (limit 3x)" in chosen.refusals[0]
    assert check(chosen.times, chosen.poses, ctx) is None


def test_write_joint_csv_round_trip(tmp_path, iiwa):
    check = RobotCheck(iiwa)
    traj = check.joint_trajectory(*reach([0.6, 0.1, 0.0], n=6), np.zeros(3))
    path = write_joint_csv(tmp_path / "j.csv", traj)
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    np.testing.assert_array_equal(data[:, 0], traj.times)
    np.testing.assert_array_equal(data[:, 1:], traj.positions)
    with pytest.raises(ValueError, match="the robot refuses the plan: IK failed"):
        check.joint_trajectory(*reach([1.6, 0.0, 0.2], n=6), np.zeros(3))


def test_the_page_plans_with_the_sessions_robot(tmp_path):
    """A session with a robot: section: the page's plan is checked as `session plan` checks it."""
    pytest.importorskip("starlette")
    from starlette.testclient import TestClient

    from alpromp import serve

    robot = {"model": str(IIWA), "end_effector": "tcp", "home": HOME, "table_height": -0.2}
    form, action = {"x": "0.6", "y": "0", "yaw_deg": "11.459"}, {"X-Alpromp-Request": "1"}
    for name, table, ok in (("low", -0.2, True), ("high", 0.6, False)):
        sess = small_session(tmp_path / name, robot={**robot, "table_height": table})
        with TestClient(serve.create_app(sess), base_url="http://127.0.0.1:8000") as client:
            res = client.post("/api/plan", data=form, headers=action)
        cli = CliRunner().invoke(group, ["plan", str(sess), "--context", "0.6,0,0.2"])
        if ok:
            assert res.status_code == 200, res.text
            assert res.json()["robot_check"] == "the robot's check passed the plan"
            assert "the robot's check passed the plan" in res.json()["message"] and cli.exit_code == 0
        else:
            assert res.status_code == 400 and "refused every plan tried" in res.json()["error"]
            assert "hits the table" in res.json()["error"] and cli.exit_code == 1


def _tetrahedron_stl(path: Path) -> Path:
    """A binary STL of a 10 cm tetrahedron."""
    import struct

    v = np.array([[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0], [0, 0, 0.1]], dtype=float)
    faces = [(0, 2, 1), (0, 1, 3), (0, 3, 2), (1, 2, 3)]
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "wb") as f:
        f.write(b"\0" * 80 + struct.pack("<I", len(faces)))
        for a, b, c in faces:
            f.write(struct.pack("<12fH", 0, 0, 0, *v[a], *v[b], *v[c], 0))
    return path


PACKAGE_URDF = """<robot name="arm">
  <link name="base_link"><collision><geometry><mesh filename="package://my_arm/meshes/base.stl"/></geometry>
  </collision></link>
  <link name="tool0"><inertial><mass value="0.5"/>
    <inertia ixx="0.001" iyy="0.001" izz="0.001" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="base_link"/><child link="tool0"/><origin xyz="0 0 0.2"/>
    <axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="10" velocity="2"/></joint>
</robot>
"""


def test_a_ros_urdfs_package_meshes_are_found_without_ros(tmp_path, monkeypatch):
    """``package://PKG/meshes/x.stl`` resolves in a ROS workspace's layout (the package folder
    beside the URDF's, or on ROS_PACKAGE_PATH); where it is nowhere, the error says what to do."""
    urdf = tmp_path / "my_arm" / "urdf" / "arm.urdf"
    urdf.parent.mkdir(parents=True)
    urdf.write_text(PACKAGE_URDF)
    monkeypatch.delenv("ROS_PACKAGE_PATH", raising=False)
    with pytest.raises(ValueError, match="package:// mesh was not found.*ROS_PACKAGE_PATH"):
        RobotModel(urdf, "tool0")
    _tetrahedron_stl(tmp_path / "my_arm" / "meshes" / "base.stl")  # the package's own layout
    assert list(RobotModel(urdf, "tool0").joint_names) == ["j1"]
    elsewhere = tmp_path / "ws" / "src"
    _tetrahedron_stl(elsewhere / "my_arm" / "meshes" / "base.stl")
    (tmp_path / "my_arm" / "meshes" / "base.stl").unlink()
    monkeypatch.setenv("ROS_PACKAGE_PATH", str(elsewhere))
    assert list(RobotModel(urdf, "tool0").joint_names) == ["j1"]
