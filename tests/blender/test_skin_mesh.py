"""The smooth skin mesh Add Hand builds: where the planner's capsules are, it is, at rest and
posed, and it stays whole through full flexion; the capsules are hidden proxies."""
import dataclasses

import bpy
import numpy as np
import pytest
from mathutils import Vector
from mathutils.bvhtree import BVHTree

from blender_helpers import deep_file_state, state_diff
from handshape_addon import api
from handshape_addon.blender import rig
from handshape_addon.solver import DOF_INDEX, DOF_NAMES, FINGERS

PAD_TOLERANCE = 1e-3  # m
DEMO_POSE = {"index_mcp": 25, "index_pip": 35, "middle_mcp": 30, "middle_pip": 40, "ring_abd": 5, "ring_mcp": 35,
             "ring_pip": 45, "little_abd": 12, "little_mcp": 40, "little_pip": 50, "thumb_tr": 35, "thumb_tm": 10,
             "thumb_mcp": 15, "thumb_ip": 15}
# (parent segment, child segment) of every joint that flexes.
FLEXING = [(f"{f}_{a}", f"{f}_{b}") for f in FINGERS for a, b in
           (("metacarpal", "proximal"), ("proximal", "middle"), ("middle", "distal"))] + [
    ("thumb_metacarpal", "thumb_proximal"), ("thumb_proximal", "thumb_distal")]


def full_flexion(model):
    """Every flexion at its upper limit (the fist), abduction and twist at rest."""
    return {d: float(np.degrees(model.limits[DOF_INDEX[d], 1])) for d in DOF_NAMES
            if not d.endswith(("_abd", "_tw"))}


def evaluated(obj):
    """(BVH tree, vertices (n, 3), triangles (m, 3)) of the object as deformed, in world space;
    each quad split the same way in every pose."""
    ev = obj.evaluated_get(bpy.context.evaluated_depsgraph_get())
    mesh = ev.to_mesh()
    co = np.empty(3 * len(mesh.vertices))
    mesh.vertices.foreach_get("co", co)
    quads = np.array([p.vertices[:] for p in mesh.polygons])
    ev.to_mesh_clear()
    m = np.array(obj.matrix_world)
    verts = co.reshape(-1, 3) @ m[:3, :3].T + m[:3, 3]
    tris = np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])
    return BVHTree.FromPolygons(verts.tolist(), tris.tolist()), verts, tris


def frames(hand):
    """{bone: world matrix} of the deforming bones, posed."""
    return {name: np.array(hand.matrix_world @ hand.pose.bones[name].matrix) for name in rig.skins(hand)}


def pad_points(hand):
    """{(bone, side): point} mid-segment on each capsule, palmar (the pad) and dorsal. The thumb
    metacarpal's palmar side faces the index across the first web space, which the capsules leave
    out: its pad is the thenar eminence, on the side the palm faces."""
    out = {}
    palm = np.array(hand.matrix_world.to_3x3() @ Vector((0.0, 0.0, 1.0)))  # the hand bone's Z: palmar
    for name, (head, tail, radius) in api.segments(hand).items():
        palmar = frames(hand)[name][:3, 2]  # bone Z is the segment's palmar axis
        mid = (np.array(head) + np.array(tail)) / 2
        if name.startswith("thumb_metacarpal"):
            axis = np.array(tail - head) / np.linalg.norm(tail - head)
            palmar = palm - (palm @ axis) * axis
            palmar /= np.linalg.norm(palmar)
        out[(name, "palmar")] = mid + radius * palmar
        out[(name, "dorsal")] = mid - radius * frames(hand)[name][:3, 2]
    return out


def inside_another(hand, bone, point):
    """Whether `point` lies inside another bone's capsule: then it is not on the hand's surface."""
    for name, (head, tail, radius) in api.segments(hand).items():
        head, axis = np.array(head), np.array(tail) - np.array(head)
        t = np.clip((point - head) @ axis / (axis @ axis), 0, 1)
        if name != bone and np.linalg.norm(point - head - t * axis) < radius - 1e-4:
            return True
    return False


def pad_gaps(hand):
    """{(bone, side): distance to the skin mesh} of the pad points on the surface of the capsules."""
    tree, _, _ = evaluated(rig.skin_mesh(hand))
    return {key: tree.find_nearest(Vector(p))[3] for key, p in pad_points(hand).items()
            if not inside_another(hand, key[0], p)}


def outer_surface(tree, origin, direction, reach):
    """The distance along a ray to the last surface it crosses within `reach` (folds inside skipped)."""
    last, start = 0.0, origin
    while (hit := tree.ray_cast(start, direction, reach))[0] is not None:
        last = (hit[0] - origin).length
        start = hit[0] + direction * 1e-5
    return last


def volume(verts, tris):
    v = verts[tris]
    return float(np.einsum("ij,ij->i", v[:, 0], np.cross(v[:, 1], v[:, 2])).sum() / 6)


@pytest.mark.parametrize("side", ["RIGHT", "LEFT"])
def test_skin_mesh_is_on_the_capsules_at_every_pad_at_rest_and_posed(side):
    hand = api.add_hand(side=side, location=(0.1, 0.2, -0.1))
    hand.rotation_euler = (0.4, -0.2, 0.9)
    model = api.model_for(hand)
    rng = np.random.default_rng(7)
    poses = [{}, DEMO_POSE, full_flexion(model)] + [
        {d: float(np.degrees(a)) for d, a in zip(DOF_NAMES, rng.uniform(model.limits[:, 0], model.limits[:, 1]))}
        for _ in range(3)]
    worst = {}
    for pose in poses:
        api.reset_pose(hand)
        api.set_joint_angles(hand, pose)
        gaps = pad_gaps(hand)
        assert len(gaps) == 2 * 19 or pose, sorted(gaps)  # at rest no pad lies inside a neighbour
        for key, gap in gaps.items():
            worst[key] = max(worst.get(key, 0.0), gap)
    bad = {k: round(v * 1000, 2) for k, v in worst.items() if v > PAD_TOLERANCE}
    assert not bad, f"mm off the capsules: {bad}"


@pytest.mark.parametrize("side", ["RIGHT", "LEFT"])
def test_full_flexion_keeps_the_volume_and_the_knuckles(side):
    hand = api.add_hand(side=side)
    skin = rig.skin_mesh(hand)
    _, verts, tris = evaluated(skin)
    rest_volume = volume(verts, tris)
    assert rest_volume > 0  # closed and outward facing
    api.set_joint_angles(hand, full_flexion(api.model_for(hand)))
    tree, verts, tris = evaluated(skin)
    assert volume(verts, tris) / rest_volume > 0.97
    segs, world = api.segments(hand), frames(hand)
    suffix = hand.handshape.side[0]
    for parent, child in FLEXING:
        p, c = f"{parent}.{suffix}", f"{child}.{suffix}"
        joint, radius = np.array(segs[c][0]), segs[c][2]
        # The back of the knuckle: away from both bones' palmar sides.
        back = Vector(-(world[p][:3, 2] + world[c][:3, 2])).normalized()
        assert outer_surface(tree, Vector(joint), back, 3 * radius) > 0.95 * radius, (parent, child)


def limit_poses(model):
    """Each digit at its flexion limits alone, the thumb's base at its limits, and the fist."""
    poses = {f: {f"{f}_{j}": float(np.degrees(model.limits[DOF_INDEX[f"{f}_{j}"], 1])) for j in ("mcp", "pip", "dip")}
             for f in FINGERS}
    poses["thumb"] = {d: float(np.degrees(model.limits[DOF_INDEX[d], 1])) for d in ("thumb_mcp", "thumb_ip")}
    poses["thumb base"] = {d: float(np.degrees(model.limits[DOF_INDEX[d], 1])) for d in ("thumb_tr", "thumb_tm")}
    poses["fist"] = full_flexion(model)
    return poses


def face_normals(verts, tris):
    v = verts[tris]
    return np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])


def test_few_faces_turn_inside_out_in_view_at_the_joint_limits():
    """A face whose normal turns against its bone's rotation is a fold; in the crease of a bent
    joint it is hidden by the skin across the crease. Count the folds open to view."""
    hand = api.add_hand()
    skin = rig.skin_mesh(hand)
    _, verts, tris = evaluated(skin)
    rest_normals, rest = face_normals(verts, tris), frames(hand)
    names = [g.name for g in skin.vertex_groups]
    weights = np.zeros((len(skin.data.vertices), len(names)))
    for v in skin.data.vertices:
        for g in v.groups:
            weights[v.index, g.group] = g.weight
    bone = weights[tris].sum(axis=1).argmax(axis=1)
    for name, pose in limit_poses(api.model_for(hand)).items():
        api.reset_pose(hand)
        api.set_joint_angles(hand, pose)
        tree, verts, _ = evaluated(skin)
        posed = frames(hand)
        turn = np.array([posed[n][:3, :3] @ rest[n][:3, :3].T for n in names])
        expected = np.einsum("fij,fj->fi", turn[bone], rest_normals)
        expected /= np.linalg.norm(expected, axis=1, keepdims=True)
        centre = verts[tris].mean(axis=1)
        folds = np.flatnonzero(np.einsum("ij,ij->i", face_normals(verts, tris), expected) < 0)
        in_view = [f for f in folds if tree.ray_cast(Vector(centre[f] + 1e-4 * expected[f]),
                                                     Vector(expected[f]), 0.015)[0] is None]
        # Measured: at most 50 (the fist), in the webs beside a bent knuckle.
        assert len(in_view) < 0.0025 * len(tris), (name, len(in_view))


def test_capsules_are_hidden_proxies_and_the_mesh_is_no_target():
    hand = api.add_hand()
    skin = rig.skin_mesh(hand)
    assert skin.parent == hand and skin.modifiers["Armature"].object == hand
    assert {g.name for g in skin.vertex_groups} == set(rig.skins(hand))
    assert [m.name for m in skin.data.materials] == [rig.SKIN_MATERIAL, rig.NAIL_MATERIAL]
    assert 0 < sum(p.material_index == 1 for p in skin.data.polygons) < len(skin.data.polygons) / 20
    assert not skin.hide_render and not skin.hide_viewport
    assert all(o.hide_render and o.hide_get() for o in rig.skins(hand).values())
    assert skin not in rig.skins(hand).values()
    with pytest.raises(api.HandshapeError, match="skin of a hand"):
        api.calculate(hand, skin, "PINCH")


def test_a_skin_mesh_failing_half_way_leaves_nothing(monkeypatch):
    """Its mesh, object, vertex groups and materials go with the rest of the hand."""
    before = deep_file_state()
    real = rig.hand_mesh

    def weights_for_a_vertex_too_many(model):
        mesh = real(model)
        # Fails writing the last weight, once the mesh has its geometry.
        return dataclasses.replace(mesh, weights=np.vstack([mesh.weights, mesh.weights[-1:]]))

    monkeypatch.setattr(rig, "hand_mesh", weights_for_a_vertex_too_many)
    with pytest.raises(api.HandshapeError, match="Add Hand failed half-way: nothing was changed"):
        api.add_hand()
    after = deep_file_state()
    assert after == before, state_diff(before, after)[:10]
