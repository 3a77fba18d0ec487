"""The reach's last stretch: the open hand is wider than the grasp and its straight path is clear."""
import numpy as np

from handshape_addon.solver import DOF_INDEX, capsules, load_model, precision
from handshape_addon.solver.geometry_ops import axis_points
from handshape_addon.solver.precision.approach import approach_paths, open_pose
from handshape_addon.solver.surface import Sphere
from handshape_addon.solver.tolerances import PENETRATION_TOL

SPHERE = Sphere([0.3, 0.05, 0.0], 0.0225)


def test_open_pose_opens_the_grasping_digits_only():
    model = load_model()
    q = np.zeros(len(DOF_INDEX))
    q[DOF_INDEX["index_mcp"]] = q[DOF_INDEX["ring_mcp"]] = 0.8
    opened = open_pose(model, "PINCH", q, 1.0)
    assert opened[DOF_INDEX["index_mcp"]] < q[DOF_INDEX["index_mcp"]]
    assert opened[DOF_INDEX["ring_mcp"]] == q[DOF_INDEX["ring_mcp"]]
    np.testing.assert_array_equal(open_pose(model, "PINCH", q, 0.0), model.couple_dip(model.clamp(q)))


def test_the_approach_path_keeps_the_open_hand_out():
    model = load_model()
    best = precision.plan(model, SPHERE, "TRIPOD").best
    q_open, direction, standoff, ok = approach_paths(model, SPHERE, "TRIPOD", best.angles[None], best.wrist[None])
    assert ok[0] and standoff > 0
    np.testing.assert_allclose(np.linalg.norm(direction[0]), 1.0)
    heads, tails, radii = capsules(model, q_open[0])
    for d in np.linspace(0.0, standoff, 25):
        w = best.wrist.copy()
        w[:3, 3] -= d * direction[0]
        pts = axis_points(heads @ w[:3, :3].T + w[:3, 3], tails @ w[:3, :3].T + w[:3, 3], np.linspace(0, 1, 41))
        assert (SPHERE.sdf(pts).min(axis=-1) - radii).min() > -PENETRATION_TOL - 1e-3
