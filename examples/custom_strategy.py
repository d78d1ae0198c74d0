"""Your own acquisition strategy, registered and used by the learner like the paper's.

A strategy scores candidate object poses, higher = more informative, from the model the learner
hands it (`alpromp.strategies.AcquisitionModel`: the ProMP library and its via-point model).
This one asks where the library, as a mixture of ProMPs (Eq. (5)), is least likely to produce
the via-point the object pose needs: the utility is -log sum_j pi_j p(eta | z = j), with
p(eta | z = j) each ProMP's marginal density at the via-point (``likelihood="marginal"`` of
`acquisition.log_likelihoods`) and pi_j its share of the demonstrations. Unlike the
Greatest Mahalanobis Distance (Eq. (14)) it weighs ProMPs by their support and their spread.
Registered under a name, it drives `ActiveLearner(strategy=...)`, `strategies.utilities` and
sessions like the built-in ones. The figure compares it with the paper's strategy after the
same number of demonstrations from the simulated teacher. On this task the two choose the same
poses (the script prints how many): the mixture density ranks poses much as Eq. (14) does.
"""

import argparse
from pathlib import Path

import numpy as np
from scipy.special import logsumexp

from alpromp import acquisition, plotting
from alpromp.learner import ActiveLearner, TaskRegion
from alpromp.sim import OBJECT_HEIGHT, TASK_REGION, InfeasibleContextError, Teacher
from alpromp.strategies import AcquisitionModel, Strategy, register_strategy, strategy_names


class LowestMixtureDensity(Strategy):
    name, label = "lowest_mixture_density", "Lowest mixture density"

    def utilities(self, model: AcquisitionModel, contexts: np.ndarray) -> np.ndarray:
        lib = model.library
        log_lik = acquisition.log_likelihoods(
            lib, model.via_point_model, contexts, model.via_point_phase, "marginal"
        )
        shares = np.bincount(lib.assignments_, minlength=lib.n_promps) / lib.n_demos
        return -logsumexp(log_lik + np.log(shares), axis=1)


register_strategy(LowestMixtureDensity())

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--out", type=Path, default=Path("results/examples"))
out = parser.parse_args().out

region = TaskRegion(**TASK_REGION)
grid = region.grid(0.05, 4)  # where the heatmaps are drawn
panels, chosen = [], {}
for strategy in ("greatest_mahalanobis", "lowest_mixture_density"):
    learner = ActiveLearner(region, strategy, object_height=OBJECT_HEIGHT, grid_step=0.075, n_yaw=4)
    teacher = Teacher(seed=0)
    while learner.n_demos < 8:
        context = learner.propose()[0]
        try:
            demo = teacher.demonstrate(context)
        except InfeasibleContextError:
            learner.add_infeasible(context)
            continue
        learner.add_demonstration(demo.times, demo.poses, context)
    panels.append(
        {
            "contexts": grid,
            "values": learner.utilities(grid),
            "demos": np.array(learner.contexts_),
            "proposals": learner.propose(),
            "title": f"{learner.strategy}, 8 demonstrations",
        }
    )
    chosen[strategy] = {tuple(np.round(c, 6)) for c in learner.contexts_}
    print(f"{strategy}: max Greatest Mahalanobis Distance {learner.max_greatest_mahalanobis():.3g}")
print(f"registered strategies: {', '.join(strategy_names())}")
common = len(chosen["greatest_mahalanobis"] & chosen["lowest_mixture_density"])
print(f"poses both strategies had demonstrated: {common} of 8")
plotting.heatmap_figure(
    out / "custom_strategy.png", panels, suptitle="the paper's strategy and a registered one"
)
print(f"wrote {out / 'custom_strategy.png'}")
