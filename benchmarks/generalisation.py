"""Benchmark: does the learned library generalise to new object poses?

Success on random continuous test poses against the number of random demonstrations (5 to all),
for the default and the paper's configuration; the ablation from the paper's method to the
default; the nearest-demonstration and contextual-ProMP baselines; 25 demonstrations chosen by
Greatest Mahalanobis; the teacher's own success as the ceiling. Writes
``results/generalisation/generalisation.{md,json}`` and a figure, prints the tables, and ends
with one machine-readable line.

The defaults are the reporting seeds (pool seed 1, test seed 2); hyper-parameters were chosen on
pool seed 0 and test seed 1 (``--pool-seed 0 --test-seed 1``). About 7 minutes on 2 cores.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

from alpromp.experiments.generalisation import Settings, run_generalisation  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--pool-seed", type=int, default=Settings.pool_seed)
    parser.add_argument("--test-seed", type=int, default=Settings.test_seed)
    parser.add_argument("--tests", type=int, default=Settings.n_test, help="number of test poses")
    parser.add_argument("--orders", type=int, default=Settings.n_orders, help="random demonstration orders")
    parser.add_argument("--out", default="results/generalisation")
    parser.add_argument("--jobs", type=int, default=-1)
    args = parser.parse_args()
    settings = Settings(
        pool_seed=args.pool_seed, test_seed=args.test_seed, n_test=args.tests, n_orders=args.orders
    )
    summary = run_generalisation(args.out, settings, n_jobs=args.jobs)
    print((Path(args.out) / "generalisation.md").read_text())
    h = summary["headline"]
    print(
        f"all_demos_success={h['all_demos_success']:.4f} gmd25_success={h['gmd25_success']:.4f} "
        f"paper_all_demos_success={h['paper_all_demos_success']:.4f} n_promps_all={h['n_promps_all']}"
    )


if __name__ == "__main__":
    main()
