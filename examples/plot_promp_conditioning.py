"""Conditioning a ProMP on a via-point.

Fits a ProMP to twelve demonstrations of the simulated teacher (top grasps of the drill at nearby
poses), then conditions it on a via-point halfway through the movement: a position 4 cm higher
than the mean, with 1 mm standard deviation, the orientation left free. The figure shows the
position (x, y, z) against phase, mean and 2 standard deviations, before and after: the
conditioned ProMP passes through the via-point, where its variance shrinks to about the
via-point's own.
"""

import argparse
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from alpromp.promp import ProMP
from alpromp.sim import Teacher

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--out", type=Path, default=Path("results/examples"))
out = parser.parse_args().out
out.mkdir(parents=True, exist_ok=True)

teacher, rng = Teacher(seed=0), np.random.default_rng(0)
n = 12
contexts = np.column_stack([rng.uniform(0.45, 0.55, n), rng.uniform(-0.05, 0.05, n), rng.normal(0, 0.2, n)])
demos = [teacher.demonstrate(c) for c in contexts]
promp = ProMP(n_basis=12).fit([d.poses for d in demos], [d.times for d in demos])

phase, via_phase = np.linspace(0.0, 1.0, 200), 0.5
via = promp.marginal_at(via_phase)[0] + np.array([0.0, 0.0, 0.04, 0.0, 0.0, 0.0, 0.0])
# the position is the via-point (1 mm standard deviation); the orientation is left free
conditioned = promp.condition(via_phase, via, np.diag([1e-6, 1e-6, 1e-6, 1.0, 1.0, 1.0, 1.0]))

fig, axes = plt.subplots(1, 3, figsize=(12, 3.6), sharex=True)
for dim, (ax, name) in enumerate(zip(axes, "xyz", strict=True)):
    for d in demos:
        ax.plot(d.times / d.times[-1], d.poses[:, dim], color="0.6", lw=0.8)
    for p, label, color in ((promp, "fitted", "tab:blue"), (conditioned, "conditioned", "tab:orange")):
        mean, sd = p.mean_trajectory(phase)[:, dim], np.sqrt(p.variance_trajectory(phase)[:, dim])
        ax.plot(phase, mean, color=color, label=label)
        ax.fill_between(phase, mean - 2 * sd, mean + 2 * sd, color=color, alpha=0.25)
    ax.plot(via_phase, via[dim], "k*", ms=10, label="via-point")
    ax.set(xlabel="phase", ylabel=f"{name} [m]", title=f"{name}: mean ± 2 sd")
axes[0].legend(fontsize=8)
fig.tight_layout()
fig.savefig(out / "promp_conditioning.png", dpi=100)

before, after = (np.trace(p.marginal_at(via_phase)[1][:3, :3]) for p in (promp, conditioned))
print(f"position variance at the via-point (m^2): before={before:.3e} after={after:.3e}")
print(f"wrote {out / 'promp_conditioning.png'}")
