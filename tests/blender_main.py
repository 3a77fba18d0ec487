"""Run the Blender tests inside a real Blender:

    blender -b --factory-startup --python tests/blender_main.py -- [pytest arguments]

Exits Blender with pytest's status.
"""
import sys
from pathlib import Path

import pytest

here = Path(__file__).resolve().parent
# Packages a Blender's own Python lacks (MuJoCo for Debian's), which run.py installs there.
chroot_packages = here.parent / ".tools" / f"python{sys.version_info.major}.{sys.version_info.minor}"
if chroot_packages.is_dir():
    sys.path.insert(0, str(chroot_packages))
args = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
status = pytest.main(["-p", "no:cacheprovider", "--rootdir", str(here.parent), *(args or [str(here / "blender")])])
sys.exit(int(status))
