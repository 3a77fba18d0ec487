"""The stage sequence of the precision planner, and what follows when the structured search
finds nothing valid: the search again from new surface samples, then a polish of the least bad
candidates, a dead-zone finish, random starts.
"""
from __future__ import annotations

import math
import time
from collections import Counter

import numpy as np

from ..errors import PlanningError
from ..model import HandModel
from ..progress import run, scaled
from ..grid_proxy import proxy_for
from ..tolerances import opposition_limit
from .contacts import GRASPS
from .pairs import opposition_pairs
from .polish import polish_steps, random_start_steps
from .rank import finish, rank, score
from .refine import refine
from .results import RANKINGS, PlanOptions, PlanResult
from .screen import screen
from .templates import aperture_limits, square_width
from .validate import evaluate

REFINE_BATCH = 12      # candidates refined and validated at a time, best screened first
MIN_REFINE_BATCH = 4   # a smaller batch costs nearly as much as this (its fixed share)
MIN_VALID_RATE = 0.2   # the valid rate assumed when sizing a batch after few or none were valid
REDRAWS = 2            # structured searches again from new surface samples while nothing is valid
POLISHED = 3           # least bad candidates the polish starts from
RANDOM_STARTS = 4      # whole-pose minimisations from random starts, the last resort
SIZE_SLACK = 1e-3      # templates only start the search: a millimetre either side of their widths is fair


def next_batch(missing, found, tried):
    """How many candidates to refine next for `missing` more valid ones, at the valid rate so
    far (with a floor, so a bad start does not stall): a multi-finger candidate costs about
    10 ms to refine, and a full batch of 12 for the last one or two spends most of them for nothing."""
    rate = max(found / tried, MIN_VALID_RATE)
    return int(np.clip(math.ceil(missing / rate), MIN_REFINE_BATCH, REFINE_BATCH))


def options_of(options: PlanOptions | str) -> PlanOptions:
    """The options themselves, or the default options for a grasp type given by name."""
    return PlanOptions(grasp=options) if isinstance(options, str) else options


def plan(model: HandModel, surface, options: PlanOptions | str = PlanOptions()) -> PlanResult:
    """Plan a precision grasp of `surface` by the hand `model`; world = wrist @ H."""
    return run(plan_steps(model, surface, options))


def check_size(model: HandModel, grasp, extents):
    """Refuse an object too large or too small for the grasp type (its principal `extents`,
    largest first)."""
    if grasp not in GRASPS:
        raise PlanningError(f"unknown grasp type {grasp!r}: use {', '.join(GRASPS)}")
    lacking = [f"{d} finger" for d in GRASPS[grasp] if d in model.absent]
    if lacking:
        none = "none" if len(lacking) == 1 else "none of them"
        raise PlanningError(f"a {grasp.lower().replace('_', '-')} grasp needs the {' and the '.join(lacking)}: this "
                            f"hand has {none}: choose a grasp of the digits it has")
    w_min, w_max = aperture_limits(model, grasp)
    narrowest, widest = float(extents[-1]), float(extents[0])
    if narrowest > w_max + SIZE_SLACK:
        raise PlanningError(f"object too large for a {grasp.lower().replace('_', '-')} grasp: it is "
                            f"{narrowest * 100:.1f} cm across at its narrowest, this hand spans at most "
                            f"{w_max * 100:.1f} cm: use a smaller object or a larger hand")
    if widest < w_min - SIZE_SLACK:
        raise PlanningError(f"object too small for a {grasp.lower().replace('_', '-')} grasp: it is at most "
                            f"{widest * 100:.1f} cm across, this grasp needs at least {w_min * 100:.1f} cm: use a "
                            "larger object or a smaller hand")


def checked_options(model: HandModel, options: PlanOptions | str, extents) -> PlanOptions:
    """The options (a grasp type's defaults for a name), refused when they or the object's
    principal `extents` do not fit the grasp."""
    o = options_of(options)
    if o.ranking not in RANKINGS:
        raise PlanningError(f"unknown ranking {o.ranking!r}: use EPSILON or CENTROID")
    if not (0.0 <= o.friction <= 5.0):
        raise PlanningError(f"friction {o.friction} is outside 0-5")
    check_size(model, o.grasp, extents)
    return o


def plan_steps(model: HandModel, surface, options: PlanOptions | str = PlanOptions()):
    """`plan` as a solve that yields (fraction, stage) between its pieces (solver/progress.py)."""
    t0 = time.perf_counter()
    o = checked_options(model, options, surface.extents)
    w_min, w_max = aperture_limits(model, o.grasp)
    rng = np.random.default_rng(o.seed)
    yield 0.0, "reading the surface"
    exact, surface = surface, proxy_for(surface)
    yield 0.05, "finding opposing points"
    pairs = _pairs(model, surface, o, rng, w_min, w_max)
    if pairs is None:
        cone = math.degrees(opposition_limit(o.friction))
        return PlanResult(o.grasp, [], f"no opposing surface points {w_min * 100:.1f}-{w_max * 100:.1f} cm apart "
                                       f"(their line within {cone:.1f} degrees of both inward normals, the friction "
                                       f"cones at friction {o.friction:g})", time.perf_counter() - t0)
    yield 0.1, "placing the wrist"
    cands = screen(model, surface, o.grasp, pairs)
    if cands is None:
        return PlanResult(o.grasp, [], "no wrist pose keeps the palm and the other digits out of the object",
                          time.perf_counter() - t0)
    evaluated = yield from scaled(_refine_steps(model, exact, surface, o, cands), 0.2, 0.7)
    # Nothing valid: the opposition pairs come from a random draw of surface samples, and
    # another draw often finds what this one missed (a soup's good faces, a gear's teeth) in
    # a tenth of the time of the fallbacks below.
    for draw in range(REDRAWS):
        if any(c.valid for c in evaluated):
            break
        start, end = 0.7 + 0.05 * draw / REDRAWS, 0.7 + 0.05 * (draw + 1) / REDRAWS
        yield start, "searching again from new surface points"
        pairs = _pairs(model, surface, o, rng, w_min, w_max)
        cands = None if pairs is None else screen(model, surface, o.grasp, pairs)
        if cands is not None:
            evaluated += yield from scaled(_refine_steps(model, exact, surface, o, cands), start, end)
    if not any(c.valid for c in evaluated):
        evaluated += yield from _fallback_steps(model, exact, surface, o, evaluated, rng)
    yield 0.98, "ranking"
    score(evaluated, exact, o.friction, o.keep)
    ranked = rank(evaluated, o.ranking, o.keep)
    finish(ranked, exact, o.friction)
    reason = None
    if not ranked or not ranked[0].valid:
        counts = Counter(f.split(":")[0] for c in evaluated for f in c.failures)
        top = ", ".join(f"{k} ({v} of {len(evaluated)})" for k, v in counts.most_common(3))
        reason = f"no valid grasp; the constraints that failed most: {top}"
    return PlanResult(o.grasp, ranked, reason, time.perf_counter() - t0, len(evaluated))


def _pairs(model, surface, o: PlanOptions, rng, w_min, w_max):
    """Opposition pairs `w_min`-`w_max` apart from a new draw of surface samples, at the friction's cone."""
    return opposition_pairs(surface, rng, w_min, w_max, opposition_limit(o.friction), square_width(model, o.grasp))


def _validated(model, exact, surface, o: PlanOptions, q, wrist):
    return evaluate(model, exact, o.grasp, q, wrist, o.friction, search_surface=surface, scored=o.keep)


def _refine_steps(model, exact, surface, o: PlanOptions, cands):
    """Refine and validate the screened candidates, anytime: in batches, best screened first,
    until enough are valid. Returns every evaluated candidate."""
    evaluated = []
    total = len(cands["q"])
    start, batch = 0, REFINE_BATCH
    while start < total:
        yield start / total, "fitting the fingers"
        part = {k: v[start:start + batch] for k, v in cands.items()}
        evaluated += _validated(model, exact, surface, o, refine(model, surface, o.grasp, part, exact), part["wrist"])
        start += batch
        found = sum(c.valid for c in evaluated)
        if found >= o.keep:
            break
        batch = next_batch(o.keep - found, found, start)
    return evaluated


def _fallback_steps(model, exact, surface, o: PlanOptions, evaluated, rng):
    """When no structured search found anything valid: a polish of the least bad candidates
    by a generic local optimisation of the whole pose, a dead-zone finish of its poses, and
    whole-pose minimisations from random starts. Returns the candidates they evaluated."""
    def validated(q, wrist):
        return _validated(model, exact, surface, o, q, wrist)

    least_bad = sorted(evaluated, key=lambda c: (len(c.failures), c.metrics["u"]))[:POLISHED]
    polished = validated(*(yield from scaled(polish_steps(model, surface, o.grasp, o.friction, least_bad), 0.75, 0.8)))
    tried = list(polished)
    if not any(c.valid for c in polished):
        # The polish aims at the middle of every tolerance and so stops short of tight fits
        # (five pads around a small ball): finish its poses with the dead-zone penalty.
        finish = polish_steps(model, surface, o.grasp, o.friction, polished, dead_zone=True)
        tried += validated(*(yield from scaled(finish, 0.8, 0.85)))
    if not any(c.valid for c in tried):
        # Last resort, as a generic optimiser would: whole-pose minimisations from a few
        # seeded random starts around a relaxed preshape.
        starts = random_start_steps(model, surface, o.grasp, o.friction, rng, RANDOM_STARTS)
        tried += validated(*(yield from scaled(starts, 0.85, 0.98)))
    return tried
