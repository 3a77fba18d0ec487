#!/usr/bin/env bash
# A render node without GPU libraries: the real Blender chroot with its libEGL hidden (an empty
# file mounted over it in a mount namespace of this command only, so the chroot stays whole for
# every other run), then tests/packaging/real_blender_batch.py in the no-egl case.
set -euo pipefail
script=$1
root=${REAL_BLENDER_ROOT:-/opt/real-blender}
egl="$root/usr/lib/x86_64-linux-gnu/libEGL.so.1"
test -e "$egl" || { echo "no $egl: run '$script setup' first"; exit 1; }
exec unshare --mount --propagation private bash -c "mount --bind /dev/null '$egl' && bash '$script' run blender -b \
  --factory-startup --python-exit-code 1 --python tests/packaging/real_blender_batch.py -- no-egl"
