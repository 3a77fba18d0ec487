"""The hand's skin mesh, bpy-free: closed, outward, on the capsules at every pad, weighted so the
middle of every segment moves rigidly with its bone."""
import numpy as np
import pytest

from handshape_addon.solver import hand_mesh, implicit
from handshape_addon.solver.kinematics import SEGMENTS, capsules, forward_kinematics
from handshape_addon.solver.model import load_model


@pytest.fixture(scope="module", params=["RIGHT", "LEFT"])
def built(request):
    model = load_model(side=request.param)
    return model, hand_mesh.hand_mesh(model)


def triangles(mesh):
    return np.concatenate([mesh.faces[:, [0, 1, 2]], mesh.faces[:, [0, 2, 3]]])


def point_triangle_distance(p, tri):
    """Distance from a point (3,) to each triangle (m, 3, 3), by the closest point on its plane
    when that lies inside and else on its nearest edge."""
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    n = np.cross(b - a, c - a)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    q = p - np.einsum("ij,ij->i", p - a, n)[:, None] * n
    inside = np.ones(len(tri), dtype=bool)
    for u, v in ((a, b), (b, c), (c, a)):
        inside &= np.einsum("ij,ij->i", np.cross(v - u, q - u), n) >= 0
    best = np.where(inside, np.linalg.norm(p - q, axis=1), np.inf)
    for u, v in ((a, b), (b, c), (c, a)):
        t = np.clip(np.einsum("ij,ij->i", p - u, v - u) / np.einsum("ij,ij->i", v - u, v - u), 0, 1)
        best = np.minimum(best, np.linalg.norm(p - (u + t[:, None] * (v - u)), axis=1))
    return best


def test_the_mesh_is_closed_and_faces_out(built):
    _, mesh = built
    edges = np.concatenate([mesh.faces[:, [i, (i + 1) % 4]] for i in range(4)])
    # Every edge once in each direction: closed, consistently wound, manifold.
    assert len(np.unique(edges, axis=0)) == len(edges)
    assert len(np.unique(np.sort(edges, axis=1), axis=0)) * 2 == len(edges)
    assert len(mesh.verts) - len(edges) // 2 + len(mesh.faces) == 2  # one piece, no handles
    v = mesh.verts[triangles(mesh)]
    volume = np.einsum("ij,ij->i", v[:, 0], np.cross(v[:, 1], v[:, 2])).sum() / 6
    heads, tails, radii = capsules(built[0], built[0].zero_pose())
    capsule_volume = sum(np.pi * r * r * (np.linalg.norm(t - h) + 4 / 3 * r) for h, t, r in zip(heads, tails, radii))
    assert 0.5 * capsule_volume < volume < capsule_volume  # outward, and the capsules overlap


def test_every_pad_lies_on_its_capsule_at_rest(built):
    model, mesh = built
    tri = mesh.verts[triangles(mesh)]
    rest = forward_kinematics(model, model.zero_pose())
    heads, tails, radii = capsules(model, model.zero_pose())
    for i, s in enumerate(SEGMENTS):
        palmar = rest.frames[s][:3, 1]
        for side in (1.0, -1.0):
            p = (heads[i] + tails[i]) / 2 + side * radii[i] * palmar
            if s == "thumb_metacarpal" and side > 0:
                # Its palmar side faces the index across the web: its pad is the thenar eminence,
                # on the side the palm faces (H's y).
                axis = (tails[i] - heads[i]) / np.linalg.norm(tails[i] - heads[i])
                thenar = np.array([0.0, 1.0, 0.0]) - axis[1] * axis
                p = (heads[i] + tails[i]) / 2 + radii[i] * thenar / np.linalg.norm(thenar)
            others = [implicit.capsule_distance(p[None], heads[j], tails[j], radii[j])[0]
                      for j in range(len(SEGMENTS)) if j != i]
            assert min(others) > 0  # on the surface of the capsules, not inside a neighbour
            assert point_triangle_distance(p, tri).min() < 1e-3, (s, side)


def test_weights_are_normalised_few_and_rigid_mid_phalanx(built):
    model, mesh = built
    w = mesh.weights
    assert w.shape == (len(mesh.verts), len(SEGMENTS))
    np.testing.assert_allclose(w.sum(axis=1), 1.0)
    assert (np.count_nonzero(w, axis=1) <= hand_mesh.MAX_INFLUENCES).all()
    rest = forward_kinematics(model, model.zero_pose())
    heads, tails, radii = capsules(model, model.zero_pose())
    for i, s in enumerate(SEGMENTS):
        if s.endswith("_metacarpal"):
            continue  # the palm's overlapping bones: they blend, over the thenar the thumb's with the index's
        mid = (heads[i] + tails[i]) / 2 + radii[i] * rest.frames[s][:3, 1]
        near = np.linalg.norm(mesh.verts - mid, axis=1) < 0.2 * np.linalg.norm(tails[i] - heads[i])
        assert near.any() and (w[near, i] == 1.0).all(), s


def test_nails_are_on_the_backs_of_the_fingertips(built):
    model, mesh = built
    rest = forward_kinematics(model, model.zero_pose())
    centre = mesh.verts[mesh.faces[mesh.nail]].mean(axis=1)
    assert 0 < mesh.nail.sum() < len(mesh.faces) / 20
    tips = np.array([rest.frames[f"{d}_distal"][:3, 3] for d in ("thumb", "index", "middle", "ring", "little")])
    nearest = np.linalg.norm(centre[:, None] - tips[None], axis=2).argmin(axis=1)
    assert set(nearest) == set(range(5))
    for k, d in enumerate(("thumb", "index", "middle", "ring", "little")):
        frame = rest.frames[f"{d}_distal"]
        assert ((centre[nearest == k] - frame[:3, 3]) @ frame[:3, 1] < 0).all(), d  # dorsal


def test_left_mesh_mirrors_the_right():
    right, left = (hand_mesh.hand_mesh(load_model(side=s)) for s in ("RIGHT", "LEFT"))
    np.testing.assert_allclose(left.verts, right.verts * [1.0, 1.0, -1.0], atol=1e-9)
    np.testing.assert_allclose(left.weights, right.weights, atol=1e-12)


def test_unskinning_a_rigid_point_undoes_its_bone():
    rng = np.random.default_rng(3)
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    q *= np.sign(np.linalg.det(q))
    bone = np.eye(4)
    bone[:3, :3], bone[:3, 3] = q, rng.normal(size=3)
    rest = rng.normal(size=(5, 3))
    posed = rest @ q.T + bone[:3, 3]
    weights = np.zeros((5, 2))
    weights[:, 0] = 1.0
    got = hand_mesh.dual_quaternion_unskin(posed, weights, np.array([bone, np.eye(4)]))
    np.testing.assert_allclose(got, rest, atol=1e-12)


def test_the_mesh_scales_with_the_hand():
    small, default = (hand_mesh.hand_mesh(load_model(hand_length=hl)) for hl in (0.15, 0.19))
    assert abs(len(small.faces) - len(default.faces)) < 0.02 * len(default.faces)
    extent = np.ptp(small.verts, axis=0) / np.ptp(default.verts, axis=0)
    np.testing.assert_allclose(extent, 0.15 / 0.19, rtol=0.02)
