"""Context types (``alpromp.context_types``): each map g against an independent construction, the
exact affine form of any g, regions with periodic dimensions, the registry, the planar fast paths
against the exact path of the same map, and a teaching session of another type end to end."""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner
from scipy.spatial.transform import Rotation

from alpromp.cli import main
from alpromp.context import PlanarContextMap, TaskRegion
from alpromp.context_types import (
    BoxRegion,
    ContextType,
    FrameMap,
    context_type_names,
    get_context_type,
    region_from_dict,
    register_context_type,
    type_of,
)
from alpromp.learner import ActiveLearner
from alpromp.poses import compose, slerp
from alpromp.store import Session
from test_acquisition import TYPE_CONTEXTS, ref_frame


def _matrix(pose: np.ndarray) -> np.ndarray:
    """The 4x4 transform of a pose (scipy's rotation of its scalar-first quaternion)."""
    out = np.eye(4)
    out[:3, :3] = Rotation.from_quat(pose[3:], scalar_first=True).as_matrix()
    out[:3, 3] = pose[:3]
    return out


@pytest.mark.parametrize("name", ["planar-height", "pose"])
def test_each_map_is_the_independent_construction(name):
    """g of every built-in type against scipy's Euler angles, composition against 4x4 matrices."""
    rng = np.random.default_rng(3)
    kind = get_context_type(name)
    ctx = TYPE_CONTEXTS[name](rng, 20)
    g = kind.context_map(object_height=0.07)
    poses = g.object_poses(ctx)
    ee = np.column_stack([rng.normal(0, 0.1, (20, 3)), Rotation.random(20, rng=1).as_quat(scalar_first=True)])
    base = g.to_base_frame(ee, ctx)
    for c, pose, e, b in zip(ctx, poses, ee, base, strict=True):
        rot, origin = ref_frame(c, 0.07, name)
        np.testing.assert_allclose(pose[:3], origin, atol=1e-12)
        np.testing.assert_allclose(_matrix(pose)[:3, :3], rot.as_matrix(), atol=1e-12)
        np.testing.assert_allclose(_matrix(b), _matrix(pose) @ _matrix(e), atol=1e-12)
    np.testing.assert_allclose(g.to_object_frame(base, ctx)[:, :3], ee[:, :3], atol=1e-12)


@pytest.mark.parametrize("name", ["planar", "planar-height", "pose"])
def test_the_affine_form_is_the_map(name):
    """A_eta y + b_eta equals the composition for unit poses, and apply_affine equals affine."""
    rng = np.random.default_rng(4)
    kind = get_context_type(name)
    ctx = (
        TYPE_CONTEXTS[name](rng, 6)
        if name != "planar"
        else np.column_stack([rng.uniform(0.3, 0.8, 6), rng.uniform(-0.3, 0.3, 6), rng.uniform(-3, 3, 6)])
    )
    y = np.column_stack([rng.normal(0, 0.1, (5, 3)), Rotation.random(5, rng=2).as_quat(scalar_first=True)])
    g = kind.context_map(0.05)
    a, b = g.affine(ctx)
    mapped = np.einsum("cij,rj->cri", a, y) + b[:, None]
    np.testing.assert_allclose(mapped, g.apply_affine(y, ctx), atol=1e-12)
    for c in range(len(ctx)):
        np.testing.assert_allclose(mapped[c], compose(g.object_poses(ctx[c : c + 1]), y), atol=1e-12)
    # the generic map of the planar poses is the planar map
    generic = FrameMap(
        ContextType(
            "planar-check", ("x", "y", "yaw"), ("m", "m", "rad"), PlanarContextMap().object_poses, heading=2
        ),
        0.05,
    )
    if name == "planar":
        np.testing.assert_allclose(generic.affine(ctx)[0], a, atol=1e-12)
        np.testing.assert_allclose(generic.affine(ctx)[1], b, atol=1e-12)


def test_parse_format_and_exact_text_round_trip():
    kind = get_context_type("planar-height")
    c = kind.parse("0.5, -0.1 0.25 pi/2")
    np.testing.assert_allclose(c, [0.5, -0.1, 0.25, np.pi / 2])
    assert kind.format(c) == "x=0.5000 y=-0.1000 z=0.2500 yaw=1.5708"
    np.testing.assert_array_equal(kind.parse(kind.exact(c)), c)
    np.testing.assert_allclose(kind.parse([0.5, 0, 0.1, 3.5])[3], 3.5 - 2 * np.pi)  # wrapped
    with pytest.raises(ValueError, match=r"4 values \(x, y, z, yaw\), got 3"):
        kind.parse("0.5,0,1")
    with pytest.raises(ValueError, match="yaw is beyond 2 pi.*degrees"):
        kind.parse("0.5,0,0.1,90")
    with pytest.raises(ValueError, match="cannot parse"):
        kind.parse("0.5,0,a,1")
    pose = get_context_type("pose")
    assert pose.format([0.5, 0, 0.1, 0.2, -0.1, 1]).startswith("x=0.5000 y=0.0000 z=0.1000 roll=0.2000")
    # the planar type keeps the paper's parser (the same floats as before)
    planar = get_context_type("planar")
    np.testing.assert_array_equal(planar.parse("0.5,0,-pi"), PlanarContextMap.parse("0.5,0,-pi"))


def test_regions_wrap_their_periodic_dimensions():
    region = get_context_type("planar-height").region({"x": [0.4, 0.7], "y": [-0.3, 0.3], "z": [0.0, 0.3]})
    assert region.periods == (None, None, None, 2 * np.pi)  # the yaw left out: all of them
    assert region.contains([[0.5, 0, 0.1, 3.0], [0.5, 0, 0.1, -3.1]]).all()
    assert not region.contains([0.5, 0, 0.35, 0.0])[0]
    assert region.contains([0.5, 0, 0.31, 0.0], (0.02, 0.05))[0]
    np.testing.assert_allclose(region.project([[0.9, 0, -1, 4.0]]), [[0.7, 0, 0.0, 4.0 - 2 * np.pi]])
    sample = region.sample(200, np.random.default_rng(0))
    assert region.contains(sample).all()
    grid = region.grid(0.1, n_yaw=4)
    assert grid.shape == (4 * 7 * 4 * 4, 4)
    np.testing.assert_allclose(np.unique(grid[:, 3]), np.arange(4) * np.pi / 2 - np.pi)
    with pytest.raises(ValueError, match="outside the region"):
        region.check([0.5, 0, 0.6, 0])
    with pytest.raises(ValueError, match="unknown region key"):
        get_context_type("planar-height").region({"x": [0, 1], "y": [0, 1], "h": [0, 1]})
    with pytest.raises(ValueError, match="needs bounds for z"):
        get_context_type("planar-height").region({"x": [0, 1], "y": [0, 1]})
    assert region_from_dict(region.to_dict()) == region
    assert type_of(region).name == "planar-height" and type_of(TaskRegion((0, 1), (0, 1))).name == "planar"


def test_symmetry_turns_the_heading_as_the_planar_region_turns_the_yaw():
    """An object of symmetry 2 on shelves: the heading's canonical range and grid are those of
    the planar region; the pose type (whose yaw turns a tilted object about the vertical) refuses
    symmetry."""
    planar = TaskRegion((0.4, 0.7), (-0.3, 0.3))
    shelves = get_context_type("planar-height").region({"x": [0.4, 0.7], "y": [-0.3, 0.3], "z": [0.0, 0.2]})
    rng = np.random.default_rng(1)
    ctx = shelves.sample(50, rng)
    np.testing.assert_allclose(shelves.canonical(ctx, 2)[:, 3], planar.canonical(ctx[:, [0, 1, 3]], 2)[:, 2])
    np.testing.assert_allclose(
        np.unique(shelves.grid(0.1, 8, 2)[:, 3]), np.unique(planar.grid(0.1, 8, 2)[:, 2])
    )
    pose = get_context_type("pose").region({"x": [0, 1], "y": [0, 1], "z": [0, 1], "pitch": [-0.2, 0.2]})
    with pytest.raises(ValueError, match="symmetry"):
        pose.canonical(np.zeros((1, 6)), 2)


def test_a_users_own_type_registers_once():
    kind = ContextType(
        "test-target-point",
        ("x", "y", "z"),
        ("m", "m", "m"),
        lambda c: np.column_stack([c, np.ones(len(c)), np.zeros((len(c), 3))]),
        label="a point to place at",
    )
    assert register_context_type(kind) is kind
    assert "test-target-point" in context_type_names()
    with pytest.raises(ValueError, match="already registered"):
        register_context_type(kind)
    with pytest.raises(ValueError, match="unknown context type 'nope'; choose one of planar"):
        get_context_type("nope")
    with pytest.raises(ValueError, match="units"):
        ContextType("bad", ("x",), ("cm",), lambda c: c)
    with pytest.raises(ValueError, match="heading"):
        ContextType("bad", ("x", "y"), ("m", "m"), lambda c: c, heading=1)


# ------------------------------------------------------------------ planar fast path = exact path
PLANAR_EXACT = ContextType(
    "test-planar-exact",
    ("x", "y", "yaw"),
    ("m", "m", "rad"),
    PlanarContextMap().object_poses,
    heading=2,
    label="the planar map through the generic FrameMap and BoxRegion (no fast path)",
)
register_context_type(PLANAR_EXACT)


def _approach(rng: np.random.Generator, grasp: np.ndarray, n: int = 40) -> tuple[np.ndarray, np.ndarray]:
    """A smooth demonstration ``(times, poses)`` from above the table to ``grasp``."""
    s = np.linspace(0.0, 1.0, n)
    start = np.r_[np.array([0.3, 0.0, 0.5]) + rng.normal(0, 0.03, 3), 0.0, 1.0, 0.0, 0.0]
    pos = (
        start[:3] + s[:, None] * (grasp[:3] - start[:3]) + np.sin(np.pi * s)[:, None] * rng.normal(0, 0.02, 3)
    )
    return np.linspace(0.0, 2.0, n), np.column_stack([pos, slerp(start[3:], grasp[3:], s)])


def _grasp(g, ctx: np.ndarray) -> np.ndarray:
    """A top grasp 5 cm above the object frame of ``ctx`` under the map ``g``."""
    return g.to_base_frame(np.array([0.0, 0.0, 0.05, 0.0, 1.0, 0.0, 0.0]), ctx[None])[0]


def _taught(region, n: int = 5) -> ActiveLearner:
    rng = np.random.default_rng(11)
    learner = ActiveLearner(region, seed=3, grid_step=0.1, n_yaw=4, object_height=0.02)
    for _ in range(n):
        ctx = learner.task_region.sample(1, rng)[0]
        times, poses = _approach(rng, _grasp(PlanarContextMap(0.02), ctx))
        learner.add_demonstration(times, poses, ctx)
    return learner


def test_the_planar_fast_paths_equal_the_exact_path_of_the_same_map():
    """The paper's planar type (trigonometric fast paths) and the same map through the generic
    FrameMap/BoxRegion (the exact path for any g): the same grid, utilities of every strategy,
    plans and chances of success."""
    bounds = {"x": [0.35, 0.8], "y": [-0.25, 0.25]}
    fast = _taught(get_context_type("planar").region(bounds))
    exact = _taught(PLANAR_EXACT.region(bounds))
    np.testing.assert_allclose(fast.grid_, exact.grid_, atol=1e-12)
    candidates = fast.grid_
    for strategy in (
        "greatest_mahalanobis",
        "least_confident",
        "min_margin",
        "max_entropy",
        "coverage_mahalanobis",
    ):
        np.testing.assert_allclose(
            fast.utilities(candidates, strategy), exact.utilities(candidates, strategy), rtol=1e-6, atol=1e-9
        )
    for c in candidates[::7]:
        np.testing.assert_allclose(fast.plan(c).poses, exact.plan(c).poses, atol=1e-9)
    np.testing.assert_allclose(fast.success_probability(candidates), exact.success_probability(candidates))


# ------------------------------------------------------------------ a session of another type
SHELVES_CONFIG = """\
name: shelves
context:
  type: planar-height
  region: {x: [0.4, 0.7], y: [-0.25, 0.25], z: [0.0, 0.3]}
strategy: greatest_mahalanobis
seed: 1
grid_step: 0.1
n_yaw: 4
"""


def _demo_csv(path, context):
    """A demonstration file whose grasp is at the object of a planar-height context."""
    rng = np.random.default_rng(int(1000 * context[0] + 100 * context[2]))
    times, poses = _approach(rng, _grasp(FrameMap("planar-height"), context))
    rows = "\n".join(",".join(repr(float(v)) for v in [t, *p]) for t, p in zip(times, poses, strict=True))
    path.write_text("t,x,y,z,qw,qx,qy,qz\n" + rows + "\n")
    return path


def test_a_session_of_another_context_type_end_to_end(tmp_path):
    """Config, proposals, demonstrations with --context, infeasible labels, plans and the
    picture for (x, y, z, yaw), from the CLI; reopened, the session replays to the same learner."""
    cfg = tmp_path / "shelves.yaml"
    cfg.write_text(SHELVES_CONFIG)
    run = CliRunner().invoke
    session = tmp_path / "s"
    assert run(main, ["session", "new", str(session), "--config", str(cfg)]).exit_code == 0
    for i in range(3):
        out = run(main, ["session", "next", str(session), "--json"])
        assert out.exit_code == 0, out.output
        ctx = np.array(json.loads(out.output)["contexts"][0])
        assert ctx.shape == (4,)
        text = ",".join(repr(float(v)) for v in ctx)
        demo = _demo_csv(tmp_path / f"d{i}.csv", ctx)
        out = run(main, ["session", "add", str(session), str(demo), "--context", text])
        assert out.exit_code == 0, out.output
        assert f"z={ctx[2]:.4f}" in out.output
    out = run(main, ["session", "infeasible", str(session), "--context", "0.69,0.2,0.29,1"])
    assert out.exit_code == 0 and "z=0.2900 yaw=1.0000" in out.output
    out = run(main, ["session", "plan", str(session), "--context", "0.55,0,0.15,0.3", "--json"])
    assert out.exit_code == 0, out.output
    assert json.loads(out.output)["n_samples"] > 10
    out = run(main, ["session", "plan", str(session), "--context", "0.55,0,0.3"])
    assert out.exit_code == 2 and "4 values (x, y, z, yaw)" in out.output
    out = run(main, ["session", "plan", str(session), "--context", "0.55,0,0.9,0.3"])
    assert out.exit_code != 0 and "z [0, 0.3] m" in out.output
    with Session.open(session, read_only=True) as s:
        assert s.context_type.name == "planar-height"
        assert s.contexts("demonstration").shape == (3, 4)
        plan = s.plan([0.55, 0.0, 0.15, 0.3]).poses
        replayed = s.new_learner()
    from alpromp.store.replay import replay_events

    with Session.open(session, read_only=True, use_snapshot=False) as s:
        fresh = replay_events(replayed, s.events())
        np.testing.assert_allclose(fresh.plan([0.55, 0.0, 0.15, 0.3]).poses, plan, atol=1e-12)
        from alpromp import picture

        panel, warning = picture.session_panel(s, s.contexts("demonstration")[:1], grid=8, n_yaw=2)
    assert warning is None and "the maximum over z, yaw" in panel["title"]
    assert np.asarray(panel["contexts"]).shape[1] == 3


def test_a_planar_session_refuses_another_types_context(tmp_path):
    cfg = tmp_path / "c.yaml"
    cfg.write_text("region: {x: [0.4, 0.7], y: [-0.2, 0.2]}\n")
    run = CliRunner().invoke
    assert run(main, ["session", "new", str(tmp_path / "s"), "--config", str(cfg)]).exit_code == 0
    out = run(main, ["session", "infeasible", str(tmp_path / "s"), "--context", "0.5,0,0.1,0"])
    assert out.exit_code == 2 and "3 values (x, y, yaw)" in out.output
    bad = tmp_path / "b.yaml"
    bad.write_text("context: {type: planar-hieght, region: {x: [0, 1], y: [0, 1]}}\n")
    out = run(main, ["session", "new", str(tmp_path / "t"), "--config", str(bad)])
    assert out.exit_code != 0 and "did you mean 'planar-height'" in out.output
    bad.write_text("context: {type: planar-height, region: {x: [0, 1], y: [0, 1]}}\n")
    out = run(main, ["session", "new", str(tmp_path / "u"), "--config", str(bad)])
    assert out.exit_code != 0 and "needs bounds for z" in out.output


def test_box_region_of_the_planar_map_equals_the_task_region():
    """The generic BoxRegion of (x, y, yaw) grids, contains and projects as the TaskRegion does."""
    full = TaskRegion((0.35, 0.8), (-0.25, 0.25))
    np.testing.assert_allclose(
        BoxRegion(PLANAR_EXACT.name, full.low, full.high).grid(0.05, 8), full.grid(0.05, 8)
    )
    task = TaskRegion((0.35, 0.8), (-0.25, 0.25), (-1.0, 2.0))
    box = BoxRegion(PLANAR_EXACT.name, task.low, task.high)
    ctx = np.random.default_rng(2).uniform([0.2, -0.4, -np.pi], [0.9, 0.4, np.pi], (300, 3))
    np.testing.assert_array_equal(box.contains(ctx, (0.02, 0.05)), task.contains(ctx, (0.02, 0.05)))
    np.testing.assert_allclose(box.project(ctx), task.project(ctx))
    np.testing.assert_allclose(box.extents, task.extents)


PLUGIN = """\
import numpy as np
from alpromp.context_types import ContextType, register_context_type

register_context_type(ContextType(
    "test-plugin-target", ("x", "y", "z"), ("m", "m", "m"),
    lambda c: np.column_stack([c, np.ones(len(c)), np.zeros((len(c), 3))]),
))
"""


def test_a_users_type_reaches_the_command_through_a_plugin(tmp_path):
    """`alpromp --plugin my_types.py session ...` registers the user's type first; without it the
    session's type is unknown, with a message that says how to register it."""
    plugin = tmp_path / "my_types.py"
    plugin.write_text(PLUGIN)
    cfg = tmp_path / "c.yaml"
    cfg.write_text(
        "context: {type: test-plugin-target, region: {x: [0.4, 0.7], y: [-0.2, 0.2], z: [0.0, 0.3]}}\n"
    )
    run = CliRunner().invoke
    session = str(tmp_path / "s")
    out = run(main, ["--plugin", str(plugin), "session", "new", session, "--config", str(cfg)])
    assert out.exit_code == 0, out.output
    out = run(main, ["--plugin", str(plugin), "session", "infeasible", session, "--context", "0.5,0,0.2"])
    assert out.exit_code == 0 and "x=0.5000 y=0.0000 z=0.2000" in out.output, out.output
    out = run(main, ["--plugin", str(tmp_path / "missing.py"), "session", "status", session])
    assert out.exit_code != 0 and "no such file" in out.output


def test_infeasible_labels_of_shelves_are_told_apart_by_height():
    """The negative class of Sec. V-C lives in a type's positions: an infeasible label on the top
    shelf lowers the feasible probability there, not on the table below it."""
    region = get_context_type("planar-height").region({"x": [0.4, 0.7], "y": [-0.25, 0.25], "z": [0.0, 0.4]})
    learner = ActiveLearner(region, seed=3, grid_step=0.1, n_yaw=4)
    rng = np.random.default_rng(5)
    for ctx in ([0.45, -0.2, 0.05, 0.0], [0.5, 0.2, 0.1, 1.0], [0.65, 0.0, 0.0, -1.0]):
        ctx = np.array(ctx)
        learner.add_demonstration(*_approach(rng, _grasp(FrameMap("planar-height"), ctx)), ctx)
    for z in (0.38, 0.4, 0.36):
        learner.add_infeasible([0.68, 0.2, z, 0.5])
    low, high = learner.feasible_probability([[0.68, 0.2, 0.0, 0.5], [0.68, 0.2, 0.39, 0.5]])
    assert high < 0.5 < low
