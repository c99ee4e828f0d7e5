"""The files ``analyze`` writes beside results.json: ``static.vtu`` (displacement, stress, von Mises, a 0/1
array per named region or part), ``mode_NN.vtu`` (each mode's shape, its frequency and label as field
data) collected by ``modes.pvd`` for ParaView, and ``pictures/`` (PNG: the deformed shape coloured by von
Mises stress, the first modes)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..fe.mesh import Mesh
from ..fe.stress import von_mises
from ..io.output import write_pvd, write_vtu


def merged(fields: list, arrays: list | None = None):
    """One mesh of every part's (placed) mesh; each field's displacement (and per-part ``arrays``) stacked."""
    points, elements, offset = [], [], 0
    for f in fields:
        points.append(f.mesh.points)
        elements.append(f.mesh.elements + offset)
        offset += f.mesh.n_nodes
    mesh = Mesh(np.vstack(points), np.vstack(elements), fields[0].mesh.element_type)
    displacement = np.vstack([f.displacement for f in fields])
    stacked = [np.vstack(parts) for parts in arrays] if arrays else []  # each array: one block per part
    return mesh, displacement, stacked


def _stacked_displacement(system, state) -> np.ndarray:
    """A state's displacement over every part's nodes, in the order :func:`merged` stacks the meshes."""
    return np.vstack([f.displacement for f in system.fields(state)])


def _region_arrays(analysis, fields) -> dict:
    """A 0/1 point array per named region of a monolithic model, or per part of a stage from superelements."""
    system = analysis.system
    n = sum(f.mesh.n_nodes for f in fields)
    out = {}
    model = getattr(system, "model", None)
    if model is not None and len(fields) == 1:
        for name, region in model.regions.items():
            flag = np.zeros(n, np.int8)
            flag[region.nodes] = 1
            out[f"region:{name}"] = flag
        return out
    start = 0
    for f in fields:
        flag = np.zeros(n, np.int8)
        flag[start:start + f.mesh.n_nodes] = 1
        out[f"part:{f.name}"] = flag
        start += f.mesh.n_nodes
    return out


def field_files(results: dict, pictures: bool | None = None, vtu: bool | None = None) -> tuple[bool, bool, str]:
    """Whether ``analyze`` writes its heavy files — (pictures, vtu, the line saying what was left out) —, each
    ``None`` chosen by the model: written where they cost little beside the analysis (a part, a stage's
    ``--full`` model: its solve dominates), asked for where they would be most of it (a stage from
    superelements: its fields are every part's expansion — a 1.1 M-DOF stage with its parts cached is analysed
    in about a second, 2 s as a whole process; its VTU files and pictures take 12 s more).

    >>> field_files({"superelements": {}})[:2], field_files({})[:2], field_files({"superelements": {}}, True)[:2]
    ((False, False), (True, True), (True, False))
    """
    by_default = "superelements" not in results
    draw = by_default if pictures is None else pictures
    write = by_default if vtu is None else vtu
    left = [what for what, done in (("the VTU files", write), ("the pictures and view.html", draw)) if not done]
    flags = [flag for flag, done in (("--vtu", write), ("--pictures", draw)) if not done]
    note = ""
    if left and not by_default and (pictures is None or vtu is None):
        note = (f"not written: {', '.join(left)} (a stage from superelements: its fields are every part's "
                f"expansion, most of a rerun's time); {' and '.join(flags)} write them")
    return draw, write, note


def write_analysis_files(folder: Path, analysis, pictures: bool = True, vtu: bool = True):
    """static.vtu (with the region or part arrays), mode_NN.vtu + modes.pvd, a stage's full_stroke.vtu (its
    worst corner) with ``vtu``, and with ``pictures`` the PNGs of OUT/pictures/.  The VTU files are written on
    two threads while the pictures are drawn (zlib, most of a VTU's time, runs outside the interpreter's lock):
    a 1.1 M-DOF stage's eight files and three pictures took 17 s one after the other."""
    from concurrent.futures import ThreadPoolExecutor

    folder = Path(folder)
    if not (pictures or vtu):
        return
    static = analysis.static
    mesh, u, (s,) = merged(static.fields, [static.stress])
    vm = von_mises(s)
    with ThreadPoolExecutor(max_workers=2) as pool:
        jobs = []

        def write(path, *args, **kwargs):
            if vtu:
                jobs.append(pool.submit(write_vtu, path, *args, **kwargs))

        write(folder / "static.vtu", mesh, {"displacement_m": u, "stress_pa": s, "von_mises_pa": vm,
                                            **_region_arrays(analysis, static.fields)})
        modes = analysis.modes
        entries, shapes = [], []
        if modes is not None:
            for k in range(modes.shapes.shape[1]):
                shape = _stacked_displacement(analysis.system, modes.shapes[:, k])
                shapes.append(shape)
                m = analysis.results["modes"][k]
                name = f"mode_{k + 1:02d}.vtu"
                # a mode's shape to float32's 7 digits (its scale is arbitrary): a quarter less to write
                write(folder / name, mesh, {"mode_shape": shape.astype(np.float32)},
                      field_data={"frequency_hz": np.array([m["frequency_hz"]]), "mode": np.array([k + 1])})
                entries.append((m["frequency_hz"], name, f"mode {k + 1}: {m['frequency_hz']:.6g} Hz ({m['label']})"))
            if vtu:
                write_pvd(folder / "modes.pvd", entries)
        corner = _full_stroke_corner(analysis)
        if corner is not None:
            write(folder / "full_stroke.vtu", corner[0], {"displacement_m": corner[1], "von_mises_pa": corner[2]})
        if pictures:
            try:
                write_pictures(folder, analysis, (mesh, u, vm), corner, shapes)
            except Exception as exc:  # noqa: BLE001 -- a renderer that cannot start must not cost the results
                import sys

                print(f"pictures: not drawn ({type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}); "
                      "results.json, report.md and the VTU files are written; --no-pictures skips them",
                      file=sys.stderr)
        for job in jobs:
            job.result()  # a writer's error, raised here


def write_pictures(folder: Path, analysis, static_field=None, corner=None, shapes=None):
    """OUT/pictures/ (rendered, :mod:`.render`): the deformed shape under the loads, a stage's worst full-stroke
    corner and its assembly, every computed mode; OUT/view.html, the interactive view of the same fields.
    ``shapes``: the modes' merged displacement fields when the caller has them (the VTU files' own)."""
    from . import render

    folder = Path(folder)
    static, modes, system = analysis.static, analysis.modes, analysis.system
    if static_field is None:
        mesh, u, (s,) = merged(static.fields, [static.stress])
        static_field = (mesh, u, von_mises(s))
        corner = _full_stroke_corner(analysis)
    mesh, u, vm = static_field
    (folder / "pictures").mkdir(exist_ok=True)
    names = _region_arrays(analysis, static.fields)
    stage = len(static.fields) > 1
    size = float(np.ptp(mesh.points, axis=0).max())
    name = analysis.spec.name
    if static.loaded:
        render.deformed(mesh, u, vm, folder / "pictures" / "static_von_mises.png",
                        f"{name}: deformed under the loads", names,
                        render.stage_extras(system, static.state, size) if stage else None)
    if corner is not None:  # the static model's merged mesh: the same placed parts, its outer faces found once
        render.deformed(mesh, corner[1], corner[2], folder / "pictures" / "full_stroke_von_mises.png", corner[3],
                        names, render.stage_extras(system, corner[4], size) if stage else None)
    if stage:
        render.assembly(static.fields, folder / "pictures" / "plan.png", f"{name}: the assembly",
                        render.stage_extras(system, size=size))
    listed = analysis.results["modes"] if modes is not None else []
    if shapes is None:
        shapes = [_stacked_displacement(system, modes.shapes[:, k])
                  for k in range(modes.shapes.shape[1])] if modes is not None else []
    # the modes' grid and the interactive view from one decimated surface: a mode's shape needs no million faces
    # at 500 px (the stress pictures above keep every face: a peak does)
    if not (static.loaded or shapes):
        if not any((folder / "pictures").iterdir()):
            (folder / "pictures").rmdir()  # nothing drawn: no empty folder either
        return  # nothing moves: no modes' grid, no view
    small = render.decimated(mesh, {"displacement_m": u, "von_mises_pa": vm,
                                    **{f"mode_{k}": shape for k, shape in enumerate(shapes)}})
    mode_fields = [small.point_data[f"mode_{k}"] for k in range(len(shapes))]
    if shapes:
        render.modes(small, mode_fields, listed, folder / "pictures" / "modes.png", f"{name}: modes",
                     extras=[render.stage_extras(system, modes.shapes[:, k], size) for k in range(len(shapes))]
                     if stage else None)
    render.view_html(small, folder / "view.html", (small.point_data["displacement_m"],
                                                   small.point_data["von_mises_pa"]) if static.loaded else None,
                     mode_fields, listed, name)


def _full_stroke_corner(analysis):
    """A stage's worst corner of the pose range, each port's unit-stroke state times its stroke there:
    (mesh, displacement, von Mises, title, state), or None."""
    full_stroke = analysis.results.get("full_stroke")
    if not full_stroke or not analysis.ports:
        return None
    worst = full_stroke["worst_corner"]
    state = sum(a * u for a, (u, _) in zip(worst["strokes_m"], analysis.ports))
    mesh, u, (s,) = merged(analysis.system.fields(state), [analysis.system.part_stresses(state)])
    pose = ", ".join(f"{d} {v:+.3g}" for d, v in zip(full_stroke["pose_dofs"], worst["pose"]))
    return (mesh, u, von_mises(s), f"{analysis.spec.name}: the full stroke's worst corner ({pose}; m, rad)", state)


def write_rom_modes(rom, folder: Path) -> str:
    """The kept fixed-interface modes of a monolithic model's ROM, expanded to its mesh (VTU)."""
    if rom.expansion is None:
        return "--vtu: this ROM was reduced from superelements; its parts' modes are in the cache, not expanded here"
    problem, red = rom.expansion
    folder.mkdir(parents=True, exist_ok=True)
    nb = red.n_boundary
    for k in range(red.T.shape[1] - nb):
        u = problem.node_displacements(problem.dofmap.T @ red.T[:, nb + k])
        write_vtu(folder / f"rom_mode_{k + 1:02d}.vtu", problem.mesh, {"mode_shape": u})
    return f"wrote {red.T.shape[1] - nb} kept mode shapes to {folder}"


def write_analyze_folder(folder: Path, point, results: dict, source, pictures: bool | None = None,
                         vtu: bool | None = None) -> str:
    """What ``flexdesign analyze --out`` writes into ``folder`` for a computed point (the CLI's and the Python
    API's one writer): results.json and report.md first (a failure drawing the fields must not cost the
    figures), the sensitivities' table and heat map, the VTU files and pictures (``None``: as
    :func:`field_files` chooses), the large-deflection steps.  Returns the line saying what was left out ("")."""
    from ..io.output import write_json
    from . import text as report_text

    folder = Path(folder)
    write_json(folder / "results.json", results)
    pictures, vtu, left_out = field_files(results, pictures, vtu)
    summary = report_text.markdown(results, source)
    if left_out:
        summary = summary.rstrip("\n") + f"\n\nFiles {left_out}.\n"
    (folder / "report.md").write_text(summary)
    name = point.spec.name
    if point.sensitivities is not None:
        from . import sensitivity as sensitivity_report

        sensitivity_report.write_files(folder, point.sensitivities, name, pictures)
    write_analysis_files(folder, point.analysis, pictures=pictures, vtu=vtu)
    if point.large is not None:
        from . import nonlinear as nonlinear_report

        nonlinear_report.write_steps(folder, point.large)
        if pictures:
            nonlinear_report.plot(results, folder / "nonlinear.png", f"{name}: large-deflection statics")
    # the report again, now with the pictures drawn, as markdown and as a page
    shown = sorted(p.relative_to(folder).as_posix() for p in [*folder.glob("pictures/*.png"), *folder.glob("*.png")])
    md = summary.rstrip("\n").split("\n")
    if shown:
        md += ["", "## Pictures", ""] + [f"![{Path(p).stem.replace('_', ' ')}]({p})\n" for p in shown]
    if (folder / "view.html").is_file():
        from .html import view_lines

        md += ["", "## Interactive view", "", *view_lines("view.html")]
    (folder / "report.md").write_text("\n".join(md) + "\n")
    from .html import to_html

    (folder / "report.html").write_text(to_html(md, f"{name}: analysis"))
    return left_out
