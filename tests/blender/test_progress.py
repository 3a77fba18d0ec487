"""Calculate and Wrap as stepped solves: progress that rises to the end, and a stop between
two steps (what Esc does in the GUI) that leaves the scene exactly as it was."""
import math

import bpy
import pytest

from blender_helpers import scene_state
from handshape_addon import api, keys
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
