import numpy as np
import pytest

from handshape_addon.solver import DOF_INDEX, FINGERS, forward_kinematics, load_model
from handshape_addon.solver.ik import finger_ik, thumb_ik


def in_limit_poses(model, n, seed):
    rng = np.random.default_rng(seed)
    q = rng.uniform(model.limits[:, 0], model.limits[:, 1], size=(n, model.limits.shape[0]))
    q[:, DOF_INDEX["thumb_tw"]] = 0.0  # the planar thumb the IK solves
    return model.couple_dip(q)


@pytest.mark.parametrize("finger", FINGERS)
@pytest.mark.parametrize("s", [0.0, 0.6, 1.0])
def test_finger_ik_inverts_fk(finger, s):
    model = load_model()
    q = in_limit_poses(model, 300, 1)
    pose = forward_kinematics(model, q)
    f = pose.frames[f"{finger}_distal"]
    target = f[:, :3, 3] + s * model.fingers[finger].lengths[2] * f[:, :3, 0]
    angles, reachable, within = finger_ik(model, finger, target, s)
    assert reachable.all() and within.all()
    q2 = q.copy()
    for i, d in enumerate(("abd", "mcp", "pip", "dip")):
        q2[:, DOF_INDEX[f"{finger}_{d}"]] = angles[:, i]
    f2 = forward_kinematics(model, q2).frames[f"{finger}_distal"]
    got = f2[:, :3, 3] + s * model.fingers[finger].lengths[2] * f2[:, :3, 0]
    assert np.abs(got - target).max() < 1e-6


def test_finger_ik_middle_phalanx_and_unreachable():
    model = load_model()
    q = in_limit_poses(model, 100, 2)
    f = forward_kinematics(model, q).frames["index_middle"]
    target = f[:, :3, 3] + 0.5 * model.fingers["index"].lengths[1] * f[:, :3, 0]
    angles, reachable, within = finger_ik(model, "index", target, 0.5, segment="middle")
    assert reachable.all() and within.all()
    np.testing.assert_allclose(angles[:, 1], q[:, DOF_INDEX["index_mcp"]], atol=1e-6)
    far = model.fingers["index"].mcp + [0.5, 0, 0]
    assert not finger_ik(model, "index", far, 0.6)[1]


@pytest.mark.parametrize("s", [0.3, 0.7, 1.0])
def test_thumb_ik_inverts_fk_with_pad_normal(s):
    model = load_model()
    q = in_limit_poses(model, 300, 3)
    f = forward_kinematics(model, q).frames["thumb_distal"]
    target = f[:, :3, 3] + s * model.thumb.lengths[2] * f[:, :3, 0]
    normal = f[:, :3, 1]
    angles, reachable, within, err = thumb_ik(model, target, normal, s)
    assert reachable.all() and within.all() and err.max() < 1e-6
    expected = q[:, [DOF_INDEX[f"thumb_{d}"] for d in ("tr", "tm", "mcp", "tw", "ip")]]
    np.testing.assert_allclose(angles, expected, atol=1e-6)
