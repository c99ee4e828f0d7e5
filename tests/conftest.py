import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))  # tests/meshes.py


@pytest.fixture
def write_toml(tmp_path):
    """Write a description file and return its path."""
    def _write(text, name="part.toml"):
        path = tmp_path / name
        path.write_text(text)
        return path
    return _write


@pytest.fixture(autouse=True, scope="session")
def _superelement_cache(tmp_path_factory):
    """The tests' superelements in a folder of their own (shared by the session's tests and study workers),
    never the user's cache."""
    import os

    os.environ["FLEXDESIGN_CACHE"] = str(tmp_path_factory.mktemp("superelement_cache"))
    yield
