"""Render a contact-sheet preview of the current grasp."""
import bpy
from bpy.props import EnumProperty, StringProperty

from .. import api
from ..errors import HandshapeError
from .base import ApiOperator, target_poll


class HANDSHAPE_OT_render_preview(ApiOperator, bpy.types.Operator):
    """Render the hand and its target (Workbench) from the front, side and top into one PNG"""

    bl_idname = "handshape.render_preview"
    bl_label = "Render Preview"
    bl_options = {"REGISTER", "UNDO"}

    filepath: StringProperty(name="File", subtype="FILE_PATH", default="//handshape_preview.png")
    views: EnumProperty(name="Views", options={"ENUM_FLAG"}, default={"FRONT", "SIDE", "TOP"},
                        items=(("FRONT", "Front", ""), ("SIDE", "Side", ""), ("TOP", "Top", "")))

    poll = classmethod(target_poll)

    def act(self, context):
        s = context.scene.handshape
        if self.filepath.startswith("//") and not bpy.data.filepath:
            raise HandshapeError(f"The file is not saved, so '{self.filepath}' has no folder: save the .blend "
                                 "first or give an absolute path")
        path = api.render_preview(s.hand, s.target, bpy.path.abspath(self.filepath), self.views, context)
        return f"Preview written to {path}"


classes = (HANDSHAPE_OT_render_preview,)
