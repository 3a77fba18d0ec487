"""Bad input (SPEC 9) for every operator, run the way Blender runs them (`bpy.ops.handshape.X`).

Every case starts from the same file: a hand with a stored tripod grasp, keyed reach and wrap
animation and wrap results, its target, and an animated bystander. The case spoils one thing
(no hand, a camera as the target, a deleted bone, Pose Mode...), runs one operator, and
checks that the refusal is exactly the expected report (what is wrong, naming the object,
and how to fix it; for sizes the limit in cm) and that the file is exactly as it was
(`blender_helpers.full_state`: objects, transforms, actions and keys, the pose, the stored
grasp and wrap results, the scene's settings, the mode).

A poll that refuses is Blender's way for a button that cannot run: the message is the
tooltip of the greyed-out button, and `bpy.ops` raises it. ERROR reports raise from `bpy.ops`
too; a WARNING report (Calculate without a valid grasp) is read from the printed reports.

    .venv-bpy50/bin/python tests/blender/test_bad_input_suite.py     # the table of cases, markdown
"""
from __future__ import annotations

import functools
import math
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path

if __name__ == "__main__":  # the table needs the repository and the add-on's properties, no scene
    sys.path[:0] = [str(Path(__file__).resolve().parents[2]), str(Path(__file__).resolve().parent)]

import bpy  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from blender_helpers import full_state, state_diff  # noqa: E402
from handshape_addon import api  # noqa: E402
from handshape_addon.blender import rig  # noqa: E402
from handshape_addon.solver import DOF_NAMES, load_model, precision  # noqa: E402
from handshape_addon.solver import wrap as wrap_solver  # noqa: E402

HAND, TARGET = "Hand.R", "Cylinder"
IN_FRONT = (0.3, 0.05, 0.0)  # in front of the new hand's fingers, palm side
LINKED = "Hand 'Hand.R' is linked from a library: make it local first (Object > Relations > Make Local)"


@functools.cache
def limits():
    """The hand's size limits, cm as the reports print them, by grasp type (and WRAP)."""
    model = load_model(hand_length=0.19, side="RIGHT")
    out = {g: precision.aperture_limits(model, g) for g in precision.GRASPS}
    out["WRAP"] = wrap_solver.size_limits(model)
    return out


def cm(metres):
    return f"{metres * 100:.1f}"


# -- the file every case starts from ---------------------------------------------------------

@pytest.fixture(scope="module")
def base_file(tmp_path_factory):
    bpy.ops.wm.read_homefile(use_factory_startup=True)
    hand = api.add_hand()
    target = api.add_object(shape="CYLINDER", dimensions=(0.04, 0.04, 0.10), location=IN_FRONT)
    api.wrap(hand, target, frame_start=101, frame_end=160)
    result = api.calculate(hand, target, "TRIPOD")
    assert result.valid
    api.animate(hand, 1, 40)
    cube = bpy.data.objects["Cube"]  # a bystander with animation of its own
    cube.location = (1.0, 1.0, 0.5)
    cube.keyframe_insert("location", frame=5)
    cube.location = (1.0, 2.0, 0.5)
    cube.keyframe_insert("location", frame=50)
    hand.keyframe_insert("location", frame=3)  # the user's key on the armature object
    bpy.context.scene.frame_set(40)
    path = tmp_path_factory.mktemp("bad_input") / "base.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    return path


@dataclass
class Scene:
    tmp: Path
    vars: dict = field(default_factory=dict)  # extra values for the expected message

    @property
    def hand(self):
        return bpy.data.objects[HAND]

    @property
    def target(self):
        return bpy.data.objects[TARGET]

    @property
    def settings(self):
        return bpy.context.scene.handshape


@pytest.fixture
def scene(base_file, tmp_path):
    bpy.ops.wm.open_mainfile(filepath=str(base_file))
    return Scene(tmp_path)


# -- ways to spoil it ---------------------------------------------------------------------------

def no_hand(s):
    s.settings.hand = None


def no_target(s):
    s.settings.target = None


def no_stored_grasp(s):
    s.hand.handshape.candidates.clear()


def target(obj):
    bpy.context.scene.handshape.target = obj
    return obj


def mesh_object(name, verts, faces, location=IN_FRONT, edges=()):
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata([tuple(v) for v in verts], list(edges), [tuple(f) for f in faces])
    mesh.update()
    obj = bpy.data.objects.new(name, mesh)
    obj.location = location
    bpy.context.collection.objects.link(obj)
    return obj


def empty_target(s):
    obj = bpy.data.objects.new("Empty", None)
    obj.location = IN_FRONT
    bpy.context.collection.objects.link(obj)
    target(obj)


def curve_target(s):
    curve = bpy.data.curves.new("Curve", "CURVE")
    curve.splines.new("POLY").points.add(1)
    obj = bpy.data.objects.new("Curve", curve)
    bpy.context.collection.objects.link(obj)
    target(obj)


def camera_target(s):
    target(bpy.data.objects["Camera"])


def hand_as_target(s):
    target(s.hand)


def skin_target(s):
    target(bpy.data.objects[f"{HAND} skin index_distal.R"])


def not_a_hand(s):
    s.settings.hand = bpy.data.objects["Cube"]


def edges_only(s):
    target(mesh_object("Edges", [(0, 0, 0), (0.04, 0, 0), (0, 0.04, 0)], [], edges=[(0, 1), (1, 2)]))


def flat_plane(s):
    target(mesh_object("Plane", [(0, 0, 0), (0.05, 0, 0), (0.05, 0.05, 0), (0, 0.05, 0)], [(0, 1, 2, 3)]))


def box_with(value, primitive=False):
    def spoil(s):
        obj = target(api.add_object(shape="BOX", dimensions=(0.04,) * 3, location=IN_FRONT, name="Box"))
        if not primitive:
            obj.handshape.primitive = ""  # a mesh of the user's, not an Add Object primitive
        obj.data.vertices[0].co.x = value
        obj.data.vertices[3].co.z = value
    return spoil


def sphere(diameter, name="Sphere"):
    def spoil(s):
        target(api.add_object(shape="SPHERE", dimensions=(diameter,) * 3, location=IN_FRONT, name=name))
    return spoil


def too_large(kind):
    """A sphere 2 cm wider than the largest the grasp takes."""
    def spoil(s):
        sphere(spoil.size())(s)
        s.vars["size"] = cm(spoil.size())
    spoil.size = lambda: limits()[kind][1] + 0.02
    return spoil


def too_small(kind):
    """A sphere 4 mm narrower than the smallest the grasp takes, or half as wide where that is
    under 8 mm (the key pinch takes 4 mm plates)."""
    def spoil(s):
        sphere(spoil.size())(s)
        s.vars["size"] = cm(spoil.size())
    spoil.size = lambda: limits()[kind][0] - 0.004 if limits()[kind][0] > 0.008 else limits()[kind][0] / 2
    return spoil


@functools.cache
def _million_triangles():
    """A UV sphere of radius 1 with exactly 1,000,000 triangles: (vertices, triangles)."""
    u, v = 1000, 501
    theta = np.linspace(0, np.pi, v + 1)[1:-1]
    phi = np.linspace(0, 2 * np.pi, u, endpoint=False)
    t, p = np.meshgrid(theta, phi, indexing="ij")
    rings = np.stack([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)], -1).reshape(-1, 3)
    n = len(rings)
    verts = np.vstack([rings, [[0, 0, 1], [0, 0, -1]]])
    i, j = np.arange(v - 2)[:, None], np.arange(u)[None, :]
    a, b, c, d = i * u + j, i * u + (j + 1) % u, (i + 1) * u + (j + 1) % u, (i + 1) * u + j
    k = np.arange(u)
    tris = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3),
                           np.stack([np.full(u, n), (k + 1) % u, k], -1),
                           np.stack([np.full(u, n + 1), (v - 2) * u + k, (v - 2) * u + (k + 1) % u], -1)])
    assert len(tris) == 1_000_000
    return verts, tris.astype(np.int32)


def million_triangles(radius):
    """The target: a sphere of a million triangles, built with foreach_set (seconds, not minutes)."""
    def spoil(s):
        verts, tris = _million_triangles()
        mesh = bpy.data.meshes.new("Million")
        mesh.vertices.add(len(verts))
        mesh.vertices.foreach_set("co", (verts * radius).astype(np.float32).ravel())
        mesh.loops.add(tris.size)
        mesh.loops.foreach_set("vertex_index", tris.ravel())
        mesh.polygons.add(len(tris))
        mesh.polygons.foreach_set("loop_start", np.arange(0, tris.size, 3, dtype=np.int32))
        mesh.update(calc_edges=True)
        obj = bpy.data.objects.new("Million", mesh)
        obj.location = IN_FRONT
        bpy.context.collection.objects.link(obj)
        target(obj)
    return spoil


def tetrahedron(s):
    """No two faces oppose each other: no precision grasp exists."""
    v = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]]) * 0.025
    target(mesh_object("Tetra", v, [(0, 1, 2), (0, 3, 1), (0, 2, 3), (1, 3, 2)]))


def _link_back(path, names):
    with bpy.data.libraries.load(str(path), link=True) as (_, linked):
        linked.objects = list(names)
    for obj in linked.objects:
        bpy.context.collection.objects.link(obj)
    return linked.objects


def linked_target(s):
    obj = api.add_object(shape="BOX", dimensions=(0.04,) * 3, location=IN_FRONT, name="Prop")
    path = s.tmp / "props.blend"
    bpy.data.libraries.write(str(path), {obj})
    mesh = obj.data
    bpy.data.objects.remove(obj)
    bpy.data.meshes.remove(mesh)
    target(_link_back(path, ["Prop"])[0])


def linked_hand(s):
    """The hand (with its stored grasp) linked from a library file instead of local."""
    hand = s.hand
    parts = [hand, *rig.skins(hand).values(), rig.skin_mesh(hand)]
    path = s.tmp / "hands.blend"
    bpy.data.libraries.write(str(path), set(parts))
    names = [o.name for o in parts]
    for obj in parts:
        bpy.data.objects.remove(obj)
    s.settings.hand = _link_back(path, names)[0]
    assert s.settings.hand.library is not None and len(s.settings.hand.handshape.candidates)


def plain_armature(s):
    bpy.ops.object.armature_add()


def linked_armature(s):
    bpy.ops.object.armature_add()
    obj = bpy.context.object
    obj.name = "Rig"
    path = s.tmp / "character.blend"
    bpy.data.libraries.write(str(path), {obj})
    data = obj.data
    bpy.data.objects.remove(obj)
    bpy.data.armatures.remove(data)
    _link_back(path, ["Rig"])


def rename_bone(s):
    s.hand.data.bones["index_distal.R"].name = "index_tip.R"


def delete_bone(s):
    bpy.context.view_layer.objects.active = s.hand
    bpy.ops.object.mode_set(mode="EDIT")
    s.hand.data.edit_bones.remove(s.hand.data.edit_bones["little_distal.R"])
    bpy.ops.object.mode_set(mode="OBJECT")


def remove_dip_constraint(s):
    bone = s.hand.pose.bones["index_distal.R"]
    bone.constraints.remove(bone.constraints[rig.DIP_CONSTRAINT])


def scale_non_uniformly(s):
    s.hand.scale = (1.0, 1.2, 1.0)


def edit_mesh_mode(s):
    bpy.context.view_layer.objects.active = s.target
    bpy.ops.object.mode_set(mode="EDIT")


def edit_armature_mode(s):
    bpy.context.view_layer.objects.active = s.hand
    bpy.ops.object.mode_set(mode="EDIT")


def pose_mode(s):
    bpy.context.view_layer.objects.active = s.hand
    bpy.ops.object.mode_set(mode="POSE")


def active(name):
    def spoil(s):
        if name == "empty":
            empty_target(s)
            obj = s.settings.target
        elif name == "curve":
            curve_target(s)
            obj = s.settings.target
        elif name == "linked":
            linked_target(s)
            obj = s.settings.target
        else:
            obj = bpy.data.objects[name] if name else None
        s.settings.target = bpy.data.objects[TARGET]
        bpy.context.view_layer.objects.active = obj
    return spoil


def invalid_active_candidate(s):
    cand = s.hand.handshape.candidates[0]
    cand.valid, cand.failures = False, "gap: thumb 3.2 mm"


def target_gone(s):
    bpy.data.objects.remove(s.target)


def target_spoiled_since(s):
    s.target.handshape.primitive = ""
    s.target.data.vertices[0].co.x = float("nan")


def stored_count(s):
    s.vars["n"] = len(s.hand.handshape.candidates)


def unsaved_file(s):
    bpy.ops.wm.read_homefile(use_factory_startup=True)
    api.add_object(shape="CYLINDER", dimensions=(0.04, 0.04, 0.10), location=IN_FRONT, name=TARGET)
    api.add_hand()


# -- the cases ----------------------------------------------------------------------------------

@dataclass
class Case:
    id: str
    op: str
    spoil: object
    kind: str          # POLL (the button is disabled with this tooltip), ERROR or WARNING
    message: str       # exact, after .format(**vars): {tmp}, {n}, {size}, limits
    kwargs: dict = field(default_factory=dict)


NO_HAND = "No hand: click Add Hand first"
NO_TARGET = "No target: click Add Object or select a mesh and click Use Selected"
NO_GRASP_SHOW = "No stored grasp: click Calculate first"
NO_GRASP_ANIMATE = "No grasp to animate: click Calculate first"
EMPTY = "Target 'Empty' is an empty, not a mesh: pick a mesh object"
CURVE = "Target 'Curve' is a curve, not a mesh: pick a mesh object"
CAMERA = "Target 'Camera' is a camera, not a mesh: pick a mesh object"
ARMATURE = "Target 'Hand.R' is an armature, not a mesh: pick a mesh object"
SKIN = "'Hand.R skin index_distal.R' is the skin of a hand, not a target: pick the mesh to grasp"
NOT_A_HAND = "'Cube' is not a Handshape hand: add one with Add Hand"
NO_FACES = ("Target 'Edges' has no faces: a grasp needs a closed surface, so fill it (Edit Mode > Face > Fill) "
            "or pick another mesh")
FLAT = ("Target 'Plane' encloses no volume (flat or open): a grasp needs a closed solid, so give it thickness "
        "(Solidify modifier) or pick another mesh")
NOT_FINITE = "Target 'Box' has 2 vertices with NaN or infinite coordinates: fix or delete them in Edit Mode"
LINKED_TARGET = "Target 'Prop' is linked from a library: make it local first (Object > Relations > Make Local)"
RENAMED = ("Hand 'Hand.R' is missing bones index_distal.R (renamed or deleted): rename them back or undo the "
           "edit, or add a new hand")
DELETED = RENAMED.replace("index_distal.R", "little_distal.R")
SCALED = "Hand 'Hand.R' is scaled non-uniformly (1, 1.2, 1): give it the same scale on X, Y and Z (Alt+S clears it)"
LARGE = ("Cannot grasp 'Sphere': object too large for a {grasp} grasp: it is {size} cm across at its narrowest, "
         "this hand spans at most {max} cm: use a smaller object or a larger hand")
SMALL = ("Cannot grasp 'Sphere': object too small for a {grasp} grasp: it is at most {size} cm across, this grasp "
         "needs at least {min} cm: use a larger object or a smaller hand")
WRAP_LARGE = ("Cannot wrap '{name}': object too large to wrap: it is {size} cm across at its narrowest, this hand "
              "reaches around at most {max} cm: use a smaller object or a larger hand")
WRAP_SMALL = ("Cannot wrap 'Sphere': object too small to wrap: it is at most {size} cm across, the fingers close "
              "around at least {min} cm (a fingertip's breadth): use a larger object or a smaller hand")
LABELS = {"add_hand": "Add Hand", "reset_pose": "Reset Pose", "add_object": "Add Object",
          "use_selected": "Use Selected", "clear": "Clear", "calculate": "Calculate",
          "show_candidate": "Show Candidate", "animate": "Animate", "wrap": "Wrap", "render_preview": "Render Preview",
          "use_character": "Use Character Hand"}
MODES = [("edit_mesh", edit_mesh_mode, "Edit Mode: press Tab"), ("edit_armature", edit_armature_mode,
                                                                  "Edit Mode: press Tab"),
         ("pose", pose_mode, "Pose Mode: press Ctrl+Tab")]


def grasp_name(grasp):
    return grasp.lower().replace("_", "-")


CASES = [
    # Add Hand and Add Object: a scene is all they need; bad options
    Case("add_hand/length", "add_hand", None, "ERROR", "Cannot add a hand: hand length 0.5 m is outside 0.05-0.40 m",
         {"hand_length": 0.5}),
    Case("add_hand/location nan", "add_hand", None, "ERROR", "Location (nan, 0, 0) must be three finite numbers",
         {"location": (math.nan, 0.0, 0.0)}),
    Case("add_object/zero size", "add_object", None, "ERROR",
         "Dimensions (0.04, 0, 0.1) must be three sizes between 0.001 and 2 m", {"dimensions": (0.04, 0.0, 0.1)}),
    Case("add_object/3 m", "add_object", None, "ERROR",
         "Dimensions (3, 3, 3) must be three sizes between 0.001 and 2 m", {"dimensions": (3.0, 3.0, 3.0)}),
    Case("add_object/nan size", "add_object", None, "ERROR",
         "Dimensions (nan, 0.04, 0.1) must be three sizes between 0.001 and 2 m",
         {"dimensions": (math.nan, 0.04, 0.1)}),
    Case("add_object/location inf", "add_object", None, "ERROR", "Location and rotation must be finite numbers",
         {"location": (math.inf, 0.0, 0.0)}),
    # Use Selected: the active object must be a local mesh that is not a skin
    Case("use_selected/nothing active", "use_selected", active(None), "POLL",
         "Nothing is active: click a mesh object first"),
    Case("use_selected/empty", "use_selected", active("empty"), "POLL",
         "'Empty' is an empty, not a mesh: click a mesh object first"),
    Case("use_selected/curve", "use_selected", active("curve"), "POLL",
         "'Curve' is a curve, not a mesh: click a mesh object first"),
    Case("use_selected/camera", "use_selected", active("Camera"), "POLL",
         "'Camera' is a camera, not a mesh: click a mesh object first"),
    Case("use_selected/hand", "use_selected", active(HAND), "POLL",
         "'Hand.R' is an armature, not a mesh: click a mesh object first"),
    Case("use_selected/skin", "use_selected", active(f"{HAND} skin index_distal.R"), "POLL",
         "'Hand.R skin index_distal.R' is the skin of a hand: click the mesh to grasp first"),
    Case("use_selected/linked", "use_selected", active("linked"), "POLL",
         "'Prop' is linked from a library: make it local first (Object > Relations > Make Local)"),
    # Use Character Hand: a local armature whose bones are named as one of the known rigs'
    Case("use_character/mesh", "use_character", None, "ERROR",
         "'Cube' is a mesh, not an armature: pick the character's armature (the object its mesh is parented to or "
         "deformed by)", {"armature": "Cube"}),
    Case("use_character/no such object", "use_character", None, "ERROR",
         "Use Character Hand: there is no object 'Rig': pick the character's armature", {"armature": "Rig"}),
    Case("use_character/nothing active", "use_character", active(None), "ERROR",
         "Use Character Hand: no armature given and no active object: click the character's armature or pick it in "
         "the Hand panel"),
    Case("use_character/handshape hand", "use_character", None, "ERROR",
         "'Hand.R' is a Handshape hand, not a character: pick it as Hand in the Hand panel", {"armature": HAND}),
    Case("use_character/linked", "use_character", linked_armature, "ERROR",
         "Armature 'Rig' is linked from a library: make it local first (Object > Relations > Make Local)",
         {"armature": "Rig"}),
    Case("use_character/no known hand", "use_character", plain_armature, "ERROR",
         "Armature 'Armature': no left hand of a known rig: no finger bone is named as in Rigify generated rig, "
         "Rigify metarig (f_index.01.L); Mixamo rig (mixamorig:LeftHandIndex1); Unreal Engine / MPFB game-engine "
         "rig (index_01_l); MPFB / MakeHuman default rig (finger2-1.L); Auto-Rig Pro rig (c_index1.l); VRM 1.0 "
         "humanoid, VRM 0.x / Unity humanoid (leftIndexProximal); VRoid / VRM rig (J_Bip_L_Index1); rename the "
         "bones after one of these rigs", {"armature": "Armature", "side": "LEFT"}),
    # Clear
    Case("clear/no target", "clear", no_target, "POLL", "No target to clear"),
    # Reset Pose and Show Candidate
    Case("reset_pose/no hand", "reset_pose", no_hand, "POLL", NO_HAND),
    Case("reset_pose/not a hand", "reset_pose", not_a_hand, "ERROR", NOT_A_HAND),
    Case("reset_pose/bone renamed", "reset_pose", rename_bone, "ERROR", RENAMED),
    Case("reset_pose/bone deleted", "reset_pose", delete_bone, "ERROR", DELETED),
    Case("reset_pose/linked hand", "reset_pose", linked_hand, "ERROR", LINKED),
    Case("show_candidate/no hand", "show_candidate", no_hand, "POLL", NO_HAND),
    Case("show_candidate/no stored grasp", "show_candidate", no_stored_grasp, "POLL", NO_GRASP_SHOW),
    Case("show_candidate/index out of range", "show_candidate", stored_count, "ERROR",
         "Candidate 10 does not exist: 'Hand.R' has {n}, pick 1-{n}", {"index": 9}),
    Case("show_candidate/bone renamed", "show_candidate", rename_bone, "ERROR", RENAMED),
    Case("show_candidate/bone deleted", "show_candidate", delete_bone, "ERROR", DELETED),
    Case("show_candidate/linked hand", "show_candidate", linked_hand, "ERROR", LINKED),
    # Animate
    Case("animate/no hand", "animate", no_hand, "POLL", NO_HAND),
    Case("animate/no stored grasp", "animate", no_stored_grasp, "POLL", NO_GRASP_ANIMATE),
    Case("animate/end before start", "animate", None, "ERROR",
         "Frame range 40-10: the end must come after the start", {"frame_start": 40, "frame_end": 10}),
    Case("animate/end at start", "animate", None, "ERROR",
         "Frame range 20-20: the end must come after the start", {"frame_start": 20, "frame_end": 20}),
    Case("animate/invalid candidate", "animate", invalid_active_candidate, "ERROR",
         "Candidate 1 of 'Hand.R' is not a valid grasp (gap: thumb 3.2 mm): pick a valid one or Calculate again"),
    Case("animate/target deleted", "animate", target_gone, "ERROR",
         "The grasped object 'Cylinder' is gone: Calculate again"),
    Case("animate/target spoiled since", "animate", target_spoiled_since, "ERROR",
         "Target 'Cylinder' has 1 vertex with NaN or infinite coordinates: fix or delete them in Edit Mode"),
    Case("animate/bone renamed", "animate", rename_bone, "ERROR", RENAMED),
    Case("animate/bone deleted", "animate", delete_bone, "ERROR", DELETED),
    Case("animate/scaled", "animate", scale_non_uniformly, "ERROR", SCALED),
    Case("animate/linked hand", "animate", linked_hand, "ERROR", LINKED),
    # Calculate
    Case("calculate/no hand", "calculate", no_hand, "POLL", NO_HAND),
    Case("calculate/not a hand", "calculate", not_a_hand, "ERROR", NOT_A_HAND),
    Case("calculate/no target", "calculate", no_target, "POLL", NO_TARGET),
    Case("calculate/empty", "calculate", empty_target, "ERROR", EMPTY),
    Case("calculate/curve", "calculate", curve_target, "ERROR", CURVE),
    Case("calculate/camera", "calculate", camera_target, "ERROR", CAMERA),
    Case("calculate/the hand", "calculate", hand_as_target, "ERROR", ARMATURE),
    Case("calculate/skin", "calculate", skin_target, "ERROR", SKIN),
    Case("calculate/no faces", "calculate", edges_only, "ERROR", NO_FACES),
    Case("calculate/flat plane", "calculate", flat_plane, "ERROR", FLAT),
    Case("calculate/nan", "calculate", box_with(math.nan), "ERROR", NOT_FINITE),
    Case("calculate/inf", "calculate", box_with(math.inf), "ERROR", NOT_FINITE),
    Case("calculate/nan in an Add Object box", "calculate", box_with(math.nan, primitive=True), "ERROR", NOT_FINITE),
    *[Case(f"calculate/too large {g.lower()}", "calculate", too_large(g), "ERROR", LARGE, {"grasp": g})
      for g in precision.GRASPS],
    *[Case(f"calculate/too small {g.lower()}", "calculate", too_small(g), "ERROR", SMALL, {"grasp": g})
      for g in precision.GRASPS],
    Case("calculate/1M triangles too large", "calculate", million_triangles(0.15), "ERROR",
         LARGE.replace("'Sphere'", "'Million'").replace("{size}", "30.0"), {"grasp": "PINCH"}),
    Case("calculate/1M triangles too small", "calculate", million_triangles(0.001), "ERROR",
         SMALL.replace("'Sphere'", "'Million'").replace("{size}", "0.2"), {"grasp": "TRIPOD"}),
    Case("calculate/linked target", "calculate", linked_target, "ERROR", LINKED_TARGET),
    Case("calculate/linked hand", "calculate", linked_hand, "ERROR", LINKED),
    Case("calculate/bone renamed", "calculate", rename_bone, "ERROR", RENAMED),
    Case("calculate/bone deleted", "calculate", delete_bone, "ERROR", DELETED),
    Case("calculate/scaled", "calculate", scale_non_uniformly, "ERROR", SCALED),
    Case("calculate/no valid grasp", "calculate", tetrahedron, "WARNING",
         "No valid tripod grasp of 'Tetra': no opposing surface points {TRIPOD_min}-{TRIPOD_max} cm apart (their "
         "line within 26.6 degrees of both inward normals, the friction cones at friction 0.5). The hand and its stored grasp were left as they were: try another grasp "
         "type, a higher friction or another placement of the object", {"grasp": "TRIPOD"}),
    # Wrap
    Case("wrap/no hand", "wrap", no_hand, "POLL", NO_HAND),
    Case("wrap/no target", "wrap", no_target, "POLL", NO_TARGET),
    Case("wrap/empty", "wrap", empty_target, "ERROR", EMPTY),
    Case("wrap/curve", "wrap", curve_target, "ERROR", CURVE),
    Case("wrap/camera", "wrap", camera_target, "ERROR", CAMERA),
    Case("wrap/skin", "wrap", skin_target, "ERROR", SKIN),
    Case("wrap/no faces", "wrap", edges_only, "ERROR", NO_FACES),
    Case("wrap/flat plane", "wrap", flat_plane, "ERROR", FLAT),
    Case("wrap/nan", "wrap", box_with(math.nan), "ERROR", NOT_FINITE),
    Case("wrap/nan in an Add Object box", "wrap", box_with(math.nan, primitive=True), "ERROR", NOT_FINITE),
    Case("wrap/inf", "wrap", box_with(math.inf), "ERROR", NOT_FINITE),
    Case("wrap/too large", "wrap", too_large("WRAP"), "ERROR", WRAP_LARGE.replace("{name}", "Sphere")),
    Case("wrap/too small", "wrap", too_small("WRAP"), "ERROR", WRAP_SMALL),
    Case("wrap/1M triangles too large", "wrap", million_triangles(0.15), "ERROR",
         WRAP_LARGE.replace("{name}", "Million").replace("{size}", "30.0")),
    Case("wrap/linked target", "wrap", linked_target, "ERROR", LINKED_TARGET),
    Case("wrap/linked hand", "wrap", linked_hand, "ERROR", LINKED),
    Case("wrap/bone renamed", "wrap", rename_bone, "ERROR", RENAMED),
    Case("wrap/bone deleted", "wrap", delete_bone, "ERROR", DELETED),
    Case("wrap/scaled", "wrap", scale_non_uniformly, "ERROR", SCALED),
    Case("wrap/end before start", "wrap", None, "ERROR", "Frame range 60-1: the end must come at least 22 frames "
         "after the start (the approach and 15 closing joints)", {"frame_start": 60, "frame_end": 1}),
    Case("wrap/range too short", "wrap", None, "ERROR", "Frame range 1-20: the end must come at least 22 frames "
         "after the start (the approach and 15 closing joints)", {"frame_start": 1, "frame_end": 20}),
    Case("wrap/zero direction", "wrap", None, "ERROR", "The custom approach direction is zero: give a direction",
         {"approach": "CUSTOM", "direction": (0.0, 0.0, 0.0)}),
    # Render Preview
    Case("render_preview/no hand", "render_preview", no_hand, "POLL", NO_HAND),
    Case("render_preview/no target", "render_preview", no_target, "POLL", NO_TARGET),
    Case("render_preview/empty", "render_preview", empty_target, "ERROR", EMPTY),
    Case("render_preview/curve", "render_preview", curve_target, "ERROR", CURVE),
    Case("render_preview/camera", "render_preview", camera_target, "ERROR", CAMERA),
    Case("render_preview/linked target", "render_preview", linked_target, "ERROR", LINKED_TARGET),
    Case("render_preview/linked hand", "render_preview", linked_hand, "ERROR", LINKED),
    Case("render_preview/bone deleted", "render_preview", delete_bone, "ERROR", DELETED),
    Case("render_preview/scaled", "render_preview", scale_non_uniformly, "ERROR", SCALED),
    Case("render_preview/unsaved file", "render_preview", unsaved_file, "ERROR",
         "The file is not saved, so '//handshape_preview.png' has no folder: save the .blend first or give an "
         "absolute path"),
    Case("render_preview/not a folder", "render_preview", None, "ERROR",
         "Cannot write the preview to /dev/null/preview.png: File exists (/dev/null): pick another file",
         {"filepath": "/dev/null/preview.png"}),
    Case("render_preview/not png", "render_preview", None, "ERROR",
         "Preview file '{tmp}/preview.jpg' must end in .png", {"filepath": "{tmp}/preview.jpg"}),
    Case("render_preview/no view", "render_preview", None, "ERROR", "Pick at least one view: FRONT, SIDE or TOP",
         {"views": set()}),
    # Every operator from Edit Mode (of a mesh, of the hand's armature) and from Pose Mode
    *[Case(f"{op}/{mode}", op, spoil, "POLL", f"{label} works in Object Mode, not {leave} to leave it first")
      for op, label in LABELS.items() for mode, spoil, leave in MODES],
]
# Keyword arguments that only fill the expected message, not the operator's options.
MESSAGE_ONLY = {"grasp"}


def expected(case, s):
    values = {"tmp": str(s.tmp), **s.vars}
    for kind, (lo, hi) in limits().items():
        values[f"{kind}_min"], values[f"{kind}_max"] = cm(lo), cm(hi)
    if "grasp" in case.kwargs:
        g = case.kwargs["grasp"]
        values.update(grasp=grasp_name(g), min=values[f"{g}_min"], max=values[f"{g}_max"])
    elif case.op == "wrap":
        values.update(min=values["WRAP_min"], max=values["WRAP_max"])
    return case.message.format(**values)


def options(case, s):
    out = {k: v for k, v in case.kwargs.items() if k != "grasp" or case.op == "calculate"}
    if out.get("filepath"):
        out["filepath"] = out["filepath"].format(tmp=s.tmp)
    return out


def run_operator(op, kwargs, capfd):
    """(kind, message) of what `bpy.ops.handshape.<op>` reported; anything else fails."""
    capfd.readouterr()
    try:
        result = getattr(bpy.ops.handshape, op)(**kwargs)
    except RuntimeError as exc:
        text = str(exc).strip()
        assert "Traceback" not in text, text
        poll = re.fullmatch(rf"Operator bpy\.ops\.handshape\.{op}\.poll\(\) (.*)", text, re.S)
        if poll:
            return "POLL", poll.group(1)
        error = re.fullmatch(r"Error: (.*)", text, re.S)
        assert error, text
        return "ERROR", error.group(1)
    out = capfd.readouterr().out
    warnings = re.findall(r"^Warning: (.*)$", out, re.M)
    assert result == {"CANCELLED"} and warnings, (result, out)
    return "WARNING", warnings[-1]


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_refusal_reports_and_changes_nothing(case, scene, capfd):
    if case.spoil is not None:
        case.spoil(scene)
    before = full_state()
    kind, message = run_operator(case.op, options(case, scene), capfd)
    assert (kind, message) == (case.kind, expected(case, scene))
    diff = state_diff(before, full_state())
    assert not diff, diff[:10]


def test_every_operator_has_cases():
    from handshape_addon.operators import grasp, hand, preview
    operators = {cls.bl_idname.split(".")[1] for m in (hand, grasp, preview) for cls in m.classes}
    assert operators == set(LABELS) == {c.op for c in CASES}
    assert len({c.id for c in CASES}) == len(CASES)


# -- edits that are not bad input -----------------------------------------------------------------

def test_removed_constraint_still_grasps_right(scene):
    """A constraint removed from the rig (here the index DIP coupling) does not stop anything: the
    planner, the wrap and Animate work from the hand model and key every joint, so the grasp is
    the same; only hand-posing the rig loses that coupling or limit."""
    remove_dip_constraint(scene)
    hand = scene.hand
    stored = [list(c.angles) for c in hand.handshape.candidates]
    assert bpy.ops.handshape.show_candidate(index=1) == {"FINISHED"}
    assert bpy.ops.handshape.calculate(grasp="TRIPOD") == {"FINISHED"}
    again = [list(c.angles) for c in hand.handshape.candidates]
    assert np.allclose(again, stored, atol=1e-6)
    got = api.get_joint_angles(hand)
    for dof, angle in zip(DOF_NAMES, hand.handshape.candidates[0].angles):
        assert got[dof] == pytest.approx(math.degrees(angle), abs=0.05), dof
    assert bpy.ops.handshape.animate(frame_start=1, frame_end=40) == {"FINISHED"}
    assert bpy.ops.handshape.wrap(frame_start=101, frame_end=160) == {"FINISHED"}


def test_clear_of_a_linked_target_untargets_it_and_says_why(scene, capfd):
    linked_target(scene)
    capfd.readouterr()
    assert bpy.ops.handshape.clear() == {"FINISHED"}
    assert "Info: 'Prop' is no longer the target (it is linked from a library, so it stays)" in capfd.readouterr().out
    assert scene.settings.target is None and "Prop" in bpy.data.objects


# -- the table -----------------------------------------------------------------------------------

def markdown_table():
    """| case | operator | report | for every case, the messages as the user reads them."""
    rows = ["| # | case | operator | kind | report |", "|---|------|----------|------|--------|"]
    for i, case in enumerate(CASES, 1):
        size = getattr(case.spoil, "size", None)
        s = Scene(Path("<tmp>"), {"n": "<n>", "size": cm(size()) if size else "<size>"})
        text = expected(case, s).replace("|", "\\|")
        rows.append(f"| {i} | {case.id.split('/', 1)[1]} | {case.op} | {case.kind} | {text} |")
    return "\n".join(rows)


if __name__ == "__main__":
    print(markdown_table())
    print(f"\n{len(CASES)} cases")
