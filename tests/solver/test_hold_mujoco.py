"""The MuJoCo physics check (solver/hold_mujoco.py) without Blender: the known outcomes of
tests/blender/test_physics.py on meshes of its own, at two timesteps, and what the model is
made of (the object's inertia, the pads' squeeze, the soft-finger torsion)."""
import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

from handshape_addon.solver import hold, hold_mujoco as hm, quality  # noqa: E402
from handshape_addon.solver.convex import convex_pieces  # noqa: E402

PAD = 0.008
CENTRE = np.array([0.3, 0.05, 0.0])
ENGINES = [hm.ENGINE, hm.Engine(timestep=1e-3)]


def hull_mesh(points):
    """(points, their hull's triangles wound outward)."""
    from scipy.spatial import ConvexHull

    points = np.asarray(points, float)
    hull = ConvexHull(points)
    tris = hull.simplices.copy()
    normals = np.cross(points[tris[:, 1]] - points[tris[:, 0]], points[tris[:, 2]] - points[tris[:, 0]])
    flip = np.einsum("ij,ij->i", normals, hull.equations[:, :3]) < 0
    tris[flip] = tris[flip][:, ::-1]
    return points, tris


def box(dims=(0.04, 0.06, 0.08), centre=CENTRE):
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
    return hull_mesh(corners * np.asarray(dims) / 2 + centre)


def sphere(radius=0.025, centre=CENTRE, rings=16, segments=32):
    theta = np.pi * np.arange(1, rings) / rings
    phi = 2 * np.pi * np.arange(segments) / segments
    t, p = np.meshgrid(theta, phi)
    points = np.column_stack([np.sin(t).ravel() * np.cos(p).ravel(), np.sin(t).ravel() * np.sin(p).ravel(),
                              np.cos(t).ravel()])
    return hull_mesh(np.vstack([points, [[0, 0, 1], [0, 0, -1]]]) * radius + centre)


def skin(point, inward=None, axis=(0.0, 0.0, 1.0), length=0.02):
    """A test capsule; a pad pressed 1 mm along `inward` when given."""
    point, half = np.asarray(point, float), np.asarray(axis, float) * length / 2
    press = None if inward is None else np.asarray(inward, float) * hold.PRESS
    return hm.Capsule(point - half, point + half, PAD, press)


def simulate(skins, mesh, volume, friction, engine):
    return hm.simulate(skins, *mesh, CENTRE, volume, friction, engine)[0]


BOX_VOLUME = 0.04 * 0.06 * 0.08
PINCH = [skin(CENTRE + [0.02 + PAD, 0, 0], [-1, 0, 0]), skin(CENTRE - [0.02 + PAD, 0, 0], [1, 0, 0])]


@pytest.mark.parametrize("engine", ENGINES, ids=["2ms", "1ms"])
def test_known_outcomes(engine):
    held = simulate(PINCH, box(), BOX_VOLUME, 0.5, engine)
    assert held.holds and held.pads == 2, held.directions
    slipping = simulate(PINCH, box(), BOX_VOLUME, 0.05, engine)
    assert slipping.held == [True, True, False, False, False, False], slipping.directions
    adjacent = [skin(CENTRE + [0.02 + PAD, 0, 0], [-1, 0, 0]), skin(CENTRE + [0, 0.03 + PAD, 0], [0, -1, 0])]
    assert simulate(adjacent, box(), BOX_VOLUME, 0.5, engine).held_count <= 2
    open_hand = simulate([skin(CENTRE + [0.06, 0.06, 0])], box(), BOX_VOLUME, 0.5, engine)
    assert open_hand.pads == 0 and all(shift >= hold.MAX_SHIFT for shift, _ in open_hand.directions)
    rim = [np.array([np.cos(a), np.sin(a), 0.0]) for a in np.radians([90.0, 210.0, 330.0])]
    tripod = [skin(CENTRE + (0.025 + PAD) * r, -r) for r in rim]
    assert simulate(tripod, sphere(), 4 / 3 * np.pi * 0.025 ** 3, 0.5, engine).holds


def test_the_object_has_its_solids_inertia():
    verts, tris = box()
    volume, inertia = hm.solid_inertia(verts, tris, CENTRE)
    assert volume == pytest.approx(BOX_VOLUME)
    a, b, c = 0.04, 0.06, 0.08
    assert np.diag(inertia) == pytest.approx(BOX_VOLUME / 12 * np.array([b * b + c * c, a * a + c * c, a * a + b * b]))
    assert np.abs(inertia - np.diag(np.diag(inertia))).max() < 1e-12
    # A mesh that does not enclose its solid (here the box's faces wound inward): its pieces'.
    grid_volume, grid_inertia = hm.pieces_inertia(convex_pieces(verts, tris[:, ::-1]), CENTRE)
    assert grid_volume == pytest.approx(BOX_VOLUME, rel=1e-6)
    assert grid_inertia == pytest.approx(inertia, rel=0.01, abs=1e-12)
    model, _ = hm.build([], convex_pieces(verts, tris), verts, tris[:, ::-1], CENTRE, BOX_VOLUME, 0.5)
    assert model.body_mass[1] == pytest.approx(hold.DENSITY * BOX_VOLUME)
    assert sorted(model.body_inertia[1]) == pytest.approx(sorted(np.diag(inertia) * hold.DENSITY), rel=0.01)


def test_pads_squeeze_with_their_spring_and_twist_with_the_soft_finger_torsion():
    model, pads = hm.build(PINCH, convex_pieces(*box()), *box(), CENTRE, BOX_VOLUME, 0.5)
    data = mujoco.MjData(model)
    for _ in range(250):
        mujoco.mj_step(model, data)
    force, normal = np.zeros(6), 0.0
    for k in range(data.ncon):
        mujoco.mj_contactForce(model, data, k, force)
        normal += force[0]
    # Two pads, each squeezing with PAD_STIFFNESS x (PRESS less the little the contact yields).
    assert pads == 2 and normal / 2 == pytest.approx(hold.PAD_STIFFNESS * hold.PRESS, rel=0.05)
    assert hm.torsion_length(0.5, PAD) == pytest.approx(quality.torsional_coefficient(0.5))
    assert model.geom_friction[model.geom_priority > 0][:, 1] == pytest.approx(quality.torsional_coefficient(0.5))


def test_a_pinch_slides_where_coulomb_says():
    """Two pads squeezing with about 2.9 N each hold the box's 0.94 N along their faces from
    mu = W / (2 f_n) = 0.16 on, and not below it."""
    slides = simulate(PINCH, box(), BOX_VOLUME, 0.13, hm.ENGINE)
    assert all(shift >= hold.MAX_SHIFT for shift, _ in slides.directions[2:]), slides.directions
    assert simulate(PINCH, box(), BOX_VOLUME, 0.2, hm.ENGINE).holds


def test_a_bar_turns_where_the_soft_finger_torsion_says():
    """Two round pads (point contacts) pinch a 2 x 2 x 16 cm bar at L from its centre: gravity
    across the bar turns it about the pads' line once W L exceeds the pads' torsion 2 gamma f_n,
    at L = 21 mm for mu = 0.5."""
    dims = (0.02, 0.02, 0.16)

    def pinch_at(offset):
        return [hm.Capsule(CENTRE + [side * (0.01 + PAD), 0.0, offset], CENTRE + [side * (0.01 + PAD), 0.0, offset],
                           PAD, np.array([-side * hold.PRESS, 0.0, 0.0])) for side in (1, -1)]

    near = simulate(pinch_at(0.012), box(dims), float(np.prod(dims)), 0.5, hm.ENGINE)
    assert near.holds, near.directions
    far = simulate(pinch_at(0.032), box(dims), float(np.prod(dims)), 0.5, hm.ENGINE)
    assert far.held == [True, True, False, False, True, True], far.directions
    assert all(turn >= hold.MAX_TURN for _, turn in far.directions[2:4])
