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
        pts = np.array([x.point for x in c.contacts])
        inward = -np.array([x.normal for x in c.contacts])
        c.metrics.update(quality.grasp_metrics(pts, inward, surface.centre_of_mass, surface.torque_scale, friction))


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
