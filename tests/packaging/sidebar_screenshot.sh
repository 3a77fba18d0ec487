#!/usr/bin/env bash
# The real Blender GUI under Xvfb: open the sidebar's Handshape tab (scripts/sidebar_shot.py),
# take a screenshot, and check in Blender's log that the Handshape panels drew.
set -euo pipefail
script=$1; out=$2
root=${REAL_BLENDER_ROOT:-/opt/real-blender}
mkdir -p "$(dirname "$out")"
bash "$script" shot scripts/sidebar_shot.py "$out" 28
log="$root/tmp/blender_gui.log"
for panel in HANDSHAPE_PT_hand HANDSHAPE_PT_object HANDSHAPE_PT_grasp; do
  grep -q "HANDSHAPE PANEL DRAWN $panel" "$log" || { echo "panel $panel did not draw; log: $log"; exit 1; }
done
if grep -qE "Traceback|Error:" "$log"; then echo "errors in the GUI log: $log"; grep -E "Traceback|Error:" "$log"; exit 1; fi
test -s "$out"
echo "sidebar drew: $out"
