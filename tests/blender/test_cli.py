"""The command line: `python -m handshape_addon.cli` and the `handshape` Blender command."""
import json
import os
import subprocess
import sys
from pathlib import Path

import bpy
import pytest

from handshape_addon import api, cli

ROOT = Path(__file__).resolve().parents[2]
# Both render headless through EGL: the bpy wheel, and a real Blender with Mesa's EGL (the
# chroot of ../shared/tools/real-blender.sh; tests/packaging/real_blender_no_egl.sh without it).
REAL_BLENDER = "site-packages" not in bpy.__file__


def write_meshes(folder):
    folder.mkdir(parents=True, exist_ok=True)
    bpy.ops.wm.read_homefile(use_empty=True)
    bpy.ops.mesh.primitive_uv_sphere_add(radius=0.0225)
    bpy.ops.wm.obj_export(filepath=str(folder / "ball.obj"))
    bpy.ops.wm.read_homefile(use_empty=True)
    bpy.ops.mesh.primitive_cylinder_add(radius=0.02, depth=0.12)
    bpy.ops.wm.stl_export(filepath=str(folder / "can.stl"))
    (folder / "broken.ply").write_text("ply\nnot really\n")
    bpy.ops.wm.read_homefile(use_empty=True)


def test_blend_input(tmp_path):
    hand = api.add_hand()
    api.add_object(shape="CYLINDER", dimensions=(0.04, 0.04, 0.1), location=(0.3, 0.05, 0.0), name="Cup")
    src = tmp_path / "scene.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(src))
    del hand
    preview = ["--preview", str(tmp_path / "out.png")]
    status = cli.command(["grasp", "--input", str(src), "--object", "Cup", "--type", "TRIPOD", "--output",
                      str(tmp_path / "out.blend"), "--json", str(tmp_path / "out.json"), *preview])
    assert status == 0
    record = json.loads((tmp_path / "out.json").read_text())
    assert record["grasp"] == "TRIPOD" and record["valid"] and record["object"] == "Cup"
    for key in ("epsilon", "u", "gap", "penetration", "time"):
        assert isinstance(record[key], float)
    assert record["gap"] <= 1e-3 and record["penetration"] <= 1e-3 and record["epsilon"] > 0
    assert (tmp_path / "out.png").stat().st_size > 10000
    bpy.ops.wm.open_mainfile(filepath=str(tmp_path / "out.blend"))
    hand = bpy.context.scene.handshape.hand
    assert hand.handshape.candidates[0].valid and hand.animation_data.action is not None


def test_mesh_file_and_folder_batch(tmp_path):
    write_meshes(tmp_path / "in")
    status = cli.command(["grasp", "--input", str(tmp_path / "in" / "can.stl"), "--type", "WRAP", "--json",
                      str(tmp_path / "can.json")])
    record = json.loads((tmp_path / "can.json").read_text())
    assert status == 0 and record["valid"] and record["contact_ratio"] >= 0.7 and record["penetration"] <= 0.5e-3
    status = cli.command(["grasp", "--input", str(tmp_path / "in"), "--type", "PINCH", "--output", str(tmp_path / "out"),
                      "--json", str(tmp_path / "out" / "all.jsonl")])
    lines = [json.loads(line) for line in (tmp_path / "out" / "all.jsonl").read_text().splitlines()]
    assert status == 1  # one input could not be read
    by_name = {Path(r["input"]).name: r for r in lines}
    assert set(by_name) == {"ball.obj", "can.stl", "broken.ply"}
    assert by_name["ball.obj"]["valid"] and by_name["can.stl"]["valid"]
    assert not by_name["broken.ply"]["valid"] and "cannot read" in by_name["broken.ply"]["error"]
    assert (tmp_path / "out" / "ball.blend").exists() and (tmp_path / "out" / "can.blend").exists()


@pytest.mark.skipif(REAL_BLENDER, reason="`python -m` is the bpy module's entry point")
def test_python_dash_m_exit_status(tmp_path):
    env = dict(os.environ)
    out = subprocess.run([sys.executable, "-m", "handshape_addon.cli", "grasp", "--input", str(tmp_path / "none.obj")],
                         cwd=ROOT, capture_output=True, text=True, env=env, timeout=300)
    assert out.returncode == 1 and "does not exist" in out.stderr


def test_blender_command_is_registered():
    assert cli.command  # the function `blender --command handshape` calls
    import handshape_addon
    if hasattr(bpy.utils, "register_cli_command"):
        assert handshape_addon.cli_handle is not None


def test_render_preview_operator(tmp_path):
    api.add_hand()
    api.add_object(shape="SPHERE", dimensions=(0.045,) * 3, location=(0.3, 0.05, 0.0))
    assert bpy.ops.handshape.calculate(grasp="PINCH") == {"FINISHED"}
    path = tmp_path / "p.png"
    assert bpy.ops.handshape.render_preview(filepath=str(path), views={"FRONT", "TOP"}) == {"FINISHED"}
    img = bpy.data.images.load(str(path))
    assert tuple(img.size) == (720, 360)  # two views side by side
    assert not [o for o in bpy.data.objects if o.name.startswith(("Contact Marker", "Preview Camera"))]
    with pytest.raises(RuntimeError, match=r"must end in \.png"):
        bpy.ops.handshape.render_preview(filepath=str(tmp_path / "p.jpg"))
