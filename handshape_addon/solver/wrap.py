"""Power (wrap) grasp, thesis 5.2 and 6.2: approach until the palm touches, then close the
joints one after another until each one's bones touch the object.

Unlike the thesis's Java 3D version, contact is decided on the skin capsules and every
stop is refined by bisection, so no phalanx sinks into the object: each stop leaves the
skin within WRAP_CONTACT_TOL of the surface and at most WRAP_PENETRATION_TOL inside it. The closing
works on any `Query` (bpy-free): a surface's signed distance here, Blender's BVH tree of
the evaluated target in the add-on.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .errors import WrapError
from .geometry_ops import axis_points, normalize, segment_distance
from .kinematics import SEGMENTS, capsules, digit_world_segments, segment_radius
from .model import DOF_INDEX, DOF_NAMES, FINGERS, HandModel
from .progress import run, scaled
from .tolerances import WRAP_CONTACT_TOL, WRAP_OVERLAP_TOL, WRAP_PENETRATION_TOL

SAMPLES = 7
AXIS_PROJECTIONS = 3  # steps from a sample toward the axis's closest point to the surface
STOP_BISECTIONS = 8   # 2 degrees / 256: hundredths of a millimetre at the fingertip
CONFIRM_STEP = math.radians(0.1)   # the first back-off of a stop the overlap test rejects
PASSING_SEARCH, GOLDEN = 10, (math.sqrt(5) - 1) / 2   # the closest approach of a sweep that meets nothing
# Closing order (SPEC 4): index, middle, ring, little, then the thumb; in each digit from
# the palm outward. The thumb first rolls in front of the palm (thumb_tr) so that its
# flexions close it against the object and not alongside the fingers.
FINGER_JOINTS = [f"{f}_{j}" for f in FINGERS for j in ("mcp", "pip", "dip")]
THUMB_JOINTS = ["thumb_tm", "thumb_mcp", "thumb_ip"]
JOINT_ORDER = FINGER_JOINTS + THUMB_JOINTS
THUMB_PRESHAPE = {"thumb_tr": 75.0, "thumb_tm": -10.0}
# Rolls of the thumb's base (degrees) tried in turn when its closing at the preshape's roll
# passes the object by: the first whose closing meets it is taken.
THUMB_ROLLS = (75.0, 60.0, 90.0, 45.0, 30.0, 100.0)
TURN_CHECKS = 8   # poses checked along a roll of the open thumb
PHALANGES = [f"{f}_{p}" for f in FINGERS for p in ("proximal", "middle", "distal")] + \
    ["thumb_proximal", "thumb_distal"]
PALM_CENTRE = np.array([0.45, 0.0, -0.02])   # between the metacarpal heads, in hand lengths (H frame)
START_BACKOFF = 0.6       # the hand starts this many hand lengths beyond the object's size
SHAPE_SAMPLES, SHAPE_SEED = 512, 7   # surface samples for the object's principal axes
_SEG = {s: i for i, s in enumerate(SEGMENTS)}
_DIGIT = np.array([s.split("_")[0] for s in SEGMENTS])


def moved_segments(dof):
    """The segments a joint's rotation moves: its own bone and every bone beyond it."""
    digit, joint = dof.split("_", 1)
    if digit == "thumb":
        chain = {"tr": ("metacarpal", "proximal", "distal"), "tm": ("metacarpal", "proximal", "distal"),
                 "mcp": ("proximal", "distal"), "ip": ("distal",)}
    else:
        chain = {"mcp": ("proximal", "middle", "distal"), "pip": ("middle", "distal"), "dip": ("distal",)}
    return [_SEG[f"{digit}_{p}"] for p in chain[joint]]


class SurfaceQuery:
    """Skin gaps of capsules against a solver surface: the sdf sampled along each axis, and
    near the surface the closest point of the axis found between the samples."""

    def __init__(self, surface):
        self.surface = surface

    def gaps(self, heads, tails, radii):
        heads, tails, radii = (np.asarray(a, float) for a in (heads, tails, radii))
        t = np.linspace(0, 1, SAMPLES)
        dist = self.surface.sdf(axis_points(heads, tails, t))
        # The distance changes along the axis by at most the distance moved, so between two
        # samples it can dip by up to half their spacing below them: at a rim, an edge or a
        # tooth's tip the bare samples would let the skin sink that far in.
        half_spacing = np.linalg.norm(tails - heads, axis=-1) / (2 * (SAMPLES - 1))
        near = (dist > 0) & (dist - radii[..., None] < half_spacing[..., None])
        if near.any():
            capsule, sample = np.nonzero(near)
            refined = self._axis_closest(heads[capsule], tails[capsule], t[sample], 1 / (SAMPLES - 1))
            np.minimum.at(dist, (capsule, sample), refined)
        return dist.min(axis=-1) - radii

    def _axis_closest(self, heads, tails, t, reach):
        """The sdf where each axis comes closest to the surface within `reach` (a fraction
        of the axis) of the fraction `t`: alternating projections between the axis and the
        surface (exact in one step at a corner, fast at an edge across the axis)."""
        axis = tails - heads
        lo, hi = np.clip(t - reach, 0, 1), np.clip(t + reach, 0, 1)
        length2 = np.maximum(np.einsum("ij,ij->i", axis, axis), 1e-18)
        for _ in range(AXIS_PROJECTIONS):
            closest, _ = self.surface.closest(heads + axis * t[:, None])
            t = np.clip(np.einsum("ij,ij->i", closest - heads, axis) / length2, lo, hi)
        return self.surface.sdf(heads + axis * t[:, None])


@dataclass
class WrapResult:
    angles: np.ndarray          # (n_dof,) final pose, radians
    wrist: np.ndarray           # (4, 4) world from H
    start_wrist: np.ndarray     # (4, 4) the pose the approach starts from
    stops: list                 # [(dof, radians, reason)] in closing order
    contacts: list              # segment names touching (gap <= WRAP_CONTACT_TOL)
    contact_ratio: float        # touching phalanges / the hand's (14 with five digits)
    max_penetration: float      # metres
    warnings: list = field(default_factory=list)
    start_angles: np.ndarray | None = None   # the pose the closing starts from; None: preshape()
    notes: list = field(default_factory=list)  # what the user should know of the wrap (a stretched arm)


def placed_capsules(model, q, wrist):
    heads, tails, radii = capsules(model, q)
    r, t = wrist[:3, :3], wrist[:3, 3]
    return heads @ r.T + t, tails @ r.T + t, radii


def wrist_facing(model, surface, direction=None, start_point=np.zeros(3), fingers=None):
    """A wrist pose whose palm faces the object: the palm normal (H's y) along `direction`
    (default toward the centre of mass from the palm side), the fingers across the long axis,
    pointing the way of `fingers` (a direction) when given.

    The hand starts clear of the object, at a distance of its size plus a hand length.
    """
    com = np.asarray(surface.centre_of_mass, float)
    pts, _ = surface.sample(SHAPE_SAMPLES, np.random.default_rng(SHAPE_SEED))
    centred = pts - pts.mean(axis=0)
    axes = np.linalg.eigh(centred.T @ centred)[1]          # columns: smallest to largest spread
    spans = np.ptp(centred @ axes, axis=0)
    elongated = spans[2] > 1.3 * spans[1]
    if direction is None:
        # A rod or bar: the palm across it, the fingers around it. Otherwise (a ball, a
        # ring): the palm along the widest spread, so a ring's tube is taken from outside.
        palm = axes[:, 0] if elongated else axes[:, 2]
        if palm @ (com - start_point) < 0:
            palm = -palm  # come from the side the hand is on
        spread = axes[:, 2] if elongated else axes[:, 1]
    else:
        palm = normalize(np.asarray(direction, float))
        spread = axes[:, 2] if abs(axes[:, 2] @ palm) < 0.9 else axes[:, 1]
    y = normalize(palm)
    z = normalize(spread - (spread @ y) * y)
    if model.side == "LEFT":
        z = -z
    x = np.cross(y, z)
    if fingers is not None and x @ np.asarray(fingers, float) < 0:
        # Of the two hands facing the object so, the one a character's arm takes without turning round.
        x, z = -x, -z
    # The palm's centre (between the metacarpal heads) goes onto the line through the
    # centre of mass along the approach.
    palm_centre = PALM_CENTRE * model.hand_length * np.array([1, 1, model.mirror])
    rot = np.column_stack([x, y, z])
    back = surface.torque_scale + START_BACKOFF * model.hand_length
    wrist = np.eye(4)
    wrist[:3, :3] = rot
    wrist[:3, 3] = com - rot @ palm_centre - y * back
    return wrist


def advance_until_contact(model, query, q, wrist, direction):
    """Translate along `direction` until the first skin touches; bisection on the distance."""
    def gap(d):
        w = wrist.copy()
        w[:3, 3] = w[:3, 3] + d * direction
        return query.gaps(*placed_capsules(model, q, w)).min()

    g = gap(0.0)
    if g < -WRAP_PENETRATION_TOL:
        raise WrapError("the hand starts inside the object: move it away or pick another approach")
    # Conservative advancement: a translation by the current gap cannot reach into the
    # object, however thin it is, so nothing is jumped over on the way.
    lo, limit = 0.0, 2.0
    while g > 1e-5:
        hi = lo + g
        if hi > limit:
            raise WrapError("the approach never meets the object: aim the palm at it (approach direction)")
        g_hi = gap(hi)
        if g_hi <= 0:  # the sampled skin distance was a little optimistic: bisect back to the touch
            for _ in range(40):
                mid = (lo + hi) / 2
                if gap(mid) > 0:
                    lo = mid
                else:
                    hi = mid
                if hi - lo < 1e-5:
                    break
            break
        lo, g = hi, g_hi
    w = wrist.copy()
    w[:3, 3] = w[:3, 3] + lo * direction
    return w


def _others_overlap(model, heads, tails, radii, moved):
    """Deepest skin overlap between the moved segments and the other digits' segments."""
    digit = _DIGIT[moved[0]]
    others = [i for i in range(len(SEGMENTS)) if _DIGIT[i] != digit and
              not (SEGMENTS[i].endswith("metacarpal") and digit != "thumb")]
    a = np.repeat(moved, len(others))
    b = np.tile(others, len(moved))
    metacarpal = np.array([s.endswith("metacarpal") for s in SEGMENTS])
    if digit != "thumb":
        # Fingers rise out of the palm: only their neighbours' phalanges and the thumb count.
        keep = ~metacarpal[b]
    else:
        keep = ~(metacarpal[a] & metacarpal[b])  # the palm is one piece of skin
    a, b = a[keep], b[keep]
    d = segment_distance(heads[a], tails[a], heads[b], tails[b])
    return float((radii[a] + radii[b] - d).max()) if len(a) else -np.inf


def preshape(model: HandModel):
    """The open hand the wrap starts from: joints at 0 but the thumb, abducted out of the palm's way."""
    q = np.zeros(len(DOF_NAMES))
    for dof, degrees in THUMB_PRESHAPE.items():
        q[DOF_INDEX[dof]] = math.radians(degrees)
    return model.clamp(q)


class JointSweep:
    """One joint of the closing, from the pose `q`: the bones it moves, their skins at a trial
    angle and what blocks them there. The other bones stay where they are."""

    def __init__(self, model, query, wrist, q, dof):
        self.model, self.query, self.wrist, self.q, self.dof = model, query, wrist, q, dof
        self.i = DOF_INDEX[dof]
        self.digit = dof.split("_")[0]
        self.moved = moved_segments(dof)
        self.names = [SEGMENTS[m] for m in self.moved]
        self.radii = np.array([segment_radius(model, s) for s in self.names])
        self.all_heads, self.all_tails, self.all_radii = placed_capsules(model, q, wrist)

    def capsules_at(self, angle):
        trial = self.q.copy()
        trial[self.i] = angle
        heads, tails = digit_world_segments(self.model, self.digit, trial, self.wrist, self.names)
        return heads, tails, self.radii

    def clearance(self, angle):
        """(gap to the object, deepest overlap with the other digits) of the moved bones."""
        heads, tails, radii = self.capsules_at(angle)
        h, tl = self.all_heads.copy(), self.all_tails.copy()
        h[self.moved], tl[self.moved] = heads, tails
        return self.query.gaps(heads, tails, radii).min(), _others_overlap(self.model, h, tl, self.all_radii,
                                                                              self.moved)

    def blocked(self, angle):
        gap, overlap = self.clearance(angle)
        return "object" if gap < 0 else ("digit" if overlap > WRAP_OVERLAP_TOL else None)

    def lever(self):
        """The farthest a moved point can be from this joint's axis: it bounds how far it moves."""
        heads, tails, radii = self.capsules_at(self.q[self.i])
        return float(np.max(np.linalg.norm(np.vstack([heads, tails]) - heads[0], axis=1)) + radii.max())


def close_joint(sweep: JointSweep, step):
    """Sweep one joint toward flexion until it touches or reaches its limit: (angle, reason).
    A sweep that reaches its limit having passed within the contact tolerance of the object
    stops where it came nearest instead."""
    angle = sweep.q[sweep.i]
    if sweep.blocked(angle):
        return float(angle), "touching at the start"
    hi_limit = sweep.model.limits[sweep.i, 1]
    lever = sweep.lever()
    swept = []
    while angle < hi_limit:
        gap, overlap = sweep.clearance(angle)
        swept.append((angle, gap))
        free = min(gap, WRAP_OVERLAP_TOL - overlap)
        nxt = min(angle + max(step, free / lever), hi_limit)
        hit = sweep.blocked(nxt)
        if hit:
            lo, hi = angle, nxt
            for _ in range(STOP_BISECTIONS):
                mid = (lo + hi) / 2
                if sweep.blocked(mid):
                    hi = mid
                else:
                    lo = mid
            return float(_confirmed(sweep.query, sweep.capsules_at, lo, sweep.q[sweep.i])), hit
        angle = nxt
    swept.append((angle, sweep.clearance(angle)[0]))
    passing = _touch_in_passing(sweep, swept, lever)
    return (passing, "object") if passing is not None else (float(angle), "limit")


def _touch_in_passing(sweep, swept, lever):
    """Where a sweep that met nothing on the way to its limit came nearest the object, if its
    skin passed within WRAP_CONTACT_TOL of it there (the bones touch it in passing, and
    sweeping on would take them away again); else None. `swept`: [(angle, gap)] on the way."""
    angles, gaps = np.array(swept).T
    k = int(np.argmin(gaps))
    # Between two swept angles no bone moves farther than the lever times the angle.
    if gaps[k] - lever * np.diff(angles).max(initial=0.0) / 2 > WRAP_CONTACT_TOL:
        return None

    def gap(angle):
        return float(sweep.query.gaps(*sweep.capsules_at(angle)).min())
    # Golden-section search for the closest approach between the neighbours of the nearest.
    lo, hi = angles[max(k - 1, 0)], angles[min(k + 1, len(angles) - 1)]
    a, b = hi - GOLDEN * (hi - lo), lo + GOLDEN * (hi - lo)
    ga, gb = gap(a), gap(b)
    best = min((gaps[k], angles[k]), (ga, a), (gb, b))
    for _ in range(PASSING_SEARCH):
        if ga < gb:
            hi, b, gb = b, a, ga
            a = hi - GOLDEN * (hi - lo)
            ga = gap(a)
        else:
            lo, a, ga = a, b, gb
            b = lo + GOLDEN * (hi - lo)
            gb = gap(b)
        best = min(best, (ga, a), (gb, b))
    nearest, angle = best
    if not 0.0 <= nearest <= WRAP_CONTACT_TOL or sweep.blocked(angle):
        return None
    return float(angle)


def close_steps(model: HandModel, query, wrist, step=math.radians(2.0), start=None):
    """Close every joint in JOINT_ORDER from the open pose, a joint per step; returns (angles, stops).

    Each joint sweeps toward flexion in steps of at least `step`, longer where the skin is
    far from the object: no point of the moving bones travels farther than the gap it had
    (conservative advancement), so a longer step cannot pass through anything. The first
    blocked step is bisected back to the contact. `start`: the pose to close from (the open
    preshape by default).
    """
    q = preshape(model) if start is None else np.array(start, dtype=float)
    stops = []
    for n, dof in enumerate(FINGER_JOINTS):
        yield n / len(JOINT_ORDER), f"closing {dof.replace('_', ' ')}"
        angle, reason = close_joint(JointSweep(model, query, wrist, q, dof), step)
        q[DOF_INDEX[dof]] = angle
        stops.append((dof, angle, reason))
    yield len(FINGER_JOINTS) / len(JOINT_ORDER), "closing the thumb"
    q, thumb_stops = close_thumb(model, query, wrist, q, step)
    return q, stops + thumb_stops


def close_thumb(model, query, wrist, q, step):
    """The thumb's joints closed in turn from the open thumb, at the preshape's roll or, when
    that closing touches nothing, at the first roll of THUMB_ROLLS (the open thumb turned to
    it clear of everything) whose closing meets the object: (angles, stops), a stop for the
    roll when it changed."""
    tr = DOF_INDEX["thumb_tr"]
    lo, hi = model.limits[tr]
    first = None
    for roll in THUMB_ROLLS:
        trial = q.copy()
        trial[tr] = float(np.clip(math.radians(roll), lo, hi))
        if first is not None and not _roll_clear(model, query, wrist, q, trial[tr]):
            continue
        stops = [] if first is None else [("thumb_tr", float(trial[tr]), "turned to meet the object")]
        for dof in THUMB_JOINTS:
            angle, reason = close_joint(JointSweep(model, query, wrist, trial, dof), step)
            trial[DOF_INDEX[dof]] = angle
            stops.append((dof, angle, reason))
        if any(reason == "object" for _, _, reason in stops):
            return trial, stops
        first = first or (trial, stops)
    return first


def _roll_clear(model, query, wrist, q, target):
    """Whether the open thumb rolls from its pose in q to `target` touching nothing."""
    sweep = JointSweep(model, query, wrist, q, "thumb_tr")
    return not any(sweep.blocked(a) for a in np.linspace(q[sweep.i], target, TURN_CHECKS)[1:])


def _confirmed(query, capsules_at, angle, start):
    """Back off a stop until the query's own overlap test (if it has one) agrees it is clear:
    in doubling steps from the stop, then by bisection to the clear angle nearest it."""
    overlapping = getattr(query, "overlapping", None)
    if overlapping is None or not overlapping(*capsules_at(angle)):
        return angle
    hi, back = angle, CONFIRM_STEP
    lo = max(start, angle - back)
    while lo > start and overlapping(*capsules_at(lo)):
        hi, back = lo, 2 * back
        lo = max(start, angle - back)
    for _ in range(STOP_BISECTIONS):
        mid = (lo + hi) / 2
        if overlapping(*capsules_at(mid)):
            hi = mid
        else:
            lo = mid
    return lo


def wrap(model: HandModel, surface, query=None, direction=None, step_degrees=2.0, start_point=np.zeros(3),
         fingers=None) -> WrapResult:
    """Approach along the palm normal (or `direction`) until the skin touches, then close
    (`start_point` and `fingers`: see wrist_facing)."""
    return run(wrap_steps(model, surface, query, direction, step_degrees, start_point, fingers))


def size_limits(model: HandModel):
    """(smallest, largest) object width in metres a wrap takes.

    Largest (thesis 6.1): the hand (palm, thumb and index: 1.4 HL) must reach around half the
    girth, so the narrowest extent is at most 2 * 1.4 HL / pi. Smallest: the fingers close
    around the object against the palm, so its widest extent must be at least a fingertip's
    breadth (the middle distal skin's diameter); anything smaller falls between the fingers.
    """
    return 2 * segment_radius(model, "middle_distal"), 2 * 1.4 * model.hand_length / math.pi


def check_size(model: HandModel, extents):
    """Refuse an object too large or too small to wrap (its principal `extents`, largest first)."""
    smallest, widest = size_limits(model)
    if extents[-1] > widest:
        raise WrapError(f"object too large to wrap: it is {extents[-1] * 100:.1f} cm across at its narrowest, "
                        f"this hand reaches around at most {widest * 100:.1f} cm: use a smaller object or a "
                        "larger hand")
    if extents[0] < smallest:
        raise WrapError(f"object too small to wrap: it is at most {extents[0] * 100:.1f} cm across, the fingers "
                        f"close around at least {smallest * 100:.1f} cm (a fingertip's breadth): use a larger "
                        "object or a smaller hand")


def wrap_steps(model: HandModel, surface, query=None, direction=None, step_degrees=2.0, start_point=np.zeros(3),
               fingers=None):
    """`wrap` as a solve that yields (fraction, stage) between its pieces (solver/progress.py)."""
    query = query or SurfaceQuery(surface)
    grasped = getattr(surface, "grasped", None)
    warnings = [grasped.note] if grasped is not None and grasped.solid is not None else []
    check_size(model, surface.extents)
    yield 0.0, "facing the object"
    start = wrist_facing(model, surface, direction, start_point, fingers)
    palm = start[:3, 1].copy()
    q0 = preshape(model)
    yield 0.05, "approaching"
    wrist = advance_until_contact(model, query, q0, start, palm)
    angles, stops = yield from scaled(close_steps(model, query, wrist, math.radians(step_degrees)), 0.15, 1.0)
    return wrap_result(model, query, angles, wrist, start, stops, warnings)


def wrap_result(model, query, angles, wrist, start, stops, warnings):
    """The WrapResult of a closed pose: its contacts and deepest penetration measured."""
    heads, tails, radii = placed_capsules(model, angles, wrist)
    gaps = query.gaps(heads, tails, radii)
    touching = [s for s, g in zip(SEGMENTS, gaps) if g <= WRAP_CONTACT_TOL]
    phalanges = [s for s in PHALANGES if s.split("_")[0] not in model.absent]
    ratio = sum(s in touching for s in phalanges) / len(phalanges)
    return WrapResult(angles, wrist, start, stops, touching, ratio, float(max(0.0, -gaps.min())), warnings)
