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


def cylinder(radius=0.0075, length=0.10, centre=CENTRE, segments=32):
    phi = np.pi / 2 - 2 * np.pi * np.arange(segments) / segments  # Blender's: from +y, clockwise
    ring = np.column_stack([np.cos(phi) * radius, np.sin(phi) * radius, np.zeros(segments)])
    return hull_mesh(np.vstack([ring + [0, 0, z] for z in (-length / 2, length / 2)]) + centre)


def net_wrench(points, forces, centre=CENTRE):
    """(net force, net torque about `centre`) of forces (n, 3) at points (n, 3)."""
    forces = np.asarray(forces, float)
    return forces.sum(axis=0), np.cross(np.asarray(points) - centre, forces).sum(axis=0)


NOMINAL = hold.PAD_STIFFNESS * hold.PRESS
THUMB_Z, FINGER_Z = 0.0, (-0.03, -0.01, 0.01, 0.03)


def thumb_and_fingers(radius=0.0075, thumb_z=THUMB_Z, finger_z=FINGER_Z):
    """A thumb's contact (point, inward normal) on +x of a rod along z, four fingers' on -x."""
    points = [CENTRE + [radius, 0, thumb_z]] + [CENTRE + [-radius, 0, z] for z in finger_z]
    return np.array(points), np.array([[-1.0, 0, 0]] + [[1.0, 0, 0]] * len(finger_z))


def test_a_thumb_against_four_fingers_squeezes_with_no_net_force_or_torque():
    points, normals = thumb_and_fingers()
    forces, _, balanced = hold.pad_forces(points, normals, CENTRE, 0.5)
    assert balanced and forces.mean() == pytest.approx(NOMINAL)
    # The thumb carries the four fingers' sum; their normal pushes alone balance.
    assert forces[0] == pytest.approx(forces[1:].sum()) and forces[1:] == pytest.approx(forces[0] / 4, rel=1e-4)
    force, torque = net_wrench(points, forces[:, None] * normals)
    assert np.abs(force).max() < 1e-6 and np.abs(torque).max() < 1e-8
    # Fingers off centre: the contact forces, friction included, still balance inside the cones.
    points, normals = thumb_and_fingers(thumb_z=0.005, finger_z=(-0.02, 0.0, 0.015, 0.035))
    forces, tangential, balanced = hold.pad_forces(points, normals, CENTRE, 0.5)
    assert balanced and forces.mean() == pytest.approx(NOMINAL)
    assert np.all((forces >= hold.PAD_FORCES[0] - 1e-9) & (forces <= hold.PAD_FORCES[1] + 1e-9))
    force, torque = net_wrench(points, forces[:, None] * normals + tangential)
    assert np.abs(force).max() < 1e-6 and np.abs(torque).max() < 1e-8
    assert np.all(np.linalg.norm(tangential, axis=1) <= 0.5 * forces + 1e-9)
    assert np.abs(np.einsum("ij,ij->i", tangential, normals)).max() < 1e-9


def test_an_antipodal_pair_squeezes_equally_and_one_pad_or_no_closure_nominally():
    forces, _, balanced = hold.pad_forces([CENTRE + [0.02, 0.01, 0], CENTRE - [0.02, -0.01, 0]],
                                          [[-1.0, 0, 0], [1.0, 0, 0]], CENTRE, 0.5)
    assert balanced and forces == pytest.approx([NOMINAL, NOMINAL])
    one_pad = ([CENTRE + [0.02, 0, 0]], [[-1.0, 0, 0]])
    adjacent_faces = ([CENTRE + [0.02, 0, 0], CENTRE + [0, 0.03, 0]], [[-1.0, 0, 0], [0, -1.0, 0]])
    for points, normals in (one_pad, adjacent_faces):
        forces, tangential, balanced = hold.pad_forces(points, normals, CENTRE, 0.5)
        assert not balanced and tangential is None and forces == pytest.approx([NOMINAL] * len(points))


# The hand's skins (head, tail, radius, mm from the rod's centre; whether a pad) in the
# FIVE_FINGER grasp benchmarks/physics.py plans on its thin cylinder (15 mm x 10 cm).
FIVE_ON_A_ROD = [
    ((-82.21, -2.24, -42.09), (-42.95, 18.92, -25.18), 12.00, False),
    ((-42.95, 18.92, -25.18), (-13.96, 20.26, -10.59), 10.50, False),
    ((-13.96, 20.26, -10.59), (5.94, 16.13, 0.17), 9.50, True),
    ((-89.76, 18.72, -57.61), (-71.04, -39.15, -22.06), 14.00, False),
    ((-71.04, -39.15, -22.06), (-42.25, -25.78, 4.56), 9.50, False),
    ((-42.25, -25.78, 4.56), (-23.80, -15.24, 20.87), 8.50, False),
    ((-23.80, -15.24, 20.87), (-12.64, -8.07, 30.42), 7.50, True),
    ((-82.28, 17.86, -66.18), (-57.02, -40.61, -38.25), 14.00, False),
    ((-57.02, -40.61, -38.25), (-22.30, -30.52, -8.93), 9.50, False),
    ((-22.30, -30.52, -8.93), (-0.85, -19.04, 8.66), 8.50, False),
    ((-0.85, -19.04, 8.66), (11.83, -9.98, 18.83), 7.50, True),
    ((-75.42, 17.07, -74.02), (-46.41, -38.03, -54.29), 14.00, False),
    ((-46.41, -38.03, -54.29), (-12.39, -32.24, -30.03), 9.50, False),
    ((-12.39, -32.24, -30.03), (6.89, -16.73, -14.76), 8.50, False),
    ((6.89, -16.73, -14.76), (16.08, -2.94, -6.70), 7.50, True),
    ((-69.19, 16.36, -81.16), (-35.55, -38.21, -67.81), 14.00, False),
    ((-35.55, -38.21, -67.81), (-5.20, -40.70, -55.93), 8.00, False),
    ((-5.20, -40.70, -55.93), (5.88, -27.23, -45.13), 7.20, False),
    ((5.88, -27.23, -45.13), (6.45, -12.43, -38.24), 6.50, True),
]


def rod_skins(radius):
    """FIVE_ON_A_ROD as Test Grip presses them (grip.py): a pad 1 mm past the rod's surface
    along the line from its axis to the nearest surface point."""
    out = []
    for head, tail, size, is_pad in FIVE_ON_A_ROD:
        head, tail, size = CENTRE + np.array(head) / 1000, CENTRE + np.array(tail) / 1000, size / 1000
        press = None
        if is_pad:
            axis = head + np.linspace(0.0, 1.0, 9)[:, None] * (tail - head)
            local = axis - CENTRE
            nearest = CENTRE + local * np.column_stack([radius / np.hypot(*local[:, :2].T)] * 2 + [np.ones(9)])
            gap, inward = hold.pad_press(axis, nearest, size)
            press = inward * (gap + hold.PRESS)
        out.append(hm.Capsule(head, tail, size, press))
    return out


def test_balanced_pads_hold_a_thin_rod_that_equal_pads_squeeze_out(monkeypatch):
    """The benchmark's five-finger grasp of a 15 mm rod: each pad's spring is N_i / PRESS and
    the rod holds; with five equal 3 N springs it turns out of the hand before gravity acts."""
    skins, rod, volume = rod_skins(0.0075), cylinder(segments=64), np.pi * 0.0075 ** 2 * 0.10
    model, count = hm.build(skins, convex_pieces(*rod), *rod, CENTRE, volume, 0.5)
    normals = [c.press / np.linalg.norm(c.press) for c in skins if c.press is not None]
    forces, _, balanced = hold.pad_forces(hm.pad_contacts(model, count), normals, CENTRE, 0.5)
    assert count == 5 and balanced and model.jnt_stiffness[1:] == pytest.approx(forces / hold.PRESS)
    assert forces.mean() == pytest.approx(NOMINAL) and np.ptp(forces) > 1.0
    assert simulate(skins, rod, volume, 0.5, hm.ENGINE).holds
    monkeypatch.setattr(hold, "pad_forces", lambda points, *_: (np.full(len(points), NOMINAL), None, False))
    assert simulate(skins, rod, volume, 0.5, hm.ENGINE).held_count <= 2
