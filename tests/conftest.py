"""Shared builders for the core tests: random smooth pose trajectories, libraries and GMMs."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation, Slerp

from alpromp.library import ProMPLibrary
from alpromp.via_points import GraspPoseGMM


def random_spd(rng: np.random.Generator, n: int, scale: float = 1.0, cond: float = 10.0) -> np.ndarray:
    """A random symmetric positive-definite matrix with eigenvalues in ``scale * [1/cond, 1]``."""
    q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    eig = scale * np.exp(rng.uniform(-np.log(cond), 0.0, n))
    return (q * eig) @ q.T


def smooth_pose_trajectory(rng: np.random.Generator, n_steps: int = 40) -> np.ndarray:
    """A random smooth end-effector trajectory ``(n_steps, 7)`` (scalar-first quaternions).

    Starts somewhere above the table and ends near a random grasp pose on the table region; the
    orientation interpolates (slerp) between two random rotations, so the end quaternions of
    different trajectories fall in either hemisphere of one another.
    """
    s = np.linspace(0.0, 1.0, n_steps)
    start = np.array([0.3, 0.0, 0.5]) + rng.normal(0, 0.05, 3)
    end = np.array([rng.uniform(0.35, 0.8), rng.uniform(-0.25, 0.25), rng.uniform(0.05, 0.15)])
    wiggle = rng.normal(0, 0.03, 3)
    pos = start + (end - start) * s[:, None] + np.sin(np.pi * s)[:, None] * wiggle
    r0, r1 = Rotation.random(2, random_state=rng.integers(1 << 31))
    key = Rotation.concatenate([r0, r1])
    quat_xyzw = Slerp([0.0, 1.0], key)(s).as_quat()
    quat = np.concatenate([quat_xyzw[:, 3:], quat_xyzw[:, :3]], axis=1)
    return np.concatenate([pos, quat], axis=1)


def build_library(
    rng: np.random.Generator,
    n_clusters: int,
    n_basis: int = 6,
    per_cluster: int = 3,
    gamma: float = 1e-2,
) -> ProMPLibrary:
    """A library with (about) ``n_clusters`` ProMPs, each fitted from a few perturbed demos.

    A fixed threshold makes small perturbations of a cluster's base trajectory join its ProMP
    (so covariances are not isotropic) while distinct random trajectories found new ProMPs.
    """
    threshold = 4.0 if per_cluster > 1 else 1e-9  # single demos: every one founds a ProMP
    lib = ProMPLibrary(n_basis=n_basis, gamma=gamma, threshold=threshold, seed=int(rng.integers(1000)))
    for _ in range(n_clusters):
        base = smooth_pose_trajectory(rng)
        for k in range(per_cluster):
            demo = base.copy()
            if k:
                demo[:, :3] += rng.normal(0, 2e-3, 3) * np.sin(np.linspace(0, np.pi, len(demo)))[:, None]
                demo[:, 3:] += rng.normal(0, 2e-3, 4)
                demo[:, 3:] /= np.linalg.norm(demo[:, 3:], axis=1, keepdims=True)
            lib.add_demo(demo)
    return lib


def build_gmm(rng: np.random.Generator, n_components: int, object_height: float = 0.05) -> GraspPoseGMM:
    """A grasp GMM set directly: means near a top grasp in the object frame, random SPD covs."""
    gmm = GraspPoseGMM(object_height=object_height)
    w = rng.uniform(0.5, 1.5, n_components)
    means = np.zeros((n_components, 7))
    for r in range(n_components):
        means[r, :3] = rng.normal([0.0, 0.0, 0.05], 0.03)
        q = Rotation.random(random_state=rng.integers(1 << 31)).as_quat()
        means[r, 3:] = np.concatenate([q[3:], q[:3]])
    covs = np.stack([random_spd(rng, 7, scale=2e-3, cond=30.0) for _ in range(n_components)])
    gmm.weights_ = w / w.sum()
    gmm.means_ = means
    gmm.covariances_ = covs
    gmm.n_components_ = n_components
    return gmm


def random_contexts(rng: np.random.Generator, n: int) -> np.ndarray:
    """Contexts uniformly over the paper's table region and all yaws."""
    return np.column_stack(
        [rng.uniform(0.35, 0.8, n), rng.uniform(-0.25, 0.25, n), rng.uniform(-np.pi, np.pi, n)]
    )


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)
