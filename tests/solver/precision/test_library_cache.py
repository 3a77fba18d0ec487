"""The opposition library on disk: the same library as a build, a key per model, grasp and
solver, and a folder that cannot be used costs a build, never an error."""
import numpy as np
import pytest

from handshape_addon.solver import load_model
from handshape_addon.solver.precision import library_cache, templates


@pytest.fixture
def folder(tmp_path):
    library_cache.set_folder(tmp_path / "cache")
    templates.forget_libraries()
    yield tmp_path / "cache"
    library_cache.set_folder(None)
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


def test_keys_differ_by_model_grasp_and_side_and_not_by_path(folder, tmp_path):
    model = load_model()
    keys = {library_cache.key(model, g) for g in ("PINCH", "TRIPOD")}
    keys.add(library_cache.key(load_model(side="LEFT"), "PINCH"))
    keys.add(library_cache.key(load_model(hand_length=0.2), "PINCH"))
    assert len(keys) == 4
    copy = tmp_path / "copy.toml"
    copy.write_bytes(open(model.source, "rb").read())
    assert library_cache.key(load_model(copy), "PINCH") == library_cache.key(model, "PINCH")


def test_a_damaged_file_is_built_again(folder):
    model = load_model()
    built = templates.opposition_library(model, "LATERAL")
    (path,) = folder.iterdir()
    path.write_bytes(path.read_bytes()[:100])
    templates.forget_libraries()
    assert library_cache.load(model, "LATERAL") is None
    _same(templates.opposition_library(model, "LATERAL"), built)
    assert library_cache.load(model, "LATERAL") is not None  # and stored whole again


def test_a_folder_that_cannot_be_written_only_means_no_cache(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    library_cache.set_folder(blocker / "cache")
    templates.forget_libraries()
    try:
        lib = templates.opposition_library(load_model(), "PINCH")
        assert len(lib["q"]) > 0 and not (blocker / "cache").exists()
    finally:
        library_cache.set_folder(None)
        templates.forget_libraries()
