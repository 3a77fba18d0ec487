"""The physics check (SPEC 11) in MuJoCo, without Blender: only numpy, scipy and mujoco
(bundled with the extension: mujoco-core, its one compiled wheel per platform) are imported.
Blender's own rigid body world (Bullet) was the engine before: its contacts are points with
no torsional friction, so a pinch turned about the line between its pads, and its iterative
joint locks let the object creep; it held 4 of the 31 benchmark grasps that MuJoCo holds 29 of.

Bodies. The object is one free body at its centre of mass, of mass DENSITY x volume and
the inertia of its solid (from its closed triangles), collided as its convex pieces
(convex.convex_pieces), one mesh geom each, which MuJoCo collides as its hull. A skin that
does not touch is a capsule fixed in the world. A touching skin (a pad, Capsule.press set)
is a capsule on a body of PAD_MASS with one slide joint along its press direction: it starts
touching the surface and the joint's spring has its rest position hold.PRESS further in, so
it squeezes with its stiffness x 1 mm whatever the engine's settings. The stiffnesses are the
balanced squeeze's (balance_pads, hold.pad_forces): each pad's normal force N_i of a set with
zero net force and torque on the object about its centre of mass, from where the pad touches
(MuJoCo's own distance to the object's pieces) and its press direction, mean
hold.PAD_STIFFNESS x PRESS (3 N); equal 3 N when no such set exists. The pads'
springs are critically damped (the fingertip pulp is a heavily damped, viscoelastic
material: Pawluk and Howe 1999), and the hand carries its own fingers' weight (gravcomp):
gravity acts on the object only. Skins meet the object only, never each other.

Contacts. condim 4: sliding friction mu (from the grasp settings) and torsional friction,
the friction over a soft pad's contact patch. MuJoCo's friction[1] is a length, the largest
torque about the normal per newton of normal force: the torsional coefficient of a
Hertzian patch with Coulomb friction over it (Johnson, Contact Mechanics, eq. 7.25;
solver/quality.py's soft-finger epsilon), gamma = 3 pi / 16 * mu * a, the patch radius
a = sqrt(2 R PRESS) of each skin's own radius R (4 mm for an 8 mm fingertip). No rolling
friction (condim 6): a pad's resistance to rolling is what its patch's other contacts give,
and GraspIt!'s soft finger has none. The skins' geoms have the higher priority, so their
friction is the contact's (MuJoCo would otherwise take the larger of the two).

Engine (ENGINE). Elliptic friction cones: the soft-finger limit surface is an ellipsoid in
(tangential force, torsion) (Howe and Cutkosky 1996; Ciocarlie et al. 2007), which MuJoCo's
elliptic cone is exactly, where a pyramid is a polytope inside it (with pyramids 7 of 9
benchmark pinches held, 9 with ellipses). Newton's solver (the one for elliptic cones) to a
tolerance of 1e-10, and the implicitfast integrator, damping implicit. A 2 ms step: the pad
spring's 245 rad/s is 0.49 rad a step, inside the explicit spring's stable 2; the benchmark
holds the same grasps at 2, 1 and 0.5 ms, and the known cases are tested at 2 and 1 ms.
Contacts are stiff, their solref time constant CONTACT_TIME fixed (not tied to the step, so
a finer step simulates the same contact) at twice the step, MuJoCo's smallest advised: the
pads' springs are the compliance, not the contact. MuJoCo's friction is soft too: inside the
cone, a contact lets the bodies slide at a speed that grows with the force it carries, a
creep Coulomb friction does not have (without noslip, a pinch turns at up to 15 degrees a
second). The noslip solver (Engine.noslip iterations) removes that creep after each
step, so what slips is what Coulomb's law lets slip (5, 20 and 50 iterations hold the same
benchmark grasps).

Measured (benchmarks/physics.py, friction 0.5; Bullet on the same planned poses before it was
replaced): held in all six directions, Bullet / MuJoCo: PINCH 0/9 / 9/9, TRIPOD 1/9 / 9/9,
FIVE_FINGER 3/9 / 8/9, LATERAL 0/4 / 3/4, WRAP 6/6 / 6/6. With --corpus, equal 3 N pads /
balanced pads: PINCH 20/21 / 20/21, TRIPOD 19/21 / 21/21, FIVE_FINGER 20/21 / 21/21, LATERAL
11/12 / 11/12, WRAP 18/18 / 18/18; none that held slips. Balancing holds the thin cylinder that
five equal springs turned out of the hand in the settle (83 degrees), a cone's tripod and a
tripod of a six-hull soup. What still slips: a cone pinched near its tip (-z), and a
lateral pinch at the end of a box (3 cm from its centre of mass) whose weight
needs 10-20 N pad forces. A box pinched with 2.9 N a pad slides below mu = 0.16, as Coulomb
says; a bar pinched by two point pads turns beyond 2 gamma f_n / W (tests/solver).
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from . import hold, quality
from .convex import convex_pieces

CONTACT_TIME = 0.004         # s, contacts' solref time constant: two of ENGINE's steps
OBJECT, SKIN = 1, 2          # contact bits: a skin meets the object only
VOLUME_MATCH = 0.1           # a mesh enclosing its solid's volume within this fraction has its own inertia
GRID_CELLS = 24              # else its convex pieces' union is sampled on a grid of this many cells a side
PAD_REACH = 0.01             # metres: a pad's nearest object piece is looked for this far
FPS = 24                     # how often the object's pose is looked at (and kept, for keying)


@dataclass(frozen=True)
class Engine:
    timestep: float = 2e-3
    noslip: int = 20             # noslip iterations (0: off)
    condim: int = 4              # 4: sliding and torsional friction; 6: rolling too; 3: sliding only
    impratio: float = 1.0
    cone: str = "ELLIPTIC"


ENGINE = Engine()


@dataclass
class Capsule:
    head: np.ndarray        # world
    tail: np.ndarray
    radius: float
    press: np.ndarray | None = None   # world offset that presses it into the object, for a pad


def torsion_length(mu, radius):
    """MuJoCo's friction[1] of a skin of `radius`: the soft-finger epsilon's torsional
    coefficient for the patch of that skin pressed PRESS, a = sqrt(2 R PRESS)."""
    return quality.torsional_coefficient(mu, np.sqrt(2.0 * radius * hold.PRESS))


def solid_inertia(verts, tris, centre):
    """(volume, inertia tensor per unit density about `centre`) of a closed triangle mesh
    (signed tetrahedra from `centre`); volume <= 0 when the mesh does not close."""
    v = np.asarray(verts, float) - centre
    a, b, c = (v[np.asarray(tris)[:, k]] for k in range(3))
    det = np.einsum("ij,ij->i", a, np.cross(b, c))
    volume = det.sum() / 6.0
    # Second moments of each tetrahedron (0, a, b, c): det/120 (sum x_i x_j + sum_k x_k x_k).
    s = a + b + c
    second = (np.einsum("n,ni,nj->ij", det, s, s) + np.einsum("n,ni,nj->ij", det, a, a)
              + np.einsum("n,ni,nj->ij", det, b, b) + np.einsum("n,ni,nj->ij", det, c, c)) / 120.0
    inertia = np.trace(second) * np.eye(3) - second
    return float(volume), inertia


def pieces_inertia(pieces, centre, cells=GRID_CELLS):
    """(volume, inertia per unit density about `centre`) of the union of the pieces' hulls, from
    the centres of a cells^3 grid over their bounds inside any of them."""
    from scipy.spatial import ConvexHull

    points = np.vstack(pieces)
    low, high = points.min(axis=0), points.max(axis=0)
    step = (high - low) / cells
    axes = [low[k] + step[k] * (np.arange(cells) + 0.5) for k in range(3)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    inside = np.zeros(len(grid), bool)
    for piece in pieces:
        planes = ConvexHull(piece).equations
        inside |= np.all(grid @ planes[:, :3].T + planes[:, 3] <= 0, axis=1)
    r = grid[inside] - centre
    cell = float(np.prod(step))
    second = r.T @ r * cell
    return cell * inside.sum(), np.trace(second) * np.eye(3) - second


def _inertia(verts, tris, pieces, centre, mass, volume):
    """The object's inertia about its centre of mass, for its `mass`: its closed mesh's, or when
    the mesh does not enclose its solid's `volume` (open, flipped, overlapping parts) that of
    the union of the convex pieces it collides as."""
    own, inertia = solid_inertia(verts, tris, centre)
    if not abs(own - volume) <= VOLUME_MATCH * volume or np.any(np.linalg.eigvalsh(inertia) <= 0):
        own, inertia = pieces_inertia(pieces, centre)
    return inertia * mass / own


def _quat_z_to(axis):
    """Unit quaternion (w, x, y, z) turning +z onto `axis`."""
    z = np.array([0.0, 0.0, 1.0])
    axis = axis / np.linalg.norm(axis)
    c = float(z @ axis)
    if c < -1.0 + 1e-12:
        return np.array([0.0, 1.0, 0.0, 0.0])
    q = np.concatenate([[1.0 + c], np.cross(z, axis)])
    return q / np.linalg.norm(q)


def _skin_geom(body, capsule, centre, mu, condim):
    import mujoco

    g = body.add_geom()
    g.type = mujoco.mjtGeom.mjGEOM_CAPSULE
    half = float(np.linalg.norm(capsule.tail - capsule.head)) / 2
    g.size = [capsule.radius, max(half, 1e-6), 0.0]
    g.pos = centre
    g.quat = _quat_z_to(capsule.tail - capsule.head) if half > 1e-9 else [1.0, 0.0, 0.0, 0.0]
    g.contype, g.conaffinity = SKIN, OBJECT
    g.condim, g.priority = condim, 1
    g.friction = [mu, torsion_length(mu, capsule.radius) if condim >= 4 else 0.0, 0.0]
    g.solref = [CONTACT_TIME, 1.0]
    return g


def build(capsules, pieces, verts, tris, centre, volume, friction, engine=ENGINE):
    """(MjModel of the check, how many pads): the object (body 1) of hold.DENSITY x `volume`,
    its skins and pads."""
    import mujoco

    spec = mujoco.MjSpec()
    spec.modelname = "handshape_test_grip"
    o = spec.option
    o.timestep = engine.timestep
    o.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    o.cone = getattr(mujoco.mjtCone, f"mjCONE_{engine.cone}")
    o.solver = mujoco.mjtSolver.mjSOL_NEWTON
    o.tolerance, o.iterations, o.ls_iterations = 1e-10, 100, 50
    o.noslip_iterations, o.impratio = engine.noslip, engine.impratio
    o.gravity = [0.0, 0.0, 0.0]
    spec.compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE

    obj = spec.worldbody.add_body()
    obj.name, obj.pos = "object", centre
    obj.add_freejoint()
    obj.explicitinertial = True
    obj.mass = mass = hold.DENSITY * volume
    inertia = _inertia(verts, tris, pieces, centre, mass, volume)
    obj.fullinertia = [inertia[0, 0], inertia[1, 1], inertia[2, 2], inertia[0, 1], inertia[0, 2], inertia[1, 2]]
    obj.ipos = [0.0, 0.0, 0.0]
    for k, points in enumerate(pieces):
        mesh = spec.add_mesh()
        mesh.name = f"piece{k}"
        mesh.uservert = (np.asarray(points, float) - centre).ravel()
        g = obj.add_geom()
        g.type, g.meshname = mujoco.mjtGeom.mjGEOM_MESH, mesh.name
        g.contype, g.conaffinity = OBJECT, SKIN
        g.condim = engine.condim
        g.friction = [friction, 0.0, 0.0]
        g.solref = [CONTACT_TIME, 1.0]

    damping = 2.0 * np.sqrt(hold.PAD_STIFFNESS * hold.PAD_MASS)  # critical
    inwards = []
    for cap in capsules:
        middle = (cap.head + cap.tail) / 2
        if cap.press is None:
            _skin_geom(spec.worldbody, cap, middle, friction, engine.condim)
            continue
        press = np.asarray(cap.press, float)
        inward = press / np.linalg.norm(press)
        touching = middle + press - inward * hold.PRESS  # where it meets the surface
        pad = spec.worldbody.add_body()
        pad.name, pad.pos = f"pad{len(inwards)}", touching
        pad.gravcomp = 1.0
        pad.explicitinertial = True
        pad.mass = hold.PAD_MASS
        pad.inertia = [1e-6, 1e-6, 1e-6]
        j = pad.add_joint()
        j.name, j.type, j.axis = f"pad{len(inwards)}", mujoco.mjtJoint.mjJNT_SLIDE, inward
        j.springref = hold.PRESS
        j.stiffness = [hold.PAD_STIFFNESS, 0.0, 0.0]  # linear (the other two: nonlinear terms)
        j.damping = [damping, 0.0, 0.0]
        _skin_geom(pad, cap, [0.0, 0.0, 0.0], friction, engine.condim).name = f"pad{len(inwards)}"
        inwards.append(inward)
    model = spec.compile()
    if inwards:
        balance_pads(model, np.array(inwards), friction)
    return model, len(inwards)


def pad_contacts(model, count):
    """Per pad (geoms and joints named pad0, pad1, ...), where it touches the object at rest:
    the middle of the shortest segment from its capsule to the nearest of the object's pieces
    (MuJoCo's own distance, to the hull each piece collides as), world space; its capsule's
    centre when no piece is within PAD_REACH."""
    import mujoco

    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    pieces = [g for g in range(model.ngeom) if model.geom_bodyid[g] == 1]
    fromto, points = np.zeros(6), []
    for k in range(count):
        geom = model.geom(f"pad{k}").id
        best, point = np.inf, data.geom_xpos[geom].copy()
        for piece in pieces:
            distance = mujoco.mj_geomDistance(model, data, geom, piece, PAD_REACH, fromto)
            if distance < min(best, PAD_REACH):
                best, point = distance, (fromto[:3] + fromto[3:]) / 2
        points.append(point)
    return np.array(points)


def balance_pads(model, inwards, friction):
    """Give each pad's spring the stiffness of its share of the balanced squeeze
    (hold.pad_forces: normal forces N_i with zero net force and torque on the object, mean
    PAD_STIFFNESS x PRESS), N_i / PRESS, critically damped; equal springs when no balanced set
    exists (one pad, or not force closure). Returns the normal forces."""
    forces, _, _ = hold.pad_forces(pad_contacts(model, len(inwards)), inwards, model.body_pos[1].copy(), friction)
    for k, force in enumerate(forces):
        joint = model.joint(f"pad{k}")
        stiffness = force / hold.PRESS
        model.jnt_stiffness[joint.id] = stiffness
        model.dof_damping[model.jnt_dofadr[joint.id]] = 2.0 * np.sqrt(stiffness * hold.PAD_MASS)
    return forces


def _pose(data):
    m = np.eye(4)
    m[:3, :3] = data.xmat[1].reshape(3, 3)
    m[:3, 3] = data.xpos[1]
    return m


def _run(model, data, steps, frame_every, keep, check_from=None):
    """Step `steps` times; the object's pose every `frame_every` steps into `keep` (a list or
    None); stops early once it has failed against `check_from` (a pose) when not keeping."""
    import mujoco

    for k in range(1, steps + 1):
        mujoco.mj_step(model, data)
        if k % frame_every == 0:
            now = _pose(data)
            if keep is not None:
                keep.append(now)
            elif check_from is not None and hold.failed(*hold.pose_change(check_from, now)):
                return now
    return _pose(data)


def simulate(capsules, verts, tris, centre, volume, friction, engine=ENGINE, keep_frames=False):
    """Run the six directions; returns (hold.HoldResult, per direction the object's world
    matrices (centre of mass frames, FPS a second, the settle first) when `keep_frames`)."""
    import mujoco

    t0 = time.perf_counter()
    centre = np.asarray(centre, float)
    capsules = [Capsule(np.asarray(c.head, float), np.asarray(c.tail, float), float(c.radius),
                        None if c.press is None else np.asarray(c.press, float)) for c in capsules]
    pieces = convex_pieces(verts, tris)
    model, pads = build(capsules, pieces, verts, tris, centre, volume, friction, engine)
    data = mujoco.MjData(model)
    frame_every = max(1, int(round(1.0 / (FPS * engine.timestep))))
    mujoco.mj_forward(model, data)
    settle_frames = [_pose(data)] if keep_frames else None
    start = _run(model, data, int(round(hold.SETTLE / engine.timestep)), frame_every, settle_frames)
    settled = mujoco.MjData(model)
    mujoco.mj_copyData(settled, model, data)
    results, motions = [], []
    for direction in hold.DIRECTIONS:
        mujoco.mj_copyData(data, model, settled)
        model.opt.gravity[:] = hold.GRAVITY * np.asarray(direction)
        frames = list(settle_frames) if keep_frames else None
        end = _run(model, data, int(round(hold.SECONDS / engine.timestep)), frame_every, frames, start)
        results.append(hold.pose_change(start, end))
        motions.append(frames or [])
    return hold.HoldResult(results, friction, time.perf_counter() - t0, pads), motions
