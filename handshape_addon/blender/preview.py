"""Workbench previews: front, side and top orthographic views of a hand and its target, tiled
into one contact-sheet PNG, with the contact points marked."""
from __future__ import annotations

import math
import tempfile
from pathlib import Path

import bmesh
import bpy
import numpy as np
from mathutils import Vector

from ..errors import HandshapeError
from . import rig
from .character import deformed_meshes
from .target import check_target

VIEWS = {"FRONT": (0.0, -1.0, 0.0), "SIDE": (1.0, 0.0, 0.0), "TOP": (0.0, 0.0, 1.0)}
MARKER_COLOR = (0.85, 0.1, 0.1, 1.0)


def render_workbench(scene, filepath, size=(1280, 800)):
    scene.render.engine = "BLENDER_WORKBENCH"
    scene.render.resolution_x, scene.render.resolution_y = size
    scene.render.resolution_percentage = 100
    shading = scene.display.shading
    shading.light = "STUDIO"
    shading.color_type = "OBJECT"
    shading.show_cavity = True
    shading.show_shadows = True
    scene.render.film_transparent = False
    scene.render.image_settings.file_format = "PNG"
    scene.render.filepath = str(filepath)
    bpy.ops.render.render(write_still=True)


def label(scene, text, location, size=0.011):
    curve = bpy.data.curves.new(f"Label {text}", "FONT")
    curve.body = text
    curve.size = size
    curve.align_x = "CENTER"
    obj = bpy.data.objects.new(f"Label {text}", curve)
    obj.location = location
    obj.rotation_euler = (math.pi / 2, 0.0, 0.0)  # faces the front view
    obj.color = (0.1, 0.1, 0.1, 1.0)
    scene.collection.objects.link(obj)
    return obj


CAMERA_DISTANCE = 2.0  # metres from the framed box's centre


def render_views(scene, objects, stem, views=("FRONT", "SIDE", "TOP"), size=300, framed=()):
    """Orthographic Workbench renders framing `objects` and the points `framed` (world), one
    PNG per view; returns the paths."""
    points = [o.matrix_world @ Vector(c) for o in objects for c in o.bound_box] + [Vector(p) for p in framed]
    lo = Vector(tuple(min(p[i] for p in points) for i in range(3)))
    hi = Vector(tuple(max(p[i] for p in points) for i in range(3)))
    centre, extent = (lo + hi) / 2, max((hi - lo)[:]) * 1.35
    cam_data = bpy.data.cameras.new("Preview Camera")
    cam_data.type = "ORTHO"
    cam_data.ortho_scale = extent
    # Only the framed box's depth: a character's other hand and body stay out of the side view.
    cam_data.clip_start, cam_data.clip_end = max(CAMERA_DISTANCE - extent, 1e-3), CAMERA_DISTANCE + extent
    cam = bpy.data.objects.new("Preview Camera", cam_data)
    scene.collection.objects.link(cam)
    previous_camera = scene.camera
    scene.camera = cam
    paths = []
    try:
        for view in views:
            d = Vector(VIEWS[view])
            cam.location = centre + d * CAMERA_DISTANCE
            # The camera's Y is its up; looking straight down, world Y is up in the picture.
            cam.rotation_euler = (0.0, 0.0, 0.0) if view == "TOP" else (-d).to_track_quat("-Z", "Y").to_euler()
            path = f"{stem}_{view.lower()}.png"
            render_workbench(scene, path, (size, size))
            paths.append(path)
    finally:
        scene.camera = previous_camera
        bpy.data.objects.remove(cam)
        bpy.data.cameras.remove(cam_data)
    return paths


def contact_sheet(paths_by_row, out_path):
    """Tile rows of equally sized PNGs into one PNG (through Blender's image API)."""
    rows = []
    for paths in paths_by_row:
        tiles = []
        for p in paths:
            img = bpy.data.images.load(p)
            w, h = img.size
            tiles.append(np.array(img.pixels[:]).reshape(h, w, 4))
            bpy.data.images.remove(img)
        rows.append(np.concatenate(tiles, axis=1))
    sheet = np.concatenate(rows[::-1], axis=0)  # Blender images start at the bottom row
    h, w = sheet.shape[:2]
    img = bpy.data.images.new("Contact Sheet", w, h, alpha=True)
    img.pixels = sheet.ravel()
    img.filepath_raw = str(out_path)
    img.file_format = "PNG"
    img.save()
    bpy.data.images.remove(img)


def _markers(scene, points, radius=0.0025):
    mesh = bpy.data.meshes.new("Contact Marker")
    bm = bmesh.new()
    bmesh.ops.create_uvsphere(bm, u_segments=12, v_segments=6, radius=radius)
    bm.to_mesh(mesh)
    bm.free()
    objs = []
    for p in points:
        o = bpy.data.objects.new("Contact Marker", mesh)
        o.location = p
        o.color = MARKER_COLOR
        o.show_in_front = True
        scene.collection.objects.link(o)
        objs.append(o)
    return objs, mesh


def render_grasp_preview(context, hand, target, filepath, views=("FRONT", "SIDE", "TOP"), size=360, framed=None):
    """One row of views of `hand` grasping `target` at the current frame, contacts marked.

    Framed on the target and the hand's skins, or on the target and the points `framed` (a
    character's hand: its meshes are a whole body). Everything else in the scene is hidden
    from the render while it runs, and restored.
    """
    scene = context.scene
    # A character shows the meshes its armature deforms; Handshape's hand its skins.
    skins = deformed_meshes(hand, scene) if hand.handshape.character else list(rig.skins(hand).values())
    cand = None
    if hand.handshape.candidates and hand.handshape.result_target == target.name:
        cand = hand.handshape.candidates[min(hand.handshape.active_candidate, len(hand.handshape.candidates) - 1)]
    points = [Vector(c.point) for c in cand.contacts] if cand else []
    markers, marker_mesh = _markers(scene, points)
    hidden = {o.name: o.hide_render for o in scene.objects}
    keep = {hand, target, *skins, *rig.rendered(hand), *markers}
    # Everything render_workbench sets, to put back afterwards.
    settings = [(owner, attr, getattr(owner, attr)) for owner, attrs in (
        (scene.render, ("engine", "resolution_x", "resolution_y", "resolution_percentage", "filepath",
                        "film_transparent")),
        (scene.render.image_settings, ("file_format",)),
        (scene.display.shading, ("light", "color_type", "show_cavity", "show_shadows"))) for attr in attrs]
    try:
        for o in scene.objects:
            o.hide_render = o not in keep
        bpy.context.view_layer.update()
        with tempfile.TemporaryDirectory() as tmp:
            framing = [target] + (skins if framed is None else [])
            paths = render_views(scene, framing, str(Path(tmp) / "view"), views, size, framed or ())
            contact_sheet([paths], filepath)
    finally:
        for o in markers:
            bpy.data.objects.remove(o)
        bpy.data.meshes.remove(marker_mesh)
        for name, value in hidden.items():
            if name in scene.objects:
                scene.objects[name].hide_render = value
        for owner, attr, value in settings:
            setattr(owner, attr, value)
    return filepath


def render_checked(context, hand, target, filepath, views, framed=None):
    """`render_grasp_preview` after checking the views and the file (a .png in a folder that
    can be made): api.render_preview's body; returns the path written."""
    check_target(target)
    order = [v for v in ("FRONT", "SIDE", "TOP") if v in set(views)]
    if not order:
        raise HandshapeError("Pick at least one view: FRONT, SIDE or TOP")
    path = Path(filepath)
    if path.suffix.lower() != ".png":
        raise HandshapeError(f"Preview file {filepath!r} must end in .png")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise HandshapeError(f"Cannot write the preview to {path}: {exc.strerror} ({exc.filename}): "
                             "pick another file") from None
    render_grasp_preview(context, hand, target, str(path), order, framed=framed)
    return str(path)
