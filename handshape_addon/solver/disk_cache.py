"""What the solver builds once per hand model, kept on disk: not once per session.

Building a grasp type's opposition library takes one to three seconds (thumb IK over a grid of
finger poses and widths), and the hand's skin mesh 0.15 s; both were paid in every Blender
session and by every batch worker process. Each depends only on the hand model's numbers and
the solver's code, so it is kept in a folder (the Blender side names it: the extension's user
folder) under a key that digests both: any edit to a solver module, or another rig file, hand
length or side, is another key. Files are written whole and renamed into place, so workers
that build the same arrays at once cannot read half of a file; an unreadable file is built
again.
"""
from __future__ import annotations

import dataclasses
import functools
import hashlib
import os
import tempfile
import zipfile
from pathlib import Path

import numpy as np

SOLVER_ROOT = Path(__file__).resolve().parent
FORMAT = b"solver-arrays-1"  # seeds every key: another value when what a file holds changes form
_folder: Path | None = None


def set_folder(folder):
    """Where the arrays are kept (None: nowhere, each session builds its own)."""
    global _folder
    _folder = Path(folder) if folder else None


@functools.lru_cache(maxsize=1)
def _solver_digest():
    digest = hashlib.blake2b(FORMAT, digest_size=16)
    for path in sorted(SOLVER_ROOT.rglob("*.py")):
        digest.update(path.relative_to(SOLVER_ROOT).as_posix().encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


def _feed(digest, value):
    """Every number of a model, in a fixed order, into the digest."""
    if dataclasses.is_dataclass(value):
        for f in dataclasses.fields(value):
            if f.name != "source":  # the path names the file; its numbers are what matter
                digest.update(f.name.encode())
                _feed(digest, getattr(value, f.name))
    elif isinstance(value, dict):
        for key in sorted(value):
            digest.update(str(key).encode())
            _feed(digest, value[key])
    elif isinstance(value, (set, frozenset)):
        _feed(digest, tuple(sorted(value)))
    elif isinstance(value, (list, tuple)):
        digest.update(b"(%d" % len(value))
        for item in value:
            _feed(digest, item)
    elif isinstance(value, str):
        digest.update(b"s" + value.encode())
    else:
        array = np.ascontiguousarray(value, dtype=float)
        digest.update(str(array.shape).encode() + array.tobytes())


def key(model, kind):
    digest = hashlib.blake2b(_solver_digest().encode(), digest_size=16)
    _feed(digest, model)
    digest.update(kind.encode())
    return digest.hexdigest()


def _path(model, kind):
    return _folder / f"{kind.lower()}-{key(model, kind)}.npz"


def load(model, kind):
    """The stored arrays (a dict by name) of `model` and `kind` (a grasp type's library, the
    skin), or None."""
    if _folder is None:
        return None
    try:
        with np.load(_path(model, kind), allow_pickle=False) as data:
            return {name: data[name] for name in data.files}
    except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile):
        return None


def save(model, kind, arrays):
    """Store arrays; a folder that cannot be written only means the next session builds them."""
    if _folder is None:
        return
    try:
        _folder.mkdir(parents=True, exist_ok=True)
        handle, temporary = tempfile.mkstemp(dir=_folder, suffix=".npz.tmp")
    except OSError:
        return
    try:
        with os.fdopen(handle, "wb") as f:
            np.savez(f, **arrays)
        os.replace(temporary, _path(model, kind))
    except OSError:
        Path(temporary).unlink(missing_ok=True)
