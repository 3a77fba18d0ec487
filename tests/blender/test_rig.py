import math

import bpy
import numpy as np
import pytest

from handshape_addon import api
from handshape_addon.blender import rig
from handshape_addon.solver import DOF_INDEX, DOF_NAMES, FINGERS, forward_kinematics, rig_layout


def add_hand(**kw):
    assert bpy.ops.handshape.add_hand(**kw) == {"FINISHED"}
    return bpy.context.scene.handshape.hand


def random_poses(model, n, seed):
    rng = np.random.default_rng(seed)
    return rng.uniform(model.limits[:, 0], model.limits[:, 1], size=(n, len(DOF_NAMES)))


@pytest.mark.parametrize("side", ["RIGHT", "LEFT"])
@pytest.mark.parametrize("hand_length", [0.15, 0.22])
def test_rig_matches_solver_fk(side, hand_length):
    hand = add_hand(hand_length=hand_length, side=side, location=(0.1, -0.2, 0.3))
    hand.rotation_euler = (0.3, -0.7, 1.1)
    api.set_dip_coupling(hand, False)
    model = api.model_for(hand)
    poses = random_poses(model, 200, seed=hash((side, hand_length)) % 2**32)
    mw = np.array(hand.matrix_world)
    specs = [s for s in rig_layout.bone_specs(model) if s.segment != rig_layout.ROOT]
    fk = forward_kinematics(model, poses)
    worst = 0.0
    for k, q in enumerate(poses):
        api.set_joint_angles(hand, {d: math.degrees(q[i]) for i, d in enumerate(DOF_NAMES)})
        for spec in specs:
            tail = mw @ np.append(fk.tail(spec.segment)[k], 1.0)
            got = np.array(hand.matrix_world @ hand.pose.bones[spec.name].tail)
            worst = max(worst, float(np.max(np.abs(got - tail[:3]))))
    assert worst < 1e-5, worst


def test_bone_names_lengths_radii_and_collections():
    hand = add_hand(hand_length=0.19, side="RIGHT")
    model = api.model_for(hand)
    names = {b.name for b in hand.data.bones}
    expected = {"hand.R"} | {f"thumb_{p}.R" for p in ("metacarpal", "proximal", "distal")} | {
        f"{f}_{p}.R" for f in FINGERS for p in ("metacarpal", "proximal", "middle", "distal")}
    assert names == expected
    table_3_1 = {"thumb": (17.1, 12.1), "index": (21.8, 14.1, 8.6), "middle": (24.5, 15.8, 9.8),
                 "ring": (22.2, 15.3, 9.7), "little": (17.2, 10.8, 8.6)}
    for digit, fractions in table_3_1.items():
        parts = ("proximal", "distal") if digit == "thumb" else ("proximal", "middle", "distal")
        for part, pct in zip(parts, fractions):
            bone = hand.data.bones[f"{digit}_{part}.R"]
            assert bone.length / 0.19 * 100 == pytest.approx(pct, rel=1e-3)
            assert bone["radius"] > 0.005
    assert hand.data.bones["index_proximal.R"]["radius"] == pytest.approx(9.5e-3)
    assert {c.name for c in hand.data.collections} == {"Hand", "Thumb", "Index", "Middle", "Ring", "Little"}
    assert hand.data.bones["ring_middle.R"].collections[0].name == "Ring"
    skins = rig.skins(hand)
    assert set(skins) == expected - {"hand.R"}
    for bone, skin in skins.items():
        assert skin.parent == hand and skin.parent_type == "BONE" and skin.parent_bone == bone
    for pb in hand.pose.bones:
        if pb.name != "hand.R":
            con = pb.constraints[rig.LIMIT_CONSTRAINT]
            assert con.type == "LIMIT_ROTATION" and con.owner_space == "LOCAL"
    assert bpy.context.scene.handshape.hand == hand
    assert model.hand_length == pytest.approx(0.19)


@pytest.mark.parametrize("side", ["RIGHT", "LEFT"])
def test_skin_capsules_follow_bones(side):
    hand = add_hand(side=side)
    api.set_joint_angles(hand, {"index_mcp": 50, "index_pip": 70, "thumb_tr": 60, "thumb_tm": 20})
    segs = api.segments(hand)
    for bone, skin in rig.skins(hand).items():
        head, tail, radius = segs[bone]
        verts = np.array([skin.matrix_world @ v.co for v in skin.data.vertices])
        axis = np.array(tail - head)
        t = np.clip((verts - np.array(head)) @ axis / (axis @ axis), 0, 1)
        dist = np.linalg.norm(verts - (np.array(head) + t[:, None] * axis), axis=1)
        assert dist.max() == pytest.approx(radius, abs=1e-6)


@pytest.mark.parametrize("side", ["RIGHT", "LEFT"])
def test_limits_clamp_the_evaluated_pose(side):
    hand = add_hand(side=side)
    api.set_dip_coupling(hand, False)
    model = api.model_for(hand)
    for dof in DOF_NAMES:
        lo, hi = np.degrees(model.limits[DOF_INDEX[dof]])
        for value, expected in ((hi + 25, hi), (lo - 25, lo), ((lo + hi) / 2, (lo + hi) / 2)):
            api.reset_pose(hand)
            api.set_joint_angles(hand, {dof: value})
            got = api.get_joint_angles(hand)
            assert got[dof] == pytest.approx(expected, abs=1e-3), (dof, value)
            others = [abs(v) for k, v in got.items() if k != dof]
            assert max(others) < 1e-3, dof


@pytest.mark.parametrize("side", ["RIGHT", "LEFT"])
def test_dip_coupling_switches(side):
    hand = add_hand(side=side)
    for pip in (0, 30, 72, 110):
        api.set_joint_angles(hand, {f"{f}_pip": pip for f in FINGERS} | {f"{f}_dip": 5 for f in FINGERS})
        got = api.get_joint_angles(hand)
        for f in FINGERS:
            assert got[f"{f}_dip"] == pytest.approx(2 / 3 * pip, abs=0.5)
    api.set_dip_coupling(hand, False)
    api.set_joint_angles(hand, {"index_pip": 90, "index_dip": 12})
    assert api.get_joint_angles(hand)["index_dip"] == pytest.approx(12, abs=1e-3)
    api.set_dip_coupling(hand, True)
    assert api.get_joint_angles(hand)["index_dip"] == pytest.approx(60, abs=0.5)


def test_pose_mirrors_between_hands():
    right = add_hand(side="RIGHT")
    left = add_hand(side="LEFT", location=(0.5, 0, 0))
    pose = {"index_abd": 8, "index_mcp": 40, "ring_abd": -5, "thumb_tr": 50, "thumb_tm": 15, "thumb_tw": 10,
            "thumb_mcp": 20}
    api.set_joint_angles(right, pose)
    api.set_joint_angles(left, pose)
    # Blender's X-mirror convention: same X rotation, Y and Z negated.
    for pb in right.pose.bones:
        other = left.pose.bones[pb.name[:-2] + ".L"]
        r, l_ = pb.rotation_euler, other.rotation_euler
        assert (l_[0], l_[1], l_[2]) == pytest.approx((r[0], -r[1], -r[2]), abs=1e-9)
    sr, sl = api.segments(right), api.segments(left)
    for name, (_, tail, _) in sr.items():
        t = sl[name[:-2] + ".L"][1] - left.location
        assert (t.x, t.y, t.z) == pytest.approx((tail.x, tail.y, -tail.z), abs=1e-6)


def test_api_round_trip_and_unknown_dof():
    hand = add_hand()
    api.set_joint_angles(hand, {"middle_mcp": 33.0, "thumb_ip": 45.0})
    got = api.get_joint_angles(hand)
    assert got["middle_mcp"] == pytest.approx(33.0, abs=1e-4) and got["thumb_ip"] == pytest.approx(45.0, abs=1e-4)
    with pytest.raises(api.HandshapeError, match="Unknown DOF index_xyz"):
        api.set_joint_angles(hand, {"index_xyz": 3})
    with pytest.raises(api.HandshapeError, match="finite"):
        api.set_joint_angles(hand, {"index_mcp": float("nan")})


def test_add_hand_survives_save_and_reload(tmp_path):
    hand = add_hand(side="LEFT", hand_length=0.17)
    api.set_joint_angles(hand, {"index_pip": 60})
    path = str(tmp_path / "hand.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    bpy.ops.wm.open_mainfile(filepath=path)
    hand = bpy.context.scene.handshape.hand
    assert hand.handshape.side == "LEFT" and hand.handshape.hand_length == pytest.approx(0.17)
    assert api.get_joint_angles(hand)["index_dip"] == pytest.approx(40, abs=0.5)
