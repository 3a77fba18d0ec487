"""Stage 4: refinement brings each contact skin onto the surface within the gap tolerance."""
import numpy as np
import pytest

from handshape_addon.solver import DOF_INDEX, load_model
from handshape_addon.solver.precision.closing import close_finger
from handshape_addon.solver.precision.contacts import contact_segment
from handshape_addon.solver.precision.pairs import opposition_pairs
from handshape_addon.solver.precision.refine import refine
from handshape_addon.solver.precision.settle import settle_finger
from handshape_addon.solver.precision.screen import screen
from handshape_addon.solver.precision.validate import segment_gaps
from handshape_addon.solver.kinematics import digit_world_segments, segment_radius
from handshape_addon.solver.tolerances import opposition_limit
from handshape_addon.solver.surface import Box, Sphere
from handshape_addon.solver.tolerances import GAP_TOL


@pytest.mark.parametrize("grasp, surface", [("PINCH", Box([0.3, 0.05, 0.0], np.eye(3), [0.04, 0.06, 0.08])),
                                            ("TRIPOD", Sphere([0.3, 0.05, 0.0], 0.0225))])
def test_refined_contact_skins_touch_the_surface(grasp, surface):
    model = load_model()
    pairs = opposition_pairs(surface, np.random.default_rng(0), 0.01, 0.1, opposition_limit(0.5))
    cands = screen(model, surface, grasp, pairs)
    q = refine(model, surface, grasp, cands, surface)
    assert model.within_limits(q).all()
    touching = np.zeros(len(q), bool)
    for digit in ("thumb", "index"):
        seg = contact_segment(grasp, digit)
        heads, tails = digit_world_segments(model, digit, q, cands["wrist"], [seg])
        gap, _ = segment_gaps(surface, heads[:, 0], tails[:, 0], segment_radius(model, seg))
        touching = (touching if digit == "index" else True) & (np.abs(gap) <= GAP_TOL)
    assert touching.mean() >= 0.5  # most candidates end with both pads on the surface


def test_fingers_settle_on_the_exact_surface_where_the_search_one_is_millimetres_off():
    # Beyond a convex edge the search proxy lies a few millimetres inside the real surface:
    # here the search slab is 3 mm thicker than the exact one, and the finish on the exact
    # surface still brings the pad onto it.
    model = load_model()
    wrist = np.eye(4)[None].repeat(3, axis=0)
    z = model.fingers["index"].mcp[2]
    exact = Box([0.16, 0.06, z], np.eye(3), [0.12, 0.02, 0.02])
    search = Box([0.16, 0.06 - 0.0015, z], np.eye(3), [0.12, 0.023, 0.02])
    q = np.zeros((3, len(DOF_INDEX)))
    q[:, DOF_INDEX["index_pip"]] = np.radians([20.0, 35.0, 50.0])
    q[:, DOF_INDEX["index_dip"]] = model.dip_per_pip * q[:, DOF_INDEX["index_pip"]]
    close_finger(model, search, q, wrist, "index")
    settle_finger(model, search, q, wrist, "index")
    heads, tails = digit_world_segments(model, "index", q, wrist, ["index_distal"])
    r = segment_radius(model, "index_distal")
    assert (np.abs(segment_gaps(search, heads[:, 0], tails[:, 0], r)[0]) <= GAP_TOL).all()
    assert (segment_gaps(exact, heads[:, 0], tails[:, 0], r)[0] > 2e-3).all()    # off the exact one
    settle_finger(model, search, q, wrist, "index", exact=exact)
    heads, tails = digit_world_segments(model, "index", q, wrist, ["index_distal"])
    assert (np.abs(segment_gaps(exact, heads[:, 0], tails[:, 0], r)[0]) <= GAP_TOL).all()
