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
