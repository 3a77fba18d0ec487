"""A character hand's measurements from its rest pose: the wrist frame, segment lengths and
each joint's flexion and abduction axes (SPEC 12), from a `character.CharacterHand`.

    hand = measure(recognise(bones, "RIGHT"))
    hand.wrist                         # 4x4 world: the hand frame H (x distal, y palmar, z = x cross y)
    hand.joints["index_middle"].length
    hand.joints["index_middle"].flexion        # world axis: + bends toward the palm
    hand.joints["index_middle"].flexion_local  # the same axis in the bone's rest axes

Nothing is assumed about how a rig's author rolled the bones. The palm's frame comes from
where the joints are: x from the wrist toward the knuckles, the thumb side from the little
finger's knuckle to the index's, and the palmar side from the hand's side (a right hand's
palm faces thumb-side cross distal). A digit's flexion axis is the normal of the plane its
rest curl lies in (see `_curl_axis`), turned so that + bends toward the palm. A straight
digit has no curl plane: then each bone's own X or Z axis (its roll) nearest the palm's
flexion direction, or that direction itself if neither is within ROLL_ACCEPTED of it.
`flexion_local` says how the axis sits in the bone: (1, 0, 0) is a turn about its X channel.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .character import CharacterError, CharacterHand
from .kinematics import FINGER_SEGMENTS, THUMB_SEGMENTS
from .model import DIGITS, FINGERS

# A digit whose rest pose bends less than this between its bones is straight: no curl plane.
MIN_CURL = math.radians(3.0)
# Without a curl, a bone axis this close to the palm's flexion direction is taken; one of
# X and Z is always within 45 degrees of it, so beyond this the roll says nothing.
ROLL_ACCEPTED = math.radians(20.0)


@dataclass(frozen=True)
class Joint:
    """The joint at the head of one segment, and the segment to the next joint."""
    segment: str
    bone: str                  # the measured bone
    control: str | None        # the bone an animator turns, if any
    head: np.ndarray           # world
    length: float              # to the next joint (or the bone's tail at a fingertip)
    direction: np.ndarray      # unit, along the segment
    flexion: np.ndarray        # unit world axis; a + turn about it bends toward the palm
    flexion_local: np.ndarray  # that axis in the bone's rest axes (X, Y, Z components)
    flexion_from: str          # "roll" (a bone axis), "curl" (the rest curl's plane) or "palm"
    abduction: np.ndarray | None  # at a finger's MCP: unit world axis, + turns toward the little finger


@dataclass(frozen=True)
class CharacterMeasurement:
    side: str
    wrist: np.ndarray          # 4x4 world pose of the hand frame H
    hand_length: float         # wrist to the middle (else index) fingertip along the digit
    joints: dict               # segment -> Joint, for every segment the rig has

    def to_hand(self, point):
        """A world point in H coordinates."""
        return self.wrist[:3, :3].T @ (np.asarray(point, dtype=float) - self.wrist[:3, 3])


def _unit(v):
    n = np.linalg.norm(v)
    return v / n if n > 1e-12 else None


def _chain(hand: CharacterHand, digit):
    order = THUMB_SEGMENTS if digit == "thumb" else FINGER_SEGMENTS
    return [f"{digit}_{s}" for s in order if f"{digit}_{s}" in hand.measured]


def _wrist_frame(hand: CharacterHand, knuckles):
    """H in world from the wrist (the hand bone's head) and the fingers' MCP joints."""
    origin = hand.rest[hand.hand].head
    distal = _unit(knuckles.get("middle", np.mean(list(knuckles.values()), axis=0)) - origin)
    ulnar = [knuckles[f] for f in FINGERS[1:] if f in knuckles]
    if ulnar:
        across = knuckles["index"] - ulnar[-1]
    else:  # a thumb and an index only: the thumb's base is on the thumb side (and a little palmar)
        across = hand.rest[hand.measured["thumb_metacarpal"]].head - knuckles["index"]
    thumb_side = _unit(across - distal * (across @ distal)) if distal is not None else None
    if thumb_side is None:
        raise CharacterError("the hand bone's head lies on the knuckles or the knuckles are in line with the "
                             "wrist: the palm has no shape to measure")
    mirror = 1.0 if hand.side == "RIGHT" else -1.0
    palmar = mirror * np.cross(thumb_side, distal)
    frame = np.eye(4)
    frame[:3, :3] = np.column_stack([distal, palmar, np.cross(distal, palmar)])
    frame[:3, 3] = origin
    return frame


def _segments(hand: CharacterHand, chain):
    """(head, length, direction) per segment of one digit, from joint to joint."""
    out = []
    for i, segment in enumerate(chain):
        bone = hand.rest[hand.measured[segment]]
        end = hand.rest[hand.measured[chain[i + 1]]].head if i + 1 < len(chain) else bone.tail
        if np.linalg.norm(end - bone.head) < 1e-9:
            raise CharacterError(f"{bone.name} has no length: its head is where the next joint of the "
                                 f"{segment.split('_')[0]} is; move one of them")
        out.append((bone.head, float(np.linalg.norm(end - bone.head)), _unit(end - bone.head)))
    return out


def _curl_axis(segments, toward):
    """The unit normal of the plane a digit's rest curl lies in, + toward `toward`, or None.

    The plane holds the first bone and the line from the chain's start to its end, as Rigify
    rolls a generated finger's bones (rigify.utils.bones.compute_chain_x_axis), so a metarig
    measured here flexes about the axes its generated rig will have.
    """
    (start, _, first), (head, length, direction) = segments[0], segments[-1]
    span = _unit(head + length * direction - start)
    normal = np.cross(first, span) if span is not None else np.zeros(3)
    if np.linalg.norm(normal) < math.sin(MIN_CURL):
        return None
    axis = _unit(normal)
    return axis if axis @ toward >= 0 else -axis


def _bone_axis_near(matrix, axis):
    """The bone axis (+-X or +-Z) nearest `axis`, and the angle between them."""
    candidates = [s * matrix[:, c] for c in (0, 2) for s in (1.0, -1.0)]
    best = max(candidates, key=lambda v: v @ axis)
    return best, math.acos(min(1.0, float(best @ axis)))


def _flexion(matrix, direction, curl, palm_flexion):
    """(axis, source) of one joint: see the module's docstring for the order of preference."""
    if curl is not None:
        planar = _unit(curl - direction * (curl @ direction))
        if planar is not None:
            return planar, "curl"
    axis, angle = _bone_axis_near(matrix, palm_flexion)
    return (axis, "roll") if angle <= ROLL_ACCEPTED else (palm_flexion, "palm")


def _digit_joints(hand: CharacterHand, digit, frame):
    chain = _chain(hand, digit)
    segments = _segments(hand, chain)
    palmar, thumb_side = frame[:3, 1], frame[:3, 2] * (1.0 if hand.side == "RIGHT" else -1.0)
    # The thumb's pad turns toward the palm's middle, across the palm; a finger's straight to it.
    bend = _unit(palmar - thumb_side) if digit == "thumb" else palmar
    first = 1 if chain[0].endswith("_metacarpal") and digit != "thumb" else 0
    # A finger's metacarpal fans out from the palm: only its phalanges show the curl's plane.
    curl = _curl_axis(segments[first:], np.cross(segments[first][2], bend))
    joints = {}
    for segment, (head, length, direction) in zip(chain, segments):
        bone = hand.rest[hand.measured[segment]]
        palm_flexion = _unit(np.cross(direction, bend))
        if palm_flexion is None:  # a bone pointing where it would bend to: its own X is as good as any
            palm_flexion = bone.matrix[:, 0]
        axis, source = _flexion(bone.matrix, direction, curl, palm_flexion)
        abduction = None
        if segment.endswith("_proximal") and digit != "thumb":
            ulnar = -thumb_side
            spread = np.cross(direction, ulnar)
            abduction = _unit(spread - axis * (spread @ axis))
        joints[segment] = Joint(segment, bone.name, hand.controls.get(segment), head, length, direction, axis,
                                bone.matrix.T @ axis, source, abduction)
    return joints


def measure(hand: CharacterHand) -> CharacterMeasurement:
    """The hand model's geometry from a recognised character hand's rest pose."""
    knuckles = {f: hand.rest[hand.measured[f"{f}_proximal"]].head for f in FINGERS if f in hand.digits}
    frame = _wrist_frame(hand, knuckles)
    joints = {}
    for digit in DIGITS:
        if digit in hand.digits:
            joints.update(_digit_joints(hand, digit, frame))
    reach = "middle" if "middle" in hand.digits else "index"
    hand_length = float(np.linalg.norm(knuckles[reach] - frame[:3, 3])) + sum(
        joints[f"{reach}_{s}"].length for s in FINGER_SEGMENTS[1:])
    return CharacterMeasurement(hand.side, frame, hand_length, joints)
