"""The solver's disk cache: the same opposition library and skin mesh as a build, a key per
model, kind and solver, and a folder that cannot be used costs a build, never an error."""
import numpy as np
import pytest

from handshape_addon.solver import disk_cache, hand_mesh, load_model
from handshape_addon.solver.precision import templates


@pytest.fixture
def folder(tmp_path, monkeypatch):
    disk_cache.set_folder(tmp_path / "cache")
    templates.forget_libraries()
    monkeypatch.setattr(hand_mesh, "_MESHES", {})
    yield tmp_path / "cache"
    disk_cache.set_folder(None)
    templates.forget_libraries()


def _same(a, b):
    assert set(a) == set(b)
    for name in a:
        np.testing.assert_array_equal(np.asarray(a[name]), np.asarray(b[name]), err_msg=name)


def test_a_stored_library_is_the_built_one_bit_for_bit(folder):
    model = load_model()
    built = templates.opposition_library(model, "TRIPOD")
    assert [p.name.split("-")[0] for p in folder.iterdir()] == ["tripod"]
    templates.forget_libraries()
    read = templates.opposition_library(model, "TRIPOD")
    assert read is not built
    _same(read, built)
    assert isinstance(read["square"], int)


def test_a_stored_skin_is_the_built_one_bit_for_bit(folder, monkeypatch):
    model = load_model()
    built = hand_mesh.hand_mesh(model)
    assert [p.name.split("-")[0] for p in folder.iterdir()] == ["skin"]
    monkeypatch.setattr(hand_mesh, "_MESHES", {})
    monkeypatch.setattr(hand_mesh, "_build", lambda model: pytest.fail("built again"))
    read = hand_mesh.hand_mesh(model)
    assert read is not built
    for name in ("verts", "faces", "weights", "nail"):
        np.testing.assert_array_equal(getattr(read, name), getattr(built, name), err_msg=name)
        assert getattr(read, name).dtype == getattr(built, name).dtype and not getattr(read, name).flags.writeable


def test_keys_differ_by_model_grasp_and_side_and_not_by_path(folder, tmp_path):
    model = load_model()
    keys = {disk_cache.key(model, g) for g in ("PINCH", "TRIPOD")}
    keys.add(disk_cache.key(load_model(side="LEFT"), "PINCH"))
    keys.add(disk_cache.key(load_model(hand_length=0.2), "PINCH"))
    assert len(keys) == 4
    copy = tmp_path / "copy.toml"
    copy.write_bytes(open(model.source, "rb").read())
    assert disk_cache.key(load_model(copy), "PINCH") == disk_cache.key(model, "PINCH")


def test_a_damaged_file_is_built_again(folder):
    model = load_model()
    built = templates.opposition_library(model, "LATERAL")
    (path,) = folder.iterdir()
    path.write_bytes(path.read_bytes()[:100])
    templates.forget_libraries()
    assert disk_cache.load(model, "LATERAL") is None
    _same(templates.opposition_library(model, "LATERAL"), built)
    assert disk_cache.load(model, "LATERAL") is not None  # and stored whole again


def test_a_folder_that_cannot_be_written_only_means_no_cache(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    disk_cache.set_folder(blocker / "cache")
    templates.forget_libraries()
    try:
        lib = templates.opposition_library(load_model(), "PINCH")
        assert len(lib["q"]) > 0 and not (blocker / "cache").exists()
    finally:
        disk_cache.set_folder(None)
        templates.forget_libraries()
