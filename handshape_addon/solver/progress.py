"""Long solves as generators of progress.

A solve yields (fraction, stage) between two pieces of work and returns its result. Scripts
run it through with `run`; the GUI steps it from a timer, so it can show progress and stop
between two pieces when the user presses Esc. Nothing in a solve may change the caller's
data before its last step: stopping a solve early must leave everything as it was.
"""
from __future__ import annotations


def run(steps, progress=None):
    """Drive a solve to its end and return its result; `progress(fraction, stage)` sees each step."""
    while True:
        try:
            fraction, stage = next(steps)
        except StopIteration as done:
            return done.value
        if progress is not None:
            progress(fraction, stage)


def scaled(steps, start, end):
    """Re-yield a nested solve's steps mapped onto [start, end] of the caller's progress; returns its result."""
    while True:
        try:
            fraction, stage = next(steps)
        except StopIteration as done:
            return done.value
        yield start + (end - start) * fraction, stage
