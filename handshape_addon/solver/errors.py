"""The solver's refusals: each carries a reason written for the user.

One base class, so a caller can catch every refusal of the solver at once; the add-on turns
them into its own `HandshapeError` at the facade.
"""
from __future__ import annotations

import reprlib

MISSING = object()  # the value of a key a model file lacks
_SHORT_REPR = reprlib.Repr()
_SHORT_REPR.maxlist = _SHORT_REPR.maxdict = 6
_SHORT_REPR.maxstring = _SHORT_REPR.maxother = 60


class SolverError(ValueError):
    """An input the solver refuses, with the reason for the user."""


class ModelError(SolverError):
    """A hand model file that cannot be used, with the file, key and value at fault."""

    def __init__(self, path, key, value, problem):
        self.path, self.key, self.value, self.problem = str(path), key, value, problem
        shown = _SHORT_REPR.repr(value)  # bounded work and length for huge values
        if len(shown) > 60:
            shown = shown[:57] + "..."
        where = f"{self.path}: key '{key}'" if key else self.path
        super().__init__(f"{where}" + (f" = {shown}" if value is not MISSING else "") + f": {problem}")


class PlanningError(SolverError):
    """An object or option the precision planner refuses."""


class WrapError(SolverError):
    """An object or option the wrap refuses."""
