"""Stage 2: the opposition library really opposes the thumb pad to the virtual finger."""
import math

import numpy as np
import pytest

from handshape_addon.solver import forward_kinematics, load_model
from handshape_addon.solver.precision import GRASPS, aperture_limits
from handshape_addon.solver.precision.contacts import contact_frames
from handshape_addon.solver.precision.templates import (LIBRARY_OPPOSITION, THIN_OPPOSITION, forget_libraries,
                                                        opposition_library, square_width, templates)


@pytest.mark.parametrize("side", ["RIGHT", "LEFT"])
@pytest.mark.parametrize("grasp", sorted(GRASPS))
def test_library_thumb_pads_face_along_the_opposition_axis(grasp, side):
    model = load_model(side=side)
    lib = opposition_library(model, grasp)
    assert model.within_limits(lib["q"]).all()
    pick = np.linspace(0, len(lib["q"]) - 1, 25).astype(int)
    pose = forward_kinematics(model, lib["q"][pick])
    _, thumb_out = contact_frames(model, grasp, pose, "thumb", 0.5)
    # The thumb pad faces the virtual finger: its outward pad direction along the axis toward it.
    angle = np.degrees(np.arccos(np.clip(np.einsum("ni,ni->n", thumb_out, lib["axis"][pick]), -1, 1)))
    limit = THIN_OPPOSITION.get(grasp, LIBRARY_OPPOSITION)
    assert np.all(angle <= math.degrees(limit) + 45.0)  # the pad spans a range of fractions
    assert np.all(lib["error"] <= limit)
    # Only where the thumb cannot face it squarely (a thin object in a key pinch) is it oblique.
    oblique = lib["error"] > LIBRARY_OPPOSITION
    assert not oblique.any() or lib["width"][oblique].max() < lib["width"][~oblique].min()
    lo, hi = aperture_limits(model, grasp)
    assert 0 < lo < hi < 0.16


def test_templates_are_near_the_asked_width():
    model = load_model()
    lib = opposition_library(model, "TRIPOD")
    tpl = templates(model, "TRIPOD", [0.04])
    assert tpl["ok"].any()
    picked = tpl["q"][0][tpl["ok"][0]]
    widths = [lib["width"][np.flatnonzero((lib["q"] == q).all(axis=1))[0]] for q in picked]
    assert np.all(np.abs(np.array(widths) - 0.04) <= 0.1 * 0.04 + 3e-3)


def test_a_key_pinch_takes_thin_objects_obliquely():
    # A card or a key between the thumb pad and the index's side: the library reaches widths
    # of a few millimetres, below the ones where the thumb faces the side squarely.
    model = load_model()
    lo, _ = aperture_limits(model, "LATERAL")
    assert lo <= 0.004 < square_width(model, "LATERAL")
    assert aperture_limits(model, "FIVE_FINGER")[0] == square_width(model, "FIVE_FINGER")
    for grasp in ("PINCH", "TRIPOD"):  # the thumb turned in its plane below its square widths
        assert aperture_limits(model, grasp)[0] < square_width(model, grasp)


def test_oblique_templates_only_where_no_square_one_is_near():
    # The square poses pick exactly as they would without the oblique ones; a width too thin
    # for them takes oblique ones only.
    model = load_model()
    lib = opposition_library(model, "LATERAL")
    oblique = lib["error"] > LIBRARY_OPPOSITION
    assert oblique.any() and not oblique[:lib["square"]].any() and oblique[lib["square"]:].all()
    tpl = templates(model, "LATERAL", [0.003, 0.03])
    rows = [[np.flatnonzero((lib["q"] == q).all(axis=1))[0] for q in tpl["q"][k][tpl["ok"][k]]] for k in range(2)]
    assert rows[0] and oblique[rows[0]].all()
    assert rows[1] and not oblique[rows[1]].any()


def test_templates_with_fewer_thin_poses_than_picks(monkeypatch):
    """A library with only two oblique thin poses (a hand of other proportions can have few)
    still gives every width its picks: the thin ones where no square pose is near, and the
    rest marked not ok, never an error."""
    model = load_model()
    full = opposition_library(model, "LATERAL")
    square = full["square"]
    keep = np.r_[np.arange(square), square + np.argsort(full["width"][square:])[:2]]
    lib = {k: (v[keep] if isinstance(v, np.ndarray) and len(v) == len(full["q"]) else v) for k, v in full.items()}
    monkeypatch.setattr("handshape_addon.solver.precision.templates.opposition_library", lambda m, g: lib)
    thin_width = float(lib["width"][square:].min())
    tpl = templates(model, "LATERAL", [thin_width, 0.03])
    assert tpl["q"].shape[:2] == tpl["ok"].shape
    picked = tpl["q"][0][tpl["ok"][0]]
    assert 1 <= len(picked) <= 2 * len(np.unique(lib["variant"]))
    assert all(np.flatnonzero((lib["q"] == q).all(axis=1))[0] >= square for q in picked)
    assert tpl["ok"][1].any()


def rigify_hand():
    from character_armatures import RIGIFY_METARIG, armature
    from handshape_addon.solver.character import recognise
    from handshape_addon.solver.character_hand import character_model
    from handshape_addon.solver.character_model import measure
    from handshape_addon.solver.character_skin import scaled_radii

    measurement = measure(recognise(armature(RIGIFY_METARIG, "RIGHT"), "RIGHT"))
    return character_model(measurement, scaled_radii(measurement))


def libraries(model, grasps, monkeypatch):
    """{grasp: (library, the library with the thumb never turned in its plane)}."""
    forget_libraries()
    turned = {g: opposition_library(model, g) for g in grasps}
    forget_libraries()
    with monkeypatch.context() as m:
        m.setattr("handshape_addon.solver.precision.templates.TILTED_THIN", ())
        untilted = {g: opposition_library(model, g) for g in grasps}
    forget_libraries()
    return {g: (turned[g], untilted[g]) for g in grasps}


@pytest.mark.parametrize("hand", ["ours", "rigify"])
def test_a_thumb_that_faces_thin_widths_only_turned_takes_them_turned(hand, monkeypatch):
    # Rigify's thumb turns about its metacarpal's head, nearer the wrist and more palmar than
    # ours: untilted in its flexion plane its pad faces the finger pads squarely only from 5 cm
    # (the IP joint would have to hyperextend); ours from 1.8 cm. Turned by 10 degrees, within
    # the friction cone, each faces thinner ones, and the library takes those below its square
    # widths only; their pairs come after the square ones (square_width).
    model = load_model() if hand == "ours" else rigify_hand()
    for grasp, (lib, untilted) in libraries(model, ("PINCH", "TRIPOD", "FIVE_FINGER"), monkeypatch).items():
        square_min = untilted["width"].min()
        kept = lib["width"] >= square_min
        np.testing.assert_array_equal(lib["q"][kept], untilted["q"])  # the square widths as they were
        assert model.within_limits(lib["q"]).all() and np.all(lib["error"] <= LIBRARY_OPPOSITION)
        if grasp == "FIVE_FINGER":  # four pads crowd around thinner objects: not extended
            assert kept.all(), grasp
            continue
        thin = lib["width"][~kept]
        assert len(thin) and thin.min() <= square_min - 0.005, (grasp, square_min, thin.min())
        assert square_width(model, grasp) == square_min
        # A thin pose's thumb pad faces along the opposition axis as the square ones do.
        pose = forward_kinematics(model, lib["q"][~kept])
        _, thumb_out = contact_frames(model, grasp, pose, "thumb", 0.5)
        angle = np.degrees(np.arccos(np.clip(np.einsum("ni,ni->n", thumb_out, lib["axis"][~kept]), -1, 1)))
        assert np.all(angle <= math.degrees(LIBRARY_OPPOSITION) + 45.0)
    if hand == "rigify":
        assert aperture_limits(model, "PINCH")[0] <= 0.037 and aperture_limits(model, "TRIPOD")[0] <= 0.041
