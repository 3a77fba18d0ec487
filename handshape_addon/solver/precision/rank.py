"""Stage 6: grasp quality of the best candidates and their ranking.
"""
from __future__ import annotations

import numpy as np

from .. import quality


def score(results, surface, friction, scored):
    """Grasp quality (a convex hull per candidate) for the best valid candidates by u, or
    for the least bad invalid one when none is valid (for the report)."""
    valid = sorted((c for c in results if c.valid), key=lambda c: c.metrics["u"])[:scored]
    invalid = [] if valid else sorted((c for c in results if not c.valid),
                                      key=lambda c: (len(c.failures), c.metrics["u"]))[:1]
    for c in valid + invalid:
        # The hard-contact reference does not rank, but a valid one's hull is the soft one's
        # start (quality.hard_and_soft_epsilon: both a third cheaper than apart); the invalid
        # one's is filled only if it is returned (finish).
        c.metrics.update(quality.grasp_metrics(*_wrench_inputs(c), surface.centre_of_mass, surface.torque_scale,
                                               friction, hard=c.valid))


def finish(ranked, surface, friction):
    """The hard-contact epsilon of the returned candidates (`ranked`) scored without it: the
    least bad invalid one, when nothing is valid."""
    for c in ranked:
        if "epsilon_hard" in c.metrics and c.metrics["epsilon_hard"] is None:
            c.metrics["epsilon_hard"] = quality.hard_epsilon(*_wrench_inputs(c), surface.centre_of_mass,
                                                             surface.torque_scale, friction)


def _wrench_inputs(c):
    """Contact points and inward normals of a candidate, as the quality measures take them."""
    return np.array([x.point for x in c.contacts]), -np.array([x.normal for x in c.contacts])


def rank(cands, ranking, keep):
    def key(c):
        m = c.metrics
        eps = m["epsilon"] if np.isfinite(m["epsilon"]) else -np.inf
        margin = m.get("antipodal_margin_deg") or 0.0
        if ranking == "EPSILON":
            return (not c.valid, -eps, -margin, m["u"])
        return (not c.valid, m["u"], -eps)
    ordered = sorted(cands, key=key)
    out = []
    for c in ordered:
        pts = np.array([x.point for x in c.contacts])
        if any(np.abs(pts - np.array([x.point for x in o.contacts])).max() < 3e-3 for o in out):
            continue
        out.append(c)
        if len(out) == keep:
            break
    return out
