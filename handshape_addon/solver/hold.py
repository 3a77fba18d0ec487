"""Does a grasp hold? The protocol of the physics check (SPEC 11) and what it measures; the
simulation itself runs in MuJoCo (solver/hold_mujoco.py).

The object is a free body of density 500 kg/m3 between the hand's skin capsules. The pads
first squeeze it for a quarter of a second without gravity, so it settles where their
springs balance (a planned grasp's contacts need not push through its centre of mass), and
measures start from there. Gravity then acts
along +x, -x, +y, -y, +z and -z of the world in turn, one second each from rest; a direction
holds when the object's centre of mass moves less than 2 cm and it turns less than 15 degrees
(DexGraspNet's directions, DexGraspBench's thresholds).

Squeeze. Two skins fixed 1 mm inside the object on either side would squeeze it with
whatever force the engine's contact stiffness and step make of that overlap, so a pinch at
friction 0.05 would hold or slip from one setting to the next. So a touching skin (a pad)
is a body of its own on a slide joint along its contact normal, with a spring whose rest
position is pressed 1 mm into the object: the object pushes the pad back to its surface and
the spring squeezes with PAD_STIFFNESS x 1 mm, a force the engine's settings do not change.
The other skins are fixed.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

DENSITY = 500.0                 # kg/m3 (SPEC 11)
GRAVITY = 9.81                  # m/s2
SECONDS = 1.0                   # each direction, from rest...
SETTLE = 0.25                   # ... after the pads have squeezed the object this long without gravity
MAX_SHIFT = 0.02                # metres: a direction holds below this displacement of the centre of mass...
MAX_TURN = 15.0                 # ... and this rotation, degrees
PRESS = 1e-3                    # metres, how far a pad is pressed into the surface
TOUCH = 1e-3                    # metres: a skin this close to the surface touches it (SPEC 3 and 4) and is a pad
# N/m: the order of the fingertip pulp's stiffness past 1 mm of compression, where its
# force-displacement curve has stiffened to a few newtons per millimetre (Serina, Mote and
# Rempel 1997; Pawluk and Howe 1999): a 1 mm press squeezes with 3 N.
PAD_STIFFNESS = 3000.0
PAD_MASS = 0.05                 # kg, the finger behind a pad (the spring's other end is fixed)
DIRECTIONS = ((1.0, 0.0, 0.0), (-1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, -1.0, 0.0), (0.0, 0.0, 1.0),
              (0.0, 0.0, -1.0))
DIRECTION_NAMES = ("+x", "-x", "+y", "-y", "+z", "-z")


@dataclass
class HoldResult:
    """Per direction of DIRECTIONS, (displacement m, rotation deg) of the object after its
    second (or when it had already failed, where the simulation stopped it)."""
    directions: list
    friction: float
    seconds: float = 0.0
    pads: int = 0                  # how many skins were pressed onto the object

    @property
    def held(self):
        """Per direction, whether it held."""
        return [shift < MAX_SHIFT and turn < MAX_TURN for shift, turn in self.directions]

    @property
    def held_count(self):
        return sum(self.held)

    @property
    def holds(self):
        return all(self.held)


def failed(shift, turn_deg):
    return shift >= MAX_SHIFT or turn_deg >= MAX_TURN


def pose_change(start, end):
    """(displacement, rotation in degrees) from one 4x4 rigid pose of the object to another."""
    start, end = np.asarray(start, float), np.asarray(end, float)
    shift = float(np.linalg.norm(end[:3, 3] - start[:3, 3]))
    relative = end[:3, :3] @ start[:3, :3].T
    cos = np.clip((np.trace(relative) - 1.0) / 2.0, -1.0, 1.0)
    return shift, float(np.degrees(np.arccos(cos)))


def pad_press(axis_points, nearest_points, radius):
    """Where a skin capsule touches: (gap, inward unit direction) from its axis samples
    (K, 3) and their nearest surface points (K, 3); the direction is from the axis to the
    surface at the closest sample, the way the skin must move to press into the object."""
    offsets = np.asarray(nearest_points, float) - np.asarray(axis_points, float)
    distances = np.linalg.norm(offsets, axis=1)
    k = int(np.argmin(distances))
    return float(distances[k] - radius), offsets[k] / max(distances[k], 1e-12)
