"""An error budget written as precision engineers lay one out: per figure, each source with its tolerance,
sensitivity, contribution and share (``budget.md``, ``budget.csv``), and a bar chart of the shares per figure."""

from __future__ import annotations

import csv
import re
from pathlib import Path

from .units import output_unit

# the figures budget.md and the bar charts show (every figure is in budget.csv)
SHOWN = [re.compile(p + "$") for p in (r"J\.\d\.\d", r"modes\.[0-2]\.frequency_hz", r"coupling\.\w+\.parasitic\.\w+",
                                       r"full_stroke\.(safety_factor|max_von_mises_pa|actuator_force_needed_n)",
                                       r"stiffness_ratios\.[\w/]+", r"guidance\.parasitic\.z\.\w+")]


def shown(budget) -> list[str]:
    return [f for f in budget.figures if any(p.match(f) for p in SHOWN)]


def _tol(it) -> str:
    sign = "+-" if it["distribution"] == "uniform" else "sigma "
    return f"{sign}{it['tolerance']:.3g} {it['unit']}".strip()


def write_csv(path: Path, budget) -> None:
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["figure", "figure_unit", "nominal", "std", "p05", "p95", "source", "distribution", "tolerance", "unit",
                    "sensitivity_si_per_si", "contribution_1sigma", "worst_case", "share"])
        for f, b in budget.figures.items():
            for it in b["contributions"]:
                w.writerow([f, output_unit(f), repr(b["nominal"]), repr(b["std"]), repr(b["p05"]), repr(b["p95"]), it["source"],
                            it["distribution"], repr(it["tolerance"]), it["unit"], repr(it["sensitivity"]),
                            repr(it["contribution_1sigma"]), repr(it["worst_case"]), repr(it["share"])])


def markdown(budget, title: str, monte_carlo: dict | None = None) -> str:
    """The budget of the shown figures; ``monte_carlo``: figure -> its Monte Carlo standard deviation beside."""
    lines = [f"# Error budget: {title}", "",
             f"Linear (first-order second moments from the design sensitivities), {len(budget.sources)} sources, "
             f"{budget.seconds:.1f} s. Contribution: |sensitivity| x sigma (uniform +-a: sigma = a/sqrt 3); share: "
             "of the variance; 5-95 % from the linearised figure under the stated distributions. Units SI.", "",
             "| source | tolerance | distribution |", "|---|---|---|"]
    lines += [f"| {s.key} | {s.tolerance:.4g} {s.unit} | {s.distribution} |" for s in budget.sources]
    for f in shown(budget):
        b = budget.figures[f]
        mc = f"; Monte Carlo std {monte_carlo[f]:.4g}" if monte_carlo and f in monte_carlo else ""
        pair = ""
        if b.get("pair_band"):
            pair = (" **A mode of a pair (within 0.1 % of its neighbour): its band and standard deviation are the "
                    "pair's 2 x 2 eigenproblem's under the scatter (the nominal pair's shapes on each perturbed "
                    "model: the split first order in |dp|); the contributions and shares are the sorted "
                    "frequency's linear ones.**")
        elif b.get("pair"):
            pair = (" **A mode of a pair (within 0.1 % of its neighbour): scatter that breaks the symmetry splits the "
                    "pair at first order in |dp|, which this linear band does not hold (a source was re-meshed); "
                    "take the pair's spread from `--method monte-carlo`.**")
        unit = output_unit(f)
        lines += ["", f"## {f}" + (f" ({unit})" if unit else ""), "", f"nominal {b['nominal']:.6g}, std {b['std']:.4g}, "
                  f"5-95 % [{b['p05']:.6g}, {b['p95']:.6g}], worst case +-{b['worst_case']:.4g}{mc}.{pair}", "",
                  "| source | tolerance | sensitivity (SI/SI) | contribution (1 sigma) | worst case | share |",
                  "|---|---|---|---|---|---|"]
        lines += [f"| {it['source']} | {_tol(it)} | {it['sensitivity']:.4g} | {it['contribution_1sigma']:.4g} | "
                  f"{it['worst_case']:.4g} | {100 * it['share']:.1f} % |" for it in b["contributions"]]
    lines += [""] + [f"- note: {n}" for n in budget.notes]
    return "\n".join(lines) + "\n"


def bar_charts(folder: Path, budget) -> list[Path]:
    """One bar chart per shown figure: each source's share of its variance."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder.mkdir(parents=True, exist_ok=True)
    written = []
    for f in shown(budget):
        b = budget.figures[f]
        items = [it for it in b["contributions"] if it["share"] > 0][:12]
        if not items:
            continue
        fig, ax = plt.subplots(figsize=(7, 0.35 * len(items) + 1.6))
        ax.barh([it["source"] for it in items][::-1], [100 * it["share"] for it in items][::-1], color="tab:blue")
        ax.set_xlabel("share of the variance (%)")
        ax.set_title(f"{f}: std {b['std']:.3g} (nominal {b['nominal']:.4g})", fontsize=9)
        fig.tight_layout()
        path = folder / (f.replace("/", "_") + ".png")
        fig.savefig(path, dpi=100)
        plt.close(fig)
        written.append(path)
    return written


__all__ = ["bar_charts", "markdown", "shown", "write_csv"]
