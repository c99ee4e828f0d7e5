"""A stage's mesh-convergence check part by part: each group of parts (the guider, the levers) meshed coarser
alone, a Richardson table per part with h from that part's nodes, the stage's estimate the parts' sum."""

import json

import pytest

from flexdesign import inputs
from flexdesign.analysis import convergence
from flexdesign.report import text

from test_stage_kinds import SMALL_STAGE


def _level(part, nodes, reported_nodes, value, direction="coarser"):
    return {"mesh": {"dofs": 1, "nodes": 1}, "convergence_direction": direction, "modes": [{"mode": 1, "frequency_hz": value}],
            "convergence_part": {"name": part, "part_scale": None, "nodes": nodes, "reported_nodes": reported_nodes}}


def test_per_part_richardson_recovers_a_sum_of_two_parts_errors():
    """f = f0 + a h_g^2 + b h_l^2 (two parts' discretisation errors, each of order 2 in its own h = (3 nodes)^-1/3):
    each part's levels alone give that part's correction exactly, so the summed extrapolation is f0 and the summed
    estimate the true error of the reported mesh (both terms of one sign here)."""
    f0, a, b = 100.0, 2.0e3, 9.0e3
    def f(ng, nl):
        return f0 + a * (3 * ng) ** (-2 / 3) + b * (3 * nl) ** (-2 / 3)

    ng, nl = 20000, 50000  # the reported mesh's guider and lever nodes
    levels = [_level("guider", 4000, ng, f(4000, nl)), _level("guider", 9000, ng, f(9000, nl)),
              _level("lever", 150000, nl, f(ng, 150000), "finer"), _level("lever", 90000, nl, f(ng, 90000), "finer")]
    reported = {"mesh": {"dofs": 1, "nodes": 1}, "modes": [{"mode": 1, "frequency_hz": f(ng, nl)}]}
    conv = convergence.table_of_levels(reported, levels)
    q = conv["quantities"]["mode_1_frequency"]
    assert set(conv["parts"]) == {"guider", "lever"}
    assert conv["parts"]["lever"]["reported_level"] == 0  # refined: the reported mesh is the coarsest of its three
    assert conv["parts"]["guider"]["quantities"]["mode_1_frequency"]["observed_order"] == pytest.approx(2, abs=1e-3)
    assert q["extrapolated"] == pytest.approx(f0, rel=1e-9)
    assert q["estimated_relative_error"] == pytest.approx((f(ng, nl) - f0) / f0, rel=1e-6)
    true_lever = b * (3 * nl) ** (-2 / 3) / f0
    assert q["by_part"]["lever"] == pytest.approx(true_lever, rel=1e-6) and q["dominant_part"] == "lever"
    lines = text.mode_lines({"convergence": conv})
    assert any(x.startswith("convergence mode_1_frequency: ") and "most from the lever" in x for x in lines)
    md = "\n".join(text.convergence_lines(conv))
    assert "**The guider meshed alone**" in md and "| guider | lever |" in md


def test_a_part_whose_levels_disagree_in_direction_gives_no_table():
    levels = [_level("guider", 4000, 20000, 1.0), _level("guider", 9000, 20000, 1.0, "finer"),
              _level("lever", 10, 20, 1.0), _level("lever", 14, 20, 1.0)]
    conv = convergence.table_of_levels({"mesh": {"dofs": 1, "nodes": 1}, "modes": []}, levels)
    assert "opposite directions" in conv["error"] and text.no_estimate(conv)


def test_a_superelement_stage_plans_two_meshes_per_part_and_a_full_one_two_whole(tmp_path, monkeypatch):
    """The plan: per group, meshes of that group alone with at least MIN_NODE_RATIO fewer (or more) nodes, the
    others at the reported sizes; --full checks the whole mesh; a study makes one level point per mesh."""
    monkeypatch.setenv("FLEXDESIGN_CACHE", str(tmp_path / "cache"))
    spec = inputs.parse({k: v for k, v in SMALL_STAGE.items() if k != "mesh"})  # the default mesh
    assert convergence.part_groups(spec) == ("guider", "lever") and convergence.level_count(spec) == 4
    assert convergence.part_groups(spec, "full") == () and convergence.level_count(spec, "full") == 2
    # coarser than the parts' defaults (SMALL_STAGE's 0.5 mm against its levers' 0.2 mm necks) the levers refine only
    # at their necks: the stage is checked whole, as a design study's 1.6 mm is
    assert convergence.part_groups(inputs.parse(SMALL_STAGE)) == ()
    found = convergence.plan(spec)
    assert [lv.part for lv in found] == ["guider", "guider", "lever", "lever"]
    for part in ("guider", "lever"):
        lv0, lv1 = [lv for lv in found if lv.part == part]
        assert dict(lv0.spec.mesh.part_scale) == {part: lv0.part_scale} and lv0.spec.mesh.size == spec.mesh.size
        if lv0.direction == "coarser":
            assert lv0.part_nodes * 1.25 <= lv1.part_nodes and lv1.part_nodes * 1.4 <= lv1.reported_part_nodes
        else:
            assert lv0.part_nodes >= 1.4 * lv1.part_nodes and lv1.part_nodes >= 1.25 * lv1.reported_part_nodes
    # the other group's mesh is untouched: its part is the reported one (the same key, so its reduction is cached)
    from flexdesign import geometry
    nominal = {p.name: p.key for p in geometry.layout(spec).parts}
    guider_level = {p.name: p.key for p in geometry.layout(found[0].spec).parts}
    assert guider_level["lever1"] == nominal["lever1"] and guider_level["guider"] != nominal["guider"]
    assert convergence.plan(spec, index=3)[0].spec == found[3].spec

    from flexdesign.inputs.study import Pipeline
    from flexdesign.studies import jobs
    main = jobs.Job({}, {k: v for k, v in SMALL_STAGE.items() if k != "mesh"}, "k", tmp_path / "k", Pipeline(),
                    str(tmp_path))
    level_jobs = jobs.level_jobs(main, tmp_path)
    assert [j.level for j in level_jobs] == [0, 1, 2, 3] and len({j.key for j in level_jobs}) == 4


def test_a_part_that_coarsens_only_at_its_necks_is_refined_instead():
    """A lever's mesh coarsens only at its necks: 1.4x fewer nodes took 13x and 69x its neck size, meshes outside
    the asymptotic range.  A part's coarser levels stop at PART_COARSEST times its size; past it, its levels are
    finer ones."""
    def slow(factor):  # nodes falling slowly with the size: 1.32x fewer at 4x, 1.4x only at ~5.4x
        return int(1e6 / factor ** 0.2), None

    with pytest.raises(convergence.NoCoarserMesh):
        convergence._levels(lambda f: f, slow, 10**6, False, 2, most=convergence.PART_COARSEST)
    assert convergence._levels(lambda f: f, slow, 10**6, False, 2, steps=14)[1][0] > convergence.PART_COARSEST

    def refined(factor):  # a refined part: every size with the factor (nodes ~ factor^-2 here)
        return int(1e6 / factor ** 2), None

    found = convergence._levels(lambda f: f, refined, 10**6, True, 2, starts=convergence.PART_FINER)
    assert [n for _, n, _ in found] == [refined(f)[0] for f, _, _ in found]
    assert found[0][1] >= 1.25e6 and found[1][1] >= 1.4 * found[0][1] and found[0][0] == pytest.approx(1 / 1.32)


def test_a_stage_checked_whole_says_what_its_levels_cannot_see(monkeypatch):
    """Coarser than its parts' defaults (a design study's 1.6 mm) a stage is checked whole, and its levers' mesh then
    changes only at their necks: the table says so (in results.json and in every report of it)."""
    spec = inputs.parse(SMALL_STAGE)
    monkeypatch.setattr(convergence, "levels", lambda spec, size, nodes, index=None: ([("a", None), ("b", None)], "finer"))
    found = convergence.plan(spec, size=5e-4, nodes=100)
    assert [lv.part for lv in found] == [None, None] and all("levers' mesh changes only" in lv.note for lv in found)
    assert convergence.plan(spec, "full", size=5e-4, nodes=100)[0].note is None  # a monolithic stage: no parts
    levels = [{"mesh": {"dofs": d, "nodes": d}, "modes": [{"mode": 1, "frequency_hz": v}], **lv.facts()}
              for d, v, lv in zip((4000, 2000), (1.02, 1.01), found)]  # finer: level 0 the finest
    conv = convergence.table_of_levels({"mesh": {"dofs": 1000, "nodes": 1000}, "modes": [{"mode": 1, "frequency_hz": 1.0}]},
                                       levels)
    assert conv["note"] == convergence.WHOLE_STAGE_NOTE and "quantities" in conv
    assert any(x.startswith("Note: the stage was meshed coarser") for x in text.convergence_lines(conv))
    assert any(x.startswith("convergence note: ") for x in text.mode_lines({"convergence": conv}))


def test_a_check_that_cannot_be_made_keeps_the_analysis(tmp_path, monkeypatch):
    """A further mesh that would not fit (or cannot be meshed) loses the estimate, not the analysis: results.json
    keeps every figure, its convergence says why, and so do the printed lines and the report."""
    from flexdesign.cli import main
    from flexdesign.errors import InputError

    def refuse(*args, **kwargs):
        raise InputError("analysis.convergence: factorising 9000000 DOFs needs about 31 GB, more than this machine")

    monkeypatch.setattr(convergence, "plan", refuse)
    out = tmp_path / "out"
    assert main(["analyze", "geometry/cantilever.toml", "--out", str(out), "--modes", "1", "--convergence",
                 "--no-pictures"]) == 0
    r = json.loads((out / "results.json").read_text())
    assert r["modes"][0]["frequency_hz"] > 0 and "31 GB" in r["convergence"]["error"]
    assert "No estimate: analysis.convergence: factorising" in (out / "report.md").read_text()


def test_a_mesh_that_does_not_refine_steadily_says_what_it_found():
    """The Li notch design's levers at 1.6 mm: 94 k nodes, and 86 k, 91 k, 85 k at finer sizes - the refusal names
    the counts it found (it said the mesh "does not change with the size", which it did)."""
    from flexdesign.errors import InputError

    counts = iter([86_232, 90_677, 85_225, 88_000, 87_000, 86_500, 89_000, 90_000])
    with pytest.raises(InputError, match=r"no mesh with 1.25x the 94485 nodes .*found 86232, 90677, 85225"):
        convergence._levels(lambda factor: factor, lambda spec: (next(counts), None), 94_485, finer=True, depth=1)
