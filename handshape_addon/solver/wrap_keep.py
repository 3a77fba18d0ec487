"""The wrap with the wrist kept (SPEC 4 and 12, wrist KEEP): the animator has placed the hand
at the object; no approach, only the digits close from where they are (or from the open
hand), joint after joint, until each touches (`wrap.close_steps`, the same sweeps and stops
as the wrap that moves).

    result = wrap_kept(model, surface, query, wrist)   # wrist: 4x4, the hand frame H where it is

A hand that reaches nothing from there is refused with how far the object is from the
fingertips, so the animator knows how far to move it.
"""
from __future__ import annotations

import math

import numpy as np

from .errors import WrapError
from .kinematics import SEGMENTS
from .model import DIGITS, DOF_INDEX, DOF_NAMES, HandModel
from .progress import run, scaled
from .tolerances import WRAP_PENETRATION_TOL
from .wrap import THUMB_PRESHAPE, SurfaceQuery, check_size, close_steps, placed_capsules, preshape, wrap_result

def fingertip_gap(model, query, wrist, q):
    """The smallest skin gap of the distal phalanges at pose `q` to the object (metres)."""
    tips = [SEGMENTS.index(f"{d}_distal") for d in DIGITS if d not in model.absent]
    heads, tails, radii = placed_capsules(model, q, wrist)
    return float(query.gaps(heads[tips], tails[tips], radii[tips]).min())


def starting_pose(model: HandModel, query, wrist, current=None):
    """The pose the closing starts from: the digits as they are in `current` (angles), except a
    digit already touching or inside the object, which starts open (it would only close
    further in), and the thumb's base, rolled out of the palm's way as in every wrap (else
    the fingers would stop on the thumb). The open preshape when there is no `current`."""
    open_q = preshape(model)
    if current is None:
        return open_q
    start = model.clamp(np.asarray(current, float))
    for dof in THUMB_PRESHAPE:
        start[DOF_INDEX[dof]] = open_q[DOF_INDEX[dof]]
    gaps = query.gaps(*placed_capsules(model, start, wrist))
    for digit in DIGITS:
        moving = [i for i, s in enumerate(SEGMENTS) if s.startswith(digit) and (digit == "thumb" or
                                                                                not s.endswith("metacarpal"))]
        if gaps[moving].min() <= 0.0:
            dofs = [DOF_INDEX[d] for d in DOF_NAMES if d.startswith(digit + "_")]
            start[dofs] = open_q[dofs]
    return start


def wrap_kept(model: HandModel, surface, query=None, wrist=None, step_degrees=2.0, current=None):
    """`wrap_kept_steps` run to its end."""
    return run(wrap_kept_steps(model, surface, query, wrist, step_degrees, current))


def wrap_kept_steps(model: HandModel, surface, query, wrist, step_degrees=2.0, current=None):
    """Close the digits of the hand at `wrist` (4x4, the space of `surface`) onto the object,
    from their `current` angles (see starting_pose) or the open hand; a solve of steps
    (solver/progress.py) returning a WrapResult whose start_wrist is `wrist`."""
    query = query or SurfaceQuery(surface)
    wrist = np.asarray(wrist, float)
    grasped = getattr(surface, "grasped", None)
    warnings = [grasped.note] if grasped is not None and grasped.solid is not None else []
    check_size(model, surface.extents)
    yield 0.0, "checking where the hand is"
    start = starting_pose(model, query, wrist, current)
    open_gaps = query.gaps(*placed_capsules(model, start, wrist))
    if open_gaps.min() < -WRAP_PENETRATION_TOL:
        inside = [SEGMENTS[i].replace("_", " ") for i in np.flatnonzero(open_gaps < -WRAP_PENETRATION_TOL)]
        raise WrapError(f"the open hand is already {-open_gaps.min() * 1000:.1f} mm inside the object "
                        f"({', '.join(inside[:3])}{' ...' if len(inside) > 3 else ''}): move the hand out of it, "
                        "or let the wrap move the wrist")
    angles, stops = yield from scaled(close_steps(model, query, wrist, math.radians(step_degrees), start), 0.05,
                                      1.0)
    result = wrap_result(model, query, angles, wrist, wrist, stops, warnings)
    result.start_angles = start
    if not result.contacts:
        raise WrapError(f"no digit reaches the object from where the hand is: it is "
                        f"{fingertip_gap(model, query, wrist, start) * 100:.1f} cm from the nearest fingertip; "
                        "move the hand closer with its palm toward the object, or let the wrap move the wrist")
    return result
