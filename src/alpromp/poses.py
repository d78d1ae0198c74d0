"""End-effector poses: the one pose convention of alpromp and quaternion algebra.

Convention
----------
A pose is a float array of shape ``(..., 7)``: the position ``(x, y, z)`` in metres followed
by a unit quaternion in **scalar-first** order ``(qw, qx, qy, qz)`` (as in pytransform3d and
MuJoCo). scipy's :class:`~scipy.spatial.transform.Rotation` and ROS tf use scalar-last order;
convert with :func:`wxyz_to_xyzw` / :func:`xyzw_to_wxyz` at the boundary, nowhere else.

The Hamilton product :math:`q \\otimes p` is linear in ``p``:
:math:`q \\otimes p = L(q)\\,p` with the left-multiplication matrix :func:`quat_left_matrix`.
For a unit ``q``, ``L(q)`` is orthogonal.
"""

from __future__ import annotations

import numpy as np

from alpromp._validation import as_finite_array

POSE_DIM = 7
QUAT_SLICE = slice(3, 7)
POS_SLICE = slice(0, 3)


def wxyz_to_xyzw(q: np.ndarray) -> np.ndarray:
    """Reorder quaternions from scalar-first to scalar-last (a copy)."""
    q = np.asarray(q, dtype=float)
    return np.concatenate([q[..., 1:4], q[..., :1]], axis=-1)


def xyzw_to_wxyz(q: np.ndarray) -> np.ndarray:
    """Reorder quaternions from scalar-last to scalar-first (a copy)."""
    q = np.asarray(q, dtype=float)
    return np.concatenate([q[..., 3:4], q[..., :3]], axis=-1)


def check_unit_quaternions(q: np.ndarray, name: str = "quaternion", tol: float = 1e-2) -> np.ndarray:
    """Validate quaternions and return them renormalised.

    Parameters
    ----------
    q : array_like, shape (..., 4)
        Quaternions, scalar-first.
    name : str
        Name used in error messages.
    tol : float
        Largest accepted deviation ``| ||q|| - 1 |``; smaller drift is renormalised.

    Raises
    ------
    ValueError
        If ``q`` has the wrong shape, is not finite, is (near) zero or is far from unit norm.
    """
    q = as_finite_array(q, name)
    if q.shape[-1:] != (4,):
        raise ValueError(f"{name} must have a last dimension of 4, got shape {q.shape}")
    norms = np.linalg.norm(q, axis=-1)
    if np.any(norms < 1e-8):
        raise ValueError(f"{name} contains a zero quaternion")
    bad = np.abs(norms - 1.0) > tol
    if np.any(bad):
        idx = np.argwhere(bad)[0]
        raise ValueError(
            f"{name} is not a unit quaternion (norm {norms[tuple(idx)]:.4g} at index "
            f"{tuple(int(i) for i in idx)}; tolerance {tol})"
        )
    return q / norms[..., None]


def check_poses(poses: np.ndarray, name: str = "poses") -> np.ndarray:
    """Validate an array of poses ``(..., 7)`` and return a copy with unit quaternions."""
    poses = as_finite_array(poses, name)
    if poses.shape[-1:] != (POSE_DIM,):
        raise ValueError(
            f"{name} must have a last dimension of 7 (x, y, z, qw, qx, qy, qz), got shape {poses.shape}"
        )
    out = poses.copy()
    out[..., QUAT_SLICE] = check_unit_quaternions(poses[..., QUAT_SLICE], f"{name} quaternion")
    return out


def quat_multiply(q: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Hamilton product ``q ⊗ p`` of scalar-first quaternions (broadcasting)."""
    q = np.asarray(q, dtype=float)
    p = np.asarray(p, dtype=float)
    w1, x1, y1, z1 = np.moveaxis(q, -1, 0)
    w2, x2, y2, z2 = np.moveaxis(p, -1, 0)
    return np.stack(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ],
        axis=-1,
    )


def quat_conjugate(q: np.ndarray) -> np.ndarray:
    """Conjugate (the inverse of a unit quaternion)."""
    q = np.asarray(q, dtype=float)
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def quat_left_matrix(q: np.ndarray) -> np.ndarray:
    """Matrix ``L(q)`` with ``q ⊗ p = L(q) p``; shape ``(..., 4, 4)``.

    .. math::
        L(q) = \\begin{pmatrix} w & -x & -y & -z \\\\ x & w & -z & y \\\\
               y & z & w & -x \\\\ z & -y & x & w \\end{pmatrix}
    """
    q = np.asarray(q, dtype=float)
    w, x, y, z = np.moveaxis(q, -1, 0)
    rows = [
        [w, -x, -y, -z],
        [x, w, -z, y],
        [y, z, w, -x],
        [z, -y, x, w],
    ]
    return np.stack([np.stack(r, axis=-1) for r in rows], axis=-2)


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(..., 3, 3)`` of unit scalar-first quaternions."""
    q = np.asarray(q, dtype=float)
    w, x, y, z = np.moveaxis(q, -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=-2,
    )


def yaw_quaternion(yaw: np.ndarray) -> np.ndarray:
    """Scalar-first quaternion of a rotation by ``yaw`` about the z axis."""
    yaw = np.asarray(yaw, dtype=float)
    zeros = np.zeros_like(yaw)
    return np.stack([np.cos(yaw / 2), zeros, zeros, np.sin(yaw / 2)], axis=-1)


def compose(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Compose poses: ``a ∘ b`` (``b`` expressed in the frame of ``a``), broadcasting.

    With :math:`a = (p_a, q_a)` and :math:`b = (p_b, q_b)`:
    :math:`a \\circ b = (p_a + R(q_a) p_b,\\; q_a \\otimes q_b)`.
    """
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    rot = quat_to_matrix(a[..., QUAT_SLICE])
    pos = a[..., POS_SLICE] + np.einsum("...ij,...j->...i", rot, b[..., POS_SLICE])
    quat = quat_multiply(a[..., QUAT_SLICE], b[..., QUAT_SLICE])
    return np.concatenate([pos, quat], axis=-1)


def invert(a: np.ndarray) -> np.ndarray:
    """Inverse pose: ``invert(a) ∘ a`` is the identity."""
    a = np.asarray(a, dtype=float)
    q_inv = quat_conjugate(a[..., QUAT_SLICE])
    rot_inv = quat_to_matrix(q_inv)
    pos = -np.einsum("...ij,...j->...i", rot_inv, a[..., POS_SLICE])
    return np.concatenate([pos, q_inv], axis=-1)


def rotation_angle(q: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Angle (radians, in ``[0, pi]``) of the rotation between unit quaternions ``q`` and ``p``
    ``(..., 4)``: :math:`2 \\arccos |\\langle q, p \\rangle|` (either sign of each)."""
    dot = np.abs(np.sum(np.asarray(q, dtype=float) * np.asarray(p, dtype=float), axis=-1))
    return 2.0 * np.arccos(np.minimum(dot, 1.0))


#: Above this :math:`|\langle q_0, q_1 \rangle|` (rotations less than about 3.6 degrees
#: apart) :func:`slerp` interpolates linearly and renormalises: off by at most 1e-6 rad there.
SLERP_LINEAR_DOT = 0.9995


def slerp(q0: np.ndarray, q1: np.ndarray, fractions: np.ndarray) -> np.ndarray:
    """Spherical linear interpolation from unit quaternions ``q0`` to ``q1`` at ``fractions``.

    ``q0`` and ``q1`` are ``(4,)`` (one pair, at every fraction: ``fractions`` ``(n,)`` gives
    ``(n, 4)``) or ``(n, 4)`` (row-wise pairs, ``fractions`` ``(n,)``). ``q1`` is taken in the
    hemisphere of ``q0`` (the shorter way round); nearly equal rotations
    (:data:`SLERP_LINEAR_DOT`) are interpolated linearly. The result is renormalised.
    """
    q0 = np.asarray(q0, dtype=float)
    q1 = np.asarray(q1, dtype=float)
    w = np.asarray(fractions, dtype=float)[..., None]
    dot = np.sum(q0 * q1, axis=-1, keepdims=True)
    q1 = np.where(dot < 0.0, -q1, q1)
    dot = np.clip(np.abs(dot), -1.0, 1.0)
    near = dot > SLERP_LINEAR_DOT
    theta = np.arccos(dot)
    sin = np.where(near, 1.0, np.sin(theta))
    spherical = (np.sin((1 - w) * theta) * q0 + np.sin(w * theta) * q1) / sin
    out = np.where(near, q0 + w * (q1 - q0), spherical)
    return out / np.linalg.norm(out, axis=-1, keepdims=True)


def make_continuous(quats: np.ndarray) -> np.ndarray:
    """Flip quaternion signs along axis 0 so that consecutive quaternions have ``q_t·q_{t-1} >= 0``.

    Returns a copy; works on ``(T, 4)`` quaternions or ``(T, 7)`` poses.
    """
    arr = np.array(quats, dtype=float, copy=True)
    q = arr[..., -4:]
    dots = np.einsum("ti,ti->t", q[1:], q[:-1])
    flips = np.concatenate([[1.0], np.cumprod(np.where(dots < 0, -1.0, 1.0))])
    arr[..., -4:] = q * flips[:, None]
    return arr


def align_hemisphere(quats: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """Flip each quaternion (or pose) in ``quats`` into the hemisphere of ``reference``.

    ``quats`` has shape ``(..., 4)`` or ``(..., 7)``; ``reference`` is one quaternion (4,).
    Returns a copy.
    """
    arr = np.array(quats, dtype=float, copy=True)
    sign = np.where(arr[..., -4:] @ np.asarray(reference, dtype=float) < 0, -1.0, 1.0)
    arr[..., -4:] *= sign[..., None]
    return arr


def align_to_clusters(quats: np.ndarray, min_abs_dot: float = 0.5) -> np.ndarray:
    """Choose quaternion signs so that nearby rotations share a hemisphere (a copy).

    Aligning a whole set to one reference fails for rotations about 180 degrees away from it
    (their dot product with the reference is near 0, so the sign is arbitrary and one cluster
    splits into two antipodal ones). Instead, quaternions are visited in order; each is flipped
    towards the first earlier representative with ``|q · r| >= min_abs_dot`` or becomes a new
    representative. ``quats`` has shape ``(N, 4)`` or ``(N, 7)`` (poses).
    """
    arr = np.array(quats, dtype=float, copy=True)
    reps: list[np.ndarray] = []
    for q in arr[:, -4:]:
        for r in reps:
            dot = q @ r
            if abs(dot) >= min_abs_dot:
                if dot < 0:
                    q *= -1.0
                break
        else:
            reps.append(q.copy())
    return arr
