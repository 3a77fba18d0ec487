"""What the planner takes (PlanOptions) and returns (PlanResult: ranked candidates, their
contacts and metrics)."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

RANKINGS = ("EPSILON", "CENTROID")

@dataclass(frozen=True)
class PlanOptions:
    """What a caller asks of the planner (SPEC 3)."""
    grasp: str = "PINCH"
    friction: float = 0.5        # Coulomb friction coefficient of the contacts
    ranking: str = "EPSILON"     # EPSILON: valid, then epsilon, then u; CENTROID: the thesis's u alone
    keep: int = 5                # how many ranked candidates to return
    seed: int = 0

@dataclass
class Contact:
    digit: str
    segment: str
    point: np.ndarray      # world, on the object surface
    normal: np.ndarray     # world, outward surface normal at the point
    gap: float             # skin to surface, metres (negative: penetration)

@dataclass
class GraspCandidate:
    angles: np.ndarray          # (n_dof,) radians, final pose
    wrist: np.ndarray           # (4, 4) world from hand frame H
    open_angles: np.ndarray     # (n_dof,) the preshape at peak aperture
    approach: np.ndarray        # (3,) world direction the wrist travels into the grasp
    standoff: float             # metres travelled along `approach` at the end of the reach
    contacts: list
    metrics: dict
    valid: bool
    failures: list = field(default_factory=list)

@dataclass
class PlanResult:
    grasp: str
    candidates: list            # ranked, best first
    reason: str | None          # why nothing is valid, or None
    seconds: float
    evaluated: int = 0
    notes: list = field(default_factory=list)  # what the user should know of a valid grasp (a stretched arm)

    @property
    def best(self):
        return self.candidates[0] if self.candidates else None

    @property
    def valid(self):
        return bool(self.candidates) and self.candidates[0].valid
