"""The progress of a batch (handshape_addon/meter.py, no bpy): one bar redrawn in place on a
terminal (a real pseudo-terminal here), plain lines in a log."""
import os
import select
import tempfile

from handshape_addon import meter


def test_progress_on_a_terminal_and_in_a_log():
    ticks = iter([0.0, 0.5, 2.0])
    primary, secondary = os.openpty()
    with os.fdopen(secondary, "w") as terminal:
        progress = meter.Meter(4, stream=terminal, clock=lambda: next(ticks))
        progress.update(False)
        progress.update(True)
        shown = ""
        while "2/4" not in shown and select.select([primary], [], [], 5.0)[0]:
            shown += os.read(primary, 4096).decode()
    os.close(primary)
    assert shown.startswith("\r|" + "#" * 6) and shown.count("\r") == 2  # redrawn in place
    assert "2/4 objects, 1 failed, 1.00 objects/s" in shown and "0:02 left" in shown
    log = tempfile.TemporaryFile("w+")
    progress = meter.Meter(3, stream=log, clock=iter([0.0, 1.0, 12.0, 30.0]).__next__)
    for failed in (False, False, True):
        progress.update(failed)
    log.seek(0)
    assert log.read().splitlines() == ["handshape: 2/3 objects, 0 failed, 0.17 objects/s, 0:12 elapsed, 0:06 left",
                                       "handshape: 3/3 objects, 1 failed, 0.10 objects/s, 0:30 elapsed, 0:00 left"]
