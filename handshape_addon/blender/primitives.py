"""The closed primitives of Add Object (the thesis's ADD PRIMITIVE OBJECT), built with bmesh.

The object remembers its shape and size (`Object.handshape.primitive`, `primitive_size`), so
blender/target.py can answer it with the exact analytic surface while it is untouched.
"""
from __future__ import annotations

import bmesh
import bpy

SHAPES = ("BOX", "CYLINDER", "SPHERE")
SEGMENTS = 64          # around a cylinder or a sphere: within 0.2 % of the ideal shape
SPHERE_RINGS = 32
COLOR = (0.35, 0.55, 0.85, 1.0)


def primitive_size(shape, dims):
    """Full sizes along X, Y, Z: a sphere takes X as its diameter, a cylinder X as its diameter and Z as its height."""
    if shape == "SPHERE":
        return [dims[0]] * 3
    if shape == "CYLINDER":
        return [dims[0], dims[0], dims[2]]
    return list(dims)


def _mesh(shape, size, name):
    bm = bmesh.new()
    try:
        if shape == "BOX":
            bmesh.ops.create_cube(bm, size=1.0)
            bmesh.ops.scale(bm, vec=size, verts=bm.verts)
        elif shape == "CYLINDER":
            bmesh.ops.create_cone(bm, cap_ends=True, segments=SEGMENTS, radius1=size[0] / 2, radius2=size[0] / 2,
                                  depth=size[2])
        else:
            bmesh.ops.create_uvsphere(bm, u_segments=SEGMENTS, v_segments=SPHERE_RINGS, radius=size[0] / 2)
        mesh = bpy.data.meshes.new(name)
        bm.to_mesh(mesh)
    finally:
        bm.free()
    return mesh


def add_primitive(collection, shape, size, location, rotation, name):
    """A new mesh object of `shape` and full `size` (primitive_size) linked into `collection`.

    If linking or setting it up fails, the object and its mesh are removed and the error
    goes on: nothing is left behind.
    """
    mesh = _mesh(shape, size, name)
    obj = None
    try:
        obj = bpy.data.objects.new(name, mesh)
        obj.location = location
        obj.rotation_euler = rotation
        obj.handshape.primitive = shape
        obj.handshape.primitive_size = size
        obj.color = COLOR
        collection.objects.link(obj)
    except Exception:
        if obj is not None:
            bpy.data.objects.remove(obj)
        bpy.data.meshes.remove(mesh)
        raise
    return obj


def remove(obj):
    """Delete an Add Object primitive and its mesh when nothing else uses it."""
    mesh = obj.data
    bpy.data.objects.remove(obj)
    if mesh.users == 0:
        bpy.data.meshes.remove(mesh)
