"""A batch's JSON lines from planner and wrap results (batch.py): the joint angles by DOF name
(degrees), the wrist pose, the contacts and every metric, in the object's frame.

The object's frame is its world placement without its scale: the imported mesh's own
coordinates times the line's `scale`, in metres, so a data set can put the hand back on the
object file it names.
"""
from __future__ import annotations

import math

import numpy as np
from mathutils import Matrix, Vector

from . import api, characters
from .blender import target as targets
from .solver import DOF_NAMES, SEGMENTS, hold, rig_layout
from .solver.wrap import placed_capsules

# Points along a touching bone's axis where the wrap's contact with the surface is looked for.
WRAP_CONTACT_SAMPLES = 9


def _json_number(value):
    """NaN and infinities are not JSON: a metric that was not computed is null."""
    value = float(value)
    return value if math.isfinite(value) else None


def _metrics(metrics):
    out = {}
    for key, value in metrics.items():
        if isinstance(value, (bool, np.bool_)) or value is None:
            out[key] = None if value is None else bool(value)
        elif isinstance(value, (int, float, np.floating, np.integer)):
            out[key] = _json_number(value)
    return out


def object_from_armature(hand, target):
    """Armature space of the hand to the object's frame (a 4x4 mathutils Matrix)."""
    location, rotation, _ = target.matrix_world.decompose()
    return Matrix.LocRotScale(location, rotation, None).inverted() @ hand.matrix_world


def _rows(matrix):
    return [[_json_number(v) for v in row] for row in matrix]


def _contact(to_object, segment, point, normal, gap=None):
    normal = (to_object.to_3x3() @ Vector(normal)).normalized()
    out = {"segment": segment, "point": list(to_object @ Vector(point)), "normal": list(normal)}
    if gap is not None:
        out["gap"] = _json_number(gap)
    return out


def _angles(angles):
    return {name: math.degrees(float(a)) for name, a in zip(DOF_NAMES, angles)}


def plan_records(hand, target, result, keep):
    """One record body per ranked candidate (at most `keep`), or one saying why there is none."""
    if not result.candidates:
        return [{"rank": 1, "valid": False, "reason": result.reason}]
    to_object = object_from_armature(hand, target)
    if characters.is_character(hand):  # a character's plan is in world space
        to_object = to_object @ hand.matrix_world.inverted()
    bodies = []
    for rank, cand in enumerate(result.candidates[:keep], 1):
        m = _metrics(cand.metrics)
        bodies.append({
            "rank": rank, "valid": bool(cand.valid), "reason": None if cand.valid else
            ("; ".join(map(str, cand.failures)) or result.reason),
            "epsilon": m.get("epsilon"), "u": m.get("u"), "gap": m.get("max_gap"),
            "penetration": m.get("max_penetration"), "force_closure": m.get("force_closure"), "metrics": m,
            "angles": _angles(cand.angles), "wrist": _rows(to_object @ Matrix(cand.wrist.tolist())),
            "contacts": [dict(_contact(to_object, c.segment, c.point, c.normal, c.gap), digit=c.digit)
                         for c in cand.contacts], "notes": list(result.notes)})
    return bodies


def _touching_axes(hand, target, result):
    """(surface, {segment: (head, tail)}) of the wrap's touching bones, both in the space the wrap
    was planned in: the armature's for Handshape's hand, world for a character's, whose bones
    are the solver's capsules (the character's bones are posed onto them)."""
    if characters.is_character(hand):
        model = characters.character_rig(hand, what="Recording the wrap").model
        heads, tails, _ = placed_capsules(model, result.angles, result.wrist)
        axes = {s: (heads[i], tails[i]) for i, s in enumerate(SEGMENTS)}
        return targets.surface_for(hand, target, space=np.eye(4)), {s: axes[s] for s in result.contacts}
    to_armature = hand.matrix_world.inverted()
    bones = api.segments(hand)
    side = hand.handshape.side
    axes = {}
    for segment in result.contacts:
        head, tail, _ = bones[rig_layout.bone_name(segment, side)]
        axes[segment] = (np.array(to_armature @ head), np.array(to_armature @ tail))
    return targets.surface_for(hand, target), axes


def _wrap_contacts(hand, target, result, to_object):
    """Where each touching bone meets the surface: the closest surface point to its axis."""
    surface, axes = _touching_axes(hand, target, result)
    contacts = []
    for segment, (head, tail) in axes.items():
        samples = head + np.linspace(0.0, 1.0, WRAP_CONTACT_SAMPLES)[:, None] * (tail - head)
        points, normals = surface.closest(samples)
        k = int(np.argmin(np.linalg.norm(points - samples, axis=1)))
        contacts.append(_contact(to_object, segment, points[k], normals[k]))
    return contacts


def wrap_record(hand, target, result):
    """The record body of a wrap (one rank: the wrap has one result)."""
    to_object = object_from_armature(hand, target)
    if characters.is_character(hand):  # a character's wrap is planned in world space
        to_object = to_object @ hand.matrix_world.inverted()
    return {"rank": 1, "valid": True, "contact_ratio": float(result.contact_ratio),
            "penetration": float(result.max_penetration),
            "metrics": {"contact_ratio": float(result.contact_ratio), "max_penetration": float(result.max_penetration)},
            "angles": _angles(result.angles), "wrist": _rows(to_object @ Matrix(result.wrist.tolist())),
            "contacts": _wrap_contacts(hand, target, result, to_object), "warnings": list(result.warnings),
            "notes": list(result.notes)}


def hold_fields(result):
    """--physics: whether the grasp holds (SPEC 11) and, per gravity direction, how far the
    object moved (m) and turned (degrees) in its second."""
    return {"holds": bool(result.holds), "held_directions": int(result.held_count),
            "hold_directions": [{"gravity": name, "displacement": _json_number(shift), "rotation_deg": _json_number(turn),
                                 "held": bool(ok)}
                                for name, (shift, turn), ok in zip(hold.DIRECTION_NAMES, result.directions, result.held)],
            "hold_pads": int(result.pads), "hold_seconds": _json_number(result.seconds)}
