"""The bpy-facing API: what the operators, the command line and scripts call.

    import handshape_addon.api as hs          # or bl_ext.<repo>.handshape.handshape_addon.api
    hand = hs.add_hand(hand_length=0.19, side="RIGHT")
    hs.set_joint_angles(hand, {"index_mcp": 40, "index_pip": 60, "thumb_tr": 45})
    hs.get_joint_angles(hand)["index_dip"]  # 40.0: DIP follows 2/3 PIP while coupled
    hs.segments(hand)["index_distal.R"]     # (head, tail, radius) in world space

Angles are degrees here, as in the UI; DOF names are those of `solver.DOF_NAMES`. Each
function checks its input, reads the objects through `blender/`, calls the solver and writes
the result through `blender/`; a refusal is a HandshapeError.
"""
from __future__ import annotations

import math

import bpy
import numpy as np

from . import characters, grip
from .blender import keys, pose, preview, primitives, results, rig, target as targets, transaction
from .blender.bvh import BVHOverlapQuery
from .characters import character_model, use_character
from .errors import HandshapeError, half_way_message, linked_collection_message, object_mode_message
from .hands import (check_hand, check_local_hand, get_joint_angles, get_wrist, model_for, reset_pose, segments,
                    set_dip_coupling, set_joint_angles, set_wrist)
from .solver import DOF_NAMES, SIDES, animation, load_model, precision, progress, rig_layout
from .solver import wrap as wrap_solver
from .solver.errors import ModelError, PlanningError, WrapError
from .solver.precision import PlanOptions
from .solver.precision_keep import plan_kept_steps
from .solver.wrap_keep import wrap_kept_steps

__all__ = ["HandshapeError", "PlanOptions", "add_hand", "add_object", "animate", "apply_candidate", "calculate",
           "calculate_steps", "character_model", "check_hand", "check_local_hand", "clear_target",
           "get_joint_angles", "get_wrist", "model_for", "plan", "plan_steps", "render_preview", "reset_pose",
           "segments", "set_dip_coupling", "set_joint_angles", "set_wrist", "test_grip", "use_character", "wrap",
           "wrap_steps"]

# The closing takes 70 % of a wrap's frame range and each of its 15 joints needs a frame of its own.
WRAP_MIN_FRAMES = 22


def _context(context):
    return context if context is not None else bpy.context


def _finite(value):
    """A finite number, and not Blender's stand-in for infinity: RNA stores inf as FLT_MAX."""
    return math.isfinite(value) and abs(value) < 1e30


def _numbers(values):
    """Numbers for a message: RNA floats are single precision, so 0.04 would print as 0.03999999910593033."""
    return ", ".join(f"{float(v):.6g}" for v in values)


def _check_object_mode(context, what):
    if context.mode != "OBJECT":
        raise HandshapeError(object_mode_message(context.mode, what))


def _check_collection(context, what):
    collection = context.collection
    if collection.library is not None:
        raise HandshapeError(linked_collection_message(what, collection.name))


# -- the hand ---------------------------------------------------------------------------------

def add_hand(context=None, hand_length=0.19, side="RIGHT", location=(0.0, 0.0, 0.0), rig_file="",
             name=None) -> bpy.types.Object:
    """Build a hand armature with skins in the active collection and make it the scene's hand."""
    context = _context(context)
    if context.scene is None or context.view_layer is None:
        raise HandshapeError("Add Hand needs a scene: open or create one first")
    _check_object_mode(context, "Add Hand")
    if side not in SIDES:
        raise HandshapeError(f"Unknown side {side!r}: use RIGHT or LEFT")
    if len(location) != 3 or not all(_finite(v) for v in location):
        raise HandshapeError(f"Location ({_numbers(location)}) must be three finite numbers")
    try:
        model = load_model(rig_file or None, hand_length=hand_length, side=side)
    except ModelError as exc:
        raise HandshapeError(f"Hand model file is unusable: {exc}") from None
    except ValueError as exc:
        raise HandshapeError(f"Cannot add a hand: {exc}") from None
    name = name or ("Hand" + rig_layout.suffix(side))
    _check_collection(context, "Add Hand")
    try:
        hand = rig.build_hand(context, model, name, tuple(location))  # removes what it made if it fails
    except Exception as exc:
        raise HandshapeError(half_way_message("Add Hand", exc)) from exc
    context.scene.handshape.hand = hand
    return hand


# -- objects ----------------------------------------------------------------------------------

def add_object(context=None, shape="CYLINDER", dimensions=(0.04, 0.04, 0.10), location=(0.0, 0.0, 0.0),
               rotation=(0.0, 0.0, 0.0), name=None) -> bpy.types.Object:
    """Add a closed primitive mesh (the thesis's ADD PRIMITIVE OBJECT) and make it the scene's target.

    `dimensions` are the full sizes along X, Y, Z (a sphere uses X as its diameter, a
    cylinder X and Y as its diameter and Z as its height); `rotation` is Euler XYZ radians.
    """
    context = _context(context)
    if context.scene is None:
        raise HandshapeError("Add Object needs a scene: open or create one first")
    _check_object_mode(context, "Add Object")
    if shape not in primitives.SHAPES:
        raise HandshapeError(f"Unknown shape {shape!r}: use BOX, CYLINDER or SPHERE")
    dims = [float(v) for v in dimensions]
    if len(dims) != 3 or not all(math.isfinite(v) and 0.001 <= v <= 2.0 for v in dims):
        raise HandshapeError(f"Dimensions ({_numbers(dimensions)}) must be three sizes between 0.001 and 2 m")
    if not all(_finite(v) for v in tuple(location) + tuple(rotation)):
        raise HandshapeError("Location and rotation must be finite numbers")
    _check_collection(context, "Add Object")
    size = primitives.primitive_size(shape, dims)
    try:
        obj = primitives.add_primitive(context.collection, shape, size, location, rotation,
                                       name or shape.capitalize())
    except Exception as exc:
        raise HandshapeError(half_way_message("Add Object", exc)) from exc
    context.scene.handshape.target = obj
    return obj


def clear_target(context=None) -> str:
    """Remove the scene's target if Add Object made it, otherwise just stop targeting it."""
    context = _context(context)
    target = context.scene.handshape.target
    if target is None:
        raise HandshapeError("No target to clear")
    name = target.name
    context.scene.handshape.target = None
    if target.handshape.primitive and target.library is None:
        primitives.remove(target)
        return f"Removed '{name}'"
    if target.library is not None:
        return f"'{name}' is no longer the target (it is linked from a library, so it stays)"
    return f"'{name}' is no longer the target (it was not made by Add Object, so it stays)"


# -- planning ---------------------------------------------------------------------------------

def _check_grasp_inputs(hand, target):
    check_local_hand(hand)
    uniform, _ = targets.hand_scale_ok(hand)
    if not uniform:
        scale = ", ".join(f"{v:.3g}" for v in hand.matrix_world.to_scale())
        raise HandshapeError(f"Hand '{hand.name}' is scaled non-uniformly ({scale}): give it the same scale on X, "
                             "Y and Z (Alt+S clears it)")
    targets.check_target(target)


def _options(grasp, friction, ranking, keep, seed) -> PlanOptions:
    """The planner's options: `grasp` may already be a PlanOptions (the operators and the CLI pass one)."""
    if isinstance(grasp, PlanOptions):
        return grasp
    return PlanOptions(grasp=grasp, friction=friction, ranking=ranking, keep=keep, seed=seed)


def plan(hand, target, grasp="PINCH", friction=0.5, ranking="EPSILON", keep=5, seed=0, wrist=None):
    """Plan a precision grasp of `target` by `hand` without changing the scene.

    `grasp` is a grasp type or a whole `solver.precision.PlanOptions`; `keep` is how many
    ranked candidates come back. `wrist` MOVE (a Handshape hand's default) places the hand,
    KEEP (a character's) moves only the digits from where they are. Returns the solver's
    PlanResult; poses and points are in the hand's armature space (world for a character).
    """
    return progress.run(plan_steps(hand, target, grasp, friction, ranking, keep, seed, wrist))


def plan_steps(hand, target, grasp="PINCH", friction=0.5, ranking="EPSILON", keep=5, seed=0, wrist=None):
    """`plan` as a solve of (fraction, stage) steps (solver/progress.py), for progress and Esc in the GUI."""
    options = _options(grasp, friction, ranking, keep, seed)
    _check_wrist(wrist)
    if characters.is_character(hand):
        return (yield from characters.plan_steps(hand, target, options, wrist, bpy.context))
    _check_grasp_inputs(hand, target)
    model = model_for(hand)
    bpy.context.view_layer.update()  # world matrices of objects moved since the last update
    yield 0.0, "reading the target"
    try:
        surface = yield from progress.scaled(targets.surface_steps(
            hand, target, check_size=lambda extents: precision.check_size(model, options.grasp, extents)),
            0.0, 0.3)  # reading a big mesh can take longer than planning on it
        solve = (lambda o: precision.plan_steps(model, surface, o)) if wrist != "KEEP" else (
            lambda o: plan_kept_steps(model, surface, o, np.array(pose.wrist(hand)),
                                      np.radians([pose.angles(hand)[d] for d in DOF_NAMES])))
        return (yield from progress.scaled(grip.ranked_steps(hand, target, model, options, solve), 0.3, 1.0))
    except PlanningError as exc:
        raise HandshapeError(f"Cannot grasp '{target.name}': {exc}") from None


def apply_candidate(hand, index=None):
    """Pose the hand as a stored candidate (the active one by default); a character's is keyed."""
    if not characters.is_character(hand):  # a character's armature is checked where it is used
        check_local_hand(hand)
    hs = hand.handshape
    if not len(hs.candidates):
        raise HandshapeError(f"Hand '{hand.name}' has no stored grasp: click Calculate first")
    index = hs.active_candidate if index is None else index
    if not 0 <= index < len(hs.candidates):
        raise HandshapeError(f"Candidate {index + 1} does not exist: '{hand.name}' has {len(hs.candidates)}, "
                             f"pick 1-{len(hs.candidates)}")
    cand = hs.candidates[index]
    if characters.is_character(hand):
        characters.show_candidate(hand, cand, bpy.context)
    else:
        results.pose_as(hand, cand)
        bpy.context.view_layer.update()
    hs.active_candidate = index
    return cand


def calculate(hand, target, grasp="PINCH", friction=0.5, ranking="EPSILON", keep=5, seed=0, wrist=None):
    """Plan, store the ranked candidates on the hand and pose it as the best one (`wrist` as
    in `plan`; a character's hand is keyed at the current frame, see characters.py).

    When nothing is valid it is a refusal (SPEC 9): the result comes back with the reason, and
    the hand, its pose and its stored grasp stay as they were.
    """
    return progress.run(calculate_steps(hand, target, grasp, friction, ranking, keep, seed, wrist))


def calculate_steps(hand, target, grasp="PINCH", friction=0.5, ranking="EPSILON", keep=5, seed=0, wrist=None):
    """`calculate` as a solve of steps; the scene changes only after the last one."""
    if characters.is_character(hand):
        _check_wrist(wrist)
        return (yield from characters.calculate_steps(hand, target, _options(grasp, friction, ranking, keep, seed),
                                                      wrist, bpy.context))
    result = yield from plan_steps(hand, target, grasp, friction, ranking, keep, seed, wrist)
    if not result.valid:
        return result  # the previous grasp stays stored and posed
    with transaction.hand_write(hand, "Calculate"):
        results.store_plan(hand, target, result)
        apply_candidate(hand, 0)
    return result


# -- animation --------------------------------------------------------------------------------

def _animated_candidate(hand):
    """The stored candidate Animate keys, and the object it grasps."""
    hs = hand.handshape
    if not len(hs.candidates):
        raise HandshapeError(f"Hand '{hand.name}' has no grasp to animate: click Calculate first")
    cand = hs.candidates[hs.active_candidate]
    if not cand.valid:
        raise HandshapeError(f"Candidate {hs.active_candidate + 1} of '{hand.name}' is not a valid grasp "
                             f"({cand.failures or 'no reason stored'}): pick a valid one or Calculate again")
    target = bpy.data.objects.get(hs.result_target)
    if target is None:
        raise HandshapeError(f"The grasped object '{hs.result_target}' is gone: Calculate again")
    return cand, target


def animate(hand, frame_start=1, frame_end=40, context=None):
    """Key the reach to the active candidate over the frame range (SPEC 5); returns the deepest
    penetration along the planned path in metres. A character's hand (wrist KEEP) gets the
    closing of its digits alone, on its own finger controls (characters.animate).

    Only the hand's joint and root channels get keys; keys already there outside the range,
    and on every other channel and object, stay. A write that fails half-way changes nothing.
    """
    context = _context(context)
    if not characters.is_character(hand):  # a character's armature is checked where it is used
        check_hand(hand)
    if not (isinstance(frame_start, int) and isinstance(frame_end, int)) or frame_end <= frame_start:
        raise HandshapeError(f"Frame range {frame_start}-{frame_end}: the end must come after the start")
    cand, target = _animated_candidate(hand)
    if characters.is_character(hand):
        return characters.animate(hand, cand, target, frame_start, frame_end, context)
    _check_grasp_inputs(hand, target)
    bpy.context.view_layer.update()
    surface = targets.surface_for(hand, target)
    model = model_for(hand)
    try:
        schedule, worst = animation.reach_keys(model, surface, *results.reach_inputs(cand), frame_start, frame_end)
    except ValueError as exc:
        raise HandshapeError(str(exc)) from None
    with transaction.hand_write(hand, "Animate", context):
        keys.key_poses(hand, schedule, frame_start, frame_end)
        context.scene.frame_set(frame_end)
    return worst


# -- wrap -------------------------------------------------------------------------------------

def wrap(hand, target, approach="PALM_NORMAL", direction=(0.0, 0.0, -1.0), step_degrees=2.0, frame_start=1,
         frame_end=60, context=None, wrist=None, friction=None):
    """Power grasp (SPEC 4): approach until the skin touches, close joint after joint, key it.

    `direction` (world) is used when approach is CUSTOM: the way the palm travels; HOLD (Best
    Hold) wraps along the palm normal and, while the physics check drops the object, from the
    other ways of its principal axes, keeping the wrap that holds in the most directions (its
    check is stored as Test Grip's would be; grip.best_hold_wrap_steps), at `friction` (None:
    the scene's, as Test Grip's). `wrist`
    MOVE (a Handshape hand's default) places the hand (a character's through its IK hand
    control); KEEP (a character's default) closes the digits from where the hand is. Returns
    the solver's WrapResult (armature space; world space for a character); the result is
    stored on the hand.
    """
    return progress.run(wrap_steps(hand, target, approach, direction, step_degrees, frame_start, frame_end, context,
                                   wrist, friction))


def _check_approach(approach):
    if approach not in ("PALM_NORMAL", "CUSTOM", "HOLD"):
        raise HandshapeError(f"Unknown approach {approach!r}: use PALM_NORMAL, CUSTOM or HOLD")


def _check_wrist(wrist):
    if wrist not in (None, "MOVE", "KEEP"):
        raise HandshapeError(f"Unknown wrist {wrist!r}: use MOVE or KEEP")


def _check_wrap_settings(step_degrees, frame_start, frame_end, wrist):
    _check_wrist(wrist)
    if not (0.1 <= float(step_degrees) <= 20.0):
        raise HandshapeError(f"Step {step_degrees} degrees is outside 0.1-20")
    if not (isinstance(frame_start, int) and isinstance(frame_end, int)) or \
            frame_end - frame_start < WRAP_MIN_FRAMES:
        raise HandshapeError(f"Frame range {frame_start}-{frame_end}: the end must come at least {WRAP_MIN_FRAMES} "
                             "frames after the start (the approach and 15 closing joints)")


def _custom_direction(approach, direction):
    """The CUSTOM approach direction as a unit vector (world), or None for PALM_NORMAL."""
    if approach != "CUSTOM":
        return None
    d = np.array([float(x) for x in direction])
    if np.linalg.norm(d) < 1e-9:
        raise HandshapeError("The custom approach direction is zero: give a direction")
    return d / np.linalg.norm(d)


def wrap_steps(hand, target, approach="PALM_NORMAL", direction=(0.0, 0.0, -1.0), step_degrees=2.0, frame_start=1,
               frame_end=60, context=None, wrist=None, friction=None):
    """`wrap` as a solve of steps; the scene changes only after the last one, all or nothing."""
    context = _context(context)
    _check_wrap_settings(step_degrees, frame_start, frame_end, wrist)
    _check_approach(approach)
    custom = _custom_direction(approach, direction)
    if approach == "HOLD" and (wrist == "KEEP" or (wrist is None and characters.is_character(hand))):
        raise HandshapeError("The Best Hold approach chooses where the palm comes from, so it moves the wrist: set "
                             "Wrist to Move, or pick another approach")
    if approach == "HOLD" and characters.is_character(hand):
        raise HandshapeError("The Best Hold approach is for a Handshape hand: a character's wrap comes along the palm "
                             "normal or a custom direction")
    if characters.is_character(hand):  # its wrap is in world space, as `direction` is
        return (yield from characters.wrap_steps(hand, target, wrist, custom, step_degrees, frame_start, frame_end,
                                                 context))
    _check_grasp_inputs(hand, target)
    if custom is not None:  # into the armature space the hand's wrap runs in
        custom = np.array(targets.hand_direction(hand, custom).normalized())
    model = model_for(hand)
    bpy.context.view_layer.update()
    yield 0.0, "reading the target"
    try:
        surface, (verts, tris) = yield from progress.scaled(targets.surface_steps(
            hand, target, with_mesh=True, check_size=lambda extents: wrap_solver.check_size(model, extents)),
            0.0, 0.3)
        yield 0.3, "building the contact test"
        query = BVHOverlapQuery(surface, verts, tris, model)
        hold = None
        if approach == "HOLD":
            solve = grip.best_hold_wrap_steps(hand, target, model, grip.friction_of(friction),
                                              lambda d: wrap_solver.wrap_steps(model, surface, query, d, step_degrees))
            result, hold = yield from progress.scaled(solve, 0.35, 1.0)
        else:
            solve = wrap_kept_steps(model, surface, query, np.array(pose.wrist(hand)), step_degrees) \
                if wrist == "KEEP" else wrap_solver.wrap_steps(model, surface, query, custom, step_degrees)
            result = yield from progress.scaled(solve, 0.35, 1.0)
    except WrapError as exc:
        raise HandshapeError(f"Cannot wrap '{target.name}': {exc}") from None
    schedule = animation.wrap_keys(model, result, frame_start, frame_end)
    with transaction.hand_write(hand, "Wrap", context):
        # Linear keys: each joint sweeps only what the closing checked.
        keys.key_poses(hand, schedule, frame_start, frame_end)
        hand[rig.DIP_PROPERTY] = False  # each bone closed on its own (SPEC 4)
        hand.update_tag()
        results.store_wrap(hand, target, result)
        if hold is not None:
            results.store_hold(hand, target, hold, result.angles, result.wrist)
        context.scene.frame_set(frame_end)
    return result


def test_grip(hand, target, friction=None, key_motion=False, context=None) -> grip.hold.HoldResult:
    """The hand's current pose holding `target` in the physics check (SPEC 11, MuJoCo; grip.check_grip);
    a character's as the solver's capsules of its hand (characters.grip_pose)."""
    context = _context(context)
    if characters.is_character(hand):
        return grip.check_grip(hand, target, friction, key_motion, context,
                               characters.grip_pose(hand, target, context))
    _check_grasp_inputs(hand, target)
    return grip.check_grip(hand, target, friction, key_motion, context)


# -- previews ---------------------------------------------------------------------------------

def render_preview(hand, target, filepath, views=("FRONT", "SIDE", "TOP"), context=None):
    """Workbench contact sheet (front, side, top) of the hand and target at the current frame."""
    context = _context(context)
    if characters.is_character(hand):  # framed on its hand, not the body its meshes make
        return preview.render_checked(context, hand, target, filepath, views, characters.hand_points(hand, context))
    _check_grasp_inputs(hand, target)
    return preview.render_checked(context, hand, target, filepath, views)
