"""The Python API against the CLI it fronts: the same description gives the same results.json, dotted
overrides act as a study's parameters, bad ones are refused in one line."""

import json

import pytest

import flexdesign
from flexdesign.cli import main
from flexdesign.errors import InputError


def _figures(r: dict) -> dict:
    """results.json without what a second run changes (wall times)."""
    return {k: v for k, v in r.items() if k not in ("timing", "seconds")}


def test_analyze_is_the_cli(tmp_path):
    (tmp_path / "c.toml").write_text(open("geometry/cantilever.toml").read())
    assert main(["analyze", str(tmp_path / "c.toml"), "--out", str(tmp_path / "cli"), "--modes", "2", "-q",
                 "--no-pictures"]) in (0, None)
    cli = json.loads((tmp_path / "cli" / "results.json").read_text())
    api = flexdesign.analyze(tmp_path / "c.toml", modes=2)
    assert _figures(api.to_dict()) == _figures(cli)
    api.write(tmp_path / "api", pictures=False)
    assert _figures(json.loads((tmp_path / "api" / "results.json").read_text())) == _figures(cli)
    assert (tmp_path / "api" / "static.vtu").is_file() and (tmp_path / "api" / "report.md").is_file()


def test_overrides_are_dotted_description_keys():
    coarse = flexdesign.analyze("geometry/cantilever.toml", modes=1, **{"mesh.size": "6 mm"})
    finer = flexdesign.analyze("geometry/cantilever.toml", modes=1, **{"mesh.size": "4 mm"})
    assert finer.to_dict()["mesh"]["elements"] > coarse.to_dict()["mesh"]["elements"]
    assert finer.frequencies_hz[0] == pytest.approx(coarse.frequencies_hz[0], rel=0.05)
    with pytest.raises(InputError, match="mesh: unknown key 'siz'"):
        flexdesign.analyze("geometry/cantilever.toml", modes=1, **{"mesh.siz": "4 mm"})
    with pytest.raises(InputError, match="reference"):
        coarse.stiffness("nowhere")


def test_simulate_from_a_table_with_its_budget():
    import tomllib

    data = tomllib.load(open("examples/li2021_step_1.toml", "rb"))
    s = flexdesign.simulate(data, budget=True, duration="0.1 s")
    m = s.to_dict()
    assert set(m["budget"]["rms"]) == {"z", "rx", "ry"} and m["simulation"]["duration_s"] == pytest.approx(0.1)
    assert "analyze" in dir(flexdesign) and not hasattr(flexdesign, "no_such_verb")
