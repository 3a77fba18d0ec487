"""Calculate and Wrap as stepped solves: progress that rises to the end, and a stop between
two steps (what Esc does in the GUI) that leaves the scene exactly as it was."""
import math

import bpy
import pytest

from blender_helpers import scene_state
from handshape_addon import api
from handshape_addon.blender import keys
from handshape_addon.solver import DOF_NAMES


def _setup():
    hand = api.add_hand()
    target = api.add_object(shape="CYLINDER", dimensions=(0.04, 0.04, 0.10), location=(0.3, 0.05, 0.0))
    return hand, target


def _snapshot(hand):
    return scene_state(), api.get_joint_angles(hand), api.get_wrist(hand), len(hand.handshape.candidates), \
        hand.handshape.wrap_target, sorted(str(fc.data_path) for fc in keys.action_fcurves(hand))


def _steps_of(solve):
    steps = []
    while True:
        try:
            steps.append(next(solve))
        except StopIteration as done:
            return steps, done.value


@pytest.mark.parametrize("job", ["calculate", "wrap"])
def test_progress_rises_to_the_end_and_the_result_is_the_scripted_one(job):
    hand, target = _setup()
    if job == "calculate":
        steps, result = _steps_of(api.calculate_steps(hand, target, "TRIPOD"))
        scripted = api.plan(hand, target, "TRIPOD")
        assert result.valid
        assert [round(a, 9) for a in result.best.angles] == [round(a, 9) for a in scripted.best.angles]
    else:
        steps, result = _steps_of(api.wrap_steps(hand, target))
        assert result.contacts
    fractions = [f for f, _ in steps]
    assert len(steps) >= 4
    assert fractions == sorted(fractions) and 0.0 <= fractions[0] and fractions[-1] <= 1.0
    assert all(isinstance(stage, str) and stage for _, stage in steps)


@pytest.mark.parametrize("job, stop_at", [("calculate", "fitting the fingers"), ("wrap", "closing")])
def test_a_solve_stopped_between_steps_changes_nothing(job, stop_at):
    hand, target = _setup()
    api.set_joint_angles(hand, {"index_mcp": 20.0, "thumb_tr": 30.0})
    hand.animation_data_create()
    before = _snapshot(hand)
    solve = (api.calculate_steps(hand, target, "PINCH") if job == "calculate"
             else api.wrap_steps(hand, target, frame_start=1, frame_end=60))
    for fraction, stage in solve:
        if stage.startswith(stop_at):
            break
    else:
        pytest.fail(f"the {job} never reached '{stop_at}'")
    assert 0.0 < fraction < 1.0
    solve.close()
    assert _snapshot(hand) == before
    assert math.isclose(api.get_joint_angles(hand)["index_mcp"], 20.0, abs_tol=1e-4)


def test_invoke_without_a_window_runs_the_solve_straight_through():
    hand, target = _setup()
    bpy.context.scene.handshape.hand, bpy.context.scene.handshape.target = hand, target
    assert bpy.ops.handshape.calculate("INVOKE_DEFAULT", grasp="PINCH") == {"FINISHED"}
    assert hand.handshape.candidates[0].valid
    stored = list(hand.handshape.candidates[0].angles)
    got = api.get_joint_angles(hand)
    assert all(math.isclose(got[d], math.degrees(a), abs_tol=0.5) for d, a in zip(DOF_NAMES, stored)
               if not d.endswith("_dip"))


def _big_sphere(triangles=250_000):
    """A closed 5 cm UV sphere of about `triangles` triangles, written with foreach_set."""
    import numpy as np
    stacks = int(round((triangles / 4) ** 0.5))
    slices = 2 * stacks
    polar = np.linspace(0, np.pi, stacks + 1)[1:-1]
    azimuth = np.linspace(0, 2 * np.pi, slices, endpoint=False)
    p, a = (g.ravel() for g in np.meshgrid(polar, azimuth, indexing="ij"))
    verts = np.vstack([[0, 0, 0.025], 0.025 * np.column_stack([np.sin(p) * np.cos(a), np.sin(p) * np.sin(a),
                                                                np.cos(p)]), [0, 0, -0.025]])
    j = np.arange(slices)
    k = (j + 1) % slices
    tris = [np.column_stack([np.zeros(slices, int), 1 + j, 1 + k])]
    for i in range(stacks - 2):
        top, bottom = 1 + i * slices, 1 + (i + 1) * slices
        tris += [np.column_stack([top + j, bottom + j, bottom + k]), np.column_stack([top + j, bottom + k, top + k])]
    last = 1 + (stacks - 2) * slices
    tris.append(np.column_stack([last + j, np.full(slices, len(verts) - 1), last + k]))
    tris = np.vstack(tris)
    mesh = bpy.data.meshes.new("Big")
    mesh.vertices.add(len(verts))
    mesh.vertices.foreach_set("co", verts.astype("f4").ravel())
    mesh.loops.add(tris.size)
    mesh.loops.foreach_set("vertex_index", tris.astype("i4").ravel())
    mesh.polygons.add(len(tris))
    mesh.polygons.foreach_set("loop_start", (3 * np.arange(len(tris))).astype("i4"))
    mesh.update()
    obj = bpy.data.objects.new("Big", mesh)
    bpy.context.scene.collection.objects.link(obj)
    obj.location = (0.3, 0.05, 0.0)
    return obj


@pytest.mark.parametrize("job", ["calculate", "wrap"])
def test_a_big_mesh_is_read_a_piece_at_a_time_and_a_stop_there_changes_nothing(job):
    hand = api.add_hand()
    big = _big_sphere()
    assert len(big.data.polygons) > 240_000
    before = _snapshot(hand)
    solve = api.calculate_steps(hand, big, "TRIPOD") if job == "calculate" else api.wrap_steps(hand, big)
    building = 0
    for fraction, stage in solve:
        building += stage == "building the mesh's search tree"
        if building == 5:
            break
    assert building == 5, "the mesh's search structures must be built in pieces, with a chance to stop between"
    solve.close()
    assert _snapshot(hand) == before
