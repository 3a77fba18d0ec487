"""In a real Blender: a batch with previews, with Mesa's EGL (they render headless) or with its
libEGL hidden (tests/packaging/real_blender_no_egl.sh: each render aborts Blender, and every
grasp still has its line, saying why its preview is missing).

    blender -b --factory-startup --python tests/packaging/real_blender_batch.py -- egl|no-egl

Exits non-zero on the first failed check.
"""
import json
import sys
import tempfile
from pathlib import Path

import bpy

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from handshape_addon import cli  # noqa: E402

case = sys.argv[sys.argv.index("--") + 1]
work = Path(tempfile.mkdtemp(prefix="handshape-batch-"))
(work / "in").mkdir()
bpy.ops.wm.read_homefile(use_empty=True)
bpy.ops.mesh.primitive_uv_sphere_add(radius=0.5)
bpy.ops.wm.obj_export(filepath=str(work / "in" / "ball.obj"))
(work / "in" / "broken.ply").write_text("ply\nnot really\n")
status = cli.command(["grasp", "--input", str(work / "in"), "--type", "PINCH,WRAP", "--fit", "6cm", "--timeout",
                      "600", "--preview", str(work / "png"), "--json", str(work / "out.jsonl")])
lines = {(Path(r["input"]).name, r["grasp"]): r for r in map(json.loads, (work / "out.jsonl").read_text().splitlines())}
print(json.dumps({f"{k[0]} {k[1]}": {f: r.get(f) for f in ("valid", "error", "preview", "preview_error")}
                  for k, r in lines.items()}, indent=1))
assert status == 1 and len(lines) == 4, (status, sorted(lines))  # broken.ply is unreadable
for grasp in ("PINCH", "WRAP"):
    line = lines[("ball.obj", grasp)]
    assert line["valid"], line
    if case == "egl":
        assert Path(line["preview"]).stat().st_size > 10000, line
    else:
        assert "preview" not in line and "aborted while rendering (SIGABRT)" in line["preview_error"], line
        assert "libEGL" in line["preview_error"], line
    assert lines[("broken.ply", grasp)]["preview_error"] == "no valid grasp to show"
print("OK", case)
