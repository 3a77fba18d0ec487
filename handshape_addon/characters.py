"""The facade's part for a character's own rig (SPEC 12); `api` exports it.

    hand = hs.use_character("rig", "RIGHT")   # the armature becomes the scene's hand
    hand.report   # "Rigify generated rig, right hand: 5 digits, 15 phalanges, 4 metacarpals, ..."
    hs.wrap(rig, target)   # the digits close from where the animator put the hand (wrist KEEP)
    hs.wrap(rig, target, wrist="MOVE")   # the palm approaches it first, the hand on its IK control
    hs.calculate(rig, target, grasp="PINCH")   # the best pinch reachable from there, keyed
    hs.animate(rig, 1, 40)                     # the digits close onto it over frames 1-40
    hs.test_grip(rig, target)                  # does it hold? (the capsules of its hand model)

Only a recognised hand changes the scene: the armature is marked as a character hand of
that side and becomes `Scene.handshape.hand`; every refusal leaves everything as it was.
A wrap or a precision plan (solver.precision_keep) runs in world space with the solver's
kinematics on the character's joints (`solver.character_hand`) and keys only the rotation
channels of the bones the animator turns (Rigify's FK controls), in their own rotation modes;
Animate keys the digits' closing (solver.animation.closing_keys) on the same channels.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import bpy
import numpy as np
from mathutils import Matrix

from . import grip, skin_fit
from .blender import keys, results, transaction
from .blender import target as targets
from .blender.bvh import BVHOverlapQuery
from .blender.character import posed_world, rest_bones, rest_skin, rest_world, rotation_channel, turn_bones
from .character_wrist import check_movable, follow_wrist, frame_offset, key_wrist_path, reach_order, stretch_note
from .errors import HandshapeError, kind_phrase, linked_message, object_mode_message
from .solver import SIDES, animation, precision, progress
from .solver import wrap as wrap_solver
from .solver.character import CharacterError, CharacterHand, recognise
from .solver.character_hand import bone_rotations, character_model as solver_model, current_angles, posed_wrist
from .solver.character_model import CharacterMeasurement, measure
from .solver.character_names import CONVENTIONS
from .solver.character_skin import skin_radii
from .solver.errors import PlanningError, WrapError
from .solver.model import FINGERS, HandModel
from .solver.precision_keep import plan_kept_steps
from .solver.wrap_keep import wrap_kept_steps

LABELS = {c.key: c.label for c in CONVENTIONS}
MOVE_CHOICE = 2  # a moved wrist's candidates planned, per one kept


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


def _measured(context, armature_name, side, what):
    """(CharacterHand, CharacterMeasurement, {segment: radius}, {segment: "mesh" or "lengths"})."""
    obj, found = _recognised(context, armature_name, side, what)
    try:
        measurement = measure(found)
    except CharacterError as exc:
        raise HandshapeError(f"Armature '{obj.name}': {exc}") from None
    points, weights = rest_skin(obj, {j.bone for j in measurement.joints.values()}, context.scene)
    return (found, measurement, *skin_radii(measurement, points, weights))


def character_model(armature_name="", side="RIGHT", context=None):
    """(CharacterMeasurement, {segment: skin radius}, {segment: "mesh" or "lengths"}) of the
    `side` hand of a character's armature, its radii fitted to the meshes it deforms. Reads
    only: the scene is not changed."""
    context = context if context is not None else bpy.context
    return _measured(context, armature_name, side, "Measuring a character's hand")[1:]


def is_character(hand):
    return hand is not None and hand.type == "ARMATURE" and bool(hand.handshape.character)


# The bones a digit's closing turns, parents first: level i holds each digit's i-th moving
# segment (a finger's metacarpal is part of the palm: the solver never turns it).
LEVELS = (("thumb_metacarpal",) + tuple(f"{f}_proximal" for f in FINGERS),
          ("thumb_proximal",) + tuple(f"{f}_middle" for f in FINGERS),
          ("thumb_distal",) + tuple(f"{f}_distal" for f in FINGERS))


def hand_levels(found: CharacterHand):
    """LEVELS of the segments a hand has (a four-finger hand has no little finger's)."""
    return tuple(tuple(s for s in level if s in found.measured) for level in LEVELS)


@dataclass(frozen=True)
class CharacterRig:
    """A character's hand ready to plan with: what was found, measured, and the solver's model."""
    found: CharacterHand
    measurement: CharacterMeasurement
    model: HandModel
    radii: dict

    def wrist(self, armature):
        """The hand frame H where the hand bone is posed now (4x4 world)."""
        return posed_wrist(self.measurement, rest_world(armature, self.found.hand),
                           posed_world(armature, self.found.hand))

    def current_angles(self, armature, wrist):
        """The solver angles nearest the digits' pose now, read on the controls `key_schedule`
        turns: the exact inverse of their keys (a deforming bone may twist on its own, as
        Rigify's stretched DEF bones do, and say less about the pose than its control)."""
        bones = {s: self.found.controls[s] for level in hand_levels(self.found) for s in level}
        rest = {s: rest_world(armature, b) for s, b in bones.items()}
        return current_angles(self.model, self.measurement, wrist, rest,
                              {s: posed_world(armature, b) for s, b in bones.items()})


def character_rig(hand, context=None, what="Wrap") -> CharacterRig:
    """The character hand `hand` (set up by use_character) measured and modelled for `what`."""
    context = context if context is not None else bpy.context
    found, measurement, radii, _ = _measured(context, hand.name, hand.handshape.side, what)
    unposed = [found.measured[s] for level in hand_levels(found) for s in level if not found.controls.get(s)]
    if unposed:
        verb = "has" if len(unposed) == 1 else "have"
        raise HandshapeError(f"Armature '{hand.name}': {', '.join(unposed[:3])} {verb} no control bone to key: the "
                             "rig cannot be posed finger by finger")
    try:
        return CharacterRig(found, measurement, solver_model(measurement, radii), radii)
    except CharacterError as exc:
        raise HandshapeError(f"Armature '{hand.name}': {exc}") from None


def key_schedule(hand, rig: CharacterRig, schedule, frame_start, frame_end):
    """Key the controls of the digits along a solver schedule (animation.Key: frame, angles, wrist
    in world), replacing their own rotation keys in the frame range and nothing else."""
    levels = hand_levels(rig.found)
    controls = {s: rig.found.controls[s] for level in levels for s in level}
    props = {c: rotation_channel(hand.pose.bones[c]) for c in controls.values()}
    channels = [(f'pose.bones["{c}"].{prop}', i) for c, (prop, n) in props.items() for i in range(n)]
    keys.clear_range(hand, channels, frame_start, frame_end)
    # Editing the F-curves tags the animation: the next update puts the animated values back
    # on the bones, so it must come now, not after the first level is turned (else a control
    # keyed elsewhere would lose its turn before it is keyed).
    bpy.context.view_layer.update()
    rest = {s: rig.found.rest[c].matrix for s, c in controls.items()}
    previous = None
    for key in schedule:
        turns = bone_rotations(rig.model, rig.measurement, key.angles, key.wrist, rest)
        previous = turn_bones(hand, [{controls[s]: turns[s] for s in level} for level in levels], previous)
        for c, (prop, _) in props.items():
            keys.insert(hand, hand.pose.bones[c], prop, key.frame)
    # Linear keys, as on Handshape's own hand: each joint sweeps only what the closing checked.
    keys.set_interpolation(hand, channels, frame_start, frame_end, "LINEAR")


def _store_wrap(hand, target, result, rig):
    hs = hand.handshape
    hs.wrap_target = target.name
    hs.wrap_contacts = ", ".join(rig.found.measured[s] for s in result.contacts if s in rig.found.measured)
    hs.wrap_ratio, hs.wrap_penetration = result.contact_ratio, result.max_penetration
    hs.wrap_message = "; ".join(result.warnings)
    hs.wrap_hold.tested = False


def wrap_steps(hand, target, wrist, direction, step_degrees, frame_start, frame_end, context):
    """api.wrap_steps for a character's hand, in world space. KEEP (the default) closes the digits
    from where the animator put the hand; MOVE is Handshape's hand's wrap (the palm approaches
    along its normal, or `direction`, from the side the hand is on, then the digits close from
    the open hand), the hand keyed along the approach through the rig's IK hand control. Where the
    hand deforms a mesh, the wrap is measured on that skin and fitted to it (skin_fit.py)."""
    rig, start, current = _posed_rig(hand, target, context, "Wrap")
    if wrist == "MOVE":
        check_movable(hand, rig.found, "Wrap")
    yield 0.0, "reading the target"

    def solve(model):
        query = BVHOverlapQuery(surface, verts, tris, model)
        # A moved hand faces the object from where it is, its fingers the way they point now.
        return wrap_solver.wrap_steps(model, surface, query, direction, step_degrees, start[:3, 3], start[:3, 0]) \
            if wrist == "MOVE" else wrap_kept_steps(model, surface, query, start, step_degrees, current)
    try:
        surface, (verts, tris) = yield from progress.scaled(targets.surface_steps(
            hand, target, with_mesh=True, check_size=lambda extents: wrap_solver.check_size(rig.model, extents),
            space=np.eye(4)), 0.0, 0.3)
        yield 0.3, "building the contact test"
        result = yield from progress.scaled(solve(rig.model), 0.35, 0.95)
    except WrapError as exc:
        raise HandshapeError(f"Cannot wrap '{target.name}' with '{hand.name}': {exc}") from None
    with transaction.hand_write(hand, "Wrap", context):
        rig, result, stretch = yield from skin_fit.fit_to_skin(
            hand, target, surface, rig, result, lambda r: solve(r.model),
            lambda r, w: _key_wrap(hand, target, r, w, wrist, (frame_start, frame_end), context), "WRAP", context)
    note = stretch_note(stretch)
    result.notes += [note] if note else []
    return result


def _key_wrap(hand, target, rig, result, wrist, frames, context):
    """Key a wrap's approach (MOVE) and closing, and store it; returns the arm's stretch."""
    schedule = animation.wrap_keys(rig.model, result, *frames)
    stretch = key_wrist_path(hand, rig, schedule, *frames, context) if wrist == "MOVE" else 0.0
    # The digits are keyed relative to the hand as it is placed (the approach only translates it).
    now = rig.wrist(hand)
    key_schedule(hand, rig, [replace(k, wrist=now) for k in schedule], *frames)
    _store_wrap(hand, target, result, rig)
    context.scene.frame_set(frames[1])
    return stretch


def _checked_rig(hand, target, context, what):
    """The CharacterRig of a character's hand for `what` (an operation's name) on `target`;
    refuses a target or an armature it cannot take."""
    targets.check_target(target)
    if not targets.hand_scale_ok(hand)[0]:
        raise HandshapeError(f"Armature '{hand.name}' is scaled non-uniformly: give it the same scale on X, Y and Z")
    rig = character_rig(hand, context, what)
    context.view_layer.update()
    return rig


def _posed_rig(hand, target, context, what):
    """(rig, wrist, digit angles) of a character's hand as the animator posed it, for `what` on
    `target` (see _checked_rig)."""
    rig = _checked_rig(hand, target, context, what)
    start = rig.wrist(hand)
    return rig, start, rig.current_angles(hand, start)


def _character_plan(hand, target, options, wrist, context):
    """A solve returning (CharacterRig, PlanResult, replan): the precision plan of a character's
    hand in world space: KEEP (the default) moves only its digits from where they are, MOVE
    places the hand too (through its IK hand control, see character_wrist.py). `replan(rig)` is
    the same plan's solve with another model of the same hand (skin_contact's radii)."""
    rig, start, current = _posed_rig(hand, target, context, "Calculate")
    if wrist == "MOVE":
        check_movable(hand, rig.found, "Calculate")
    yield 0.0, "reading the target"
    try:
        surface = yield from progress.scaled(targets.surface_steps(
            hand, target, check_size=lambda extents: precision.check_size(rig.model, options.grasp, extents),
            space=np.eye(4)), 0.0, 0.3)

        def replan(rig):
            return _solve(hand, target, rig, surface, options, wrist, start, current, context)
        result = yield from progress.scaled(replan(rig), 0.3, 1.0)
    except PlanningError as exc:
        raise HandshapeError(f"Cannot grasp '{target.name}' with '{hand.name}': {exc}") from None
    return rig, result, replan, surface


def _solve(hand, target, rig, surface, options, wrist, start, current, context):
    """The plan of `_character_plan` on `rig`'s model, ranked; a solve of steps."""
    if wrist == "MOVE":
        # More candidates than kept: the arm may not reach the best ones (reach_order).
        def solve(o):
            return precision.plan_steps(rig.model, surface, replace(o, keep=MOVE_CHOICE * o.keep))
    else:
        def solve(o):
            return plan_kept_steps(rig.model, surface, o, start, current)
    result = yield from progress.scaled(grip.ranked_steps(hand, target, rig.model, options, solve, space=np.eye(4)),
                                        0.0, 0.95 if wrist == "MOVE" else 1.0)
    if wrist == "MOVE":
        yield 0.95, "reaching with the arm"
        with transaction.hand_write(hand, "Calculate", context):  # the trials move the IK control and put it back
            result.candidates = reach_order(hand, rig, result.candidates, context)[:options.keep]
    return result


def plan_steps(hand, target, options, wrist, context):
    """api.plan_steps for a character's hand; poses and points are in world space."""
    _, result, _, _ = yield from _character_plan(hand, target, options, wrist, context)
    return result


def _pose_candidate(hand, rig, angles, wrist, context):
    """Pose the character as a candidate (solver `angles`, the hand frame at `wrist`, 4x4 world),
    keyed at the current frame as the wrap keys it: the rotation channels of the digits' controls,
    and the IK hand control where the candidate's wrist is not where the hand is and the rig has
    one (character_wrist.py). Without a key the pose would not survive the next frame change of an
    animated character. Returns the arm's stretch (0 when the wrist stays)."""
    frame = context.scene.frame_current
    stretch = follow_wrist(hand, rig, wrist, context)
    key_schedule(hand, rig, [animation.Key(frame, np.asarray(angles, float), rig.wrist(hand))], frame, frame)
    return stretch


def calculate_steps(hand, target, options, wrist, context):
    """api.calculate_steps for a character's hand: the candidates stored on it (contacts named
    by its deforming bones), the best posed and keyed; nothing changes when none is valid.
    Where the hand deforms a mesh, the posed grasp is measured on that skin and fitted to it (skin_fit.py)."""
    rig, result, replan, surface = yield from _character_plan(hand, target, options, wrist, context)
    if not result.valid:
        return result  # the previous grasp stays stored and posed
    with transaction.hand_write(hand, "Calculate", context):
        rig, result, stretch = yield from skin_fit.fit_to_skin(
            hand, target, surface, rig, result, replan,
            lambda r, p: _pose_candidate(hand, r, p.best.angles, p.best.wrist, context), "PRECISION", context)
        results.store_plan(hand, target, result, to_world=Matrix.Identity(4),
                           bone_name=lambda segment: rig.found.measured[segment])
    note = stretch_note(stretch)
    result.notes += [note] if note else []
    return result


def show_candidate(hand, candidate, context):
    """Pose a character's hand as a stored candidate (api.apply_candidate), keyed at the current frame."""
    rig = character_rig(hand, context, "Show Candidate")
    context.view_layer.update()
    with transaction.hand_write(hand, "Show Candidate", context):
        _pose_candidate(hand, rig, candidate.angles, np.array(candidate.wrist).reshape(4, 4), context)
        target = bpy.data.objects.get(hand.handshape.result_target)
        if target is not None and target.type == "MESH":
            segment_of = {bone: s for s, bone in rig.found.measured.items()}
            found = skin_fit.measure(hand, rig, target, targets.surface_for(hand, target, space=np.eye(4)),
                                     [segment_of[c.segment] for c in candidate.contacts if c.segment in segment_of],
                                     context)
            if found is not None:
                candidate.skin_gap, candidate.skin_penetration = found.worst_gap, found.deepest


# A hand bone this far (metres; and in rotation-matrix entries) from where a grasp was planned no
# longer holds it: float32 pose matrices of a rig metres from the origin stay well inside it.
WRIST_MOVED = 1e-3
# Digits within this of a grasp's angles (radians) are posed as it: nothing to close from.
POSED_AS = 1e-4


def _grasp_wrist_at(hand, rig, wrist, frame, context):
    """Refuse a closing that would end away from its grasp: the hand frame at `frame` must be
    the candidate's `wrist` (an animated arm can carry the hand elsewhere by then)."""
    context.scene.frame_set(frame)
    there = rig.wrist(hand)
    off, turn = frame_offset(there, wrist)
    if off > WRIST_MOVED or np.abs(there[:3, :3] - wrist[:3, :3]).max() > WRIST_MOVED:
        raise HandshapeError(f"At frame {frame} the hand of '{hand.name}' is {off * 100:.1f} cm and "
                             f"{np.degrees(turn):.0f} degrees from where its grasp was calculated: end the range "
                             f"at the frame you calculated at, or Calculate again at frame {frame}")


def animate(hand, cand, target, frame_start, frame_end, context):
    """api.animate for a character's hand (wrist KEEP): key its digits closing onto the stored
    candidate `cand` of `target` over the frame range, on the controls `key_schedule` keys;
    the hand and arm stay the animator's. The closing starts from the digits' pose at
    `frame_start` (as the solver's joints take it), or from the candidate's open preshape when
    they are posed as the grasp there already (Calculate's own key, say). Returns the deepest
    penetration (metres) of the digits along the way, the hand where the grasp was planned."""
    rig = _checked_rig(hand, target, context, "Animate")
    surface = targets.surface_for(hand, target, space=np.eye(4))
    angles, open_angles, wrist, _, _ = results.reach_inputs(cand)
    with transaction.hand_write(hand, "Animate", context):
        _grasp_wrist_at(hand, rig, wrist, frame_end, context)
        context.scene.frame_set(frame_start)
        now = rig.wrist(hand)
        start = rig.current_angles(hand, now)
        if np.abs(start - angles).max() < POSED_AS:
            start = open_angles
        try:
            schedule, worst = animation.closing_keys(rig.model, surface, start, angles, open_angles, wrist,
                                                     frame_start, frame_end)
        except ValueError as exc:
            raise HandshapeError(str(exc)) from None
        # The digits are keyed relative to the hand as it is at frame_start: the same closing
        # wherever the animator's arm carries it.
        key_schedule(hand, rig, [replace(k, wrist=now) for k in schedule], frame_start, frame_end)
        context.scene.frame_set(frame_end)
    return worst


def grip_pose(hand, target, context):
    """A character's hand as Test Grip simulates it (grip.Posed, world space): the solver's
    capsules of its hand model, radii fitted to its skin, at the pose nearest its digits' now;
    where it deforms a mesh, the capsules sit where that skin touches (skin_fit.touching_model)."""
    rig, wrist, angles = _posed_rig(hand, target, context, "Test Grip")
    model = skin_fit.touching_model(hand, rig, target, targets.surface_for(hand, target, space=np.eye(4)), angles,
                                    wrist, context)
    return grip.Posed(grip.placed_segments(model, angles, wrist), angles, wrist, np.eye(4))


def hand_points(hand, context):
    """The heads and tails (world, posed) of the bones of a character's hand, to frame it by."""
    _, found = _recognised(context, hand.name, hand.handshape.side, "Render Preview")
    context.view_layer.update()
    bones = [hand.pose.bones[b] for b in (found.hand, *found.measured.values())]
    return [tuple(hand.matrix_world @ p) for b in bones for p in (b.head, b.tail)]


def character_message(hand):
    """The refusal for what only Handshape hands do, asked of a character's hand."""
    label = LABELS.get(hand.handshape.character, hand.handshape.character)
    return (f"'{hand.name}' is a character's hand ({label}, {hand.handshape.side.lower()}): joint angles by DOF "
            "name, the reset pose, the DIP coupling and the skin segments are Handshape hands' own; pose it "
            "with its own controls, or with Calculate, Show Candidate, Animate, Wrap and Test Grip")
