"""Stage 4: the fingers' settling, finished on the exact surface by secant steps."""
import numpy as np

from handshape_addon.solver import DOF_INDEX, load_model
from handshape_addon.solver.geometry_ops import axis_points
from handshape_addon.solver.kinematics import digit_world_segments, segment_radius
from handshape_addon.solver.precision.closing import close_finger
from handshape_addon.solver.precision.contacts import AXIS_T
from handshape_addon.solver.precision.settle import SETTLE_TOL, settle_finger
from handshape_addon.solver.surface import Box


class Counting:
    """A surface that counts the points it is asked about."""

    def __init__(self, surface):
        self.surface, self.points = surface, 0

    def least_sdf(self, points, floor):
        self.points += points.size // 3
        return self.surface.least_sdf(points, floor)

    def sdf(self, points):
        return self.surface.sdf(points)


def distal_gap(model, surface, q, wrist):
    heads, tails = digit_world_segments(model, "index", q, wrist, ["index_distal"])
    axis = axis_points(heads[:, 0], tails[:, 0], AXIS_T)
    return surface.sdf(axis).min(axis=-1) - segment_radius(model, "index_distal")


def test_the_exact_finish_lands_within_its_tolerance_in_a_few_points_a_finger():
    model = load_model()
    n = 4
    wrist = np.eye(4)[None].repeat(n, axis=0)
    z = model.fingers["index"].mcp[2]
    # A slab across the palmar side of the index, the search one 0.7 mm outside the exact one.
    exact = Counting(Box([0.16, 0.06, z], np.eye(3), [0.12, 0.02, 0.02]))
    search = Box([0.16, 0.06 - 0.00035, z], np.eye(3), [0.12, 0.0207, 0.02])
    q = np.zeros((n, len(DOF_INDEX)))
    q[:, DOF_INDEX["index_pip"]] = np.radians(np.linspace(15.0, 45.0, n))
    q[:, DOF_INDEX["index_dip"]] = model.dip_per_pip * q[:, DOF_INDEX["index_pip"]]
    close_finger(model, search, q, wrist, "index")
    settle_finger(model, search, q, wrist, "index")
    assert (distal_gap(model, exact.surface, q, wrist) > 5e-4).all()   # the search's touch is off the exact one
    settle_finger(model, search, q, wrist, "index", exact=exact)
    assert (np.abs(distal_gap(model, exact.surface, q, wrist)) <= SETTLE_TOL).all()
    # A bisection of the narrow bracket alone measures 14 flexions of AXIS_T points a finger.
    assert exact.points <= 4 * len(AXIS_T) * n
