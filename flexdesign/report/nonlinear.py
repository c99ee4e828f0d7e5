"""What ``analyze --nonlinear`` shows: summary lines (nonlinear beside linear), ``nonlinear.png`` (the stroke's
or the load ramp's curves) and ``step_NN.vtu`` (each recorded step's deformed shape, its Cauchy von Mises)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..fe.stress import von_mises
from ..io.output import write_pvd, write_vtu
from ..inputs import DOF_NAMES

UNIT = {d: ("m" if k < 3 else "rad") for k, d in enumerate(DOF_NAMES)}


def lines(r: dict) -> list[str]:
    nl = r.get("nonlinear")
    if not nl:
        return []
    out = [f"nonlinear statics ({nl['formulation']}): {len(nl['load_factors'])} recorded steps, "
           f"{sum(nl['iterations'])} iterations, {nl['tangents']} tangents, {nl['seconds']:.1f} s, "
           + ("converged" if nl["converged"] else f"NOT converged: {nl['message']}")]
    if nl.get("imperfection"):
        out.append(f"  imperfection: {nl['imperfection']['note']}")
    estimate = nl.get("linear_buckling_estimate") or {}
    for driver, values in estimate.items():
        found = [v for v in values if v is not None]
        if found:
            out.append(f"  linear buckling estimate ({'the loads' if driver == 'lambda' else 'the stroke'}): load factor "
                       + " / ".join(f"{v:.4g}" for v in found) + " (x the loads, or x one unit of the stroke)")
    if nl["load_factors"] and "stroke" not in r:
        k = len(nl["load_factors"]) - 1
        for name, ref in nl["references"].items():
            a, b = np.array(ref["displacement"][k]), np.array(ref["linear_displacement"][k])
            if np.abs(b).max() > 0 or np.abs(a).max() > 0:
                out.append(f"  {name} at load factor {nl['load_factors'][k]:.3g}: " + ", ".join(
                    f"{d} {x:.6g} (linear {y:.6g}) {UNIT[d]}" for d, x, y in zip(DOF_NAMES, a, b) if abs(x) + abs(y) > 0))
        out.append(f"  peak von Mises {nl['max_von_mises_pa'][-1]:.4g} Pa (Cauchy, deformed)")
    s = r.get("stroke")
    if s and s["values"]:
        out.append(f"stroke {s['driver']}: {len(s['values'])} points, {s['values'][0]:.4g} .. {s['values'][-1]:.4g} "
                   f"{s['unit']}")
        for k in sorted({0, len(s["values"]) - 1}):
            parts = [f"{s['values'][k]:+.4g} {s['unit']}"]
            if "force" in s:
                parts.append(f"force {s['force'][k]:.6g} (linear {s['linear']['force'][k]:.6g})")
            if "tangent_stiffness" in s:
                parts.append(f"tangent stiffness {s['tangent_stiffness'][k]:.6g}")
            parts.append(f"peak von Mises {s['max_von_mises_pa'][k]:.4g} Pa")
            out.append("  at " + ", ".join(parts))
        for name, dofs in _references(s).items():
            k = len(s["values"]) - 1
            out.append(f"  {name} at {s['values'][k]:+.4g} {s['unit']}: " + ", ".join(
                f"{d} {dofs[d][k]:.6g} (linear {s['linear'][name][d][k]:.6g}) {UNIT[d]}" for d in DOF_NAMES))
    return out


def _references(s: dict) -> dict:
    skip = {"driver", "unit", "values", "force", "tangent_stiffness", "max_von_mises_pa", "linear", "actuator_forces"}
    return {k: v for k, v in s.items() if k not in skip and isinstance(v, dict)}


def plot(r: dict, path: Path, title: str):
    """nonlinear.png: the stroke's force, parasitic motion and stress against the stroke (linear dashed), or the
    load ramp's reference displacements against the load factor."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s, nl = r.get("stroke"), r["nonlinear"]
    fig, axes = plt.subplots(1, 3, figsize=(14, 4.2))
    if s and s["values"]:
        x = np.array(s["values"]) * (1e6 if s["unit"] == "m" else 1e6)
        xlabel = f"{s['driver']} ({'um' if s['unit'] == 'm' else 'urad'})"
        forces = {"force": (s.get("force"), s["linear"].get("force"))} if "force" in s else {
            name: (v, s["linear"]["actuator_forces"][name]) for name, v in s.get("actuator_forces", {}).items()}
        for name, (a, b) in forces.items():
            axes[0].plot(x, a, "o-", label=f"{name}"), axes[0].plot(x, b, "k--", lw=0.8)
        axes[0].set(xlabel=xlabel, ylabel="driving force (N or N*m)", title="force (linear dashed)")
        for name, dofs in _references(s).items():
            for d in DOF_NAMES:
                y = np.array(dofs[d])
                if np.abs(y).max() > 0 and not np.allclose(y, s["values"]):
                    scale = 1e6
                    axes[1].plot(x, y * scale, ".-", label=f"{name}.{d}")
                    axes[1].plot(x, np.array(s["linear"][name][d]) * scale, "k--", lw=0.6)
        axes[1].set(xlabel=xlabel, ylabel="um / urad", title="every reference DOF (linear dashed)")
        axes[2].plot(x, np.array(s["max_von_mises_pa"]) / 1e6, "o-")
        axes[2].set(xlabel=xlabel, ylabel="MPa", title="peak von Mises (Cauchy)")
    else:
        lam = np.array(nl["load_factors"])
        for name, ref in nl["references"].items():
            a, b = np.array(ref["displacement"]), np.array(ref["linear_displacement"])
            for j, d in enumerate(DOF_NAMES):
                if np.abs(a[:, j]).max() > 1e-3 * max(np.abs(a).max(), 1e-300):
                    axes[0 if j < 3 else 1].plot(lam, a[:, j] * 1e3, "o-", label=f"{name}.{d}")
                    axes[0 if j < 3 else 1].plot(lam, b[:, j] * 1e3, "k--", lw=0.8)
        axes[0].set(xlabel="load factor", ylabel="mm", title="translations (linear dashed)")
        axes[1].set(xlabel="load factor", ylabel="mrad", title="rotations (linear dashed)")
        axes[2].plot(lam, np.array(nl["max_von_mises_pa"]) / 1e6, "o-")
        axes[2].set(xlabel="load factor", ylabel="MPa", title="peak von Mises (Cauchy)")
    for ax in axes:
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_steps(folder: Path, analysis) -> None:
    """step_NN.vtu per recorded step (displacement, Cauchy stress, von Mises; load factor and stroke as field
    data) and steps.pvd collecting them."""
    p = analysis.problem
    entries = []
    for k, (step, sigma) in enumerate(zip(analysis.path.steps, analysis.stresses)):
        name = f"step_{k + 1:02d}.vtu"
        write_vtu(folder / name, p.mesh, {"displacement_m": p.node_displacements(step.u), "stress_pa": sigma,
                                          "von_mises_pa": von_mises(sigma)},
                  field_data={"load_factor": np.array([step.load_factor]), "stroke": np.array([step.stroke])})
        entries.append((k + 1, name, f"step {k + 1}: load factor {step.load_factor:.4g}, stroke {step.stroke:.4g}"))
    write_pvd(folder / "steps.pvd", entries)
