"""The rendered pictures and the interactive view, read back: a picture's pixels (the part in frame, coloured,
its peak marked), the view's embedded scene (parsed, not only found), the lumped shape's closed form."""

import base64
import io
import json
import re
import zipfile

import numpy as np
import pytest

import flexdesign
from flexdesign.geometry.rigid import disc_mass_matrix
from flexdesign.report import render


@pytest.fixture(scope="module")
def cantilever(tmp_path_factory):
    """The cantilever at a coarse mesh, its folder written with pictures."""
    folder = tmp_path_factory.mktemp("cantilever")
    result = flexdesign.analyze("geometry/cantilever.toml", modes=4, **{"mesh.size": "2.5 mm"})
    result.write(folder, pictures=True)
    return folder


def _image(path):
    import matplotlib.image

    return matplotlib.image.imread(str(path))[..., :3]


def _drawn(image, band: int):
    """Pixels that are not the white background, below the title ``band`` (rows)."""
    body = image[band:]
    return np.any(body < 0.9, axis=2)


def test_the_stress_picture_shows_the_part_in_frame_coloured_and_its_peak(cantilever):
    image = _image(cantilever / "pictures" / "static_von_mises.png")
    drawn = _drawn(image, band=40)
    assert 0.02 < drawn.mean() < 0.6, "blank or filled"
    # in frame: nothing drawn on the picture's outer rows and columns (the part not clipped)
    assert not drawn[-3:].any() and not drawn[:, :3].any() and not drawn[:, -3:].any()
    # coloured by the stress map, not one flat grey: several hues among the saturated pixels
    body = image[40:]
    saturated = (body.max(axis=2) - body.min(axis=2)) > 0.3
    import matplotlib.colors

    hues = matplotlib.colors.rgb_to_hsv(body[saturated])[:, 0]
    assert saturated.mean() > 0.01 and len(np.unique(np.round(hues * 12))) >= 4
    # the peak's marker (magenta) is drawn
    magenta = (body[..., 0] > 0.8) & (body[..., 1] < 0.3) & (body[..., 2] > 0.8)
    assert magenta.sum() > 20


def test_every_requested_mode_is_drawn(cantilever):
    image = _image(cantilever / "pictures" / "modes.png")
    # four modes: a 2 x 2 grid, each panel with the part drawn in it
    h, w = image.shape[:2]
    body = image[40:]
    panels = [body[r * (h - 40) // 2:(r + 1) * (h - 40) // 2, c * w // 2:(c + 1) * w // 2] for r in (0, 1) for c in (0, 1)]
    assert all(np.any(p < 0.6, axis=2).mean() > 0.01 for p in panels)


def _scene(path) -> dict:
    page = path.read_text()
    assert page.lower().startswith("<!doctype html") or "<html" in page[:500]
    # offline: no script or style fetched from elsewhere
    assert not re.search(r"<script[^>]+src=", page) and not re.search(r"<link[^>]+href=\"http", page)
    data = re.search(r'const base64Str = "([^"]+)"', page).group(1)
    archive = zipfile.ZipFile(io.BytesIO(base64.b64decode(data)))
    return json.loads(archive.read("index.json"))


def _field(index: dict, name: str) -> np.ndarray:
    """A point array of the scene, decoded from its embedded bytes."""
    text = json.dumps(index["scene"])
    at = text.index(f'"name": "{name}"')
    key = re.findall(r'"hash": "([^"]+)"', text[:at])[-1]
    entry = index["hashes"][key]
    assert entry["type"] == "Float32Array"
    return np.frombuffer(base64.b64decode(entry["content"]), np.float32)


def test_the_interactive_view_embeds_the_fields(cantilever):
    index = _scene(cantilever / "view.html")
    text = json.dumps(index["scene"])
    # the static state and the four modes, each an actor with its outline and label, and the title
    assert text.count('"vtkOpenGLActor"') == 3 * 5 + 1
    assert text.count('"name": "|u|"') == 4
    # the embedded von Mises field is the analysis' own, in MPa (the peak node is a surface node)
    results = json.loads((cantilever / "results.json").read_text())
    field = _field(index, "von Mises (MPa)")
    assert len(field) > 100 and field.min() >= 0
    assert field.max() == pytest.approx(results["stress"]["max_von_mises_pa"] * 1e-6, rel=1e-6)
    assert (cantilever / "view.html").stat().st_size < 5e6
    assert "view.html" in (cantilever / "report.html").read_text()


def test_the_lumped_shape_is_the_disc_of_the_same_mass_and_inertia():
    mass = disc_mass_matrix(7800.0, 0.2, 0.03, about_z=-0.015)  # a disc standing on the point
    centre, radius, thickness = render.lumped_shape(mass, np.array([0.0, 0.0, 0.01]))
    assert radius == pytest.approx(0.2, rel=1e-9) and thickness == pytest.approx(0.03, rel=1e-6)
    np.testing.assert_allclose(centre, [0.0, 0.0, 0.025], atol=1e-12)


def test_the_peak_is_named_by_its_smallest_part_and_region():
    names = {"part:guider": np.array([1, 1, 0, 0]), "part:lever1": np.array([0, 0, 1, 1]),
             "region:hinge": np.array([0, 0, 1, 0]), "region:body": np.array([0, 1, 1, 1])}
    assert render.peak_name(2, names) == "lever1, hinge"
    assert render.peak_name(0, names) == "guider"


def test_the_view_is_written_with_no_network(tmp_path, monkeypatch):
    """The export serialises the scene itself: no server started, nothing fetched (a closed network here)."""
    import socket

    def refuse(*_args, **_kwargs):
        raise AssertionError("the view's export opened a connection")

    monkeypatch.setattr(socket.socket, "connect", refuse)
    monkeypatch.setattr(socket.socket, "bind", refuse)
    corners = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], float)
    cube = render.polydata(corners, [[0, 1, 3, 2], [4, 6, 7, 5], [0, 4, 5, 1], [2, 3, 7, 6], [0, 2, 6, 4], [1, 5, 7, 3]])
    twist = np.cross([0.0, 0.0, 1.0], corners - 0.5) * corners[:, 2:]
    render.view_html(cube, tmp_path / "view.html", mode_shapes=[twist],
                     modes_results=[{"frequency_hz": 100.0, "label": "rz"}], title="cube")
    index = _scene(tmp_path / "view.html")
    assert len(_field(index, "|u|")) >= 8


def test_a_renderer_that_fails_costs_the_pictures_only(tmp_path, monkeypatch, capsys):
    from flexdesign.report import files

    def broken(*_args, **_kwargs):
        raise RuntimeError("no EGL display")

    monkeypatch.setattr(files, "write_pictures", broken)
    result = flexdesign.analyze("geometry/cantilever.toml", modes=1, **{"mesh.size": "5 mm"})
    result.write(tmp_path / "out", pictures=True)
    err = capsys.readouterr().err
    assert "pictures: not drawn (RuntimeError: no EGL display)" in err and err.count("\n") == 1
    assert (tmp_path / "out" / "results.json").is_file() and (tmp_path / "out" / "static.vtu").is_file()
    assert (tmp_path / "out" / "report.md").is_file()
