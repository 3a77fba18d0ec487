"""Add-on preferences: the defaults a new scene's Handshape settings start from."""
import bpy
from bpy.app.handlers import persistent
from bpy.props import EnumProperty, IntProperty

from .properties import SIDE_ITEMS, friction_property, hand_length_property

# The extension's own module (bl_ext.<repo>.handshape) owns the preferences; from a checkout
# the add-on is the handshape_addon package itself.
ADDON_ID = __package__.rpartition(".")[0] or __package__


class HandshapePreferences(bpy.types.AddonPreferences):
    bl_idname = ADDON_ID

    hand_length: hand_length_property()
    side: EnumProperty(name="Side", items=SIDE_ITEMS, default="RIGHT")
    friction: friction_property()
    frame_start: IntProperty(name="Frame Start", default=1, min=0)
    frame_end: IntProperty(name="Frame End", default=40, min=1)

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        col = layout.column()
        col.prop(self, "hand_length")
        col.row().prop(self, "side", expand=True)
        col.prop(self, "friction")
        col.prop(self, "frame_start")
        col.prop(self, "frame_end")


def preferences(context=None):
    addon = (context or bpy.context).preferences.addons.get(ADDON_ID)
    return addon.preferences if addon is not None else None


FIELDS = ("hand_length", "side", "friction", "frame_start", "frame_end")


def apply_defaults(scene, prefs):
    """Copy the preferences into a scene's settings, once: later the scene keeps its own.

    Only settings still at their built-in defaults are filled in: what the user already set
    in a scene (a new one, or a file saved where no preferences were applied) stays.
    """
    s = scene.handshape
    if s.defaults_applied or prefs is None:
        return
    props = s.bl_rna.properties
    for name in FIELDS:
        if getattr(s, name) == props[name].default:
            setattr(s, name, getattr(prefs, name))
    s.defaults_applied = True


@persistent
def _on_load(_dummy):
    prefs = preferences()
    for scene in bpy.data.scenes:
        apply_defaults(scene, prefs)


classes = (HandshapePreferences,)
_register_classes, _unregister_classes = bpy.utils.register_classes_factory(classes)


def register():
    _register_classes()
    bpy.app.handlers.load_post.append(_on_load)


def unregister():
    if _on_load in bpy.app.handlers.load_post:
        bpy.app.handlers.load_post.remove(_on_load)
    _unregister_classes()
