import bpy


def scene_state():
    """What a refused operator must leave unchanged: objects, transforms, data blocks."""
    bpy.context.view_layer.update()  # compare evaluated transforms, not stale ones
    objs = {o.name: (tuple(tuple(r) for r in o.matrix_world), o.parent.name if o.parent else None)
            for o in bpy.data.objects}
    blocks = {k: sorted(getattr(bpy.data, k).keys()) for k in ("objects", "meshes", "armatures", "materials",
                                                              "actions", "collections")}
    return objs, blocks


def _plain(value, digits=6):
    """A comparable copy of an RNA or ID property value: floats rounded, NaN as a string."""
    import math
    if isinstance(value, float):
        return "nan" if math.isnan(value) else round(value, digits)
    if isinstance(value, (bool, int, str)) or value is None:
        return value
    if isinstance(value, bpy.types.ID):
        return ("ID", value.name)
    if hasattr(value, "to_dict"):  # an ID property group
        return _plain(value.to_dict(), digits)
    if isinstance(value, dict):
        return {k: _plain(v, digits) for k, v in value.items()}
    if isinstance(value, (set, frozenset)):
        return sorted(value)
    try:
        return tuple(_plain(v, digits) for v in value)
    except TypeError:
        return repr(value)


def rna_state(struct):
    """Every property of a struct (a PropertyGroup, pose bone, keyframe...), nested groups included."""
    out = {}
    for prop in struct.bl_rna.properties:
        name = prop.identifier
        if name == "rna_type":
            continue
        value = getattr(struct, name)
        if prop.type == "COLLECTION":
            out[name] = [rna_state(item) for item in value]
        elif prop.type == "POINTER" and isinstance(value, bpy.types.PropertyGroup):
            out[name] = rna_state(value)
        elif prop.type == "POINTER" and not isinstance(value, bpy.types.ID) and value is not None:
            continue  # other nested structs: not what a file keeps for the user
        else:
            out[name] = _plain(value)
    return out


def _fcurves(action):
    """{(slot, data path, index): (keys, extrapolation, modifiers)} of an action, 4.2 or slotted."""
    if hasattr(action, "slots"):
        from bpy_extras import anim_utils
        bags = [(s.identifier, anim_utils.action_get_channelbag_for_slot(action, s)) for s in action.slots]
        curves = [(slot, fc) for slot, bag in bags if bag is not None for fc in bag.fcurves]
    else:
        curves = [(None, fc) for fc in action.fcurves]
    keyframe = ("co", "handle_left", "handle_right", "interpolation", "handle_left_type", "handle_right_type",
                "easing", "type")
    return {(slot, fc.data_path, fc.array_index):
            ([tuple(_plain(getattr(k, a)) for a in keyframe) for k in fc.keyframe_points], fc.extrapolation,
             fc.group.name if fc.group else None, [m.type for m in fc.modifiers])
            for slot, fc in curves}


def _custom_props(idblock):
    return {k: _plain(idblock[k]) for k in idblock.keys() if k != "handshape"}


def _checksum(mesh):
    co = [0.0] * (3 * len(mesh.vertices))
    mesh.vertices.foreach_get("co", co)
    return _plain((sum(co), sum(c * (i % 7) for i, c in enumerate(co))))


def deep_file_state(skip_images=("Render Result",), orphans=True):
    """All a user would miss: objects (transforms, parents, custom properties, pose, Handshape
    settings and results), actions with every F-curve's keys and handles, what animates what,
    the scene's frame and settings, and the names of every kind of data block (without
    `orphans`, only those a saved file keeps: used or with a fake user)."""
    bpy.context.view_layer.update()
    scene = bpy.context.scene
    objects = {}
    for o in bpy.data.objects:
        ad = o.animation_data
        anim = None
        if ad is not None:
            slot = getattr(ad, "action_slot", None)
            anim = (ad.action.name if ad.action else None, slot.identifier if slot else None,
                    sorted((d.data_path, d.array_index) for d in ad.drivers),
                    [(t.name, [s.action.name if s.action else None for s in t.strips]) for t in ad.nla_tracks])
        objects[o.name] = {
            "type": o.type, "data": o.data.name if o.data else None,
            "parent": (o.parent.name if o.parent else None, o.parent_type, o.parent_bone),
            "transform": _plain((o.location, o.rotation_euler, o.scale, o.matrix_world)),
            "flags": (o.hide_viewport, o.hide_render, o.hide_select, o.select_get(), _plain(o.color)),
            "collections": sorted(c.name for c in o.users_collection),
            "custom": _custom_props(o), "animation": anim,
            "handshape": rna_state(o.handshape) if hasattr(o, "handshape") else None,
            "pose": ({pb.name: (_plain((pb.location, pb.rotation_quaternion, pb.rotation_euler, pb.scale)),
                                pb.rotation_mode, _custom_props(pb), [c.name for c in pb.constraints])
                      for pb in o.pose.bones} if o.pose else None),
        }
    actions = {a.name: (_fcurves(a), a.use_fake_user, a.users) for a in bpy.data.actions}
    render, shading = scene.render, scene.display.shading
    scene_settings = {
        "frame": (scene.frame_current, scene.frame_start, scene.frame_end), "camera": _plain(scene.camera),
        "render": (render.engine, render.resolution_x, render.resolution_y, render.resolution_percentage,
                   render.filepath, render.film_transparent, render.image_settings.file_format),
        "shading": (shading.light, shading.color_type, shading.show_cavity, shading.show_shadows),
        "handshape": rna_state(scene.handshape) if hasattr(scene, "handshape") else _custom_props(scene),
        "active": _plain(bpy.context.view_layer.objects.active),
    }
    blocks = {k: sorted(b.name for b in getattr(bpy.data, k) if not (k == "images" and b.name in skip_images)
                        and (orphans or b.users or b.use_fake_user))
              for k in ("objects", "meshes", "armatures", "materials", "actions", "collections", "cameras",
                        "curves", "images", "lights")}
    meshes = {m.name: (len(m.vertices), len(m.polygons), _checksum(m)) for m in bpy.data.meshes}
    return {"objects": objects, "actions": actions, "scene": scene_settings, "blocks": blocks, "meshes": meshes}


def state_diff(before, after, path=""):
    """The paths where two deep states differ (for assertion messages)."""
    if isinstance(before, dict) and isinstance(after, dict):
        out = []
        for k in sorted(set(before) | set(after), key=repr):
            out += state_diff(before.get(k, "<missing>"), after.get(k, "<missing>"), f"{path}/{k}")
        return out
    return [] if before == after else [f"{path}: {str(before)[:160]} != {str(after)[:160]}"]


def full_state():
    """`deep_file_state`, plus what a refused operator must also leave as it was: the mode, the
    linked libraries, every pose bone's matrix_basis, every object's modifiers and constraints.
    Compare two with `assert not state_diff(before, after)`."""
    state = deep_file_state()
    state["mode"] = bpy.context.mode
    state["libraries"] = sorted(lib.filepath for lib in bpy.data.libraries)
    for o in bpy.data.objects:
        entry = state["objects"][o.name]
        entry["modifiers"] = [(m.name, m.type, m.show_viewport) for m in o.modifiers]
        entry["constraints"] = [(c.name, c.type, c.enabled, _plain(c.influence)) for c in o.constraints]
        if o.pose:
            entry["matrix_basis"] = {pb.name: _plain(pb.matrix_basis) for pb in o.pose.bones}
            entry["bone_constraints"] = {pb.name: [(c.name, c.type, c.enabled, _plain(c.influence))
                                                   for c in pb.constraints] for pb in o.pose.bones}
    return state
