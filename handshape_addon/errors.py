"""The add-on's one refusal, `HandshapeError`, and the texts several places refuse with.

Every message says what is wrong and how to fix it; the operators report it as it is.
"""
from __future__ import annotations


class HandshapeError(Exception):
    """A refusal with a message for the user: what is wrong and how to fix it."""


def object_mode_message(mode, what="It"):
    """The refusal for a call from another mode than Object Mode: which mode, and how to leave it."""
    if mode.startswith("EDIT"):
        name, leave = "Edit Mode", "press Tab to leave it"
    elif mode == "POSE":
        name, leave = "Pose Mode", "press Ctrl+Tab to leave it"
    else:
        name, leave = mode.replace("_", " ").title() + " Mode", "switch to Object Mode in the 3D Viewport header"
    return f"{what} works in Object Mode, not {name}: {leave} first"


def linked_message(subject):
    """The refusal for an object linked from a library; `subject` names it ("Hand 'Hand.R'")."""
    return f"{subject} is linked from a library: make it local first (Object > Relations > Make Local)"


def linked_collection_message(what, collection):
    return (f"{what}: the active collection '{collection}' is linked from a library, so nothing can be added "
            "to it: click a local collection in the Outliner first")


def half_way_message(what, exc):
    """The refusal for a write that failed part of the way through and was undone."""
    return f"{what} failed half-way: nothing was changed ({type(exc).__name__}: {exc})"


def kind_phrase(kind):
    """'a camera', 'an empty': an object type (Object.type) for a message."""
    kind = kind.lower()
    return f"{'an' if kind[0] in 'aeiou' else 'a'} {kind}"
