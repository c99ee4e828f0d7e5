"""gmsh's native node orders are converted to VTK's: midside nodes sit at their edge midpoints."""

import numpy as np
import pytest

from flexdesign import geometry, inputs
from flexdesign.fe.elements import HEX_EDGES, TET_EDGES


@pytest.mark.parametrize("element,edges,corners", [("tet", TET_EDGES, 4), ("hex", HEX_EDGES, 8)])
def test_midside_nodes_at_edge_midpoints(element, edges, corners):
    s = inputs.parse({"kind": "box", "material": "steel", "length": "10 mm", "width": "4 mm", "height": "3 mm",
                    "mesh": {"size": "1.5 mm", "element": element}})
    mesh = geometry.build(s).mesh
    assert mesh.element_type == ("tet10" if element == "tet" else "hex20")
    X = mesh.points[mesh.elements]
    for k, (a, b) in enumerate(edges):
        np.testing.assert_allclose(X[:, corners + k], (X[:, a] + X[:, b]) / 2, atol=1e-12)
    # and every element is positively oriented
    from flexdesign.fe.quality import jacobian_ratio
    assert jacobian_ratio(mesh).min() > 0.99  # straight-sided elements are undistorted


def test_box_faces_named():
    s = inputs.parse({"kind": "box", "material": "steel", "length": "10 mm", "width": "4 mm", "height": "3 mm"})
    model = geometry.build(s)
    for name, axis, value in [("xmin", 0, 0), ("xmax", 0, 10e-3), ("ymax", 1, 4e-3), ("zmin", 2, 0)]:
        nodes = model.regions[name].nodes
        np.testing.assert_allclose(model.mesh.points[nodes, axis], value, atol=1e-12)
