"""The messy-mesh corpus (issue 11), one or two meshes per family, measured independently.

Three kinds of check:
- the mesh is what its family says (ray parity per part, edge counts, winding, ray casts),
  whatever the planner does;
- planning changes nothing in the scene, and a valid precision grasp, posed, meets the
  target: each contact bone's skin within 1 mm of the surface (BVH nearest), no skin sample
  deeper than 1 mm inside the union of the mesh's parts (ray parity per part, never face
  normals); a wrap leaves no skin sample deeper than 0.5 mm;
- the grasp is found (precision valid, wrap good) for every family; a known failure is a
  strict xfail with its reason, so that its fix shows.
Plans are kept per (case, grasp) for the module: the same deterministic scene is rebuilt for
each test, so a second test of a case does not plan again.
"""
import math
import sys
from pathlib import Path

import numpy as np
import pytest
from mathutils import Vector

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
import corpus_measure as measure  # noqa: E402
import corpus_meshes  # noqa: E402
from blender_helpers import scene_state  # noqa: E402

from handshape_addon import api as hs  # noqa: E402
from handshape_addon.errors import HandshapeError  # noqa: E402
from handshape_addon.solver import DOF_NAMES, load_model, progress  # noqa: E402

CASES = {c.name: c for c in corpus_meshes.cases()}
SKIN_TESSELLATION = 0.25e-3
# One mesh per family and the grasp it is planned with; xfail: what fails there today.
GRASPED = {
    "soup": ("soup/5-hulls-1", "TRIPOD"), "duplicate": ("duplicate/box-twice-0", "PINCH"),
    "shell": ("shell/cup-0", "TRIPOD"), "open": ("open/box-missing-face-0", "PINCH"),
    "flipped": ("flipped/box-all-0", "PINCH"), "nonmanifold": ("nonmanifold/boxes-edge-0", "TRIPOD"),
    "noisy": ("noisy/sphere-noise-0", "TRIPOD"), "gear": ("gear/spur-12-0", "PINCH"),
    "taper": ("taper/cone-0", "TRIPOD"), "ring": ("ring/mug-0", "TRIPOD"), "tiny": ("tiny/box-bumps-1", "PINCH"),
    "reimport": ("reimport/stl-flipped-box-all-0", "PINCH"),
}
PRECISION_FAILS_TODAY = {}
WRAP_FAILS_TODAY = {}
_plans = {}


def build(name):
    hand = hs.add_hand()
    obj = CASES[name].build()
    return hand, obj, measure.Solid(*measure.evaluated_mesh(obj))


def planned(name, grasp, hand, obj):
    """The plan of a case (kept for the module: the scene it is made in is always the same)."""
    if (name, grasp) not in _plans:
        try:
            _plans[name, grasp] = hs.plan(hand, obj, grasp=grasp)
        except HandshapeError as exc:  # a refusal is a result too
            _plans[name, grasp] = exc
    return _plans[name, grasp]


def xfail_where(fails_today):
    return [pytest.param(f, marks=pytest.mark.xfail(strict=True, reason=fails_today[f])) if f in fails_today
            else f for f in GRASPED]


# -- the meshes are what their family says -----------------------------------------------

def mesh_of(name):
    obj = CASES[name].build()
    verts, faces = measure.evaluated_mesh(obj)
    return obj, verts, faces


def ray_hits(solid, origin, direction):
    """Distances along a ray to every face it crosses (doubled faces once)."""
    out, o, d = [], Vector(origin), Vector(direction).normalized()
    start = Vector(origin)
    while True:
        loc = solid.surface.ray_cast(o, d)[0]
        if loc is None:
            return out
        out.append((loc - start).length)
        o = loc + d * 1e-5


def test_soup_parts_overlap():
    for name in ("soup/5-hulls-1", "soup/15-hulls-4"):
        _, verts, faces = mesh_of(name)
        solid = measure.Solid(verts, faces)
        parts = measure.parts(verts, faces)
        assert len(parts) == int(name.split("/")[1].split("-")[0]), name
        assert all(measure.boundary_edges(f) == 0 for _, f in parts)  # every hull is closed
        # Some vertex of one part lies inside another, by parity on that other part alone.
        inside = [(a, b) for a, (pv, pf) in enumerate(parts) for b in range(len(parts)) if a != b
                  and any(solid.inside_part(b, pv[i]) for i in {i for f in pf for i in f})]
        assert len(inside) >= len(parts) - 1, (name, inside)
    # A buried vertex more than 1 mm inside another hull is deeper than 1 mm in the union,
    # though a face (its own hull's) passes through it.
    buried = [v for a, b in inside for v in parts[a][0][sorted({i for f in parts[a][1] for i in f})]
              if solid.inside_part(b, v) and solid.parts[b][0].find_nearest(Vector(v))[3] > 2e-3]
    assert buried and all(solid.deeper_than(v, 1e-3) for v in buried[:10])


def test_duplicates_are_in_place():
    _, verts, faces = mesh_of("duplicate/box-twice-0")
    assert len(measure.parts(verts, faces)) == 1  # the copy welds onto the original...
    _, welded_faces = measure.welded(verts, faces)
    keys = [tuple(sorted(f)) for f in welded_faces]
    assert all(keys.count(k) == 2 for k in keys)  # ...so every face is there twice
    _, verts, faces = mesh_of("duplicate/sphere-doubled-faces-0")
    keys = [tuple(sorted(f)) for f in faces]
    assert sum(keys.count(k) == 2 for k in keys) >= len(keys) / 2


def test_shells_are_hollow_and_thin():
    obj, verts, faces = mesh_of("shell/cup-0")
    solid = measure.Solid(verts, faces)
    assert measure.boundary_edges(faces) == 0  # Solidify closed the open cup
    centre = np.array(obj.location)
    assert not solid.inside(centre)  # the middle of the cup is air
    walls = ray_hits(solid, centre, (1, 0, 0))
    assert len(walls) == 2 and walls[1] - walls[0] == pytest.approx(0.0025, abs=2e-4)
    _, verts, _ = mesh_of("shell/plate-0")
    assert np.ptp(verts, axis=0).min() < 0.004


def test_open_meshes_have_boundary_edges():
    for name, holes in (("open/box-missing-face-0", 4), ("open/cylinder-missing-cap-0", 32),
                        ("open/hemisphere-0", 24)):
        _, _, faces = mesh_of(name)
        assert measure.boundary_edges(faces) == holes, name


def facing_out(verts, faces):
    """For each face: does its winding normal point away from the mesh's centroid?"""
    centroid = verts.mean(axis=0)
    out = []
    for f in faces:
        p = verts[list(f)]
        normal = sum(np.cross(p[k] - p[0], p[k + 1] - p[0]) for k in range(1, len(f) - 1))
        out.append(float(normal @ (p.mean(axis=0) - centroid)) > 0)
    return np.array(out)


def test_flipped_normals_are_flipped():
    _, verts, faces = mesh_of("flipped/box-all-0")
    assert not facing_out(verts, faces).any()
    _, verts, faces = mesh_of("flipped/cylinder-some-2")
    out = facing_out(verts, faces)
    assert 0 < (~out).sum() < len(out) / 2


def edge_parts(faces):
    """How many groups the faces make when only a shared edge connects two faces."""
    by_edge = {}
    for k, f in enumerate(faces):
        for a, b in zip(f, f[1:] + f[:1]):
            by_edge.setdefault((min(a, b), max(a, b)), []).append(k)
    parent = list(range(len(faces)))

    def root(i):
        while parent[i] != i:
            i = parent[i]
        return i
    for ks in by_edge.values():
        for k in ks[1:]:
            parent[root(k)] = root(ks[0])
    return len({root(k) for k in range(len(faces))})


def test_non_manifold_shapes_share_an_edge_or_a_vertex():
    _, verts, faces = mesh_of("nonmanifold/boxes-edge-0")
    verts, faces = measure.welded(verts, faces)
    assert max(measure.edge_face_counts(faces).values()) == 4
    _, verts, faces = mesh_of("nonmanifold/boxes-vertex-0")
    verts, faces = measure.welded(verts, faces)
    assert len(measure.parts(verts, faces)) == 1 and edge_parts(faces) == 2  # joined by one vertex alone
    _, verts, faces = mesh_of("nonmanifold/box-fin-0")
    assert max(measure.edge_face_counts(faces).values()) == 3


def test_noisy_scans_are_rough_and_decimated():
    obj, verts, faces = mesh_of("noisy/sphere-noise-0")
    assert len(faces) < 0.5 * sum(len(p.vertices) - 2 for p in obj.data.polygons)  # Decimate: 0.3 of the triangles
    radius = np.linalg.norm(verts - np.array(obj.location), axis=1)
    assert radius.std() > 3e-4


def test_gear_has_its_teeth():
    obj, verts, faces = mesh_of("gear/spur-12-0")
    solid = measure.Solid(verts, faces)
    centre = np.array(obj.location)
    reach = [ray_hits(solid, centre, (math.cos(t), math.sin(t), 0))[-1]
             for t in np.linspace(0, 2 * math.pi, 192, endpoint=False)]
    tips = np.array(reach) > (min(reach) + max(reach)) / 2
    assert np.count_nonzero(tips != np.roll(tips, 1)) == 2 * 12


def test_tapers_narrow_upward():
    for name, low, high in (("taper/cone-0", 0.2, 0.7), ("taper/bottle-0", 0.3, 0.9)):
        obj, verts, faces = mesh_of(name)
        solid = measure.Solid(verts, faces)
        lo, hi = verts.min(axis=0), verts.max(axis=0)
        axis = np.array(obj.location)
        widths = [ray_hits(solid, (axis[0], axis[1], lo[2] + f * (hi[2] - lo[2])), (1, 0, 0))[0] for f in (low, high)]
        assert widths[1] < 0.6 * widths[0], name


def test_rings_have_holes():
    obj, verts, faces = mesh_of("ring/thin-torus-0")
    solid = measure.Solid(verts, faces)
    centre = np.array(obj.location)
    assert ray_hits(solid, centre - (0, 0, 0.1), (0, 0, 1)) == []
    assert not solid.inside(centre)
    _, verts, faces = mesh_of("ring/mug-0")
    solid = measure.Solid(verts, faces)
    used = [pv[sorted({i for f in pf for i in f})] for pv, pf in measure.parts(verts, faces)]
    cup = int(np.argmax([np.ptp(u[:, 2]) for u in used]))  # the cup is taller than its handle
    assert any(solid.inside_part(cup, v) for v in used[1 - cup])  # the handle is sunk into the wall...
    lo, hi = used[cup].min(axis=0), used[cup].max(axis=0)
    assert not solid.inside((lo + hi) / 2)  # ...and the cup is empty


def test_tiny_features_stand_out_of_big_bodies():
    _, verts, faces = mesh_of("tiny/sphere-knobs-0")
    solid = measure.Solid(verts, faces)
    _, *knobs = measure.parts(verts, faces)  # the body first: it has the most faces
    assert np.ptp(verts, axis=0).min() > 0.06
    for kv, kf in knobs:
        used = kv[sorted({i for f in kf for i in f})]
        assert np.ptp(used, axis=0).max() < 0.005
        assert not all(solid.inside_part(0, v) for v in used)  # it sticks out


@pytest.mark.parametrize("fmt", corpus_meshes.FORMATS)
def test_reimported_meshes_keep_their_bounds(fmt):
    for base in corpus_meshes.REIMPORTED[:3]:
        _, original, _ = mesh_of(base)
        family, variant = base.split("/")
        _, again, _ = mesh_of(f"reimport/{fmt.lower()}-{family}-{variant}")
        assert np.abs(original.min(axis=0) - again.min(axis=0)).max() <= 1e-4, (fmt, base)
        assert np.abs(original.max(axis=0) - again.max(axis=0)).max() <= 1e-4, (fmt, base)


def test_depth_measure_reads_doubled_and_flipped_faces():
    """The instrument itself: depth under a box's top face, whatever its faces' winding."""
    for name in ("flipped/box-all-0", "duplicate/box-twice-0", "reimport/stl-flipped-box-all-0"):
        _, verts, faces = mesh_of(name)
        solid = measure.Solid(verts, faces)
        top = np.array([verts[:, 0].mean(), verts[:, 1].mean(), verts[:, 2].max()])
        assert solid.deeper_than(top - (0, 0, 2e-3), 1e-3), name
        assert not solid.deeper_than(top - (0, 0, 0.5e-3), 1e-3), name
        assert not solid.inside(top + (0, 0, 0.5e-3)), name


# -- grasps: what holds whether or not the planner succeeds --------------------------------

def pose(hand, candidate):
    hs.set_joint_angles(hand, {d: math.degrees(a) for d, a in zip(DOF_NAMES, candidate.angles)}, update=False)
    hs.set_wrist(hand, [list(r) for r in candidate.wrist])


@pytest.mark.parametrize("family", list(GRASPED))
def test_valid_precision_grasp_meets_the_target(family):
    name, grasp = GRASPED[family]
    hand, obj, solid = build(name)
    before = scene_state()
    result = planned(name, grasp, hand, obj)
    assert scene_state() == before  # planning, refused or not, writes nothing
    if isinstance(result, HandshapeError) or not result.valid:
        return
    pose(hand, result.best)
    side = "R" if hand.handshape.side == "RIGHT" else "L"
    check = measure.posed_check(hand, solid, [f"{c.segment}.{side}" for c in result.best.contacts], 1e-3)
    assert max(check["contact_gaps"].values()) <= 1e-3 + SKIN_TESSELLATION, check["contact_gaps"]
    assert not check["deep"], check["deep"][:5]


@pytest.mark.parametrize("family", xfail_where(PRECISION_FAILS_TODAY))
def test_precision_grasp_is_found(family):
    name, grasp = GRASPED[family]
    hand, obj, _ = build(name)
    result = planned(name, grasp, hand, obj)
    assert not isinstance(result, HandshapeError), str(result)
    assert result.valid, result.reason


def wrapped(family):
    """(wrap result, solid, the digits that can reach, the digits touching) of a family's mesh."""
    name, _ = GRASPED[family]
    hand, obj, solid = build(name)
    result = hs.wrap(hand, obj)
    hsp = hand.handshape
    model = load_model(hsp.rig_file or None, hand_length=hsp.hand_length, side=hsp.side)
    wrist = np.array(hand.matrix_world) @ np.asarray(result.wrist)
    reach = measure.reachable_digits(model, wrist, result.angles, solid)
    touching = {d for d in measure.CLOSING if set(measure.phalanges(d)) & set(result.contacts)}
    return hand, result, solid, reach, touching


def test_a_search_that_finds_nothing_draws_new_surface_points():
    """Five fingertips on a soup of ten hulls: the opposition pairs of the first draw of surface
    samples lead to no valid grasp; another draw finds one, before the polish (seconds) is
    needed, and it meets the target."""
    hand, obj, solid = build("soup/10-hulls-6")
    stages = []
    result = progress.run(hs.plan_steps(hand, obj, grasp="FIVE_FINGER"), lambda fraction, stage: stages.append(stage))
    assert result.valid, result.reason
    assert "searching again from new surface points" in stages and "polishing the best tries" not in stages
    pose(hand, result.best)
    side = "R" if hand.handshape.side == "RIGHT" else "L"
    check = measure.posed_check(hand, solid, [f"{c.segment}.{side}" for c in result.best.contacts], 1e-3)
    assert max(check["contact_gaps"].values()) <= 1e-3 + SKIN_TESSELLATION, check["contact_gaps"]
    assert not check["deep"], check["deep"][:5]


@pytest.mark.parametrize("family", list(GRASPED))
def test_wrap_skin_stays_out(family):
    try:
        hand, _, solid, _, _ = wrapped(family)
    except HandshapeError:  # a refusal leaves nothing posed to measure
        return
    assert not measure.posed_check(hand, solid, [], 0.5e-3)["deep"]


@pytest.mark.parametrize("family", xfail_where(WRAP_FAILS_TODAY))
def test_wrap_touches_with_every_digit_that_can_reach(family):
    _, result, _, reach, touching = wrapped(family)
    assert reach <= touching, f"can reach but not touching: {sorted(reach - touching)}"
    assert result.max_penetration <= 0.5e-3
