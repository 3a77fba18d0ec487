#!/usr/bin/env bash
# The real Blender GUI under Xvfb (scripts/gui_progress_shot.py): Calculate runs modal with
# progress, Esc stops it leaving the hand as it was, a second Calculate finishes and keeps its
# grasp, and a Wrap is still showing its progress when the screenshot is taken.
set -euo pipefail
script=$1; out=$2
root=${REAL_BLENDER_ROOT:-/opt/real-blender}
mkdir -p "$(dirname "$out")"
bash "$script" shot scripts/gui_progress_shot.py "$out" 26
log="$root/tmp/blender_gui.log"
expect() { grep -qF "$1" "$log" || { echo "missing in the GUI log: $1"; grep "HANDSHAPE GUI" "$log"; exit 1; }; }
expect "HANDSHAPE GUI READY"
expect "HANDSHAPE GUI CALCULATE INVOKED {'RUNNING_MODAL'}"
expect "HANDSHAPE GUI CANCEL CHECK unchanged=True candidates=0"
expect "HANDSHAPE GUI FINISH CHECK valid=True"
expect "HANDSHAPE GUI WRAP INVOKED {'RUNNING_MODAL'}"
if grep -qE "Traceback|Error:" "$log"; then echo "errors in the GUI log: $log"; grep -E -A5 "Traceback|Error:" "$log"; exit 1; fi
test -s "$out"
grep "HANDSHAPE GUI" "$log"
echo "progress and Esc work in the GUI: $out"
