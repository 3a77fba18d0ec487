import bpy


def scene_state():
    """What a refused operator must leave unchanged: objects, transforms, data blocks."""
    bpy.context.view_layer.update()  # compare evaluated transforms, not stale ones
    objs = {o.name: (tuple(tuple(r) for r in o.matrix_world), o.parent.name if o.parent else None)
            for o in bpy.data.objects}
    blocks = {k: sorted(getattr(bpy.data, k).keys()) for k in ("objects", "meshes", "armatures", "materials",
                                                              "actions", "collections")}
    return objs, blocks
