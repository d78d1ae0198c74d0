"""Benchmark of the vectorised acquisition functions against a per-candidate peer loop.

Run with ``PYTHONPATH=src python benchmarks/acquisition.py``. Everything runs on one core (BLAS
and OpenMP thread pools are limited to one thread before numpy is imported).

Setup: a library of 10 ProMPs (20 basis functions, 7-D pose states) grown from random smooth
demonstrations, and a grasp GMM with 3 components set directly. Timed:

* ``greatest_mahalanobis`` and Max Entropy (``log_likelihoods`` + posteriors + entropy) on the
  paper's grid (x every 5 cm in [0.35, 0.80], y every 5 cm in [-0.20, 0.20], 8 yaws: 720
  candidates) and on 100,000 random candidates over the table region;
* the peer loop: for each candidate, each ProMP and each component, condition a
  ``movement_primitives.promp.ProMP`` with ``condition_position`` on the transformed grasp pose
  and evaluate the conditioned marginal with ``scipy.stats.multivariate_normal``. It is timed on
  a subset of candidates and extrapolated per candidate (the output says so).

The last line is machine-readable:
``grid700_ms=<float> random100k_ms=<float> speedup_vs_peer=<float>``.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "BLIS_NUM_THREADS"):
    os.environ[_var] = "1"

import time  # noqa: E402

import numpy as np  # noqa: E402
from scipy.spatial.transform import Rotation, Slerp  # noqa: E402
from scipy.special import logsumexp  # noqa: E402
from scipy.stats import multivariate_normal  # noqa: E402

from alpromp import acquisition, strategies  # noqa: E402
from alpromp.library import ProMPLibrary  # noqa: E402
from alpromp.via_points import GraspPoseGMM, StartPoseModel  # noqa: E402

N_PROMPS = 10
N_COMPONENTS = 3
N_PEER = 20
N_RANDOM = 100_000


def _demo(rng: np.random.Generator, end: np.ndarray, key: Rotation, n_steps: int = 60) -> np.ndarray:
    s = np.linspace(0.0, 1.0, n_steps)
    start = np.array([0.3, 0.0, 0.5])
    pos = start + (end - start) * s[:, None] + np.sin(np.pi * s)[:, None] * rng.normal(0, 0.01, 3)
    q = Slerp([0.0, 1.0], key)(s).as_quat()
    return np.concatenate([pos, q[:, 3:], q[:, :3]], axis=1)


def build_library(rng: np.random.Generator) -> ProMPLibrary:
    """10 ProMPs, each grown from 4 demonstrations around its own grasp pose."""
    # the first version's (paper's) update keeps these clusters apart at this fixed threshold
    lib = ProMPLibrary(n_basis=20, threshold=25.0, seed=0, prior_update="previous", map_weight=0.5)
    for _ in range(N_PROMPS):
        end = np.array([rng.uniform(0.35, 0.8), rng.uniform(-0.25, 0.25), 0.1])
        other = Rotation.random(random_state=rng.integers(1 << 30))
        keys = Rotation.concatenate([Rotation.identity(), other])
        for k in range(4):
            jitter = rng.normal(0, 0.005 * (k > 0), 3)
            lib.add_demo(_demo(rng, end + jitter, keys), np.linspace(0, 3.0, 60))
    if lib.n_promps != N_PROMPS:
        raise RuntimeError(f"expected {N_PROMPS} ProMPs, got {lib.n_promps}")
    return lib


def build_gmm(rng: np.random.Generator) -> GraspPoseGMM:
    """A 3-component grasp GMM set directly (top and side grasps in the object frame)."""
    gmm = GraspPoseGMM(object_height=0.05)
    means = np.zeros((N_COMPONENTS, 7))
    covs = np.empty((N_COMPONENTS, 7, 7))
    for r in range(N_COMPONENTS):
        means[r, :3] = [0.0, 0.0, 0.05 + 0.02 * r]
        q = Rotation.from_euler("xz", [np.pi, r * np.pi / 3]).as_quat()
        means[r, 3:] = np.concatenate([q[3:], q[:3]])
        a = rng.normal(0, 0.01, (7, 7))
        covs[r] = a @ a.T + 1e-4 * np.eye(7)
    gmm.weights_ = np.array([0.5, 0.3, 0.2])
    gmm.means_, gmm.covariances_, gmm.n_components_ = means, covs, N_COMPONENTS
    return gmm


def paper_grid() -> np.ndarray:
    xs = np.arange(0.35, 0.80 + 1e-9, 0.05)
    ys = np.arange(-0.20, 0.20 + 1e-9, 0.05)
    yaws = np.linspace(-np.pi, np.pi, 8, endpoint=False)
    x, y, yaw = np.meshgrid(xs, ys, yaws, indexing="ij")
    return np.column_stack([x.ravel(), y.ravel(), yaw.ravel()])


def max_entropy(lib, gmm, ctx):
    return acquisition.max_entropy(acquisition.class_posteriors(acquisition.log_likelihoods(lib, gmm, ctx)))


def best_time(fn, repeats: int) -> float:
    """Smallest wall time of ``repeats`` calls, in milliseconds."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1e3 * min(times)


def peer_log_likelihoods(peers, noise, gmm, ctx) -> np.ndarray:
    """Per-candidate loop conditioning ``movement_primitives`` ProMPs (the natural peer code)."""
    flip = np.diag([1.0, 1.0, 1.0, -1.0, -1.0, -1.0, -1.0])
    out = np.empty((len(ctx), len(peers)))
    for c, eta in enumerate(ctx):
        means, covs = gmm.in_base_frame(eta[None])
        for j, peer in enumerate(peers):
            psi = np.kron(np.eye(7), peer._rbfs_1d_point(1.0)[:, None])  # (7 n, 7)
            m_j = psi.T @ peer.weight_mean
            terms = []
            for r in range(gmm.n_components_):
                y, cov = means[0, r], covs[0, r]
                if y[3:] @ m_j[3:] < 0:
                    y, cov = flip @ y, flip @ cov @ flip
                cond = peer.condition_position(y, cov, t=1.0, t_max=1.0)
                mean = psi.T @ cond.weight_mean
                var = psi.T @ cond.weight_cov @ psi + noise
                terms.append(np.log(gmm.weights_[r]) + multivariate_normal.logpdf(y, mean, var))
            out[c, j] = logsumexp(terms)
    return out


def main() -> None:
    from movement_primitives.promp import ProMP as PeerProMP

    rng = np.random.default_rng(0)
    lib = build_library(rng)
    gmm = build_gmm(rng)
    grid = paper_grid()
    low, high = np.array([0.35, -0.25, -np.pi]), np.array([0.80, 0.25, np.pi])
    rand = low + (high - low) * rng.random((N_RANDOM, 3))

    # warm-up (imports, caches) and a correctness check against the peer on a subset
    peers = [
        PeerProMP(7, p.n_basis).from_weight_distribution(p.mean_.copy(), p.cov_.copy()) for p in lib.promps_
    ]
    pick = np.random.default_rng(1).choice(len(grid), N_PEER, replace=False)
    subset = grid[pick]
    # both evaluation paths: the grid's shared per-yaw factorisations and the yaw polynomials
    ours_sub = np.stack(
        [acquisition.log_likelihoods(lib, gmm, grid)[pick], acquisition.log_likelihoods(lib, gmm, subset)]
    )
    t0 = time.perf_counter()
    peer_sub = peer_log_likelihoods(peers, lib.promps_[0].noise_, gmm, subset)
    peer_ms_per_candidate = 1e3 * (time.perf_counter() - t0) / N_PEER
    max_dev = float(np.max(np.abs(ours_sub - peer_sub) / np.maximum(1.0, np.abs(peer_sub))))
    gm_sub = acquisition.greatest_mahalanobis(lib, gmm, rand[:3000])
    gm_dev = float(
        np.max(
            np.abs(
                gm_sub
                / acquisition.mahalanobis_distances(lib, gmm, rand[:3000]).reshape(3000, -1).min(axis=1)
                - 1.0
            )
        )
    )

    grid_gm = best_time(lambda: acquisition.greatest_mahalanobis(lib, gmm, grid), 30)
    grid_me = best_time(lambda: max_entropy(lib, gmm, grid), 30)
    rand_gm = best_time(lambda: acquisition.greatest_mahalanobis(lib, gmm, rand), 3)
    rand_me = best_time(lambda: max_entropy(lib, gmm, rand), 3)

    # the default object-frame learner's via-point (the start pose seen from the object, phase 0)
    # takes the plain batched path; its cost depends on the sizes only, so this library will do
    start = StartPoseModel(object_height=0.05).fit(np.array([[0.45, 0.0, 0.25, 0.0, 0.0, 1.0, 0.0]]))
    start_gm = best_time(lambda: acquisition.greatest_mahalanobis(lib, start, grid, 0.0), 10)
    start_me = best_time(
        lambda: strategies.utilities("max_entropy", lib, start, grid, 0.0, likelihood="marginal"), 10
    )
    grid_ms = max(grid_gm, grid_me)
    rand_ms = max(rand_gm, rand_me)
    peer_grid_ms = peer_ms_per_candidate * len(grid)
    speedup = peer_grid_ms / grid_ms

    print(
        f"library: {lib.n_promps} ProMPs x {lib.n_basis} basis functions, d = 7; "
        f"grasp GMM: {gmm.n_components_} components; one thread"
    )
    print(
        f"peer loop (movement_primitives condition_position + scipy logpdf): timed on {N_PEER} "
        f"grid candidates, {peer_ms_per_candidate:.2f} ms per candidate, extrapolated to "
        f"{len(grid)} candidates: {peer_grid_ms:.0f} ms"
    )
    print(f"max relative deviation of log p(eta|z) from the peer loop on those candidates: {max_dev:.2e}")
    print(f"max relative deviation of the large-batch greatest_mahalanobis from direct solves: {gm_dev:.2e}")
    print()
    print(f"{'candidates':>22} | {'greatest_mahalanobis':>21} | {'max_entropy':>12}")
    print(f"{'-' * 22}-+-{'-' * 21}-+-{'-' * 12}")
    print(f"{f'grid ({len(grid)})':>22} | {grid_gm:18.2f} ms | {grid_me:9.2f} ms")
    print(f"{f'random ({N_RANDOM})':>22} | {rand_gm:18.1f} ms | {rand_me:9.1f} ms")
    print(f"{'grid, start via-point':>22} | {start_gm:18.2f} ms | {start_me:9.2f} ms")
    print()
    status = ["met" if ok else "MISSED" for ok in (grid_ms < 5, rand_ms < 1000, speedup >= 1000)]
    print(f"targets: grid < 5 ms ({status[0]}), 100k < 1000 ms ({status[1]}), >= 1000x peer ({status[2]})")
    print(
        f"grid700_ms={grid_ms:.3f} random100k_ms={rand_ms:.1f} speedup_vs_peer={speedup:.0f} "
        f"start_grid700_ms={max(start_gm, start_me):.3f}"
    )


if __name__ == "__main__":
    main()
