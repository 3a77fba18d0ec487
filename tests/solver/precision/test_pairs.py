"""Stage 1: opposition pairs lie on the surface, face each other and span the hand's widths."""
import math

import numpy as np

from handshape_addon.solver.precision.pairs import PAIRS, opposition_pairs
from handshape_addon.solver.surface import Box, Cylinder
from handshape_addon.solver.tolerances import opposition_limit


def test_pairs_are_opposed_surface_points_within_the_widths():
    box = Box([0.3, 0.05, 0.0], np.eye(3), [0.03, 0.06, 0.08])
    pairs = opposition_pairs(box, np.random.default_rng(0), 0.02, 0.07, opposition_limit(0.5))
    assert 0 < len(pairs["width"]) <= PAIRS
    for end in ("thumb", "other"):
        np.testing.assert_allclose(box.sdf(pairs[end]), 0.0, atol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(pairs["other"] - pairs["thumb"], axis=1), pairs["width"], atol=1e-9)
    assert ((pairs["width"] >= 0.02 - 1e-3) & (pairs["width"] <= 0.07 + 1e-3)).all()
    # Nguyen: the line between the two lies inside both friction cones.
    line = (pairs["other"] - pairs["thumb"]) / pairs["width"][:, None]
    cone = math.cos(opposition_limit(0.5)) - 1e-9
    assert (np.einsum("ij,ij->i", line, -pairs["thumb_normal"]) >= cone).all()
    assert (np.einsum("ij,ij->i", -line, -pairs["other_normal"]) >= cone).all()
    # The box's long axis is z (8 cm), as far as the surface samples show it.
    assert np.argmax(np.abs(pairs["long_axis"])) == 2


def test_no_pairs_when_the_object_is_wider_than_the_hand_opens():
    cylinder = Cylinder([0.3, 0.05, 0.0], np.eye(3), 0.05, 0.3)
    assert opposition_pairs(cylinder, np.random.default_rng(0), 0.01, 0.05, opposition_limit(0.5)) is None


def test_thin_pairs_only_where_a_sample_has_no_other_and_after_the_others():
    # A 3 mm plate with a 2 cm rib: across the rib is the preferred width, across the plate
    # only thin; the plate's samples pair across it, and those pairs come after the rib's.
    plate = Box([0.3, 0.05, 0.0], np.eye(3), [0.09, 0.06, 0.003])
    pairs = opposition_pairs(plate, np.random.default_rng(0), 0.002, 0.05, opposition_limit(0.5), 0.012)
    assert pairs is not None and (pairs["width"] < 0.005).all()
    rib = Box([0.3, 0.05, 0.0], np.eye(3), [0.02, 0.06, 0.03])
    both = opposition_pairs(rib, np.random.default_rng(0), 0.002, 0.05, opposition_limit(0.5), 0.012)
    thin = both["width"] < 0.012 - 1e-3
    assert not thin.any() or thin[np.argmax(thin):].all()
    assert (~thin).sum() >= (opposition_pairs(rib, np.random.default_rng(0), 0.012, 0.05,
                                              opposition_limit(0.5))["width"] > 0).sum()
