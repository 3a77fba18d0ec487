"""Headless demo: a posed hand (out/demo.png), then pinch, tripod and five-finger grasps of a box,
a cylinder and a sphere and wraps of a cylinder, a box and a sphere, animated in out/demo.blend,
with contact sheets out/precision.png and out/wrap.png.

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
from handshape_addon import api  # noqa: E402
from handshape_addon.blender import rig  # noqa: E402
from handshape_addon.blender.preview import contact_sheet, label, render_views, render_workbench  # noqa: E402

# A relaxed precision preshape: fingers curled progressively toward the little finger,
# the thumb rolled in front of the palm toward the index pad.
DEMO_POSE = {
    "index_abd": -6, "index_mcp": 25, "index_pip": 35,
    "middle_abd": 0, "middle_mcp": 30, "middle_pip": 40,
    "ring_abd": 5, "ring_mcp": 35, "ring_pip": 45,
    "little_abd": 12, "little_mcp": 40, "little_pip": 50,
    "thumb_tr": 35, "thumb_tm": 10, "thumb_mcp": 15, "thumb_tw": 0, "thumb_ip": 15,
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


SHEET_OBJECTS = (("BOX", (0.04, 0.06, 0.08), "box 4 cm"), ("CYLINDER", (0.04, 0.04, 0.10), "cylinder 4 cm"),
                 ("SPHERE", (0.045,) * 3, "sphere 4.5 cm"))
SHEET_GRASPS = ("PINCH", "TRIPOD", "FIVE_FINGER")


def grasp_pairs(scene, spacing=0.6):
    """One hand and one object per grasp of the sheet, side by side, planned and animated."""
    pairs = []
    for row, (shape, dims, name) in enumerate(SHEET_OBJECTS):
        for col, grasp in enumerate(SHEET_GRASPS):
            origin = Vector((col * spacing, 0.0, -row * spacing))
            hand = api.add_hand(location=tuple(origin), name=f"Hand {grasp.lower()} {shape.lower()}")
            target = api.add_object(shape=shape, dimensions=dims, location=tuple(origin + Vector((0.3, 0.05, 0.0))),
                                    name=f"{name} ({grasp.lower()})")
            result = api.calculate(hand, target, grasp)
            status = "valid" if result.valid else "no valid grasp"
            if result.valid:
                api.animate(hand, 1, 40)
            metrics = result.best.metrics if result.best else {}
            print(f"{grasp:12s} {name:14s} {status:15s} {result.seconds * 1000:6.0f} ms  "
                  f"epsilon {metrics.get('epsilon', float('nan')):.3f}  u {metrics.get('u', float('nan')) * 1000:.1f} mm")
            pairs.append((hand, target, f"{grasp.replace('_', ' ').lower()}, {name}"
                                        f"{'' if result.valid else ' (none valid)'}"))
    return pairs


WRAP_OBJECTS = (("CYLINDER", (0.04, 0.04, 0.15), "cylinder 4 cm"), ("BOX", (0.04, 0.04, 0.12), "box 4 x 4 x 12 cm"),
                ("SPHERE", (0.05,) * 3, "sphere 5 cm"))


def wrap_pairs(scene, spacing=0.6, row=3):
    """One hand per wrap object, below the precision grasps, wrapped and keyed on frames 1-60."""
    pairs = []
    for col, (shape, dims, name) in enumerate(WRAP_OBJECTS):
        origin = Vector((col * spacing, 0.0, -row * spacing))
        hand = api.add_hand(location=tuple(origin), name=f"Hand wrap {shape.lower()}")
        target = api.add_object(shape=shape, dimensions=dims, location=tuple(origin + Vector((0.3, 0.05, 0.0))),
                                name=f"{name} (wrap)")
        result = api.wrap(hand, target, frame_start=1, frame_end=60)
        print(f"WRAP         {name:18s} contact ratio {result.contact_ratio:.2f}  "
              f"penetration {result.max_penetration * 1000:.2f} mm  {len(result.contacts)} bones touching")
        pairs.append((hand, target, f"wrap, {name}"))
    return pairs


def render_sheet(scene, pairs, out_path, frame):
    """Front, side and top views of each (hand, target) at `frame`, tiled one pair per row."""
    rows = []
    tmp = out_path.parent / "views"
    tmp.mkdir(exist_ok=True)
    everything = list(bpy.data.objects)
    hidden = {o: o.hide_render for o in everything}
    for i, (hand, target, text) in enumerate(pairs):
        scene.frame_set(frame)
        keep = {hand, target} | set(rig.rendered(hand))
        for o in everything:
            o.hide_render = o not in keep
        framed = [target] + list(rig.skins(hand).values())
        corners = [o.matrix_world @ Vector(c) for o in framed for c in o.bound_box]
        # Above everything in the row, in front of it, and framed with it: always in the front view.
        top = Vector((sum(p.x for p in corners) / len(corners), min(p.y for p in corners) - 0.01,
                      max(p.z for p in corners) + 0.01))
        tag = label(scene, text, top)
        bpy.context.view_layer.update()
        rows.append(render_views(scene, framed + [tag], str(tmp / f"{out_path.stem}{i}")))
        bpy.data.objects.remove(tag)
    for o, value in hidden.items():
        o.hide_render = value
    contact_sheet(rows, out_path)
    # One picture per grasp too, for the README's table of grasp types.
    singles = out_path.parent / "grasps"
    singles.mkdir(exist_ok=True)
    for (hand, target, text), row in zip(pairs, rows):
        contact_sheet([row], singles / (text.split(" (")[0].replace(", ", "_").replace(" ", "-") + ".png"))


def grasp_demo(out):
    """Pinch, tripod and five-finger grasps of a box, a cylinder and a sphere (animated on frames
    1-40) and wraps of a cylinder, a box and a sphere (frames 1-60), saved and rendered."""
    bpy.ops.wm.read_homefile(use_empty=True)
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 1, 60
    precision = grasp_pairs(scene)
    wraps = wrap_pairs(scene)
    bpy.ops.wm.save_as_mainfile(filepath=str(out / "demo.blend"))
    render_sheet(scene, precision, out / "precision.png", 40)
    render_sheet(scene, wraps, out / "wrap.png", 60)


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
    grasp_demo(out)
    print(f"wrote {out / 'demo.blend'} (nine precision grasps and three wraps, animated), "
          f"{out / 'precision.png'} and {out / 'wrap.png'}")


if __name__ == "__main__":
    main(sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:])
