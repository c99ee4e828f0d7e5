#!/usr/bin/env bash
# Regenerate the pictures of docs/kinds.md from the description files in geometry/.
set -euo pipefail
cd "$(dirname "$0")/.."
for f in cantilever circular_hinge filleted_hinge parallelogram diaphragm_arc diaphragm_spiral annular_plate \
         parallelogram_notch notch_guider bridge_lever bridge_lever_notch puu_limb li2021_stage xiao_3puu; do
  flexdesign show "geometry/$f.toml" --out "docs/img/$f.png"
done
# the README's tour picture (analyze's own: the cantilever's stress, its peak named and zoomed)
flexdesign analyze geometry/cantilever.toml --out /tmp/flexdesign_cantilever -q >/dev/null
cp /tmp/flexdesign_cantilever/pictures/static_von_mises.png docs/img/cantilever_von_mises.png
# docs/li2021.md's pictures of the designed stage (analyze's own pictures)
flexdesign analyze geometry/li2021_design.toml --out /tmp/flexdesign_li2021_design --pictures -q >/dev/null
for p in plan modes full_stroke_von_mises; do
  cp "/tmp/flexdesign_li2021_design/pictures/$p.png" "docs/img/li2021_design_${p%_von_mises}.png"
done
