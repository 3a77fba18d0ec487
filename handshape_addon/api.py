"""The bpy-facing API: what the operators, the command line and scripts call.

    import handshape_addon.api as hs          # or bl_ext.<repo>.handshape.handshape_addon.api
    hand = hs.add_hand(hand_length=0.19, side="RIGHT")
    hs.set_joint_angles(hand, {"index_mcp": 40, "index_pip": 60, "thumb_tr": 45})
    hs.get_joint_angles(hand)["index_dip"]  # 40.0: DIP follows 2/3 PIP while coupled
    hs.segments(hand)["index_distal.R"]     # (head, tail, radius) in world space

Angles are degrees here, as in the UI; DOF names are those of `solver.DOF_NAMES`.
"""
from __future__ import annotations

import math

import bpy

from . import rig, transaction
from .solver import DOF_NAMES, SIDES, ModelError, load_model, rig_layout
from .solver.model import HandModel
from .solver.progress import run, scaled


class HandshapeError(Exception):
    """A refusal with a message for the user: what is wrong and how to fix it."""


def _context(context):
    return context if context is not None else bpy.context


def _finite(value):
    """A finite number, and not Blender's stand-in for infinity: RNA stores inf as FLT_MAX."""
    return math.isfinite(value) and abs(value) < 1e30


def _numbers(values):
    """Numbers for a message: RNA floats are single precision, so 0.04 would print as 0.03999999910593033."""
    return ", ".join(f"{float(v):.6g}" for v in values)


def object_mode_message(mode, what="It"):
    """The refusal for a call from another mode than Object Mode: which mode, and how to leave it."""
    if mode.startswith("EDIT"):
        name, leave = "Edit Mode", "press Tab to leave it"
    elif mode == "POSE":
        name, leave = "Pose Mode", "press Ctrl+Tab to leave it"
    else:
        name, leave = mode.replace("_", " ").title() + " Mode", "switch to Object Mode in the 3D Viewport header"
    return f"{what} works in Object Mode, not {name}: {leave} first"


def add_hand(context=None, hand_length=0.19, side="RIGHT", location=(0.0, 0.0, 0.0), rig_file="",
             name=None) -> bpy.types.Object:
    """Build a hand armature with skins in the active collection and make it the scene's hand."""
    context = _context(context)
    if context.scene is None or context.view_layer is None:
        raise HandshapeError("Add Hand needs a scene: open or create one first")
    if context.mode != "OBJECT":
        raise HandshapeError(object_mode_message(context.mode, "Add Hand"))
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
        raise HandshapeError(f"Add Hand failed half-way: nothing was changed ({type(exc).__name__}: {exc})") \
            from exc
    context.scene.handshape.hand = hand
    return hand


def _check_collection(context, what):
    collection = context.collection
    if collection.library is not None:
        raise HandshapeError(f"{what}: the active collection '{collection.name}' is linked from a library, so "
                             "nothing can be added to it: click a local collection in the Outliner first")


def check_hand(hand) -> None:
    """Raise HandshapeError unless `hand` is a complete Handshape armature."""
    if hand is None:
        raise HandshapeError("No hand: add one with Add Hand or set Scene > Handshape > Hand")
    if hand.type != "ARMATURE" or not hand.handshape.is_hand:
        raise HandshapeError(f"'{hand.name}' is not a Handshape hand: add one with Add Hand")
    side = hand.handshape.side
    wanted = [rig_layout.bone_name(s, side) for s in (rig_layout.ROOT,) + rig_layout.SEGMENTS]
    missing = [b for b in wanted if b not in hand.pose.bones]
    if missing:
        raise HandshapeError(f"Hand '{hand.name}' is missing bones {', '.join(missing[:4])}"
                             f"{' ...' if len(missing) > 4 else ''} (renamed or deleted): rename them back or "
                             "undo the edit, or add a new hand")


def check_local_hand(hand) -> None:
    """`check_hand`, and the hand must be local: its pose and results are written."""
    check_hand(hand)
    if hand.library is not None or hand.data.library is not None:
        raise HandshapeError(f"Hand '{hand.name}' is linked from a library: make it local first "
                             "(Object > Relations > Make Local)")


def model_for(hand) -> HandModel:
    """The hand model a hand was built from, at its hand length and side."""
    check_hand(hand)
    hs = hand.handshape
    try:
        return load_model(hs.rig_file or None, hand_length=hs.hand_length, side=hs.side)
    except (ModelError, ValueError) as exc:
        raise HandshapeError(f"Hand '{hand.name}': {exc}") from None


def set_joint_angles(hand, angles: dict, update=True) -> None:
    """Set joint rotations (degrees) by DOF name; limits and couplings act in the evaluated pose."""
    check_local_hand(hand)
    unknown = sorted(set(angles) - set(DOF_NAMES))
    if unknown:
        raise HandshapeError(f"Unknown DOF {', '.join(unknown)}: use {', '.join(DOF_NAMES)}")
    bad = {k: v for k, v in angles.items() if not math.isfinite(float(v))}
    if bad:
        raise HandshapeError(f"Joint angles must be finite numbers, got {bad}")
    side = hand.handshape.side
    for dof, value in angles.items():
        bone, channel, sign = rig_layout.dof_channel(dof, side)
        hand.pose.bones[bone].rotation_euler[channel] = sign * math.radians(float(value))
    if update:
        bpy.context.view_layer.update()


def _local_matrices(hand):
    return {pb.name: hand.convert_space(pose_bone=pb, matrix=pb.matrix, from_space="POSE", to_space="LOCAL")
            for pb in hand.pose.bones}


def get_joint_angles(hand) -> dict:
    """Joint angles (degrees) of the evaluated pose: after limits and the DIP coupling."""
    check_hand(hand)
    bpy.context.view_layer.update()
    local = _local_matrices(hand)
    side = hand.handshape.side
    out = {}
    for dof in DOF_NAMES:
        bone, channel, sign = rig_layout.dof_channel(dof, side)
        euler = local[bone].to_euler(hand.pose.bones[bone].rotation_mode)
        out[dof] = math.degrees(sign * euler[channel])
    return out


def reset_pose(hand) -> None:
    """All joints to zero and the wrist to the rest pose."""
    check_local_hand(hand)
    for pb in hand.pose.bones:
        pb.rotation_euler = (0.0, 0.0, 0.0)
        pb.rotation_quaternion = (1.0, 0.0, 0.0, 0.0)
        pb.location = (0.0, 0.0, 0.0)
    bpy.context.view_layer.update()


def set_dip_coupling(hand, enabled: bool) -> None:
    check_local_hand(hand)
    hand[rig.DIP_PROPERTY] = bool(enabled)
    # Writing an ID property from Python does not tag the drivers that read it.
    hand.update_tag()
    bpy.context.view_layer.update()


def segments(hand) -> dict:
    """{bone name: (head, tail, radius)} of every skin segment, world space, evaluated pose."""
    check_hand(hand)
    bpy.context.view_layer.update()
    mw = hand.matrix_world
    out = {}
    for pb in hand.pose.bones:
        radius = pb.bone.get("radius")
        if radius is not None:
            out[pb.name] = (mw @ pb.head, mw @ pb.tail, float(radius))
    return out


# -- objects ----------------------------------------------------------------------------------

def add_object(context=None, shape="CYLINDER", dimensions=(0.04, 0.04, 0.10), location=(0.0, 0.0, 0.0),
               rotation=(0.0, 0.0, 0.0), name=None) -> bpy.types.Object:
    """Add a closed primitive mesh (the thesis's ADD PRIMITIVE OBJECT) and make it the scene's target.

    `dimensions` are the full sizes along X, Y, Z (a sphere uses X as its diameter, a
    cylinder X and Y as its diameter and Z as its height); `rotation` is Euler XYZ radians.
    """
    import bmesh
    context = _context(context)
    if context.scene is None:
        raise HandshapeError("Add Object needs a scene: open or create one first")
    if context.mode != "OBJECT":
        raise HandshapeError(object_mode_message(context.mode, "Add Object"))
    if shape not in ("BOX", "CYLINDER", "SPHERE"):
        raise HandshapeError(f"Unknown shape {shape!r}: use BOX, CYLINDER or SPHERE")
    dims = [float(v) for v in dimensions]
    if len(dims) != 3 or not all(math.isfinite(v) and 0.001 <= v <= 2.0 for v in dims):
        raise HandshapeError(f"Dimensions ({_numbers(dimensions)}) must be three sizes between 0.001 and 2 m")
    if not all(_finite(v) for v in tuple(location) + tuple(rotation)):
        raise HandshapeError("Location and rotation must be finite numbers")
    _check_collection(context, "Add Object")
    if shape == "SPHERE":
        dims = [dims[0]] * 3
    if shape == "CYLINDER":
        dims = [dims[0], dims[0], dims[2]]
    bm = bmesh.new()
    try:
        if shape == "BOX":
            bmesh.ops.create_cube(bm, size=1.0)
            bmesh.ops.scale(bm, vec=dims, verts=bm.verts)
        elif shape == "CYLINDER":
            bmesh.ops.create_cone(bm, cap_ends=True, segments=64, radius1=dims[0] / 2, radius2=dims[0] / 2,
                                  depth=dims[2])
        else:
            bmesh.ops.create_uvsphere(bm, u_segments=64, v_segments=32, radius=dims[0] / 2)
        mesh = bpy.data.meshes.new(name or shape.capitalize())
        bm.to_mesh(mesh)
    finally:
        bm.free()
    obj = None
    try:
        obj = bpy.data.objects.new(name or shape.capitalize(), mesh)
        obj.location = location
        obj.rotation_euler = rotation
        obj.handshape.primitive = shape
        obj.handshape.primitive_size = dims
        obj.color = (0.35, 0.55, 0.85, 1.0)
        context.collection.objects.link(obj)
    except Exception as exc:
        if obj is not None:
            bpy.data.objects.remove(obj)
        bpy.data.meshes.remove(mesh)
        raise HandshapeError(f"Add Object failed half-way: nothing was changed ({type(exc).__name__}: {exc})") \
            from exc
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
        mesh = target.data
        bpy.data.objects.remove(target)
        if mesh.users == 0:
            bpy.data.meshes.remove(mesh)
        return f"Removed '{name}'"
    if target.library is not None:
        return f"'{name}' is no longer the target (it is linked from a library, so it stays)"
    return f"'{name}' is no longer the target (it was not made by Add Object, so it stays)"


# -- planning ---------------------------------------------------------------------------------

def _check_grasp_inputs(hand, target):
    from .scene_geometry import TargetError, check_target, hand_scale_ok
    check_local_hand(hand)
    uniform, _ = hand_scale_ok(hand)
    if not uniform:
        scale = ", ".join(f"{v:.3g}" for v in hand.matrix_world.to_scale())
        raise HandshapeError(f"Hand '{hand.name}' is scaled non-uniformly ({scale}): give it the same scale on X, "
                             "Y and Z (Alt+S clears it)")
    try:
        check_target(target)
    except TargetError as exc:
        raise HandshapeError(str(exc)) from None


def plan(hand, target, grasp="PINCH", friction=0.5, ranking="EPSILON", candidates=5, seed=0):
    """Plan a precision grasp of `target` by `hand` without changing the scene.

    Returns the solver's PlanResult; poses and points are in the hand's armature space.
    """
    return run(plan_steps(hand, target, grasp, friction, ranking, candidates, seed))


def plan_steps(hand, target, grasp="PINCH", friction=0.5, ranking="EPSILON", candidates=5, seed=0):
    """`plan` as a solve of (fraction, stage) steps (solver/progress.py), for progress and Esc in the GUI."""
    from .scene_geometry import TargetError, surface_steps
    from .solver import precision
    _check_grasp_inputs(hand, target)
    model = model_for(hand)
    bpy.context.view_layer.update()  # world matrices of objects moved since the last update
    yield 0.0, "reading the target"
    try:
        surface = yield from scaled(surface_steps(hand, target, check_size=lambda extents: precision.check_size(
            model, grasp, extents)), 0.0, 0.3)  # reading a big mesh can take longer than planning on it
        return (yield from scaled(precision.plan_steps(model, surface, precision.PlanOptions(grasp, friction, ranking, candidates, seed)),
                                  0.3, 1.0))
    except TargetError as exc:
        raise HandshapeError(str(exc)) from None
    except precision.PlanningError as exc:
        raise HandshapeError(f"Cannot grasp '{target.name}': {exc}") from None


def _root(hand):
    return hand.pose.bones[rig_layout.bone_name(rig_layout.ROOT, hand.handshape.side)]


def set_wrist(hand, wrist, update=True):
    """Pose the root bone so that the hand frame sits at `wrist` (4x4, armature space)."""
    from mathutils import Matrix
    pb = _root(hand)
    rest = pb.bone.matrix_local
    pb.matrix_basis = rest.inverted() @ Matrix([list(r) for r in wrist]) @ rest
    if update:
        bpy.context.view_layer.update()


def get_wrist(hand):
    """The hand frame's pose in armature space (4x4 nested lists) from the root bone."""
    pb = _root(hand)
    rest = pb.bone.matrix_local
    m = rest @ pb.matrix_basis @ rest.inverted()
    return [list(r) for r in m]


def store_result(hand, target, result):
    """Keep the ranked candidates on the hand object (they are saved with the file)."""
    hs = hand.handshape
    hs.candidates.clear()
    mw, tw_inv = hand.matrix_world, target.matrix_world.inverted()
    rot, trot = mw.to_3x3(), tw_inv.to_3x3()
    for cand in result.candidates:
        item = hs.candidates.add()
        item.grasp = result.grasp
        item.valid = cand.valid
        item.failures = "; ".join(cand.failures)
        item.angles = [float(a) for a in cand.angles]
        item.open_angles = [float(a) for a in cand.open_angles]
        item.wrist = [float(v) for v in cand.wrist.ravel()]
        item.approach = [float(v) for v in cand.approach]
        item.standoff = cand.standoff
        m = cand.metrics
        item.u = m["u"]
        item.epsilon = m["epsilon"]
        item.force_closure = bool(m["force_closure"])
        item.antipodal = "n/a" if m["antipodal"] is None else ("yes" if m["antipodal"] else "no")
        item.max_gap = m["max_gap"]
        item.max_penetration = m["max_penetration"]
        item.digit_overlap = m["digit_overlap"]
        item.thumb_opposition = m["thumb_opposition_deg"]
        item.finger_opposition = m["finger_opposition_deg"]
        item.thesis_error = m["thesis_opposition_error_mm"]
        for c in cand.contacts:
            ci = item.contacts.add()
            ci.digit, ci.segment, ci.gap = c.digit, rig_layout.bone_name(c.segment, hand.handshape.side), c.gap
            world = mw @ _vec(c.point)
            normal = (rot @ _vec(c.normal)).normalized()
            ci.point, ci.normal = world, normal
            ci.point_local, ci.normal_local = tw_inv @ world, (trot @ normal).normalized()
    hs.active_candidate = 0
    hs.result_target = target.name
    hs.result_seconds = result.seconds
    hs.result_message = result.reason or ""


def _vec(v):
    from mathutils import Vector
    return Vector([float(x) for x in v])


def apply_candidate(hand, index=None):
    """Pose the hand as a stored candidate (the active one by default)."""
    check_local_hand(hand)
    hs = hand.handshape
    if not len(hs.candidates):
        raise HandshapeError(f"Hand '{hand.name}' has no stored grasp: click Calculate first")
    index = hs.active_candidate if index is None else index
    if not 0 <= index < len(hs.candidates):
        raise HandshapeError(f"Candidate {index + 1} does not exist: '{hand.name}' has {len(hs.candidates)}, "
                             f"pick 1-{len(hs.candidates)}")
    cand = hs.candidates[index]
    set_joint_angles(hand, {d: math.degrees(a) for d, a in zip(DOF_NAMES, cand.angles)}, update=False)
    set_wrist(hand, [cand.wrist[4 * r:4 * r + 4] for r in range(4)])
    hs.active_candidate = index
    return cand


def calculate(hand, target, grasp="PINCH", friction=0.5, ranking="EPSILON", candidates=5, seed=0):
    """Plan, store the ranked candidates on the hand and pose it as the best one.

    When nothing is valid it is a refusal (SPEC 9): the result comes back with the reason, and
    the hand, its pose and its stored grasp stay as they were.
    """
    return run(calculate_steps(hand, target, grasp, friction, ranking, candidates, seed))


def calculate_steps(hand, target, grasp="PINCH", friction=0.5, ranking="EPSILON", candidates=5, seed=0):
    """`calculate` as a solve of steps; the scene changes only after the last one."""
    result = yield from plan_steps(hand, target, grasp, friction, ranking, candidates, seed)
    if not result.valid:
        return result  # the previous grasp stays stored and posed
    with transaction.hand_write(hand, "Calculate"):
        store_result(hand, target, result)
        apply_candidate(hand, 0)
    return result


# -- animation --------------------------------------------------------------------------------

def animate(hand, frame_start=1, frame_end=40, context=None):
    """Key the reach to the active candidate over the frame range (SPEC 5); returns the deepest
    penetration along the planned path in metres.

    Only the hand's joint and root channels get keys; keys already there outside the range,
    and on every other channel and object, stay. A write that fails half-way changes nothing.
    """
    from .scene_geometry import TargetError, surface_for
    from .solver.animation import reach_keys
    context = _context(context)
    check_hand(hand)
    if not (isinstance(frame_start, int) and isinstance(frame_end, int)) or frame_end <= frame_start:
        raise HandshapeError(f"Frame range {frame_start}-{frame_end}: the end must come after the start")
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
    _check_grasp_inputs(hand, target)
    bpy.context.view_layer.update()
    try:
        surface = surface_for(hand, target)
    except TargetError as exc:
        raise HandshapeError(str(exc)) from None
    import numpy as np
    model = model_for(hand)
    wrist = np.array(cand.wrist).reshape(4, 4)
    try:
        plan_keys, worst = reach_keys(model, surface, np.array(cand.angles), np.array(cand.open_angles), wrist,
                                      np.array(cand.approach), cand.standoff, frame_start, frame_end)
    except ValueError as exc:
        raise HandshapeError(str(exc)) from None
    with transaction.hand_write(hand, "Animate", context):
        _key_poses(hand, [(key.frame, key.angles, key.wrist) for key in plan_keys], frame_start, frame_end)
        context.scene.frame_set(frame_end)
    return worst


def _key_poses(hand, poses, frame_start, frame_end):
    """Replace the hand's joint and root keys in the frame range by `poses`, a list of
    (frame, joint angles in radians, wrist 4x4 in armature space), interpolated linearly.

    Every channel interpolates linearly between its keys: that is the motion the path was
    checked on (Bezier easing would move the fingers differently between keys and could
    bring them into the object). Animators can ease it in the Graph Editor.
    """
    from . import keys
    channels = keys.channels_of(hand, [pb.name for pb in hand.pose.bones])
    keys.clear_range(hand, channels, frame_start, frame_end)
    root = _root(hand)
    quat_prev = None
    for frame, angles, wrist in poses:
        set_joint_angles(hand, {d: math.degrees(a) for d, a in zip(DOF_NAMES, angles)}, update=False)
        set_wrist(hand, [list(r) for r in wrist], update=False)
        if quat_prev is not None and quat_prev.dot(root.rotation_quaternion) < 0:
            root.rotation_quaternion = -root.rotation_quaternion  # keep the shorter way round
        quat_prev = root.rotation_quaternion.copy()
        for pb in hand.pose.bones:
            if pb == root:
                keys.insert(hand, pb, "location", frame)
                keys.insert(hand, pb, "rotation_quaternion", frame)
            else:
                keys.insert(hand, pb, "rotation_euler", frame)
    keys.set_interpolation(hand, channels, frame_start, frame_end, "LINEAR")


# -- wrap -------------------------------------------------------------------------------------

def wrap(hand, target, approach="PALM_NORMAL", direction=(0.0, 0.0, -1.0), step_degrees=2.0, frame_start=1,
         frame_end=60, context=None):
    """Power grasp (SPEC 4): approach until the skin touches, close joint after joint, key it.

    `direction` (world) is used when approach is CUSTOM: the way the palm travels. Returns
    the solver's WrapResult (armature space); the result is stored on the hand.
    """
    return run(wrap_steps(hand, target, approach, direction, step_degrees, frame_start, frame_end, context))


def wrap_steps(hand, target, approach="PALM_NORMAL", direction=(0.0, 0.0, -1.0), step_degrees=2.0, frame_start=1,
               frame_end=60, context=None):
    """`wrap` as a solve of steps; the scene changes only after the last one, all or nothing."""
    from .scene_geometry import BVHOverlapQuery, TargetError, surface_steps
    from .solver import wrap as wrap_solver
    import numpy as np
    context = _context(context)
    _check_grasp_inputs(hand, target)
    if approach not in ("PALM_NORMAL", "CUSTOM"):
        raise HandshapeError(f"Unknown approach {approach!r}: use PALM_NORMAL or CUSTOM")
    if not (0.1 <= float(step_degrees) <= 20.0):
        raise HandshapeError(f"Step {step_degrees} degrees is outside 0.1-20")
    if not (isinstance(frame_start, int) and isinstance(frame_end, int)) or frame_end - frame_start < 22:
        raise HandshapeError(f"Frame range {frame_start}-{frame_end}: the end must come at least 22 frames "
                             "after the start (the approach and 15 closing joints)")
    custom = None
    if approach == "CUSTOM":
        d = hand.matrix_world.inverted().to_3x3() @ _vec(direction)
        if d.length < 1e-9:
            raise HandshapeError("The custom approach direction is zero: give a direction")
        custom = np.array(d.normalized())
    model = model_for(hand)
    bpy.context.view_layer.update()
    yield 0.0, "reading the target"
    try:
        surface, (verts, tris) = yield from scaled(surface_steps(
            hand, target, with_mesh=True, check_size=lambda extents: wrap_solver.check_size(model, extents)), 0.0, 0.3)
    except TargetError as exc:
        raise HandshapeError(str(exc)) from None
    except wrap_solver.WrapError as exc:
        raise HandshapeError(f"Cannot wrap '{target.name}': {exc}") from None
    yield 0.3, "building the contact test"
    query = BVHOverlapQuery(surface, verts, tris, model)
    try:
        result = yield from scaled(wrap_solver.wrap_steps(model, surface, query, custom, step_degrees), 0.35, 1.0)
    except wrap_solver.WrapError as exc:
        raise HandshapeError(f"Cannot wrap '{target.name}': {exc}") from None

    q = np.zeros(len(DOF_NAMES))
    for dof, deg in wrap_solver.THUMB_PRESHAPE.items():
        q[DOF_NAMES.index(dof)] = math.radians(deg)
    q = model.clamp(q)
    span = frame_end - frame_start
    arrive = frame_start + int(round(0.3 * span))
    poses = [(frame_start, q.copy(), result.start_wrist), (arrive, q.copy(), result.wrist)]
    closing = span - (arrive - frame_start)
    for k, (dof, angle, _) in enumerate(result.stops):
        q[DOF_NAMES.index(dof)] = angle
        poses.append((arrive + int(round((k + 1) * closing / len(result.stops))), q.copy(), result.wrist))
    side = hand.handshape.side
    contacts = ", ".join(rig_layout.bone_name(s, side) for s in result.contacts)
    with transaction.hand_write(hand, "Wrap", context):
        _key_poses(hand, poses, frame_start, frame_end)  # linear: each joint sweeps only what the closing checked
        hand[rig.DIP_PROPERTY] = False  # each bone closed on its own (SPEC 4)
        hand.update_tag()
        hs = hand.handshape
        hs.wrap_target = target.name
        hs.wrap_contacts = contacts
        hs.wrap_ratio = result.contact_ratio
        hs.wrap_penetration = result.max_penetration
        hs.wrap_message = "; ".join(result.warnings)
        context.scene.frame_set(frame_end)
    return result


# -- previews ---------------------------------------------------------------------------------

def render_preview(hand, target, filepath, views=("FRONT", "SIDE", "TOP"), context=None):
    """Workbench contact sheet (front, side, top) of the hand and target at the current frame."""
    from pathlib import Path

    from . import preview
    context = _context(context)
    _check_grasp_inputs(hand, target)
    order = [v for v in ("FRONT", "SIDE", "TOP") if v in set(views)]
    if not order:
        raise HandshapeError("Pick at least one view: FRONT, SIDE or TOP")
    path = Path(filepath)
    if path.suffix.lower() != ".png":
        raise HandshapeError(f"Preview file {filepath!r} must end in .png")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise HandshapeError(f"Cannot write the preview to {path}: {exc.strerror} ({exc.filename}): "
                             "pick another file") from None
    preview.render_grasp_preview(context, hand, target, str(path), order)
    return str(path)
