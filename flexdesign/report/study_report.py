"""A study's report: results.csv, report.md and report.html with PNG plots, the study file echoed."""

from __future__ import annotations

import csv
import re
from pathlib import Path

import numpy as np

from .units import output_unit


def write_csv(rows: list[dict], path: Path):
    columns = list(dict.fromkeys(k for r in rows for k in r))
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=columns)
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in columns})
    tmp.replace(path)


def _numeric(values):
    out = []
    for v in values:
        if isinstance(v, (int, float)) and not isinstance(v, bool):
            out.append(float(v))
        elif isinstance(v, str):
            try:
                out.append(float(v.split()[0]))
            except (ValueError, IndexError):
                out.append(np.nan)
        else:
            out.append(np.nan)
    return np.array(out)


def closed_form_pairs(paths: dict) -> list[tuple[str, str]]:
    """(FE output, closed-form output) name pairs among a study's outputs: ``analytic.<figure>.fe`` beside
    ``analytic.<figure>.analytic`` (a kind's closed form printed beside its FE figure), drawn on one plot.

    >>> closed_form_pairs({"R_fe": "analytic.r.fe", "R_formula": "analytic.r.analytic", "f1": "modes.0.frequency_hz"})
    [('R_fe', 'R_formula')]
    """
    by_path = {str(v): k for k, v in paths.items()}
    return [(by_path[f"{path[:-len('.analytic')]}.fe"], name) for name, path in paths.items()
            if str(path).startswith("analytic.") and str(path).endswith(".analytic")
            and f"{str(path)[:-len('.analytic')]}.fe" in by_path]


def plots(rows, parameters, outputs, folder: Path, pareto=None, paths: dict | None = None) -> list[str]:
    """One figure per output against the parameters (two parameters: against the one with more levels, a line
    per level of the other); an FE output and its closed form (:func:`closed_form_pairs`) share one figure,
    the closed form dashed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ok = [r for r in rows if r["status"] == "ok"]
    files = []
    if not ok:
        return files
    units = {p: _unit(ok, p) for p in parameters}
    pairs = [pair for pair in closed_form_pairs(paths or {}) if pair[0] in outputs and pair[1] in outputs]
    paired = {name for pair in pairs for name in pair}
    # the FE beside its closed form first: the comparison a sweep of a kind with a formula is for
    figures = [(list(pair), f"{pair[0]}_vs_{pair[1]}") for pair in pairs] + [([out], out) for out in outputs
                                                                             if out not in paired]
    for names, file in figures:
        curves = [(name, _numeric([r.get(name) for r in ok])) for name in names]
        curves = [(name, y) for name, y in curves if not np.all(np.isnan(y))]
        if not curves:
            continue
        if len(parameters) == 2:
            fig = _two_parameter_plot(ok, parameters, units, curves)
        else:
            # at most four panels a row: ten parameters in one row made a 5000 x 360 px strip
            columns = min(4, len(parameters))
            rows_of_panels = -(-len(parameters) // columns)
            fig, axes = plt.subplots(rows_of_panels, columns, figsize=(4.2 * columns, 3.4 * rows_of_panels), dpi=110,
                                     squeeze=False)
            for ax in axes.ravel()[len(parameters):]:
                ax.set_visible(False)
            for ax, p in zip(axes.ravel(), parameters):
                x = _numeric([r[f"param.{p}"] for r in ok])
                order = np.argsort(x)
                for (name, y), style in zip(curves, ("o-", "s--")):
                    ax.plot(x[order], y[order], style if len(parameters) == 1 else style[0], ms=4, label=name)
                ax.set_xlabel(_axis_label(p, units[p]))
                ax.set_ylabel(", ".join(_output_label(name, paths) for name, _ in curves))
                if len(curves) > 1:
                    ax.legend(fontsize=8)
                ax.grid(alpha=0.3)
        save_figure(fig, folder, f"{file}.png", files)
    if pareto and len(pareto) == 2:
        a, b = (_numeric([r.get(k) for r in ok]) for k in pareto)
        fig, ax = plt.subplots(figsize=(4.5, 3.5), dpi=100)
        ax.plot(a, b, "o", ms=4)
        front = [i for i in range(len(a)) if not any((a[j] <= a[i] and b[j] <= b[i]) and (a[j] < a[i] or b[j] < b[i])
                                                     for j in range(len(a)))]
        front = sorted(front, key=lambda i: a[i])
        ax.plot(a[front], b[front], "r-", lw=1, label="Pareto front (both minimised)")
        ax.set_xlabel(pareto[0]), ax.set_ylabel(pareto[1]), ax.legend(fontsize=7)
        save_figure(fig, folder, "pareto.png", files)
    return files


def _output_label(name: str, paths: dict | None) -> str:
    unit = output_unit(str((paths or {}).get(name, name)))
    return f"{name} ({unit})" if unit and unit != "1" else name


def _unit(rows, parameter) -> str:
    """The unit a parameter's values were written in ("mm" for "1.5 mm"), or ""."""
    return next((str(r[f"param.{parameter}"]).split(None, 1)[1] for r in rows
                 if isinstance(r[f"param.{parameter}"], str) and " " in str(r[f"param.{parameter}"])), "")


def _axis_label(parameter, unit) -> str:
    return f"{parameter} ({unit})" if unit else parameter


def _two_parameter_plot(rows, parameters, units, curves):
    """Each output against the parameter with more levels, one line per level of the other (a colour per
    level; a second curve, the closed form, dashed in the same colour); more than 8 levels: points coloured by
    the level.  Lines, not a heat map: the values and the trend read off directly, and the FE and its closed
    form lie on one plot."""
    import matplotlib.pyplot as plt

    a, b = (_numeric([r[f"param.{p}"] for r in rows]) for p in parameters)
    (x, px), (s, ps) = ((a, 0), (b, 1)) if len(np.unique(b)) <= len(np.unique(a)) else ((b, 1), (a, 0))
    series = np.unique(s)
    fig, ax = plt.subplots(figsize=(6.4, 4.2), dpi=110)
    colours = plt.get_cmap("viridis")(np.linspace(0, 0.9, max(len(series), 1)))
    level_name = parameters[ps]
    for k, (name, y) in enumerate(curves):
        style = ("o-", "s--")[k % 2]
        if len(series) > 8:
            sc = ax.scatter(x, y, c=s, s=14, cmap="viridis", marker="os"[k % 2], label=name)
            if k == 0:
                fig.colorbar(sc, ax=ax, label=_axis_label(level_name, units[level_name]))
            continue
        for colour, level in zip(colours, series):
            pick = s == level
            order = np.argsort(x[pick])
            what = f"{level_name} = {level:.4g} {units[level_name]}".rstrip()
            ax.plot(x[pick][order], y[pick][order], style, ms=4, color=colour,
                    label=f"{name}, {what}" if len(curves) > 1 else what)
    ax.legend(fontsize=7)
    ax.set_xlabel(_axis_label(parameters[px], units[parameters[px]]))
    ax.set_ylabel(", ".join(name for name, _ in curves))
    ax.grid(alpha=0.3)
    return fig


def save_figure(fig, folder: Path, name: str, files: list):
    """Lay out, write ``folder/name``, close, and list it in ``files``."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(folder / name)
    plt.close(fig)
    files.append(name)


SIGNIFICANT = 4  # digits of a report's numbers (results.csv keeps them all)
_QUANTITY = re.compile(r"\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*([^\d\s].*)?")


def _fmt(v):
    """A value for a report's table: numbers to :data:`SIGNIFICANT` digits, a quantity ("46.18629 mm") too."""
    if v is None or v == "":
        return "—"
    if isinstance(v, float):
        return f"{v:.{SIGNIFICANT}g}"
    if isinstance(v, str):
        m = _QUANTITY.fullmatch(v)
        if m and m.group(2):
            return f"{float(m.group(1)):.{SIGNIFICANT}g} {m.group(2).strip()}"
    return str(v)


def _header(name: str, path: str) -> str:
    unit = output_unit(path)
    return f"{name} ({unit})" if unit else name


def with_error(value, error) -> str:
    """A figure as a table shows it, its estimated mesh error in brackets where it has one: per cent, two digits,
    never in exponent form (a 400 % error reads as 400)."""
    if not isinstance(error, float):
        return _fmt(value)
    percent = f"{100 * error:.2g}" if error < 1 else f"{100 * error:.0f}"
    return f"{_fmt(value)} (±{percent} %)"


def paper_table(study, rows) -> list[str]:
    """``[report] paper = {output = value}``: each output beside the published number (markdown lines), one
    column per point that solved (up to four), its mesh error in brackets where the point has convergence levels."""
    paper = study.report.get("paper") or {}
    ok = [r for r in rows if r["status"] == "ok"][:4]
    if not paper or not ok:
        return []
    names = [f"{r['label']} (`{r['key'][:8]}`)" if r.get("label") else f"`{r['key'][:8]}`" for r in ok]
    bracketed = any(isinstance(r.get(f"{n}_error"), float) for r in ok for n in paper)
    lines = ["## flexdesign beside the paper", ""] + (
        ["Mesh-convergence estimates in brackets (each output Richardson'd over the point's three meshes - a stage "
         "from superelements: per part, the parts' estimates summed - as its convergence table below; none for the loop's figures, which are not the mesh's).", ""] if bracketed else []) + [
             "| output | key | " + " | ".join(f"{n} | / paper - 1" for n in names) + " | paper |",
             "|---|---|" + "---|---|" * len(ok) + "---|"]
    for name, ref in paper.items():
        cells = []
        for r in ok:
            ours = r.get(name)
            cells += [with_error(ours, r.get(f"{name}_error")),
                      f"{100 * (ours / ref - 1):+.1f} %" if isinstance(ours, (int, float))
                      and isinstance(ref, (int, float)) and ref else "—"]
        lines.append(f"| {name} | `{study.outputs.get(name, '')}` | " + " | ".join(cells) + f" | {_fmt(ref)} |")
    note = study.report.get("paper_note")
    return lines + ([""] + [note] if note else []) + [""]


def history_plot(rows, o: dict, folder: Path) -> list[str]:
    """An optimisation's objective per evaluation, one series per start, feasible points filled."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    files = []
    fig, ax = plt.subplots(figsize=(6, 3.4), dpi=100)
    for start in sorted({r.get("start", 1) for r in rows}):
        mine = [r for r in rows if r.get("start", 1) == start and r["status"] == "ok"]
        x = np.array([r["evaluation"] for r in mine], float)
        y = _numeric([r.get(o["objective"]) for r in mine])
        feasible = np.array([bool(r.get("feasible")) for r in mine], bool)  # bool even when no point solved
        line, = ax.plot(x, y, "-", lw=0.8, label=f"start {start}")
        ax.plot(x[~feasible], y[~feasible], "o", mfc="none", color=line.get_color(), ms=4)
        ax.plot(x[feasible], y[feasible], "o", color=line.get_color(), ms=5)
    ax.set_xlabel("evaluation")
    ax.set_ylabel(o["objective"])
    ax.set_title(f"{o['sense']} {o['objective']} (filled: feasible)", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    save_figure(fig, folder, "history.png", files)
    return files


def optimisation_lines(study, rows, o: dict | None) -> list[str]:
    if not o:
        return []
    own = o["method"] == "SAO"  # flexdesign's sequential approximate optimisation (studies/sao.py), not scipy's
    by = "sequential approximate optimisation (SAO)" if own else f"scipy.optimize.minimize ({o['method']})"
    lines = ["## Optimisation", "", f"{o['sense']} `{o['objective']}` with {by} over {', '.join(study.parameters)}; "
             f"{o['evaluations']} evaluations from {o.get('starts', 1)} start(s); {'why it stopped' if own else 'scipy'}: "
             f"{o['scipy_message']}"]
    if study.constraints:
        lines.append("subject to " + ", ".join(f"`{c}`" for c in study.constraints))
    if o.get("gradients"):
        lines.append(f"gradients: {o['gradients']}")
    best = next((r for r in rows if r.get("best")), None)
    if best:
        lines += ["", f"Best feasible point (start {best.get('start', 1)}, evaluation {best['evaluation']}): " + ", ".join(
            f"{p} = {_fmt(best[f'param.{p}'])}" for p in study.parameters) + "; " + ", ".join(
            f"{o_} = {_fmt(best.get(o_))}" for o_ in study.outputs), ""]
    else:
        lines += ["", "**No feasible point was found.** The closest (the largest shortfall smallest; each missed "
                  "constraint by how much, relative to its bound):", ""]
        by_key = {r["key"]: r for r in rows}
        for c in o.get("closest", []):
            r = by_key.get(c["key"], {})
            lines.append(f"- `{c['key'][:8]}` (start {c['start']}, evaluation {c['evaluation']}): " + ", ".join(
                f"`{t}` by {100 * x:.1f} %" for t, x in c["missed"].items()) + "; " + ", ".join(
                f"{p} = {_fmt(r.get(f'param.{p}'))}" for p in study.parameters))
        lines.append("")
    return lines


def point_sections(results: dict, rel: str, folder: Path | None = None) -> list[str]:
    """One point in full: the analysis summary, its pictures, its mesh convergence, the ROM's checks, the
    simulations."""
    from . import text

    lines = [f"## Point `{rel}`" + (f": {results['description']}" if results.get("description") else ""), "",
             "```", text.summary(results), "```", ""]
    pictures = sorted((folder / rel / "pictures").glob("*.png")) if folder is not None else []
    lines += [f"![{p.stem}]({rel}/pictures/{p.name})" for p in pictures] + ([""] if pictures else [])
    if folder is not None and (folder / rel / "view.html").is_file():
        from .html import view_lines

        lines += view_lines(f"{rel}/view.html")
    conv = text.markdown(results, results.get("name")).split("## Mesh convergence", 1)
    if len(conv) == 2:
        lines += ["### Mesh convergence" + conv[1].rstrip(), ""]
    rom = results.get("rom")
    if rom:
        checks = rom["checks"]
        lines += ["### Reduced model", "", f"{rom['method']} with {rom['modes_kept']} fixed-interface modes, "
                  f"{rom['coordinates']} coordinates, inputs {', '.join(rom['inputs'])}"
                  + (f", actuator stiffness {rom['actuator_stiffness_n_per_m']:.4g} N/m in series"
                     if rom.get("actuator_stiffness_n_per_m") else "")
                  + f"; static gain vs the full FE model: {checks['static_gain_relative_error']:.2e} (relative); "
                  f"file `{rel}/{rom['file']}`.", "", "| mode | full FE (Hz) | ROM (Hz) | difference |", "|---|---|---|---|"]
        lines += [f"| {c['mode']} | {c['full_hz']:.6g} | {c['rom_hz']:.6g} | {100 * c['relative_error']:+.3f} % |"
                  for c in checks["frequencies"]]
        lines.append("")
    for name, m in (results.get("metrics") or {}).items():
        st = m["settling_time_s"]
        pe = m["steady_state_peak_error"]
        lines += [f"### Simulation `{name}` on the ROM", "",
                  "settling time (s): " + ", ".join(f"{a} {_fmt(v)}" for a, v in st.items())
                  + "; steady-state peak error: " + ", ".join(
                      f"{a} {_fmt(v)} {'m' if a == 'z' else 'rad'}" for a, v in pe.items())
                  + "; claims: " + (", ".join(f"{k} {'met' if v else '**not met**'}"
                                              for k, v in m.get("claim_met", {}).items()) or "none"), "",
                  f"![{name} pose]({rel}/sims/{name}/pose.png)", ""]
    return lines


def write_reports(study, result, folder: Path, seconds: float):
    """``result``: a :class:`~flexdesign.studies.sweep.StudyResult`."""
    rows = result.rows
    params = list(study.parameters)
    outputs = list(study.outputs)
    o = result.optimisation
    for r, label in zip(rows, study.labels):  # a list sample's rows come in its points' order
        r["label"] = label
    if study.labels:
        images = []  # a few named points: the table is the picture
    elif o:  # an optimisation's points follow its search: its history says more than one scatter per output
        images = history_plot(rows, o, folder) + plots(rows, params, [o["objective"]], folder)
    else:
        images = (plots(rows, params, outputs, folder, pareto=study.report.get("pareto"), paths=study.outputs)
                  if params else [])
    n_ok = sum(r["status"] == "ok" for r in rows)
    compute = sum(r.get("seconds") or 0.0 for r in rows)
    how = (f"optimisation ({o['method']}, {o.get('starts', 1)} start(s))" if o else f"sample: {study.method}")
    extra = [c for c in ("label", "start", "evaluation", "feasible", "best") if any(c in r for r in rows)]
    head = (["point"] + extra + params + [_header(o_, study.outputs[o_]) for o_ in outputs]
            + ["status", "compute (s)"])
    table = [[r["key"][:8]] + [_fmt(r.get(c)) for c in extra] + [_fmt(r[f"param.{p}"]) for p in params]
             + [_fmt(r.get(o)) for o in outputs]
             + [r["status"] + (f": {r['error']}" if r.get("error") else ""), _fmt(r.get("seconds"))] for r in rows]
    md = [f"# Study {study.path.stem}", "", f"Base description: `{study.base_path.name}`; {how}, "
          f"{len(rows)} points ({n_ok} ok, {len(rows) - n_ok} failed); this run {seconds:.1f} s, the points' "
          f"compute time {compute:.0f} s (a resumed run reuses finished points).", ""]
    md += scatter_lines(study, result)
    # the answer first (the verdict, the best point, the paper's numbers, the pictures), then every point folded
    md += optimisation_lines(study, rows, o) + paper_table(study, rows)
    md += [f"![{i}]({i})" for i in images]
    md += best_mode_shapes(study, rows, folder)
    md += ["", f"<details><summary>All {len(rows)} points (numbers to {SIGNIFICANT} digits; results.csv has them "
           "all)</summary>", "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    md += ["| " + " | ".join(row) + " |" for row in table] + ["", "</details>", ""]
    if study.pipeline.rom or study.pipeline.analysis.convergence:
        import json
        for r in [r for r in rows if r["status"] == "ok"][: study.report.get("points_in_full", 1)]:
            results = json.loads((folder / "points" / r["key"] / "results.json").read_text())
            md += point_sections(results, f"points/{r['key']}", folder)
    md += ["", "## Study file", "", "```toml", study.text.rstrip(), "```", ""]
    (folder / "report.md").write_text("\n".join(md))
    (folder / "report.html").write_text(markdown_to_html(md, f"Study {study.path.stem}"))


def best_mode_shapes(study, rows, folder: Path) -> list[str]:
    """``[report] mode_shapes = n``: the best point's (the optimum, else the first that solved) first modes."""
    from .html import view_lines
    from .mode_shapes import render, view

    if not study.pipeline.mode_shapes:
        return []
    ok = [r for r in rows if r["status"] == "ok"]
    best = next((r for r in ok if r.get("best")), ok[0] if ok else None)
    npz = folder / "points" / best["key"] / "modes.npz" if best else None
    if npz is None or not npz.is_file():
        return []
    render(npz, folder / "best_point_modes.png", title=f"point {best['key'][:8]}")
    view(npz, folder / "view.html", title=f"point {best['key'][:8]}")
    return ["", f"Mode shapes of point `{best['key'][:8]}`" + (" (the optimum)" if best.get("best") else "") + ":",
            "", "![mode shapes](best_point_modes.png)", "", *view_lines("view.html")]


def markdown_to_html(lines: list[str], title: str) -> str:
    """The report's page (:func:`flexdesign.report.html.to_html`)."""
    from .html import to_html

    return to_html(lines, title)


def scatter_lines(study, result) -> list[str]:
    """What a study's [tolerance] gives its points (each output's linear band) and where first order is stretched."""
    if not study.pipeline.scatter:
        return []
    given = ", ".join(f"{k} {v}" for k, v in study.pipeline.scatter)
    warning = result.scatter_warning
    return [f"Scatter ([tolerance]: {given}, the rest at `flexdesign tolerance`'s defaults): every output's "
            "`.p05`, `.p95` and `.std` are its first-order error budget at each point (sensitivity times "
            "tolerance), not samples." + (f" {warning}" if warning else ""), ""]


def study_lines(spec, result, out: Path) -> list[str]:
    """What ``flexdesign study`` prints of a sweep, sample or optimisation: every point's parameters and outputs."""
    names = list(spec.parameters) + list(spec.outputs)
    lines = ["  ".join(f"{n:>14}" for n in names) + "  status"]
    for r in result.rows:
        vals = [r[f"param.{p}"] for p in spec.parameters] + [r.get(o) for o in spec.outputs]
        lines.append("  ".join(f"{v:>14.6g}" if isinstance(v, float) else f"{str(v):>14}" for v in vals)
                     + f"  {r['status']}" + (f" ({r['error']})" if r.get("error") else ""))
    n_ok = len(result.rows) - result.failed
    if result.scatter_warning:
        lines.append(f"study: warning: {result.scatter_warning}")
    lines.append(f"{len(result.rows)} points, {n_ok} ok, {result.failed} failed; wrote {out / 'results.csv'} and "
                 f"{out / 'report.md'}")
    return lines
