"""Precision grasps (SPEC 3; thesis ch. 4 and 5.1): pinch, tripod, five-finger and lateral.

The front door of the planner: `plan(model, surface, options)` and its stepped form.
"""
from __future__ import annotations

from dataclasses import dataclass

from ..errors import PlanningError
from .. import planner as _stages
from ..planner import GRASPS, Contact, GraspCandidate, PlanResult, aperture_limits

RANKINGS = ("EPSILON", "CENTROID")


@dataclass(frozen=True)
class PlanOptions:
    """What a caller asks of the planner (SPEC 3)."""
    grasp: str = "PINCH"
    friction: float = 0.5        # Coulomb coefficient mu
    ranking: str = "EPSILON"     # EPSILON: valid, then epsilon, then u; CENTROID: u alone
    keep: int = 5                # how many ranked candidates to return
    seed: int = 0


def _options(options):
    return PlanOptions(grasp=options) if isinstance(options, str) else options


def check_size(model, grasp, extents):
    """Refuse an object too large or too small for the grasp type (its principal `extents`, largest first)."""
    _stages.check_size(model, grasp, extents)


def plan(model, surface, options: PlanOptions | str = PlanOptions()) -> PlanResult:
    o = _options(options)
    return _stages.plan(model, surface, o.grasp, o.friction, o.ranking, o.keep, o.seed)


def plan_steps(model, surface, options: PlanOptions | str = PlanOptions()):
    o = _options(options)
    return _stages.plan_steps(model, surface, o.grasp, o.friction, o.ranking, o.keep, o.seed)


__all__ = ["GRASPS", "RANKINGS", "Contact", "GraspCandidate", "PlanOptions", "PlanResult", "PlanningError",
           "aperture_limits", "check_size", "plan", "plan_steps"]
