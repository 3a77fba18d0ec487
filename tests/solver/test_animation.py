"""The reach's wrist path: quaternions of any rotation, half turns included, and interpolation;
the closing of a kept wrist."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from handshape_addon.solver import load_model
from handshape_addon.solver.animation import Key, closing_keys, interpolate, penetration, quaternion_of
from handshape_addon.solver.kinematics import forward_kinematics
from handshape_addon.solver.precision_keep import plan_kept, preshape_angles
from handshape_addon.solver.surface import Cylinder
from handshape_addon.solver.tolerances import PENETRATION_TOL
from test_precision_keep import between_thumb_and_index, placed_wrist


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


def test_a_kept_wrist_closing_opens_then_closes_onto_the_grasp_without_moving_the_hand():
    model = load_model()
    wrist = placed_wrist()
    centre, axes = between_thumb_and_index(model, wrist)
    surface = Cylinder(centre, axes, 0.015, 0.08)
    best = plan_kept(model, surface, "PINCH", wrist).best
    start = preshape_angles(model) * 0.5
    keys, worst = closing_keys(model, surface, start, best.angles, best.open_angles, wrist, 11, 50)
    assert [k.frame for k in keys] == [11, 37, 50]
    np.testing.assert_array_equal(keys[0].angles, start)
    np.testing.assert_array_equal(keys[1].angles, best.open_angles)
    np.testing.assert_array_equal(keys[2].angles, best.angles)
    assert all(np.array_equal(k.wrist, wrist) for k in keys)
    # Every frame is checked: the worst is no less than the grasp's own, and the open hand is clear.
    assert penetration(model, surface, best.angles[None], wrist[None])[0] <= worst <= 2e-3
    assert penetration(model, surface, best.open_angles[None], wrist[None])[0] <= PENETRATION_TOL
    # The peak aperture is wider than the grasp: the thumb and index tips part before they close.
    width = [np.linalg.norm(np.subtract(*(forward_kinematics(model, k.angles).fingertip(d)
                                          for d in ("thumb", "index")))) for k in keys]
    assert width[1] > width[2]
    with pytest.raises(ValueError, match="frame range 1-2 is too short for the 3 keys of a closing"):
        closing_keys(model, surface, start, best.angles, best.open_angles, wrist, 1, 2)
