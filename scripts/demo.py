"""Headless demo: build a hand, pose it, save out/demo.blend and a Workbench render out/demo.png.

    python run.py demo                                  (the bpy module, in a venv it creates)
    blender -b --factory-startup --python scripts/demo.py -- --out out
"""
import argparse
import math
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import bpy  # noqa: E402
from mathutils import Vector  # noqa: E402

import handshape_addon  # noqa: E402
from handshape_addon import api, rig  # noqa: E402

# A relaxed precision preshape: fingers curled progressively toward the little finger,
# the thumb rolled in front of the palm toward the index pad.
DEMO_POSE = {
    "index_abd": -4, "index_mcp": 35, "index_pip": 45,
    "middle_abd": 0, "middle_mcp": 42, "middle_pip": 52,
    "ring_abd": 4, "ring_mcp": 50, "ring_pip": 60,
    "little_abd": 10, "little_mcp": 58, "little_pip": 66,
    "thumb_tr": 70, "thumb_tm": 25, "thumb_mcp": 25, "thumb_tw": 0, "thumb_ip": 30,
}


def frame_camera(scene, objects, direction=Vector((1.0, 0.8, 0.45)), margin=0.75):
    points = [o.matrix_world @ Vector(c) for o in objects for c in o.bound_box]
    lo = Vector(tuple(min(p[i] for p in points) for i in range(3)))
    hi = Vector(tuple(max(p[i] for p in points) for i in range(3)))
    centre, radius = (lo + hi) / 2, (hi - lo).length / 2
    cam_data = bpy.data.cameras.new("Demo Camera")
    cam_data.lens = 50
    cam = bpy.data.objects.new("Demo Camera", cam_data)
    scene.collection.objects.link(cam)
    fov = 2 * math.atan(cam_data.sensor_width / (2 * cam_data.lens))
    distance = margin * radius / math.sin(fov / 2 * min(1.0, scene.render.resolution_y / scene.render.resolution_x))
    cam.location = centre + direction.normalized() * distance
    cam.rotation_euler = (centre - cam.location).to_track_quat("-Z", "Y").to_euler()
    scene.camera = cam
    return cam


def render_workbench(scene, filepath, size=(1280, 800)):
    scene.render.engine = "BLENDER_WORKBENCH"
    scene.render.resolution_x, scene.render.resolution_y = size
    scene.render.resolution_percentage = 100
    shading = scene.display.shading
    shading.light = "STUDIO"
    shading.color_type = "MATERIAL"
    shading.show_cavity = True
    shading.show_shadows = True
    scene.render.film_transparent = False
    scene.render.image_settings.file_format = "PNG"
    scene.render.filepath = str(filepath)
    bpy.ops.render.render(write_still=True)


def main(argv):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(ROOT / "out"), help="output folder (default: out/)")
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    if not hasattr(bpy.types.Scene, "handshape"):
        handshape_addon.register()
    bpy.ops.wm.read_homefile(use_empty=True)
    scene = bpy.context.scene
    hand = api.add_hand(hand_length=0.19, side="RIGHT")
    api.set_joint_angles(hand, DEMO_POSE)
    angles = api.get_joint_angles(hand)
    frame_camera(scene, list(rig.skins(hand).values()))
    blend = out / "demo.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    png = out / "demo.png"
    render_workbench(scene, png)
    print(f"wrote {blend} and {png}")
    print("joint angles (deg, evaluated): " + ", ".join(f"{k} {v:.1f}" for k, v in angles.items()))


if __name__ == "__main__":
    main(sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:])
