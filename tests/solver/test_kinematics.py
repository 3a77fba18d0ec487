import dataclasses

import numpy as np
import pytest

import thesis_chains as thesis
from handshape_addon.solver import DOF_INDEX, DOF_NAMES, FINGERS, SEGMENTS, capsules, forward_kinematics, load_model
from handshape_addon.solver.kinematics import finger_distal_axis
from handshape_addon.solver.model import rotation_xyz


def random_poses(model, n, seed):
    rng = np.random.default_rng(seed)
    return rng.uniform(model.limits[:, 0], model.limits[:, 1], size=(n, len(DOF_NAMES)))


@pytest.mark.parametrize("side", ["RIGHT", "LEFT"])
def test_fingers_match_thesis_transcription(side):
    model = load_model(hand_length=0.19, side=side)
    q = random_poses(model, 100, 1)
    pose = forward_kinematics(model, q)
    mirror = np.array([1.0, 1.0, model.mirror])
    for f in FINGERS:
        fm = model.fingers[f]
        # The thesis base frame has H's axes; each finger's ABD frame sits L_I1 along its x,
        # the fingers offset along z (thesis 3.3): origin (0, mcp_y, mcp_z), L_I1 = mcp_x.
        origin = np.array([0.0, fm.mcp[1], fm.mcp[2]])
        for k in range(len(q)):
            a = [q[k, DOF_INDEX[f"{f}_{d}"]] for d in ("abd", "mcp", "pip", "dip")]
            pts = thesis.finger_points(*a, fm.mcp[0], *fm.lengths)
            ours = [pose.head(f"{f}_proximal")[k], pose.head(f"{f}_middle")[k],
                    pose.head(f"{f}_distal")[k], pose.fingertip(f)[k]]
            for p_thesis, p_ours in zip(pts, ours):
                np.testing.assert_allclose((origin + p_thesis) * mirror, p_ours, atol=1e-9, rtol=0)


@pytest.mark.parametrize("side", ["RIGHT", "LEFT"])
def test_closed_form_distal_axis_is_the_chain(side):
    """The closing's and the settling's closed form lies on the chain's distal axis, at each
    fraction, for any pose within the limits and any batch shape."""
    model = load_model(hand_length=0.2, side=side)
    q = random_poses(model, 60, 4).reshape(3, 20, -1)
    t = np.linspace(0, 1, 5)
    pose = forward_kinematics(model, q)
    for f in FINGERS:
        head, tail = pose.head(f"{f}_distal"), pose.tail(f"{f}_distal")
        chain = head[..., None, :] + (tail - head)[..., None, :] * t[:, None]
        angles = (q[..., DOF_INDEX[f"{f}_{d}"]] for d in ("abd", "mcp", "pip", "dip"))
        np.testing.assert_allclose(finger_distal_axis(model, f, *angles, t), chain, atol=1e-12, rtol=0)


@pytest.mark.parametrize("side", ["RIGHT", "LEFT"])
@pytest.mark.parametrize("base_rotation_deg, tr_offset",
                         [((0, 0, 0), 0.0), ((0, 30, 0), 0.0), ((12, -20, 35), 0.011)])
def test_thumb_matches_thesis_transcription(side, base_rotation_deg, tr_offset):
    model = load_model(hand_length=0.22, side=side)
    # The rig keeps L_T-1 = 0, but the chain itself is checked with the thesis offset too.
    thumb = dataclasses.replace(model.thumb, base_rotation=rotation_xyz(base_rotation_deg), tr_offset=tr_offset)
    model = dataclasses.replace(model, thumb=thumb)
    q = random_poses(model, 200, 2)
    pose = forward_kinematics(model, q)
    mirror = np.array([1.0, 1.0, model.mirror])
    for k in range(len(q)):
        a = [q[k, DOF_INDEX[f"thumb_{d}"]] for d in ("tr", "tm", "mcp", "tw", "ip")]
        pts = thesis.thumb_points(*a, tr_offset, *thumb.lengths)
        ours = [pose.head("thumb_metacarpal")[k], pose.head("thumb_proximal")[k],
                pose.head("thumb_distal")[k], pose.fingertip("thumb")[k]]
        for p_thesis, p_ours in zip(pts, ours):
            expected = thumb.cmc + thumb.base_rotation @ p_thesis
            np.testing.assert_allclose(expected * mirror, p_ours, atol=1e-9, rtol=0)


def test_corrected_thumb_mcp_matrix_is_a_proper_rotation():
    rng = np.random.default_rng(3)
    for mcp, tw in rng.uniform(-1.5, 1.5, size=(50, 2)):
        r = thesis.D_MCP_TM(mcp, tw, 0.0)[:3, :3]
        np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-12)
        assert np.linalg.det(r) == pytest.approx(1.0, abs=1e-12)


@pytest.mark.parametrize("side", ["RIGHT", "LEFT"])
def test_frames_are_rigid_and_right_handed(side):
    model = load_model(side=side)
    pose = forward_kinematics(model, random_poses(model, 50, 4))
    for s in SEGMENTS:
        r = pose.frames[s][..., :3, :3]
        np.testing.assert_allclose(r @ np.swapaxes(r, -1, -2), np.broadcast_to(np.eye(3), r.shape), atol=1e-12)
        np.testing.assert_allclose(np.linalg.det(r), 1.0, atol=1e-12)


def test_left_hand_mirrors_right_in_z():
    right, left = load_model(side="RIGHT"), load_model(side="LEFT")
    q = random_poses(right, 20, 5)
    hr, tr_, _ = capsules(right, q)
    hl, tl, _ = capsules(left, q)
    np.testing.assert_allclose(hl, hr * [1, 1, -1], atol=1e-12)
    np.testing.assert_allclose(tl, tr_ * [1, 1, -1], atol=1e-12)


def test_batch_shapes_and_single_pose_agree():
    model = load_model()
    q = random_poses(model, 7, 6).reshape(7, 1, len(DOF_NAMES))
    heads, tails, radii = capsules(model, q)
    assert heads.shape == (7, 1, len(SEGMENTS), 3) and radii.shape == (len(SEGMENTS),)
    single = capsules(model, q[3, 0])
    np.testing.assert_allclose(single[1], tails[3, 0], atol=1e-15)


def test_flexion_bends_toward_palm_and_abduction_toward_little_finger():
    model = load_model()
    q = model.zero_pose()
    q[DOF_INDEX["index_mcp"]] = np.radians(45)
    tip = forward_kinematics(model, q).fingertip("index")
    assert tip[1] > 0.05 * model.hand_length  # palmar is +y
    q = model.zero_pose()
    q[DOF_INDEX["index_abd"]] = np.radians(10)
    tip = forward_kinematics(model, q).fingertip("index")
    assert tip[2] < model.fingers["index"].mcp[2]  # little-finger side is -z on the right hand
    q = model.zero_pose()
    q[DOF_INDEX["thumb_tr"]] = np.radians(90)
    tip = forward_kinematics(model, q).fingertip("thumb")
    assert tip[1] > 0.15 * model.hand_length  # rolled in front of the palm


def test_segment_lengths_scale_with_hand_length():
    for hl in (0.15, 0.22):
        model = load_model(hand_length=hl)
        pose = forward_kinematics(model, random_poses(model, 3, 7))
        for f in FINGERS:
            for part, fraction in zip(("proximal", "middle", "distal"), model.fingers[f].lengths):
                d = np.linalg.norm(pose.tail(f"{f}_{part}") - pose.head(f"{f}_{part}"), axis=-1)
                np.testing.assert_allclose(d, fraction, rtol=1e-12)
