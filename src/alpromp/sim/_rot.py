"""Rotation-matrix helpers for the simulator (quaternion algebra, slerp included, lives in
:mod:`alpromp.poses`)."""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial.transform import Rotation


def mat_to_quat(m: np.ndarray) -> np.ndarray:
    """Scalar-first quaternions ``(..., 4)`` (with ``qw >= 0``) from rotation matrices."""
    q = Rotation.from_matrix(np.asarray(m, dtype=float)).as_quat(scalar_first=True)
    return np.where(q[..., :1] < 0.0, -q, q)


def rot_error(r_target: np.ndarray, r_current: np.ndarray) -> tuple[np.ndarray, float]:
    """Rotation vector (world frame) taking ``r_current`` to ``r_target``, and its angle.

    Works for a single pair of ``(3, 3)`` matrices; accurate for all angles up to pi.
    """
    r = r_target @ r_current.T
    (a, b, c), (d, e, f), (g, h, i) = r.tolist()
    cos = 0.5 * (a + e + i - 1.0)
    vx, vy, vz = 0.5 * (h - f), 0.5 * (c - g), 0.5 * (d - b)
    if cos < -0.9:  # angle close to pi: the skew part is ill-conditioned
        vec = Rotation.from_matrix(r).as_rotvec()
        return vec, float(np.linalg.norm(vec))
    sin = math.sqrt(vx * vx + vy * vy + vz * vz)
    angle = math.atan2(sin, cos)
    k = angle / sin if sin > 1e-12 else 1.0
    return np.array([vx * k, vy * k, vz * k]), angle


def angle_between(r_a: np.ndarray, r_b: np.ndarray) -> np.ndarray:
    """Geodesic angle (radians) between stacks of rotation matrices ``(..., 3, 3)``."""
    tr = np.einsum("...ij,...ij->...", r_a, r_b)
    return np.arccos(np.clip(0.5 * (tr - 1.0), -1.0, 1.0))
