"""The hand Add Hand builds, as the planner's capsules and as its smooth skin mesh, at rest and in
a fist (every flexion at its limit), from the palm and from the back: docs/hand_old_new.png.

    blender -b --factory-startup --python scripts/hand_old_new.py -- --out docs/hand_old_new.png
    (or the bpy module: python scripts/hand_old_new.py --out docs/hand_old_new.png)
"""
import argparse
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import bpy  # noqa: E402
import numpy as np  # noqa: E402
from mathutils import Vector  # noqa: E402

import handshape_addon  # noqa: E402
from handshape_addon import api  # noqa: E402
from handshape_addon.blender import rig  # noqa: E402
from handshape_addon.blender.preview import contact_sheet  # noqa: E402
from handshape_addon.solver import DOF_INDEX, DOF_NAMES  # noqa: E402

VIEWS = {"palm": Vector((0.35, 1.0, 0.45)), "back": Vector((0.35, -1.0, 0.45))}


def fist(model):
    return {d: float(np.degrees(model.limits[DOF_INDEX[d], 1])) for d in DOF_NAMES if not d.endswith(("_abd", "_tw"))}


def render(scene, cam, centre, direction, path):
    cam.location = centre + direction.normalized() * 0.38
    cam.rotation_euler = (-direction).to_track_quat("-Z", "Z").to_euler()
    scene.render.filepath = str(path)
    bpy.ops.render.render(write_still=True)


def main(out):
    if not hasattr(bpy.types.Scene, "handshape"):
        handshape_addon.register()
    bpy.ops.wm.read_homefile(use_empty=True)
    scene = bpy.context.scene
    scene.render.engine = "BLENDER_WORKBENCH"
    scene.render.resolution_x = scene.render.resolution_y = 360
    scene.display.shading.light = "STUDIO"
    scene.display.shading.color_type = "MATERIAL"  # the nails are a material
    scene.display.shading.show_cavity = True
    hand = api.add_hand()
    mesh, capsules = rig.skin_mesh(hand), list(rig.skins(hand).values())
    cam_data = bpy.data.cameras.new("Camera")
    cam_data.lens = 50
    cam = bpy.data.objects.new("Camera", cam_data)
    scene.collection.objects.link(cam)
    scene.camera = cam
    rows = {view: [] for view in VIEWS}
    with tempfile.TemporaryDirectory() as tmp:
        for pose_name, pose in (("rest", {}), ("fist", fist(api.model_for(hand)))):
            api.reset_pose(hand)
            api.set_joint_angles(hand, pose)
            for kind in ("capsules", "mesh"):
                mesh.hide_render = kind == "capsules"
                for c in capsules:
                    c.hide_render = kind == "mesh"
                corners = [c.matrix_world @ Vector(b) for c in capsules for b in c.bound_box]
                centre = sum(corners, Vector()) / len(corners)
                for view, direction in VIEWS.items():
                    path = Path(tmp) / f"{pose_name}_{kind}_{view}.png"
                    render(scene, cam, centre, direction, path)
                    rows[view].append(str(path))
        contact_sheet(list(rows.values()), out)
    print(f"wrote {out}: columns capsules/mesh at rest, capsules/mesh in a fist; rows palm, back")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(ROOT / "docs" / "hand_old_new.png"))
    main(Path(parser.parse_args(sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:]).out))
