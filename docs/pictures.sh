#!/usr/bin/env bash
# Regenerate the pictures of docs/kinds.md from the description files in geometry/.
set -euo pipefail
cd "$(dirname "$0")/.."
for f in cantilever circular_hinge filleted_hinge parallelogram diaphragm_arc diaphragm_spiral annular_plate \
         parallelogram_notch notch_guider bridge_lever bridge_lever_notch puu_limb li2021_stage xiao_3puu; do
  flexdesign show "geometry/$f.toml" --out "docs/img/$f.png"
done
