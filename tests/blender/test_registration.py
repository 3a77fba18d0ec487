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


def test_every_operator_and_panel_is_declared_as_blender_expects():
    from handshape_addon.operators import grasp, preview
    operators = hand.classes + grasp.classes + preview.classes
    assert {op.bl_idname for op in operators} == {
        "handshape.add_hand", "handshape.reset_pose", "handshape.use_character", "handshape.add_object", "handshape.use_selected",
        "handshape.clear", "handshape.calculate", "handshape.show_candidate", "handshape.animate", "handshape.wrap",
        "handshape.render_preview"}
    for op in operators:
        assert op.__name__ == "HANDSHAPE_OT_" + op.bl_idname.split(".")[1]
        assert op.bl_options == {"REGISTER", "UNDO"}, op.bl_idname
        assert op.__doc__ and op.bl_label
    for panel in ui.classes:
        assert panel.__name__.startswith("HANDSHAPE_PT_")
        assert (panel.bl_space_type, panel.bl_region_type, panel.bl_category) == ("VIEW_3D", "UI", "Handshape")


def test_polls_refuse_with_reasons():
    import pytest
    cases = [("calculate", "No hand"), ("animate", "No hand"), ("wrap", "No hand"), ("reset_pose", "No hand"),
             ("show_candidate", "No hand"), ("render_preview", "No hand"), ("clear", "No target")]
    for name, reason in cases:
        with pytest.raises(RuntimeError, match=reason):
            getattr(bpy.ops.handshape, name)()
    assert bpy.ops.handshape.add_hand() == {"FINISHED"}
    for name, reason in [("calculate", "No target"), ("wrap", "No target"), ("animate", "click Calculate first"),
                         ("show_candidate", "click Calculate first")]:
        with pytest.raises(RuntimeError, match=reason):
            getattr(bpy.ops.handshape, name)()
