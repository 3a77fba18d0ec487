"""The reach's last stretch: the peak-aperture preshape and a straight final approach that
keeps the open hand out of the object.
"""
from __future__ import annotations

import math

import numpy as np

from ..geometry_ops import axis_points, normalize, transform_points
from ..kinematics import HandPose, forward_kinematics, pose_capsules
from ..model import DOF_INDEX
from ..tolerances import PENETRATION_TOL
from .contacts import GRASPS, contact_frames

OPEN_FRACTIONS = (0.35, 0.6, 1.0)   # how far the grasping digits open, tried in turn
# The reach ends this far behind the grasp: clear of the object whatever its size.
STANDOFF_SCALE, STANDOFF_MARGIN = 0.6, 0.03


def open_pose(model, grasp, q, fraction):
    """The grasp pose with its grasping digits opened by `fraction` toward an open hand."""
    target = q.copy()
    for f in GRASPS[grasp][1:]:
        for d in ("mcp", "pip", "dip"):
            target[..., DOF_INDEX[f"{f}_{d}"]] = 0.0
        target[..., DOF_INDEX[f"{f}_mcp"]] = math.radians(-10.0)
    for d, v in (("tm", -10.0), ("mcp", 0.0), ("ip", 0.0)):
        target[..., DOF_INDEX[f"thumb_{d}"]] = math.radians(v)
    out = q + fraction * (target - q)
    return model.couple_dip(model.clamp(out))


def approach_paths(model, surface, grasp, q, wrist, closed_frames=None):
    """Peak-aperture preshape and a straight final approach that keeps the open hand out of the object.

    `closed_frames`: the frames of forward_kinematics(model, q), when the caller has them.
    Returns (open angles (N, n_dof), approach directions (N, 3), stand-off distance, ok (N,)).
    """
    n = len(q)
    standoff = STANDOFF_SCALE * surface.torque_scale + STANDOFF_MARGIN
    digits = GRASPS[grasp]
    opened = np.stack([open_pose(model, grasp, q, f) for f in OPEN_FRACTIONS], axis=1)   # (N, F, n_dof)
    pose = forward_kinematics(model, opened)
    heads, tails, radii = pose_capsules(pose)
    # Aperture: thumb pad to the virtual finger, compared with the pair width along the axis.
    thumb_axis, _ = contact_frames(model, grasp, pose, "thumb", 0.65)
    vf_axis = np.mean([contact_frames(model, grasp, pose, f, 0.65)[0] for f in digits[1:]], axis=0)
    aperture = np.linalg.norm(thumb_axis - vf_axis, axis=-1)
    closed_pose = forward_kinematics(model, q) if closed_frames is None else HandPose(model, closed_frames)
    closed = np.linalg.norm(contact_frames(model, grasp, closed_pose, "thumb", 0.65)[0]
                            - np.mean([contact_frames(model, grasp, closed_pose, f, 0.65)[0] for f in digits[1:]],
                                      axis=0), axis=-1)
    wide = aperture >= np.maximum(closed[:, None] + 0.02, 1.3 * closed[:, None])

    directions_h = normalize(np.array([[0.0, 1.0, 0.0], [0.7, 1.0, 0.0], [1.0, 0.4, 0.0], [1.0, 0.0, 0.0]]))
    steps = np.linspace(0.0, 1.0, 6)
    t = np.linspace(0, 1, 4)
    axis_pts = axis_points(heads, tails, t)          # (N, F, S, 4, 3)
    local = transform_points(wrist[:, None, None, None], axis_pts)
    ok = np.zeros(n, bool)
    best_dir = np.zeros((n, 3))
    best_open = q.copy()
    for dh in directions_h:
        # Only the candidates still without a path, and with an opening wide enough.
        todo = np.flatnonzero(~ok & wide.any(axis=1))
        if not len(todo):
            break
        dw = np.einsum("nij,j->ni", wrist[:, :3, :3], dh)[todo]                           # (M, 3)
        offsets = -dw[:, None, :] * (steps * standoff)[None, :, None]                     # (M, T, 3)
        pts = local[todo][:, :, None] + offsets[:, None, :, None, None, :]                # (M, F, T, S, 4, 3)
        clear = (surface.sdf(pts).min(axis=-1) - radii[None, None, None]).min(axis=(-1, -2)) > -PENETRATION_TOL
        good = clear & wide[todo]                                                         # (M, F)
        for fi in range(len(OPEN_FRACTIONS)):
            take = good[:, fi] & ~ok[todo]
            rows = todo[take]
            best_dir[rows] = dw[take]
            best_open[rows] = opened[rows, fi]
            ok[rows] = True
    return best_open, best_dir, standoff, ok
