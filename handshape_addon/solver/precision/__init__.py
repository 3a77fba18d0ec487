"""Precision grasps (SPEC 3; thesis ch. 4 and 5.1): pinch, tripod, five-finger and lateral.

The search runs from the object to the hand, a stage per module:
1. `pairs`: opposition pairs on the object, the two virtual fingers of Iberall (thesis 4.3);
2. `templates`: hand poses whose thumb pad opposes the virtual finger at each pair's width;
3. `screen`: wrist poses aligning a template to a pair at several rolls, screened for penetration;
4. `refine` and `closing`: every kept candidate's digits solved by analytic IK onto the surface;
5. `validate` (with `approach`): exact validation on the skin capsules (SPEC section 3);
6. `rank`: the quality measures and the ranking;
`plan` runs them in order, with the fallbacks of `polish` when nothing is valid. Everything is
vectorised over candidates; the surface is any `surface.Surface`.
"""
from __future__ import annotations

from ..errors import PlanningError
from .contacts import GRASPS
from .plan import check_size, plan, plan_steps
from .results import RANKINGS, Contact, GraspCandidate, PlanOptions, PlanResult
from .templates import aperture_limits, opposition_library

__all__ = ["GRASPS", "RANKINGS", "Contact", "GraspCandidate", "PlanOptions", "PlanResult", "PlanningError",
           "aperture_limits", "check_size", "opposition_library", "plan", "plan_steps"]
