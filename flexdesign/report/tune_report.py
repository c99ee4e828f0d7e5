"""``flexdesign tune``'s folder: the tuned simulation files, ``tune.json``, and a report (gains, margins, each
experiment's figures before and after, the loop gain's Bode plot, |S| and |T|, the error traces)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..io.fuzz import toml_text
from ..io.output import write_json
from .study_report import markdown_to_html, save_figure
from .text import nano



def write(folder: Path, result, files: list) -> list[str]:
    """Everything into ``folder``; the lines ``flexdesign tune`` prints."""
    from ..sim.tuning import tuned_file

    folder = Path(folder)
    for ex in files:
        header = (f"# {ex.name}, its {result.controller} gains tuned by flexdesign tune for the plant it names "
                  f"(objective {result.objective_before:.4g} -> {result.objective_after:.4g}; see tune.json)\n")
        (folder / f"{ex.name}.toml").write_text(header + toml_text(tuned_file(ex, result.controller,
                                                                               result.gains_after, folder)))
    write_json(folder / "tune.json", result.to_json())
    _bode(result.loops, folder / "loop_gain.png")
    _sensitivity(result.loops, folder / "sensitivity.png")
    for name in result.traces_after:
        _traces(result, name, folder / f"error_{name}.png")
    md = markdown(result)
    (folder / "report.md").write_text("\n".join(md) + "\n")
    (folder / "report.html").write_text(markdown_to_html(md, "flexdesign tune"))
    return lines(result) + [f"wrote {folder / 'tune.json'}, the tuned files and report.md"]


def _rows(result) -> list[tuple]:
    """(experiment, axis, claim, before, after, settling before, settling after) per stepped or claimed axis."""
    out = []
    for name, after in result.metrics_after.items():
        before = result.metrics_before[name]
        for axis, err in after.get("steady_state_peak_error", {}).items():
            out.append((name, axis, before["steady_state_peak_error"][axis], err,
                        before["settling_time_s"].get(axis), after["settling_time_s"].get(axis)))
    return out


def _claim_rows(result) -> list[tuple]:
    """(experiment, tracking claim, error before, after, met before, met after) per contour claim (m)."""
    out = []
    for name, after in result.metrics_after.items():
        before = result.metrics_before[name]
        for claim, err in after.get("claim_values", {}).items():
            out.append((name, claim, before["claim_values"][claim], err, before["claim_met"][claim],
                        after["claim_met"][claim]))
    return out


def _met(v) -> str:
    return "met" if v else "NOT met"


def lines(result) -> list[str]:
    from ..sim.tuning import gain_units

    units = gain_units(result.controller)
    out = [f"tuned {result.controller}: objective (worst error / claim + penalties) {result.objective_before:.4g} -> "
           f"{result.objective_after:.4g} in {result.evaluations} evaluations, {result.seconds:.0f} s"]
    out += [f"  {k}: {result.gains_before[k]:.4g} -> {v:.4g} {units[k]}" for k, v in result.gains_after.items()]
    for label, m in (("before", result.margins_before), ("after", result.margins_after)):
        out.append(f"  margins {label} (worst corner): gain {_db(m['gain_db'])}, phase {_deg(m['phase_deg'])}, modulus "
                   f"{m['modulus']:.3g}, bandwidth {m['bandwidth_hz']:.3g} Hz")
    out.append(f"  worst error over its claim: {realisations(result)}")
    for name, axis, eb, ea, sb, sa in _rows(result):
        k, unit = nano(axis)
        out.append(f"  {name} {axis}: steady-state peak error {eb * k:.3g} -> {ea * k:.3g} {unit}, settling "
                   f"{_ms(sb)} -> {_ms(sa)}")
    for name, claim, eb, ea, mb, ma in _claim_rows(result):
        out.append(f"  {name} claim {claim}: tracking error {eb * 1e9:.3g} -> {ea * 1e9:.3g} nm ({_met(mb)} -> {_met(ma)})")
    out += [f"  note: {n}" for n in result.notes]
    return out


def realisations(result) -> str:
    """The worst error over its claim before -> after, and at the other noise realisations (tune.OTHER_SEEDS)."""
    from ..sim.tuning import OTHER_SEEDS

    def listed(values):
        return ", ".join("diverged" if v is None else f"{v:.3g}" for v in values or [])

    others = result.other_realisations
    return (f"{result.error_over_claim_before:.3g} -> {result.error_over_claim_after:.3g} with the files' seeds; "
            f"{listed(others.get('before'))} -> {listed(others.get('after'))} with the seeds + "
            f"{', '.join(map(str, OTHER_SEEDS))} (one simulation's peak is one draw of the noise)")


def _db(v):
    return "inf" if v is None else f"{v:.3g} dB"


def _deg(v):
    return "inf" if v is None else f"{v:.3g} deg"


def _ms(v):
    return "-" if v is None else f"{v * 1e3:.1f} ms"


def markdown(result) -> list[str]:
    from ..sim.tuning import gain_units

    units = gain_units(result.controller)
    md = [f"# Controller tuning ({result.controller})", "",
          f"Objective (the worst steady-state peak error of the true pose over the file's accuracy claim, plus "
          f"penalties for settling and margins): **{result.objective_before:.4g} -> {result.objective_after:.4g}** "
          f"({result.evaluations} evaluations, {result.seconds:.0f} s).", "",
          "| gain | unit | before | after |", "|---|---|---|---|"]
    md += [f"| {k} | {units[k]} | {result.gains_before[k]:.4g} | {v:.4g} |" for k, v in result.gains_after.items()]
    md += ["", "Margins, the worst over the plant's corners (actuator gain and time constant +-20 %, J +-5 %); "
           "required: gain >= 6 dB, phase >= 30 deg, modulus >= 0.5:", "",
           "| | gain margin (dB) | phase margin (deg) | modulus margin | bandwidth (Hz) |", "|---|---|---|---|---|"]
    for label, m in (("before", result.margins_before), ("after", result.margins_after)):
        md.append(f"| {label} | {_db(m['gain_db'])} | {_deg(m['phase_deg'])} | {m['modulus']:.3g} | "
                  f"{m['bandwidth_hz']:.3g} |")
    md += ["", f"Worst error over its claim: {realisations(result)}."]
    steps = _rows(result)
    if steps:
        md += ["", "| experiment | axis | peak error before | after | settling before | after |", "|---|---|---|---|---|---|"]
    for name, axis, eb, ea, sb, sa in steps:
        k, unit = nano(axis)
        md.append(f"| {name} | {axis} | {eb * k:.3g} {unit} | {ea * k:.3g} {unit} | {_ms(sb)} | {_ms(sa)} |")
    claims = _claim_rows(result)
    if claims:
        md += ["", "| experiment | tracking claim | error before (nm) | after (nm) | before | after |",
               "|---|---|---|---|---|---|"]
        md += [f"| {name} | {claim} | {eb * 1e9:.4g} | {ea * 1e9:.4g} | {_met(mb)} | {_met(ma)} |"
               for name, claim, eb, ea, mb, ma in claims]
    md += ["", "![loop gain](loop_gain.png)", "", "![sensitivity](sensitivity.png)", ""]
    md += [f"![error {name}](error_{name}.png)" for name in result.traces_after] + [""]
    md += [f"Note: {n}" for n in result.notes]
    return md


def _figure(rows: int, cols: int, size):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt.subplots(rows, cols, figsize=size, dpi=110)


def _bode(loops: dict, path):
    """The first actuator's loop gain (the others closed) before and after: magnitude and phase."""
    fig, (mag, ph) = _figure(2, 1, (6.5, 5.5))
    for label, r in loops.items():
        mag.semilogx(r["frequency_hz"], 20 * np.log10(np.abs(r["L"])), label=label)
        ph.semilogx(r["frequency_hz"], np.degrees(np.unwrap(np.angle(r["L"]))), label=label)
    mag.axhline(0, color="k", lw=0.5)
    mag.set_ylabel("|L| (dB)"), ph.set_ylabel("phase of L (deg)"), ph.set_xlabel("frequency (Hz)")
    mag.set_title("loop gain at actuator 1's input (the others closed)", fontsize=9)
    for ax in (mag, ph):
        ax.grid(True, which="both", lw=0.3), ax.legend(fontsize=7)
    save_figure(fig, path.parent, path.name, [])


def _sensitivity(loops: dict, path):
    fig, ax = _figure(1, 1, (6.5, 3.8))
    for (label, r), style in zip(loops.items(), ("-", "--")):
        ax.semilogx(r["frequency_hz"], 20 * np.log10(np.abs(r["S"][:, 0])), "C0" + style, label=f"|S| {label}")
        ax.semilogx(r["frequency_hz"], 20 * np.log10(np.abs(r["T"][:, 0])), "C1" + style, label=f"|T| {label}")
    ax.axhline(6.0, color="r", lw=0.6, ls=":", label="|S| limit 6 dB")
    ax.set_xlabel("frequency (Hz)"), ax.set_ylabel("dB (actuator 1)"), ax.set_ylim(-60, 12)
    ax.grid(True, which="both", lw=0.3), ax.legend(fontsize=7)
    save_figure(fig, path.parent, path.name, [])


def _traces(result, name: str, path):
    """The true pose's error about the target, before and after, per coordinate."""
    before, after = result.traces_before[name], result.traces_after[name]
    axes = list(result.metrics_after[name].get("steady_state_peak_error", {"z": 0, "rx": 0, "ry": 0}))
    fig, axs = _figure(len(axes), 1, (7, 2.0 * len(axes)))
    target = result.metrics_after[name].get("target")
    errors = [(tr.pose - (np.asarray(target)[None] if target is not None else tr.reference)) for tr in (before, after)]
    for i, (ax, axis) in enumerate(zip(np.atleast_1d(axs), axes)):
        k, unit = nano(axis)
        for tr, err, label in zip((before, after), errors, ("before", "after")):
            ax.plot(tr.t, err[:, i] * k, lw=0.6, label=label)
        ax.set_ylabel(f"{axis} error ({unit})")
        late = np.abs(errors[0][len(before.t) // 2:, i]).max() * k  # the steady state, not the step
        ax.set_ylim(-3 * late, 3 * late)
        ax.grid(True, lw=0.3)
    np.atleast_1d(axs)[0].legend(fontsize=7)
    np.atleast_1d(axs)[-1].set_xlabel("time (s)")
    np.atleast_1d(axs)[0].set_title(f"{name}: true pose error about the target", fontsize=9)
    save_figure(fig, path.parent, path.name, [])
