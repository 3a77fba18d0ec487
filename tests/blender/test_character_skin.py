"""A character's grasp measured on its own skin (SPEC 12): a Rigify generated rig deforming a
finger mesh whose pads are thicker than the capsules fitted to it (a finger's section is an
ellipse, not a circle), bound with automatic weights.

Capsules alone would sink the pads into the object; Calculate measures the posed skin and plans
again with the capsules recalibrated where it touches. Every check here measures the evaluated,
deformed mesh itself, densely sampled, against the primitive's closed-form distance.
"""
import math

import bpy
import numpy as np
import pytest

from handshape_addon import api, characters
from handshape_addon.solver.kinematics import SEGMENTS
from handshape_addon.solver.tolerances import GAP_TOL, PENETRATION_TOL, WRAP_CONTACT_TOL, WRAP_PENETRATION_TOL

import test_character_wrap
from test_character_calculate import object_between_thumb_and_index

rig = test_character_wrap.rig  # the fixture: a Rigify generated rig

PAD = 0.009    # the skin's palmar (and dorsal) half-thickness
SIDE = 0.006   # its half-width
DENSE = 3e-4   # the independent measure's sample spacing on the skin's triangles


def finger_skin(measurement, rings=10, around=16, cap=5):
    """One mesh of elliptic tubes with rounded ends around every phalanx, PAD thick toward the
    palm, SIDE wide across it (world, the rig's rest pose)."""
    verts, faces = [], []
    for segment, joint in measurement.joints.items():
        if segment.endswith("metacarpal") and not segment.startswith("thumb"):
            continue
        x = joint.direction
        z = joint.flexion - x * (joint.flexion @ x)
        z /= np.linalg.norm(z)
        y = np.cross(z, x)  # palmar: a + turn about the flexion axis bends toward it
        profile = [(-math.cos(math.pi / 2 * k / cap) * 0.8 * SIDE, math.sin(math.pi / 2 * k / cap))
                   for k in range(cap)]
        profile += [(joint.length * i / (rings - 1), 1.0) for i in range(rings)]
        profile += [(joint.length + math.sin(math.pi / 2 * k / cap) * PAD, max(math.cos(math.pi / 2 * k / cap), 0.05))
                    for k in range(1, cap + 1)]
        base = len(verts)
        for t, scale in profile:
            for m in range(around):
                a = 2 * math.pi * m / around
                verts.append(joint.head + t * x + scale * (PAD * math.cos(a) * y + SIDE * math.sin(a) * z))
        faces += [(base + i * around + m, base + i * around + (m + 1) % around,
                   base + (i + 1) * around + (m + 1) % around, base + (i + 1) * around + m)
                  for i in range(len(profile) - 1) for m in range(around)]
    mesh = bpy.data.meshes.new("Skin")
    mesh.from_pydata([tuple(p) for p in verts], [], faces)
    obj = bpy.data.objects.new("Skin", mesh)
    bpy.context.collection.objects.link(obj)
    return obj


def skinned(rig):
    """The rig's right hand as the scene's hand, deforming a finger_skin by automatic weights."""
    api.use_character(rig.name, "RIGHT")
    measurement, _, _ = api.character_model(rig.name, "RIGHT")
    skin = finger_skin(measurement)
    for obj in bpy.context.view_layer.objects:
        obj.select_set(obj in (skin, rig))
    bpy.context.view_layer.objects.active = rig
    assert bpy.ops.object.parent_set(type="ARMATURE_AUTO") == {"FINISHED"}
    return skin


def primitive_distance(target, points):
    """Signed distance (negative inside) of world points to an Add Object box or cylinder."""
    to_local = np.array(target.matrix_world.inverted())
    p = points @ to_local[:3, :3].T + to_local[:3, 3]
    half = np.array(target.handshape.primitive_size) / 2
    if target.handshape.primitive == "BOX":
        q = np.abs(p) - half
    else:
        q = np.column_stack([np.linalg.norm(p[:, :2], axis=1) - half[0], np.abs(p[:, 2]) - half[2]])
    return np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(q.max(axis=1), 0.0)


def evaluated_skin(skin, bones):
    """(dense points on the posed skin's triangles whose corners all belong to one of `bones`,
    the bone of each): the evaluated mesh, read here without the add-on."""
    bpy.context.view_layer.update()
    evaluated = skin.evaluated_get(bpy.context.evaluated_depsgraph_get())
    mesh = evaluated.to_mesh()
    world = np.array(evaluated.matrix_world)
    verts = np.array([world[:3, :3] @ v.co + world[:3, 3] for v in mesh.vertices])
    groups = {g.index: g.name for g in skin.vertex_groups}
    owner = [next((groups[g.group] for g in v.groups if g.weight >= 0.5 and groups[g.group] in bones), None)
             for v in mesh.vertices]
    points, owners = [], []
    for poly in mesh.polygons:
        corners = list(poly.vertices)
        if len({owner[c] for c in corners}) != 1 or owner[corners[0]] is None:
            continue
        for tri in ((corners[0], corners[k], corners[k + 1]) for k in range(1, len(corners) - 1)):
            a, b, c = verts[list(tri)]
            n = max(1, math.ceil(max(np.linalg.norm(b - a), np.linalg.norm(c - a), np.linalg.norm(c - b)) / DENSE))
            for i in range(n + 1):
                for j in range(n + 1 - i):
                    points.append(a + (b - a) * i / n + (c - a) * j / n)
                    owners.append(owner[tri[0]])
    evaluated.to_mesh_clear()
    return np.array(points), np.array(owners)


def skin_figures(skin, target, crig, contact_segments):
    """({contact segment: signed distance of its skin}, deepest penetration of any phalanx's skin)."""
    bones = {crig.found.measured[s]: s for s in crig.found.measured}
    points, owners = evaluated_skin(skin, set(bones))
    distance = primitive_distance(target, points)
    gaps = {s: float(distance[owners == crig.found.measured[s]].min()) for s in contact_segments}
    return gaps, max(0.0, -float(distance.min()))


@pytest.mark.parametrize("shape, dimensions", [("CYLINDER", (0.04, 0.04, 0.10)), ("BOX", (0.045, 0.045, 0.08))])
def test_calculate_touches_the_object_with_the_characters_skin_not_only_its_capsules(rig, shape, dimensions):
    skin = skinned(rig)
    measurement, radii, fitted = api.character_model(rig.name, "RIGHT")
    # The capsules fitted to the skin are thinner than its pads: touching with them, the pads
    # would sink more than a millimetre into the object.
    for digit in ("thumb", "index"):
        assert fitted[f"{digit}_distal"] == "mesh" and radii[f"{digit}_distal"] < PAD - 1.5e-3
    crig, target, _, _ = object_between_thumb_and_index(rig, "RIGHT", 0.0, shape, dimensions)
    result = api.calculate(rig, target, grasp="PINCH")
    assert result.valid, result.reason
    assert not [n for n in result.notes if "skin" in n], result.notes
    best = rig.handshape.candidates[0]
    contacts = [next(s for s, b in crig.found.measured.items() if b == c.segment) for c in best.contacts]
    assert sorted(contacts) == ["index_distal", "thumb_distal"]
    gaps, deepest = skin_figures(skin, target, crig, contacts)
    for segment, gap in gaps.items():
        assert -PENETRATION_TOL <= gap <= GAP_TOL, (segment, gaps)
    assert deepest <= PENETRATION_TOL
    # What the Results box shows is what the skin measures.
    assert best.skin_gap == pytest.approx(max(gaps.values()), abs=2e-4)
    assert best.skin_penetration == pytest.approx(deepest, abs=2e-4)
    assert result.best.metrics["skin_gap"] == pytest.approx(best.skin_gap)

    # Test Grip presses proxies where the skin touches, not the thinner fitted capsules.
    posed = characters.grip_pose(rig, target, bpy.context)
    for segment, gap in gaps.items():
        head, tail, radius = posed.segments[SEGMENTS.index(segment)]
        along = head + np.linspace(0.0, 1.0, 201)[:, None] * (tail - head)
        assert primitive_distance(target, along).min() - radius == pytest.approx(gap, abs=2e-4), segment

    # Show Candidate measures the candidate it poses on the skin too.
    other = rig.handshape.candidates[1]
    assert math.isnan(other.skin_gap)
    assert bpy.ops.handshape.show_candidate(index=1) == {"FINISHED"}
    other_contacts = [next(s for s, b in crig.found.measured.items() if b == c.segment) for c in other.contacts]
    gaps, deepest = skin_figures(skin, target, crig, other_contacts)
    assert other.skin_gap == pytest.approx(max(gaps.values()), abs=2e-4)
    assert other.skin_penetration == pytest.approx(deepest, abs=2e-4)


def test_a_characters_wrap_closes_its_skin_onto_the_object(rig):
    skin = skinned(rig)
    crig, target, _, _ = object_between_thumb_and_index(rig, "RIGHT", 0.0, "CYLINDER", (0.04, 0.04, 0.10))
    result = api.wrap(rig, target)
    gaps, deepest = skin_figures(skin, target, crig, list(result.contacts))
    assert not [n for n in result.notes if "skin" in n], result.notes
    assert deepest <= WRAP_PENETRATION_TOL
    for segment, gap in gaps.items():
        assert gap <= WRAP_CONTACT_TOL, (segment, gaps)
