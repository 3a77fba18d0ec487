"""Build the hand armature in Blender from the bpy-free bone specs (bone names, never
EditBone references, cross the Edit Mode boundary)."""
from __future__ import annotations

from itertools import chain

import bmesh
import bpy
import numpy as np
from mathutils import Matrix, Vector

from ..solver import rig_layout
from ..solver.geometry import capsule_mesh
from ..solver.hand_mesh import hand_mesh
from ..solver.kinematics import SEGMENTS
from ..solver.model import DOF_INDEX, HandModel

LIMIT_CONSTRAINT = "Joint limits"
DIP_CONSTRAINT = "DIP coupling"
DIP_PROPERTY = "dip_coupling"
SKIN_MATERIAL = "Handshape Skin"
NAIL_MATERIAL = "Handshape Nail"
DIGIT_PALETTES = {None: "THEME08", "thumb": "THEME01", "index": "THEME03", "middle": "THEME04",
                  "ring": "THEME09", "little": "THEME06"}
SKIN_COLOR = (0.80, 0.57, 0.46, 1.0)
NAIL_COLOR = (0.93, 0.78, 0.74, 1.0)


def _matrix(spec):
    m = Matrix.Identity(4)
    for r in range(3):
        for c in range(3):
            m[r][c] = float(spec.matrix[r, c])
        m[r][3] = float(spec.head[r])
    return m


def build_hand(context, model: HandModel, name: str, location) -> bpy.types.Object:
    """Create the armature and its skins in the active collection; return the armature.

    On any failure everything created so far is removed and the selection is put back, so
    the scene is left as it was.
    """
    created = []
    layer = context.view_layer
    active, selected = layer.objects.active, [o for o in layer.objects if o.select_get()]
    try:
        return _build(context, model, name, location, created)
    except Exception:
        for block in reversed(created):
            _remove(block)
        for obj in selected:
            obj.select_set(True)
        layer.objects.active = active
        raise


def _remove(block):
    collection = {bpy.types.Object: bpy.data.objects, bpy.types.Armature: bpy.data.armatures,
                  bpy.types.Mesh: bpy.data.meshes, bpy.types.Material: bpy.data.materials}
    for kind, data in collection.items():
        if isinstance(block, kind) and block.name in data:
            data.remove(block)


def _build(context, model, name, location, created):
    specs = rig_layout.bone_specs(model)
    arm_data = bpy.data.armatures.new(name)
    created.append(arm_data)
    arm = bpy.data.objects.new(name, arm_data)
    created.append(arm)
    arm.location = location
    context.collection.objects.link(arm)
    arm_data.display_type = "OCTAHEDRAL"
    arm.show_in_front = True

    for obj in context.view_layer.objects:
        obj.select_set(False)
    context.view_layer.objects.active = arm
    arm.select_set(True)
    _add_bones(arm_data, specs)
    _sort_bones(arm_data, specs)

    arm[DIP_PROPERTY] = True
    arm.id_properties_ui(DIP_PROPERTY).update(
        description="Finger DIP joints follow 2/3 of the PIP flexion (thesis 3.2); off: each DIP is free")
    for spec in specs:
        _setup_pose_bone(arm, spec, model)

    material = _material(SKIN_MATERIAL, SKIN_COLOR, created)
    for spec in specs:
        if spec.radius is not None:
            _add_skin(context, arm, spec, material, created)
    _add_skin_mesh(context, arm, model, (material, _material(NAIL_MATERIAL, NAIL_COLOR, created)), created)

    hs = arm.handshape
    hs.is_hand = True
    hs.hand_length = model.hand_length
    hs.side = model.side
    hs.rig_file = model.source
    return arm


def _material(name, color, created):
    material = bpy.data.materials.get(name)
    if material is None:
        material = bpy.data.materials.new(name)
        created.append(material)
        material.diffuse_color = color
    return material


def _add_bones(arm_data, specs):
    """The bones in Edit Mode, parents looked up by name: EditBones do not outlive the mode."""
    bpy.ops.object.mode_set(mode="EDIT")
    try:
        for spec in specs:
            eb = arm_data.edit_bones.new(spec.name)
            eb.head = (0.0, 0.0, 0.0)
            eb.tail = (0.0, spec.length, 0.0)
            eb.matrix = _matrix(spec)
            eb.use_deform = spec.radius is not None
            if spec.parent:
                eb.parent = arm_data.edit_bones[spec.parent]
                eb.use_connect = spec.connected
    finally:
        bpy.ops.object.mode_set(mode="OBJECT")


def _sort_bones(arm_data, specs):
    """Bone collections and colours by digit, and each skin's radius on its bone."""
    collections = {}
    for spec in specs:
        label = rig_layout.DIGIT_LABELS.get(spec.digit, "Hand")
        if label not in collections:
            collections[label] = arm_data.collections.new(label)
        bone = arm_data.bones[spec.name]
        collections[label].assign(bone)
        bone.color.palette = DIGIT_PALETTES[spec.digit]
        if spec.radius is not None:
            bone["radius"] = spec.radius


def _setup_pose_bone(arm, spec, model):
    pb = arm.pose.bones[spec.name]
    pb.rotation_mode = spec.rotation_mode
    if spec.segment == rig_layout.ROOT:
        return
    pb.lock_location = (True, True, True)
    pb.lock_scale = (True, True, True)
    pb.lock_rotation = tuple(c in spec.locked for c in range(3))
    if spec.segment.endswith("_distal") and spec.digit != "thumb":
        _add_dip_coupling(arm, pb, spec, model)
    con = pb.constraints.new("LIMIT_ROTATION")
    con.name = LIMIT_CONSTRAINT
    con.owner_space = "LOCAL"
    for c, axis in enumerate("xyz"):
        lo, hi = spec.limits[c]
        setattr(con, f"use_limit_{axis}", True)
        setattr(con, f"min_{axis}", lo)
        setattr(con, f"max_{axis}", hi)


def _add_dip_coupling(arm, pb, spec, model):
    middle = rig_layout.bone_name(f"{spec.digit}_middle", model.side)
    pip_max = float(model.limits[DOF_INDEX[f"{spec.digit}_pip"], 1])
    con = pb.constraints.new("TRANSFORM")
    con.name = DIP_CONSTRAINT
    con.target = arm
    con.subtarget = middle
    con.owner_space = con.target_space = "LOCAL"
    con.map_from = con.map_to = "ROTATION"
    con.from_min_x_rot, con.from_max_x_rot = 0.0, pip_max
    con.to_min_x_rot, con.to_max_x_rot = 0.0, model.dip_per_pip * pip_max
    con.map_to_x_from = con.map_to_y_from = con.map_to_z_from = "X"
    con.mix_mode_rot = "REPLACE"
    fcurve = con.driver_add("influence")
    driver = fcurve.driver
    driver.type = "AVERAGE"
    var = driver.variables.new()
    var.name = "coupled"
    var.type = "SINGLE_PROP"
    var.targets[0].id_type = "OBJECT"
    var.targets[0].id = arm
    var.targets[0].data_path = f'["{DIP_PROPERTY}"]'


def _smooth_child(context, arm, name, verts, faces, materials, created):
    """A smooth-shaded mesh object `name` with `materials`, linked and parented to the hand; the
    caller finishes the mesh (mesh.update) once it has written what else it needs."""
    mesh = bpy.data.meshes.new(name)
    created.append(mesh)
    _fill_mesh(mesh, verts, faces)
    mesh.polygons.foreach_set("use_smooth", np.ones(len(faces), bool))
    for material in materials:
        mesh.materials.append(material)
    obj = bpy.data.objects.new(name, mesh)
    created.append(obj)
    context.collection.objects.link(obj)
    obj.parent = arm
    return mesh, obj


def _fill_mesh(mesh, verts, faces):
    """`mesh.from_pydata(verts, [], faces)` without its Python tuples: arrays straight into
    foreach_set (through tuples, a hand's twenty meshes took a third of Add Hand)."""
    if isinstance(faces, np.ndarray):
        sizes, indices = np.full(len(faces), faces.shape[1], np.int32), faces.ravel()
    else:
        sizes = np.fromiter(map(len, faces), np.int32, len(faces))
        indices = np.fromiter(chain.from_iterable(faces), np.int32)
    mesh.vertices.add(len(verts))
    mesh.vertices.foreach_set("co", np.asarray(verts, np.float32).ravel())
    mesh.loops.add(int(sizes.sum()))
    mesh.polygons.add(len(sizes))
    mesh.polygons.foreach_set("loop_start", (np.cumsum(sizes) - sizes).astype(np.int32))
    mesh.polygons.foreach_set("vertices", np.asarray(indices, np.int32))
    mesh.update(calc_edges=True)


def _add_skin(context, arm, spec, material, created):
    verts, faces = capsule_mesh(spec.length, spec.radius)
    mesh, obj = _smooth_child(context, arm, f"{arm.name} skin {spec.name}", verts, faces, [material], created)
    mesh.update()
    obj.parent_type = "BONE"
    obj.parent_bone = spec.name
    # A bone child sits at the bone's tail: move it back so its mesh is in bone space.
    obj.matrix_parent_inverse = Matrix.Translation(Vector((0.0, -spec.length, 0.0)))
    obj.hide_select = True
    # The planner's collision proxy: the smooth skin mesh is what is seen and rendered. Hidden in
    # the view layer, not disabled in viewports: a disabled object's matrix is not evaluated.
    obj.hide_render = True
    obj.hide_set(True)
    obj.color = SKIN_COLOR
    obj.handshape.skin_of = spec.name
    return obj


def _add_skin_mesh(context, arm, model, materials, created):
    """The smooth hand mesh, deformed by the armature (Preserve Volume: knuckles keep their
    roundness where a linear blend would pinch them), over the capsules."""
    built = hand_mesh(model)
    mesh, obj = _smooth_child(context, arm, f"{arm.name} skin", built.verts, built.faces, materials, created)
    _write_weights(mesh, built.weights)
    mesh.polygons.foreach_set("material_index", built.nail.astype(np.int32))
    mesh.update()
    for segment in SEGMENTS:  # group i is column i of the weights
        obj.vertex_groups.new(name=rig_layout.bone_name(segment, model.side))
    modifier = obj.modifiers.new("Armature", "ARMATURE")
    modifier.object = arm
    modifier.use_deform_preserve_volume = True
    obj.hide_select = True
    obj.color = SKIN_COLOR  # for Workbench's object colours (previews), like the material's
    obj.handshape.skin_mesh = True
    return obj


def _write_weights(mesh, weights):
    """Deform weights (n, groups) through bmesh: a third of the time of VertexGroup.add per vertex."""
    bm = bmesh.new()
    try:
        bm.from_mesh(mesh)
        layer = bm.verts.layers.deform.verify()
        bm.verts.ensure_lookup_table()
        rows, cols = np.nonzero(weights)
        for row, col, weight in zip(rows.tolist(), cols.tolist(), weights[rows, cols].tolist()):
            bm.verts[row][layer][col] = weight
        bm.to_mesh(mesh)
    finally:
        bm.free()


def skins(arm):
    """{bone name: skin capsule} of a hand: the collision proxies the planner measures."""
    return {o.handshape.skin_of: o for o in arm.children if o.handshape.skin_of}


def skin_mesh(arm):
    """The smooth mesh a hand is seen and rendered with, or None (a hand made before it had one)."""
    return next((o for o in arm.children if o.handshape.skin_mesh), None)


def rendered(arm):
    """The objects a render of the hand shows: its smooth mesh, or the capsules of an older hand."""
    mesh = skin_mesh(arm)
    return [mesh] if mesh is not None else list(skins(arm).values())
