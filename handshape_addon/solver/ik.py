"""Analytic inverse kinematics of one digit, vectorised over targets.

Both chains are planar once their out-of-plane joint is fixed (thesis 3.3): a finger
moves in the plane through its MCP that `f_abd` turns about the palmar axis; with DIP =
2/3 PIP, the distance from the MCP to any point of the finger depends on the PIP alone
and decreases monotonically with it, so the PIP comes from a table lookup and the MCP
from one angle difference. The thumb (with `thumb_tw` = 0) moves in the plane through
the TR axis that `thumb_tr` turns; its three flexions (TM, MCP, IP) are a planar 3R chain,
solved in closed form once the orientation of the distal phalanx is chosen from the
desired pad normal.

All targets are in the hand frame H of the RIGHT hand: callers mirror left-hand points
(z -> -z) first, as the kinematics do.
"""
from __future__ import annotations

import numpy as np

from .model import DOF_INDEX, HandModel

_TABLE = 512
# Radians. A chain near full extension (PIP or thumb MCP at 0) determines its angles only to
# about the square root of the rounding error (~1e-8 rad), so an exact pose at a limit may
# come back a few 1e-8 rad outside it: within this tolerance an angle counts as inside and
# is put on the limit. Every angle returned is inside the limits; a target without an
# in-limit solution is flagged (`reachable` or `within_limits` False), never answered with
# an out-of-limit angle.
LIMIT_TOL = 1e-6
_ON_AXIS = 1e-9  # metres


def _wrap(a):
    return (a + np.pi) % (2 * np.pi) - np.pi


def _atan2(y, x):
    """np.arctan2 on contiguous arrays (strided views copied). On a strided view (a
    coordinate of (..., 3) points) numpy 1.26's SIMD dispatch may take an output buffer
    that happens to lie just past the input for an overlap and fall back to libm, which
    rounds differently in the last bit: the result would depend on where the allocator
    put the output, so one plan could differ from the next with the same seed."""
    y, x = np.asarray(y), np.asarray(x)
    return np.arctan2(y if y.flags.c_contiguous else y.copy(), x if x.flags.c_contiguous else x.copy())


def _in(a, limits):
    return (a >= limits[0] - LIMIT_TOL) & (a <= limits[1] + LIMIT_TOL)


def _inside_and_clamped(angles, lo, hi):
    """(angles clipped into [lo, hi], whether all were within LIMIT_TOL of it)."""
    within = np.all((angles >= lo - LIMIT_TOL) & (angles <= hi + LIMIT_TOL), axis=-1)
    return np.clip(angles, lo, hi), within


def finger_ik(model: HandModel, finger: str, targets, s, segment="distal"):
    """Joint angles putting the axis point at fraction `s` of `segment` (distal or middle) on `targets`.

    Returns (angles (..., 4) as abd, mcp, pip, dip; reachable (...,) bool; within_limits (...,) bool).
    Unreachable targets get the closest reachable PIP (fully flexed or straight). The angles
    are always inside the limits (clipped where the solution is not: within_limits False).
    """
    f = model.fingers[finger]
    L1, L2, L3 = f.lengths
    k = model.dip_per_pip
    lim = {d: model.limits[DOF_INDEX[f"{finger}_{d}"]] for d in ("abd", "mcp", "pip", "dip")}
    d = np.asarray(targets, float) - f.mcp
    # A point curled behind the MCP lies in the finger plane at negative in-plane x: the
    # plane's angle is then the other branch of the arctangent.
    abd = _atan2(-d[..., 2], d[..., 0])
    u = np.hypot(d[..., 0], d[..., 2])
    flip = ~_in(abd, lim["abd"]) & _in(_wrap(abd + np.pi), lim["abd"])
    abd = np.where(flip, _wrap(abd + np.pi), abd)
    u = np.where(flip, -u, u)
    # A target on (or within rounding of) the palmar axis through the MCP lies in every
    # finger plane, and its computed abduction is arbitrary: the in-limit abduction nearest
    # to it serves as well, the target at most _ON_AXIS off that plane.
    abd_in = np.clip(abd, lim["abd"][0], lim["abd"][1])
    on_axis = np.abs(u * np.sin(abd - abd_in)) <= _ON_AXIS
    u = np.where(on_axis, u * np.cos(abd - abd_in), u)
    abd = np.where(on_axis, abd_in, abd)
    v = d[..., 1]
    rho = np.hypot(u, v)

    # The point is a sum of links a_j at angles t_j * pip from the proximal axis.
    if segment == "distal":
        links = ((L1, 0.0), (L2, 1.0), (s * L3, 1.0 + k))
    elif segment == "middle":
        links = ((L1, 0.0), (s * L2, 1.0))
    else:
        raise ValueError(f"finger IK reaches the distal or middle phalanx, not {segment!r}")

    def point(pip):
        return (sum(a * np.cos(t * pip) for a, t in links), sum(a * np.sin(t * pip) for a, t in links))

    # Straight reach R0 minus the reach, squared, without cancellation:
    # R0^2 - r^2 = 4 sum_{j<l} a_j a_l sin^2((t_l - t_j) pip / 2) = phi(pip)^2, and phi grows
    # linearly from pip = 0, where r itself is flat (Newton on r converges slowly there).
    pairs = [(a * b, tb - ta) for i, (a, ta) in enumerate(links) for b, tb in links[i + 1:]]
    curvature = np.sqrt(sum(w * dt * dt for w, dt in pairs))  # phi'(0)

    def phi(pip):
        h = 4 * sum(w * np.sin(dt * pip / 2) ** 2 for w, dt in pairs)
        dh = 2 * sum(w * dt * np.sin(dt * pip) for w, dt in pairs)
        f = np.sqrt(h)
        return f, np.where(f > 1e-12, dh / (2 * np.maximum(f, 1e-12)), curvature)

    straight = sum(a for a, _ in links)
    phi_target = np.sqrt(np.maximum((straight - rho) * (straight + rho), 0.0))
    pip_grid = np.linspace(lim["pip"][0], lim["pip"][1], _TABLE)
    reach = np.hypot(*point(pip_grid))  # decreasing in pip
    order = np.argsort(reach)
    pip = np.interp(rho, reach[order], pip_grid[order])
    reachable = (rho >= reach.min() - 1e-9) & (rho <= reach.max() + 1e-9)
    for _ in range(4):  # Newton on phi(pip) = phi_target, from the table's estimate
        f, slope = phi(pip)
        step = (f - phi_target) / np.maximum(slope, 1e-12)
        pip = np.clip(pip - np.where(reachable, step, 0.0), lim["pip"][0], lim["pip"][1])
    qx, qy = point(pip)
    mcp = _wrap(_atan2(v, u) - _atan2(qy, qx))
    dip = k * pip
    angles = np.stack([abd, mcp, pip, dip], axis=-1)
    lo = np.array([lim[n][0] for n in ("abd", "mcp", "pip", "dip")])
    hi = np.array([lim[n][1] for n in ("abd", "mcp", "pip", "dip")])
    angles, within = _inside_and_clamped(angles, lo, hi)
    return angles, reachable, within


def thumb_plane(model: HandModel, points):
    """(tr, in-plane coordinates (..., 2)) of points in H: the plane through the TR axis."""
    t = model.thumb
    a = (np.asarray(points, float) - t.cmc) @ t.base_rotation  # base-frame coordinates
    tr = _atan2(a[..., 1], a[..., 2])
    limits = model.limits[DOF_INDEX["thumb_tr"]]
    flip = ~_in(tr, limits) & _in(_wrap(tr + np.pi), limits)
    tr = np.where(flip, _wrap(tr + np.pi), tr)
    along_roll = a[..., 1] * np.sin(tr) + a[..., 2] * np.cos(tr)
    return tr, np.stack([along_roll, a[..., 0]], axis=-1)


def thumb_ik(model: HandModel, targets, pad_normals, s, tilt=0.0):
    """Thumb angles putting the distal axis point at fraction `s` on `targets`, pad facing `pad_normals`.

    The distal phalanx is oriented so that its pad normal is the in-plane part of the
    desired normal, turned by `tilt` radians (the caller searches tilts when the exact
    orientation is out of reach). Returns (angles (..., 5) as tr, tm, mcp, tw, ip;
    reachable; within_limits; normal_error (...,) radians between the pad normal and the
    desired normal). The angles are always inside the limits (clipped where the solution is
    not: within_limits False).
    """
    t = model.thumb
    L1, L2, L3 = t.lengths
    tr, p = thumb_plane(model, targets)
    # Desired normal in base coordinates, then in the plane (roll direction, base x).
    n_base = np.asarray(pad_normals, float) @ t.base_rotation
    roll_dir_y, roll_dir_z = np.sin(tr), np.cos(tr)
    n_plane = np.stack([n_base[..., 1] * roll_dir_y + n_base[..., 2] * roll_dir_z, n_base[..., 0]], axis=-1)
    distal_angle = _atan2(n_plane[..., 1], n_plane[..., 0]) - np.pi / 2 + tilt
    joint = p - s * L3 * np.stack([np.cos(distal_angle), np.sin(distal_angle)], axis=-1)
    r2 = np.einsum("...i,...i", joint, joint)
    c2 = (r2 - L1 ** 2 - L2 ** 2) / (2 * L1 * L2)
    reachable = np.abs(c2) <= 1.0 + 1e-9  # a straight thumb (MCP 0) rounds to either side of 1
    mcp = np.arccos(np.clip(c2, -1.0, 1.0))
    tm = _wrap(_atan2(joint[..., 1], joint[..., 0]) - np.arctan2(L2 * np.sin(mcp), L1 + L2 * np.cos(mcp)))
    ip = _wrap(distal_angle - tm - mcp)
    angles = np.stack([tr, tm, mcp, np.zeros_like(tr), ip], axis=-1)
    lim = model.limits[[DOF_INDEX[f"thumb_{d}"] for d in ("tr", "tm", "mcp", "tw", "ip")]]
    angles, within = _inside_and_clamped(angles, lim[:, 0], lim[:, 1])
    # The pad normal actually reached: in-plane at distal_angle + 90 degrees.
    pad_plane = np.stack([np.cos(distal_angle + np.pi / 2), np.sin(distal_angle + np.pi / 2)], axis=-1)
    pad_base = np.stack([pad_plane[..., 1], pad_plane[..., 0] * roll_dir_y, pad_plane[..., 0] * roll_dir_z], axis=-1)
    cosang = np.einsum("...i,...i", pad_base, n_base) / np.maximum(np.linalg.norm(n_base, axis=-1), 1e-12)
    return angles, reachable, within, np.arccos(np.clip(cosang, -1.0, 1.0))

