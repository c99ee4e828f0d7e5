"""A study's report: results.csv, report.md and report.html with PNG plots, the study file echoed."""

from __future__ import annotations

import csv
import html
from pathlib import Path

import numpy as np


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


def plots(rows, parameters, outputs, folder: Path, pareto=None) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ok = [r for r in rows if r["status"] == "ok"]
    files = []
    if not ok:
        return files
    for out in outputs:
        y = _numeric([r.get(out) for r in ok])
        if np.all(np.isnan(y)):
            continue
        fig, axes = plt.subplots(1, len(parameters), figsize=(4 * len(parameters), 3.2), dpi=100, squeeze=False)
        for ax, p in zip(axes[0], parameters):
            x = _numeric([r[f"param.{p}"] for r in ok])
            order = np.argsort(x)
            ax.plot(x[order], y[order], "o-" if len(parameters) == 1 else "o", ms=4)
            unit = next((str(r[f"param.{p}"]).split(None, 1)[1] for r in ok
                         if isinstance(r[f"param.{p}"], str) and " " in str(r[f"param.{p}"])), "")
            ax.set_xlabel(f"{p} ({unit})" if unit else p)
            ax.set_ylabel(out)
            ax.grid(alpha=0.3)
        fig.tight_layout()
        name = f"{out}.png"
        fig.savefig(folder / name)
        plt.close(fig)
        files.append(name)
    if pareto and len(pareto) == 2:
        a, b = (_numeric([r.get(k) for r in ok]) for k in pareto)
        fig, ax = plt.subplots(figsize=(4.5, 3.5), dpi=100)
        ax.plot(a, b, "o", ms=4)
        front = [i for i in range(len(a)) if not any((a[j] <= a[i] and b[j] <= b[i]) and (a[j] < a[i] or b[j] < b[i])
                                                     for j in range(len(a)))]
        front = sorted(front, key=lambda i: a[i])
        ax.plot(a[front], b[front], "r-", lw=1, label="Pareto front (both minimised)")
        ax.set_xlabel(pareto[0]), ax.set_ylabel(pareto[1]), ax.legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(folder / "pareto.png")
        plt.close(fig)
        files.append("pareto.png")
    return files


def _fmt(v):
    if v is None or v == "":
        return "—"
    if isinstance(v, float):
        return f"{v:.6g}"
    return str(v)


def write_reports(study, rows, folder: Path, seconds: float):
    params = list(study.parameters)
    outputs = list(study.outputs)
    images = plots(rows, params, outputs, folder, pareto=study.report.get("pareto"))
    n_ok = sum(r["status"] == "ok" for r in rows)
    head = ["point"] + params + outputs + ["status", "s"]
    table = [[r["key"][:8]] + [_fmt(r[f"param.{p}"]) for p in params] + [_fmt(r.get(o)) for o in outputs]
             + [r["status"] + (f": {r['error']}" if r.get("error") else ""), _fmt(r.get("seconds"))] for r in rows]
    md = [f"# Study {study.path.stem}", "", f"Base description: `{study.base_path.name}`; sample: {study.method}, "
          f"{len(rows)} points ({n_ok} ok, {len(rows) - n_ok} failed); {seconds:.1f} s.", "",
          "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    md += ["| " + " | ".join(row) + " |" for row in table]
    md += [""] + [f"![{i}]({i})" for i in images] + ["", "## Study file", "", "```toml", study.text.rstrip(), "```", ""]
    (folder / "report.md").write_text("\n".join(md))
    h = [f"<html><head><meta charset='utf-8'><title>Study {html.escape(study.path.stem)}</title></head><body>",
         f"<h1>Study {html.escape(study.path.stem)}</h1>",
         f"<p>{len(rows)} points ({n_ok} ok), sample {study.method}, {seconds:.1f} s.</p><table border=1 cellpadding=3>",
         "<tr>" + "".join(f"<th>{html.escape(c)}</th>" for c in head) + "</tr>"]
    h += ["<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in row) + "</tr>" for row in table]
    h += ["</table>"] + [f"<p><img src='{i}'></p>" for i in images]
    h += ["<h2>Study file</h2><pre>" + html.escape(study.text) + "</pre></body></html>"]
    (folder / "report.html").write_text("\n".join(h))
