"""The keyed hand exports with Blender's own glTF exporter and comes back the same."""
import bpy
import numpy as np
import pytest

from handshape_addon import api
from handshape_addon.blender import keys, rig

DISTAL = [f"{d}_distal.R" for d in ("thumb", "index", "middle", "ring", "little")]


def animated_bones(obj):
    return {fc.data_path.split('"')[1] for fc in keys.action_fcurves(obj) if fc.data_path.startswith("pose.bones")}


def fingertips(skins):
    """Per distal skin: the mean and the two corners of its world bounding box (metres)."""
    out = {}
    for name, obj in skins.items():
        v = np.array([obj.matrix_world @ p.co for p in obj.data.vertices])
        out[name] = np.concatenate([v.mean(axis=0), v.min(axis=0), v.max(axis=0)])
    return out


@pytest.mark.parametrize("kind", ["PINCH", "WRAP"])
def test_gltf_round_trip(kind, tmp_path):
    hand = api.add_hand()
    target = api.add_object(shape="CYLINDER", dimensions=(0.04, 0.04, 0.12), location=(0.3, 0.05, 0.0))
    last = 40 if kind == "PINCH" else 60
    if kind == "PINCH":
        assert api.calculate(hand, target, "PINCH").valid
        api.animate(hand, 1, last)
    else:
        api.wrap(hand, target, frame_start=1, frame_end=last)
    scene = bpy.context.scene
    scene.frame_set(last)
    bones = animated_bones(hand)
    skins = rig.skins(hand)
    before = fingertips({n: skins[n] for n in DISTAL})
    for o in bpy.context.view_layer.objects:
        o.select_set(False)
    for o in [hand, *skins.values()]:
        o.hide_select = False
        o.hide_set(False)  # the capsules are hidden proxies: shown, they export like any mesh
        o.select_set(True)
    path = str(tmp_path / "hand.glb")
    bpy.ops.export_scene.gltf(filepath=path, use_selection=True, export_animations=True, export_force_sampling=True)

    bpy.ops.wm.read_homefile(use_empty=True)
    bpy.ops.import_scene.gltf(filepath=path)
    arm = next(o for o in bpy.data.objects if o.type == "ARMATURE")
    assert animated_bones(arm) == bones
    bpy.context.scene.frame_set(last)
    bpy.context.view_layer.update()
    imported = {n: next(o for o in bpy.data.objects if o.type == "MESH" and o.name.endswith(n)) for n in DISTAL}
    after = fingertips(imported)
    for n in DISTAL:
        np.testing.assert_allclose(after[n], before[n], atol=1e-4, err_msg=n)
