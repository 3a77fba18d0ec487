"""A character's grasp measured on its own skin and fitted to it (SPEC 12: the user sees the
deformed mesh, not the capsules the solver plans with); characters.py calls it once a grasp
is posed.

    rig, result, stretch = yield from fit_to_skin(hand, target, surface, rig, result, solve, pose,
                                                  kind="PRECISION", context=context)

The grasp is posed (`pose(rig, result)`: keys and the arm's stretch) and measured on the meshes
the armature deforms (solver/skin_contact.py). Where the skin stands off the object or sinks into
it beyond SPEC 3's limits (SPEC 4's for a wrap), `solve(rig)` plans or wraps again with the
capsules recalibrated where the skin sits, and whichever grasp the skin measures better is kept
and posed; what still misses becomes a note. Without a deformed mesh nothing changes.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np
from mathutils import Vector

from .blender.character import posed_skin
from .solver import progress
from .solver.character_hand import character_model as solver_model
from .solver.errors import PlanningError, WrapError
from .solver.kinematics import SEGMENTS
from .solver.precision.validate import segment_gaps
from .solver.skin_contact import NEAR, SkinSamples, measure_skin, recalibrated_radii, skin_samples
from .solver.tolerances import WRAP_CONTACT_TOL
from .solver.wrap import placed_capsules

# Re-plans with radii recalibrated on the skin, at most: each is one more plan.
SKIN_ROUNDS = 2


def contact_segments(result, kind):
    """The solver segments a precision grasp's best candidate, or a wrap, touches with."""
    return list(result.contacts) if kind == "WRAP" else [c.segment for c in result.best.contacts]


def _failures(found, kind):
    return found.wrap_failures() if kind == "WRAP" else found.failures()


def fit_to_skin(hand, target, surface, rig, result, solve, pose, kind, context):
    """A solve returning (rig, result, stretch): see the module's docstring. `kind` is
    "PRECISION" (`result` a valid PlanResult) or "WRAP" (a WrapResult); `surface` is the
    target's, world space."""
    stretch = pose(rig, result)
    found = measure(hand, rig, target, surface, contact_segments(result, kind), context)
    for _ in range(SKIN_ROUNDS if found is not None else 0):
        if not _failures(found, kind):
            break
        yield 0.95, "fitting the grasp to the skin"
        gaps = {} if kind == "WRAP" else {c.segment: c.gap for c in result.best.contacts}
        radii = recalibrated_radii(rig.radii, found, gaps)
        again = replace(rig, model=solver_model(rig.measurement, radii), radii=radii)
        try:
            new = yield from progress.scaled(solve(again), 0.95, 0.99)
        except (PlanningError, WrapError):
            break
        if kind != "WRAP" and not new.valid:
            break
        new_stretch = pose(again, new)
        measured = measure(hand, again, target, surface, contact_segments(new, kind), context)
        if measured.miss >= found.miss:
            stretch = pose(rig, result)
            break
        rig, result, found, stretch = again, new, measured, new_stretch
    if found is not None:
        if kind != "WRAP":
            result.best.metrics.update(skin_gap=found.worst_gap, skin_penetration=found.deepest)
        result.notes += [f"on the skin of {', '.join(found.meshes)}: {m}" for m in _failures(found, kind)]
    return rig, result, stretch


def measure(hand, rig, target, surface, contacts, context):
    """skin_contact.SkinMeasure of the posed hand against `target` (`contacts` its contact
    segments), or None when the armature deforms no mesh with the hand's vertex groups."""
    bones = {s: j.bone for s, j in rig.measurement.joints.items()} | {"palm": rig.found.hand}
    corners = np.array([target.matrix_world @ Vector(c) for c in target.bound_box])
    box = (corners.min(axis=0), corners.max(axis=0))
    meshes = posed_skin(hand, set(bones.values()), context, near=box, margin=NEAR)  # what skin_samples takes
    if not meshes:
        return None
    parts = [skin_samples(v, t, w, near=box) for _, v, t, w in meshes]
    names = set().union(*(p.weights for p in parts))
    samples = SkinSamples(np.vstack([p.points for p in parts]), {
        b: np.concatenate([p.weights.get(b, np.zeros(len(p.points))) for p in parts]) for b in names})
    found = measure_skin(samples, bones, contacts, surface.sdf, box)
    return replace(found, meshes=tuple(f"'{name}'" for name, *_ in meshes))


def touching_model(hand, rig, target, surface, angles, wrist, context):
    """The rig's model with the capsules of the segments whose skin touches the object now (within
    SPEC 4's contact tolerance, or in it) recalibrated to sit where that skin does: the proxies a
    physics check presses onto the object are then where the user's skin is. The rig's own
    model when the armature deforms no mesh."""
    found = measure(hand, rig, target, surface, [], context)
    if found is None:
        return rig.model
    touching = tuple(s for s, d in found.nearest.items() if d <= WRAP_CONTACT_TOL and s in rig.radii)
    gaps, _ = segment_gaps(surface, *placed_capsules(rig.model, np.asarray(angles, float), np.asarray(wrist, float)))
    fitted = recalibrated_radii(rig.radii, replace(found, contacts=touching),
                                {s: float(gaps[SEGMENTS.index(s)]) for s in touching})
    return solver_model(rig.measurement, fitted)
