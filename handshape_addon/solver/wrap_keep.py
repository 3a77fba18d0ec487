"""The wrap with the wrist kept (SPEC 4 and 12, wrist KEEP): the animator has placed the hand
at the object; no approach, only the digits close from the open hand, joint after joint,
until each touches (`wrap.close_steps`, the same sweeps and stops as the wrap that moves).

    result = wrap_kept(model, surface, query, wrist)   # wrist: 4x4, the hand frame H where it is

A hand that reaches nothing from there is refused with how far the object is from the
fingertips, so the animator knows how far to move it.
"""
from __future__ import annotations

import math

import numpy as np

from .errors import WrapError
from .kinematics import SEGMENTS
from .model import DIGITS, HandModel
from .progress import run, scaled
from .tolerances import WRAP_PENETRATION_TOL
from .wrap import SurfaceQuery, check_size, close_steps, placed_capsules, preshape, wrap_result

_TIPS = [SEGMENTS.index(f"{d}_distal") for d in DIGITS]


def _fingertip_gap(model, query, wrist):
    """The smallest skin gap of the open hand's distal phalanges to the object (metres)."""
    heads, tails, radii = placed_capsules(model, preshape(model), wrist)
    return float(query.gaps(heads[_TIPS], tails[_TIPS], radii[_TIPS]).min())


def wrap_kept(model: HandModel, surface, query=None, wrist=None, step_degrees=2.0):
    """`wrap_kept_steps` run to its end."""
    return run(wrap_kept_steps(model, surface, query, wrist, step_degrees))


def wrap_kept_steps(model: HandModel, surface, query, wrist, step_degrees=2.0):
    """Close the digits of the hand at `wrist` (4x4, the space of `surface`) onto the object;
    a solve of steps (solver/progress.py) returning a WrapResult whose start_wrist is `wrist`."""
    query = query or SurfaceQuery(surface)
    wrist = np.asarray(wrist, float)
    grasped = getattr(surface, "grasped", None)
    warnings = [grasped.note] if grasped is not None and grasped.solid is not None else []
    check_size(model, surface.extents)
    yield 0.0, "checking where the hand is"
    open_gaps = query.gaps(*placed_capsules(model, preshape(model), wrist))
    if open_gaps.min() < -WRAP_PENETRATION_TOL:
        inside = [SEGMENTS[i].replace("_", " ") for i in np.flatnonzero(open_gaps < -WRAP_PENETRATION_TOL)]
        raise WrapError(f"the open hand is already {-open_gaps.min() * 1000:.1f} mm inside the object "
                        f"({', '.join(inside[:3])}{' ...' if len(inside) > 3 else ''}): move the hand out of it, "
                        "or let the wrap move the wrist")
    angles, stops = yield from scaled(close_steps(model, query, wrist, math.radians(step_degrees)), 0.05, 1.0)
    result = wrap_result(model, query, angles, wrist, wrist, stops, warnings)
    if not result.contacts:
        raise WrapError(f"no digit reaches the object from where the hand is: it is "
                        f"{_fingertip_gap(model, query, wrist) * 100:.1f} cm from the nearest fingertip of the "
                        "open hand; move the hand closer with its palm toward the object, or let the wrap move "
                        "the wrist")
    return result
