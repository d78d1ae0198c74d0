"""Pose convention and quaternion algebra: round trips (hypothesis) and agreement with scipy."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.spatial.transform import Rotation

from alpromp.poses import (
    align_hemisphere,
    check_poses,
    check_unit_quaternions,
    compose,
    invert,
    make_continuous,
    quat_conjugate,
    quat_left_matrix,
    quat_multiply,
    quat_to_matrix,
    wxyz_to_xyzw,
    xyzw_to_wxyz,
    yaw_quaternion,
)

finite = st.floats(-10.0, 10.0, allow_nan=False, allow_infinity=False)
quat_raw = arrays(np.float64, 4, elements=st.floats(-1.0, 1.0, allow_nan=False)).filter(
    lambda q: np.linalg.norm(q) > 0.1
)


@st.composite
def poses(draw):
    q = draw(quat_raw)
    p = draw(arrays(np.float64, 3, elements=finite))
    return np.concatenate([p, q / np.linalg.norm(q)])


def same_rotation(q, p, atol=1e-9):
    """Unit quaternions equal up to the double cover."""
    return np.allclose(q, p, atol=atol) or np.allclose(q, -p, atol=atol)


IDENTITY = np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
SETTINGS = settings(max_examples=60, deadline=None)


@SETTINGS
@given(poses())
def test_invert_round_trips(a):
    for pair in (compose(invert(a), a), compose(a, invert(a))):
        np.testing.assert_allclose(pair[:3], 0.0, atol=1e-9)
        assert same_rotation(pair[3:], IDENTITY[3:])
    np.testing.assert_allclose(invert(invert(a)), a, atol=1e-12)


@SETTINGS
@given(poses(), poses(), poses())
def test_compose_is_associative_and_inverts(a, b, c):
    np.testing.assert_allclose(compose(compose(a, b), c), compose(a, compose(b, c)), atol=1e-9)
    # invert(a o b) = invert(b) o invert(a), and a^-1 o (a o b) = b
    np.testing.assert_allclose(invert(compose(a, b)), compose(invert(b), invert(a)), atol=1e-9)
    np.testing.assert_allclose(compose(invert(a), compose(a, b)), b, atol=1e-9)


@SETTINGS
@given(poses(), poses(), arrays(np.float64, 3, elements=finite))
def test_compose_agrees_with_scipy(a, b, point):
    ra, rb = Rotation.from_quat(wxyz_to_xyzw(a[3:])), Rotation.from_quat(wxyz_to_xyzw(b[3:]))
    ab = compose(a, b)
    np.testing.assert_allclose(ab[:3], a[:3] + ra.apply(b[:3]), atol=1e-9)
    assert same_rotation(ab[3:], xyzw_to_wxyz((ra * rb).as_quat()))
    np.testing.assert_allclose(quat_to_matrix(a[3:]), ra.as_matrix(), atol=1e-12)
    # the pose maps points like scipy's rotation followed by the translation
    transformed = compose(a, np.concatenate([point, [1.0, 0, 0, 0]]))[:3]
    np.testing.assert_allclose(transformed, ra.apply(point) + a[:3], atol=1e-9)


@SETTINGS
@given(quat_raw, quat_raw)
def test_hamilton_product_is_linear_left_multiplication(q, p):
    np.testing.assert_allclose(quat_left_matrix(q) @ p, quat_multiply(q, p), atol=1e-12)
    qn = q / np.linalg.norm(q)
    np.testing.assert_allclose(quat_left_matrix(qn) @ quat_left_matrix(qn).T, np.eye(4), atol=1e-12)
    np.testing.assert_allclose(quat_multiply(qn, quat_conjugate(qn)), [1, 0, 0, 0], atol=1e-12)


def test_scalar_order_conversions():
    rng = np.random.default_rng(0)
    q = rng.normal(size=(5, 3, 4))
    np.testing.assert_array_equal(xyzw_to_wxyz(wxyz_to_xyzw(q)), q)
    np.testing.assert_array_equal(wxyz_to_xyzw(q)[..., 3], q[..., 0])
    np.testing.assert_array_equal(xyzw_to_wxyz(q)[..., 0], q[..., 3])


def test_yaw_quaternion_agrees_with_scipy():
    yaws = np.linspace(-np.pi, np.pi, 13)
    ref = xyzw_to_wxyz(Rotation.from_euler("z", yaws[:, None]).as_quat())
    ours = yaw_quaternion(yaws)
    for a, b in zip(ours, ref, strict=True):
        assert same_rotation(a, b, atol=1e-12)


def test_make_continuous_and_align_hemisphere():
    rng = np.random.default_rng(1)
    key = Rotation.from_euler("zyx", np.cumsum(rng.normal(0, 0.05, (50, 3)), axis=0))
    q = xyzw_to_wxyz(key.as_quat())
    flips = np.where(rng.random(50) < 0.5, -1.0, 1.0)
    noisy = q * flips[:, None]
    original = noisy.copy()
    cont = make_continuous(noisy)
    np.testing.assert_array_equal(noisy, original)  # no mutation
    assert np.all(np.einsum("ti,ti->t", cont[1:], cont[:-1]) >= 0)
    np.testing.assert_allclose(np.abs(cont), np.abs(q))
    poses_ = np.concatenate([rng.normal(size=(50, 3)), noisy], axis=1)
    aligned = align_hemisphere(poses_, q[0])
    np.testing.assert_array_equal(aligned[:, :3], poses_[:, :3])
    assert np.all(aligned[:, 3:] @ q[0] >= 0)


def test_check_quaternions_and_poses():
    q = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.6, 0.8, 0.0]]) * 1.001
    np.testing.assert_allclose(np.linalg.norm(check_unit_quaternions(q), axis=1), 1.0)
    with pytest.raises(ValueError, match="zero quaternion"):
        check_unit_quaternions(np.zeros((2, 4)))
    with pytest.raises(ValueError, match=r"not a unit quaternion \(norm 2"):
        check_unit_quaternions([[2.0, 0.0, 0.0, 0.0]])
    with pytest.raises(ValueError, match="last dimension of 4"):
        check_unit_quaternions(np.ones((2, 3)))
    with pytest.raises(ValueError, match="NaN or inf"):
        check_unit_quaternions([np.nan, 0, 0, 1])
    with pytest.raises(ValueError, match="last dimension of 7"):
        check_poses(np.ones((3, 6)))
    with pytest.raises(ValueError, match="poses quaternion is not a unit quaternion"):
        check_poses([[0, 0, 0, 0.5, 0, 0, 0]])
    raw = np.array([[1.0, 2.0, 3.0, 1.001, 0, 0, 0]])
    out = check_poses(raw)
    assert raw[0, 3] == 1.001 and out[0, 3] == pytest.approx(1.0)
