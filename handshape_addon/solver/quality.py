"""Grasp quality of a set of point contacts with Coulomb friction.

Contacts are arrays: points (N, 3) on the object surface and INWARD unit normals (N, 3),
pointing into the object, the direction a fingertip pushes. Metres and radians throughout.

Measures
    u            the thesis centroid measure: distance from the object's centre of mass to
                 the mean of the contact points (smaller is better).
    epsilon      Ferrari-Canny L1 quality: the radius of the largest wrench ball centred at
                 the origin inside the convex hull of the primitive contact wrenches.
    antipodal    Nguyen's two-contact force-closure test.

Convention for epsilon (it reproduces the reference values 0.276 for mu = 0.5 and 0.162 for
mu = 0.3: three contacts 120 degrees apart on a sphere's equator, torque_scale = radius)
    - each friction cone is a polygon of `edges` (8) edge forces f = n + mu t with |t| = 1,
      NOT normalised: every edge has unit normal component;
    - torques are (p - centre_of_mass) x f divided by torque_scale, the object's radius
      (Surface.torque_scale), so forces and torques are commensurate and epsilon does not
      depend on the object's size;
    - the polygon's phase is fixed to the contact set, not to world axes (see
      primitive_wrenches), so epsilon does not change when the grasp is moved or rotated.
      Normalised edges give 0.247 / 0.155 instead; torque_scale = 1 m with a 0.03 m sphere
      gives 0.0086 / 0.0051; polygons turned by half an edge step (22.5 degrees) about
      their normals give 0.267 / 0.155.

Contact models for epsilon (`contact`)
    HARD  point contacts with Coulomb friction: the reference above. Two of them cannot resist
          torque about the line between them, so every pinch scores 0.
    SOFT  soft-finger contacts (GraspIt!: Ciocarlie, Lackner and Allen 2007): a skin pad
          presses a patch, not a point, and friction over the patch resists torque about the
          normal up to tau_n <= gamma f_n. Each cone gains two pure-torsion edges
          (n, +-gamma n), the poles of the elliptic limit surface, so the linearised set is
          inscribed in the soft-finger cone. The torsional coefficient gamma is a length,
          that of a Hertzian patch with Coulomb friction over it (Johnson, Contact Mechanics,
          eq. 7.25): gamma = 3 pi / 16 * mu * a, with the patch radius a = sqrt(2 R d) of a
          pad of skin radius R = 8 mm (the fingertips' 7.5-9.5 mm at HL 0.19) pressed d = 1 mm
          (the press of the physics check, SPEC 11): a = 4 mm, gamma = 1.18 mm at mu = 0.5.
          The default: the planner's contacts are all skin pads.
"""
from __future__ import annotations

import numpy as np

FORCE_CLOSURE_MIN_EPSILON = 1e-9
# Wrench sets whose singular values fall below this fraction of the largest span fewer than
# six dimensions: the hull has no interior and qhull would either fail or return slivers.
_WRENCH_RANK_RTOL = 1e-9
# Below this length a tangent projection is too short to give a direction.
_SHORT_PROJECTION = 1e-6
# Principal spreads of the contacts closer than this fraction of the largest are equal: their
# axes are not unique.
_DEGENERATE_RTOL = 1e-6
CONTACT_MODELS = ("SOFT", "HARD")
PAD_PATCH_RADIUS = float(np.sqrt(2 * 0.008 * 0.001))  # metres, see SOFT above


def torsional_coefficient(mu, patch_radius=PAD_PATCH_RADIUS) -> float:
    """gamma (metres): the largest torque about the normal per unit normal force of a pad."""
    return 3.0 * np.pi / 16.0 * mu * patch_radius


def _spanned(singular):
    """Which of the singular values (largest first) of a wrench set span a dimension of it."""
    return singular > _WRENCH_RANK_RTOL * max(singular[0], 1e-300)


def _torsion_for(contact, mu):
    if contact not in CONTACT_MODELS:
        raise ValueError(f"unknown contact model {contact!r}: use {' or '.join(CONTACT_MODELS)}")
    return torsional_coefficient(mu) if contact == "SOFT" else 0.0


def _points(points):
    return np.atleast_2d(np.asarray(points, float))


def _unit_normals(normals):
    # Unnormalised normals would silently widen or narrow the friction cones.
    normals = np.atleast_2d(np.asarray(normals, float))
    return normals / np.linalg.norm(normals, axis=-1, keepdims=True)


def centroid_quality(centre_of_mass, points) -> float:
    """Thesis measure u = ||g_o - g_c||, g_c the mean of the contact points (N, 3)."""
    points = _points(points)
    return float(np.linalg.norm(np.asarray(centre_of_mass, float) - points.mean(axis=0)))


def _tangent_bases(normals, reference=None):
    """Orthonormal t1, t2 with (t1, t2, n) right-handed; t1 follows `reference` when given.

    Without a usable reference, t1 comes from the world axis least aligned with n: its
    tangent projection is at least sqrt(2/3) long, so the basis is well defined for any n.
    """
    least_aligned = np.eye(3)[np.argmin(np.abs(normals), axis=-1)]
    helper = least_aligned if reference is None else np.broadcast_to(reference, normals.shape)
    t1 = helper - np.sum(helper * normals, axis=-1, keepdims=True) * normals
    too_short = np.linalg.norm(t1, axis=-1) < _SHORT_PROJECTION
    fallback = least_aligned - np.sum(least_aligned * normals, axis=-1, keepdims=True) * normals
    t1 = np.where(too_short[:, None], fallback, t1)
    t1 /= np.linalg.norm(t1, axis=-1, keepdims=True)
    return t1, np.cross(normals, t1)


def friction_cone_edges(normals, mu, edges=8, reference=None):
    """Edge forces (N, edges, 3) of the polygonal friction cones around inward normals.

    f_j = n + mu (cos th_j t1 + sin th_j t2), th_j = 2 pi j / edges, not normalised, so
    the polygon is inscribed in the cone of half angle atan(mu). `reference` ((3,) or (N, 3))
    orients t1 along its projection on each tangent plane; by default t1 is built from
    the world axis least aligned with n.
    """
    normals = _unit_normals(normals)
    t1, t2 = _tangent_bases(normals, reference)
    theta = 2.0 * np.pi * np.arange(edges) / edges
    tangents = (np.cos(theta)[None, :, None] * t1[:, None, :]
                + np.sin(theta)[None, :, None] * t2[:, None, :])
    return normals[:, None, :] + mu * tangents


def _grasp_fixed_references(points, normals, centre_of_mass):
    """Per contact, a direction attached to the contact set to orient its cone polygon.

    A discretised cone makes epsilon depend on the polygon's phase (up to ~3% with 8 edges),
    so a phase tied to world axes would change epsilon when the grasp is rotated. The
    principal axes of the contact points rotate with the grasp: use the flattest one (the
    plane normal of three contacts), or the broadest where a normal lies within 30 degrees
    of it; one of the two is always at least 60 degrees from n. An axis's sign is arbitrary,
    which turns the polygon by half a turn: the same polygon for an even number of edges.
    Where an axis is not unique, the eigensolver's pick would follow rounding, so it is
    replaced by one the contacts define. No flattest axis (collinear contacts, e.g. every
    pair): across the broadest, the direction to the centre of mass, else the normals' mean
    part across it, else the world axis least aligned with it (the grasp is then symmetric
    about it). No broadest axis (equal spread in the plane, e.g. an equilateral triangle):
    each contact's own direction from the centre of the contacts, in that plane. Where
    neither is unique (contacts at a regular tetrahedron's vertices) the phase is whatever
    the eigensolver returns, and epsilon may move by those few percent when such a grasp is
    moved or rotated.
    """
    centre = points.mean(axis=0)
    spread = points - centre
    spreads, axes = np.linalg.eigh(spread.T @ spread)
    flattest, broadest = axes[:, 0], axes[:, -1]
    tie = _DEGENERATE_RTOL * spreads[2]
    if spreads[1] - spreads[0] <= tie < spreads[2] - spreads[1]:
        length = np.sqrt(spreads[2])
        for across, shortest in ((np.asarray(centre_of_mass, float) - centre, _SHORT_PROJECTION * length),
                                 (normals.sum(axis=0), _SHORT_PROJECTION),
                                 (np.eye(3)[np.argmin(np.abs(broadest))], 0.0)):
            across = across - (across @ broadest) * broadest
            if np.linalg.norm(across) > shortest:
                flattest = across / np.linalg.norm(across)
                break
    elif spreads[2] - spreads[1] <= tie < spreads[1] - spreads[0]:
        own = spread - np.outer(spread @ flattest, flattest)
        size = np.linalg.norm(own, axis=1, keepdims=True)
        broadest = np.where(size > _SHORT_PROJECTION * np.sqrt(spreads[2]), own / np.maximum(size, 1e-300), broadest)
    sin_to_flattest = np.linalg.norm(np.cross(normals, flattest), axis=-1)
    return np.where((sin_to_flattest < 0.5)[:, None], broadest, flattest)


def primitive_wrenches(points, normals, centre_of_mass, torque_scale, mu, edges=8, torsion=0.0):
    """Wrenches (N * edges, 6) = (f, (p - com) x f / torque_scale), contact-major order; with a
    torsional coefficient `torsion` (metres, soft fingers), two more per contact after those:
    (n, ((p - com) x n +- torsion n) / torque_scale).

    The cone polygons are oriented by the contact set's principal axes, so the wrenches
    rotate with the grasp (see _grasp_fixed_references).
    """
    points, normals = _points(points), _unit_normals(normals)
    forces = friction_cone_edges(normals, mu, edges, _grasp_fixed_references(points, normals, centre_of_mass))
    arms = points - np.asarray(centre_of_mass, float)
    torques = np.cross(arms[:, None, :], forces) / torque_scale
    wrenches = np.concatenate([forces, torques], axis=-1).reshape(-1, 6)
    if torsion <= 0.0:
        return wrenches
    spin = np.cross(arms, normals)[:, None, :] + np.array([1.0, -1.0])[None, :, None] * torsion * normals[:, None, :]
    twists = np.concatenate([np.repeat(normals[:, None, :], 2, axis=1), spin / torque_scale], axis=-1)
    return np.concatenate([wrenches, twists.reshape(-1, 6)])


def epsilon(points, normals, centre_of_mass, torque_scale, mu=0.5, edges=8, contact="HARD") -> float:
    """Ferrari-Canny L1 epsilon of the contacts, signed, for a contact model (HARD or SOFT).

    With the hull's facets written n_k . w + b_k <= 0 (unit n_k), the left side at the
    origin is b_k, so epsilon = -max_k b_k:
      origin strictly inside:  the distance to the nearest facet hyperplane, > 0;
      origin outside:          minus the largest facet violation, < 0;
    hence epsilon >= 0 exactly when the origin is in the hull.
    A wrench set of rank < 6 (one or two contacts: two cannot resist torque about the
    line through them; frictionless contacts) has a hull without interior, so no wrench
    ball fits: 0.0 when the origin is in that flat hull (an antipodal pair), and otherwise
    the same signed measure taken in the span of the wrenches, < 0. A hull qhull cannot
    build gives 0.0. Soft contacts add torsion: two of them then span all six dimensions.
    """
    wrenches = primitive_wrenches(points, normals, centre_of_mass, torque_scale, mu, edges, _torsion_for(contact, mu))
    if len(wrenches) < 7:  # a 6-D hull needs at least seven vertices
        return 0.0
    _, singular, axes = np.linalg.svd(wrenches, full_matrices=False)
    rank = int(np.sum(_spanned(singular)))
    if rank == 6:
        return _signed_depth(wrenches)
    cones = wrenches[:len(_points(points)) * edges, :3].reshape(-1, edges, 3)
    if rank == 5 and _strictly_antipodal(_points(points), _unit_normals(normals), cones):
        # The origin is then inside the flat hull (depth > 0), so the answer is 0.0 without it.
        return 0.0
    return min(0.0, _signed_depth(wrenches @ axes[:rank].T))


def hard_and_soft_epsilon(points, normals, centre_of_mass, torque_scale, mu=0.5, edges=8) -> tuple[float, float]:
    """`epsilon` of the HARD and of the SOFT contact model, as two calls would give them.

    The soft set is the hard set's wrenches and two torsion wrenches per contact. When both
    span all six dimensions, qhull builds the hard hull and adds the torsion wrenches to it:
    about two thirds of the time of building both (each hull is checked as `_hull_equations`
    checks one, and anything it cannot vouch for is built on its own)."""
    points, normals = _points(points), _unit_normals(normals)
    soft = primitive_wrenches(points, normals, centre_of_mass, torque_scale, mu, edges, _torsion_for("SOFT", mu))
    hard = soft[:len(points) * edges]
    both = _shared_hull_depths(hard, soft) if len(hard) >= 7 and _spans_six(hard) else None
    if both is None:
        return (epsilon(points, normals, centre_of_mass, torque_scale, mu, edges),
                epsilon(points, normals, centre_of_mass, torque_scale, mu, edges, contact="SOFT"))
    return both


def _spans_six(wrenches):
    """Rank 6, and not on a hyperplane missing the origin: `_signed_depth` would ask the hull."""
    return all(_spanned(np.linalg.svd(w, compute_uv=False)).all() for w in (wrenches, wrenches - wrenches.mean(axis=0)))


def _shared_hull_depths(hard, soft):
    """(-max_k b_k) of the hard wrenches' hull and of the soft ones' (see epsilon), from one
    incremental qhull, or None when either hull is not vouched for."""
    from scipy.spatial import ConvexHull, QhullError

    try:
        hull = ConvexHull(hard.copy(), incremental=True, qhull_options="Q0")
        try:
            hard_equations = hull.equations
            hull.add_points(soft[len(hard):].copy())
            soft_equations = hull.equations
        finally:
            hull.close()
    except QhullError:
        return None
    if not (_is_hull(hard, hard_equations) and _is_hull(soft, soft_equations)):
        return None
    return float(-hard_equations[:, -1].max()), float(-soft_equations[:, -1].max())


def _strictly_antipodal(points, normals, forces, tol=1e-9):
    """Whether the line between two contacts lies strictly inside both polygonal friction
    cones, `forces` (2, edges, 3) their edges in order around each inward normal.

    Then a force along the line at one contact and its opposite at the other are positive
    combinations of every edge, and they balance (no torque: both act along the line), so
    the origin is a positive combination of all the primitive wrenches: inside their hull,
    not on its boundary. Near a cone's face this says False and the hull decides.
    """
    if len(points) != 2:
        return False
    with np.errstate(invalid="ignore", divide="ignore"):
        for i in (0, 1):
            d = points[1 - i] - points[i]
            d = d / np.linalg.norm(d)
            f = forces[i]
            inward = np.cross(f, np.roll(f, -1, axis=0))       # normals of the cone's faces
            inward *= np.sign(inward @ normals[i])[:, None]
            inward /= np.linalg.norm(inward, axis=1, keepdims=True)
            if not np.all(inward @ d > tol):
                return False
    return True


def _signed_depth(wrenches):
    """-max_k b_k of the hull of wrenches (N, r) that span their r dimensions (see epsilon)."""
    if wrenches.shape[1] == 1:
        return float(min(wrenches.max(), -wrenches.min()))
    # Wrenches on a hyperplane of their span that misses the origin (frictionless contacts
    # whose normals point to one side): the origin is as far outside as that hyperplane.
    centred = wrenches - wrenches.mean(axis=0)
    _, singular, axes = np.linalg.svd(centred, full_matrices=False)
    flat = ~_spanned(singular)
    if flat.any():
        return -float(np.linalg.norm(axes[flat] @ wrenches.mean(axis=0)))
    equations = _hull_equations(wrenches)
    return 0.0 if equations is None else float(-equations[:, -1].max())


_FACET_SLACK = 1e-10  # of the wrenches' scale: how far past a facet a point may lie in an accepted hull


def _is_hull(wrenches, equations):
    """Whether no wrench lies outside any of the facets: a closed facet set that every point is
    inside is the points' hull."""
    return (wrenches @ equations[:, :-1].T + equations[:, -1]).max() <= _FACET_SLACK * np.abs(wrenches).max()


def _hull_equations(wrenches):
    """Facet equations of the wrenches' hull, or None when qhull cannot build it.

    The cone edges of a contact lie on a circle in a 2-D plane of wrench space, so most of
    qhull's time goes into merging the facets these near-degeneracies cut (Qx, its default in
    6-D). Without merging (Q0) it is about twice as fast and agrees to 1e-15, when it finishes:
    it raises on a precision problem it cannot resolve, and a hull it does return is taken only
    if no wrench lies outside any of its facets (a closed facet set that every point is inside
    is the hull). Anything else is built again with the merging."""
    from scipy.spatial import ConvexHull, QhullError

    try:
        # Some qhull options rescale the input in place: a copy keeps the wrenches as they were.
        equations = ConvexHull(wrenches.copy(), qhull_options="Q0").equations
        if _is_hull(wrenches, equations):
            return equations
    except QhullError:
        pass
    try:
        return ConvexHull(wrenches).equations
    except QhullError:
        return None


def _force_closure_from(epsilon_value: float) -> bool:
    return epsilon_value > FORCE_CLOSURE_MIN_EPSILON


def force_closure(points, normals, centre_of_mass, torque_scale, mu=0.5, edges=8, contact="HARD") -> bool:
    """Whether the contacts resist every wrench: epsilon strictly positive."""
    return _force_closure_from(epsilon(points, normals, centre_of_mass, torque_scale, mu, edges, contact))


def _angle(a, b) -> float:
    # atan2 keeps precision near 0 and pi, where arccos of a dot product loses it.
    return float(np.arctan2(np.linalg.norm(np.cross(a, b)), np.dot(a, b)))


def antipodal(p1, n1, p2, n2, mu=0.5) -> tuple[bool, float]:
    """Nguyen's two-contact force closure: is the line p1-p2 inside both friction cones?

    With inward normals, p2 - p1 must be within atan(mu) of n1 and p1 - p2 within atan(mu)
    of n2. Returns (ok, margin), margin = atan(mu) - the larger angle, in radians.
    """
    p1, n1, p2, n2 = (np.asarray(v, float) for v in (p1, n1, p2, n2))
    worst = max(_angle(p2 - p1, n1), _angle(p1 - p2, n2))
    margin = float(np.arctan(mu)) - worst
    return margin >= 0.0, margin


def hard_epsilon(points, normals, centre_of_mass, torque_scale, mu=0.5) -> float:
    """The hard-point reference epsilon exactly as grasp_metrics reports it."""
    return epsilon(_points(points), _unit_normals(normals), centre_of_mass, torque_scale, mu)


def grasp_metrics(points, normals, centre_of_mass, torque_scale, mu=0.5, contact="SOFT", hard=True) -> dict:
    """u, epsilon (of the `contact` model) and force_closure from it, epsilon_hard (the hard-point
    reference, whatever the model), and for exactly two contacts the antipodal test.

    With hard=False and another model, epsilon_hard is left None (its hull is as costly as
    epsilon's): for a caller that fills it only where it is shown."""
    points, normals = _points(points), _unit_normals(normals)
    if contact == "HARD":
        hard = eps = epsilon(points, normals, centre_of_mass, torque_scale, mu)
    elif hard and contact == "SOFT":
        hard, eps = hard_and_soft_epsilon(points, normals, centre_of_mass, torque_scale, mu)
    else:
        hard = epsilon(points, normals, centre_of_mass, torque_scale, mu) if hard else None
        eps = epsilon(points, normals, centre_of_mass, torque_scale, mu, contact=contact)
    pair = antipodal(points[0], normals[0], points[1], normals[1], mu) if len(points) == 2 else None
    return {
        "u": centroid_quality(centre_of_mass, points),
        "epsilon": eps,
        "epsilon_hard": hard,
        "force_closure": _force_closure_from(eps),
        "antipodal": None if pair is None else pair[0],
        "antipodal_margin_deg": None if pair is None else float(np.degrees(pair[1])),
    }
