import bpy
import pytest

from blender_helpers import scene_state
from handshape_addon.solver import DEFAULT_RIG_FILE


def refused(match, **kw):
    before = scene_state()
    with pytest.raises(RuntimeError, match=match):
        bpy.ops.handshape.add_hand(**kw)
    assert scene_state() == before


@pytest.mark.parametrize("length", [0.049, 0.41, -1.0, float("inf")])
def test_hand_length_out_of_range(length):
    refused(r"outside 0\.05-0\.40 m", hand_length=length)


def test_unknown_side():
    before = scene_state()
    with pytest.raises(TypeError, match="'RIGHT', 'LEFT'"):
        bpy.ops.handshape.add_hand(side="MIDDLE")
    assert scene_state() == before
    from handshape_addon import api
    with pytest.raises(api.HandshapeError, match="Unknown side 'MIDDLE': use RIGHT or LEFT"):
        api.add_hand(side="MIDDLE")
    assert scene_state() == before


def test_missing_rig_file(tmp_path):
    path = tmp_path / "gone.toml"
    refused(f"{path}.*not found", rig_file=str(path))


def test_malformed_rig_file(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text(DEFAULT_RIG_FILE.read_text().replace("distal = 0.121", "distal = -0.121"))
    refused(r"bad\.toml: key 'thumb\.distal' = -0\.121: expected a positive number", rig_file=str(path))
    path.write_text("[hand\n")
    refused(r"bad\.toml.*not valid TOML", rig_file=str(path))


def test_edit_mode_refused():
    bpy.ops.mesh.primitive_cube_add()
    bpy.ops.object.mode_set(mode="EDIT")
    before = scene_state()
    with pytest.raises(RuntimeError, match="Object Mode"):
        bpy.ops.handshape.add_hand()
    bpy.ops.object.mode_set(mode="OBJECT")
    assert scene_state() == before


def test_no_scene_refused():
    with bpy.context.temp_override(scene=None):
        assert not bpy.ops.handshape.add_hand.poll()
