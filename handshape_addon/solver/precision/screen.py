"""Stage 3: wrist poses that align a template to an opposition pair at several rolls about
its axis, and a cheap penetration screen that keeps the best.
"""
from __future__ import annotations

from collections import Counter

import numpy as np

from ..geometry_ops import axis_angle, normalize, rotation_between
from ..kinematics import SEGMENTS, capsules
from .contacts import GRASPS, SEGMENT_DIGIT, contact_segment
from .templates import templates

ROLLS = 10              # sampled rolls about each opposition axis
ROLLS_PER_PAIR = 4      # screened wrists kept per pair, so that the candidates differ
SCREEN_DEPTH = 1.5e-3   # the screen samples coarsely: it keeps poses up to this deep, validation decides
SCREENED = 32


def screen(model, surface, grasp, pairs):
    tpl = templates(model, grasp, pairs["width"])
    m_idx, k_idx = np.nonzero(tpl["ok"])
    if len(m_idx) == 0:
        return None
    a_obj = normalize(pairs["other"] - pairs["thumb"])[m_idx]                # (N, 3)
    a_hand = tpl["align"][m_idx, k_idx]
    r0 = rotation_between(a_hand, a_obj)                                      # (N, 3, 3)
    # Sampled rolls about the opposition axis, and the two that lay the fingers' spread
    # (the hand's z) along the object's long axis, the way fingers line up on a rod.
    spread = np.einsum("nij,j->ni", r0, [0.0, 0.0, 1.0])
    long_axis = pairs["long_axis"]
    spread_p = normalize(spread - np.einsum("ni,ni->n", spread, a_obj)[:, None] * a_obj)
    long_p = normalize(long_axis - (a_obj @ long_axis)[:, None] * a_obj)
    aligned = np.arctan2(np.einsum("ni,ni->n", np.cross(spread_p, long_p), a_obj), np.einsum("ni,ni->n", spread_p, long_p))
    rolls = np.concatenate([np.broadcast_to(np.linspace(0, 2 * np.pi, ROLLS, endpoint=False), (len(a_obj), ROLLS)),
                            aligned[:, None], aligned[:, None] + np.pi], axis=1)   # (N, R)
    rot = axis_angle(a_obj[:, None], rolls) @ r0[:, None]                    # (N, R, 3, 3)
    p_t = tpl["thumb_contact"][m_idx, k_idx]
    trans = pairs["thumb"][m_idx][:, None] - np.einsum("nrij,nj->nri", rot, p_t)
    wrist = np.zeros(rot.shape[:2] + (4, 4))
    wrist[..., :3, :3], wrist[..., :3, 3], wrist[..., 3, 3] = rot, trans, 1.0

    q = tpl["q"][m_idx, k_idx]
    wrist_out = surface.sdf(trans) > 0                                        # (N, R)
    # Only the segments the screen looks at, and only for wrists outside the object.
    looked = ~screen_mask(grasp)
    t = np.array([0.0, 0.5, 1.0])
    # Best pairs first (they were sorted by u), then the most clearance; a few rolls per pair.
    # The pairs are measured a few at a time, in that order, until enough poses are chosen.
    chosen_n, chosen_r, per_pair = [], [], Counter()
    # The library's kinds (the key pinch's pitches, told apart by their contact fraction) share
    # each pair's places: the one clearest of the object is not always the one that fits.
    kind = np.unique(tpl["lead"], return_inverse=True)[1].reshape(tpl["lead"].shape)[m_idx, k_idx]
    quota = max(1, ROLLS_PER_PAIR // (kind.max() + 1))
    pair_ids = np.unique(m_idx)
    step = -(-SCREENED // 4)
    for start in range(0, len(pair_ids), step):
        rows = np.flatnonzero(np.isin(m_idx, pair_ids[start:start + step]))
        heads, tails, radii = capsules(model, q[rows])                        # (M, S, 3)
        pts = heads[:, looked, None] + (tails - heads)[:, looked, None] * t[:, None]   # (M, S', 3, 3)
        pts = pts.reshape(len(rows), -1, 3)
        local, r_c = np.nonzero(wrist_out[rows])
        n_c = rows[local]
        # einsum, not a batched matrix product: the same rounding whatever the batch.
        r_sel, p_sel = rot[n_c, r_c], pts[local]
        world = np.stack([np.einsum("cj,ckj->ck", r_sel[:, i], p_sel) for i in range(3)], -1)
        world += trans[n_c, r_c][:, None]                                      # (C, S' * 3, 3)
        gap = surface.sdf(world).reshape(len(n_c), -1, len(t)).min(axis=-1) - radii[looked]
        clearance = gap.min(axis=-1)
        keep = clearance > -SCREEN_DEPTH
        n_k, r_k, c_k = n_c[keep], r_c[keep], clearance[keep]
        for o in np.lexsort((-c_k, m_idx[n_k])):
            slot = (m_idx[n_k[o]], kind[n_k[o]])
            if per_pair[slot] < quota:
                chosen_n.append(n_k[o])
                chosen_r.append(r_k[o])
                per_pair[slot] += 1
            if len(chosen_n) == SCREENED:
                break
        if len(chosen_n) == SCREENED:
            break
    if not chosen_n:
        return None
    n_sel, r_sel = np.array(chosen_n), np.array(chosen_r)
    pair_sel = m_idx[n_sel]
    return {"q": q[n_sel].copy(), "wrist": wrist[n_sel, r_sel], "lead": tpl["lead"][m_idx, k_idx][n_sel],
            "thumb": pairs["thumb"][pair_sel],
            "thumb_normal": pairs["thumb_normal"][pair_sel], "other": pairs["other"][pair_sel],
            "other_normal": pairs["other_normal"][pair_sel], "width": pairs["width"][pair_sel]}


def screen_mask(grasp):
    """Segments the screen ignores: the contact segments and the fingers not in the grasp."""
    digits = GRASPS[grasp]
    skip = np.zeros(len(SEGMENTS), bool)
    for i, s in enumerate(SEGMENTS):
        d = SEGMENT_DIGIT[i]
        if d != "thumb" and d not in digits and not s.endswith("metacarpal"):
            skip[i] = True
        if any(s == contact_segment(grasp, g) for g in digits):
            skip[i] = True
    return skip
