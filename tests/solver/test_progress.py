"""Solves as generators of progress (solver/progress.py)."""
from handshape_addon.solver.progress import run, scaled


def counting(n):
    for k in range(n):
        yield k / n, f"piece {k}"
    return "done"


def test_run_returns_the_result_and_shows_every_step():
    seen = []
    assert run(counting(4), lambda f, stage: seen.append((f, stage))) == "done"
    assert seen == [(0.0, "piece 0"), (0.25, "piece 1"), (0.5, "piece 2"), (0.75, "piece 3")]


def test_scaled_maps_a_nested_solve_into_its_part_of_the_progress():
    def outer():
        result = yield from scaled(counting(2), 0.5, 1.0)
        return result + "!"
    seen = []
    assert run(outer(), lambda f, stage: seen.append(f)) == "done!"
    assert seen == [0.5, 0.75]
