"""Batches at data-set scale (issue 13): a folder of 30 mixed meshes in several formats and
scales, fitted to a size, grasped by worker processes; the same grasps with one or two
workers; a batch killed half-way and resumed; poisoned objects (one that aborts Blender, one
whose read never ends) that cost only their own line."""
import argparse
import hashlib
import json
import math
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections import Counter
from pathlib import Path

import bpy
import numpy as np
import pytest

from handshape_addon import api, batch, cli, pool
from handshape_addon.solver import DOF_NAMES

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "benchmarks"))
import new_blender  # noqa: E402

REAL_BLENDER = "site-packages" not in bpy.__file__
SPHERE_RADIUS = 0.6  # metres in the file: far too large to grasp until --fit scales it
# A PLY header that makes Blender's reader throw std::out_of_range and abort (SIGABRT).
ABORTING_PLY = ("ply\nformat ascii 1.0\nelement vertex 3000000000\nproperty float x\nproperty float y\n"
                "property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n")


def _export(path):
    exporters = {".obj": lambda f: bpy.ops.wm.obj_export(filepath=f), ".stl": lambda f: bpy.ops.wm.stl_export(filepath=f),
                 ".ply": lambda f: bpy.ops.wm.ply_export(filepath=f), ".glb": _glb_in_a_new_blender}
    exporters[path.suffix](str(path))
    bpy.ops.wm.read_homefile(use_empty=True)


def _glb_in_a_new_blender(path):
    """The scene as GLB, written by a new Blender from a copy of its file (benchmarks/new_blender.py says why)."""
    blend = str(Path(tempfile.mkdtemp(prefix="handshape-glb-")) / "scene.blend")
    bpy.ops.wm.save_as_mainfile(filepath=blend, copy=True)
    new_blender.run(f"import bpy\nbpy.ops.wm.open_mainfile(filepath={blend!r})\n"
                    f"bpy.ops.export_scene.gltf(filepath={path!r}, export_format='GLB')")


def write_mixed(folder, count):
    """`count` meshes: spheres, cylinders, boxes and cones as OBJ, STL, PLY and GLB, from 2 cm to 3 m."""
    folder.mkdir(parents=True, exist_ok=True)
    shapes = [lambda s: bpy.ops.mesh.primitive_ico_sphere_add(subdivisions=3, radius=SPHERE_RADIUS),
              lambda s: bpy.ops.mesh.primitive_cylinder_add(radius=0.3 * s, depth=1.0 * s),
              lambda s: bpy.ops.mesh.primitive_cube_add(size=s, scale=(0.4, 0.6, 1.0)),
              lambda s: bpy.ops.mesh.primitive_cone_add(radius1=0.4 * s, radius2=0.15 * s, depth=s)]
    suffixes = [".obj", ".stl", ".ply", ".glb"]
    sizes = [0.02, 0.3, 3.0, 0.08, 1.0]
    bpy.ops.wm.read_homefile(use_empty=True)
    for k in range(count):
        shapes[k % len(shapes)](sizes[k % len(sizes)])
        _export(folder / f"m{k:02d}{suffixes[(k // len(shapes) + k) % len(suffixes)]}")
    return sorted(p for p in folder.iterdir() if p.suffix in suffixes)


def read_lines(path):
    return [json.loads(line) for line in Path(path).read_text().splitlines()]


def grasp(*args):
    return cli.command(["grasp", *map(str, args)])


def test_option_parsing():
    assert cli.fit_range("8cm") == (0.08, 0.08)
    assert cli.fit_range("5-10cm") == pytest.approx((0.05, 0.10))
    assert cli.fit_range("60 mm") == pytest.approx((0.06, 0.06))
    assert cli.grasp_types("pinch,TRIPOD,wrap") == ("PINCH", "TRIPOD", "WRAP")
    for bad in ("8", "10-5cm", "0cm"):
        with pytest.raises(argparse.ArgumentTypeError):
            cli.fit_range(bad)
    with pytest.raises(argparse.ArgumentTypeError, match="GRAB"):
        cli.grasp_types("PINCH,GRAB")


def test_each_worker_gets_its_share_of_the_threads(monkeypatch):
    for name in pool.THREAD_VARIABLES:
        monkeypatch.delenv(name, raising=False)
    assert all(pool.thread_budget(1)[name] == "1" for name in pool.THREAD_VARIABLES)
    assert not any(name in pool.thread_budget(None) for name in pool.THREAD_VARIABLES)
    monkeypatch.setenv("OMP_NUM_THREADS", "3")  # the user's budget stays
    assert pool.thread_budget(1)["OMP_NUM_THREADS"] == "3"


def test_workers_keep_to_their_own_cores(monkeypatch):
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: set(range(8)), raising=False)
    assert pool.core_shares(2) == [{0, 1, 2, 3}, {4, 5, 6, 7}]
    assert pool.core_shares(3) == [{0, 1}, {2, 3, 4}, {5, 6, 7}]
    assert pool.core_shares(1) is None  # one worker runs anywhere
    assert pool.core_shares(9) is None  # more workers than cores: the system balances them


# Answers each task with the cores that a thread it starts then may run on: a thread born after
# the pin, as Blender's task threads and scipy's kd-tree threads are.
AFFINITY_WORKER = f"""
import json, os, sys, threading
def send(message):
    print({pool.MARK!r} + json.dumps(message), flush=True)
send({{"ready": True}})
for line in sys.stdin:
    task, seen = json.loads(line), {{}}
    thread = threading.Thread(target=lambda: seen.update(cpus=sorted(os.sched_getaffinity(0))))
    thread.start()
    thread.join()
    send({{"lines": [{{"input": task["input"], "grasp": "PINCH", "valid": True, "pid": os.getpid(), **seen}}]}})
    send({{"done": True}})
"""


@pytest.mark.skipif(not hasattr(os, "sched_setaffinity"), reason="no CPU affinity on this system")
def test_each_worker_and_the_threads_it_starts_run_on_its_share_of_cores(monkeypatch):
    shares = pool.core_shares(2)
    if shares is None:
        pytest.skip("fewer than two cores")
    monkeypatch.setattr(pool, "worker_command", lambda: [sys.executable, "-c", AFFINITY_WORKER])
    tasks = [{"input": f"object{k}", "types": ["PINCH"], "outputs": {}} for k in range(8)]
    lines = [line for _, found in pool.run_local(tasks, 2, timeout=60) for line in found]
    assert sorted(line["input"] for line in lines) == sorted(task["input"] for task in tasks)
    cpus_of = {line["pid"]: set(line["cpus"]) for line in lines}
    assert all(set(line["cpus"]) == cpus_of[line["pid"]] for line in lines)
    assert sorted(map(sorted, cpus_of.values())) == sorted(map(sorted, shares))  # two workers, a share each


def _hand_state(hand):
    """What a new hand is, by names (references die with the file)."""
    def name(block):
        return block.name if block is not None else None

    objects = sorted([hand, *hand.children], key=lambda o: o.name)
    drivers = hand.animation_data.drivers if hand.animation_data else []
    shown = [(o.name, tuple(o.location), o.hide_get(), o.hide_select, o.hide_render, o.parent_bone,
              o.handshape.skin_of, [m.name for m in getattr(o.data, "materials", [])],
              [(m.type, name(getattr(m, "object", None))) for m in o.modifiers]) for o in objects]
    driven = [(d.data_path, [(name(v.targets[0].id), v.targets[0].data_path) for v in d.driver.variables])
              for d in drivers]
    scene = (name(bpy.context.scene.handshape.hand), name(bpy.context.view_layer.objects.active),
             len(bpy.data.libraries))
    return shown, driven, scene


def test_a_batch_appends_the_hand_it_built_first_or_opens_the_scene_that_holds_it():
    """A new hand per object, built once and then appended from its file (an input .blend), or
    opened with the empty scene that holds it (a mesh file): the same hand."""
    location = (0.1, -0.2, 0.05)
    built = _hand_state(api.add_hand(location=location))
    for _ in range(2):  # the first may be the one built and written
        bpy.ops.wm.read_homefile(use_factory_startup=True)
        for obj in list(bpy.data.objects):
            bpy.data.objects.remove(obj)
        appended = _hand_state(batch.new_hand(location))
        assert appended == built
    for _ in range(2):  # the first may write the scene
        batch.fresh_scene()
        hand = bpy.context.scene.handshape.hand
        assert set(bpy.data.objects) == {hand, *hand.children}
        batch.place_hand(hand, location)
        assert _hand_state(hand) == built


def test_each_object_is_saved_compressed_as_the_preferences_say(tmp_path):
    """Every object after a worker's first opens its scene from an uncompressed file, yet is
    saved as a new file is."""
    write_mixed(tmp_path / "in", 3)
    assert grasp("--input", tmp_path / "in", "--fit", "8cm", "--output", tmp_path / "out") == 0
    blends = sorted((tmp_path / "out").glob("*.blend"))
    assert len(blends) == 3
    compress = bpy.context.preferences.filepaths.use_file_compression  # the workers' preferences too
    assert [not b.read_bytes().startswith(b"BLENDER") for b in blends] == [compress] * 3


def _key(line):
    return line["input"], line["grasp"], line.get("rank", 1)


def _check_sphere_line(line, path):
    """The per-line data of a data set: angles by name, wrist, contacts on the fitted sphere."""
    assert line["hash"] == hashlib.sha256(path.read_bytes()).hexdigest()
    assert 0.06 <= 2 * SPHERE_RADIUS * line["scale"] <= 0.09  # --fit 6-9cm
    assert set(line["angles"]) == set(DOF_NAMES)
    wrist = np.array(line["wrist"])
    assert wrist.shape == (4, 4) and np.allclose(wrist[3], [0, 0, 0, 1])
    assert np.allclose(wrist[:3, :3] @ wrist[:3, :3].T, np.eye(3), atol=1e-5)
    radius = SPHERE_RADIUS * line["scale"]
    assert len(line["contacts"]) >= 2
    for contact in line["contacts"]:
        p, n = np.array(contact["point"]), np.array(contact["normal"])
        assert abs(np.linalg.norm(p) - radius) <= 0.02 * radius  # on the sphere, in the object's frame
        assert np.dot(n, p / np.linalg.norm(p)) > 0.95 and math.isclose(np.linalg.norm(n), 1.0, abs_tol=1e-4)
    for key in ("epsilon", "u", "max_gap", "max_penetration", "force_closure"):
        assert key in line["metrics"]


def test_mixed_folder_two_workers_give_the_grasps_of_one(tmp_path):
    inputs = write_mixed(tmp_path / "in", 29)
    (tmp_path / "in" / "broken.ply").write_text("ply\nnot really\n")  # the 30th
    common = ["--input", tmp_path / "in", "--fit", "6-9cm", "--seed", "7", "--candidates", "2"]
    assert grasp(*common, "--jobs", "1", "--json", tmp_path / "one.jsonl") == 1  # broken.ply is unreadable
    assert grasp(*common, "--jobs", "2", "--json", tmp_path / "two.jsonl") == 1
    one, two = read_lines(tmp_path / "one.jsonl"), read_lines(tmp_path / "two.jsonl")
    expected_inputs = {str(p) for p in inputs} | {str(tmp_path / "in" / "broken.ply")}
    for lines in (one, two):
        counts = Counter(_key(line) for line in lines)
        assert max(counts.values()) == 1
        assert {k[0] for k in counts} == expected_inputs and {k[1] for k in counts} == {"PINCH"}
    assert sorted(map(_key, one)) == sorted(map(_key, two))
    by_key = {_key(line): line for line in two}
    for line in one:
        other = by_key[_key(line)]
        assert line.get("valid") == other.get("valid") and line.get("scale") == other.get("scale")
        if "angles" in line:
            assert line["angles"] == pytest.approx(other["angles"], abs=1e-6)
            assert np.allclose(line["wrist"], other["wrist"], atol=1e-6)
    valid = [line for line in one if line.get("valid") and line["rank"] == 1]
    assert len(valid) >= 25
    assert {line["rank"] for line in one if "angles" in line} == {1, 2}
    broken = next(line for line in one if line["input"].endswith("broken.ply"))
    assert broken["unreadable"] and "cannot read" in broken["error"]
    sphere = next(line for line in valid if line["input"].endswith("m00.obj"))
    _check_sphere_line(sphere, tmp_path / "in" / "m00.obj")


@pytest.mark.skipif(REAL_BLENDER, reason="`python -m` is the bpy module's entry point")
def test_resume_after_a_kill_finishes_the_rest_only(tmp_path):
    inputs = write_mixed(tmp_path / "in", 6)
    out = tmp_path / "out.jsonl"
    args = ["--input", tmp_path / "in", "--fit", "8cm", "--type", "PINCH,WRAP", "--json", out]
    run = subprocess.Popen([sys.executable, "-m", "handshape_addon.cli", "grasp", *map(str, args)], cwd=ROOT,
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    deadline = time.monotonic() + 600
    while time.monotonic() < deadline and (not out.exists() or len(out.read_text().splitlines()) < 4):
        time.sleep(0.2)
    os.killpg(run.pid, signal.SIGKILL)  # the batch and its worker, as a node's out-of-memory killer would
    run.wait()
    before = out.read_text()
    first = read_lines(out)
    assert 4 <= len(first) < 2 * len(inputs)
    assert grasp(*args, "--resume") == 0
    assert out.read_text().startswith(before)  # appended, never rewritten
    lines = read_lines(out)
    assert Counter((line["input"], line["grasp"]) for line in lines) == \
        Counter((str(p), t) for p in inputs for t in ("PINCH", "WRAP"))
    assert grasp(*args, "--resume") == 0  # nothing left: nothing added
    assert len(read_lines(out)) == len(lines)


def test_poisoned_objects_cost_their_own_line_only(tmp_path, capsys):
    folder = tmp_path / "in"
    write_mixed(folder, 1)  # m00.obj, a sphere
    (folder / "n_aborts.ply").write_text(ABORTING_PLY)
    os.mkfifo(folder / "o_never_ends.obj")  # a read that blocks forever, like a dead network mount
    bpy.ops.mesh.primitive_cylinder_add(radius=0.02, depth=0.1)
    _export(folder / "p_after.stl")
    out = tmp_path / "out.jsonl"
    assert grasp("--input", folder, "--fit", "8cm", "--timeout", "20", "--json", out) == 1
    lines = {Path(line["input"]).name: line for line in read_lines(out)}
    assert set(lines) == {"m00.obj", "n_aborts.ply", "o_never_ends.obj", "p_after.stl"}
    assert lines["m00.obj"]["valid"] and lines["p_after.stl"]["valid"]
    aborted = lines["n_aborts.ply"]
    assert not aborted["valid"] and "crashed on this object (SIGABRT)" in aborted["error"]
    assert "out_of_range" in aborted["error"]  # Blender's last words, from this object's output only
    assert "m00" not in aborted["error"]
    assert lines["o_never_ends.obj"]["error"] == "timed out after 20 s"
    captured = capsys.readouterr()
    assert "handshape: 4/4 objects, 2 failed" in captured.err  # the progress, plain lines off a terminal
    assert "4 inputs" in captured.out and "2 grasped" in captured.out and "2 failed" in captured.out


def test_previews_and_why_one_is_missing(tmp_path):
    folder = tmp_path / "in"
    write_mixed(folder, 1)
    (folder / "broken.ply").write_text("ply\nnot really\n")
    out = tmp_path / "out.jsonl"
    grasp("--input", folder, "--fit", "8cm", "--type", "PINCH,WRAP", "--preview", tmp_path / "png", "--json", out)
    lines = {(Path(line["input"]).name, line["grasp"]): line for line in read_lines(out)}
    for kind in ("pinch", "wrap"):
        line = lines[("m00.obj", kind.upper())]
        assert line["preview"] == str(tmp_path / "png" / f"m00_{kind}.png") and line["times"]["preview"] > 0
        assert Path(line["preview"]).stat().st_size > 10000
        assert lines[("broken.ply", kind.upper())]["preview_error"] == "no valid grasp to show"


def test_dask_cluster_with_a_worker_killed_half_way(tmp_path):
    distributed = pytest.importorskip("distributed")
    inputs = write_mixed(tmp_path / "in", 8)
    out = tmp_path / "out.jsonl"
    killed = []
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        victim = next(iter(client.run(os.getpid).values()))

        def kill_a_worker_half_way():
            deadline = time.monotonic() + 600
            while time.monotonic() < deadline and (not out.exists() or len(out.read_text().splitlines()) < 3):
                time.sleep(0.1)
            os.kill(victim, signal.SIGKILL)  # the Dask worker process (its nanny starts another)
            killed.append(len(out.read_text().splitlines()))

        killer = threading.Thread(target=kill_a_worker_half_way, daemon=True)
        killer.start()
        status = grasp("--input", tmp_path / "in", "--fit", "8cm", "--scheduler", cluster.scheduler_address,
                       "--json", out)
        killer.join(timeout=5)
    assert killed and killed[0] < len(inputs)  # the kill came before the end
    lines = read_lines(out)
    assert Counter(line["input"] for line in lines) == Counter(str(p) for p in inputs)  # each exactly once
    assert status == 0 and all(line["valid"] for line in lines)
