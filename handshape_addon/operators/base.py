"""What every Handshape operator shares: the polls, and the base classes that call `api`
and turn its one refusal, a HandshapeError, into an ERROR report.

ApiOperator: `act(context)` calls api and returns what `finish(context, result)` reports
(by default `result` is the INFO text itself).

SteppedOperator: `steps(context)` returns a solve (solver/progress.py). Clicked in the GUI,
the solve is stepped from a window timer a slice at a time, so Blender keeps drawing, the
cursor and the status bar show how far it is, and Esc stops it between two steps. A solve
changes the scene only after its last step, so a cancelled one leaves nothing behind. Run
from a script, the redo panel or in the background, `execute` runs the same solve straight
through.
"""
import time

from ..errors import HandshapeError, object_mode_message
from ..solver import progress

# Work per timer tick: short enough that Esc feels immediate, long enough that the redraws
# between ticks (slow on software OpenGL) take a small share of the time.
SLICE_SECONDS = 0.2
# Let the user look around while waiting; every other event (edits, undo, tools) waits.
VIEW_EVENTS = {"MIDDLEMOUSE", "WHEELUPMOUSE", "WHEELDOWNMOUSE", "MOUSEMOVE", "INBETWEEN_MOUSEMOVE",
               "TRACKPADPAN", "TRACKPADZOOM", "MOUSEROTATE", "NDOF_MOTION"}


def object_mode_poll(cls, context):
    if context.scene is None:
        cls.poll_message_set("Needs a scene")
        return False
    if context.mode != "OBJECT":
        cls.poll_message_set(object_mode_message(context.mode, cls.bl_label))
        return False
    return True


def hand_poll(cls, context):
    if not object_mode_poll(cls, context):
        return False
    if context.scene.handshape.hand is None:
        cls.poll_message_set("No hand: click Add Hand first")
        return False
    return True


def target_poll(cls, context):
    if not hand_poll(cls, context):
        return False
    if context.scene.handshape.target is None:
        cls.poll_message_set("No target: click Add Object or select a mesh and click Use Selected")
        return False
    return True


def stored_grasp_poll(cls, context, message):
    """hand_poll, and the hand must have a stored grasp; `message` says what is missing."""
    if not hand_poll(cls, context):
        return False
    if not len(context.scene.handshape.hand.handshape.candidates):
        cls.poll_message_set(message)
        return False
    return True


class ApiOperator:
    """Mixin for a bpy.types.Operator whose `act(context)` calls `api`."""

    def execute(self, context):
        try:
            result = self.act(context)
        except HandshapeError as exc:
            return self.refuse(exc)
        return self.finish(context, result)

    def finish(self, context, result):
        self.report({"INFO"}, result)
        return {"FINISHED"}

    def refuse(self, exc):
        self.report({"ERROR"}, str(exc))
        return {"CANCELLED"}


class SteppedOperator(ApiOperator):
    """Mixin: subclasses define `steps(context)` (a solve) and `finish(context, result)` (report)."""

    def act(self, context):
        return progress.run(self.steps(context))

    def invoke(self, context, event):
        if context.window is None:
            return self.execute(context)
        wm = context.window_manager
        self._solve = self.steps(context)
        self._timer = wm.event_timer_add(0.01, window=context.window)
        wm.progress_begin(0, 100)
        wm.modal_handler_add(self)
        self._status(context, 0.0, "starting")
        return {"RUNNING_MODAL"}

    def modal(self, context, event):
        if event.type == "ESC" and event.value == "PRESS":
            self._solve.close()
            self._end(context)
            self.report({"INFO"}, f"{self.bl_label} cancelled: nothing was changed")
            return {"CANCELLED"}
        if event.type != "TIMER":  # any window timer is a chance to step; events carry no timer id
            return {"PASS_THROUGH"} if event.type in VIEW_EVENTS else {"RUNNING_MODAL"}
        deadline = time.perf_counter() + SLICE_SECONDS
        try:
            while True:
                fraction, stage = next(self._solve)
                if time.perf_counter() > deadline:
                    break
        except StopIteration as done:
            self._end(context)
            return self.finish(context, done.value)
        except HandshapeError as exc:
            self._end(context)
            return self.refuse(exc)
        except BaseException:
            self._end(context)
            raise
        self._status(context, fraction, stage)
        return {"RUNNING_MODAL"}

    def _status(self, context, fraction, stage):
        text = f"Handshape {self.bl_label}: {stage}, {100 * fraction:.0f} % (Esc to cancel)"
        if text != getattr(self, "_shown", None):  # each new text redraws the status bar
            self._shown = text
            context.window_manager.progress_update(int(100 * fraction))
            context.workspace.status_text_set(text)

    def _end(self, context):
        wm = context.window_manager
        wm.event_timer_remove(self._timer)
        wm.progress_end()
        context.workspace.status_text_set(None)
