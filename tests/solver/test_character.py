"""Recognising a character's hand by its bone names (SPEC 12), on armatures built from each
rig's documented names with human proportions (character_armatures.py)."""
import numpy as np
import pytest

import character_armatures as ca
from handshape_addon.solver.character import CharacterError, RestBone, bone_matrix, recognise

SIDES = ("RIGHT", "LEFT")


def names(table, side, part):
    return [n.format(**ca.side_words(side)) if n else None for n in table[part]]


@pytest.mark.parametrize("side", SIDES)
def test_rigify_metarig(side):
    hand = recognise(ca.armature(ca.RIGIFY_METARIG, side), side)
    s = "R" if side == "RIGHT" else "L"
    assert hand.convention == "RIGIFY_METARIG"
    assert hand.hand == f"hand.{s}" and hand.ik_control is None
    assert hand.measured["thumb_metacarpal"] == f"thumb.01.{s}"
    assert hand.measured["thumb_distal"] == f"thumb.03.{s}"
    assert hand.measured["index_metacarpal"] == f"palm.01.{s}"
    assert hand.measured["little_distal"] == f"f_pinky.03.{s}"
    assert hand.controls == hand.measured
    assert hand.digits == ("thumb", "index", "middle", "ring", "little")
    assert hand.report == (f"Rigify metarig, {side.lower()} hand: 5 digits, 15 phalanges, 4 metacarpals, "
                           "posed through its own bones")


@pytest.mark.parametrize("side", SIDES)
def test_rigify_generated_rig_measures_def_bones_and_keys_fk_controls(side):
    hand = recognise(ca.rigify_generated(side), side)
    s = "R" if side == "RIGHT" else "L"
    assert hand.convention == "RIGIFY_RIG"
    assert (hand.hand, hand.hand_control, hand.ik_control) == (f"DEF-hand.{s}", f"hand_fk.{s}", f"hand_ik.{s}")
    assert hand.measured["index_proximal"] == f"DEF-f_index.01.{s}"
    assert hand.controls["index_proximal"] == f"f_index.01.{s}"
    assert hand.controls["thumb_metacarpal"] == f"thumb.01.{s}"
    assert hand.measured["ring_metacarpal"] == f"DEF-palm.03.{s}" and hand.controls["ring_metacarpal"] is None
    assert not any(n.startswith(("MCH-", "ORG-")) for n in list(hand.measured.values()) + list(hand.controls.values())
                   if n)
    assert hand.report == (f"Rigify generated rig, {side.lower()} hand: 5 digits, 15 phalanges, 4 metacarpals, "
                           f"posed through FK controls, IK hand control hand_ik.{s}")


def test_rigify_generated_rig_without_def_bones_measures_org():
    bones = [b for b in ca.rigify_generated("RIGHT") if not b.name.startswith("DEF-")]
    hand = recognise(bones, "RIGHT")
    assert hand.convention == "RIGIFY_RIG" and hand.measured["middle_middle"] == "ORG-f_middle.02.R"


@pytest.mark.parametrize("prefix", ["mixamorig:", "mixamorig1:", "mixamorig_", ""])
@pytest.mark.parametrize("side", SIDES)
def test_mixamo_with_or_without_its_prefix(prefix, side):
    table = {k: (v.replace("mixamorig:", prefix) if isinstance(v, str) else
                 tuple(n.replace("mixamorig:", prefix) if n else None for n in v)) for k, v in ca.MIXAMO.items()}
    tips = [t.replace("mixamorig:", prefix) for t in ca.MIXAMO_TIPS]
    hand = recognise(ca.armature(table, side, extra=tips), side)
    word = "Right" if side == "RIGHT" else "Left"
    assert hand.convention == "MIXAMO"
    assert hand.hand == f"{prefix}{word}Hand"
    assert hand.measured["thumb_metacarpal"] == f"{prefix}{word}HandThumb1"
    assert hand.measured["little_distal"] == f"{prefix}{word}HandPinky3"  # not the Pinky4 end bone
    assert "index_metacarpal" not in hand.measured
    assert hand.report == f"Mixamo rig, {side.lower()} hand: 5 digits, 15 phalanges, no metacarpals, " \
                          "posed through its own bones"


@pytest.mark.parametrize("side", SIDES)
@pytest.mark.parametrize("metacarpals", [True, False])
def test_unreal_and_mpfb_game_engine_with_and_without_metacarpals(side, metacarpals):
    hand = recognise(ca.armature(ca.UNREAL, side, metacarpals=metacarpals), side)
    r = "r" if side == "RIGHT" else "l"
    assert hand.convention == "UNREAL" and hand.hand == f"hand_{r}"
    assert hand.measured["index_proximal"] == f"index_01_{r}"
    assert hand.measured.get("little_metacarpal") == (f"pinky_metacarpal_{r}" if metacarpals else None)
    assert hand.report.endswith(f"15 phalanges, {'4 metacarpals' if metacarpals else 'no metacarpals'}, "
                                "posed through its own bones")


@pytest.mark.parametrize("side", SIDES)
def test_makehuman_numbers_digits_from_the_thumb(side):
    hand = recognise(ca.armature(ca.MAKEHUMAN, side), side)
    s = "R" if side == "RIGHT" else "L"
    assert hand.convention == "MAKEHUMAN" and hand.hand == f"wrist.{s}"
    assert hand.measured["thumb_proximal"] == f"finger1-2.{s}"
    assert hand.measured["index_metacarpal"] == f"metacarpal1.{s}"
    assert hand.measured["index_proximal"] == f"finger2-1.{s}"
    assert hand.measured["little_distal"] == f"finger5-3.{s}"
    assert hand.report.startswith(f"MPFB / MakeHuman default rig, {side.lower()} hand: 5 digits")


@pytest.mark.parametrize("side", SIDES)
def test_auto_rig_pro_measures_deform_bones_and_keys_c_controls(side):
    hand = recognise(ca.auto_rig_pro(side), side)
    r = "r" if side == "RIGHT" else "l"
    assert hand.convention == "AUTO_RIG_PRO"
    assert (hand.hand, hand.hand_control, hand.ik_control) == (f"hand.{r}", f"c_hand_fk.{r}", f"c_hand_ik.{r}")
    assert hand.measured["index_proximal"] == f"index1.{r}" and hand.controls["index_proximal"] == f"c_index1.{r}"
    assert hand.controls["index_metacarpal"] == f"c_index1_base.{r}"
    assert hand.controls["thumb_metacarpal"] == f"c_thumb1.{r}"  # c_thumb1_base turns the whole thumb
    assert hand.report == (f"Auto-Rig Pro rig, {side.lower()} hand: 5 digits, 15 phalanges, 4 metacarpals, "
                           f"posed through its c_ controls, IK hand control c_hand_ik.{r}")


def test_auto_rig_pro_controls_alone():
    controls = ca.prefixed(ca.ARP_DEFORM, "c_")
    controls["hand"] = "c_hand_fk.{r}"
    hand = recognise(ca.armature(controls, "RIGHT"), "RIGHT")
    assert hand.convention == "AUTO_RIG_PRO" and hand.measured["ring_middle"] == "c_ring2.r"
    assert hand.hand == "c_hand_fk.r"


@pytest.mark.parametrize("table, key, thumb", [
    (ca.VRM1, "VRM1", ("ThumbMetacarpal", "ThumbProximal")),
    (ca.UNITY, "VRM0", ("ThumbProximal", "ThumbIntermediate")),
])
@pytest.mark.parametrize("side", SIDES)
def test_vrm_and_unity_humanoid_thumbs(table, key, thumb, side):
    hand = recognise(ca.armature(table, side), side)
    assert hand.convention == key
    metacarpal, proximal = (names(table, side, "thumb")[i] for i in (0, 1))
    assert metacarpal.endswith(thumb[0]) and proximal.endswith(thumb[1])
    assert (hand.measured["thumb_metacarpal"], hand.measured["thumb_proximal"]) == (metacarpal, proximal)
    assert hand.measured["little_middle"] == names(table, side, "little")[2]


@pytest.mark.parametrize("side", SIDES)
def test_vroid(side):
    hand = recognise(ca.armature(ca.VROID, side), side)
    s = "R" if side == "RIGHT" else "L"
    assert hand.convention == "VROID" and hand.hand == f"J_Bip_{s}_Hand"
    assert hand.measured["index_distal"] == f"J_Bip_{s}_Index3"
    assert hand.report.startswith(f"VRoid / VRM rig, {side.lower()} hand: 5 digits, 15 phalanges")


@pytest.mark.parametrize("marker", ["_R", "_r", ".r", "-R", "Right", "_right"])
def test_side_marker_variants_as_suffixes(marker):
    table = {k: (v.replace(".{R}", marker) if isinstance(v, str) else tuple(n.replace(".{R}", marker) for n in v))
             for k, v in ca.RIGIFY_METARIG.items()}
    hand = recognise(ca.armature(table, "RIGHT"), "RIGHT")
    assert hand.measured["index_middle"] == f"f_index.02{marker}"


@pytest.mark.parametrize("prefix", ["R_", "r_", "Right_", "right"])
def test_side_marker_variants_as_prefixes(prefix):
    table = {k: (prefix + v.replace("_{r}", "") if isinstance(v, str) else
                 tuple(prefix + n.replace("_{r}", "") for n in v)) for k, v in ca.UNREAL.items()}
    hand = recognise(ca.armature(table, "RIGHT"), "RIGHT")
    assert hand.convention == "UNREAL" and hand.measured["ring_distal"] == f"{prefix}ring_03"


def test_four_finger_hand():
    hand = recognise(ca.armature(ca.MIXAMO, "RIGHT", digits=("thumb", "index", "middle", "ring")), "RIGHT")
    assert hand.digits == ("thumb", "index", "middle", "ring")
    assert not any(s.startswith("little") for s in hand.measured)
    assert hand.report == ("Mixamo rig, right hand: 4 digits (no little finger), 12 phalanges, no metacarpals, "
                           "posed through its own bones")


def test_three_bone_thumb_is_metacarpal_proximal_distal():
    hand = recognise(ca.armature(ca.UNREAL, "LEFT"), "LEFT")
    thumb = {s: n for s, n in hand.measured.items() if s.startswith("thumb")}
    assert thumb == {"thumb_metacarpal": "thumb_01_l", "thumb_proximal": "thumb_02_l", "thumb_distal": "thumb_03_l"}
    bones = {b.name: b for b in ca.armature(ca.UNREAL, "LEFT")}
    # the metacarpal starts at the wrist end of the thumb: nearest the hand bone
    heads = [np.linalg.norm(bones[thumb[s]].head - bones["hand_l"].head) for s in thumb]
    assert heads == sorted(heads)


def test_a_renamed_bone_is_named_in_the_refusal():
    bones = ca.armature(ca.RIGIFY_METARIG, "RIGHT")
    bones = [RestBone("finger_mid", b.parent, b.head, b.tail, b.matrix) if b.name == "f_index.02.R" else b
             for b in bones]
    with pytest.raises(CharacterError, match=r"Rigify metarig, right hand: the index finger has no f_index\.02\.R"):
        recognise(bones, "RIGHT")


def test_a_missing_thumb_and_hand_bone_are_reported_with_the_names_looked_for():
    bones = [b for b in ca.rigify_generated("LEFT") if "thumb" not in b.name and "hand" not in b.name]
    with pytest.raises(CharacterError) as err:
        recognise(bones, "LEFT")
    message = str(err.value)
    assert message.startswith("Rigify generated rig, left hand: no hand bone: looked for DEF-hand.L (or ORG-hand.L)")
    assert "no thumb: looked for DEF-thumb.01.L (or ORG-thumb.01.L), DEF-thumb.02.L" in message


def test_no_index_finger():
    with pytest.raises(CharacterError, match=r"no index finger: looked for mixamorig:RightHandIndex1, "):
        recognise(ca.armature(ca.MIXAMO, "RIGHT", digits=("thumb", "middle", "ring", "little")), "RIGHT")


@pytest.mark.parametrize("table", [ca.RIGIFY_METARIG, ca.MIXAMO, ca.VROID])
def test_the_wrong_side_is_refused_clearly(table):
    bones = ca.armature(table, "RIGHT")
    with pytest.raises(CharacterError, match=r"^no left hand: the hand bones are those of a right hand .*"
                                             r"pick the right side"):
        recognise(bones, "LEFT")


def test_both_hands_in_one_armature():
    bones = ca.armature(ca.VRM1, "RIGHT") + ca.armature(ca.VRM1, "LEFT")
    assert recognise(bones, "LEFT").measured["index_proximal"] == "leftIndexProximal"
    assert recognise(bones, "RIGHT").measured["index_proximal"] == "rightIndexProximal"


def test_an_armature_without_a_known_hand():
    bones = [RestBone.from_roll(n, None, (0, 0, i), (0, 0, i + 1), 0.0) for i, n in
             enumerate(["Bone", "spine", "Hand_finger_1.R", "ring"])]
    with pytest.raises(CharacterError, match=r"no right hand of a known rig: .*Rigify metarig \(f_index\.01\.R\); "
                                             r"Mixamo rig \(mixamorig:RightHandIndex1\);.* Auto-Rig Pro rig "
                                             r"\(c_index1\.r\);.*rename the bones"):
        recognise(bones, "RIGHT")


def test_a_hand_bone_without_fingers():
    bones = [RestBone.from_roll(n, p, (0, 0, i), (0, 0, i + 1), 0.0) for i, (n, p) in
             enumerate([("forearm.R", None), ("hand.R", "forearm.R"), ("hand.L", None)])]
    with pytest.raises(CharacterError, match=r"^no right hand of a known rig: hand\.R has no finger bones named as "
                                             r"in Rigify generated rig, Rigify metarig \(f_index\.01\.R\);"):
        recognise(bones, "RIGHT")


def test_unknown_side():
    with pytest.raises(CharacterError, match="Unknown side 'MIDDLE'"):
        recognise(ca.armature(ca.MIXAMO, "RIGHT"), "MIDDLE")


def test_rest_bones_carry_the_geometry_of_every_named_bone():
    hand = recognise(ca.auto_rig_pro("RIGHT"), "RIGHT")
    named = {hand.hand, hand.hand_control, hand.ik_control, *hand.measured.values(), *hand.controls.values()}
    assert set(hand.rest) == named
    bone = hand.rest["index2.r"]
    assert np.allclose(bone.matrix[:, 1], (bone.tail - bone.head) / np.linalg.norm(bone.tail - bone.head))


@pytest.mark.parametrize("direction", [(0, 1, 0), (0, -1, 0), (1, 0, 0), (0.3, -0.2, 0.9), (1e-5, -1, 0)])
@pytest.mark.parametrize("roll", [0.0, 0.7, -2.0])
def test_bone_matrix_is_a_rotation_along_the_bone(direction, roll):
    head = np.array([0.1, 0.2, 0.3])
    m = bone_matrix(head, head + np.array(direction) * 0.05, roll)
    assert np.allclose(m.T @ m, np.eye(3)) and np.isclose(np.linalg.det(m), 1.0)
    # Within 2.5e-4 of -Y Blender takes the bone as exactly -Y, and so do we.
    assert np.allclose(m[:, 1], np.array(direction) / np.linalg.norm(direction), atol=1e-4)
    # Rolling turns X about the bone by the roll angle.
    zero = bone_matrix(head, head + np.array(direction) * 0.05, 0.0)
    assert np.isclose(np.arctan2(np.cross(zero[:, 0], m[:, 0]) @ m[:, 1], zero[:, 0] @ m[:, 0]),
                      (roll + np.pi) % (2 * np.pi) - np.pi)


def test_bone_matrix_of_an_upright_bone_is_the_identity():
    assert np.allclose(bone_matrix((0, 0, 0), (0, 1, 0), 0.0), np.eye(3))
