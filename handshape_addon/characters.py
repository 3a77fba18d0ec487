"""The facade's part for a character's own rig (SPEC 12); `api` exports it.

    hand = hs.use_character("rig", "RIGHT")   # the armature becomes the scene's hand
    hand.report   # "Rigify generated rig, right hand: 5 digits, 15 phalanges, 4 metacarpals, ..."

Only a recognised hand changes the scene: the armature is marked as a character hand of
that side and becomes `Scene.handshape.hand`; every refusal leaves everything as it was.
"""
from __future__ import annotations

import bpy

from .blender.character import rest_bones, skin_samples
from .errors import HandshapeError, kind_phrase, linked_message, object_mode_message
from .solver import SIDES
from .solver.character import CharacterError, CharacterHand, recognise
from .solver.character_model import measure
from .solver.character_names import CONVENTIONS
from .solver.character_skin import skin_radii

LABELS = {c.key: c.label for c in CONVENTIONS}


def _armature(context, armature_name, what):
    if not armature_name:
        obj = context.view_layer.objects.active if context.view_layer else None
        if obj is None:
            raise HandshapeError(f"{what}: no armature given and no active object: click the character's armature "
                                 "or pick it in the Hand panel")
    else:
        obj = bpy.data.objects.get(armature_name)
        if obj is None:
            raise HandshapeError(f"{what}: there is no object '{armature_name}': pick the character's armature")
    if obj.type != "ARMATURE":
        raise HandshapeError(f"'{obj.name}' is {kind_phrase(obj.type)}, not an armature: pick the character's "
                             "armature (the object its mesh is parented to or deformed by)")
    if obj.library is not None or obj.data.library is not None:
        raise HandshapeError(linked_message(f"Armature '{obj.name}'"))
    if obj.handshape.is_hand:
        raise HandshapeError(f"'{obj.name}' is a Handshape hand, not a character: pick it as Hand in the Hand "
                             "panel")
    if min(abs(v) for v in obj.matrix_world.to_scale()) < 1e-9:
        raise HandshapeError(f"Armature '{obj.name}' is scaled to zero: give it a scale (Alt+S clears it)")
    if obj.matrix_world.to_3x3().determinant() < 0:
        # A mirroring scale turns a right hand's bones into a left hand's shape under right-hand names.
        raise HandshapeError(f"Armature '{obj.name}' is mirrored (a negative scale): clear the scale (Alt+S) or "
                             "apply it (Ctrl+A > Scale) first")
    return obj


def _recognised(context, armature_name, side, what):
    """(armature, CharacterHand), or the refusal of `what` ("Use Character Hand")."""
    if context.scene is None:
        raise HandshapeError(f"{what} needs a scene: open or create one first")
    if context.mode != "OBJECT":
        raise HandshapeError(object_mode_message(context.mode, what))
    if side not in SIDES:
        raise HandshapeError(f"Unknown side {side!r}: use RIGHT or LEFT")
    obj = _armature(context, armature_name, what)
    try:
        return obj, recognise(rest_bones(obj), side)
    except CharacterError as exc:
        raise HandshapeError(f"Armature '{obj.name}': {exc}") from None


def use_character(armature_name="", side="RIGHT", context=None) -> CharacterHand:
    """Recognise the `side` hand of an armature (the active object when no name is given) by
    its bone names and make the armature the scene's hand; returns what was found."""
    context = context if context is not None else bpy.context
    obj, found = _recognised(context, armature_name, side, "Use Character Hand")
    obj.handshape.character = found.convention
    obj.handshape.side = side
    context.scene.handshape.hand = obj
    return found


def character_model(armature_name="", side="RIGHT", context=None):
    """(CharacterMeasurement, {segment: skin radius}, {segment: "mesh" or "lengths"}) of the
    `side` hand of a character's armature, its radii fitted to the meshes it deforms. Reads
    only: the scene is not changed."""
    context = context if context is not None else bpy.context
    obj, found = _recognised(context, armature_name, side, "Measuring a character's hand")
    try:
        measurement = measure(found)
    except CharacterError as exc:
        raise HandshapeError(f"Armature '{obj.name}': {exc}") from None
    points, weights = skin_samples(obj, {j.bone for j in measurement.joints.values()}, context.scene)
    return (measurement, *skin_radii(measurement, points, weights))


def character_message(hand):
    """The refusal for a grasp asked of a character's hand, which only Handshape hands do yet."""
    label = LABELS.get(hand.handshape.character, hand.handshape.character)
    return (f"'{hand.name}' is a character's hand ({label}, {hand.handshape.side.lower()}): Calculate, Show "
            "Candidate, Animate and Wrap pose Handshape hands only for now: add one with Add Hand")
