"""Skin radii of a character's hand segments (SPEC 12): fitted to the mesh the armature
deforms where it has one, else the hand model's radii scaled to the character's hand length.

    radii, fitted_from = skin_radii(measurement, points, weights)
    radii["index_distal"]    # metres: the flesh around that segment's axis
    fitted_from["index_distal"]  # "mesh" or "lengths"

A segment's mesh radius is the median distance to its axis of the vertices it moves most
(weight at least MIN_WEIGHT), taken along the middle of the segment only, where the skin is
a tube: the ends bulge into the knuckles and the fingertip's pad. Too few such vertices, and
the segment keeps the model's radius.
"""
from __future__ import annotations

import numpy as np

from .character_model import CharacterMeasurement
from .kinematics import segment_radius
from .model import load_model

MIN_WEIGHT = 0.5
# The part of a segment, from its head, whose vertices measure the tube.
MIDDLE = (0.2, 0.8)
MIN_VERTICES = 8


def scaled_radii(measurement: CharacterMeasurement) -> dict:
    """The hand model's flesh radii (rigs/human_hand.toml) scaled to the character's hand length."""
    model = load_model(side=measurement.side)
    scale = measurement.hand_length / model.hand_length
    return {s: segment_radius(model, s) * scale for s in measurement.joints}


def _tube_radius(joint, points):
    """The median distance to the segment's axis of the points along its middle, or None."""
    along = (points - joint.head) @ joint.direction
    middle = points[(along >= MIDDLE[0] * joint.length) & (along <= MIDDLE[1] * joint.length)]
    if len(middle) < MIN_VERTICES:
        return None
    offsets = middle - joint.head
    radial = offsets - np.outer(offsets @ joint.direction, joint.direction)
    return float(np.median(np.linalg.norm(radial, axis=1)))


def skin_radii(measurement: CharacterMeasurement, points=None, weights=None):
    """({segment: radius}, {segment: "mesh" or "lengths"}).

    `points` (n, 3) are the deformed mesh's vertices in its rest pose, in the space of the
    measurement (world); `weights` maps a bone name to the (n,) weight each vertex has for it.
    """
    radii = scaled_radii(measurement)
    sources = dict.fromkeys(radii, "lengths")
    if points is None or not weights:
        return radii, sources
    points = np.asarray(points, dtype=float)
    for segment, joint in measurement.joints.items():
        w = weights.get(joint.bone)
        if w is None:
            continue
        radius = _tube_radius(joint, points[np.asarray(w) >= MIN_WEIGHT])
        if radius is not None:
            radii[segment], sources[segment] = radius, "mesh"
    return radii, sources
