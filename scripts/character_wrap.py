"""A Rigify character's right hand wrapping a cylinder placed in its palm (wrist KEEP), keyed on
its FK finger controls: docs/character_wrap_rigify.png.

The metarig has no body mesh, so the picture's skin is the solver's capsules rigidly skinned
to the generated rig's DEF bones (one vertex group per bone): what is shown is where the
character's deforming bones went, not Handshape's own hand.

    python scripts/character_wrap.py --out docs/character_wrap_rigify.png   (the bpy module)
"""
import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import bpy  # noqa: E402, I001  (before addon_utils, which the bpy module provides)
import addon_utils  # noqa: E402
import numpy as np  # noqa: E402
from mathutils import Vector  # noqa: E402

import handshape_addon  # noqa: E402
from handshape_addon import api, characters  # noqa: E402
from handshape_addon.solver.geometry import capsule_mesh  # noqa: E402
from handshape_addon.solver.kinematics import segment_length, segment_radius  # noqa: E402


def capsule_skin(rig, crig):
    """One mesh of a capsule around each measured DEF bone, each weighted 1 to its bone."""
    verts, faces, groups = [], [], []
    for segment, bone_name in crig.found.measured.items():
        v, f = capsule_mesh(segment_length(crig.model, segment), segment_radius(crig.model, segment), 20, 5)
        rest = rig.data.bones[bone_name].matrix_local
        base = len(verts)
        verts += [tuple(rest @ Vector(p)) for p in v]
        faces += [tuple(base + i for i in face) for face in f]
        groups.append((bone_name, range(base, base + len(v))))
    mesh = bpy.data.meshes.new("Hand skin")
    mesh.from_pydata(verts, [], faces)
    for polygon in mesh.polygons:
        polygon.use_smooth = True
    skin = bpy.data.objects.new("Hand skin", mesh)
    bpy.context.collection.objects.link(skin)
    skin.matrix_world = rig.matrix_world
    for bone_name, indices in groups:
        skin.vertex_groups.new(name=bone_name).add(list(indices), 1.0, "REPLACE")
    skin.modifiers.new("Armature", "ARMATURE").object = rig
    return skin


def rigify_rig():
    """A Rigify generated rig from the human metarig, with Handshape registered."""
    if not hasattr(bpy.types.Scene, "handshape"):
        handshape_addon.register()
    addon_utils.enable("rigify", default_set=True)
    bpy.ops.object.armature_human_metarig_add()
    bpy.ops.pose.rigify_generate()
    return bpy.data.objects["rig"]


def main(out):
    rig = rigify_rig()
    api.use_character(rig.name, "RIGHT")
    crig = characters.character_rig(rig)
    capsule_skin(rig, crig)
    wrist = crig.wrist(rig)
    radius = 0.02
    centre = wrist[:3, :3] @ np.array([0.45 * crig.model.hand_length, crig.model.palm_half_thickness + radius + 0.004,
                                        0.0]) + wrist[:3, 3]
    turn = Vector((0.0, 0.0, 1.0)).rotation_difference(Vector(wrist[:3, 2])).to_euler()
    target = api.add_object(shape="CYLINDER", dimensions=(2 * radius, 2 * radius, 0.16), location=tuple(centre),
                            rotation=tuple(turn), name="Cylinder")
    result = api.wrap(rig, target)
    print(f"contacts {len(result.contacts)}, ratio {result.contact_ratio:.2f}, "
          f"penetration {result.max_penetration * 1000:.2f} mm")
    print(api.render_preview(rig, target, out))


if __name__ == "__main__":
    args = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:]
    p = argparse.ArgumentParser()
    p.add_argument("--out", default=str(ROOT / "docs" / "character_wrap_rigify.png"))
    main(p.parse_args(args).out)
