"""The reach's wrist path: quaternions of any rotation, half turns included, and interpolation."""
import numpy as np
from scipy.spatial.transform import Rotation

from handshape_addon.solver.animation import Key, interpolate, quaternion_of


def rotation_matrix(q):
    w, x, y, z = q
    return Rotation.from_quat([x, y, z, w]).as_matrix()


def test_quaternions_give_back_their_rotations_half_turns_included():
    rotations = list(Rotation.random(500, random_state=3).as_matrix())
    axes = np.random.default_rng(4).normal(size=(200, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    # A half turn's matrix is symmetric: the axis must come from its columns, not the
    # (vanishing) antisymmetric part.
    rotations += [2 * np.outer(a, a) - np.eye(3) for a in axes]
    for m in rotations:
        q = quaternion_of(m)
        assert q[0] >= 0 and abs(np.linalg.norm(q) - 1) < 1e-12
        np.testing.assert_allclose(rotation_matrix(q), m, atol=1e-12)


def test_the_path_to_a_half_turn_ends_on_it():
    axis = np.array([0.61, -0.22, 0.76])
    axis /= np.linalg.norm(axis)
    end = np.eye(4)
    end[:3, :3] = 2 * np.outer(axis, axis) - np.eye(3)
    start = Key(1, np.zeros(19), np.eye(4))
    _, wrists = interpolate(start, Key(21, np.zeros(19), end), np.linspace(0, 1, 5))
    np.testing.assert_allclose(wrists[-1], end, atol=1e-12)
    # Halfway it has turned a quarter turn about that axis.
    np.testing.assert_allclose(wrists[2][:3, :3], Rotation.from_rotvec(np.pi / 2 * axis).as_matrix(), atol=1e-9)
