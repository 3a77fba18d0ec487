"""Run the Blender tests inside a real Blender:

    blender -b --factory-startup --python tests/blender_main.py -- [pytest arguments]

Exits Blender with pytest's status.
"""
import sys
from pathlib import Path

import pytest

here = Path(__file__).resolve().parent
args = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
status = pytest.main(["-p", "no:cacheprovider", "--rootdir", str(here.parent), *(args or [str(here / "blender")])])
sys.exit(int(status))
