"""The JSON Schemas `flexdesign schema` writes (for TOML editors) accept every shipped file, and refuse what the
readers refuse (a bare unit, an unknown key)."""

import tomllib
from pathlib import Path

import jsonschema
import pytest

from flexdesign.schemas import json_schema

ROOT = Path(__file__).resolve().parent.parent
SHIPPED = ([("description", p) for p in sorted((ROOT / "geometry").glob("*.toml"))]
           + [("study", p) for p in sorted((ROOT / "studies").glob("*.toml"))]
           + [("simulation", p) for p in sorted((ROOT / "examples").glob("*.toml"))])


@pytest.mark.parametrize("file_type, path", SHIPPED, ids=[p.name for _, p in SHIPPED])
def test_shipped_files_validate(file_type, path):
    jsonschema.validate(tomllib.loads(path.read_text()), json_schema(file_type))


def test_the_schema_refuses_what_the_reader_refuses():
    schema = json_schema("description")
    good = tomllib.loads((ROOT / "geometry" / "cantilever.toml").read_text())
    jsonschema.validate(good, schema)
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate({**good, "mesh": {"size": "mm"}}, schema)  # a unit without its number
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate({**good, "mesh": {"sise": "1 mm"}}, schema)  # a misspelt key


def test_a_description_starts_from_its_base(tmp_path, capsys):
    """`base = "other.toml"`: the base's keys, this file's over them (tables merged, [[arrays]] replaced); a
    missing base or a cycle is one line naming `base`."""
    from flexdesign import inputs
    from flexdesign.cli import main

    (tmp_path / "a.toml").write_text('kind = "box"\nmaterial = "steel"\nlength = "40 mm"\nwidth = "4 mm"\n'
                                     'height = "4 mm"\n[mesh]\nsize = "2 mm"\norder = 2\n[[fix]]\nregion = "xmin"\n'
                                     '[[reference]]\nname = "tip"\nregion = "xmax"\n')
    (tmp_path / "b.toml").write_text('base = "a.toml"\nlength = "60 mm"\n[mesh]\nsize = "3 mm"\n'
                                     '[[fix]]\nregion = "xmax"\n')
    b = inputs.load(tmp_path / "b.toml")
    assert b.params["length"] == "60 mm" and b.params["width"] == "4 mm"
    assert b.mesh.size == 3e-3 and b.mesh.order == 2
    assert [f.region for f in b.fixes] == ["xmax"] and b.name == "b"
    (tmp_path / "c.toml").write_text('base = "d.toml"\n')
    (tmp_path / "d.toml").write_text('base = "c.toml"\n')
    assert main(["mesh", str(tmp_path / "c.toml"), "--out", str(tmp_path / "c.vtu")]) == 2
    assert "base: " in capsys.readouterr().err
    (tmp_path / "e.toml").write_text('base = "nope.toml"\n')
    assert main(["mesh", str(tmp_path / "e.toml"), "--out", str(tmp_path / "e.vtu")]) == 2
    err = capsys.readouterr().err
    assert "base: " in err and "nope.toml" in err and "does not exist" in err
