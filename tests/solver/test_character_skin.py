"""Skin radii of a character's hand: fitted to the mesh it deforms, else scaled from the model."""
import numpy as np
import pytest

import character_armatures as ca
from handshape_addon.solver.character import recognise
from handshape_addon.solver.character_model import measure
from handshape_addon.solver.character_skin import skin_radii

# rigs/human_hand.toml at its 19 cm reference hand, transcribed: index distal and thumb proximal (mm)
INDEX_DISTAL_MM, THUMB_PROXIMAL_MM = 7.5, 10.5
MIN_KEPT = 7  # vertices left on the little distal's middle: fewer than a fit needs


def hand(side="RIGHT"):
    return measure(recognise(ca.armature(ca.MIXAMO, side), side))


def tube(joint, radius, start=0.0, end=1.0, rings=12, around=16):
    """Points on a cylinder of `radius` about a segment, from `start` to `end` of its length."""
    helper = np.cross(joint.direction, (0.0, 0.0, 1.0))
    if np.linalg.norm(helper) < 0.1:
        helper = np.cross(joint.direction, (1.0, 0.0, 0.0))
    u = helper / np.linalg.norm(helper)
    v = np.cross(joint.direction, u)
    t = np.linspace(start, end, rings)[:, None, None] * joint.length
    a = np.linspace(0, 2 * np.pi, around, endpoint=False)[None, :, None]
    points = joint.head + t * joint.direction + radius * (np.cos(a) * u + np.sin(a) * v)
    return points.reshape(-1, 3)


def skinned(measurement, radius_of):
    """A mesh of tubes, one per segment, each vertex weighted 1 to its segment's bone; knuckle
    bulges (twice as thick) at both ends of each tube."""
    points, owners = [], []
    for segment, joint in measurement.joints.items():
        r = radius_of(segment)
        for part in (tube(joint, r, 0.25, 0.75), tube(joint, 2 * r, 0.0, 0.1), tube(joint, 2 * r, 0.9, 1.0)):
            points.append(part)
            owners += [joint.bone] * len(part)
    points = np.vstack(points)
    owners = np.array(owners)
    return points, {bone: (owners == bone).astype(float) for bone in set(owners)}


def test_without_a_mesh_the_model_radii_scale_with_the_hand_length():
    m = hand()
    radii, sources = skin_radii(m)
    assert set(sources.values()) == {"lengths"} and set(radii) == set(m.joints)
    scale = m.hand_length / 0.19
    assert radii["index_distal"] == pytest.approx(INDEX_DISTAL_MM / 1000 * scale)
    assert radii["thumb_proximal"] == pytest.approx(THUMB_PROXIMAL_MM / 1000 * scale)


@pytest.mark.parametrize("side", ["RIGHT", "LEFT"])
def test_radii_fitted_to_the_deformed_mesh(side):
    m = hand(side)
    want = {s: 0.005 + 0.0004 * i for i, s in enumerate(m.joints)}
    radii, sources = skin_radii(m, *skinned(m, want.get))
    assert set(sources.values()) == {"mesh"}
    for segment, radius in want.items():
        assert radii[segment] == pytest.approx(radius, rel=1e-6), segment


def test_light_weights_and_sparse_segments_keep_the_model_radius():
    m = hand()
    points, weights = skinned(m, lambda s: 0.008)
    bone = m.joints["ring_middle"].bone
    weights[bone] = weights[bone] * 0.4  # the ring's middle phalanx moves with others more
    sparse = m.joints["little_distal"]
    keep = np.ones(len(points), bool)
    keep[np.flatnonzero(weights[sparse.bone])[MIN_KEPT:]] = False
    points = points[keep]
    weights = {b: w[keep] for b, w in weights.items()}
    radii, sources = skin_radii(m, points, weights)
    default, _ = skin_radii(m)
    for segment in ("ring_middle", "little_distal"):
        assert sources[segment] == "lengths" and radii[segment] == default[segment]
    assert sources["ring_distal"] == "mesh" and radii["ring_distal"] == pytest.approx(0.008)
