"""A comparison study's report: the verdict table, the sweep table and plots, the tolerance
distributions, each final point's mesh convergence, the study file echoed."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from . import text
from .study_report import _fmt, _numeric, markdown_to_html, save_figure, with_error, write_csv


def _by(line) -> str:
    if line["winner"] is None:
        return "—"
    return f"**{line['winner']}**" + (f" ({line['by']:.3g}×)" if line["by"] is not None else "")


def verdict_lines(comp, lines: list[dict], names: list[str]) -> list[str]:
    out = ["| output | | better | " + " | ".join(names) + " | winner (better / worse) |",
           "|---|---|---|" + "---|" * len(names) + "---|"]
    for ln in lines:
        cells = []
        for d in names:
            cells.append(with_error(ln["values"].get(d), ln["errors"].get(d)))
        out.append(f"| `{ln['output']}` | {ln['what']} | {ln['better_is']} | " + " | ".join(cells) + f" | {_by(ln)} |")
    return out


def _convergence_sentence(comp, lines: list[dict]) -> str:
    """What the verdict says of its figures' mesh error: in brackets where an output has an estimate; otherwise
    where the estimates are (per quantity of the analysis, not per output) - never a promise the table breaks."""
    if not comp.pipeline.analysis.convergence:
        return " No mesh-convergence levels in this comparison."
    with_estimates = {d for ln in lines for d, e in ln["errors"].items() if isinstance(e, float)}
    if with_estimates:
        without = sorted({d for ln in lines for d in ln["errors"]} - with_estimates)
        return (" Mesh-convergence estimates in brackets (Richardson over three meshes, per part for a stage from "
                "superelements; see the end)"
                + (f"; none for {', '.join(without)} (why: at the end)." if without else "."))
    return (" The outputs have no mesh-error estimates of their own: each design's convergence table (the analysis' "
            "quantities over three meshes, Richardson) is at the end.")


def sweep_lines(comp, result, names) -> list[str]:
    if not comp.sweep:
        return []
    matched = [d for d in comp.designs if d.match_parameter]
    head = [comp.sweep["parameter"]] + [f"{d.name}.{d.match_parameter}" for d in matched]
    head += [f"{o}: winner" for o in comp.verdict]
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for pair in result.pairs:
        cells = [_fmt(pair["sweep"])]
        for d in matched:
            r = pair["rows"][d.name]
            cells.append(_fmt(r.get(f"param.{d.match_parameter}"))
                         + (f" — **{pair['match_error'][d.name]}**" if pair["match_error"].get(d.name) else ""))
        for o, sense in comp.verdict.items():
            vals = {d: pair["rows"][d].get(o) for d in names}
            known = {d: v for d, v in vals.items() if isinstance(v, (int, float))}
            if len(known) == len(names):
                win = max(known, key=lambda d: sense * known[d])
                cells.append(f"{win} (" + ", ".join(f"{_fmt(known[d])}" for d in names) + ")")
            else:
                cells.append("—")
        out.append("| " + " | ".join(cells) + " |")
    return out


def sweep_plots(comp, result, names, folder: Path) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not comp.sweep or len(result.pairs) < 2:
        return []
    x = _numeric([p["sweep"] for p in result.pairs])
    unit = str(result.pairs[0]["sweep"]).split(None, 1)[1] if " " in str(result.pairs[0]["sweep"]) else ""
    files = []
    for o in comp.verdict:
        fig, ax = plt.subplots(figsize=(4.5, 3.3), dpi=100)
        for d in names:
            y = _numeric([p["rows"][d].get(o) for p in result.pairs])
            ax.plot(x, y, "o-", ms=4, label=d)
        ax.set_xlabel(f"{comp.designs[0].name}.{comp.sweep['parameter']}" + (f" ({unit})" if unit else ""))
        ax.set_ylabel(o)
        if np.nanmin(_numeric([p["rows"][d].get(o) for p in result.pairs for d in names])) > 0:
            ax.set_yscale("log")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7)
        save_figure(fig, folder, f"sweep_{o}.png", files)
    return files


def tolerance_lines(comp, result, names) -> list[str]:
    if not result.tolerance:
        return []
    specs = "; ".join(f"{d.name}: " + ", ".join(f"`{k}` {n} entries each uniform within ±{w * 1e6:g} um"
                                               for k, (n, w) in d.tolerance.items()) for d in comp.designs if d.tolerance)
    staged = [d for d in comp.designs if d.stage_scatter]
    if staged:
        specs += ("; " if specs else "") + "; ".join(
            f"{d.name}: the stage scatter of `flexdesign tolerance` (each lever's hinge thickness and limb angle, the "
            "guider's thickness and slots, each actuator's axis and guidance; each uniform within ±), "
            + ", ".join(f"{k} {v}" for k, v in d.stage_scatter.items()) + ", the rest at that command's defaults"
            for d in staged)
    if comp.tolerance_method == "linear":
        return _linear_tolerance_lines(comp, result, names, specs)
    out = [f"{comp.samples} samples per design (seed {comp.seed}) around the nominal pair; {specs}.", "",
           "The worst sample is the lowest where the verdict says higher is better, the highest where lower is, "
           "else the farthest from the median; the table lists the tolerance outputs, then the verdict's.", "",
           "| output | design | median | 5 % | 95 % | min | max | worst | worst sample | samples |",
           "|---|---|---|---|---|---|---|---|---|---|"]
    shown = list(comp.tolerance_outputs) + [o for o in comp.verdict if o not in comp.tolerance_outputs]
    for o in shown:
        for d in names:
            s = result.tolerance.get(d, {}).get(o)
            if s:
                out.append(f"| `{o}` | {d} | {_fmt(s['median'])} | {_fmt(s['p5'])} | {_fmt(s['p95'])} | "
                           f"{_fmt(s['min'])} | {_fmt(s['max'])} | {_fmt(s.get('worst'))} | "
                           f"`{s.get('worst_key')}` | {s['samples']} |")
    return out


def _linear_tolerance_lines(comp, result, names, specs: str) -> list[str]:
    """The tolerance table of a linear budget: each design's band at its own nominal point, no samples."""
    out = [f"First-order error budget of each design at its nominal point (its design sensitivities times each "
           f"tolerance; the 5-95 % band of the stated distributions, no samples drawn): {specs}. An output "
           "without a sensitivity (a coupling ratio) has no band; `flexdesign tolerance --method monte-carlo` on the "
           "design's file gives one, and says where a tolerance is too large for a first-order answer.", ""]
    for name, warning in result.scatter_warnings.items():
        out += [f"{name}: {warning}", ""]
    out += ["| output | design | nominal | 5 % | 95 % | std |", "|---|---|---|---|---|---|"]
    shown = list(comp.tolerance_outputs) + [o for o in comp.verdict if o not in comp.tolerance_outputs]
    for o in shown:
        for d in names:
            s = result.tolerance.get(d, {}).get(o)
            if s:
                out.append(f"| `{o}` | {d} | {_fmt(s['median'])} | {_fmt(s['p5'])} | {_fmt(s['p95'])} | "
                           f"{_fmt(s['std'])} |")
            elif o in comp.tolerance_outputs:
                out.append(f"| `{o}` | {d} | — | no band (no sensitivity) | | |")
    return out


def convergence_lines(result, names, folder: Path) -> list[str]:
    import json

    pair = next(p for p in result.pairs if p["sweep"] == result.nominal)
    out = []
    for d in names:
        r = pair["rows"][d]
        f = folder / "points" / r["key"] / "results.json"
        if r["status"] != "ok" or not f.is_file():
            continue
        conv = json.loads(f.read_text()).get("convergence")
        why = text.no_estimate(conv)
        if why:  # a check that could not be made says so, with why
            out += [f"### {d} (`points/{r['key']}`): no convergence estimate", "", f"{why}.", ""]
            continue
        out += [f"### {d} (`points/{r['key']}`)", ""] + text.convergence_lines(conv)
    return out


def pair_mode_shapes(comp, pair, names, folder: Path) -> list[str]:
    """The nominal pair's first modes (``[report] mode_shapes = n``), one picture per design."""
    from .html import view_lines
    from .mode_shapes import render, view

    out = []
    for d in names:
        npz = folder / "points" / pair["rows"][d]["key"] / "modes.npz"
        if comp.pipeline.mode_shapes and npz.is_file():
            render(npz, folder / f"modes_{d}.png", title=d)
            view(npz, folder / f"view_{d}.html", title=d)
            out += [f"![{d} mode shapes](modes_{d}.png)", "", *view_lines(f"view_{d}.html")]
    return out


def write_comparison_reports(comp, result, folder: Path, seconds: float):
    """``result``: a :class:`~flexdesign.studies.compare.ComparisonResult` (its verdict computed by the study)."""
    folder = Path(folder)
    names = [d.name for d in comp.designs]
    write_csv(result.rows, folder / "results.csv")
    images = sweep_plots(comp, result, names, folder)
    n_ok = sum(r["status"] == "ok" for r in result.rows)
    pair = next(p for p in result.pairs if p["sweep"] == result.nominal)
    md = [f"# Comparison {comp.path.stem}", "", comp.description, "",
          "Designs: " + ", ".join(f"{d.name} (`{d.study.base_path.name}`)" for d in comp.designs)
          + (f"; matched on `{comp.match_output}` to {100 * comp.match_tolerance:g} % by tuning "
             + ", ".join(f"{d.name}.{d.match_parameter}" for d in comp.designs if d.match_parameter)
             if comp.match_output else "")
          + f"; {len(result.rows)} points ({n_ok} ok); {seconds:.0f} s.", ""]
    md += ["## Verdict" + (f" at {comp.sweep['parameter']} = {comp.sweep['nominal']}" if comp.sweep else ""), "",
           ("Matched pair: " + ", ".join(f"{d} " + ", ".join(f"{k.removeprefix('param.')} = {_fmt(v)}" for k, v in
                                                              pair["rows"][d].items() if k.startswith("param."))
                                         for d in names) + "." if comp.match_output else
            "Each design as its description gives it (no match).")
           + _convergence_sentence(comp, result.verdict), ""]
    md += verdict_lines(comp, result.verdict, names) + [""]
    note = comp.report.get("note")
    if note:
        md += [note, ""]
    md += pair_mode_shapes(comp, pair, names, folder)
    if comp.sweep:
        md += [f"## How the answer moves with {comp.designs[0].name}.{comp.sweep['parameter']}", "",
               "Each row is a matched pair (the match redone at every value); winner (values of "
               + ", ".join(names) + ").", ""]
        md += sweep_lines(comp, result, names) + [""] + [f"![{i}]({i})" for i in images] + [""]
    if result.tolerance:
        md += ["## Under manufacturing tolerances", ""] + tolerance_lines(comp, result, names) + [""]
    md += ["## All points", "", "| design | role | sweep | " + " | ".join(comp.outputs) + " | status |",
           "|---|---|---|" + "---|" * len(comp.outputs) + "---|"]
    for r in result.rows:
        md.append(f"| {r['design']} | {r['role']} | {_fmt(r['sweep'])} | "
                  + " | ".join(_fmt(r.get(o)) for o in comp.outputs)
                  + f" | {r['status']}{': ' + r['error'] if r.get('error') else ''} |")
    md += ["", "## Mesh convergence of the nominal pair", ""] + convergence_lines(result, names, folder)
    md += ["## Study file", "", "```toml", comp.text.rstrip(), "```", ""]
    (folder / "report.md").write_text("\n".join(md))
    (folder / "report.html").write_text(markdown_to_html(md, f"Comparison {comp.path.stem}"))


def comparison_lines(spec, result, out: Path) -> list[str]:
    """What ``flexdesign study`` prints of a comparison: its verdict, and the points with errors."""
    names = [d.name for d in spec.designs]
    lines = [f"{'output':>24} {'':>16} " + " ".join(f"{n:>14}" for n in names) + "  winner"]
    for line in result.verdict:
        vals = [line["values"].get(n) for n in names]
        lines.append(f"{line['output']:>24} {line['what']:>16} "
                     + " ".join(f"{v:>14.6g}" if isinstance(v, float) else f"{str(v):>14}" for v in vals)
                     + f"  {line['winner'] or '-'}" + (f" ({line['by']:.3g}x)" if line["by"] else ""))
    failed = [r for r in result.rows if r["status"] != "ok" or r.get("error")]
    lines += [f"{r['design']} {r['role']} {r['sweep']}: {r['status']} {r.get('error', '')}" for r in failed]
    lines.append(f"{len(result.rows)} points, {len(failed)} with errors; wrote {out / 'results.csv'} and "
                 f"{out / 'report.md'}")
    return lines
