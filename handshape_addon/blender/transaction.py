"""All or nothing: a write to a hand that fails half-way puts back everything it touched.

    with transaction.hand_write(hand, "Animate"):
        keys.clear_range(...); keys.insert(...); hand.handshape.wrap_ratio = ...

A grasp writes the hand's action, its pose, its ID properties (the DIP switch), its stored
results (`Object.handshape`) and the scene's current frame. All of that is saved on entry;
if the block raises, it is put back and the error comes out as a HandshapeError saying that
nothing was changed. The action is saved as a whole copy (every F-curve, key, handle,
modifier, group and slot) and, on failure, swapped back in for the written one with
`ID.user_remap`, so every user of the action (another object sharing it, an NLA strip)
gets the original back; on success the copy is deleted. The solver never sees any of this.
"""
from __future__ import annotations

from contextlib import contextmanager

import bpy

from ..errors import HandshapeError, half_way_message

POSE_CHANNELS = ("location", "rotation_quaternion", "rotation_euler", "rotation_axis_angle", "scale")


def group_state(group):
    """A PropertyGroup's values as plain Python, nested groups and collections included."""
    state = {}
    for prop in group.bl_rna.properties:
        name = prop.identifier
        if name == "rna_type":
            continue
        value = getattr(group, name)
        if prop.type == "COLLECTION":
            state[name] = [group_state(item) for item in value]
        elif prop.type == "POINTER" and isinstance(value, bpy.types.PropertyGroup):
            state[name] = group_state(value)
        elif prop.is_readonly:
            continue
        elif getattr(prop, "is_enum_flag", False):
            state[name] = set(value)
        elif getattr(prop, "is_array", False):
            state[name] = tuple(value)
        else:
            state[name] = value
    return state


def restore_group(group, state):
    for name, value in state.items():
        if isinstance(value, list):
            items = getattr(group, name)
            items.clear()
            for item_state in value:
                restore_group(items.add(), item_state)
        elif isinstance(value, dict):
            restore_group(getattr(group, name), value)
        else:
            setattr(group, name, value)


class _HandSnapshot:
    def __init__(self, hand, scene):
        self.hand, self.scene = hand, scene
        ad = hand.animation_data
        self.had_animation_data = ad is not None
        self.action = ad.action if ad is not None else None
        slot = getattr(ad, "action_slot", None) if ad is not None else None
        self.slot = slot.identifier if slot is not None else None
        self.backup = self.action.copy() if self.action is not None else None
        self.pose = {pb.name: {c: tuple(getattr(pb, c)) for c in POSE_CHANNELS} for pb in hand.pose.bones}
        self.id_props = {k: hand[k] for k in hand.keys() if isinstance(hand[k], (bool, int, float, str))}
        self.results = group_state(hand.handshape)
        self.frame = (scene.frame_current, scene.frame_subframe) if scene is not None else None

    def discard(self):
        if self.backup is not None:
            bpy.data.actions.remove(self.backup)
            self.backup = None

    def restore(self):
        hand = self._restore_action()
        if self.frame is not None:
            self.scene.frame_set(self.frame[0], subframe=self.frame[1])
        for name, channels in self.pose.items():
            pb = hand.pose.bones.get(name)
            if pb is not None:
                for channel, value in channels.items():
                    setattr(pb, channel, value)
        for key in [k for k in hand.keys() if isinstance(hand[k], (bool, int, float, str))]:
            if key not in self.id_props:
                del hand[key]
        for key, value in self.id_props.items():
            hand[key] = value
        restore_group(hand.handshape, self.results)
        hand.update_tag()
        bpy.context.view_layer.update()

    def _restore_action(self):
        hand = self.hand
        ad = hand.animation_data
        written = ad.action if ad is not None else None
        if self.action is None:
            if written is not None:
                ad.action = None
                if written.users == 0:
                    bpy.data.actions.remove(written)
            if not self.had_animation_data and hand.animation_data is not None:
                hand.animation_data_clear()
            return hand
        name, backup = self.action.name, self.backup
        self.backup = None
        self.action.user_remap(backup)  # the hand, objects sharing the action, NLA strips
        bpy.data.actions.remove(self.action)
        backup.name = name
        ad = hand.animation_data
        if ad.action is None:
            ad.action = backup
        if hasattr(ad, "action_slot"):
            ad.action_slot = backup.slots.get(self.slot) if self.slot else None
        return hand


@contextmanager
def hand_write(hand, what, context=None):
    """Run a block that writes to `hand`; if it raises, undo its writes and raise a HandshapeError."""
    snapshot = _HandSnapshot(hand, (context or bpy.context).scene)
    try:
        yield
    except BaseException as exc:
        snapshot.restore()
        if isinstance(exc, HandshapeError) or not isinstance(exc, Exception):
            raise
        raise HandshapeError(half_way_message(what, exc)) from exc
    snapshot.discard()
