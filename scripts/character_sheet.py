"""A contact sheet of a Rigify character's grasps, both hands: docs/character_grasps_rigify.png.

One row per grasp, both hands side by side (right, then left), each in a front and a side view:
the wrap of a cylinder in the palm, a pinch and a tripod of a cylinder between thumb and index,
a tripod of a box and of a sphere there (all with the wrist kept), and a pinch of a wider
cylinder out of the digits' reach with the wrist moved through the IK hand control. As in
scripts/character_wrap.py the skin is the solver's capsules skinned to the DEF bones (the
metarig has no body mesh). Prints each grasp's outcome; a grasp that is not valid or refused
is left out of the sheet and said so.

    python scripts/character_sheet.py --out docs/character_grasps_rigify.png   (the bpy module)
"""
import argparse
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import bpy  # noqa: E402, I001  (before addon_utils, which the bpy module provides)
import numpy as np  # noqa: E402
from mathutils import Matrix, Vector  # noqa: E402

from handshape_addon import api, characters  # noqa: E402
from handshape_addon.errors import HandshapeError  # noqa: E402
from handshape_addon.solver.geometry_ops import normalize  # noqa: E402
from handshape_addon.solver.kinematics import forward_kinematics  # noqa: E402
from handshape_addon.solver.precision_keep import preshape_angles  # noqa: E402

from character_wrap import capsule_skin, rigify_rig  # noqa: E402

RADIUS, HEIGHT, WIDE = 0.02, 0.16, 0.035
VIEWS = ("FRONT", "SIDE")
SHEET_SCALE = 0.6


def between_thumb_and_index(crig, wrist, away=0.0):
    """(centre, rotation) square to the thumb-index line of the relaxed preshape, `away` along the palm normal."""
    pose = forward_kinematics(crig.model, preshape_angles(crig.model))
    thumb, index = (wrist[:3, :3] @ pose.fingertip(d) + wrist[:3, 3] for d in ("thumb", "index"))
    line = normalize(index - thumb)
    axis = normalize(np.cross(line, wrist[:3, 1]))
    turn = Matrix(np.column_stack([line, np.cross(axis, line), axis]).tolist()).to_euler()
    return (thumb + index) / 2 + away * wrist[:3, 1], turn


def in_palm(crig, wrist):
    centre = wrist[:3, :3] @ np.array([0.45 * crig.model.hand_length, crig.model.palm_half_thickness + RADIUS + 0.004,
                                        0.0]) + wrist[:3, 3]
    return centre, Vector((0.0, 0.0, 1.0)).rotation_difference(Vector(wrist[:3, 2])).to_euler()


CASES = (  # label, shape, dimensions, placement, grasp, wrist
    ("wrap, cylinder in the palm", "CYLINDER", (2 * RADIUS, 2 * RADIUS, HEIGHT), "palm", "WRAP", "KEEP"),
    ("pinch, cylinder", "CYLINDER", (2 * RADIUS, 2 * RADIUS, HEIGHT), "tips", "PINCH", "KEEP"),
    ("tripod, cylinder", "CYLINDER", (2 * RADIUS, 2 * RADIUS, HEIGHT), "tips", "TRIPOD", "KEEP"),
    ("tripod, box", "BOX", (0.04, 0.04, 0.08), "tips", "TRIPOD", "KEEP"),
    # 6 cm: the Rigify hand's library refuses a tripod of anything under 5.4 cm across (README).
    ("tripod, sphere", "SPHERE", (0.06, 0.06, 0.06), "tips", "TRIPOD", "KEEP"),
    ("pinch, wider cylinder, wrist moved", "CYLINDER", (2 * WIDE, 2 * WIDE, HEIGHT), "away", "PINCH", "MOVE"),
)


def reset(rig):
    rig.animation_data_clear()
    for pb in rig.pose.bones:
        pb.location, pb.scale = (0.0, 0.0, 0.0), (1.0, 1.0, 1.0)
        pb.rotation_quaternion, pb.rotation_euler = (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
    bpy.context.view_layer.update()


def bend_arm(rig, side, by=0.15):
    """Bring the IK hand `by` metres toward the shoulder, as an animator would, out of the
    generated rig's straight T-pose arm (where any farther wrist stretches the arm). The tests
    of the moved wrist bend it so too (tests/blender/test_character_move.py)."""
    s = side[0]
    bpy.context.view_layer.update()
    shoulder, hand = (np.array(rig.matrix_world @ rig.pose.bones[f"DEF-{b}.{s}"].head) for b in ("upper_arm", "hand"))
    control = rig.pose.bones[f"hand_ik.{s}"]
    world = rig.matrix_world @ control.matrix
    world.translation = world.translation + Vector(by * (shoulder - hand) / np.linalg.norm(shoulder - hand))
    control.matrix = rig.matrix_world.inverted() @ world
    bpy.context.view_layer.update()


def grasp(rig, side, case, out):
    """Pose one case and render it to `out`; returns what happened, for the log."""
    label, shape, dims, place, kind, wrist_mode = case
    reset(rig)
    if wrist_mode == "MOVE":
        bend_arm(rig, side)
    api.use_character(rig.name, side)
    crig = characters.character_rig(rig)
    wrist = crig.wrist(rig)
    centre, turn = in_palm(crig, wrist) if place == "palm" else between_thumb_and_index(
        crig, wrist, 0.12 if place == "away" else 0.0)
    target = api.add_object(shape=shape, dimensions=dims, location=tuple(centre), rotation=tuple(turn),
                            name=f"{label} {side}")
    try:
        return _grasped(rig, target, kind, wrist_mode, out)
    except HandshapeError as exc:
        return False, f"refused: {exc}"
    finally:
        bpy.data.objects.remove(target)


def _grasped(rig, target, kind, wrist_mode, out):
    """(valid, what happened) of one grasp, rendered to `out` when valid."""
    if kind == "WRAP":
        result = api.wrap(rig, target)
        ok, what = True, f"{len(result.contacts)} segments touch, penetration {result.max_penetration * 1000:.2f} mm"
    else:
        result = api.calculate(rig, target, grasp=kind, wrist=wrist_mode)
        ok = result.valid
        what = (f"epsilon {result.best.metrics['epsilon']:.3f}, {result.seconds:.1f} s" if ok else result.reason)
    if ok:
        api.render_preview(rig, target, out, views=VIEWS)
    return ok, what


def tile(rows, out):
    """One image of rows of images (each a list of paths), rows stacked top to bottom."""
    pixels = []
    for row in rows:
        images = [bpy.data.images.load(str(p)) for p in row]
        arrays = [np.array(im.pixels[:]).reshape(im.size[1], im.size[0], 4) for im in images]
        pixels.append(np.concatenate(arrays, axis=1))
        for im in images:
            bpy.data.images.remove(im)
    width = max(p.shape[1] for p in pixels)
    pixels = [np.pad(p, ((0, 0), (0, width - p.shape[1]), (0, 0)), constant_values=1.0) for p in pixels]
    sheet = np.concatenate(pixels[::-1], axis=0)  # Blender's images start at the bottom row
    image = bpy.data.images.new("sheet", sheet.shape[1], sheet.shape[0], alpha=True)
    image.pixels = sheet.ravel()
    # Scaled down: at the previews' own size the sheet is 2.7 MB, too big to keep in the repository.
    image.scale(round(SHEET_SCALE * sheet.shape[1]), round(SHEET_SCALE * sheet.shape[0]))
    image.filepath_raw, image.file_format = str(out), "PNG"
    image.save()


def main(out):
    rig = rigify_rig()
    for side in ("RIGHT", "LEFT"):
        api.use_character(rig.name, side)
        capsule_skin(rig, characters.character_rig(rig))
    folder = Path(tempfile.mkdtemp())
    rows = []
    for k, case in enumerate(CASES):
        row = []
        for side in ("RIGHT", "LEFT"):
            path = folder / f"{k}_{side}.png"
            ok, what = grasp(rig, side, case, path)
            print(f"{case[0]:38s} {side:5s} {'shown' if ok else 'not valid, left out'}: {what}", flush=True)
            if ok:
                row.append(path)
        if row:
            rows.append(row)
    tile(rows, out)
    print(out)


if __name__ == "__main__":
    args = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:]
    p = argparse.ArgumentParser()
    p.add_argument("--out", default=str(ROOT / "docs" / "character_grasps_rigify.png"))
    main(p.parse_args(args).out)
