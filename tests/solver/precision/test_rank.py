"""Stage 6: ranking orders valid before invalid, then epsilon or u, and drops near-duplicates."""
import numpy as np

from handshape_addon.solver.precision.rank import rank
from handshape_addon.solver.precision.results import Contact, GraspCandidate


def candidate(valid, epsilon, u, offset):
    contacts = [Contact("thumb", "thumb_distal", np.array([offset, 0.0, 0.0]), np.array([1.0, 0, 0]), 0.0),
                Contact("index", "index_distal", np.array([offset, 0.04, 0.0]), np.array([-1.0, 0, 0]), 0.0)]
    metrics = {"epsilon": epsilon, "u": u, "antipodal_margin_deg": None}
    return GraspCandidate(np.zeros(19), np.eye(4), np.zeros(19), np.zeros(3), 0.0, contacts, metrics, valid)


def test_epsilon_ranking_puts_valid_first_then_the_best_epsilon():
    cands = [candidate(False, 0.9, 0.0, 0.0), candidate(True, 0.1, 0.0, 0.01), candidate(True, 0.3, 0.5, 0.02)]
    ranked = rank(cands, "EPSILON", 5)
    assert [c.metrics["epsilon"] for c in ranked] == [0.3, 0.1, 0.9]


def test_centroid_ranking_uses_u_and_near_duplicates_are_dropped():
    cands = [candidate(True, 0.3, 0.5, 0.0), candidate(True, 0.1, 0.2, 0.01), candidate(True, 0.2, 0.1, 0.011)]
    ranked = rank(cands, "CENTROID", 5)
    assert [c.metrics["u"] for c in ranked] == [0.1, 0.5]  # 0.2 is within 3 mm of 0.1's contacts
    assert len(rank(cands, "CENTROID", 1)) == 1
