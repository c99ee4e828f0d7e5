"""Every description file in geometry/ is an example and a test: it meshes, and small ones solve."""

from pathlib import Path

import numpy as np
import pytest

from flexdesign import geometry, inputs
from flexdesign.analysis.analyze import analyze
from flexdesign.fe.quality import check_elements

FILES = sorted((Path(__file__).parent.parent / "geometry").glob("*.toml"))
SOLVE_BELOW_DOFS = 60_000  # larger examples are meshed here and solved in the benchmarks


@pytest.mark.parametrize("path", FILES, ids=[p.stem for p in FILES])
def test_example(path):
    s = inputs.load(path)
    model = geometry.build(s)
    assert check_elements(model.mesh) > 0  # raises on any inverted or degenerate element
    if model.mesh.n_dofs < SOLVE_BELOW_DOFS:
        r = analyze(s, n_modes=1).results
        assert r["modes"][0]["frequency_hz"] > 0
        for ref in r["references"].values():
            assert np.all(np.isfinite(np.array(ref["compliance"], float)))


STUDIES = sorted((Path(__file__).parent.parent / "studies").glob("*.toml"))


@pytest.mark.parametrize("path", STUDIES, ids=[p.stem for p in STUDIES])
def test_study_file_is_valid(path):
    """Every shipped study parses, names outputs, and its points are well-formed descriptions (solving
    them is the benchmarks' and `make run`'s job)."""
    from flexdesign.inputs.study import ComparisonSpec
    from flexdesign.inputs.study import with_parameters
    from flexdesign.studies import plan
    from flexdesign.studies.jobs import job
    from flexdesign.studies.run import load

    study = load(path)
    if isinstance(study, ComparisonSpec):  # a comparison: every design, the sweep on the first
        first = study.designs[0].study
        for value in study.sweep["values"] if study.sweep else []:
            inputs.parse(with_parameters(first.base, {study.sweep["parameter"]: value}),
                         source_dir=first.base_path.parent)
        for d in study.designs:
            inputs.parse(d.study.base, source_dir=d.study.base_path.parent)
        assert study.verdict and set(study.verdict) <= set(study.outputs)
        return
    # an optimisation's first point is the middle of its ranges; a sample's are its own
    points = [plan.values_at(study, [0.5] * len(study.parameters))] if study.optimize else plan.points(study)
    assert points and study.outputs
    for values in points[:2]:
        j = job(study, values, Path("/nonexistent"))
        inputs.parse(j.description, source_dir=Path(j.source))


def test_main_job_points_are_the_shipped_stages():
    """The main job's two points are geometry/li2021_stage.toml and geometry/li2021_design.toml, value by value
    (the study names the files, `bases = [...]`; it copied the designed stage's eleven values before)."""
    from flexdesign.studies import plan
    from flexdesign.studies.jobs import job
    from flexdesign.studies.run import load

    root = Path(__file__).parent.parent
    study = load(root / "studies" / "li2021.toml")
    calibrated, designed = plan.points(study)
    for values, name in ((calibrated, "li2021_stage.toml"), (designed, "li2021_design.toml")):
        j = job(study, values, Path("/nonexistent"))
        ours = inputs.parse(j.description, source_dir=Path(j.source))
        shipped = inputs.load(root / "geometry" / name)
        assert ours.params == shipped.params, name
