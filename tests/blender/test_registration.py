import bpy

import handshape_addon
from handshape_addon import properties, ui
from handshape_addon.operators import hand

ALL = properties.classes + hand.classes + ui.classes
CLASSES = {cls.__name__ for cls in ALL}


def registered_names():
    by_flag = {cls.__name__ for cls in ALL if cls.is_registered}
    by_type = {cls.__name__ for cls in ALL if hasattr(bpy.types, cls.__name__)}
    # Operators and panels are also looked up by name in bpy.types; property groups are not.
    assert by_type <= by_flag
    return by_flag


def test_register_unregister_ten_times():
    assert registered_names() == CLASSES
    for _ in range(10):
        handshape_addon.unregister()
        assert registered_names() == set()
        assert not hasattr(bpy.types.Scene, "handshape") and not hasattr(bpy.types.Object, "handshape")
        handshape_addon.register()
        assert registered_names() == CLASSES
    assert bpy.ops.handshape.add_hand() == {"FINISHED"}


def test_panel_is_in_the_handshape_sidebar_tab():
    panel = bpy.types.HANDSHAPE_PT_hand
    assert (panel.bl_space_type, panel.bl_region_type, panel.bl_category) == ("VIEW_3D", "UI", "Handshape")
    op = bpy.types.HANDSHAPE_OT_add_hand
    assert op.bl_idname == "handshape.add_hand" and op.bl_options == {"REGISTER", "UNDO"}
