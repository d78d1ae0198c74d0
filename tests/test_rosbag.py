"""ROS bags: reading demonstrations (PoseStamped, tf chains), cutting, errors, plans out as bags.

Input bags are written here with rosbags' own writers (ROS 1 ``.bag``, ROS 2 SQLite and MCAP),
independently of :mod:`alpromp.rosbag`, from a synthetic smooth demonstration.
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

pytest.importorskip("rosbags")

from rosbags.typesys import Stores, get_types_from_msg, get_typestore  # noqa: E402

from alpromp import formats as F  # noqa: E402
from alpromp import rosbag as R  # noqa: E402
from alpromp.cli.session import group  # noqa: E402
from alpromp.formats import DemoFormatError  # noqa: E402
from alpromp.poses import compose, invert, quat_multiply, wxyz_to_xyzw, yaw_quaternion  # noqa: E402
from alpromp.store import Session  # noqa: E402
from test_store import CONFIG, FakeLearner, synthetic_demo  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
KINDS = ["ros1", "sqlite3", "mcap"]
T0_NS = 1_700_000_000_123_456_789  # header stamp of the first sample
CONTEXT = np.array([0.6, 0.1, 0.7])
TIMES, POSES = synthetic_demo(CONTEXT, n=25)


def stamps_of(times: np.ndarray, t0: int = T0_NS) -> list[int]:
    return [t0 + round(t * 1e9) for t in times]


class BagWriter:
    """A test bag of one kind, written with rosbags' writers (not with alpromp.rosbag)."""

    def __init__(self, path: Path, kind: str) -> None:
        self.ros1 = kind == "ros1"
        if self.ros1:
            from rosbags.rosbag1 import Writer

            self.store = get_typestore(Stores.ROS1_NOETIC)  # has no tf2_msgs: register it
            self.store.register(
                get_types_from_msg("geometry_msgs/TransformStamped[] transforms", R.TF_MESSAGE)
            )
            self.writer = Writer(path)
            self.serialize = self.store.serialize_ros1
        else:
            from rosbags.rosbag2 import StoragePlugin, Writer

            plugin = StoragePlugin.MCAP if kind == "mcap" else StoragePlugin.SQLITE3
            self.store = get_typestore(Stores.ROS2_HUMBLE)
            self.writer = Writer(path, version=9, storage_plugin=plugin)
            self.serialize = self.store.serialize_cdr
        self.T = self.store.types
        self.conns: dict[str, object] = {}

    def __enter__(self) -> BagWriter:
        self.writer.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.writer.close()

    def connection(self, topic: str, msgtype: str) -> object:
        if topic not in self.conns:
            self.conns[topic] = self.writer.add_connection(topic, msgtype, typestore=self.store)
        return self.conns[topic]

    def write(self, topic: str, msg: object, record_ns: int) -> None:
        conn = self.connection(topic, msg.__msgtype__)
        self.writer.write(conn, record_ns, self.serialize(msg, msg.__msgtype__))

    def header(self, ns: int, frame: str) -> object:
        stamp = self.T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)
        extra = {"seq": 0} if self.ros1 else {}
        return self.T["std_msgs/msg/Header"](stamp=stamp, frame_id=frame, **extra)

    def pose_stamped(self, ns: int, frame: str, pose: np.ndarray) -> object:
        x, y, z, w = wxyz_to_xyzw(pose[3:])
        return self.T[R.POSE_STAMPED](
            header=self.header(ns, frame),
            pose=self.T["geometry_msgs/msg/Pose"](
                position=self.T["geometry_msgs/msg/Point"](x=pose[0], y=pose[1], z=pose[2]),
                orientation=self.T["geometry_msgs/msg/Quaternion"](x=x, y=y, z=z, w=w),
            ),
        )

    def tf(self, transforms: list[tuple[int, str, str, np.ndarray]]) -> object:
        out = []
        for ns, parent, child, pose in transforms:
            x, y, z, w = wxyz_to_xyzw(pose[3:])
            tr = self.T["geometry_msgs/msg/Transform"](
                translation=self.T["geometry_msgs/msg/Vector3"](x=pose[0], y=pose[1], z=pose[2]),
                rotation=self.T["geometry_msgs/msg/Quaternion"](x=x, y=y, z=z, w=w),
            )
            out.append(
                self.T["geometry_msgs/msg/TransformStamped"](
                    header=self.header(ns, parent), child_frame_id=child, transform=tr
                )
            )
        return self.T[R.TF_MESSAGE](transforms=out)

    def chatter(self, text: str) -> object:
        return self.T["std_msgs/msg/String"](data=text)


def bag_path(tmp_path: Path, kind: str, name: str = "demo") -> Path:
    return tmp_path / (f"{name}.bag" if kind == "ros1" else name)


def write_pose_bag(path: Path, kind: str, *, times=TIMES, poses=POSES, lead_s: float = 0.0) -> Path:
    """PoseStamped on /tool_pose (record time = stamp) plus a String on /chatter ``lead_s`` earlier."""
    with BagWriter(path, kind) as w:
        w.write("/chatter", w.chatter("recording starts"), T0_NS - round(lead_s * 1e9))
        for ns, pose in zip(stamps_of(times), poses, strict=True):
            w.write("/tool_pose", w.pose_stamped(ns, "base", pose), ns)
    return path


# The tf scene: world -> base (static), base -> link1 (moving: yaw about z), link1 -> tool0
# (moving, chosen so that base -> tool0 is the demonstration), base -> camera (static, unrelated).
WORLD_BASE = np.array([1.0, -0.5, 0.2, *yaw_quaternion(np.array(0.3))])
BASE_CAMERA = np.array([0.0, 0.4, 1.0, 0.0, 1.0, 0.0, 0.0])


def base_link1(times: np.ndarray, rate: float = 0.4) -> np.ndarray:
    yaw = rate * np.asarray(times)  # linear in time, so slerp/lerp between samples are exact
    pos = np.stack([0.01 * np.asarray(times), np.zeros_like(yaw), np.full_like(yaw, 0.3)], axis=1)
    return np.concatenate([pos, yaw_quaternion(yaw)], axis=1)


def write_tf_bag(path: Path, kind: str, *, more_static=(), more_tf=()) -> Path:
    """The tf scene; ``more_static`` adds ``(parent, child, pose)`` to /tf_static, and each
    ``(i, parent, child, pose)`` of ``more_tf`` is sent in a /tf message of its own, stamped and
    recorded with sample ``i``."""
    link1_tool0 = compose(invert(base_link1(TIMES)), POSES)
    static = [("world", "base", WORLD_BASE), ("base", "camera", BASE_CAMERA), *more_static]
    with BagWriter(path, kind) as w:
        w.write("/tf_static", w.tf([(T0_NS, *tr) for tr in static]), T0_NS)
        for i, (ns, a, b) in enumerate(zip(stamps_of(TIMES), base_link1(TIMES), link1_tool0, strict=True)):
            # ROS 1 style leading slash on one frame id: the reader drops it
            w.write("/tf", w.tf([(ns, "base", "/link1", a), (ns, "link1", "tool0", b)]), ns)
            for _, *tr in (m for m in more_tf if m[0] == i):
                w.write("/tf", w.tf([(ns, *tr)]), ns)
    return path


def assert_times(demo: F.Demonstration, times: np.ndarray) -> None:
    """Times from 0, equal to the source up to the stamps' nanosecond resolution."""
    assert demo.times[0] == 0.0
    np.testing.assert_allclose(demo.times, times - times[0], rtol=0, atol=1e-9)


# --------------------------------------------------------------------------------------------
# reading
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("kind", KINDS)
def test_pose_stamped_round_trip(tmp_path, kind):
    path = write_pose_bag(bag_path(tmp_path, kind), kind)
    d = F.read_rosbag(path, topic="/tool_pose", context=CONTEXT)
    assert_times(d, TIMES)
    assert np.array_equal(d.poses, POSES)  # xyzw -> wxyz exactly, no sign flip
    assert np.array_equal(d.context, CONTEXT)
    assert d.metadata["rosbag"] == {
        "topic": "/tool_pose",
        "msgtype": R.POSE_STAMPED,
        "frame_id": "base",
        "stamp0_ns": T0_NS,
    }
    # the generic readers dispatch to it; a topic without its leading slash is found
    same = F.read_demo(path, bag_options={"topic": "tool_pose"})
    assert np.array_equal(same.poses, d.poses) and same.context is None
    assert F.guess_format(path) == "rosbag" and R.is_rosbag(path)


def test_bare_storage_files(tmp_path):
    """A ROS 2 storage file is read on its own too (without metadata.yaml)."""
    for kind, suffix in (("mcap", ".mcap"), ("sqlite3", ".db3")):
        folder = write_pose_bag(tmp_path / kind, kind)
        (storage,) = [p for p in folder.iterdir() if p.suffix == suffix]
        d = F.read_rosbag(storage, topic="/tool_pose")
        assert np.array_equal(d.poses, POSES), kind


@pytest.mark.parametrize("kind", KINDS)
def test_tf_chain(tmp_path, kind):
    path = write_tf_bag(bag_path(tmp_path, kind), kind)
    d = F.read_rosbag(path, parent="base", child="tool0")  # topic defaults to /tf
    assert_times(d, TIMES)
    np.testing.assert_allclose(d.poses, POSES, rtol=0, atol=1e-12)
    assert d.metadata["rosbag"]["chain"] == ["base", "link1", "tool0"]
    # through the static world -> base, and backwards along the chain
    d = F.read_rosbag(path, topic="/tf", parent="/world", child="tool0")
    np.testing.assert_allclose(d.poses, compose(WORLD_BASE, POSES), rtol=0, atol=1e-12)
    d = F.read_rosbag(path, parent="tool0", child="link1")
    expected = invert(compose(invert(base_link1(TIMES)), POSES))
    np.testing.assert_allclose(d.poses, expected, rtol=0, atol=1e-12)


def test_tf_interpolates_the_faster_transform(tmp_path):
    """Samples at the stamps of the slower moving transform; the other one interpolated there,
    never extrapolated."""
    path = tmp_path / "interp"
    fast = np.arange(0.0, 1.0 + 1e-9, 0.01)  # base -> link1 at 100 Hz over [0, 1] s, 0.2 rad a step
    slow = np.arange(-0.027, 1.05, 0.05)  # link1 -> tool0 at 20 Hz, in between, one sample beyond each end
    tool = np.array([0.1, 0.0, 0.2, *quat_multiply(yaw_quaternion(np.array(0.2)), [0.0, 1.0, 0.0, 0.0])])
    with BagWriter(path, "sqlite3") as w:
        link1 = base_link1(fast, rate=20.0)
        msgs = [(ns, "base", "link1", p) for ns, p in zip(stamps_of(fast), link1, strict=True)]
        msgs += [(ns, "link1", "tool0", tool) for ns in stamps_of(slow)]
        for m in sorted(msgs, key=lambda m: m[0]):
            w.write("/tf", w.tf([m]), m[0])
    d = F.read_rosbag(path, parent="base", child="tool0")
    inside = slow[(slow >= 0) & (slow <= 1.0)]
    assert d.n_samples == len(inside) == len(slow) - 2
    assert d.metadata["rosbag"]["stamp0_ns"] == stamps_of(inside[:1])[0]
    ns = np.array(stamps_of(inside)) - T0_NS  # the stamps' times, on the bag's nanosecond grid
    np.testing.assert_allclose(d.poses, compose(base_link1(ns * 1e-9, rate=20.0), tool), rtol=0, atol=1e-9)


def test_start_end_cut_relative_to_recording(tmp_path):
    """start/end count from the first message of the recording (here a /chatter message 1 s
    before the first pose); times restart at 0 at the first kept sample."""
    path = write_pose_bag(tmp_path / "long", "mcap", lead_s=1.0)
    d = F.read_rosbag(path, topic="/tool_pose", start=1.5, end=2.0)
    keep = (TIMES >= 0.5 - 1e-9) & (TIMES <= 1.0 + 1e-9)
    assert 2 < d.n_samples == keep.sum() < len(TIMES)
    assert_times(d, TIMES[keep])
    assert np.array_equal(d.poses, POSES[keep])
    assert d.metadata["rosbag"]["stamp0_ns"] == stamps_of(TIMES[keep])[0]
    assert d.metadata["rosbag"]["start"] == 1.5 and d.metadata["rosbag"]["end"] == 2.0
    assert F.read_rosbag(path, topic="/tool_pose", end=2.0).n_samples == (TIMES <= 1.0 + 1e-9).sum()
    with pytest.raises(
        DemoFormatError, match=r"no messages on /tool_pose in the first 0\.5 s of the recording"
    ):
        F.read_rosbag(path, topic="/tool_pose", end=0.5)
    with pytest.raises(DemoFormatError, match="later than start"):
        F.read_rosbag(path, topic="/tool_pose", start=2.0, end=1.0)


# --------------------------------------------------------------------------------------------
# errors
# --------------------------------------------------------------------------------------------


def truncated(tmp_path: Path, kind: str) -> Path:
    path = write_pose_bag(bag_path(tmp_path, kind, f"cut_{kind}"), kind)
    storage = path if kind == "ros1" else next(p for p in path.iterdir() if p.suffix in (".db3", ".mcap"))
    data = storage.read_bytes()
    storage.write_bytes(data[: len(data) // 2])
    return path


@pytest.mark.parametrize("kind", KINDS)
def test_truncated_bag(tmp_path, kind):
    path = truncated(tmp_path, kind)
    with pytest.raises(DemoFormatError, match=r"not a readable ROS bag") as err:
        F.read_rosbag(path, topic="/tool_pose")
    assert str(path) in str(err.value)


def test_topic_errors_list_topics(tmp_path):
    path = write_pose_bag(tmp_path / "demo.bag", "ros1")
    listing = (
        r"topics in the bag: /chatter \(std_msgs/msg/String\), /tool_pose \(geometry_msgs/msg/PoseStamped\)"
    )
    with pytest.raises(DemoFormatError, match=r"demo\.bag: no topic '/pose'; " + listing):
        F.read_rosbag(path, topic="/pose")
    with pytest.raises(DemoFormatError, match=r"name the topic to read \(--topic\); " + listing):
        F.read_rosbag(path)
    with pytest.raises(DemoFormatError, match=r"/chatter carries std_msgs/msg/String; expected"):
        F.read_rosbag(path, topic="/chatter")
    with pytest.raises(DemoFormatError, match="parent and child frames select a transform"):
        F.read_rosbag(path, topic="/tool_pose", parent="base", child="tool0")
    with pytest.raises(DemoFormatError, match="both a parent and a child"):
        F.read_rosbag(path, parent="base")


def test_empty_topic_and_bad_stamps(tmp_path):
    path = tmp_path / "empty"
    with BagWriter(path, "sqlite3") as w:
        w.connection("/tool_pose", R.POSE_STAMPED)
        w.write("/chatter", w.chatter("nothing else"), T0_NS)
    with pytest.raises(DemoFormatError, match=r"empty: no messages on /tool_pose;"):
        F.read_rosbag(path, topic="/tool_pose")
    path = tmp_path / "zero"
    with BagWriter(path, "sqlite3") as w:
        for i, pose in enumerate(POSES[:5]):
            w.write("/tool_pose", w.pose_stamped(0, "base", pose), T0_NS + i)
    with pytest.raises(DemoFormatError, match="header stamps on /tool_pose are zero"):
        F.read_rosbag(path, topic="/tool_pose")
    path = tmp_path / "frames"
    with BagWriter(path, "sqlite3") as w:
        for i, (ns, pose) in enumerate(zip(stamps_of(TIMES[:4]), POSES[:4], strict=True)):
            w.write("/tool_pose", w.pose_stamped(ns, "base" if i < 2 else "world", pose), ns)
    with pytest.raises(DemoFormatError, match=r"mixes frames 'base' and 'world' \(message 2\)"):
        F.read_rosbag(path, topic="/tool_pose")
    path = tmp_path / "back"  # stamps going backwards: the usual validation, naming the message
    with BagWriter(path, "sqlite3") as w:
        for i, pose in enumerate(POSES[:4]):
            w.write("/tool_pose", w.pose_stamped(T0_NS - i, "base", pose), T0_NS + i)
    with pytest.raises(DemoFormatError, match=r"topic /tool_pose, message 1 .*strictly increasing"):
        F.read_rosbag(path, topic="/tool_pose")


def test_tf_errors_list_frames(tmp_path):
    path = write_tf_bag(tmp_path / "tf.bag", "ros1")
    seen = "frames seen: base, camera, link1, tool0, world"
    with pytest.raises(
        DemoFormatError, match=rf"frame 'gripper' never appears .* on /tf and /tf_static; {seen}"
    ):
        F.read_rosbag(path, parent="base", child="gripper")
    with pytest.raises(DemoFormatError, match=rf"give the parent and child frames .*; {seen}"):
        F.read_rosbag(path, topic="/tf")
    with pytest.raises(DemoFormatError, match=r"fixed .*world -> base -> camera"):
        F.read_rosbag(path, parent="world", child="camera")
    with pytest.raises(DemoFormatError, match=r"no messages on /tf after 100 s of the recording \(2\.000 s"):
        F.read_rosbag(path, parent="base", child="tool0", start=100.0)
    path = tmp_path / "apart"
    with BagWriter(path, "mcap") as w:
        for ns in stamps_of(TIMES[:3]):
            w.write("/tf", w.tf([(ns, "base", "tool0", POSES[0]), (ns, "odom", "camera", POSES[1])]), ns)
    with pytest.raises(DemoFormatError, match="no chain of transforms links base to camera"):
        F.read_rosbag(path, parent="base", child="camera")


def shifted(pose: np.ndarray, dx: float) -> np.ndarray:
    return pose + np.array([dx, 0, 0, 0, 0, 0, 0])


def test_tf_frame_with_two_parents(tmp_path):
    """Each frame has one parent, across /tf and /tf_static and whichever frames are asked for."""
    twice = shifted(POSES[0], 0.2)  # base -> tool0 besides base -> link1 -> tool0: two ways round
    path = write_tf_bag(tmp_path / "two.bag", "ros1", more_static=[("base", "tool0", twice)])
    message = (
        r"two\.bag: frame 'tool0' has 2 parents, 'base' and 'link1', in the transforms on /tf and /tf_static"
    )
    for parent, child in (("base", "tool0"), ("world", "link1")):
        with pytest.raises(DemoFormatError, match=message + r"; tf2 needs one parent per frame"):
            F.read_rosbag(path, parent=parent, child=child)
    path = write_tf_bag(tmp_path / "moved", "mcap", more_tf=[(5, "world", "link1", WORLD_BASE)])
    with pytest.raises(DemoFormatError, match=r"frame 'link1' has 2 parents, 'base' and 'world',"):
        F.read_rosbag(path, parent="base", child="tool0")


def test_tf_loop(tmp_path):
    closing = [("tool0", "world", WORLD_BASE)]  # world -> base -> link1 -> tool0 -> world
    path = write_tf_bag(tmp_path / "loop", "sqlite3", more_static=closing)
    with pytest.raises(
        DemoFormatError,
        match=r"loop: the transforms on /tf and /tf_static form a loop, base -> link1 -> tool0 -> world "
        r"-> base; tf2 needs a tree of frames",
    ):
        F.read_rosbag(path, parent="base", child="tool0")
    # loops away from the frames asked for: two frames, and one frame its own parent
    pair = [(2, "b", "a", WORLD_BASE), (2, "a", "b", BASE_CAMERA)]
    path = write_tf_bag(tmp_path / "pair", "mcap", more_tf=pair)
    with pytest.raises(DemoFormatError, match=r"form a loop, a -> b -> a;"):
        F.read_rosbag(path, parent="base", child="tool0")
    path = write_tf_bag(tmp_path / "self", "mcap", more_tf=[(3, "flange", "flange", WORLD_BASE)])
    with pytest.raises(DemoFormatError, match=r"form a loop, flange -> flange;"):
        F.read_rosbag(path, parent="base", child="tool0")


@pytest.mark.parametrize("kind", KINDS)
def test_tf_repeated_stamps(tmp_path, kind):
    """A transform sent again at one stamp: the same pose (within 1e-9, q or -q) is dropped, another
    pose is refused."""
    link1 = base_link1(TIMES)
    flipped = np.concatenate([link1[7, :3], -link1[7, 3:]])
    same = [(0, "base", "link1", link1[0]), (7, "base", "link1", flipped), (24, "base", "link1", link1[24])]
    same += [(3, "base", "link1", shifted(link1[3], 1e-12))]
    path = write_tf_bag(bag_path(tmp_path, kind, "same"), kind, more_tf=same)
    d = F.read_rosbag(path, parent="base", child="tool0")
    assert d.n_samples == len(TIMES) and np.all(np.diff(d.times) > 0)
    assert_times(d, TIMES)
    np.testing.assert_allclose(d.poses, POSES, rtol=0, atol=1e-12)
    turned = link1[4].copy()
    turned[3:] = quat_multiply(turned[3:], yaw_quaternion(np.array(1e-6)))
    for name, pose in (
        ("jump", shifted(link1[4], 0.5)),
        ("nudge", shifted(link1[4], 1e-8)),
        ("turn", turned),
    ):
        path = write_tf_bag(bag_path(tmp_path, kind, name), kind, more_tf=[(4, "base", "link1", pose)])
        with pytest.raises(DemoFormatError) as err:
            F.read_rosbag(path, parent="world", child="camera")  # any frames: the whole tree is read
        assert str(err.value) == (
            f"{path}: transform base -> link1 on /tf repeats a stamp with another pose (more than 1e-09 m "
            "apart, or 1e-09 in a quaternion component); a stamp must give one pose"
        )


def test_not_a_bag(tmp_path):
    with pytest.raises(DemoFormatError, match="no such file or folder"):
        F.read_rosbag(tmp_path / "missing.bag", topic="/x")
    (tmp_path / "folder").mkdir()
    with pytest.raises(DemoFormatError, match="without metadata.yaml"):
        F.read_rosbag(tmp_path / "folder", topic="/x")
    (tmp_path / "text.bag").write_text("not a bag\n")
    with pytest.raises(DemoFormatError, match=r"text\.bag: not a readable ROS bag"):
        F.read_rosbag(tmp_path / "text.bag", topic="/x")
    csv = F.write_csv(tmp_path / "d.csv", F.Demonstration(TIMES, POSES, CONTEXT))
    with pytest.raises(DemoFormatError, match="topic apply to ROS bags only"):
        F.read_demo(csv, bag_options={"topic": "/tool_pose"})
    bag = write_pose_bag(tmp_path / "b", "sqlite3")
    with pytest.raises(DemoFormatError, match="xyzw"):
        F.read_demo(bag, quat_order="wxyz", bag_options={"topic": "/tool_pose"})


def test_import_stays_lazy():
    code = (
        "import sys, alpromp.formats, alpromp.rosbag, alpromp.cli.session; "
        "print(sorted(m for m in sys.modules if m.startswith('rosbags')))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        check=True,
        env={"PYTHONPATH": str(ROOT / "src")},
    )
    assert out.stdout.strip() == "[]"


# --------------------------------------------------------------------------------------------
# sessions and the CLI
# --------------------------------------------------------------------------------------------


def new_session(tmp_path: Path) -> Path:
    with Session.create(tmp_path / "sess", {**CONFIG, "strategy": "random"}, learner_cls=FakeLearner):
        pass
    return tmp_path / "sess"


def test_session_add_bag_and_failed_adds_change_nothing(tmp_path):
    sess = new_session(tmp_path)
    good = write_tf_bag(tmp_path / "tf", "mcap")
    bad = [
        (truncated(tmp_path, "sqlite3"), {"topic": "/tool_pose"}, "not a readable ROS bag"),
        (good, {"topic": "/tf_static", "parent": "world", "child": "base"}, "fixed"),
        (good, {"topic": "/nope"}, "topics in the bag"),
        (good, {"parent": "base", "child": "flange"}, "frames seen"),
        (good, {"parent": "base", "child": "tool0", "start": 50.0}, "no messages on /tf after 50 s"),
        (good, {"parent": "base", "child": "tool0"}, "no context"),  # a bag carries none
    ]
    with Session.open(sess) as s:
        n = s.n_events
        for path, opts, message in bad:
            ctx = None if message == "no context" else CONTEXT
            with pytest.raises(ValueError, match=message):
                s.add_file(path, context=ctx, bag_options=opts)
            assert s.n_events == n, (opts, message)
        rec = s.add_file(good, context=CONTEXT, bag_options={"parent": "base", "child": "tool0"})
        assert s.n_events == n + 1 and np.allclose(rec.context, CONTEXT)
        (event,) = s.events(kind="demonstration")
        assert event.context is not None


def test_cli_add_bag(tmp_path):
    sess = new_session(tmp_path)
    bag = write_pose_bag(tmp_path / "demo.bag", "ros1")
    runner = CliRunner()
    ctx = ",".join(repr(float(v)) for v in CONTEXT)
    res = runner.invoke(group, ["add", str(sess), str(bag), "--topic", "/nope", "--context", ctx])
    assert res.exit_code == 1 and "topics in the bag: /chatter (std_msgs/msg/String)" in res.output
    assert "Traceback" not in res.output
    res = runner.invoke(
        group, ["add", str(sess), str(bag), "--topic", "/tool_pose", "--start", "0.5", "--json"]
    )
    assert res.exit_code == 1 and "no context" in res.output
    res = runner.invoke(
        group,
        ["add", str(sess), str(bag), "--topic", "/tool_pose", "--start", "0.5", "--context", ctx, "--json"],
    )
    assert res.exit_code == 0, res.output
    with Session.open(sess, read_only=True) as s:
        (event,) = s.events()  # the failed adds logged nothing
        keep = TIMES >= 0.5 - 1e-9
        assert np.array_equal(event.poses, POSES[keep]) and event.data["metadata"]["rosbag"]["start"] == 0.5
        assert event.data["source"] == str(bag)
    csv = F.write_csv(tmp_path / "d.csv", F.Demonstration(TIMES, POSES, CONTEXT))
    res = runner.invoke(group, ["add", str(sess), str(csv), "--parent", "base", "--child", "tool0"])
    assert res.exit_code == 1 and "apply to ROS bags only" in res.output


def test_cli_plan_to_bag(tmp_path):
    sess = new_session(tmp_path)
    with Session.open(sess) as s:
        s.add(times=TIMES, poses=POSES, context=CONTEXT)
        expected = s.plan(CONTEXT)
    runner = CliRunner()
    ctx = ",".join(repr(float(v)) for v in CONTEXT)
    out = tmp_path / "plan.bag"  # the .bag suffix picks --format rosbag; the bag is a ROS 2 folder
    res = runner.invoke(group, ["plan", str(sess), "--context", ctx, "--out", str(out), "--json"])
    assert res.exit_code == 0, res.output
    assert out.is_dir() and (out / "metadata.yaml").is_file() and '"format": "rosbag"' in res.output
    back = F.read_rosbag(out, topic=R.PLAN_TOPIC)
    assert_times(back, expected.times)
    assert np.array_equal(back.poses, expected.poses)
    assert back.metadata["rosbag"]["frame_id"] == R.PLAN_FRAME and back.metadata["rosbag"]["stamp0_ns"] == 0
    # an existing output needs --force; then it is replaced
    res = runner.invoke(group, ["plan", str(sess), "--context", ctx, "--out", str(out), "--topic", "/p"])
    assert res.exit_code == 1 and "already exists" in res.output
    res = runner.invoke(
        group, ["plan", str(sess), "--context", ctx, "--out", str(out), "--topic", "/p", "--force"]
    )
    assert res.exit_code == 0, res.output
    with pytest.raises(DemoFormatError, match=r"no topic '/alpromp/plan'"):
        F.read_rosbag(out, topic=R.PLAN_TOPIC)
    assert np.array_equal(F.read_rosbag(out, topic="/p").poses, expected.poses)
    # explicit --format rosbag on a folder name without suffix; --topic with CSV is refused
    res = runner.invoke(
        group, ["plan", str(sess), "--context", ctx, "--out", str(tmp_path / "p2"), "--format", "rosbag"]
    )
    assert res.exit_code == 0 and R.is_rosbag(tmp_path / "p2")
    res = runner.invoke(
        group, ["plan", str(sess), "--context", ctx, "--out", str(tmp_path / "p.csv"), "--topic", "/p"]
    )
    assert res.exit_code == 2 and "--format rosbag only" in res.output


def test_write_rosbag_mcap_and_refusals(tmp_path):
    demo = F.Demonstration(TIMES + 0.5, POSES, CONTEXT, {"operator": "alice"})
    out = R.write_rosbag(
        tmp_path / "m", demo, storage="mcap", topic="/traj", frame_id="world", start_ns=T0_NS
    )
    back = F.read_rosbag(out, topic="/traj")
    assert_times(back, TIMES)
    assert np.array_equal(back.poses, POSES)
    assert back.metadata["rosbag"]["frame_id"] == "world"
    assert back.metadata["rosbag"]["stamp0_ns"] == T0_NS + 500_000_000
    with pytest.raises(FileExistsError, match="already exists"):
        R.write_rosbag(out, demo)
    keep = tmp_path / "precious"
    keep.mkdir()
    (keep / "notes.txt").write_text("keep me")
    with pytest.raises(FileExistsError, match="not a ROS 2 bag"):
        R.write_rosbag(keep, demo, overwrite=True)
    assert (keep / "notes.txt").read_text() == "keep me"
    with pytest.raises(DemoFormatError, match="negative stamp"):
        R.write_rosbag(tmp_path / "neg", F.Demonstration(TIMES - 1.0, POSES))
    assert not (tmp_path / "neg").exists()
    assert not any(p.name.endswith(".tmp") for p in tmp_path.iterdir())
    assert math.isclose(back.times[-1], TIMES[-1], abs_tol=1e-9)


@pytest.mark.parametrize(("kind", "compression"), [("ros1", "BZ2"), ("ros1", "LZ4"), ("mcap", "ZSTD")])
def test_a_compressed_chunk_is_unpacked_only_within_the_limit(tmp_path, monkeypatch, kind, compression):
    """rosbags unpacks a whole chunk at once, so a small bag of compressed zeros could take
    gigabytes: chunks are unpacked at most to ``MAX_CHUNK_BYTES`` (here lowered to 1 MiB)."""
    import tracemalloc

    def write(path: Path, padding: int) -> Path:
        w = BagWriter(path, kind)
        if kind == "ros1":
            from rosbags.rosbag1 import Writer

            w.writer.set_compression(getattr(Writer.CompressionFormat, compression))
            w.writer.chunk_threshold = 8 * 2**20  # one chunk
        else:
            from rosbags.rosbag2.enums import CompressionFormat, CompressionMode

            w.writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        stamps = stamps_of(TIMES)
        with w:  # the padding amid the poses: in the chunk of the first ones
            for k, (ns, pose) in enumerate(zip(stamps, POSES, strict=True)):
                w.write("/tool_pose", w.pose_stamped(ns, "base", pose), ns)
                if k == 2:
                    w.write("/chatter", w.chatter("x" * padding), ns + 1)
        return path

    monkeypatch.setattr(R, "MAX_CHUNK_BYTES", 2**20)
    small = write(bag_path(tmp_path, kind, "small"), 1000)
    np.testing.assert_allclose(R.read_rosbag(small, topic="/tool_pose").poses, POSES, atol=1e-12)
    bomb = write(bag_path(tmp_path, kind, "bomb"), 6 * 2**20)
    assert sum(f.stat().st_size for f in [bomb, *(bomb.iterdir() if bomb.is_dir() else [])]) < 2**20 / 4
    tracemalloc.start()
    try:
        unpacks = f"bomb.*: .*{compression.lower()}-compressed chunk unpacks to more than 1 MiB"
        with pytest.raises(DemoFormatError, match=unpacks):
            R.read_rosbag(bomb, topic="/tool_pose")
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 3 * 2**20, peak
