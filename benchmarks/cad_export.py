"""CAD out on every shipped description: the STEP re-imported by OpenCASCADE against the meshes (volume, box), the
DXF plan of each extruded one re-read by ezdxf (its layers' areas against the mesh's plan: volume / thickness of a
part extruded in one run of segments).

    python benchmarks/cad_export.py
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))

from test_cad import dxf_area, step_solids  # noqa: E402

from flexdesign import geometry, inputs  # noqa: E402
from flexdesign.errors import InputError  # noqa: E402
from flexdesign.fe.assembly import volume  # noqa: E402
from flexdesign.geometry import cad_export  # noqa: E402


def main():
    print("file  solids  STEP/mesh volume - 1  box difference (um)  DXF layers (one-run parts: area/plan - 1)")
    with tempfile.TemporaryDirectory() as scratch:
        for path in sorted((ROOT / "geometry").glob("*.toml")):
            spec = inputs.load(path)
            out = Path(scratch) / f"{path.stem}.step"
            written = cad_export.export(spec, out)
            mesh_volume = sum(p["mesh_volume_m3"] for p in written["parts"].values())
            v, box, solids = step_solids(out)
            box_um = max(abs(a - b) for a, b in zip(box, written["box_m"])) * 1e6
            try:
                cad_export.export(spec, out.with_suffix(".dxf"))
                areas = dxf_area(out.with_suffix(".dxf"))
                if len(areas) == 1 and geometry.layout(spec) is None:
                    (layer, area), = areas.items()
                    thickness = float(layer.rsplit("THICKNESS_", 1)[1].removesuffix("MM").replace("P", ".")) * 1e-3
                    copies = sum(p["copies"] for p in written["parts"].values())  # a guider's struts: one plan
                    dxf = f"1: {area * thickness * copies / mesh_volume - 1:+.1e}"
                else:
                    dxf = f"{len(areas)}"
            except InputError:
                dxf = "(meshed in 3-D)"
            print(f"{path.stem}  {solids}  {v / mesh_volume - 1:+.2e}  {box_um:.2g}  {dxf}")


if __name__ == "__main__":
    main()
