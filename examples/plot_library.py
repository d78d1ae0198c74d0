"""A library of ProMPs for two grasp families.

The simulated teacher grasps the drill from the top when it stands near the robot and from the
side when it stands far away. Ten demonstrations, five of each, are added to a
``ProMPLibrary`` one at a time and in random order, as the active learner would; the library's
MAD thresholds decide when a demonstration starts a new ProMP. The figure shows, coloured per
ProMP, the demonstrations (thin) and each ProMP's mean from above, and the mean and
2 standard deviations of the position against phase. The spread is wider than the demonstrations'
because the library's prior (``gamma``) keeps every ProMP broad enough to take new ones.
"""

import argparse
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from alpromp.library import ProMPLibrary
from alpromp.sim import Teacher

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--out", type=Path, default=Path("results/examples"))
out = parser.parse_args().out
out.mkdir(parents=True, exist_ok=True)

teacher, rng = Teacher(seed=0), np.random.default_rng(0)
near = np.column_stack([rng.uniform(0.42, 0.50, 5), rng.uniform(-0.1, 0.1, 5), rng.normal(0, 0.3, 5)])
far = np.column_stack([rng.uniform(0.70, 0.78, 5), rng.uniform(-0.1, 0.1, 5), rng.normal(0, 0.3, 5)])
demos = [teacher.demonstrate(c) for c in rng.permutation(np.vstack([near, far]))]
library = ProMPLibrary(seed=0)
for d in demos:
    library.add_demo(d.poses, d.times)

phase, families_per_promp = np.linspace(0.0, 1.0, 100), []
fig, (top, *axes) = plt.subplots(1, 4, figsize=(15, 3.8))
for j, promp in enumerate(library.promps_):
    color = f"C{j}"
    members = [d for d, k in zip(demos, library.assignments_, strict=True) if k == j]
    families = sorted({d.grasp_family for d in members})
    families_per_promp.append(families)
    print(f"ProMP {j}: {len(members)} demonstrations, {' and '.join(families)} grasps")
    mean, sd = promp.mean_trajectory(phase), np.sqrt(promp.variance_trajectory(phase))
    top.plot(mean[:, 1], mean[:, 0], color=color, lw=2.5, label=f"ProMP {j} ({', '.join(families)})")
    for dim, ax in enumerate(axes):
        ax.plot(phase, mean[:, dim], color=color, lw=2.5)
        ax.fill_between(
            phase, mean[:, dim] - 2 * sd[:, dim], mean[:, dim] + 2 * sd[:, dim], color=color, alpha=0.2
        )
    for d in members:
        top.plot(d.poses[:, 1], d.poses[:, 0], color=color, lw=0.7, alpha=0.7)
        for dim, ax in enumerate(axes):
            ax.plot(d.times / d.times[-1], d.poses[:, dim], color=color, lw=0.7, alpha=0.7)
top.set(xlabel="y [m]", ylabel="x [m]", title="seen from above", aspect="equal")
top.invert_xaxis()  # as seen from behind the robot: y to the left
top.legend(fontsize=8)
for name, ax in zip("xyz", axes, strict=True):
    ax.set(xlabel="phase", ylabel=f"{name} [m]", title=f"{name}: mean ± 2 sd")
fig.tight_layout()
fig.savefig(out / "library.png", dpi=100)

pure = all(len(families) == 1 for families in families_per_promp)
print(f"ProMPs: {library.n_promps}, each of one grasp family: {pure}")
print(f"wrote {out / 'library.png'}")
