"""emosim.geometry: known rotations and round trips between matrices, Euler angles and quaternions."""

from __future__ import annotations

import numpy as np
import pytest

from emosim.errors import ConfigError
from emosim.geometry import (
    axis_rotation,
    euler_to_matrix,
    matrix_to_euler,
    matrix_to_quat,
    normalize,
    orthonormal_frames,
    quat_between,
    quat_rotate,
    quat_to_matrix,
    rotate,
    rotation_2d,
    rotation_between,
    rotation_z,
)


def _random_rotations(n: int, seed: int) -> np.ndarray:
    q = np.random.default_rng(seed).normal(size=(n, 4))
    return quat_to_matrix(q / np.linalg.norm(q, axis=1, keepdims=True))


@pytest.mark.parametrize("axis, vec, expected", [
    (0, [0, 1, 0], [0, 0, 1]),   # a quarter turn about +x takes +y to +z
    (1, [0, 0, 1], [1, 0, 0]),   # about +y: +z to +x
    (2, [1, 0, 0], [0, 1, 0]),   # about +z: +x to +y
])
def test_a_quarter_turn_about_each_axis_is_right_handed(axis, vec, expected):
    np.testing.assert_allclose(axis_rotation(axis, np.pi / 2) @ vec, expected, atol=1e-15)
    np.testing.assert_allclose(rotate(axis_rotation(axis, np.full(3, np.pi / 2)), vec), [expected] * 3, atol=1e-15)


def test_rotation_z_and_the_planar_rotation_agree_with_the_axis_rotation():
    angles = np.linspace(-3, 3, 7)
    np.testing.assert_array_equal(rotation_z(angles), axis_rotation(2, angles))
    np.testing.assert_array_equal(rotation_2d(angles), axis_rotation(2, angles)[:, :2, :2])
    assert rotation_z(0.3).shape == (3, 3)


def test_axis_rotations_are_orthonormal_with_determinant_one():
    r = axis_rotation(1, np.random.default_rng(0).uniform(-np.pi, np.pi, 50))
    np.testing.assert_allclose(r @ np.swapaxes(r, -1, -2), np.broadcast_to(np.eye(3), r.shape), atol=1e-14)
    np.testing.assert_allclose(np.linalg.det(r), 1.0, atol=1e-14)


def test_euler_angles_compose_intrinsically():
    # ZX: first about z, then about the new x: R = Rz(90) Rx(90) takes +y to +z
    np.testing.assert_allclose(euler_to_matrix(np.array([90.0, 90.0]), "ZX") @ [0, 1, 0], [0, 0, 1], atol=1e-12)
    np.testing.assert_allclose(euler_to_matrix(np.array([30.0, -20.0, 50.0]), "zxy"),
                               axis_rotation(2, np.radians(30)) @ axis_rotation(0, np.radians(-20))
                               @ axis_rotation(1, np.radians(50)), atol=1e-15)


@pytest.mark.parametrize("order", ["ZXY", "XYZ", "YZX", "ZYX"])
def test_matrix_euler_matrix_round_trip(order):
    r = _random_rotations(40, seed=1)
    np.testing.assert_allclose(euler_to_matrix(matrix_to_euler(r, order), order), r, atol=1e-10)


def test_a_bad_rotation_order_is_a_config_error():
    with pytest.raises(ConfigError, match="unknown rotation order 'ZQY'"):
        euler_to_matrix(np.zeros(3), "ZQY")
    with pytest.raises(ConfigError, match="rotation order 'ZXY' has 3 axes for 2 angles"):
        euler_to_matrix(np.zeros(2), "ZXY")


def test_quaternion_matrix_round_trips():
    r = _random_rotations(30, seed=2)
    q = matrix_to_quat(r)
    assert np.all(q[:, 0] >= 0) and np.allclose(np.linalg.norm(q, axis=1), 1.0)
    np.testing.assert_allclose(quat_to_matrix(q), r, atol=1e-12)
    np.testing.assert_allclose(matrix_to_quat(quat_to_matrix(q)), q, atol=1e-12)
    # a half turn about z is (0, 0, 0, 1)
    np.testing.assert_allclose(matrix_to_quat(rotation_z(np.pi)), [0, 0, 0, 1], atol=1e-12)


def test_quat_rotate_matches_the_matrix():
    rng = np.random.default_rng(3)
    q = normalize(rng.normal(size=(20, 4)))
    v = rng.normal(size=(20, 3))
    np.testing.assert_allclose(quat_rotate(q, v), rotate(quat_to_matrix(q), v), atol=1e-12)


def test_shortest_arcs_take_u_onto_v_including_antiparallel():
    rng = np.random.default_rng(4)
    u = normalize(rng.normal(size=(10, 3)))
    v = normalize(rng.normal(size=(10, 3)))
    v[0] = -u[0]  # antiparallel
    v[1] = u[1]  # identical
    np.testing.assert_allclose(rotate(rotation_between(u, v), u), v, atol=1e-12)
    np.testing.assert_allclose(rotation_between(u, v)[1], np.eye(3), atol=1e-12)
    q = quat_between(u[2], v)
    np.testing.assert_allclose(quat_rotate(q, np.broadcast_to(u[2], v.shape)), v, atol=1e-12)
    np.testing.assert_allclose(quat_rotate(quat_between(u[2], -u[2:3]), u[2:3]), -u[2:3], atol=1e-12)


def test_orthonormal_frames():
    rng = np.random.default_rng(5)
    a, b = rng.normal(size=(8, 3)), rng.normal(size=(8, 3))
    f = orthonormal_frames(a, b)
    np.testing.assert_allclose(f @ np.swapaxes(f, -1, -2), np.broadcast_to(np.eye(3), f.shape), atol=1e-12)
    np.testing.assert_allclose(f[..., 0], normalize(a), atol=1e-12)
    assert np.all((f[..., 1] * b).sum(-1) > 0), "the second column leans towards b"
    assert orthonormal_frames(a, 2 * a) is None
