"""Precision grasps with the wrist kept (SPEC 3 and 12, wrist KEEP): the animator has placed
the hand; only the digits move, to the best contacts reachable from that wrist.

    result = plan_kept(model, surface, "PINCH", wrist)   # wrist: 4x4, the hand frame H, in the surface's space

There is no search over wrist poses, so the planner's opposition library and screening do
not apply: a few seeded preshapes (the digits as they are, the planner's relaxed preshape,
and each of them with the grasping digits brought by the planner's IK onto the nearest
surface points, or the thumb across the object from the index) are minimised by the
planner's whole-pose penalty (precision.polish) over the joint angles alone, the wrist a
constant. Their results are validated by the planner's own validation at the given wrist
and ranked by its ranking, so a kept-wrist grasp is valid exactly when the planner would
call that pose valid. A hand that reaches nothing gets no valid candidate and a reason that
says how far the object is from its fingertips (the kept wrap's measure).
"""
from __future__ import annotations

import math
import time
from collections import Counter

import numpy as np

from .kinematics import segment_radius
from .model import DIGIT_WORDS, DOF_INDEX, DOF_NAMES, HandModel
from .precision.contacts import GRASPS, rigid_inverse
from .precision.plan import checked_options
from .precision.polish import FREE_DOFS, PRESHAPE, DeadZonePenalty, GraspPenalty
from .precision.rank import finish, rank, score
from .precision.refine import nearest_on_contact_segment, solve_finger, solve_thumb
from .precision.results import PlanOptions, PlanResult
from .precision.validate import evaluate
from .progress import run, scaled
from .grid_proxy import proxy_for
from .tolerances import GAP_TOL
from .wrap import SurfaceQuery
from .wrap_keep import fingertip_gap

# Beyond this many hand lengths from the wrist no digit can touch the object: the whole hand
# lies within about one hand length of it, so the minimisations are not even started.
OUT_OF_REACH = 1.5


class _KeptWrist:
    """A polish penalty over the joint angles alone (every DOF but the coupled DIPs): the
    wrist is a constant of the problem, so no translation or rotation variables remain and
    the box bounds are the joint limits."""

    def __init__(self, model, surface, grasp, friction, wrist):
        super().__init__(model, surface, grasp, friction)
        self.wrist = np.asarray(wrist, float)
        self.bounds = [tuple(model.limits[i]) for i in FREE_DOFS]
        self.lower, self.upper = np.array(self.bounds).T

    def encode(self, q):
        return np.clip(np.asarray(q, float)[FREE_DOFS], self.lower, self.upper)

    def decode(self, x):
        q = np.zeros((len(x), len(DOF_NAMES)))
        q[:, FREE_DOFS] = x
        return self.model.couple_dip(q), np.repeat(self.wrist[None], len(x), axis=0)


class KeptPenalty(_KeptWrist, GraspPenalty):
    """GraspPenalty (aimed at the middle of the tolerances) with the wrist held."""


class KeptDeadZonePenalty(_KeptWrist, DeadZonePenalty):
    """DeadZonePenalty (hinges outside the tolerances only) with the wrist held."""


def preshape_angles(model: HandModel):
    """The planner's relaxed precision preshape (precision.polish.PRESHAPE), within the limits."""
    q = np.zeros(len(DOF_NAMES))
    for name, degrees in PRESHAPE.items():
        q[DOF_INDEX[name]] = math.radians(degrees)
    return model.couple_dip(model.clamp(q))


def _reach_nearest(model, surface, grasp, q, wrist, inv, digits):
    """Each of `digits` solved by IK (in place on q (1, n_dof)) so that its contact pad lies
    on the surface point nearest its contact segment now."""
    for digit in digits:
        nearest, _, radius = nearest_on_contact_segment(model, grasp, q, wrist, surface, digit)
        point, normal = surface.closest(nearest)
        if digit == "thumb":
            solve_thumb(model, q, inv, point + radius * normal, normal, surface=surface, wrist=wrist)
        else:
            solve_finger(model, grasp, digit, q, inv, point + radius * normal, normal, surface=surface, wrist=wrist)


def seeds(model: HandModel, surface, grasp, wrist, current=None):
    """Starting poses (K, n_dof) for the kept-wrist minimisation: the digits as they are in
    `current` and the relaxed preshape, each also with the grasping digits reaching for their
    nearest surface points, and with the fingers doing so and the thumb across the object
    from the index (where the ray into the object along the index contact's normal leaves
    it: the two pads then oppose each other). A digit whose target is out of its reach keeps
    its pose."""
    digits = GRASPS[grasp]
    wrist1 = np.asarray(wrist, float)[None]
    inv = rigid_inverse(wrist1)
    bases = [preshape_angles(model)]
    if current is not None:
        bases.insert(0, model.couple_dip(model.clamp(np.asarray(current, float))))
    out = []
    for base in bases:
        nearest = base[None].copy()
        _reach_nearest(model, surface, grasp, nearest, wrist1, inv, digits)
        across = base[None].copy()
        _reach_nearest(model, surface, grasp, across, wrist1, inv, digits[1:])
        near_index, _, _ = nearest_on_contact_segment(model, grasp, across, wrist1, surface, digits[1])
        point, normal = surface.closest(near_index)
        exit_point = surface.exit_point(point, -normal)
        if np.isfinite(exit_point).all():
            _, exit_normal = surface.closest(exit_point)
            target = exit_point + segment_radius(model, "thumb_distal") * exit_normal
            solve_thumb(model, across, inv, target, exit_normal, surface=surface, wrist=wrist1)
        out += [base[None], nearest, across]
    return np.concatenate(out)


def plan_kept(model: HandModel, surface, options: PlanOptions | str, wrist, current=None) -> PlanResult:
    """`plan_kept_steps` run to its end."""
    return run(plan_kept_steps(model, surface, options, wrist, current))


def _minimised(problem, starts, maxiter=150):
    """Each start minimised, one per step; returns (q (K, n_dof), wrist (K, 4, 4))."""
    xs = []
    for q in starts:
        xs.append(problem.minimise(problem.encode(q), maxiter)[0])
        yield len(xs) / len(starts), "closing the digits"
    return problem.decode(np.array(xs))


def plan_kept_steps(model: HandModel, surface, options: PlanOptions | str, wrist, current=None):
    """Plan a precision grasp of `surface` by the hand `model` whose hand frame stays at `wrist`
    (4x4, the space of `surface`), the digits starting from their `current` angles where
    given; a solve of steps (solver/progress.py) returning a PlanResult whose candidates all
    have exactly this wrist."""
    t0 = time.perf_counter()
    o = checked_options(model, options, surface.extents)
    wrist = np.asarray(wrist, float)
    exact, search = surface, proxy_for(surface)
    query = SurfaceQuery(exact)
    yield 0.0, "checking where the hand is"
    if float(exact.sdf(wrist[:3, 3])) > OUT_OF_REACH * model.hand_length:
        start = preshape_angles(model) if current is None else model.clamp(np.asarray(current, float))
        return PlanResult(o.grasp, [], _out_of_reach(fingertip_gap(model, query, wrist, start)),
                          time.perf_counter() - t0)
    starts = seeds(model, search, o.grasp, wrist, current)

    def validated(q, wrists):
        return evaluate(model, exact, o.grasp, q, wrists, o.friction, search_surface=search, scored=o.keep)

    polished = yield from scaled(_minimised(KeptPenalty(model, search, o.grasp, o.friction, wrist), starts),
                                 0.05, 0.6)
    evaluated = validated(*polished)
    if not any(c.valid for c in evaluated):
        # As in the planner: the centred penalty stops short of tight fits; the dead zone
        # settles its poses on the nearest valid one.
        tight = KeptDeadZonePenalty(model, search, o.grasp, o.friction, wrist)
        evaluated += validated(*(yield from scaled(_minimised(tight, polished[0]), 0.6, 0.95)))
    yield 0.95, "ranking"
    score(evaluated, exact, o.friction, o.keep)
    ranked = rank(evaluated, o.ranking, o.keep)
    finish(ranked, exact, o.friction)
    reason = None
    if not ranked or not ranked[0].valid:
        reach = min(fingertip_gap(model, query, wrist, c.angles) for c in evaluated)
        short = _short_digits(evaluated)
        if reach > GAP_TOL:
            reason = _out_of_reach(reach)
        elif short:
            reason = (f"no valid grasp from where the hand is: {short}; move the hand so that "
                      f"{'it reaches' if short.count(' comes ') == 1 else 'they reach'} the object")
        else:
            counts = Counter(f.split(":")[0] for c in evaluated for f in c.failures)
            top = ", ".join(f"{k} ({v} of {len(evaluated)})" for k, v in counts.most_common(3))
            reason = f"no valid grasp from where the hand is; the constraints that failed most: {top}"
    return PlanResult(o.grasp, ranked, reason, time.perf_counter() - t0, len(evaluated))


def _short_digits(evaluated):
    """What says that a grasping digit cannot touch from this wrist: the digits that none of the
    minimised poses brings within the contact tolerance, with their nearest ("the middle finger
    comes no nearer than 2.8 mm"), or "" when each digit touches in some pose."""
    nearest = {}
    for cand in evaluated:
        for contact in cand.contacts:
            nearest[contact.digit] = min(nearest.get(contact.digit, np.inf), contact.gap)
    short = [(d, g) for d, g in nearest.items() if g > GAP_TOL]
    return " and ".join(f"the {DIGIT_WORDS[d]} comes no nearer than {g * 1000:.1f} mm" for d, g in short)


def _out_of_reach(gap):
    return (f"no digit reaches the object from where the hand is: it is {gap * 100:.1f} cm from the nearest "
            "fingertip; move the hand closer, its fingertips toward the object")
