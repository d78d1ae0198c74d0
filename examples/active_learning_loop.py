"""The active-learning loop with the simulated teacher.

The learner proposes where to put the drill (Greatest Mahalanobis Distance, the paper's
acquisition function); the simulated teacher demonstrates a grasp there, or the context is
labelled infeasible when no grasp it tries succeeds; the learner updates its ProMP library and
proposes again. The figure shows the Greatest Mahalanobis heatmap (maximum over yaw; high: the
library cannot explain this object pose yet) after 1, 3, 6 and 10 demonstrations, with the
demonstrated (circles) and infeasible (crosses) poses and the next proposal (star, arrow along
the drill's head). A coarse 7.5 cm grid of candidates keeps it fast.
"""

import argparse
from pathlib import Path

import numpy as np

from alpromp import plotting
from alpromp.learner import ActiveLearner, TaskRegion
from alpromp.sim import OBJECT_HEIGHT, TASK_REGION, InfeasibleContextError, Teacher

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--out", type=Path, default=Path("results/examples"))
out = parser.parse_args().out

region = TaskRegion(**TASK_REGION)
learner = ActiveLearner(region, "greatest_mahalanobis", object_height=OBJECT_HEIGHT, grid_step=0.075, n_yaw=4)
teacher = Teacher(seed=0)
grid = region.grid(0.05, 4)  # where the heatmaps are drawn
demonstrated, infeasible, panels, max_gmd = [], [], [], []
while learner.n_demos < 10:
    context = learner.propose()[0]
    try:
        demo = teacher.demonstrate(context)  # your robot: a kinesthetic demonstration
    except InfeasibleContextError:
        learner.add_infeasible(context)
        infeasible.append(context)
        continue
    learner.add_demonstration(demo.times, demo.poses, context)
    demonstrated.append(context)
    max_gmd.append(learner.max_greatest_mahalanobis())
    if learner.n_demos in (1, 3, 6, 10):
        marks = {"demos": np.array(demonstrated), "infeasible": np.array(infeasible).reshape(-1, 3)}
        marks.update(proposals=learner.propose(), title=f"{learner.n_demos} demonstration(s)")
        panels.append({"contexts": grid, "values": learner.utilities(grid), **marks})
plotting.heatmap_figure(
    out / "active_loop.png", panels, shared_scale=True, suptitle="Greatest Mahalanobis Distance"
)
st = learner.status()
print(f"demonstrations: {st['n_demos']}, infeasible: {st['n_infeasible']}, ProMPs: {st['n_promps']}")
print(f"max Greatest Mahalanobis Distance: first={max_gmd[0]:.3g} last={max_gmd[-1]:.3g}")
print(f"wrote {out / 'active_loop.png'}")
