"""Solver results <-> the hand's PropertyGroups (`Object.handshape`, saved with the file).

A PlanResult's candidates are copied field by field from the tables below; a stored
candidate is read back as the arrays the solver takes.
"""
from __future__ import annotations

import numpy as np
from mathutils import Vector

from ..solver import rig_layout
from . import pose

# HandshapeCandidate property <- GraspCandidate.metrics key, stored as they are.
METRICS = {"u": "u", "epsilon": "epsilon", "max_gap": "max_gap", "max_penetration": "max_penetration",
           "digit_overlap": "digit_overlap", "thumb_opposition": "thumb_opposition_deg",
           "finger_opposition": "finger_opposition_deg", "thesis_error": "thesis_opposition_error_mm"}
# HandshapeCandidate vector property <- GraspCandidate attribute.
VECTORS = ("angles", "open_angles", "approach")


def _vec(v):
    return Vector([float(x) for x in v])


def _antipodal(value):
    return "n/a" if value is None else ("yes" if value else "no")


def _store_candidate(item, cand, grasp):
    item.grasp = grasp
    item.valid = cand.valid
    item.failures = "; ".join(cand.failures)
    for name in VECTORS:
        setattr(item, name, [float(a) for a in getattr(cand, name)])
    item.wrist = [float(v) for v in cand.wrist.ravel()]
    item.standoff = cand.standoff
    m = cand.metrics
    for name, key in METRICS.items():
        setattr(item, name, m[key])
    item.epsilon_hard = m.get("epsilon_hard", float("nan"))  # only the scored candidates have one
    # Only a character's posed candidate is measured on its skin (characters.py).
    item.skin_gap, item.skin_penetration = m.get("skin_gap", float("nan")), m.get("skin_penetration", float("nan"))
    item.force_closure = bool(m["force_closure"])
    item.antipodal = _antipodal(m["antipodal"])
    if "hold" in m:  # simulated by the HOLD ranking
        _store_hold(item.hold, m["hold"])


def _store_contacts(item, contacts, bone_name, hand_matrix, target_inverse):
    rot, trot = hand_matrix.to_3x3(), target_inverse.to_3x3()
    for c in contacts:
        ci = item.contacts.add()
        ci.digit, ci.segment, ci.gap = c.digit, bone_name(c.segment), c.gap
        world = hand_matrix @ _vec(c.point)
        normal = (rot @ _vec(c.normal)).normalized()
        ci.point, ci.normal = world, normal
        ci.point_local, ci.normal_local = target_inverse @ world, (trot @ normal).normalized()


def store_plan(hand, target, result, to_world=None, bone_name=None):
    """Keep the ranked candidates of a PlanResult on the hand (points world and object space).

    `to_world` (a Matrix) maps the plan's space to world, by default the hand's armature
    space; `bone_name(segment)` names a contact's bone, by default the Handshape hand's."""
    hs = hand.handshape
    hs.candidates.clear()
    mw, tw_inv = hand.matrix_world if to_world is None else to_world, target.matrix_world.inverted()
    for cand in result.candidates:
        item = hs.candidates.add()
        _store_candidate(item, cand, result.grasp)
        _store_contacts(item, cand.contacts, bone_name or (lambda s: rig_layout.bone_name(s, hs.side)), mw, tw_inv)
    hs.active_candidate = 0
    hs.result_target = target.name
    hs.result_seconds = result.seconds
    hs.result_message = result.reason or ""


def pose_as(hand, item):
    """Pose the hand as a stored candidate."""
    pose.set_radians(hand, item.angles)
    pose.set_wrist(hand, [item.wrist[4 * r:4 * r + 4] for r in range(4)])


def reach_inputs(item):
    """A stored candidate as solver.animation.reach_keys takes it: (angles, open angles, wrist,
    approach, stand-off)."""
    return (np.array(item.angles), np.array(item.open_angles), np.array(item.wrist).reshape(4, 4),
            np.array(item.approach), item.standoff)


def store_wrap(hand, target, result):
    """Keep a WrapResult's summary on the hand."""
    hs = hand.handshape
    hs.wrap_target = target.name
    hs.wrap_contacts = ", ".join(rig_layout.bone_name(s, hs.side) for s in result.contacts)
    hs.wrap_ratio = result.contact_ratio
    hs.wrap_penetration = result.max_penetration
    hs.wrap_message = "; ".join(result.warnings)
    hs.wrap_hold.tested = False  # a new wrap has not been tested yet


def _store_hold(item, result):
    item.tested, item.holds, item.held, item.friction = True, result.holds, result.held_count, result.friction
    item.shift = [float(d[0]) for d in result.directions]
    item.turn = [float(d[1]) for d in result.directions]


def _posed_as(item, angles, wrist, tolerance=1e-4):
    """Whether joint angles (radians) and a wrist (4x4, metres) are those of a stored candidate."""
    return bool(np.abs(np.asarray(angles) - np.array(item.angles)).max() < tolerance
                and np.abs(np.asarray(wrist).ravel() - np.array(item.wrist)).max() < tolerance)


def store_hold(hand, target, result, angles, wrist):
    """Keep a Test Grip result with the active candidate if the hand, posed at `angles` and
    `wrist` (as its candidates are stored), is posed as it and it grasps `target`, else with
    the wrap of `target`; returns where ("candidate", "wrap") or None."""
    hs = hand.handshape
    if len(hs.candidates) and hs.result_target == target.name:
        cand = hs.candidates[min(hs.active_candidate, len(hs.candidates) - 1)]
        if _posed_as(cand, angles, wrist):
            _store_hold(cand.hold, result)
            return "candidate"
    if hs.wrap_target == target.name:
        _store_hold(hs.wrap_hold, result)
        return "wrap"
    return None
