"""Test Grip (SPEC 11): does the hand's grasp hold its object? `api.test_grip` and the HOLD
ranking call this; the simulation is solver/hold_mujoco.py's (MuJoCo), the protocol solver/hold.py's.

The hand's skin capsules come from its current pose (or, for a planned candidate, from the
solver's kinematics at the candidate's pose, without posing the rig); a character's are the
solver's capsules of its hand model at the pose nearest its digits' (characters.grip_pose).
A capsule within hold.TOUCH of the object is a pad, pressed 1 mm along the line from its
axis to the nearest surface point.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import bpy
import numpy as np
from mathutils import Matrix, Vector
from mathutils.bvhtree import BVHTree

from .blender import pose, results, target as targets, transaction
from .errors import HandshapeError
from .solver.errors import WrapError
from .solver import DOF_NAMES, hold, hold_mujoco, kinematics, progress

AXIS_SAMPLES = 9  # points along a capsule's axis where its distance to the object is measured


def _world_mesh(target):
    matrix = np.array(target.matrix_world)
    verts, tris = targets.evaluated_triangles(target, bpy.context.evaluated_depsgraph_get(), matrix)
    return verts, tris


def _capsules(segments, bvh):
    """hold_mujoco.Capsule per (head, tail, radius) in world space, pads pressed."""
    out = []
    for head, tail, radius in segments:
        head, tail = np.asarray(head, float), np.asarray(tail, float)
        axis = head + np.linspace(0.0, 1.0, AXIS_SAMPLES)[:, None] * (tail - head)
        nearest = [bvh.find_nearest(Vector(p.tolist()))[0] for p in axis]
        press = None
        if all(n is not None for n in nearest):
            gap, inward = hold.pad_press(axis, np.array([tuple(n) for n in nearest]), radius)
            if gap <= hold.TOUCH:
                press = inward * (gap + hold.PRESS)  # from where it is to 1 mm inside
        out.append(hold_mujoco.Capsule(head, tail, float(radius), press))
    return out


def _to_world(hand, space):
    """(4x4, its scale) from the space a hand plans in to world: its armature space, or the
    inverse of `space` (4x4 from world, a similarity; a character's is the world itself)."""
    if space is None:
        return np.array(hand.matrix_world), targets.hand_scale_ok(hand)[1]
    to_world = np.linalg.inv(np.asarray(space, float))
    return to_world, abs(np.linalg.det(to_world[:3, :3])) ** (1 / 3)


def _mass_properties(hand, target, space=None):
    """(centre of mass in world space, volume) of the target's solid, measured where the hand
    plans (see _to_world)."""
    surface = targets.surface_for(hand, target, space=space)
    to_world, scale = _to_world(hand, space)
    centre = to_world @ np.append(surface.centre_of_mass, 1.0)
    return centre[:3], float(abs(surface.volume)) * scale ** 3


def friction_of(friction):
    """The friction a check simulates: `friction`, or the grasp settings' (Scene.handshape) when
    None; refused outside 0-5."""
    mu = bpy.context.scene.handshape.friction if friction is None else float(friction)
    if not (math.isfinite(mu) and 0.0 <= mu <= 5.0):
        raise HandshapeError(f"Friction {mu} is outside 0-5")
    return mu


def simulate_segments(hand, target, segments, friction, engine=None, keep_frames=False, space=None):
    """The physics check of skin segments [(head, tail, radius)] (world) holding `target`; the
    object's mass is measured in the hand's planning `space` (see _mass_properties); `engine`,
    the simulation's settings (hold_mujoco.Engine; None, the product's)."""
    try:
        import mujoco  # noqa: F401
    except ImportError as exc:
        raise HandshapeError(f"Test Grip runs in MuJoCo, which the extension's zip bundles, and it cannot be imported "
                             f"here ({exc}): install Handshape from its zip") from exc
    bpy.context.view_layer.update()  # world matrices of objects moved since the last update
    verts, tris = _world_mesh(target)
    bvh = BVHTree.FromPolygons([tuple(v) for v in verts], [tuple(t) for t in tris])
    centre, volume = _mass_properties(hand, target, space)
    capsules = _capsules(segments, bvh)  # none touching: the object falls, and the result says so
    return hold_mujoco.simulate(capsules, verts, tris, centre, volume, friction, engine or hold_mujoco.ENGINE,
                                keep_frames)


def placed_segments(model, angles, world, scale=1.0):
    """The solver's skin segments at `angles` with the hand frame at `world` (4x4, scaled by
    `scale`), in world space."""
    heads, tails, radii = kinematics.capsules(model, np.asarray(angles, float))
    world = np.asarray(world, float)
    place = lambda p: world[:3, :3] @ p + world[:3, 3]  # noqa: E731
    return [(place(h), place(t), r * scale) for h, t, r in zip(heads, tails, radii)]


def candidate_segments(hand, model, angles, wrist, space=None):
    """A planned pose's skin segments in world space, from the solver's kinematics; the plan
    made where the hand plans (see _to_world)."""
    to_world, scale = _to_world(hand, space)
    return placed_segments(model, angles, to_world @ np.asarray(wrist, float), scale)


@dataclass(frozen=True)
class Posed:
    """A hand as Test Grip simulates it: its skin segments [(head, tail, radius)] in world space,
    and its joint angles (radians) and wrist (4x4) in the space its candidates are stored in,
    `space` (4x4 from world; None: the hand's armature space), to tell whether it is posed as one."""
    segments: list
    angles: np.ndarray
    wrist: np.ndarray
    space: np.ndarray | None = None


def posed_now(hand) -> Posed:
    """A Handshape hand's current pose as Test Grip simulates it."""
    now = pose.angles(hand)
    return Posed(list(pose.segments(hand).values()), np.radians([now[d] for d in DOF_NAMES]),
                 np.array(pose.wrist(hand)))


def _key_motion(target, motions, context):
    """Key the six drops on the target after the current frame, back in place after each."""
    scene = context.scene
    rest = target.matrix_world.copy()
    frame = scene.frame_current
    channel = {"QUATERNION": "rotation_quaternion", "AXIS_ANGLE": "rotation_axis_angle"}.get(
        target.rotation_mode, "rotation_euler")

    def key(matrix, at):
        target.matrix_world = matrix
        for path in ("location", channel, "scale"):
            target.keyframe_insert(path, frame=at)

    key(rest, frame)
    for frames in motions:
        start = Matrix(frames[0].tolist())
        for k, m in enumerate(frames[1:], start=1):
            key(Matrix(m.tolist()) @ start.inverted() @ rest, frame + k)
        frame += len(frames)
        key(rest, frame)
    target.matrix_world = rest
    return frame


def check_grip(hand, target, friction, key_motion, context, posed=None):
    """api.test_grip once its inputs are checked: simulate the hand's current pose (`posed`, a
    Handshape hand's own by default) holding `target` (`.holds`, `.directions`: (displacement m,
    rotation deg) along +x, -x, +y, -y, +z, -z; friction None is the scene's), store the result
    (results.store_hold) with the active candidate when the hand is posed as it, else with the
    wrap of `target`, and key the six drops on `target` after the frame if asked."""
    mu = friction_of(friction)
    posed = posed_now(hand) if posed is None else posed
    result, motions = simulate_segments(hand, target, posed.segments, mu, keep_frames=key_motion, space=posed.space)
    with transaction.hand_write(hand, "Test Grip", context):
        results.store_hold(hand, target, result, posed.angles, posed.wrist)
        if key_motion:
            _key_motion(target, motions, context)
    return result


HOLD_SIMULATED = 3  # the HOLD ranking simulates this many of the best candidates by epsilon


def ranked_steps(hand, target, model, options, solve, space=None):
    """A plan's solve, `solve(options)`, ranked as `options` say: for the HOLD ranking the
    solver ranks by epsilon and the physics check (rank_by_hold) after it; a solve of steps."""
    hold = options.ranking == "HOLD"
    result = yield from progress.scaled(solve(replace(options, ranking="EPSILON") if hold else options),
                                        0.0, 0.85 if hold else 1.0)
    if hold:
        yield 0.85, "testing the grips"
        rank_by_hold(hand, target, model, result, options.friction, HOLD_SIMULATED, space)
    return result


def rank_by_hold(hand, target, model, plan, friction, simulated, space=None):
    """HOLD ranking: the best `simulated` valid candidates (in epsilon order) simulated, then
    valid first, most directions held, epsilon, u; the rest after them as they were. The plan
    is made where the hand plans (see _to_world)."""
    valid = [c for c in plan.candidates if c.valid][:simulated]
    for cand in valid:
        segments = candidate_segments(hand, model, cand.angles, cand.wrist, space)
        cand.metrics["hold"] = simulate_segments(hand, target, segments, friction, space=space)[0]
    tested = sorted(valid, key=lambda c: (-c.metrics["hold"].held_count, -c.metrics["epsilon"], c.metrics["u"]))
    simulated_ids = {id(c) for c in tested}  # candidates hold arrays: == would compare them
    plan.candidates = tested + [c for c in plan.candidates if id(c) not in simulated_ids]
    return plan


# The palm's other ways after the palm normal's, as (column of its start pose, sign): its own
# palm normal reversed, then the spread and the fingers' axes both ways.
BEST_HOLD_TURNS = ((1, -1.0), (2, 1.0), (2, -1.0), (0, 1.0), (0, -1.0))
BEST_HOLD_SIDES = ("along the palm normal", "from the far side", "along the object's spread",
                   "against the object's spread", "along the fingers' axis", "against the fingers' axis")


def best_hold_wrap_steps(hand, target, model, friction, wrap_along):
    """The Best Hold approach of the Wrap: the palm normal's wrap, `wrap_along(None)` (a solve
    returning a solver WrapResult; a direction gives the palm's travel in the hand's armature
    space), checked in the physics check; while the best so far drops the object, the palm
    comes along the other ways of the object's principal axes (the reverse first). Returns the
    wrap that holds in the most directions (the earliest of equals) and its HoldResult."""
    tries = len(BEST_HOLD_TURNS) + 1
    best = best_hold = axes = None
    for k in range(tries):
        direction = None if k == 0 else axes[:, BEST_HOLD_TURNS[k - 1][0]] * BEST_HOLD_TURNS[k - 1][1]
        try:
            result = yield from progress.scaled(wrap_along(direction), k / tries, (k + 0.8) / tries)
        except WrapError:
            if k == 0:
                raise
            continue  # from that side the hand would start inside the object
        if axes is None:
            axes = np.asarray(result.start_wrist, float)[:3, :3]  # the palm normal's: the object's principal axes
        yield (k + 0.8) / tries, "testing the grip"
        held = simulate_segments(hand, target, candidate_segments(hand, model, result.angles, result.wrist),
                                 friction)[0]
        if best_hold is None or held.held_count > best_hold.held_count:
            best, best_hold, side = result, held, BEST_HOLD_SIDES[k]
        if best_hold.holds:
            break
    best.notes.append(f"Best Hold: the palm came {side}, and the wrap holds in {best_hold.held_count} of 6 "
                      "directions in the physics check")
    return best, best_hold
