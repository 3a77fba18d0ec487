"""Use Character Hand (SPEC 12) in Blender: Rigify's own metarig and generated rig, a Mixamo
armature built here, and the inputs it refuses (scene unchanged)."""
import math
import sys
from pathlib import Path

import addon_utils
import bpy
import numpy as np
import pytest
from mathutils import Euler, Matrix, Vector

from blender_helpers import full_state, state_diff
from handshape_addon import api
from handshape_addon.blender.character import rest_bones
from handshape_addon.errors import HandshapeError
from handshape_addon.solver.character import bone_matrix
from handshape_addon.solver.character_model import measure

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "solver"))
import character_armatures as ca  # noqa: E402

SIDES = ("RIGHT", "LEFT")


@pytest.fixture
def rigify():
    addon_utils.enable("rigify", default_set=True)
    yield
    addon_utils.disable("rigify", default_set=True)


def metarig():
    """Rigify's human metarig, moved and turned so that world and armature space differ."""
    bpy.ops.object.armature_human_metarig_add()
    obj = bpy.context.object
    obj.location = (1.0, -2.0, 0.3)
    obj.rotation_euler = (0.0, 0.0, math.radians(70))
    bpy.context.view_layer.update()
    return obj


def world_head(obj, bone):
    return np.array(obj.matrix_world @ obj.data.bones[bone].head_local)


def mixamo_armature(sides=("RIGHT",), name="Armature", digits=("thumb", "index", "middle", "ring", "little")):
    """A Mixamo-named armature the way an FBX import leaves it: scaled 0.01 and turned 90
    degrees about X, so its bones are 100 times longer in armature space; with the `digits` given."""
    data = bpy.data.armatures.new(name)
    obj = bpy.data.objects.new(name, data)
    bpy.context.collection.objects.link(obj)
    obj.scale = (0.01,) * 3
    obj.rotation_euler = (math.radians(90), 0.0, 0.0)
    bpy.context.view_layer.update()
    to_local = obj.matrix_world.inverted()
    bpy.context.view_layer.objects.active = obj
    bpy.ops.object.mode_set(mode="EDIT")
    for side in sides:
        tips = [t for t, d in zip(ca.MIXAMO_TIPS, ("thumb", "index", "middle", "ring", "little")) if d in digits]
        for bone in ca.armature(ca.MIXAMO, side, digits=digits, extra=tips):
            edit = data.edit_bones.new(bone.name)
            edit.head, edit.tail = to_local @ Vector(bone.head), to_local @ Vector(bone.tail)
            if bone.parent:
                edit.parent = data.edit_bones[bone.parent]
    bpy.ops.object.mode_set(mode="OBJECT")
    return obj


@pytest.mark.parametrize("side", SIDES)
def test_rigify_metarig(rigify, side):
    obj = metarig()
    found = api.use_character(obj.name, side)
    s = "R" if side == "RIGHT" else "L"
    assert found.report == (f"Rigify metarig, {side.lower()} hand: 5 digits, 15 phalanges, 4 metacarpals, "
                            "posed through its own bones")
    assert found.measured["index_proximal"] == f"f_index.01.{s}" and found.hand == f"hand.{s}"
    assert bpy.context.scene.handshape.hand == obj
    assert (obj.handshape.character, obj.handshape.side) == ("RIGIFY_METARIG", side)
    np.testing.assert_allclose(found.rest[f"thumb.02.{s}"].head, world_head(obj, f"thumb.02.{s}"), atol=1e-6)


def test_rigify_generated_rig_both_hands(rigify, capfd):
    meta = metarig()
    bpy.ops.pose.rigify_generate()
    rig = bpy.data.objects["rig"]
    bpy.context.view_layer.objects.active = meta  # the operator is told which armature to read
    for side in SIDES:
        s = "R" if side == "RIGHT" else "L"
        capfd.readouterr()
        assert bpy.ops.handshape.use_character(armature="rig", side=side) == {"FINISHED"}
        assert (f"Info: Using 'rig': Rigify generated rig, {side.lower()} hand: 5 digits, 15 phalanges, "
                f"4 metacarpals, posed through FK controls, IK hand control hand_ik.{s}") in capfd.readouterr().out
        assert bpy.context.scene.handshape.hand == rig and rig.handshape.side == side
        found = api.use_character("rig", side)
        assert (found.hand, found.hand_control, found.ik_control) == (f"DEF-hand.{s}", f"hand_fk.{s}",
                                                                       f"hand_ik.{s}")
        assert all(rig.data.bones[n].use_deform for n in found.measured.values())
        assert found.controls["middle_distal"] == f"f_middle.03.{s}"
        controls = [n for n in found.controls.values() if n]
        assert len(controls) == 15 and not any(n.startswith(("DEF-", "ORG-", "MCH-")) for n in controls)
        assert all(n in rig.pose.bones for n in controls)
        np.testing.assert_allclose(found.rest[f"DEF-f_ring.02.{s}"].tail, np.array(
            rig.matrix_world @ rig.data.bones[f"DEF-f_ring.02.{s}"].tail_local), atol=1e-6)
    assert api.use_character(meta.name, "LEFT").convention == "RIGIFY_METARIG"


def test_rigify_hand_model_agrees_with_rigify(rigify):
    """Measured from the metarig, each digit flexes about the axis of its rest curl; Rigify
    rolls the generated rig's DEF bones so that their X is exactly that axis."""
    meta = metarig()
    bpy.ops.pose.rigify_generate()  # the rig's bones where the metarig's are in its own space
    rig = bpy.data.objects["rig"]
    local = {o.name: np.array(o.matrix_world.to_3x3().normalized()).T for o in (meta, rig)}
    for side in SIDES:
        source, generated = measure(api.use_character(meta.name, side)), measure(api.use_character("rig", side))
        for name, hand in ((meta.name, source), ("rig", generated)):
            assert local[name] @ hand.wrist[:3, 1] @ (0, 0, -1) > 0.8  # the metarig's palms face down
            thumb_side = local[name] @ hand.wrist[:3, 2] @ (0, -1, 0)  # its thumbs point forward, -Y
            assert thumb_side > 0.9 if side == "RIGHT" else thumb_side < -0.9
        assert generated.hand_length == pytest.approx(source.hand_length, abs=1e-5)
        for segment, joint in source.joints.items():
            built = generated.joints[segment]
            assert built.length == pytest.approx(joint.length, abs=1e-5)
            if segment.endswith("metacarpal") and not segment.startswith("thumb"):
                continue  # a palm bone has no curl of its own
            assert joint.flexion_from == built.flexion_from == "curl"
            np.testing.assert_allclose(built.flexion_local, (1, 0, 0), atol=1e-4)
            np.testing.assert_allclose(local[meta.name] @ joint.flexion, local["rig"] @ built.flexion, atol=1e-4)


def tube_mesh(name, segments, radius, rings=8, around=12):
    """One mesh object of open tubes of `radius` around world segments (head, tail)."""
    verts, faces = [], []
    for head, tail in segments:
        axis = (tail - head) / np.linalg.norm(tail - head)
        u = np.cross(axis, (0.0, 0.0, 1.0) if abs(axis[2]) < 0.9 else (1.0, 0.0, 0.0))
        u /= np.linalg.norm(u)
        v = np.cross(axis, u)
        base = len(verts)
        for i in range(rings):
            for j in range(around):
                a = 2 * math.pi * j / around
                verts.append(head + (tail - head) * i / (rings - 1) + radius * (math.cos(a) * u + math.sin(a) * v))
        faces += [(base + i * around + j, base + i * around + (j + 1) % around,
                   base + (i + 1) * around + (j + 1) % around, base + (i + 1) * around + j)
                  for i in range(rings - 1) for j in range(around)]
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata([tuple(p) for p in verts], [], faces)
    obj = bpy.data.objects.new(name, mesh)
    bpy.context.collection.objects.link(obj)
    return obj


def test_skin_radii_fitted_to_a_mesh_with_automatic_weights(rigify):
    metarig()
    bpy.ops.pose.rigify_generate()
    rig = bpy.data.objects["rig"]
    found = api.use_character("rig", "RIGHT")
    phalanges = [s for s in found.measured if not s.endswith("metacarpal") or s.startswith("thumb")]
    skin = tube_mesh("Skin", [(found.rest[found.measured[s]].head, found.rest[found.measured[s]].tail)
                              for s in phalanges], 0.008)
    for obj in bpy.context.view_layer.objects:
        obj.select_set(obj in (skin, rig))
    bpy.context.view_layer.objects.active = rig
    assert bpy.ops.object.parent_set(type="ARMATURE_AUTO") == {"FINISHED"}
    before = full_state()
    measurement, radii, fitted = api.character_model("rig", "RIGHT")
    assert not state_diff(before, full_state())
    for segment in phalanges:
        assert fitted[segment] == "mesh" and radii[segment] == pytest.approx(0.008, abs=1e-4), segment
    left_hand, left, fitted_left = api.character_model("rig", "LEFT")  # the left hand has no skin here
    assert set(fitted_left.values()) == {"lengths"}
    assert left["index_distal"] == pytest.approx(0.0075 * left_hand.hand_length / 0.19)  # the model's 7.5 mm


def test_rest_axes_are_blenders():
    """`bone_matrix` (head, tail, roll) gives the axes Blender gives the bone, and the armature
    is read in world space."""
    data = bpy.data.armatures.new("Axes")
    obj = bpy.data.objects.new("Axes", data)
    bpy.context.collection.objects.link(obj)
    obj.matrix_world = Matrix.LocRotScale(Vector((0.5, 0.2, -1.0)), Euler((0.3, -0.5, 1.2)), Vector((2.0,) * 3))
    bpy.context.view_layer.objects.active = obj
    bpy.ops.object.mode_set(mode="EDIT")
    rng = np.random.default_rng(3)
    specs = []
    for i in range(40):
        d = rng.normal(size=3) if i > 2 else np.array([(0, -1, 0), (0, 1, 0), (1e-5, -1, 0)][i], dtype=float)
        head, roll = rng.normal(size=3), rng.uniform(-math.pi, math.pi)
        edit = data.edit_bones.new(f"b{i}")
        edit.head, edit.tail, edit.roll = Vector(head), Vector(head + 0.3 * d / np.linalg.norm(d)), roll
        specs.append((f"b{i}", head, head + 0.3 * d / np.linalg.norm(d), roll))
    bpy.ops.object.mode_set(mode="OBJECT")
    bpy.context.view_layer.update()
    world = {b.name: b for b in rest_bones(obj)}
    rotation = np.array(obj.matrix_world.to_3x3().normalized())
    for name, head, tail, roll in specs:
        blender = np.array(data.bones[name].matrix_local.to_3x3())
        np.testing.assert_allclose(bone_matrix(head, tail, roll), blender, atol=2e-5)
        np.testing.assert_allclose(world[name].matrix, rotation @ blender, atol=2e-5)
        np.testing.assert_allclose(world[name].head, np.array(obj.matrix_world @ Vector(head)), atol=1e-5)


def test_mixamo_armature_both_hands():
    obj = mixamo_armature(SIDES)
    for side in SIDES:
        word = "Right" if side == "RIGHT" else "Left"
        found = api.use_character("Armature", side)
        assert found.report == (f"Mixamo rig, {side.lower()} hand: 5 digits, 15 phalanges, no metacarpals, "
                                "posed through its own bones")
        assert found.measured["little_distal"] == f"mixamorig:{word}HandPinky3"
        # The rest pose in world space: the armature's 0.01 scale and turn undone.
        want = {b.name: b for b in ca.armature(ca.MIXAMO, side)}
        for name in found.measured.values():
            np.testing.assert_allclose(found.rest[name].head, want[name].head, atol=1e-6)
            np.testing.assert_allclose(found.rest[name].tail, want[name].tail, atol=1e-6)
    assert bpy.context.scene.handshape.hand == obj


def test_mixamo_hand_model_from_its_curl():
    """Bones added with Blender's default roll: the fingers' axes come from their rest curl,
    the palm from the knuckles."""
    mixamo_armature(SIDES)
    for side in SIDES:
        hand = measure(api.use_character("Armature", side))
        axes = ca.RIGHT_AXES if side == "RIGHT" else np.diag([-1.0, 1.0, 1.0]) @ ca.RIGHT_AXES
        np.testing.assert_allclose(hand.wrist[:3, :3] @ np.diag([1, 1, 1]), np.column_stack(
            [axes[:, 0], axes[:, 1], np.cross(axes[:, 0], axes[:, 1])]), atol=1e-5)
        geometry = ca.hand_geometry()
        for digit in ("index", "middle", "ring", "little"):
            for i, segment in enumerate(("proximal", "middle", "distal"), 1):
                joint = hand.joints[f"{digit}_{segment}"]
                want = axes @ geometry[digit][i][2] * (1 if side == "RIGHT" else -1)
                assert joint.flexion_from == "curl"
                np.testing.assert_allclose(joint.flexion, want, atol=1e-5)


def test_the_active_armature_is_the_default(capfd):
    obj = mixamo_armature()
    bpy.context.view_layer.objects.active = obj
    assert bpy.ops.handshape.use_character() == {"FINISHED"}
    assert "Info: Using 'Armature': Mixamo rig, right hand: 5 digits" in capfd.readouterr().out
    assert bpy.context.scene.handshape.hand == obj


def test_a_character_hand_is_not_posed_by_dof_name_nor_its_wrist_moved():
    obj = mixamo_armature()
    api.use_character(obj.name, "RIGHT")
    target = api.add_object(shape="CYLINDER", location=(0.0, 0.0, 1.0))
    with pytest.raises(HandshapeError, match=r"^'Armature' is a character's hand \(Mixamo rig, right\): joint angles "
                                             r"by DOF name, the reset pose, the DIP coupling and the skin segments "
                                             r"are Handshape hands' own; pose it with its own controls, or with "
                                             r"Calculate, Show Candidate, Animate, Wrap and Test Grip$"):
        api.set_joint_angles(obj, {"index_mcp": 10.0})
    with pytest.raises(HandshapeError, match="^Hand 'Armature' has no grasp to animate: click Calculate first$"):
        api.animate(obj)
    with pytest.raises(HandshapeError, match="Calculate keeps the wrist where the animator put it"):
        api.calculate(obj, target, wrist="MOVE")


def linked_metarig(tmp_path):
    obj = metarig()
    path = tmp_path / "character.blend"
    bpy.data.libraries.write(str(path), {obj})
    data = obj.data
    bpy.data.objects.remove(obj)
    bpy.data.armatures.remove(data)
    with bpy.data.libraries.load(str(path), link=True) as (_, linked):
        linked.objects = ["metarig"]
    bpy.context.collection.objects.link(linked.objects[0])
    return {"armature_name": "metarig"}


def renamed_bone(tmp_path):
    metarig().data.bones["f_index.02.R"].name = "index_middle_phalanx.R"
    return {"armature_name": "metarig"}


def edit_mode(tmp_path):
    bpy.context.view_layer.objects.active = metarig()
    bpy.ops.object.mode_set(mode="EDIT")
    return {"armature_name": "metarig"}


def nothing_active(tmp_path):
    bpy.context.view_layer.objects.active = None
    return {}


def plain_armature(tmp_path):
    bpy.ops.object.armature_add()
    return {}


def basic_human(tmp_path):
    """Rigify's Basic Human metarig: hands without fingers."""
    bpy.ops.object.armature_basic_human_metarig_add()
    return {"armature_name": "metarig", "side": "LEFT"}


def mirrored(tmp_path):
    obj = mixamo_armature()
    obj.scale = (-0.01, 0.01, 0.01)
    return {"armature_name": obj.name}


def handshape_hand(tmp_path):
    api.add_hand()
    return {"armature_name": "Hand.R"}


REFUSALS = [
    ("mesh", lambda tmp: {"armature_name": "Cube"},
     r"^'Cube' is a mesh, not an armature: pick the character's armature"),
    ("no such object", lambda tmp: {"armature_name": "Rig"}, r"there is no object 'Rig'"),
    ("nothing active", nothing_active, r"no armature given and no active object"),
    ("edit mode", edit_mode, r"^Use Character Hand works in Object Mode, not Edit Mode: press Tab to leave it first$"),
    ("linked", linked_metarig, r"^Armature 'metarig' is linked from a library: make it local first"),
    ("no known hand", plain_armature, r"^Armature 'Armature': no right hand of a known rig: no finger bone is named "
                                      r"as in Rigify generated rig, Rigify metarig \(f_index\.01\.R\); Mixamo rig"),
    ("no fingers", basic_human, r"^Armature 'metarig': no left hand of a known rig: hand\.L has no finger bones "
                                r"named as in Rigify generated rig, Rigify metarig \(f_index\.01\.L\); "),
    ("renamed bone", renamed_bone, r"^Armature 'metarig': Rigify metarig, right hand: the index finger has no "
                                   r"f_index\.02\.R \(renamed or deleted\?\)$"),
    ("wrong side", lambda tmp: {"armature_name": mixamo_armature().name, "side": "LEFT"},
     r"^Armature 'Armature': no left hand: the hand bones are those of a right hand \(Mixamo rig: "
     r"mixamorig:RightHand, .*\): pick the right side$"),
    ("mirrored", mirrored, r"^Armature 'Armature' is mirrored \(a negative scale\): clear the scale"),
    ("handshape hand", handshape_hand, r"^'Hand\.R' is a Handshape hand, not a character"),
    ("unknown side", lambda tmp: {"armature_name": "Cube", "side": "UP"}, r"^Unknown side 'UP': use RIGHT or LEFT"),
]


@pytest.mark.parametrize("spoil, message", [r[1:] for r in REFUSALS], ids=[r[0] for r in REFUSALS])
def test_refusals_change_nothing(rigify, tmp_path, spoil, message):
    kwargs = spoil(tmp_path)
    before = full_state()
    with pytest.raises(HandshapeError, match=message):
        api.use_character(**kwargs)
    assert not state_diff(before, full_state())


def test_the_button_is_disabled_in_edit_mode(rigify, tmp_path):
    edit_mode(tmp_path)
    with pytest.raises(RuntimeError, match="Use Character Hand works in Object Mode, not Edit Mode"):
        bpy.ops.handshape.use_character(armature="metarig")
