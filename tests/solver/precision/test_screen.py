"""Stage 3: screened wrists put the template's thumb contact on the pair and keep the palm out."""
import numpy as np

from handshape_addon.solver import SEGMENTS, capsules, load_model
from handshape_addon.solver.precision.pairs import opposition_pairs
from handshape_addon.solver.precision.screen import SCREENED, screen, screen_mask
from handshape_addon.solver.tolerances import opposition_limit
from handshape_addon.solver.surface import Cylinder


def test_screened_wrists_are_rigid_and_keep_the_unscreened_segments_nearly_out():
    model = load_model()
    cylinder = Cylinder([0.3, 0.05, 0.0], np.eye(3), 0.02, 0.10)
    pairs = opposition_pairs(cylinder, np.random.default_rng(0), 0.02, 0.08, opposition_limit(0.5))
    cands = screen(model, cylinder, "PINCH", pairs)
    assert 0 < len(cands["q"]) <= SCREENED
    rot = cands["wrist"][:, :3, :3]
    np.testing.assert_allclose(rot @ np.swapaxes(rot, 1, 2), np.broadcast_to(np.eye(3), rot.shape), atol=1e-9)
    np.testing.assert_allclose(np.linalg.det(rot), 1.0, atol=1e-9)
    assert (cylinder.sdf(cands["wrist"][:, :3, 3]) > 0).all()
    heads, tails, radii = capsules(model, cands["q"])
    looked = ~screen_mask("PINCH")
    t = np.linspace(0, 1, 21)
    pts = heads[:, looked, None] + (tails - heads)[:, looked, None] * t[:, None]
    world = np.einsum("nij,nskj->nski", rot, pts) + cands["wrist"][:, None, None, :3, 3]
    gaps = cylinder.sdf(world).min(axis=-1) - radii[looked]
    assert gaps.min() > -3e-3  # the screen's tolerance with its coarse sampling


def test_the_mask_skips_contact_segments_and_idle_fingers():
    mask = screen_mask("PINCH")
    skipped = {s for s, m in zip(SEGMENTS, mask) if m}
    assert {"thumb_distal", "index_distal", "middle_distal", "little_proximal"} <= skipped
    assert "thumb_metacarpal" not in skipped and "index_metacarpal" not in skipped
