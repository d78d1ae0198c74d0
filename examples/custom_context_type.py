"""Your own kind of task instance: a placing target (x, y, z), registered as a context type.

The paper's method needs of a context only its map g to a frame (Eq. (15)). Here a task
instance is the point where the robot must put down what it holds, anywhere in a box of
shelves: `pose_of` maps a target (x, y, z) to the frame the placement is made in (no turn: the
target has no orientation of its own). Registered with `register_context_type`, the type drives
the learner, every acquisition function (through the exact path of Eq. (17) for any g) and a
durable teaching session named by `context: {type: place-target, region: ...}`. A scripted
teacher places from above on the low shelves and from the side on the high ones (two ProMPs).
The script teaches with the Greatest Mahalanobis Distance (Eq. (14)), prints the share of 40
held-out targets where the plan ends where the teacher's does (within 1 cm and 10 degrees) as
demonstrations come in, and draws
the region seen from above (the maximum over z) after 2 and 8 demonstrations.
"""

import argparse
import tempfile
from pathlib import Path

import numpy as np

from alpromp import plotting
from alpromp.context_types import ContextType, register_context_type
from alpromp.learner import ActiveLearner
from alpromp.picture import top_down
from alpromp.poses import slerp
from alpromp.store import Session


def target_frames(contexts: np.ndarray) -> np.ndarray:
    """The map g: the frame of each target (x, y, z), unturned (pose convention x, y, z, qw, qx, qy, qz)."""
    return np.column_stack([contexts, np.ones(len(contexts)), np.zeros((len(contexts), 3))])


PLACE_TARGET = register_context_type(
    ContextType(
        name="place-target",
        dimensions=("x", "y", "z"),
        units=("m", "m", "m"),
        pose_of=target_frames,
        label="the point where the held object is put down",
    )
)

DOWN = np.array([0.0, 1.0, 0.0, 0.0])  # the gripper pointing down
SIDE = np.array([np.sqrt(0.5), 0.0, np.sqrt(0.5), 0.0])  # pointing forward, along the base +x


def demonstrate(target: np.ndarray, rng: np.random.Generator, n: int = 50) -> tuple[np.ndarray, np.ndarray]:
    """The scripted teacher: from the robot's start over the shelves to the target, placing from
    above below 0.25 m and from the side (5 cm short of it) above; ``(times, poses)``."""
    high = target[2] > 0.25
    goal = target + ([-0.05, 0.0, 0.0] if high else [0.0, 0.0, 0.05])
    s = np.linspace(0.0, 1.0, n)
    start = np.array([0.3, 0.0, 0.55]) + rng.normal(0.0, 0.01, 3)
    lift = np.sin(np.pi * s)[:, None] * [0.0, 0.0, 0.08]
    positions = start + s[:, None] * (goal - start) + lift
    quats = slerp(DOWN, SIDE if high else DOWN, np.minimum(1.0, 2.0 * s))
    return np.linspace(0.0, 2.5, n), np.column_stack([positions, quats])


parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--out", type=Path, default=Path("results/examples"))
out = parser.parse_args().out

region = PLACE_TARGET.region({"x": [0.45, 0.75], "y": [-0.3, 0.3], "z": [0.05, 0.45]})
learner = ActiveLearner(region, "greatest_mahalanobis", seed=0, grid_step=0.1)
rng = np.random.default_rng(0)
held_out = region.sample(40, np.random.default_rng(1))
truth = np.array([demonstrate(t, rng)[1][-1] for t in held_out])
panels, placed = [], []
for n_demos in range(1, 9):
    target = learner.propose()[0]
    learner.add_demonstration(*demonstrate(target, rng), target)
    finals = np.array([learner.plan(t).poses[-1] for t in held_out])
    near = np.linalg.norm(finals[:, :3] - truth[:, :3], axis=1) < 0.01
    turned = 2 * np.degrees(np.arccos(np.clip(np.abs(np.sum(finals[:, 3:] * truth[:, 3:], axis=1)), 0, 1)))
    placed.append(float(np.mean(near & (turned < 10.0))))
    n_promps = learner.library_.n_promps
    print(f"{n_demos} demonstrations, {n_promps} ProMPs: {placed[-1]:.2f} of the held-out targets placed")
    if n_demos in (2, 8):
        grid = learner.grid_
        panels.append(
            {
                "contexts": top_down(PLACE_TARGET, grid),
                "values": learner.region_greatest_mahalanobis(),
                "demos": top_down(PLACE_TARGET, np.array(learner.contexts_)),
                "proposals": top_down(PLACE_TARGET, learner.propose()),
                "title": f"{n_demos} demonstrations (max over z)",
            }
        )
print(f"share placed as the teacher does (1 cm, 10 deg): first={placed[0]:.2f} last={placed[-1]:.2f}")
plotting.heatmap_figure(out / "custom_context_type.png", panels, suptitle="Greatest Mahalanobis Distance")
print(f"wrote {out / 'custom_context_type.png'}")

# the same type names a teaching session (in the program that registered it)
with tempfile.TemporaryDirectory() as tmp:
    config = {
        "context": {
            "type": "place-target",
            "region": {"x": [0.45, 0.75], "y": [-0.3, 0.3], "z": [0.05, 0.45]},
        }
    }
    with Session.create(Path(tmp) / "placing", config) as session:
        proposal = session.next()[0]
        times, poses = demonstrate(proposal, rng)
        session.add(times=times, poses=poses, context=proposal)
        kind = session.context_type
        print(
            f"a session of type {kind.name} ({', '.join(kind.dimensions)}): taught at {kind.format(proposal)}"
        )
