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
the spring squeezes with its stiffness x 1 mm, a force the engine's settings do not change.
The other skins are fixed.

Balanced squeeze (pad_forces). A hand's squeeze is an internal force of its grasp: contact
forces inside the friction cones whose net force and torque on the object are zero (Nguyen
1988; Murray, Li and Sastry 1994, ch. 5), so it holds the object without pushing it anywhere.
Equal pad forces are not one when the pads are not symmetric: a thumb against four fingers
pushes four times as hard as each finger, and five equal pushes squeeze a thin cylinder out
of the hand before gravity acts. So each pad's normal force N_i is solved for (a linear
program over 8-edge friction cones): the mean N_i stays the nominal PAD_STIFFNESS x PRESS,
each within PAD_FORCES, and the pad's spring gets the stiffness N_i / PRESS, so the 1 mm
press stays. When no balanced set exists (one pad, or pads not in force closure, e.g. on two
adjacent faces of a box), every pad squeezes with the nominal force, as before.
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
# N, the range of one pad's normal force in a balanced squeeze. Fingertip forces of a
# precision grip holding objects of tens to hundreds of grams run from about 0.5 N (a light
# touch, the least that keeps a stable contact: Johansson and Westling 1984) to about 10 N (a
# firm, sustainable grip, a fraction of the 50-100 N of a maximal pinch); the thumb opposing
# four fingers carries about the fingers' sum (Zatsiorsky and Latash 2008), 7.5 N to their
# 1.9 N at the nominal 3 N mean, inside it.
PAD_FORCES = (0.5, 10.0)
CONE_EDGES = 8                  # edges of the linearised friction cone (its polygon inside Coulomb's circle)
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


def _tangents(normal):
    """Two unit vectors completing the unit `normal` to a right-handed frame."""
    helper = np.eye(3)[int(np.argmin(np.abs(normal)))]
    u = np.cross(normal, helper)
    u /= np.linalg.norm(u)
    return u, np.cross(normal, u)


def _squeeze_program(points, normals, centre, mu, nominal):
    """The balanced squeeze's linear program over x = [N (n), tangential forces (2n), margin d,
    deviations |N_i - nominal| (n)]: (A_ub, b_ub, A_eq, b_eq, bounds)."""
    n = len(points)
    size = 4 * n + 1
    d, e = 3 * n, 3 * n + 1 + np.arange(n)
    tangents = [_tangents(v) for v in normals]
    arms = points - centre
    scale = max(float(np.linalg.norm(arms, axis=1).max()), 1e-6)  # torque rows in newtons
    a_eq = np.zeros((7, size))
    for i in range(n):
        for k, vector in enumerate((normals[i], *tangents[i])):
            column = i if k == 0 else n + 2 * i + k - 1
            a_eq[:3, column] = vector
            a_eq[3:6, column] = np.cross(arms[i], vector) / scale
    a_eq[6, :n] = 1.0  # the mean normal force is the nominal one
    b_eq = np.concatenate([np.zeros(6), [n * nominal]])
    angles = 2 * np.pi * np.arange(CONE_EDGES) / CONE_EDGES
    inner = mu * np.cos(np.pi / CONE_EDGES)  # the polygon's sides; its corners are on mu's circle
    rows, b_ub = [], []
    for i in range(n):
        for angle in angles:  # c . t_i + d <= inner N_i: inside the cone by the margin d
            row = np.zeros(size)
            row[[n + 2 * i, n + 2 * i + 1]] = np.cos(angle), np.sin(angle)
            row[i], row[d] = -inner, 1.0
            rows.append(row)
            b_ub.append(0.0)
        for sign in (1.0, -1.0):  # sign (N_i - nominal) <= e_i
            row = np.zeros(size)
            row[i], row[e[i]] = sign, -1.0
            rows.append(row)
            b_ub.append(sign * nominal)
    bounds = [PAD_FORCES] * n + [(None, None)] * (2 * n) + [(0.0, None)] + [(0.0, None)] * n
    return np.array(rows), np.array(b_ub), a_eq, b_eq, bounds


def pad_forces(points, normals, centre, mu, nominal=PAD_STIFFNESS * PRESS):
    """(normal force per pad, tangential forces (n, 3) or None, balanced): the pads' balanced
    squeeze (see the module's docstring) from their contact points and inward unit normals
    (n, 3), the object's centre of mass and the friction mu.

    Of the balanced sets, the one with the largest friction margin: the largest d such that
    every pad's contact force is at least d newtons of tangential force inside its cone. The
    squeeze then spends the least friction where it is tightest, leaving it to hold against
    gravity, which is what the check asks; with no friction needed it is mu times the smallest
    N_i, so the margin also lifts the lightest pads towards the mean. Ties (pads away from
    the tightest) go to the set nearest equal forces (least sum of |N_i - nominal|). With one
    pad, or when no balanced set exists within PAD_FORCES (not force closure), every pad gets
    the nominal force and balanced is False."""
    from scipy.optimize import linprog

    points, normals = np.asarray(points, float).reshape(-1, 3), np.asarray(normals, float).reshape(-1, 3)
    n = len(points)
    equal = np.full(n, float(nominal))
    if n < 2:
        return equal, None, False
    a_ub, b_ub, a_eq, b_eq, bounds = _squeeze_program(points, normals, np.asarray(centre, float), mu, nominal)
    margin = np.zeros(4 * n + 1)
    margin[3 * n] = -1.0
    first = linprog(margin, a_ub, b_ub, a_eq, b_eq, bounds, method="highs")
    if first.status != 0:
        return equal, None, False
    bounds[3 * n] = (max(0.0, -first.fun * (1.0 - 1e-6) - 1e-9), None)
    deviation = np.zeros(4 * n + 1)
    deviation[3 * n + 1:] = 1.0
    second = linprog(deviation, a_ub, b_ub, a_eq, b_eq, bounds, method="highs")
    x = second.x if second.status == 0 else first.x
    tangential = np.array([x[n + 2 * i] * u + x[n + 2 * i + 1] * v
                           for i, (u, v) in enumerate(_tangents(m) for m in normals)])
    return x[:n].copy(), tangential, True
