"""Stage 4, closing: a finger flexes onto the surface; idle fingers keep out of the object."""
import numpy as np

from handshape_addon.solver import DOF_INDEX, load_model
from handshape_addon.solver.geometry_ops import axis_points
from handshape_addon.solver.kinematics import digit_world_segments, segment_radius
from handshape_addon.solver.precision.closing import close_finger, place_idle_fingers
from handshape_addon.solver.surface import Box
from handshape_addon.solver.tolerances import PENETRATION_TOL


def hand_over_a_slab(model):
    """A flat slab under the index, on the palm side: flexing brings its pad down onto it."""
    wrist = np.eye(4)[None].repeat(3, axis=0)
    index_z = model.fingers["index"].mcp[2]
    slab = Box([0.16, 0.06, index_z], np.eye(3), [0.12, 0.02, 0.02])
    return wrist, slab


def test_a_closed_finger_rests_its_pad_on_the_surface_without_entering():
    model = load_model()
    wrist, slab = hand_over_a_slab(model)
    q = np.zeros((3, len(DOF_INDEX)))
    close_finger(model, slab, q, wrist, "index")
    heads, tails = digit_world_segments(model, "index", q, wrist)
    radii = np.array([segment_radius(model, f"index_{p}") for p in ("proximal", "middle", "distal")])
    gaps = slab.sdf(axis_points(heads, tails, np.linspace(0, 1, 101))).min(axis=-1) - radii
    assert (np.abs(gaps[:, 2]) < 3e-3).all()          # the distal pad on the slab
    assert (gaps.min(axis=1) >= -PENETRATION_TOL).all()
    assert q[0, DOF_INDEX["index_mcp"]] > 0.1          # it flexed to get there


def test_idle_fingers_stay_out_and_inside_the_mcp_inequalities():
    model = load_model()
    wrist, slab = hand_over_a_slab(model)
    q = np.zeros((3, len(DOF_INDEX)))
    close_finger(model, slab, q, wrist, "index")
    place_idle_fingers(model, slab, "PINCH", q, wrist)
    assert model.mcp_inequalities_hold(q).all() and model.within_limits(q).all()
    for finger in ("middle", "ring", "little"):
        heads, tails = digit_world_segments(model, finger, q, wrist)
        gaps = slab.sdf(axis_points(heads, tails, np.linspace(0, 1, 101))).min(axis=-1)
        radii = np.array([segment_radius(model, f"{finger}_{p}") for p in ("proximal", "middle", "distal")])
        assert ((gaps - radii).min(axis=1) >= -PENETRATION_TOL).all()


def distal_gaps(model, surface, q, wrist, finger):
    heads, tails = digit_world_segments(model, finger, q, wrist)
    return surface.sdf(axis_points(heads[:, 2], tails[:, 2], np.linspace(0, 1, 101))).min(axis=-1) \
        - segment_radius(model, f"{finger}_distal")


def test_a_finger_whose_plane_misses_a_small_object_turns_onto_it():
    # A thin rod beside the index's plane (toward the middle finger): flexing alone never
    # meets it, the finger turns within its abduction limits to rest its pad on it.
    model = load_model()
    wrist = np.eye(4)[None].repeat(2, axis=0)
    z = model.fingers["index"].mcp[2] - 0.014
    rod = Box([0.16, 0.06, z], np.eye(3), [0.12, 0.02, 0.006])
    straight = np.zeros((2, len(DOF_INDEX)))
    flexed_only = straight.copy()
    for mcp in np.radians(np.linspace(-10, 90, 41)):
        for pip in np.radians(np.linspace(0, 110, 45)):
            flexed_only[:, DOF_INDEX["index_mcp"]], flexed_only[:, DOF_INDEX["index_pip"]] = mcp, pip
            flexed_only[:, DOF_INDEX["index_dip"]] = model.dip_per_pip * pip
            assert (np.abs(distal_gaps(model, rod, flexed_only, wrist, "index")) > 1.5e-3).all()
    q = straight.copy()
    close_finger(model, rod, q, wrist, "index")
    assert (np.abs(distal_gaps(model, rod, q, wrist, "index")) < 1.5e-3).all()
    assert (q[:, DOF_INDEX["index_abd"]] > 0).all()        # turned toward the little-finger side
    assert model.within_limits(q).all()
