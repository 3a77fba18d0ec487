"""The physics check (SPEC 11) in Blender's own rigid body world (Bullet), in a scene of its own.

Nothing of the user's is touched: the skins and the object are copied into a temporary scene
(new meshes from world-space points), simulated there, and every data block the check made
(scene, objects, meshes, collections) is removed again, so the user's scene, and any rigid
body world of their own, stay exactly as they were. The protocol is solver/hold.py's.

Engine settings (ENGINE): 24 frames a second, 30 substeps a frame (720 Hz) and 30 solver
iterations. A pad spring of 3000 N/m on a 50 g pad oscillates at 245 rad/s: 0.34 rad a step,
well inside the explicit spring's stable range, and a falling object moves a fraction of a
millimetre a step. At 20 substeps the pads' locks, solved iteratively, let a box pinched
through its centre creep round by 17 degrees in a second; 40 gives the known cases the
outcomes 30 gives at 1.3 times the time. The stability check (tests/blender/test_physics.py) runs the known
cases at 60 substeps and iterations as well. Collision margins are 0.1 mm: Bullet's default
of 4 cm, made for metre-sized bodies, is larger than a fingertip. Skins collide as Bullet
capsules, the object as convex hulls of at most 64 vertices.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import bpy
import numpy as np
from mathutils import Matrix, Vector

from ..solver import hold
from ..solver.convex import convex_pieces
from ..solver.geometry import capsule_mesh

MARGIN = 1e-4           # metres, every collision shape's margin
FPS = 24
FRAMES = int(hold.SECONDS * FPS)
SETTLE_FRAMES = int(hold.SETTLE * FPS)
LAST_FRAME = SETTLE_FRAMES + FRAMES + 1
MAX_HULL_VERTICES = 64  # Bullet's hull tests walk every vertex: a 500-vertex UV sphere is 8x slower
# Collision collections: a body meets another only where they share one. The object is in all
# but the last; the fixed skins share the first; each pad has one of its own, so neither pads
# nor skins meet each other (neighbouring capsules overlap at every joint, and a pad pushed by
# its neighbour would fly off); the pads' anchor, in the last, meets nothing.
SKIN_LAYER, ANCHOR_LAYER = 0, 19
OBJECT_LAYERS = range(ANCHOR_LAYER)


@dataclass(frozen=True)
class Engine:
    substeps: int = 30
    iterations: int = 30


ENGINE = Engine()


@dataclass
class Capsule:
    head: np.ndarray        # world
    tail: np.ndarray
    radius: float
    press: np.ndarray | None = None   # world offset that presses it into the object, for a pad


def _matrix(m):
    return Matrix([list(map(float, row)) for row in m])


def _mesh_object(scene_collection, name, verts, faces):
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata([tuple(map(float, v)) for v in verts], [], [tuple(map(int, f)) for f in faces])
    obj = bpy.data.objects.new(name, mesh)
    scene_collection.objects.link(obj)
    return obj


class _Made:
    """Every data block created while it is open, removed on close (the user's stay)."""
    KINDS = ("scenes", "objects", "meshes", "collections", "actions")

    def __enter__(self):
        self.before = {k: {b.as_pointer() for b in getattr(bpy.data, k)} for k in self.KINDS}
        return self

    def __exit__(self, *exc):
        for kind in self.KINDS:
            data = getattr(bpy.data, kind)
            for block in [b for b in data if b.as_pointer() not in self.before[kind]]:
                data.remove(block)
        return False


class _World:
    """The temporary scene with its rigid body world."""

    def __init__(self, engine):
        self.scene = scene = bpy.data.scenes.new("Handshape Test Grip")
        self.bodies = bpy.data.collections.new("Handshape Test Grip bodies")
        self.springs = bpy.data.collections.new("Handshape Test Grip springs")
        for c in (self.bodies, self.springs):
            scene.collection.children.link(c)
        with bpy.context.temp_override(scene=scene):
            bpy.ops.rigidbody.world_add()
        world = scene.rigidbody_world
        world.collection, world.constraints = self.bodies, self.springs
        world.substeps_per_frame, world.solver_iterations = engine.substeps, engine.iterations
        scene.render.fps, scene.render.fps_base = FPS, 1.0
        scene.frame_start, scene.frame_end = 1, LAST_FRAME
        world.point_cache.frame_start, world.point_cache.frame_end = 1, LAST_FRAME
        scene.use_gravity = True

    def body(self, obj, kind, mass, friction, layers=(SKIN_LAYER,), shape="CAPSULE"):
        if obj.name not in self.bodies.objects:
            self.bodies.objects.link(obj)
        with bpy.context.temp_override(scene=self.scene, object=obj, active_object=obj, selected_objects=[obj]):
            bpy.ops.rigidbody.object_add(type=kind)
        rb = obj.rigid_body
        rb.collision_shape = shape
        rb.mass, rb.friction, rb.restitution = mass, friction, 0.0
        rb.use_margin, rb.collision_margin = True, MARGIN
        rb.use_deactivation = False
        rb.linear_damping = rb.angular_damping = 0.0
        rb.collision_collections = [i in layers for i in range(20)]
        return obj


def _capsule_object(world, name, capsule, offset):
    """A skin capsule along its object's local z, centred: Bullet's own capsule shape, which
    Blender fits to that box, collides exactly and far faster than a tessellated hull."""
    length = float(np.linalg.norm(capsule.tail - capsule.head))
    verts, faces = capsule_mesh(length, capsule.radius)  # along y from the origin, as a bone
    verts = np.column_stack([verts[:, 0], -verts[:, 2], verts[:, 1] - length / 2])
    axis = Vector((capsule.tail - capsule.head).tolist()).normalized()
    rotation = Vector((0.0, 0.0, 1.0)).rotation_difference(axis).to_matrix().to_4x4()
    obj = _mesh_object(world.bodies, name, verts, faces)
    centre = (capsule.head + capsule.tail) / 2 + offset
    obj.matrix_world = Matrix.Translation(Vector(centre.tolist())) @ rotation
    return obj


def _spring(world, anchor, pad, direction, location):
    """A spring along `direction` from the fixed anchor to the pad, locked across it."""
    empty = bpy.data.objects.new("Handshape pad spring", None)
    world.springs.objects.link(empty)
    rotation = Vector((1.0, 0.0, 0.0)).rotation_difference(Vector(direction.tolist())).to_matrix().to_4x4()
    empty.matrix_world = Matrix.Translation(Vector(location.tolist())) @ rotation
    return empty, anchor, pad


def _setup_springs(world, springs):
    # Linked to the constraints collection, an empty gets its constraint on the next
    # evaluation; the operator that adds one directly does not run outside a window.
    world.scene.frame_set(1)
    for empty, anchor, pad in springs:
        c = empty.rigid_body_constraint
        c.type = "GENERIC_SPRING"
        c.spring_type = "SPRING1"  # SPRING2 limits a stiffness it deems too high for the step
        c.object1, c.object2 = anchor, pad
        for axis in "xyz":
            setattr(c, f"use_limit_ang_{axis}", True)
            setattr(c, f"limit_ang_{axis}_lower", 0.0)
            setattr(c, f"limit_ang_{axis}_upper", 0.0)
        for axis in "yz":
            setattr(c, f"use_limit_lin_{axis}", True)
            setattr(c, f"limit_lin_{axis}_lower", 0.0)
            setattr(c, f"limit_lin_{axis}_upper", 0.0)
        c.use_spring_x, c.spring_stiffness_x, c.spring_damping_x = True, hold.PAD_STIFFNESS, 0.5


def _build(world, capsules, pieces, centre, mass, friction):
    """The skins (fixed, or springs for pads) and the object, its origin at its centre of mass."""
    anchor = world.body(_mesh_object(world.bodies, "Handshape anchor", *capsule_mesh(0.002, 0.001)),
                        "PASSIVE", 1.0, 1.0, (ANCHOR_LAYER,))
    springs = []
    for i, cap in enumerate(capsules):
        # Pressed past the two collision margins too, so the spring is compressed by the press.
        offset = np.zeros(3) if cap.press is None else cap.press * (1.0 + 2 * MARGIN / np.linalg.norm(cap.press))
        obj = _capsule_object(world, f"Handshape skin {i}", cap, offset)
        # Friction combines as a product in Bullet: skins at 1 leave the object's mu.
        if cap.press is None:
            world.body(obj, "PASSIVE", 1.0, 1.0)
        else:
            world.body(obj, "ACTIVE", hold.PAD_MASS, 1.0, (1 + len(springs) % (ANCHOR_LAYER - 1),))
            springs.append(_spring(world, anchor, obj, -cap.press / np.linalg.norm(cap.press),
                                   (cap.head + cap.tail) / 2 + offset))
    target = _object(world, pieces, centre, mass, friction)
    if springs:
        _setup_springs(world, springs)
    return target, [s[2] for s in springs]


def _farthest(points, count):
    """`count` of the points, each the farthest from those picked before (an even spread)."""
    picked = [int(np.argmax(np.linalg.norm(points - points.mean(axis=0), axis=1)))]
    distance = np.linalg.norm(points - points[picked[0]], axis=1)
    while len(picked) < count:
        picked.append(int(np.argmax(distance)))
        distance = np.minimum(distance, np.linalg.norm(points - points[picked[-1]], axis=1))
    return points[picked]


def _hull(points, centre):
    """(vertices relative to `centre`, triangles) of the convex hull of points."""
    from scipy.spatial import ConvexHull

    hull = ConvexHull(points)
    if len(hull.vertices) > MAX_HULL_VERTICES:
        hull = ConvexHull(_farthest(points[hull.vertices], MAX_HULL_VERTICES))
        points = hull.points
    index = np.full(len(points), -1)
    index[hull.vertices] = np.arange(len(hull.vertices))
    return points[hull.vertices] - centre, index[hull.simplices]


def _object(world, pieces, centre, mass, friction):
    """The free body: one hull, or a compound of one per convex piece."""
    hulls = [_hull(points, centre) for points in pieces]
    if len(hulls) == 1:
        obj = _mesh_object(world.bodies, "Handshape object", *hulls[0])
        obj.location = Vector(centre.tolist())
        return world.body(obj, "ACTIVE", mass, friction, OBJECT_LAYERS, "CONVEX_HULL")
    obj = _mesh_object(world.bodies, "Handshape object", *hulls[0])
    obj.location = Vector(centre.tolist())
    world.body(obj, "ACTIVE", mass, friction, OBJECT_LAYERS, shape="COMPOUND")
    for k, (verts, faces) in enumerate(hulls):
        child = _mesh_object(world.bodies, f"Handshape object part {k}", verts, faces)
        child.parent = obj
        world.body(child, "ACTIVE", mass / len(hulls), friction, OBJECT_LAYERS, "CONVEX_HULL")
    return obj


def _gravity(scene, direction):
    """No gravity while the pads settle the object, then `direction`'s (keyed on the scene)."""
    scene.animation_data_clear()
    for frame, g in ((1, 0.0), (SETTLE_FRAMES + 1, 0.0), (SETTLE_FRAMES + 2, hold.GRAVITY)):
        scene.gravity = tuple(g * d for d in direction)
        scene.keyframe_insert("gravity", frame=frame)


def _run(world, target, direction, keep_frames):
    """One direction: (the object's pose when gravity starts, its last pose, every pose from
    the first frame when `keep_frames`)."""
    scene, w = world.scene, world.scene.rigidbody_world
    _gravity(scene, direction)
    w.point_cache.frame_end = LAST_FRAME  # a change of the cache's range throws the last run away
    frames = []
    for frame in range(1, LAST_FRAME + 1):
        scene.frame_set(frame)
        now = np.array(target.matrix_world)
        if keep_frames:
            frames.append(now)
        if frame == SETTLE_FRAMES + 1:
            start = now
        elif frame > SETTLE_FRAMES + 1 and not keep_frames and hold.failed(*hold.pose_change(start, now)):
            break
    return start, now, frames


def simulate(capsules, verts, tris, centre, volume, friction, engine=ENGINE, keep_frames=False):
    """Run the six directions; returns (HoldResult, per direction the object's world matrices
    (centre of mass frames) when `keep_frames`)."""
    t0 = time.perf_counter()
    pieces = convex_pieces(verts, tris)
    results, motions = [], []
    with _Made():
        world = _World(engine)
        target, pads = _build(world, capsules, pieces, np.asarray(centre, float), hold.DENSITY * volume, friction)
        for direction in hold.DIRECTIONS:
            start, end, frames = _run(world, target, direction, keep_frames)
            results.append(hold.pose_change(start, end))
            motions.append(frames)
    return hold.HoldResult(results, friction, time.perf_counter() - t0, len(pads)), motions
