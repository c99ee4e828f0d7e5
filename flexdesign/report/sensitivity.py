"""Design sensitivities written out: ``sensitivities.csv`` (one row per figure and parameter), a heat map of the
elasticities (figures x parameters) and the printed table of each figure's largest elasticities."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from .units import output_unit

MAX_ROWS = 60  # figures in the heat map (the ones whose largest elasticity is largest)
SHOWN = 3  # elasticities per figure in the printed table


def write_csv(path: Path, s) -> None:
    """One row per (figure, parameter): nominal values, SI derivative, elasticity and how it was made."""
    params = {p.key: p for p in s.parameters}
    el = s.elasticities
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["figure", "figure_value_si", "figure_unit", "parameter", "parameter_value_si", "parameter_unit",
                    "derivative_si_per_si", "elasticity", "method"])
        for f, row in s.derivatives.items():
            for k, d in row.items():
                e = el[f][k]
                w.writerow([f, repr(s.nominal[f]), output_unit(f), k, repr(params[k].value), params[k].unit, repr(d),
                            "" if e is None else repr(e), params[k].method])


def _ranked(s) -> list:
    el = s.elasticities
    largest = {f: max((abs(v) for v in row.values() if v is not None), default=0.0) for f, row in el.items()}
    return sorted((f for f in el if largest[f] > 1e-4), key=lambda f: -largest[f])


def table(s, limit: int = 30) -> str:
    """Each figure's largest elasticities (p/f df/dp: the % change of the figure per % of the parameter)."""
    el = s.elasticities
    lines = [f"sensitivities: {len(s.parameters)} parameters, {len(s.derivatives)} figures in {s.seconds:.1f} s "
             "(elasticities p/f df/dp; derivatives in SI in results.json and sensitivities.csv)"]
    figures = [f for f in s.derivatives if f in set(_ranked(s))][:limit]
    for f in figures:
        top = sorted(((k, v) for k, v in el[f].items() if v is not None), key=lambda kv: -abs(kv[1]))[:SHOWN]
        lines.append(f"  {f} ({s.nominal[f]:.6g} {output_unit(f)}".rstrip() + "): " + ", ".join(f"{k} {v:+.3g}" for k, v in top))
    left = len(s.derivatives) - len(figures)
    if left > 0:
        lines.append(f"  ... {left} more figures in sensitivities.csv")
    methods = {}
    for p in s.parameters:
        methods.setdefault(p.method.split(" (")[0].split(":")[0], []).append(p.key)
    for method, keys in methods.items():
        lines.append(f"  {method}: {', '.join(keys)}")
    lines += [f"  note: {n}" for n in s.notes]
    return "\n".join(lines)


def heat_map(path: Path, s, title: str = "") -> None:
    """Elasticities as colours (figures down, parameters across), clipped at +-1, the values written in."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    el = s.elasticities
    figures = _ranked(s)[:MAX_ROWS]
    keys = [p.key for p in s.parameters]
    if not figures or not keys:
        return
    grid = np.array([[el[f].get(k) if el[f].get(k) is not None else np.nan for k in keys] for f in figures])
    fig, ax = plt.subplots(figsize=(max(6.0, 0.55 * len(keys) + 4), max(4.0, 0.3 * len(figures) + 2)))
    image = ax.imshow(np.clip(grid, -1, 1), cmap="RdBu_r", vmin=-1, vmax=1, aspect="auto")
    ax.set_xticks(range(len(keys)), keys, rotation=60, ha="right", fontsize=8)
    ax.set_yticks(range(len(figures)), figures, fontsize=8)
    if len(keys) * len(figures) <= 1200:
        for i in range(len(figures)):
            for j in range(len(keys)):
                if np.isfinite(grid[i, j]) and abs(grid[i, j]) >= 0.01:
                    ax.text(j, i, f"{grid[i, j]:.2g}", ha="center", va="center", fontsize=6,
                            color="white" if abs(grid[i, j]) > 0.6 else "black")
    fig.colorbar(image, ax=ax, label="elasticity p/f df/dp (clipped at +-1)")
    ax.set_title((title or "design sensitivities") + "\n(a parameter at 0 has elasticity 0: its derivative is in "
                 "sensitivities.csv)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_check(path: Path, rows: list) -> None:
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]) if rows else ["figure"])
        w.writeheader()
        w.writerows(rows)


def check_summary(rows: list) -> str:
    bad = [r for r in rows if not r["ok"]]
    noisy = sum(r["limited_by_noise"] for r in rows)
    lines = [f"check against re-meshed central finite differences: {len(rows)} derivatives compared, "
             f"{len(rows) - len(bad)} agree (within 2 %, or 1e-3 of the figure's largest, or the finite "
             f"difference's own 3 sigma: {noisy} of them)"]
    for r in bad[:10]:
        lines.append(f"  disagrees: {r['figure']} by {r['parameter']}: p df/dp {r['scaled_semi_analytic']:.5g} "
                     f"against {r['scaled_finite_difference']:.5g} +- {r['finite_difference_error']:.2g}")
    return "\n".join(lines)


__all__ = ["check_summary", "heat_map", "table", "write_check", "write_csv"]


def write_files(folder, s, name: str, pictures: bool = True):
    """sensitivities.csv and (with ``pictures``) the heat map sensitivities.png into ``folder``."""
    from pathlib import Path

    folder = Path(folder)
    write_csv(folder / "sensitivities.csv", s)
    if pictures:
        heat_map(folder / "sensitivities.png", s, f"{name}: design sensitivities (elasticities)")
