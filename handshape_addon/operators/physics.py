"""Test Grip: the physics check of the hand's current grasp (SPEC 11)."""
import bpy
from bpy.props import BoolProperty

from .. import api
from ..properties import friction_property
from ..solver.hold import DIRECTION_NAMES
from .base import ApiOperator, target_poll


def direction_figures(shifts, turns):
    """'+x 0.4 mm 1 deg, ...' for a report or a panel."""
    return [f"{name} {shift * 1000:.1f} mm {turn:.0f} deg" for name, shift, turn in zip(DIRECTION_NAMES, shifts, turns)]


class HANDSHAPE_OT_test_grip(ApiOperator, bpy.types.Operator):
    """Simulate the hand's current grasp in MuJoCo: gravity along +-x, +-y, +-z for a second
    each; it holds when the object moves less than 2 cm and turns less than 15 degrees"""

    bl_idname = "handshape.test_grip"
    bl_label = "Test Grip"
    bl_options = {"REGISTER", "UNDO"}

    friction: friction_property()
    key_motion: BoolProperty(name="Key the Drops", default=False,
                             description="Key the simulated motion of the object after the current frame, so the "
                                         "timeline plays the six drops")

    poll = classmethod(target_poll)

    def act(self, context):
        s = context.scene.handshape
        return api.test_grip(s.hand, s.target, self.friction, self.key_motion, context)

    def finish(self, context, result):
        target = context.scene.handshape.target.name
        figures = ", ".join(direction_figures(*zip(*result.directions)))
        keyed = "; the drops are keyed after the current frame" if self.key_motion else ""
        if result.holds:
            self.report({"INFO"}, f"'{target}' holds in all six directions at friction {result.friction:g} "
                                  f"({result.seconds:.1f} s): {figures}{keyed}")
        else:
            self.report({"WARNING"}, f"'{target}' slips in {6 - result.held_count} of six directions at friction "
                                     f"{result.friction:g} ({result.pads} skins pressing on it): {figures}{keyed}")
        return {"FINISHED"}


classes = (HANDSHAPE_OT_test_grip,)
