"""Test Grip (SPEC 11): the engine setup on grasps of known outcome, at two engine settings,
then the API, the stored results, the keyed drops, the operator, the HOLD ranking, and a
scene (with a rigid body world of the user's own) left as it was."""
import json
import sys
from pathlib import Path

import bpy
import numpy as np
import pytest

from blender_helpers import full_state, state_diff
from handshape_addon import api, grip
from handshape_addon.errors import HandshapeError
from handshape_addon.solver import hold, hold_mujoco

PAD = 0.008  # skin radius of the test capsules
# The settings the product uses, and a step half as long: a known outcome must not depend on them.
ENGINES = {"product": hold_mujoco.ENGINE, "finer": hold_mujoco.Engine(timestep=hold_mujoco.ENGINE.timestep / 2)}


def capsule(point, axis=(0.0, 0.0, 1.0), length=0.02):
    point, half = np.asarray(point, float), np.asarray(axis, float) * length / 2
    return point - half, point + half, PAD


def box_at(centre):
    return api.add_object(shape="BOX", dimensions=(0.04, 0.06, 0.08), location=tuple(centre))


def simulate(segments, target, friction, engine):
    return grip.simulate_segments(bpy.context.scene.handshape.hand, target, segments, friction, engine)[0]


@pytest.fixture
def hand():
    return api.add_hand(location=(-0.5, 0.0, 0.0))  # out of the way: the known cases bring their own skins


@pytest.mark.parametrize("engine", ENGINES)
def test_known_outcomes(hand, engine):
    engine = ENGINES[engine]
    centre = np.array([0.3, 0.05, 0.0])
    box = box_at(centre)
    pinch = [capsule(centre + [0.02 + PAD, 0, 0]), capsule(centre - [0.02 + PAD, 0, 0])]
    held = simulate(pinch, box, 0.5, engine)
    assert held.holds and held.pads == 2, held.directions
    slipping = simulate(pinch, box, 0.05, engine)
    assert not slipping.holds and slipping.held_count <= 2, slipping.directions
    # Gravity into a pad is held even without friction; along the faces it slides out.
    assert all(shift >= hold.MAX_SHIFT for shift, _ in slipping.directions[2:])
    adjacent = [capsule(centre + [0.02 + PAD, 0, 0]), capsule(centre + [0, 0.03 + PAD, 0])]
    assert simulate(adjacent, box, 0.5, engine).held_count <= 2
    box.location.x += 1.0
    sphere_centre = np.array([1.3, 0.05, 0.0])
    sphere = api.add_object(shape="SPHERE", dimensions=(0.05,) * 3, location=tuple(sphere_centre))
    tripod = [capsule(sphere_centre + (0.025 + PAD) * np.array([np.cos(a), np.sin(a), 0.0]))
              for a in np.radians([90.0, 210.0, 330.0])]
    assert simulate(tripod, sphere, 0.5, engine).holds


def test_an_open_hand_drops_its_object():
    hand = api.add_hand()
    box = box_at((0.1, 0.12, 0.0))  # beside the open palm, touching nothing
    result = api.test_grip(hand, box)
    assert result.pads == 0 and result.held_count == 0
    assert all(shift >= hold.MAX_SHIFT for shift, _ in result.directions)


def planned_pinch():
    hand = api.add_hand()
    box = box_at((0.3, 0.05, 0.0))
    assert api.calculate(hand, box, "PINCH").valid
    return hand, box


def add_users_rigid_body_world():
    """The user's own simulation: a world with a falling cube, its cache and gravity set."""
    scene = bpy.context.scene
    bpy.ops.rigidbody.world_add()
    bpy.ops.mesh.primitive_cube_add(size=0.1, location=(1.0, 1.0, 1.0))
    bpy.ops.rigidbody.object_add(type="ACTIVE")
    world = scene.rigidbody_world
    world.substeps_per_frame, world.solver_iterations = 7, 13
    world.point_cache.frame_end = 77
    scene.gravity = (0.0, 0.0, -3.0)


def rigid_body_state():
    scene = bpy.context.scene
    world = scene.rigidbody_world
    return (world.collection.name, sorted(o.name for o in world.collection.objects), world.substeps_per_frame,
            world.solver_iterations, world.point_cache.frame_start, world.point_cache.frame_end, world.enabled,
            tuple(scene.gravity), scene.use_gravity, len(bpy.data.scenes),
            {o.name: (o.rigid_body.type, o.rigid_body.mass, o.rigid_body.collision_shape)
             for o in bpy.data.objects if o.rigid_body})


def test_test_grip_stores_its_figures_and_leaves_the_scene_as_it_was():
    hand, box = planned_pinch()
    add_users_rigid_body_world()
    before, bodies = full_state(), rigid_body_state()
    result = api.test_grip(hand, box, friction=0.5)
    assert len(result.directions) == 6 and result.pads >= 2
    stored = hand.handshape.candidates[0].hold
    assert stored.tested and stored.holds == result.holds and stored.held == result.held_count
    assert list(stored.shift) == pytest.approx([d[0] for d in result.directions], abs=1e-6)
    assert list(stored.turn) == pytest.approx([d[1] for d in result.directions], abs=1e-4)
    assert stored.friction == pytest.approx(0.5)
    assert rigid_body_state() == bodies
    after = full_state()
    holds = [[c.pop("hold") for c in state["objects"][hand.name]["handshape"]["candidates"]]
             for state in (before, after)]
    assert not state_diff(before, after)  # all else as it was, the user's rigid body world too
    assert not holds[0][0]["tested"] and holds[1][0]["tested"] and holds[1][1:] == holds[0][1:]


def test_a_hand_not_posed_as_its_candidate_keeps_the_result_to_itself():
    hand, box = planned_pinch()
    api.set_joint_angles(hand, {"index_mcp": 5.0})
    api.test_grip(hand, box)
    assert not hand.handshape.candidates[0].hold.tested


def test_the_drops_can_be_keyed():
    hand, box = planned_pinch()
    scene = bpy.context.scene
    scene.frame_set(10)
    rest = np.array(box.matrix_world)
    api.test_grip(hand, box, key_motion=True)
    from bpy_extras import anim_utils
    action = box.animation_data.action
    slot = getattr(box.animation_data, "action_slot", None)
    curves = (anim_utils.action_get_channelbag_for_slot(action, slot).fcurves if slot is not None
              else action.fcurves)
    frames = sorted({k.co[0] for fc in curves for k in fc.keyframe_points})
    assert frames[0] == 10 and len(frames) > 6 * 3
    scene.frame_set(10)
    assert np.array(box.matrix_world) == pytest.approx(rest, abs=1e-6)
    scene.frame_set(int(frames[-1]))
    assert np.array(box.matrix_world) == pytest.approx(rest, abs=1e-6)  # back in place after the six


def test_operator_reports_per_direction():
    hand, box = planned_pinch()
    assert bpy.ops.handshape.test_grip() == {"FINISHED"}
    assert hand.handshape.candidates[0].hold.tested


def test_hold_ranking_simulates_the_best_candidates_and_orders_by_directions_held():
    hand = api.add_hand()
    box = box_at((0.3, 0.05, 0.0))
    result = api.calculate(hand, box, "PINCH", ranking="HOLD")
    assert result.valid
    tested = [c for c in hand.handshape.candidates if c.hold.tested]
    assert 1 <= len(tested) <= grip.HOLD_SIMULATED
    assert hand.handshape.candidates[0].hold.tested
    held = [c.hold.held for c in tested]
    assert held == sorted(held, reverse=True)


def spur_gear():
    """A 9 cm spur gear 1.6 cm thick, which the palm normal's wrap drops (its palm flat on a face)."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
    import corpus_meshes
    return next(c for c in corpus_meshes.cases() if c.name == "gear/spur-20-0").build()


def test_the_best_hold_approach_keeps_a_wrap_that_holds_where_the_palm_normals_drops():
    hand = api.add_hand()
    gear = spur_gear()
    api.wrap(hand, gear)
    dropped = api.test_grip(hand, gear)
    assert not dropped.holds
    result = api.wrap(hand, gear, approach="HOLD")
    assert any(n.startswith("Best Hold: the palm came ") for n in result.notes)
    stored = hand.handshape.wrap_hold
    assert stored.tested and stored.holds
    # Test Grip of the keyed pose the Wrap leaves agrees with the check it chose by.
    again = api.test_grip(hand, gear)
    assert again.holds and again.held_count == 6
    assert result.max_penetration <= 0.5e-3 and result.contacts


def test_the_command_line_wraps_with_the_best_hold_approach(tmp_path):
    gear = spur_gear()
    for obj in bpy.data.objects:
        obj.select_set(obj == gear)
    bpy.ops.wm.stl_export(filepath=str(tmp_path / "gear.stl"), export_selected_objects=True)
    from handshape_addon import cli
    out = tmp_path / "gear.jsonl"
    assert cli.command(["grasp", "--input", str(tmp_path / "gear.stl"), "--type", "WRAP", "--approach", "HOLD",
                        "--physics", "--json", str(out)]) == 0
    record = json.loads(out.read_text())
    assert record["valid"] and record["holds"] and record["held_directions"] == 6
    assert any(n.startswith("Best Hold: the palm came ") for n in record["notes"])


def test_the_best_hold_approach_is_refused_with_the_wrist_kept_and_changes_nothing():
    hand = api.add_hand()
    box = box_at((0.3, 0.05, 0.0))
    before = full_state()
    with pytest.raises(HandshapeError, match="Best Hold approach chooses where the palm comes from"):
        api.wrap(hand, box, approach="HOLD", wrist="KEEP")
    assert not state_diff(before, full_state())


def test_a_pinch_scores_a_soft_finger_epsilon():
    hand, _ = planned_pinch()
    best = hand.handshape.candidates[0]
    assert best.epsilon > 0.0 and best.epsilon_hard == 0.0 and best.force_closure


def test_a_ring_collides_as_its_convex_pieces_not_its_hull():
    """A ring on a rod through its hole: as one hull it would swallow the rod; as pieces it
    hangs on it sideways and slides off along it."""
    api.add_hand(location=(-0.5, 0.0, 0.0))
    bpy.ops.mesh.primitive_torus_add(major_radius=0.035, minor_radius=0.012, location=(0.3, 0.05, 0.0))
    ring = bpy.context.active_object
    rod = [(np.array([0.3, 0.05, -0.05]), np.array([0.3, 0.05, 0.05]), 0.012)]  # 11 mm inside the hole's rim
    result = simulate(rod, ring, 0.5, None)
    assert result.pads == 0
    sideways, along = result.directions[:4], result.directions[4:]
    assert all(shift < hold.MAX_SHIFT for shift, _ in sideways), result.directions
    assert all(shift >= hold.MAX_SHIFT for shift, _ in along), result.directions


def test_batch_physics_adds_the_hold_of_each_valid_line(tmp_path):
    import json

    from handshape_addon import cli
    bpy.ops.wm.read_homefile(use_empty=True)
    bpy.ops.mesh.primitive_cylinder_add(radius=0.02, depth=0.1)
    bpy.ops.wm.obj_export(filepath=str(tmp_path / "can.obj"))
    bpy.ops.wm.read_homefile(use_empty=True)
    out = tmp_path / "lines.jsonl"
    assert cli.command(["grasp", "--input", str(tmp_path / "can.obj"), "--type", "TRIPOD,WRAP", "--candidates", "2",
                        "--physics", "--json", str(out)]) == 0
    lines = [json.loads(line) for line in out.read_text().splitlines()]
    assert [(line["grasp"], line["rank"]) for line in lines] == [("TRIPOD", 1), ("TRIPOD", 2), ("WRAP", 1)]
    assert lines[0]["valid"] and lines[2]["valid"]
    for line in lines:
        if not line["valid"]:
            assert "holds" not in line  # only a valid grasp is simulated
            continue
        assert line["hold_pads"] >= 3, line
        rows = line["hold_directions"]
        assert [r["gravity"] for r in rows] == ["+x", "-x", "+y", "-y", "+z", "-z"]
        for r in rows:
            assert r["held"] == (r["displacement"] < hold.MAX_SHIFT and r["rotation_deg"] < hold.MAX_TURN)
        assert line["holds"] == all(r["held"] for r in rows)
        assert line["held_directions"] == sum(r["held"] for r in rows)
    # The line's figures are Test Grip's: the same pose simulated again gives the same result.
    bpy.ops.wm.read_homefile(use_empty=True)
    bpy.ops.wm.obj_import(filepath=str(tmp_path / "can.obj"))
    can = bpy.context.selected_objects[0]
    hand = api.add_hand(location=tuple(np.array(can.location) - np.array((0.3, 0.05, 0.0))))
    wrap = api.wrap(hand, can)
    again = grip.simulate_segments(hand, can, grip.candidate_segments(hand, api.model_for(hand), wrap.angles,
                                                                      wrap.wrist), 0.5)[0]
    assert again.held == [r["held"] for r in lines[2]["hold_directions"]]
