"""The keyed hand exports with Blender's own glTF exporter and comes back the same; the
batch's --export-gltf writes files the Khronos validator passes."""
import json
import os
import subprocess
from pathlib import Path

import bpy
import numpy as np
import pytest

from handshape_addon import api, cli
from handshape_addon.blender import keys, rig

ROOT = Path(__file__).resolve().parents[2]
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


def khronos_validator():
    """(node, the node_modules folder holding gltf-validator): run.py installs it in .tools;
    HANDSHAPE_GLTF_VALIDATOR names another folder."""
    import shutil
    folder = Path(os.environ.get("HANDSHAPE_GLTF_VALIDATOR", ROOT / ".tools/gltf-validator/node_modules"))
    node = shutil.which("node")
    if node is None or not (folder / "gltf-validator").is_dir():
        if os.environ.get("HANDSHAPE_REQUIRE_TOOLS"):
            pytest.fail(f"the Khronos glTF validator is not in {folder} (or node is missing): python3 run.py test "
                        "installs it")
        pytest.skip("the Khronos glTF validator is not installed (python3 run.py test installs it)")
    return node, folder


def validate(path):
    node, folder = khronos_validator()
    done = subprocess.run([node, str(ROOT / "tests/tools/validate_gltf.js"), str(folder), str(path)],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout)


@pytest.mark.parametrize("kind", ["TRIPOD", "WRAP"])
def test_batch_export_gltf_validates_and_plays_the_grasp(kind, tmp_path):
    bpy.ops.wm.read_homefile(use_empty=True)
    bpy.ops.mesh.primitive_cylinder_add(radius=0.02, depth=0.1)
    bpy.ops.wm.obj_export(filepath=str(tmp_path / "can.obj"))
    bpy.ops.wm.read_homefile(use_empty=True)
    glb = tmp_path / "out" / "can.glb"
    status = cli.command(["grasp", "--input", str(tmp_path / "can.obj"), "--type", kind, "--json",
                          str(tmp_path / "lines.jsonl"), "--export-gltf", str(glb)])
    line = json.loads((tmp_path / "lines.jsonl").read_text())
    assert status == 0 and line["valid"] and line["gltf"] == str(glb)
    report = validate(glb)
    assert report["numErrors"] == 0, report["messages"]
    assert report["info"]["animationCount"] == 1 and report["info"]["hasSkins"], report["info"]

    bpy.ops.wm.read_homefile(use_empty=True)
    bpy.ops.import_scene.gltf(filepath=str(glb))
    arm = next(o for o in bpy.data.objects if o.type == "ARMATURE")
    shapes = {pb.custom_shape for pb in arm.pose.bones}  # the importer's own bone display shape
    meshes = [o for o in bpy.data.objects if o.type == "MESH" and o not in shapes]
    skinned = [o for o in meshes if any(m.type == "ARMATURE" for m in o.modifiers)]
    assert len(meshes) == 2 and len(skinned) == 1, [o.name for o in meshes]  # the hand's skin and the can
    assert len(animated_bones(arm)) >= 15
    can = next(o for o in meshes if o not in skinned)
    assert max(can.dimensions) == pytest.approx(0.1, abs=1e-4)
