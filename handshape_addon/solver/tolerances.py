"""Every limit of SPEC sections 3 (precision), 4 (wrap) and 5 (animation): one name, one home.

Lengths in metres, angles in radians.
"""
from __future__ import annotations

import math

# -- precision grasps (SPEC 3) -----------------------------------------------------------------
GAP_TOL = 1e-3                       # a contacting segment's skin is within 1 mm of the surface
PENETRATION_TOL = 1e-3               # no segment or the palm deeper than 1 mm
OVERLAP_TOL = 1e-3                   # skins of two digits overlap by at most 1 mm
OPPOSITION_CAP = math.radians(30.0)  # the opposition limit never exceeds this, whatever the friction
PAD_CONE = math.radians(70.0)        # the object lies on the pad side, not the nail or the tip


def opposition_limit(friction):
    """How far the thumb may be from opposing the virtual finger (thesis 4.3, after Iberall):
    the friction cone's half-angle atan(mu), what friction holds, capped at OPPOSITION_CAP."""
    return min(math.atan(friction), OPPOSITION_CAP)

# -- wrap (SPEC 4) -----------------------------------------------------------------------------
WRAP_CONTACT_TOL = 1e-3              # a phalanx within 1 mm of the surface touches it
WRAP_PENETRATION_TOL = 0.5e-3        # no skin deeper than 0.5 mm
WRAP_OVERLAP_TOL = 1e-3              # skins of two digits overlap by at most 1 mm

# -- animation (SPEC 5) ------------------------------------------------------------------------
PATH_CLEARANCE = 2e-3                # no frame of the reach deeper than 2 mm
